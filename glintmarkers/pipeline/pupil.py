"""Pupil detection: our own classical coarse-to-fine detector (no PuRe/ElSe/ExCuSe code).

1. **Coarse**: on a frame downscaled to ~320 px wide (clipped at its median so glints and
   bright skin weigh nothing), a centre–surround box filter at a few radii finds the darkest
   disc with a brighter surround. Its inner and ring means estimate the pupil and iris levels,
   and the dark blob's outline on the coarse image its size.
   When the previous frame found a pupil, its region seeds the search and the coarse step is
   skipped.
2. **Glint removal**: in the full-resolution region, pixels brighter than the midpoint between
   the iris level and white are dilated and inpainted (``cv2.inpaint``) before thresholding.
3. **Blob**: threshold midway between the pupil and iris levels, keep the dark component at the
   seed, fill its holes; its contour gives a first ellipse.
4. **Edges**: Canny on the inpainted, smoothed region; keep edge pixels near the first ellipse
   whose gradient points outward, drop those next to a glint and those whose outside is much
   brighter than the iris (eyelid skin).
5. **Fit**: RANSAC over the edge points (5-point ellipses, radial distance), then a least-squares
   refit on the inliers.
6. **Confidence**: the fraction of the outline where the outside is clearly brighter than the
   inside (outline contrast), averaged with the fraction of the outline the inliers cover.
   Below the threshold (0.6: less than about 60 % of the outline seen) the frame is a blink.

Examples
--------
>>> import numpy as np, cv2
>>> frame = np.full((240, 320), 120, np.uint8)
>>> _ = cv2.circle(frame, (160, 120), 60, 90, -1)          # iris
>>> _ = cv2.ellipse(frame, ((150.0, 118.0), (44.0, 36.0), 20.0), 22, -1)
>>> pupil = PupilDetector().detect(frame)
>>> [round(v) for v in pupil.centre], pupil.blink
([150, 118], False)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np

from glintmarkers.ellipse import Ellipse
from glintmarkers.errors import GlintError
from glintmarkers.params import Params, setting
from glintmarkers.pipeline.results import Pupil

Roi = tuple[int, int, int, int]


@dataclass(frozen=True)
class PupilParams(Params):
    """Settings of the pupil detector.

    Radii are fractions of the frame width, so the defaults suit any resolution with the eye
    filling most of the frame (the paper's 4K rig and 640×480 eye cameras alike).
    """

    title: ClassVar[str] = "The pupil stage (`glintmarkers.pipeline.pupil`)."

    coarse_width: int = setting(
        320,
        "px",
        "Width of the downscaled copy the coarse dark-disc search runs on: wide enough to resolve a 2 mm pupil, small enough to take well under a millisecond.",
    )
    min_radius: float = setting(
        0.02, "frame widths", "Smallest pupil radius the coarse search tries (a constricted pupil filling little of the frame)."
    )
    max_radius: float = setting(
        0.15, "frame widths", "Largest pupil radius the coarse search tries (a dilated pupil close to the camera)."
    )
    radius_steps: int = setting(7, "", "Radii tried between the two, geometrically spaced.")
    min_contrast: float = setting(
        12.0,
        "DN",
        "Least surround-minus-inside brightness of a coarse candidate; real pupils are 60+ DN darker than the iris, shadows are not.",
    )
    roi_margin: float = setting(
        2.0, "pupil radii", "Half-size of the full-resolution region around an unseeded (coarse) estimate."
    )
    seeded_margin: float = setting(
        1.4, "pupil radii", "Half-size of the region around the previous frame's pupil (the eye moves little between frames)."
    )
    edge_band: float = setting(
        0.25, "fraction of the radius", "Edge pixels farther than this from the first (blob) ellipse are not pupil outline."
    )
    ransac_iterations: int = setting(
        80, "", "Most 5-point RANSAC samples per frame (fewer when the inlier ratio allows early stopping)."
    )
    ransac_points: int = setting(400, "", "Edge points a RANSAC candidate is scored on (a random subset: the refit uses all).")
    ransac_seed: int = setting(0, "", "Seed of the RANSAC sampling, so a frame always gives the same ellipse.")
    inlier_px: float = setting(
        1.5, "px", "Radial distance within which an edge point supports a candidate (at least 1 % of the minor axis)."
    )
    lid_margin: float = setting(
        0.6, "pupil–iris contrasts", "An edge whose outside is brighter than iris + this × contrast is eyelid skin, not iris."
    )
    blink_threshold: float = setting(
        0.6, "", "Confidence below which the frame is a blink: less than about 60 % of the outline seen."
    )


@dataclass(frozen=True)
class _Seed:
    """Where to look at full resolution and the intensity levels found there."""

    cx: float
    cy: float
    radius: float
    pupil_level: float
    iris_level: float


class PupilDetector:
    """Detects the pupil frame by frame; remembers the last good region to seed the next frame."""

    def __init__(self, params: PupilParams | None = None):
        self.params = params or PupilParams()
        self._previous: _Seed | None = None

    def reset(self) -> None:
        """Forget the previous frame (a new stream, or a cut)."""
        self._previous = None

    def detect(self, frame: np.ndarray) -> Pupil:
        """Find the pupil in a grey (or BGR) frame; see the module docstring for the steps."""
        grey = to_grey(frame)
        result = None
        if self._previous is not None:
            result = detect_in_region(grey, self._previous, self.params, self.params.seeded_margin)
            if result.blink:
                result = None
        if result is None:
            seed = coarse_search(grey, self.params)
            result = (
                Pupil(None, 0.0, True) if seed is None else detect_in_region(grey, seed, self.params, self.params.seeded_margin)
            )
            if result.blink and seed is not None:  # the coarse outline misled the region: try the wide one
                wide = detect_in_region(grey, seed, self.params, self.params.roi_margin)
                result = wide if not wide.blink else result
        self._previous = None if result.blink or result.ellipse is None else _seed_from(result)
        return result


def to_grey(frame: np.ndarray) -> np.ndarray:
    """An 8-bit single-channel copy or view of ``frame``.

    Grey passes through; BGR and BGRA are converted; grey + alpha (2 channels) keeps the grey;
    16-bit frames (a 16-bit PNG of the simulator, ``simulate --bit-depth 16 --frames``) are
    scaled to 8 bits by dropping the low byte (``>> 8``), not clipped; other types are clipped
    to 0–255. Any other shape raises :class:`~glintmarkers.errors.GlintError`.

    Examples
    --------
    >>> to_grey(np.full((2, 2), 0x8040, np.uint16))[0, 0]
    np.uint8(128)
    >>> to_grey(np.zeros((2, 2, 4), np.uint8)).shape
    (2, 2)
    """
    if frame.ndim == 3:
        channels = frame.shape[2]
        if channels in (1, 2):  # grey, grey + alpha
            frame = np.ascontiguousarray(frame[:, :, 0])
        elif channels == 3:
            frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        elif channels == 4:
            frame = cv2.cvtColor(frame, cv2.COLOR_BGRA2GRAY)
        else:
            raise GlintError(f"frame: expected 1–4 channels, got {channels}")
    elif frame.ndim != 2:
        raise GlintError(f"frame: expected a 2-D grey or 3-D colour image, got shape {frame.shape}")
    if frame.dtype == np.uint16:
        frame = (frame >> 8).astype(np.uint8)
    elif frame.dtype != np.uint8:
        frame = np.clip(frame, 0, 255).astype(np.uint8)
    return frame


def _seed_from(pupil: Pupil) -> _Seed:
    e = pupil.ellipse
    return _Seed(e.cx, e.cy, e.major / 2.0, pupil.pupil_level, pupil.iris_level)


# ---- 1. coarse search ---------------------------------------------------------------------------
def coarse_search(grey: np.ndarray, params: PupilParams) -> _Seed | None:
    """The darkest disc with a brighter surround, on a downscaled copy of the frame.

    Returns ``None`` when no candidate has a surround at least ``min_contrast`` DN brighter
    (a closed eye).
    """
    h, w = grey.shape
    scale = min(1.0, params.coarse_width / w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    # Nearest-neighbour sampling is enough: the box filters below average hundreds of samples.
    small = cv2.resize(grey, size, interpolation=cv2.INTER_NEAREST if scale < 0.5 else cv2.INTER_AREA)
    small = np.minimum(small, np.median(small)).astype(np.float32)
    sw = small.shape[1]
    radii = np.geomspace(params.min_radius * sw, params.max_radius * sw, params.radius_steps)
    best = None
    for r in np.maximum(radii, 1.0):
        inner_k = 2 * round(r) + 1
        outer_k = 2 * inner_k + 1
        inner = cv2.blur(small, (inner_k, inner_k), borderType=cv2.BORDER_REFLECT)
        outer = cv2.blur(small, (outer_k, outer_k), borderType=cv2.BORDER_REFLECT)
        ring = (outer * outer_k**2 - inner * inner_k**2) / (outer_k**2 - inner_k**2)
        response = ring - inner
        y, x = np.unravel_index(int(np.argmax(response)), response.shape)
        score = float(response[y, x])
        if best is None or score > best[0]:
            best = (score, x, y, float(r), float(inner[y, x]), float(ring[y, x]))
    score, x, y, r, pupil_level, iris_level = best
    if score < params.min_contrast:
        return None
    cx, cy, r = _coarse_blob(small, (x, y), r, 0.5 * (pupil_level + iris_level))
    return _Seed((cx + 0.5) / scale - 0.5, (cy + 0.5) / scale - 0.5, (r + 1.0) / scale, pupil_level, iris_level)


def _coarse_blob(small: np.ndarray, xy: tuple[int, int], radius: float, threshold: float) -> tuple[float, float, float]:
    """Centre and radius of the dark blob at ``xy`` in the coarse image (the box search's if none).

    The box filter finds *where* the pupil is; its outline on the coarse image tells how big it
    is, so the full-resolution region can be as tight as a tracked one.
    """
    contour = dark_blob(small.astype(np.uint8), xy, threshold)
    if contour is None:
        return float(xy[0]), float(xy[1]), radius
    (cx, cy), (w, h), _ = cv2.minAreaRect(contour.astype(np.float32))
    if max(w, h) < 2 or math.hypot(cx - xy[0], cy - xy[1]) > 2 * radius:
        return float(xy[0]), float(xy[1]), radius
    return float(cx), float(cy), 0.5 * max(w, h)


# ---- 2–6. the full-resolution region ------------------------------------------------------------
def region_of(seed: _Seed, shape: tuple[int, int], margin: float) -> Roi:
    """The full-resolution box around a seed, clipped to the frame."""
    half = margin * seed.radius + 4
    h, w = shape
    x0, y0 = max(0, int(seed.cx - half)), max(0, int(seed.cy - half))
    x1, y1 = min(w, int(seed.cx + half) + 1), min(h, int(seed.cy + half) + 1)
    return x0, y0, x1, y1


def detect_in_region(grey: np.ndarray, seed: _Seed, params: PupilParams, margin: float | None = None) -> Pupil:
    """Steps 2–6 in the region around ``seed`` (half-size ``margin`` × the seed's radius)."""
    roi = region_of(seed, grey.shape, params.roi_margin if margin is None else margin)
    x0, y0, x1, y1 = roi
    patch = grey[y0:y1, x0:x1]
    if patch.size == 0:
        return Pupil(None, 0.0, True, roi)
    levels = _refine_levels(patch, seed)
    if levels is None:
        return Pupil(None, 0.0, True, roi)
    pupil_level, iris_level = levels
    clean, glint_mask = remove_glints(patch, iris_level)
    blob = dark_blob(clean, (seed.cx - x0, seed.cy - y0), 0.5 * (pupil_level + iris_level))
    if blob is None:
        return Pupil(None, 0.0, True, roi, pupil_level, iris_level)
    first = _ellipse_from_contour(blob)
    if first is None:
        return Pupil(None, 0.0, True, roi, pupil_level, iris_level)
    points = outline_points(clean, glint_mask, first, iris_level, pupil_level, params)
    fitted = ransac_ellipse(points, first, params) if len(points) >= 5 else None
    ellipse, inliers = fitted if fitted is not None else (first, np.empty((0, 2)))
    confidence = outline_confidence(clean, ellipse, inliers, pupil_level, iris_level)
    return Pupil(ellipse.shifted(x0, y0), confidence, confidence < params.blink_threshold, roi, pupil_level, iris_level)


def _refine_levels(patch: np.ndarray, seed: _Seed) -> tuple[float, float] | None:
    """Pupil and iris levels: the region's 5th percentile (+2 DN) and the seed's surround level.

    The coarse inner mean mixes pupil and iris at the border; the darkest pixels of the
    full-resolution region are the pupil itself (capped at the coarse inner mean).
    """
    histogram = np.cumsum(cv2.calcHist([patch], [0], None, [256], [0, 256]).ravel())
    pupil_level = float(np.searchsorted(histogram, 0.05 * histogram[-1])) + 2.0
    pupil_level = min(pupil_level, seed.pupil_level)
    iris_level = seed.iris_level
    if iris_level - pupil_level < 8.0:
        return None
    return pupil_level, iris_level


def remove_glints(patch: np.ndarray, iris_level: float) -> tuple[np.ndarray, np.ndarray]:
    """Inpaint the glints of a region; returns the cleaned region and the (dilated) glint mask."""
    threshold = 0.5 * (iris_level + 255.0)
    mask = (patch > threshold).astype(np.uint8)
    if not mask.any():
        return patch, mask.astype(bool)
    mask = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)))
    x, y, w, h = cv2.boundingRect(mask)
    pad = 6  # inpainting reads a few pixels around the mask; the rest of the region is untouched
    x0, y0 = max(0, x - pad), max(0, y - pad)
    x1, y1 = min(patch.shape[1], x + w + pad), min(patch.shape[0], y + h + pad)
    clean = patch.copy()
    clean[y0:y1, x0:x1] = cv2.inpaint(patch[y0:y1, x0:x1], mask[y0:y1, x0:x1], 3, cv2.INPAINT_TELEA)
    return clean, mask.astype(bool)


