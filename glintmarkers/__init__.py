"""GlintMarkers: passive retroreflective markers read through the corneal reflection.

The public API, in one import (names load lazily, so ``import glintmarkers`` and the CLI's
``--help`` stay fast)::

    import glintmarkers as gm

    library = gm.open_library("paper-3x3")          # a bundled name, or a library/layout file
    result = gm.detect(frame, library)               # one eye-camera frame → gm.FrameResult
    detector = gm.Detector(library, gm.Camera.from_yaml("eye.yaml"))   # a stream, with its state
    results = [detector.process(f, t) for t, f in frames]
    table = gm.read_results("run.jsonl")            # a run's JSONL or CSV → rows / pandas DataFrame

The core package holds the shared marker model (:mod:`glintmarkers.layout`,
:mod:`glintmarkers.library`, :mod:`glintmarkers.frames`, :mod:`glintmarkers.units`,
:mod:`glintmarkers.optics`), the runtime (:mod:`glintmarkers.pipeline`), the renderer
(:mod:`glintmarkers.sim`) and the evaluation (:mod:`glintmarkers.evaluation`). The designer
lives in the separate :mod:`glintdesign` package, which depends on this one and never the other
way round.

Examples
--------
>>> import numpy as np
>>> import glintmarkers as gm
>>> result = gm.detect(np.full((480, 640), 120, np.uint8), "paper-3x3")
>>> result.blink, result.markers, result.gazed_id
(True, (), None)
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from glintmarkers.errors import FormatError, GlintError, LayoutError, UsageError

__version__ = "0.1.0"

#: Public name → the module that defines it (imported on first use).
_LAZY = {
    "open_library": "glintmarkers.bundled",
    "open_layouts": "glintmarkers.bundled",
    "bundled_names": "glintmarkers.bundled",
    "MarkerLayout": "glintmarkers.layout",
    "Patch": "glintmarkers.layout",
    "PatchRole": "glintmarkers.layout",
    "LayoutLibrary": "glintmarkers.library",
    "Camera": "glintmarkers.optics",
    "Rig": "glintmarkers.optics",
    "EyeModel": "glintmarkers.optics",
    "Ellipse": "glintmarkers.ellipse",
    "Detector": "glintmarkers.pipeline.detector",
    "DetectorParams": "glintmarkers.pipeline.detector",
    "FrameResult": "glintmarkers.pipeline.results",
    "MarkerResult": "glintmarkers.pipeline.results",
    "UserCalibration": "glintmarkers.pipeline.calibration",
    "load_calibration": "glintmarkers.pipeline.calibration",
    "load_params": "glintmarkers.params",
    "save_params": "glintmarkers.params",
    "read_results": "glintmarkers.results_file",
    "CalibrationBoard": "glintmarkers.camera_calibration",
    "rotation_from_angles": "glintmarkers.frames",
    "angles_from_rotation": "glintmarkers.frames",
}

__all__ = ["FormatError", "GlintError", "LayoutError", "UsageError", "__version__", "detect", *_LAZY]

if TYPE_CHECKING:
    import os

    import numpy as np

    from glintmarkers.library import LayoutLibrary
    from glintmarkers.optics import Camera
    from glintmarkers.pipeline.detector import DetectorParams
    from glintmarkers.pipeline.results import FrameResult


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'glintmarkers' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


def detect(
    frame: np.ndarray,
    library: LayoutLibrary | str | os.PathLike[str],
    camera: Camera | None = None,
    *,
    params: DetectorParams | None = None,
    t: float = 0.0,
) -> FrameResult:
    """Detect, identify and pose the GlintMarkers in one eye-camera frame (grey or BGR, 8-bit).

    A fresh :class:`~glintmarkers.pipeline.detector.Detector` with no history: for a stream,
    make one ``Detector`` and call its ``process`` per frame, so the pupil search is seeded,
    IPPE's two solutions are chosen over time and the gazed ID is voted. ``library`` is a
    :class:`LayoutLibrary`, a bundled name or a library or layout file.
    """
    from glintmarkers.bundled import open_layouts
    from glintmarkers.library import LayoutLibrary
    from glintmarkers.pipeline.detector import Detector

    layouts = library if isinstance(library, LayoutLibrary) else open_layouts(library)
    return Detector(layouts, camera, params=params).process(frame, t)
