"""Rig-setup aids measured on each frame: glint peaks against saturation, pupil contrast, resolvability.

What a builder adjusts in the first hour — LED aim and power, exposure, gain, camera focus —
shows in three numbers, all measured on the frame the detector just read:

* **glint peaks**: the brightest pixel at each identified glint, against the sensor's full
  scale. Saturated glints (255 in 8 bits) lose their sub-pixel centre to a flat top (the
  detector then fits a Gaussian to the unclipped flanks); very dim ones sink into the noise.
* **pupil contrast**: iris grey level minus pupil grey level (the pupil stage's own estimates);
  glints are only looked for over the dark pupil, so a washed-out pupil hides them.
* **resolvability, measured**: per marker, the closest pair of its glints against the
  separation two Gaussian spots of the measured size need to stay apart — the design checks'
  criterion (two blobs are resolved when their summed profile dips to half the peak midway:
  separation ≥ √(8 ln 4)·σ ≈ 3.33 σ). Each glint's σ comes from its area above half maximum.
  ``glint-design check`` predicts the same figure before cutting; here it is read off the eye.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from glintmarkers.pipeline.results import FrameResult

#: Two Gaussian spots of σ are resolved (midway dip to half the peak) from this many σ apart.
RESOLVED_SIGMAS = math.sqrt(8.0 * math.log(4.0))
#: σ of a Gaussian spot from its full width at half maximum.
FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))


@dataclass(frozen=True)
class GlintMeasure:
    """One glint on the frame: peak grey level, local background, and the spot's σ (px)."""

    peak: float
    background: float
    sigma_px: float


def measure_glints(grey: np.ndarray, points: np.ndarray, radius: int) -> list[GlintMeasure]:
    """Peak, background (window median) and σ (from the area above half maximum) around each point.

    One (2·radius + 1)² window per point, all gathered at once (windows at the border are
    clamped to the image).
    """
    pts = np.rint(np.asarray(points, dtype=float).reshape(-1, 2)).astype(int)
    if len(pts) == 0:
        return []
    h, w = grey.shape
    offsets = np.arange(-radius, radius + 1)
    xs = np.clip(pts[:, 0, None] + offsets, 0, w - 1)
    ys = np.clip(pts[:, 1, None] + offsets, 0, h - 1)
    windows = grey[ys[:, :, None], xs[:, None, :]].reshape(len(pts), -1).astype(float)
    peak = windows.max(axis=1)
    background = np.median(windows, axis=1)
    half = (peak + background) / 2.0
    area = np.where(peak > background, np.count_nonzero(windows > half[:, None], axis=1), 0)
    sigma = 2.0 * np.sqrt(np.maximum(area, 1.0) / math.pi) / FWHM_PER_SIGMA
    return [GlintMeasure(float(p), float(b), float(s)) for p, b, s in zip(peak, background, sigma)]


def frame_diagnostics(grey: np.ndarray, result: FrameResult, full_scale: float = 255.0) -> dict:
    """The rig-setup figures of one frame, as plain JSON (see the module docstring)."""
    markers = []
    peaks: list[float] = []
    for marker in result.markers:
        pts = np.asarray(marker.glints, dtype=float)
        if len(pts) < 2:
            continue
        gaps = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
        np.fill_diagonal(gaps, np.inf)
        nearest = gaps.min(axis=1)
        radius = int(np.clip(0.45 * nearest.min(), 2, 6))
        measures = measure_glints(grey, pts, radius)
        i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
        sigma_pair = math.sqrt((measures[i].sigma_px ** 2 + measures[j].sigma_px ** 2) / 2.0)
        needed = RESOLVED_SIGMAS * sigma_pair
        marker_peaks = [m.peak for m in measures]
        peaks.extend(marker_peaks)
        markers.append(
            {
                "id": marker.id,
                "min_separation_px": round(float(gaps[i, j]), 2),
                "needed_px": round(needed, 2),
                "resolvability_margin": round(float(gaps[i, j]) / needed, 2) if needed > 0 else None,
                "peak_max": round(max(marker_peaks), 1),
                "peak_min": round(min(marker_peaks), 1),
                "saturated": int(sum(p >= full_scale for p in marker_peaks)),
            }
        )
    pupil = result.pupil
    contrast = None
    if pupil.pupil_level is not None and pupil.iris_level is not None:
        contrast = round(float(pupil.iris_level - pupil.pupil_level), 1)
    return {
        "full_scale": full_scale,
        "glint_peaks": [round(p, 1) for p in peaks],
        "saturated_glints": int(sum(p >= full_scale for p in peaks)),
        "pupil_level": None if pupil.pupil_level is None else round(float(pupil.pupil_level), 1),
        "iris_level": None if pupil.iris_level is None else round(float(pupil.iris_level), 1),
        "pupil_contrast": contrast,
        "markers": markers,
    }


def pupil_crop(result: FrameResult, width: int, height: int, margin: float = 0.6) -> tuple[int, int, int, int] | None:
    """The square region ``(x0, y0, x1, y1)`` around the pupil shown enlarged (``None`` without a pupil)."""
    e = result.pupil.ellipse
    if e is None:
        return None
    half = margin * e.major
    x0, y0 = max(0, int(e.cx - half)), max(0, int(e.cy - half))
    x1, y1 = min(width, int(math.ceil(e.cx + half))), min(height, int(math.ceil(e.cy + half)))
    return (x0, y0, x1, y1) if x1 - x0 >= 8 and y1 - y0 >= 8 else None
