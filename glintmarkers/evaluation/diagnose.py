"""Which pipeline stage lost a marker: re-run the stages on a failed frame and compare with the truth.

When a frame's expected marker is not reported, the files alone cannot say whether its glints
were never found, found but not grouped, or grouped and then rejected. With the image at hand
the evaluation re-runs the glint and clustering stages (the detector's own functions and
parameters, on the pupil the detector found) and checks them against the true glint pixels:

- ``glints``: a glint that is visible over the pupil in the truth has no detected glint within
  ``MATCH_PX``;
- ``cluster``: every true glint was found, but no single cluster holds them all;
- ``ID``: one cluster holds them all, yet no marker with the expected ID was reported (it was
  rejected, or read as another ID).

Frames whose failure the files already explain (a blink, the pupil, glints hidden in the image,
the gaze choice) keep that stage; see :func:`glintmarkers.evaluation.scoring.file_stage`.
"""

from __future__ import annotations

import numpy as np

from glintmarkers.evaluation.records import FrameRecord
from glintmarkers.evaluation.scoring import file_stage
from glintmarkers.pipeline.clusters import cluster_glints
from glintmarkers.pipeline.detector import DetectorParams
from glintmarkers.pipeline.glints import detect_glints
from glintmarkers.pipeline.pupil import to_grey
from glintmarkers.pipeline.results import FrameResult

#: A detected glint within this distance of a true glint pixel found it, px.
MATCH_PX = 2.0


def failure_stage(
    image: np.ndarray, result: FrameResult, truth, target: int, params: DetectorParams, *, gazed: bool = True
) -> str | None:
    """The stage that lost ``target`` in this frame (``None`` when the gazed ID is ``target``,
    or with ``gazed=False`` when ``target`` is reported at all)."""
    stage = file_stage(FrameRecord.from_dict(result.to_dict()), truth, target, gazed=gazed)
    if stage != "ID":
        return stage
    return detection_stage(image, result, truth, target, params)


def detection_stage(image: np.ndarray, result: FrameResult, truth, marker_id: int, params: DetectorParams) -> str:
    """``glints``, ``cluster`` or ``ID``: where a readable, unreported marker was lost."""
    if result.pupil.ellipse is None:
        return "glints"
    marker = truth.marker(marker_id)
    wanted = np.array([g.pixel for g in marker.glints if g.visible and g.over_pupil])
    glints = detect_glints(to_grey(image), result.pupil.ellipse, params.glints)
    if not glints:
        return "glints"
    found = np.array([g.xy for g in glints])
    distances = np.linalg.norm(wanted[:, None, :] - found[None, :, :], axis=2)
    nearest = distances.argmin(axis=1)
    if np.any(distances[np.arange(len(wanted)), nearest] > MATCH_PX):
        return "glints"
    members = set(nearest.tolist())
    if not any(members <= set(c.indices) for c in cluster_glints(glints, params.clusters)):
        return "cluster"
    return "ID"
