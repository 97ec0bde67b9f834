"""The one image ellipse of the toolkit: pupils, limbus, truth, detector results.

Convention (OpenCV's ``RotatedRect``): centre ``(cx, cy)`` in pixels (``(0, 0)`` is the centre
of the top-left pixel), *full* axis lengths ``width`` along ``angle`` and ``height`` across it,
``angle`` in degrees of the ``width`` axis from +x, clockwise on screen (+y is down). The
renderer, the ground truth and the detector all use it, so an ellipse can be compared, drawn
or serialised without conversions.

Constructors: :meth:`Ellipse.fit` (least-squares conic, exact for the projection of a circle),
:meth:`Ellipse.fit_direct` (OpenCV's direct fit, robust to uneven sampling),
:meth:`Ellipse.ransac` (a robust fit among outliers).

Examples
--------
>>> import numpy as np
>>> t = np.linspace(0.0, 2.0 * np.pi, 40, endpoint=False)
>>> c, s = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))
>>> u, v = 20.0 * np.cos(t), 8.0 * np.sin(t)
>>> e = Ellipse.fit(np.column_stack([100 + u * c - v * s, 50 + u * s + v * c]))
>>> [round(x, 6) for x in (e.cx, e.cy, e.width, e.height, e.angle)]
[100.0, 50.0, 40.0, 16.0, 30.0]
>>> round(float(e.normalised_radius([(100.0 + 20.0 * c, 50.0 + 20.0 * s)])[0]), 9)
1.0
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np


def _rounded(value: float, digits: int = 3) -> float | None:
    return round(float(value), digits) if math.isfinite(value) else None


@dataclass(frozen=True)
class Ellipse:
    """An image ellipse: centre, full axes (``width`` along ``angle``, ``height`` across), angle in degrees."""

    cx: float
    cy: float
    width: float
    height: float
    angle: float

    # ---- views ------------------------------------------------------------------------------
    @property
    def centre(self) -> tuple[float, float]:
        return (self.cx, self.cy)

    @property
    def axes(self) -> tuple[float, float]:
        """``(width, height)``, the full axis lengths."""
        return (self.width, self.height)

    @property
    def major(self) -> float:
        return max(self.width, self.height)

    @property
    def minor(self) -> float:
        return min(self.width, self.height)

    @property
    def rotated_rect(self) -> tuple[tuple[float, float], tuple[float, float], float]:
        """OpenCV's ``((cx, cy), (width, height), angle)``, for ``cv2.ellipse`` and friends."""
        return ((self.cx, self.cy), (self.width, self.height), self.angle)

    def _frame(self, xy: Any) -> tuple[np.ndarray, np.ndarray, float, float]:
        """Points in the ellipse's own axes (u along ``width``, v along ``height``), and cos/sin of the angle."""
        pts = np.asarray(xy, dtype=float).reshape(-1, 2) - (self.cx, self.cy)
        c, s = math.cos(math.radians(self.angle)), math.sin(math.radians(self.angle))
        return pts[:, 0] * c + pts[:, 1] * s, -pts[:, 0] * s + pts[:, 1] * c, c, s

    def normalised_radius(self, xy: Any) -> np.ndarray:
        """For points ``(n, 2)``: the ellipse-frame radius, < 1 inside, 1 on, > 1 outside."""
        u, v, _, _ = self._frame(xy)
        return np.hypot(u / (self.width / 2.0), v / (self.height / 2.0))

    def radial_distance(self, xy: Any) -> np.ndarray:
        """Distance (pixels) from each point to the ellipse along the ray from its centre."""
        offset = np.asarray(xy, dtype=float).reshape(-1, 2) - (self.cx, self.cy)
        c, s = math.cos(math.radians(self.angle)), math.sin(math.radians(self.angle))
        # the offsets in the ellipse's axes divided by its full axes (half the normalised radius), in one product
        scaled = offset @ np.array([[c / self.width, -s / self.height], [s / self.width, c / self.height]])
        rel = 2.0 * np.hypot(scaled[:, 0], scaled[:, 1])  # the normalised radius
        norm = np.hypot(offset[:, 0], offset[:, 1])
        return np.abs(norm - norm / np.maximum(rel, 1e-9))

    def normalise(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Image coordinates mapped so the ellipse becomes the unit circle, keeping the image's
        orientation (continuous even when the ellipse is nearly a circle; the renderer's edge model)."""
        c, s = math.cos(math.radians(self.angle)), math.sin(math.radians(self.angle))
        dx, dy = x - self.cx, y - self.cy
        u = (c * dx + s * dy) / (self.width / 2.0)
        v = (-s * dx + c * dy) / (self.height / 2.0)
        return c * u - s * v, s * u + c * v

    def points(self, n: int = 72, offset: float = 0.0) -> np.ndarray:
        """``n`` points around the outline, each axis grown by ``offset`` pixels (negative: inside)."""
        theta = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
        c, s = math.cos(math.radians(self.angle)), math.sin(math.radians(self.angle))
        u = (self.width / 2.0 + offset) * np.cos(theta)
        v = (self.height / 2.0 + offset) * np.sin(theta)
        return np.column_stack([self.cx + u * c - v * s, self.cy + u * s + v * c])

    def bbox(self, margin: float, width: int, height: int) -> tuple[int, int, int, int]:
        """``(x0, y0, x1, y1)`` of the pixels within ``margin`` of the ellipse's bounding box, clipped to the image."""
        c, s = math.cos(math.radians(self.angle)), math.sin(math.radians(self.angle))
        a, b = self.width / 2.0, self.height / 2.0
        hx, hy = math.hypot(a * c, b * s) + margin, math.hypot(a * s, b * c) + margin
        x0, x1 = max(0, math.floor(self.cx - hx)), min(width, math.ceil(self.cx + hx) + 1)
        y0, y1 = max(0, math.floor(self.cy - hy)), min(height, math.ceil(self.cy + hy) + 1)
        return x0, y0, x1, y1

    def shifted(self, dx: float, dy: float) -> Ellipse:
        """The same ellipse moved by ``(dx, dy)`` pixels (a region's coordinates to the frame's)."""
        return Ellipse(self.cx + dx, self.cy + dy, self.width, self.height, self.angle)

    def scaled(self, k: float) -> Ellipse:
        """The ellipse in an image scaled by ``1/k`` (pixel centres aligned)."""
        return Ellipse((self.cx + 0.5) / k - 0.5, (self.cy + 0.5) / k - 0.5, self.width / k, self.height / k, self.angle)

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.cx, self.cy, self.width, self.height, self.angle))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON: ``{"centre": [x, y], "axes": [w, h], "angle_deg": a}``."""
        return {
            "centre": [_rounded(self.cx), _rounded(self.cy)],
            "axes": [_rounded(self.width), _rounded(self.height)],
            "angle_deg": _rounded(self.angle),
        }

    # ---- constructors -----------------------------------------------------------------------
    @classmethod
    def from_rotated_rect(cls, rect: tuple[tuple[float, float], tuple[float, float], float]) -> Ellipse:
        """From OpenCV's ``((cx, cy), (width, height), angle)``."""
        (cx, cy), (w, h), angle = rect
        return cls(float(cx), float(cy), float(w), float(h), float(angle))

    @classmethod
    def fit(cls, points: np.ndarray) -> Ellipse:
        """Least-squares conic through image points (exact for the projection of a circle).

        The algebraic fit on centred, scaled coordinates (SVD of the design matrix); the
        ``width`` axis is the major one, at an angle in (−90°, 90°].
        """
        pts = np.asarray(points, float).reshape(-1, 2)
        mean = pts.mean(axis=0)
        scale = np.sqrt(np.mean(np.sum((pts - mean) ** 2, axis=1)))
        x, y = ((pts - mean) / scale).T
        design = np.column_stack([x * x, x * y, y * y, x, y, np.ones_like(x)])
        A, B, C, D, E, F = np.linalg.svd(design)[2][-1]
        x0, y0 = np.linalg.solve([[2 * A, B], [B, 2 * C]], [-D, -E])
        f0 = A * x0 * x0 + B * x0 * y0 + C * y0 * y0 + D * x0 + E * y0 + F
        evals, evecs = np.linalg.eigh(np.array([[A, B / 2], [B / 2, C]]))
        semi = np.sqrt(-f0 / evals)
        k = int(np.argmax(semi))
        angle = math.degrees(math.atan2(evecs[1, k], evecs[0, k]))
        angle = (angle + 90.0) % 180.0 - 90.0
        return cls(
            float(mean[0] + scale * x0),
            float(mean[1] + scale * y0),
            float(2 * scale * semi[k]),
            float(2 * scale * semi[1 - k]),
            angle,
        )

    @classmethod
    def fit_direct(cls, points: np.ndarray) -> Ellipse:
        """OpenCV's direct least-squares fit (``cv2.fitEllipseDirect``), at least 5 points."""
        return cls.from_rotated_rect(cv2.fitEllipseDirect(np.asarray(points, np.float32).reshape(-1, 2)))

    @classmethod
    def ransac(
        cls,
        points: np.ndarray,
        *,
        threshold_px: float,
        iterations: int,
        rng: np.random.Generator,
        max_points: int | None = None,
        accept: Callable[[Ellipse], bool] = lambda e: True,
        refits: int = 3,
        confidence: float = 0.999,
    ) -> tuple[Ellipse, np.ndarray] | None:
        """A robust ellipse through ``points`` among outliers, and its inliers.

        RANSAC over 5-point direct fits scored by the number of points within ``threshold_px``
        (radially) of the candidate, stopping early once ``confidence`` of having drawn one
        all-inlier sample is reached; candidates ``accept`` refuses are skipped (plausibility: a
        lid line or a lash arc must not win). The best candidate is refitted on its inliers
        among all points ``refits`` times. Scoring uses at most ``max_points`` points (a random
        subset), the refit all of them. ``None`` when nothing acceptable has 5 inliers.
        """
        pts = np.asarray(points, float).reshape(-1, 2)
        if len(pts) < 5:
            return None
        scored = pts if max_points is None or len(pts) <= max_points else pts[rng.choice(len(pts), max_points, replace=False)]
        pts32 = scored.astype(np.float32)
        best: Ellipse | None = None
        best_count, needed, iteration = 0, iterations, 0
        while iteration < min(needed, iterations):
            iteration += 1
            try:
                candidate = cls.from_rotated_rect(cv2.fitEllipseDirect(pts32[rng.choice(len(scored), 5, replace=False)]))
            except cv2.error:
                continue
            if not candidate.is_finite() or not accept(candidate):
                continue
            count = int((candidate.radial_distance(scored) < threshold_px).sum())
            if count > best_count:
                best_count, best = count, candidate
                needed = _ransac_trials(count / len(scored), confidence)
        if best is None or best_count < 5:
            return None
        ellipse, fitted_on = best, None
        inliers = ellipse.radial_distance(pts) < threshold_px
        for _ in range(refits):
            if inliers.sum() < 5 or (fitted_on is not None and np.array_equal(inliers, fitted_on)):
                break  # too few to refit, or the same inliers again: the same fit
            ellipse, fitted_on = cls.fit_direct(pts[inliers]), inliers
            inliers = ellipse.radial_distance(pts) < threshold_px
        if not ellipse.is_finite() or not accept(ellipse):
            return None
        return ellipse, pts[inliers]


def _ransac_trials(inlier_ratio: float, confidence: float) -> int:
    """RANSAC trials for ``confidence`` of drawing one all-inlier 5-point sample."""
    p_good = inlier_ratio**5
    if p_good >= 1.0:
        return 1
    return math.ceil(math.log(1.0 - confidence) / math.log(1.0 - p_good)) if p_good > 0 else 1 << 30
