"""Applying a per-user calibration to the pipeline's raw measurements (the paper's model).

The detector measures a gaze point (pupil centre), a raw IPPE rotation R and ‖t‖; a user
calibration turns them into what is reported (paper, "User Calibration"):

- gaze: ``pupil centre + gaze_offset_px``;
- orientation: ``R_HM = rotation_correction · R``, read as yaw/pitch/roll with
  :func:`glintmarkers.frames.angles_from_rotation`, then pitch ← ``pitch_scale·pitch +
  pitch_offset_deg``;
- distance: ``f(‖t‖ / distance_scale) + distance_offset_m``, with ``f`` the shared curve given
  as (raw, metres) knots, linear between them and beyond the ends (identity without knots).

This module only *applies* a calibration; fitting one from calibration frames is a separate
concern. The file is a JSON document::

    {"format": "glintmarkers.calibration", "version": 1, "gaze_offset_px": [dx, dy],
     "rotation_correction": [[...], [...], [...]], "pitch_scale": 1.0, "pitch_offset_deg": 0.0,
     "distance_scale": 1.0, "distance_offset_m": 0.0, "distance_curve": [[raw, m], ...]}

every field but ``format`` and ``version`` optional.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from glintmarkers.errors import FormatError
from glintmarkers.frames import angles_from_rotation
from glintmarkers.pipeline.results import RawPose

CALIBRATION_FORMAT = "glintmarkers.calibration"
CALIBRATION_VERSION = 1
_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
_FIELDS = {
    "format", "version", "gaze_offset_px", "rotation_correction", "pitch_scale", "pitch_offset_deg",
    "distance_scale", "distance_offset_m", "distance_curve",
}  # fmt: skip


@dataclass(frozen=True)
class UserCalibration:
    """One user's corrections; the defaults change nothing."""

    gaze_offset_px: tuple[float, float] = (0.0, 0.0)
    rotation_correction: tuple[tuple[float, float, float], ...] = _IDENTITY
    pitch_scale: float = 1.0
    pitch_offset_deg: float = 0.0
    distance_scale: float = 1.0
    distance_offset_m: float = 0.0
    distance_curve: tuple[tuple[float, float], ...] = ()

    def orientation(self, pose: RawPose) -> tuple[float, float, float]:
        """Yaw, pitch and roll (degrees, ``docs/frames.md``) from a raw pose."""
        yaw, pitch, roll = angles_from_rotation(np.asarray(self.rotation_correction) @ np.asarray(pose.rotation))
        return yaw, self.pitch_scale * pitch + self.pitch_offset_deg, roll

    def distance(self, pose: RawPose) -> float:
        """Marker-to-user distance (metres) from a raw pose's ‖t‖."""
        return _curve(self.distance_curve, pose.norm_t / self.distance_scale) + self.distance_offset_m


def _curve(knots: tuple[tuple[float, float], ...], x: float) -> float:
    if len(knots) < 2:
        return x if not knots else x - knots[0][0] + knots[0][1]
    xs, ys = np.array(knots, dtype=float).T
    if x <= xs[0] or x >= xs[-1]:
        i = 0 if x <= xs[0] else -2
        slope = (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i])
        return float(ys[i] + slope * (x - xs[i]))
    return float(np.interp(x, xs, ys))


def load_calibration(path: str | os.PathLike[str]) -> UserCalibration:
    """Read a calibration document; bad files raise :class:`~glintmarkers.errors.FormatError`."""
    from glintmarkers.formats import read_json_file

    doc = read_json_file(path)
    if not isinstance(doc, dict) or doc.get("format") != CALIBRATION_FORMAT:
        raise FormatError(path, "format", f"must be {CALIBRATION_FORMAT!r}")
    if doc.get("version") != CALIBRATION_VERSION:
        raise FormatError(path, "version", f"must be {CALIBRATION_VERSION}, got {doc.get('version')!r}")
    unknown = sorted(set(doc) - _FIELDS)
    if unknown:
        raise FormatError(path, unknown[0], "unknown field")
    return UserCalibration(
        gaze_offset_px=_numbers(doc, "gaze_offset_px", (2,), path, (0.0, 0.0)),
        rotation_correction=_numbers(doc, "rotation_correction", (3, 3), path, _IDENTITY),
        pitch_scale=_number(doc, "pitch_scale", path, 1.0),
        pitch_offset_deg=_number(doc, "pitch_offset_deg", path, 0.0),
        distance_scale=_number(doc, "distance_scale", path, 1.0, positive=True),
        distance_offset_m=_number(doc, "distance_offset_m", path, 0.0),
        distance_curve=_knots(doc, path),
    )


def _number(doc: dict[str, Any], key: str, path: Any, default: float, *, positive: bool = False) -> float:
    value = doc.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or (positive and value <= 0):
        raise FormatError(path, key, f"must be a {'positive ' if positive else ''}number, got {value!r}")
    return float(value)


def _numbers(doc: dict[str, Any], key: str, shape: tuple[int, ...], path: Any, default: Any) -> Any:
    if key not in doc:
        return default
    try:
        array = np.array(doc[key], dtype=float)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != shape or not np.all(np.isfinite(array)):
        raise FormatError(path, key, f"must be {'×'.join(map(str, shape))} numbers")
    return tuple(map(tuple, array)) if array.ndim == 2 else tuple(float(v) for v in array)


def _knots(doc: dict[str, Any], path: Any) -> tuple[tuple[float, float], ...]:
    if "distance_curve" not in doc:
        return ()
    try:
        array = np.array(doc["distance_curve"], dtype=float).reshape(-1, 2)
    except (TypeError, ValueError):
        raise FormatError(path, "distance_curve", "must be a list of [raw, metres] pairs") from None
    if len(array) and np.any(np.diff(array[:, 0]) <= 0):
        raise FormatError(path, "distance_curve", "raw values must increase")
    return tuple((float(a), float(b)) for a, b in array)