def dark_blob(clean: np.ndarray, seed_xy: tuple[float, float], threshold: float) -> np.ndarray | None:
    """The filled outer contour (``(n, 2)`` points) of the dark component nearest the seed."""
    dark = (clean < threshold).astype(np.uint8)
    dark = cv2.morphologyEx(dark, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3)))
    contours, _ = cv2.findContours(dark, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    sx, sy = seed_xy

    def rank(contour: np.ndarray) -> tuple[int, float]:
        inside = cv2.pointPolygonTest(contour, (float(sx), float(sy)), True)
        return (1 if inside >= 0 else 0, inside if inside >= 0 else cv2.contourArea(contour) + inside)

    contour = max(contours, key=rank)
    return contour.reshape(-1, 2) if len(contour) >= 5 else None


def _ellipse_from_contour(points: np.ndarray) -> Ellipse | None:
    hull = cv2.convexHull(points.astype(np.float32))
    if len(hull) < 5:
        return None
    ellipse = Ellipse.from_rotated_rect(cv2.fitEllipse(hull))
    return ellipse if ellipse.minor > 2 else None


def outline_points(
    clean: np.ndarray,
    glint_mask: np.ndarray,
    first: Ellipse,
    iris_level: float,
    pupil_level: float,
    params: PupilParams,
) -> np.ndarray:
    """Edge pixels that can be the pupil's outline, with sub-pixel positions along the gradient.

    Kept: Canny edges within ``edge_band`` (relative radius) of the first ellipse, whose
    gradient points outward (dark inside), not next to a glint, and whose outside is not far
    brighter than the iris (an eyelid crossing the pupil).
    """
    sigma = max(1.0, first.minor / 120.0)
    size = 2 * math.ceil(2.5 * sigma) + 1
    smooth = cv2.GaussianBlur(clean, (size, size), sigma)
    contrast = iris_level - pupil_level
    edges = cv2.Canny(smooth, 0.2 * contrast, 0.4 * contrast, L2gradient=True)
    found = cv2.findNonZero(edges)
    if found is None:
        return np.empty((0, 2))
    found = found.reshape(-1, 2)
    xs, ys = found[:, 0], found[:, 1]
    pts = found.astype(float)
    rel = first.normalised_radius(pts)
    keep = np.abs(rel - 1.0) < params.edge_band
    keep &= ~cv2.dilate(glint_mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)[ys, xs]
    pts, xs, ys = pts[keep], xs[keep], ys[keep]
    smooth_f = smooth.astype(np.float32)
    h, w = smooth_f.shape
    gx = smooth_f[ys, np.minimum(xs + 1, w - 1)] - smooth_f[ys, np.maximum(xs - 1, 0)]
    gy = smooth_f[np.minimum(ys + 1, h - 1), xs] - smooth_f[np.maximum(ys - 1, 0), xs]
    radial = pts - first.centre
    radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-9)
    gnorm = np.hypot(gx, gy) + 1e-9
    outward = (gx * radial[:, 0] + gy * radial[:, 1]) / gnorm > 0.5
    step = 2.5 * sigma + 1.0
    outside = _sample(smooth_f, pts + radial * step)
    not_lid = outside < iris_level + params.lid_margin * contrast
    keep = outward & not_lid
    pts = pts[keep]
    direction = np.column_stack([gx[keep], gy[keep]]) / gnorm[keep, None]
    return _subpixel_along(smooth_f, pts, direction)


