"""Glint detection inside the pupil: multi-scale DoG candidates and sub-pixel centres.

The pupil is a dark, flat background, so every marker glint is a bright spot on it. Steps, all
on the pupil's bounding box only (never the whole frame):

1. **Candidates**: Difference-of-Gaussians ``G(σ) − G(1.6σ)`` at a few scales; the per-pixel
   maximum over scales has local maxima (3×3) at glints. A candidate must lie inside the pupil
   ellipse and exceed ``k_noise`` times the robust noise (1.4826·MAD) of that response over the
   pupil, so the threshold follows the local noise, not a fixed level.
2. **Centres**: each candidate's window (half-width ≥ 3σ of its best scale) is clipped to its
   Voronoi cell (pixels nearer to it than to any other candidate); the background is the median
   of an annulus around it (ignoring pixels nearer to other candidates), and the centre is the
   background-subtracted, intensity-weighted centroid.
3. **Saturated spots**: where the peak clips, the centre comes from a Gaussian fitted (weighted
   linear least squares on the logarithm) to the unsaturated pixels only, and the brightness is
   the fitted Gaussian's volume, which the clipped sum would underestimate.

Examples
--------
>>> import numpy as np
>>> from glintmarkers.ellipse import Ellipse
>>> yy, xx = np.mgrid[0:200, 0:200]
>>> frame = 20.0 + 120.0 * np.exp(-((xx - 90.3) ** 2 + (yy - 101.6) ** 2) / 2.0)
>>> glints = detect_glints(frame.astype(np.uint8), Ellipse(100.0, 100.0, 120.0, 120.0, 0.0))
>>> [(round(g.x, 1), round(g.y, 1)) for g in glints]
[(90.3, 101.6)]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np

from glintmarkers.ellipse import Ellipse
from glintmarkers.params import Params, setting
from glintmarkers.pipeline.results import Glint, Pupil


@dataclass(frozen=True, eq=False)
class ReadableRegion:
    """Where a glint could be seen: inside the pupil ellipse, on a pupil-dark background.

    An ID cell predicted outside this region is an *erasure* (unknown), not a 0: off the pupil
    the iris hides faint glints, and a lid or lashes over the pupil hide them too. ``frame`` is
    the grey frame (not copied) and ``dark_below`` the pupil/iris threshold; without a frame
    only the ellipse counts.
    """

    ellipse: Ellipse
    frame: np.ndarray | None = None
    dark_below: float = math.inf
    inside: float = 0.98

    @classmethod
    def of_pupil(cls, grey: np.ndarray, pupil: Pupil) -> ReadableRegion:
        """The region of a detected pupil in its frame."""
        return cls(pupil.ellipse, grey, 0.5 * (pupil.pupil_level + pupil.iris_level))

    def contains(self, points: np.ndarray, radius: float) -> np.ndarray:
        """For ``(n, 2)`` pixel positions: inside the ellipse, with the median of 8 samples on a
        circle of ``radius`` around each darker than ``dark_below``."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        ok = self.ellipse.normalised_radius(pts) <= self.inside
        if self.frame is None or not ok.any():
            return ok
        angles = np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)
        ring = pts[:, None, :] + radius * np.stack([np.cos(angles), np.sin(angles)], axis=-1)[None]
        maps = ring.astype(np.float32)
        samples = cv2.remap(self.frame, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return ok & (np.median(samples.reshape(len(pts), -1), axis=1) < self.dark_below)


@dataclass(frozen=True)
class GlintParams(Params):
    """Settings of the glint detector (pixels, DN)."""

    title: ClassVar[str] = "The glint stage (`glintmarkers.pipeline.glints`)."

    sigmas: tuple[float, ...] = setting(
        (1.0, 1.6, 2.56),
        "px",
        "DoG scales G(σ) − G(1.6σ): a 1.6 progression shares blurs; they span the blurred glints of 12–30 mm patches at 2–4 m on the 4K rig.",
    )
    k_noise: float = setting(
        8.0,
        "noise σ",
        "A candidate's DoG response must exceed this many robust noise units (1.4826·MAD of the response over the pupil).",
    )
    min_response: float = setting(2.0, "DN", "Floor of that threshold, for a pupil so clean its noise estimate is near zero.")
    min_separation: float = setting(
        2.5, "px", "Maxima closer than this to a stronger one are the same spot (the flat top of a clipped glint)."
    )
    max_candidates: int = setting(
        80, "", "Most candidates kept per frame, strongest first: bounds the cost of a frame full of stray spots."
    )
    inside: float = setting(
        0.98, "pupil radii", "Candidates must lie inside the pupil ellipse shrunk by this factor (the dark, flat background)."
    )
    saturation: float = setting(
        250.0, "DN", "A peak at or above this is clipped: its centre comes from a Gaussian fitted to the unclipped pixels."
    )


def detect_glints(grey: np.ndarray, pupil: Ellipse, params: GlintParams | None = None) -> tuple[Glint, ...]:
    """All glints inside ``pupil`` in the 8-bit frame ``grey``, strongest response first."""
    params = params or GlintParams()
    box = _pupil_box(pupil, grey.shape, pad=int(math.ceil(3 * max(params.sigmas))) + 6)
    x0, y0, x1, y1 = box
    patch = grey[y0:y1, x0:x1].astype(np.float32)
    if patch.shape[0] < 5 or patch.shape[1] < 5:
        return ()
    local = Ellipse(pupil.cx - x0, pupil.cy - y0, pupil.width, pupil.height, pupil.angle)
    stack = dog_stack(patch, params.sigmas)
    response = stack.max(axis=0)
    mask = _ellipse_mask(local, patch.shape, params.inside)
    peaks = find_candidates(response, mask, params)
    if len(peaks) == 0:
        return ()
    sigma = np.asarray(params.sigmas, np.float32)[np.argmax(stack[:, peaks[:, 1], peaks[:, 0]], axis=0)]
    glints = refine_centres(patch, peaks, sigma, params)
    inside = local.normalised_radius([(g.x, g.y) for g in glints]) < 1.0
    return tuple(
        Glint(g.x + x0, g.y + y0, g.brightness, g.area, g.peak, g.scale, g.saturated) for g, keep in zip(glints, inside) if keep
    )


def _pupil_box(pupil: Ellipse, shape: tuple[int, int], pad: int) -> tuple[int, int, int, int]:
    """The bounding box of the (rotated) pupil ellipse plus ``pad``, clipped to the frame."""
    c, s = math.cos(math.radians(pupil.angle)), math.sin(math.radians(pupil.angle))
    a, b = pupil.width / 2.0, pupil.height / 2.0
    half_x, half_y = math.hypot(a * c, b * s) + pad, math.hypot(a * s, b * c) + pad
    h, w = shape
    return (
        max(0, int(pupil.cx - half_x)),
        max(0, int(pupil.cy - half_y)),
        min(w, int(pupil.cx + half_x) + 1),
        min(h, int(pupil.cy + half_y) + 1),
    )


def _ellipse_mask(ellipse: Ellipse, shape: tuple[int, int], inside: float) -> np.ndarray:
    mask = np.zeros(shape, np.uint8)
    axes = (max(1, int(ellipse.width * inside / 2.0)), max(1, int(ellipse.height * inside / 2.0)))
    cv2.ellipse(mask, (int(round(ellipse.cx)), int(round(ellipse.cy))), axes, ellipse.angle, 0, 360, 1, -1)
    return mask.astype(bool)


def dog_stack(patch: np.ndarray, sigmas: tuple[float, ...]) -> np.ndarray:
    """``G(σ) − G(1.6σ)`` for every σ, shape ``(len(sigmas), h, w)``.

    Blurs are shared between scales when the σ form a 1.6 progression (the default 1, 1.6,
    2.56 needs four blurs, not six).
    """
    levels = sorted({round(v, 6) for s in sigmas for v in (s, 1.6 * s)})
    blurred = {v: cv2.GaussianBlur(patch, (2 * math.ceil(3 * v) + 1,) * 2, v) for v in levels}
    return np.stack([blurred[round(s, 6)] - blurred[round(1.6 * s, 6)] for s in sigmas])


def find_candidates(response: np.ndarray, mask: np.ndarray, params: GlintParams) -> np.ndarray:
    """Local maxima of ``response`` inside ``mask`` above the noise threshold, as ``(n, 2)`` (x, y).

    Maxima closer than ``min_separation`` to a stronger one (the flat top of a clipped spot) are
    dropped; at most ``max_candidates`` strongest are kept.
    """
    values = response[mask][::3]  # every third pixel estimates the noise as well, at a third of the cost
    if values.size == 0:
        return np.empty((0, 2), int)
    noise = 1.4826 * float(np.median(np.abs(values - np.median(values))))
    threshold = max(params.min_response, params.k_noise * noise)
    peaks = (response >= cv2.dilate(response, np.ones((3, 3), np.uint8))) & mask & (response > threshold)
    ys, xs = np.nonzero(peaks)
    order = np.argsort(-response[ys, xs], kind="stable")
    xy = np.column_stack([xs[order], ys[order]])
    return _suppress_close(xy, params.min_separation)[: params.max_candidates]


def _suppress_close(xy: np.ndarray, radius: float) -> np.ndarray:
    """Greedy non-maximum suppression over candidates already sorted strongest first."""
    if len(xy) <= 1:
        return xy
    d2 = np.sum((xy[:, None, :] - xy[None, :, :]) ** 2, axis=-1)
    close = d2 < radius * radius
    keep = np.ones(len(xy), bool)
    for i in range(len(xy)):  # over candidates (a few dozen), not pixels
        if keep[i]:
            keep[i + 1 :] &= ~close[i, i + 1 :]
    return xy[keep]


def refine_centres(patch: np.ndarray, peaks: np.ndarray, sigma: np.ndarray, params: GlintParams) -> list[Glint]:
    """Sub-pixel centres, brightness and area for every candidate, vectorised over candidates."""
    half = int(max(3, math.ceil(3.0 * float(sigma.max()))))
    offsets = np.arange(-half, half + 1)
    ox, oy = np.meshgrid(offsets, offsets)
    px = peaks[:, 0, None, None] + ox[None]
    py = peaks[:, 1, None, None] + oy[None]
    h, w = patch.shape
    valid = (px >= 0) & (px < w) & (py >= 0) & (py < h)
    values = patch[np.clip(py, 0, h - 1), np.clip(px, 0, w - 1)]
    own = (px - peaks[:, 0, None, None]) ** 2 + (py - peaks[:, 1, None, None]) ** 2
    nearest_other = _nearest_other_sq(px, py, peaks)
    voronoi = valid & (own <= nearest_other)
    window = voronoi & (own <= (half + 0.5) ** 2)
    ring = valid & (own > (half + 0.5) ** 2) & (nearest_other > (half + 0.5) ** 2)
    background = _ring_median(values, ring)
    signal = np.where(window, np.maximum(values - background[:, None, None], 0.0), 0.0)
    total = signal.sum(axis=(1, 2))
    safe = np.where(total > 0, total, 1.0)
    cx = peaks[:, 0] + (signal * ox[None]).sum(axis=(1, 2)) / safe
    cy = peaks[:, 1] + (signal * oy[None]).sum(axis=(1, 2)) / safe
    peak = np.where(window, values, 0.0).max(axis=(1, 2))
    area = (window & (values - background[:, None, None] > 0.5 * (peak - background)[:, None, None])).sum(axis=(1, 2))
    dx, dy, volume, fitted = fit_gaussians_masked(values, window, background, params.saturation, ox, oy)
    fitted &= peak >= params.saturation
    cx = np.where(fitted, peaks[:, 0] + dx, cx)
    cy = np.where(fitted, peaks[:, 1] + dy, cy)
    brightness = np.where(fitted, np.maximum(total, volume), total)
    return [
        Glint(float(cx[i]), float(cy[i]), float(brightness[i]), float(area[i]), float(peak[i]), float(sigma[i]), bool(fitted[i]))
        for i in range(len(peaks))
    ]


def _ring_median(values: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Median of each candidate's annulus; where crowding leaves no annulus, its window's 10th percentile.

    One sort per candidate with the pixels outside the annulus pushed to the end (``np.nanmedian``
    on these small rows goes through masked arrays and costs several times more); the median of
    an even count is the mean of the two middle values, as ``np.median``'s.
    """
    n = len(values)
    flat = np.sort(np.where(ring, values, np.inf).reshape(n, -1), axis=1)
    count = ring.reshape(n, -1).sum(axis=1)
    rows = np.arange(n)
    low, high = flat[rows, np.maximum(count - 1, 0) // 2], flat[rows, np.maximum(count, 1) // 2]
    median = 0.5 * (low + high)
    empty = count == 0
    if empty.any():
        median[empty] = np.percentile(values[empty], 10, axis=(1, 2))
    return median


def _nearest_other_sq(px: np.ndarray, py: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """For every window pixel of every candidate, the squared distance to the nearest *other* candidate.

    Only the candidates that can matter are compared: a pixel of a square window of half-width
    ``h`` is within ``√2·h`` of its own candidate, so another candidate more than ``2√2·h`` away
    is farther from it than the window's corners (and than its ring, ``h + ½``), the limits this
    distance is compared with; those get infinity. The cost grows with the crowding, not with
    the square of the candidate count.
    """
    n = len(peaks)
    if n == 1:
        return np.full(px.shape, np.inf)
    half = float(px[0].max() - peaks[0, 0])
    centre = peaks.astype(float)
    apart = np.sum((centre[:, None, :] - centre[None, :, :]) ** 2, axis=-1)
    np.fill_diagonal(apart, np.inf)
    reach = 8.0 * half * half + 1.0  # (2√2·h)², plus a pixel for the ring's half-pixel margin
    count = int(max(1, (apart <= reach).sum(axis=1).max()))
    near = np.argsort(apart, axis=1, kind="stable")[:, :count]  # (n, k) the k nearest others
    dx = px[:, None] - peaks[near][:, :, 0, None, None]
    dy = py[:, None] - peaks[near][:, :, 1, None, None]
    d2 = (dx * dx + dy * dy).astype(float)
    d2[~(np.take_along_axis(apart, near, axis=1) <= reach)] = np.inf
    return d2.min(axis=1)


def fit_gaussians_masked(
    values: np.ndarray,
    window: np.ndarray,
    background: np.ndarray,
    saturation: float,
    ox: np.ndarray,
    oy: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fit ``A·exp(−r²/2s²)`` to the unsaturated pixels of every candidate's window at once.

    A weighted linear least-squares fit of ``ln(I − b) = c0 + c1·x + c2·y + c3·(x² + y²)``
    (weights ``(I − b)²``, which undo the logarithm's noise amplification) over window pixels
    above 5 % of the clip level and below it; ``ox``/``oy`` are the window offsets from the peak
    pixel. Batched over candidates: one 4×4 normal system each. Returns the centre offsets, the
    Gaussian's volume ``2π·A·s²`` and whether the fit is a peak inside the window.
    """
    level = values - background[:, None, None]
    top = (saturation - background)[:, None, None]
    use = window & (values < saturation) & (level > 0.05 * top)
    weight = np.where(use, level, 0.0) ** 2
    log_level = np.log(np.where(use, level, 1.0))
    basis = np.stack([np.ones_like(ox), ox, oy, ox * ox + oy * oy]).astype(float)  # (4, k, k)
    normal = np.einsum("nij,aij,bij->nab", weight, basis, basis)
    rhs = np.einsum("nij,aij,nij->na", weight, basis, log_level)
    ok = use.sum(axis=(1, 2)) >= 6
    safe = np.where(ok[:, None, None], normal, np.eye(4))
    ok &= np.abs(np.linalg.det(safe)) > 1e-9
    coef = np.linalg.solve(np.where(ok[:, None, None], safe, np.eye(4)), np.where(ok[:, None], rhs, 0.0)[..., None])[..., 0]
    c0, c1, c2, c3 = coef.T
    ok &= c3 < 0
    c3 = np.where(ok, c3, -1.0)
    x0, y0 = -c1 / (2 * c3), -c2 / (2 * c3)
    half = ox.max()
    ok &= (np.abs(x0) <= half) & (np.abs(y0) <= half)
    s2 = -1.0 / (2 * c3)
    volume = 2 * np.pi * np.exp(np.clip(c0 - c3 * (x0 * x0 + y0 * y0), -50, 50)) * s2
    return x0, y0, volume, ok