def _sample(image: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``image`` at ``(n, 2)`` points (clamped at the border).

    The points are laid out as rows of 1024 for ``cv2.remap``, whose maps must stay below
    32767 rows.
    """
    n = len(pts)
    if n == 0:
        return np.empty(0, np.float32)
    width = 1024
    padded = np.zeros((-(-n // width) * width, 2), np.float32)
    padded[:n] = pts
    maps = padded.reshape(-1, width, 2)
    return cv2.remap(image, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()[:n]


def _subpixel_along(image: np.ndarray, pts: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Move each edge pixel to the peak of the gradient magnitude along its gradient (parabola)."""
    if len(pts) == 0:
        return pts
    samples = np.stack([_sample(image, pts + k * direction) for k in (-2.0, -1.0, 0.0, 1.0, 2.0)], axis=1)
    slope = np.diff(samples, axis=1)  # at offsets -1.5, -0.5, 0.5, 1.5
    g_m, g_0, g_p = slope[:, 0] + slope[:, 1], slope[:, 1] + slope[:, 2], slope[:, 2] + slope[:, 3]
    denom = g_m - 2.0 * g_0 + g_p
    offset = np.where(np.abs(denom) > 1e-6, 0.5 * (g_m - g_p) / np.where(denom == 0, 1.0, denom), 0.0)
    offset = np.clip(offset, -1.0, 1.0)
    return pts + offset[:, None] * direction


def ransac_ellipse(points: np.ndarray, first: Ellipse, params: PupilParams) -> tuple[Ellipse, np.ndarray] | None:
    """A robust ellipse through ``points``: RANSAC over 5-point fits, then a refit on the inliers.

    Candidate ellipses are kept only when their axes lie within a factor 1.6 of the first
    estimate, so a lid line or lash arc cannot win.
    """
    return Ellipse.ransac(
        points,
        threshold_px=max(params.inlier_px, 0.01 * first.minor),
        iterations=params.ransac_iterations,
        rng=np.random.default_rng(params.ransac_seed),
        max_points=params.ransac_points,
        accept=lambda candidate: _plausible(candidate, first),
    )


def _plausible(candidate: Ellipse, first: Ellipse) -> bool:
    if candidate.minor <= 2 or candidate.minor / candidate.major < 0.3:
        return False
    ratio = candidate.major / first.major
    offset = math.hypot(candidate.cx - first.cx, candidate.cy - first.cy)
    return 1 / 1.6 < ratio < 1.6 and offset < 0.5 * first.major


def outline_confidence(
    clean: np.ndarray, ellipse: Ellipse, inliers: np.ndarray, pupil_level: float, iris_level: float, n: int = 72
) -> float:
    """How much the fitted outline looks like a pupil border, 0–1.

    The mean of (a) the fraction of ``n`` outline directions where the image just outside is at
    least half the pupil–iris contrast brighter than just inside, and (b) the fraction of those
    directions with an edge inlier nearby.
    """
    theta = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    c, s = math.cos(math.radians(ellipse.angle)), math.sin(math.radians(ellipse.angle))
    a, b = ellipse.width / 2.0, ellipse.height / 2.0
    d = max(2.0, 0.08 * ellipse.minor)

    def ring(offset: float) -> np.ndarray:
        u, v = (a + offset) * np.cos(theta), (b + offset) * np.sin(theta)
        return np.column_stack([ellipse.cx + u * c - v * s, ellipse.cy + u * s + v * c])

    img = clean.astype(np.float32)
    inside, outside = _sample(img, ring(-d)), _sample(img, ring(d))
    contrast = float(np.mean(outside - inside > 0.5 * (iris_level - pupil_level)))
    if len(inliers) == 0:
        return 0.5 * contrast
    rel = inliers - ellipse.centre
    u = rel[:, 0] * c + rel[:, 1] * s
    v = -rel[:, 0] * s + rel[:, 1] * c
    bins = np.floor(np.mod(np.arctan2(v / b, u / a), 2.0 * math.pi) / (2.0 * math.pi) * n).astype(int)
    coverage = len(np.unique(np.clip(bins, 0, n - 1))) / n
    return 0.5 * (contrast + coverage)
