"""Pupil detection: our own classical coarse-to-fine detector (no PuRe/ElSe/ExCuSe code).

1. **Coarse**: on a frame downscaled to ~320 px wide (clipped at its median so glints and
   bright skin weigh nothing; a flat letterbox along its edges left out), a centre–surround
   box filter at a few radii finds the darkest disc with a brighter surround. Its inner and ring means estimate the pupil and iris levels,
   and the dark blob's outline on the coarse image its size.
   When the previous frame found a pupil, its region (moved by the pupil's last displacement)
   seeds the search and the coarse step is skipped: the pupil is *tracked*.
2. **Working scale**: the full-resolution region around the seed is reduced by a whole factor
   (area averaging) so the pupil's radius is about ``work_radius`` pixels. Every later step runs
   on that working image, so a 4K frame costs what a 640×480 one does and every setting below
   that is in *working pixels* means the same thing at any resolution.
3. **Glint removal**: pixels brighter than ``glint_level`` of the way from the iris level to
   white (found at full resolution, so a small glint is not averaged away) are dilated and
   filled from their surroundings before thresholding; a bright region larger than half the
   pupil is overexposed skin, not a glint, and stays as it is.
4. **Blob**: threshold between the pupil and iris levels, keep the dark component at the seed;
   its outer contour gives a first ellipse. A blob that fills little of its hull (a lid's
   shadow joined to it) is also opened wider; steps 5–8 then run from both first ellipses and
   the more confident outline wins.
5. **Edges**: Canny on the inpainted, smoothed region; keep edge pixels near the first ellipse
   whose gradient points outward, drop those next to a glint and those whose outside is much
   brighter than the iris (eyelid skin); move each to the gradient peak along its gradient.
   Points whose measurement reads a filled glint and whose outside is not iris (a fill's rim,
   a glint's halo) are marked imprecise.
6. **Fit**: a direct fit when the precise edge points agree; else RANSAC over them (5-point
   ellipses, radial distance), then a least-squares refit on the inliers.
7. **Confidence**: the fraction of the outline where the outside is clearly brighter than the
   inside (outline contrast), averaged with the fraction of the outline covered by edge points
   (precise or not) within the inlier distance of the fit. Below ``blink_threshold`` (less
   than about 60 % of the outline seen) the frame is a blink.
8. **Placement**: when RANSAC's consensus is partial, the first ellipse refitted on its inliers
   replaces it if more points support that; then the fit is refitted on the points within
   ``refit_sigmas`` robust σ of it, which leaves out the edges a glint's skirt pushes outward.
   These place the pupil; the confidence above judges it.

Every number the steps use is a field of :class:`PupilParams` (``docs/parameters.md``).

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

import functools
import math
from collections.abc import Callable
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

    Resolution independent: the coarse search's radii are fractions of the frame width, region
    sizes are pupil radii, and the fine steps run on a working image in which the pupil's
    radius is about ``work_radius`` pixels whatever the camera, so their pixel settings
    (*working px*) keep their meaning from 640×480 eye cameras to the paper's 4K rig and 8K.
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
    flat_span: float = setting(
        8.0,
        "DN",
        "A row or column at the frame's edge whose coarse values (5th to 95th percentile) span no more than this is padding "
        "(the letterbox of an analog capture), not image: the coarse search leaves it out, with the two lines next to it.",
    )
    min_contrast: float = setting(
        12.0,
        "DN",
        "Least surround-minus-inside brightness of a coarse candidate; real pupils are 60+ DN darker than the iris, shadows are not.",
    )
    coarse_outline_pad: float = setting(
        1.0, "coarse px", "Added to the radius of the dark blob's outline on the coarse image (its border pixels are half pupil)."
    )
    coarse_max_shift: float = setting(
        2.0,
        "coarse radii",
        "A coarse blob centred farther than this from the box filter's best disc is another dark region: the disc is used instead.",
    )
    roi_margin: float = setting(
        2.0, "pupil radii", "Half-size of the full-resolution region around an unseeded (coarse) estimate."
    )
    seeded_margin: float = setting(
        1.4, "pupil radii", "Half-size of the region around the previous frame's pupil (the eye moves little between frames)."
    )
    predict_motion: bool = setting(
        True,
        "",
        "Centre the tracked region where the pupil's last frame-to-frame displacement takes it (constant velocity), so a moving eye stays inside it.",
    )
    work_radius: float = setting(
        32.0,
        "working px",
        "Pupil radius the fine steps run at: a region with a larger pupil is reduced by the whole factor that keeps "
        "its radius at or above this, so the cost does not grow with the camera's resolution.",
    )
    dark_percentile: float = setting(
        5.0, "%", "The pupil level is this percentile of the region (the pupil's own pixels), plus the offset below."
    )
    dark_offset: float = setting(2.0, "DN", "Added to that percentile: the pupil's noise above its darkest pixels.")
    min_level_gap: float = setting(
        8.0, "DN", "Least iris-minus-pupil level of a region: below it nothing pupil-like is there (a closed eye)."
    )
    glint_level: float = setting(
        0.5, "", "Pixels brighter than this fraction of the way from the iris level to white are glints, inpainted away."
    )
    glint_margin: int = setting(
        2, "working px", "The glint mask is grown by this radius before inpainting (a glint's blurred rim is bright too)."
    )
    fill_radius: float = setting(
        4.0,
        "working px",
        "A glint pixel is filled with the mean of the unmasked pixels this close (farther, doubling, where a large glint leaves none).",
    )
    blob_level: float = setting(
        0.5, "", "The dark blob is thresholded this fraction of the way from the pupil level to the iris level."
    )
    blob_opening: int = setting(
        3, "working px", "Size of the morphological opening that cuts thin dark links (lashes) from the blob."
    )
    min_solidity: float = setting(
        0.9,
        "",
        "A dark blob filling less of its convex hull than this has a dark spur (a lid's shadow, lashes) joined to the pupil: "
        "it is opened again, wider (below). Pupils, whole or cut by a lid, fill 0.95 or more.",
    )
    spur_opening: float = setting(
        0.2,
        "minor axes",
        "Size of that wider opening, relative to the minor axis of the spurred blob's ellipse: it cuts spurs narrower than "
        "this and leaves a pupil, whose curvature radius is larger, whole.",
    )
    spur_max_area: float = setting(
        0.25,
        "",
        "Most of the blob's area that cut may remove, and the cut blob must then fill ``min_solidity`` of its hull: "
        "otherwise the blob was no pupil with a spur but a closed eye's lash line or crease, and it stays as it was.",
    )
    max_glint_area: float = setting(
        0.5,
        "pupil discs",
        "A bright region larger than this fraction of the pupil's disc (the seed's radius) is overexposed skin or sclera, "
        "not a glint: it is left as it is, not filled (filled from the pupil's border it would darken into a false blob).",
    )
    min_axis: float = setting(2.0, "working px", "Smallest minor axis of an ellipse that can be a pupil.")
    edge_smoothing: float = setting(
        1.0 / 120.0, "minor axes", "Gaussian σ of the smoothing before Canny, relative to the blob's minor axis."
    )
    min_edge_sigma: float = setting(1.0, "working px", "Floor of that σ.")
    canny_low: float = setting(0.2, "pupil–iris contrasts", "Canny's lower hysteresis threshold.")
    canny_high: float = setting(0.4, "pupil–iris contrasts", "Canny's upper hysteresis threshold.")
    edge_band: float = setting(
        0.25, "fraction of the radius", "Edge pixels farther than this from the first (blob) ellipse are not pupil outline."
    )
    glint_clearance: int = setting(
        2,
        "working px",
        "Edge pixels within this radius of the (grown) glint mask are dropped: a glint's own edge is not the pupil's.",
    )
    fit_clearance: float = setting(
        0.0,
        "working px",
        "Added to the reach of an edge point's measurement (3 σ of the edge smoothing plus the sub-pixel stencil): points "
        "that close to the grown glint mask read the glint's fill, so the fit leaves them out (the confidence still counts them).",
    )
    fill_margin: float = setting(
        0.3,
        "pupil–iris contrasts",
        "An edge point within reach of a glint's fill stays precise when its outside is within this of the iris level "
        "(either way): the edge is the pupil's own, whereas a fill's rim has a mid-grey outside and a glint's halo a bright one.",
    )
    min_outward: float = setting(
        0.5,
        "",
        "Least cosine between an edge pixel's gradient and the outward ray from the blob's centre (dark inside, bright outside).",
    )
    lid_probe: float = setting(
        3.5, "edge σ", "How far outside an edge pixel its outside brightness is sampled (past the smoothed edge itself)."
    )
    lid_margin: float = setting(
        0.6, "pupil–iris contrasts", "An edge whose outside is brighter than iris + this × contrast is eyelid skin, not iris."
    )
    consensus: float = setting(
        0.8,
        "",
        "When a least-squares fit of all edge points keeps this fraction of them as inliers (a clean outline), it is used without RANSAC.",
    )
    ransac_iterations: int = setting(
        80, "", "Most 5-point RANSAC samples per frame (fewer when the inlier ratio allows early stopping)."
    )
    ransac_points: int = setting(400, "", "Edge points a RANSAC candidate is scored on (a random subset: the refit uses all).")
    ransac_seed: int = setting(0, "", "Seed of the RANSAC sampling, so a frame always gives the same ellipse.")
    inlier_px: float = setting(
        1.5, "working px", "Radial distance within which an edge point supports a candidate (or the fraction below, if larger)."
    )
    inlier_fraction: float = setting(0.01, "minor axes", "The same distance relative to the blob's minor axis.")
    max_size_ratio: float = setting(
        1.6,
        "",
        "A RANSAC ellipse whose major axis differs from the blob's by more than this factor is a lid line or a lash arc, not the pupil.",
    )
    refit_sigmas: float = setting(
        2.5,
        "robust σ",
        "The found ellipse is refitted on the points within this many robust σ (1.4826 × their median radial distance) of it: "
        "edges a glint's skirt pushes out by a pixel pass the inlier distance but not this, so they no longer bias the centre.",
    )
    refit_floor: float = setting(
        0.2, "working px", "Least distance of that refit (a noise-free outline's σ is near zero: sub-pixel steps still count)."
    )
    refit_rounds: int = setting(2, "", "Refits of that kind (fewer when the kept points stop changing); 0 turns them off.")
    min_aspect: float = setting(0.3, "", "Least minor/major axis ratio of a pupil ellipse (a pupil seen 72° off axis).")
    max_centre_shift: float = setting(0.5, "major axes", "A RANSAC ellipse centred farther than this from the blob's is refused.")
    confidence_directions: int = setting(72, "", "Outline directions the confidence samples (every 5°).")
    confidence_offset: float = setting(
        0.08, "minor axes", "Distance inside and outside the outline at which the confidence compares brightness."
    )
    min_confidence_offset: float = setting(2.0, "working px", "Floor of that distance.")
    confidence_contrast: float = setting(
        0.5, "pupil–iris contrasts", "An outline direction counts as seen when the outside is this much brighter than the inside."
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
    """Detects the pupil frame by frame; tracks the last good region to seed the next frame."""

    def __init__(self, params: PupilParams | None = None):
        self.params = params or PupilParams()
        self._previous: _Seed | None = None
        self._motion = (0.0, 0.0)

    def reset(self) -> None:
        """Forget the previous frame (a new stream, or a cut)."""
        self._previous = None
        self._motion = (0.0, 0.0)

    @property
    def tracking(self) -> bool:
        """Whether the next frame will be searched around the last pupil (no coarse search)."""
        return self._previous is not None

    def detect(self, frame: np.ndarray) -> Pupil:
        """Find the pupil in a grey (or BGR) frame; see the module docstring for the steps."""
        grey = to_grey(frame)
        params = self.params
        result = None
        if self._previous is not None:
            result = detect_in_region(grey, self._predicted(), params, params.seeded_margin)
            if result.blink:
                result = None
        if result is None:
            seed = coarse_search(grey, params)
            result = Pupil(None, 0.0, True) if seed is None else detect_in_region(grey, seed, params, params.seeded_margin)
            if result.blink and seed is not None:  # the coarse outline misled the region: try the wide one
                wide = detect_in_region(grey, seed, params, params.roi_margin)
                result = wide if not wide.blink else result
        self._remember(result)
        return result

    def _predicted(self) -> _Seed:
        seed = self._previous
        if not self.params.predict_motion:
            return seed
        dx, dy = self._motion
        return _Seed(seed.cx + dx, seed.cy + dy, seed.radius, seed.pupil_level, seed.iris_level)

    def _remember(self, result: Pupil) -> None:
        if result.blink or result.ellipse is None:
            self._previous, self._motion = None, (0.0, 0.0)
            return
        seed = _seed_from(result)
        previous = self._previous
        self._motion = (0.0, 0.0) if previous is None else (seed.cx - previous.cx, seed.cy - previous.cy)
        self._previous = seed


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

    For each radius, box means over the disc's square (side 2r + 1) and over a square twice as
    wide give the surround-minus-inside contrast ``(outer − inner)·A_outer/(A_outer − A_inner)``
    at every pixel (the ring's mean minus the inner mean, without forming the ring); 8-bit box
    means are exact enough for a 12 DN threshold and several times faster than float ones, and
    a radius twice the smallest or more is searched on a copy halved as often (its boxes stay
    as many pixels wide as the smallest disc's). When the best disc reaches past the frame's
    edge, a flat letterbox there (:func:`_content_box`) is left out and the search repeated.
    Returns ``None`` when no candidate has a surround at least ``min_contrast`` DN brighter
    (a closed eye).
    """
    h, w = grey.shape
    scale = min(1.0, params.coarse_width / w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    # Nearest-neighbour sampling is enough when shrinking a lot: the box filters below average
    # hundreds of samples; a mild reduction averages (INTER_AREA) so no pixel is skipped.
    small = cv2.resize(grey, size, interpolation=cv2.INTER_NEAREST if scale * 2 < 1 else cv2.INTER_AREA)
    clipped, best = _darkest_disc(small, params)
    row0 = col0 = 0
    if _past_the_edge(best, clipped.shape):  # a letterbox is a rival only along the frame's edge
        box = _content_box(small, params.flat_span)
        if _letterboxed(box, small.shape):
            row0, row1, col0, col1 = box
            clipped, best = _darkest_disc(small[row0:row1, col0:col1], params)
    score, x, y, r, pupil_level, iris_level = best
    if score < params.min_contrast:
        return None
    level = pupil_level + params.blob_level * (iris_level - pupil_level)
    cx, cy, r = _coarse_blob(clipped, (round(x), round(y)), r, level, params)
    cx, cy = cx + col0, cy + row0
    return _Seed((cx + 0.5) / scale - 0.5, (cy + 0.5) / scale - 0.5, r / scale, pupil_level, iris_level)


def _darkest_disc(small: np.ndarray, params: PupilParams) -> tuple[np.ndarray, tuple[float, ...]]:
    """``small`` clipped at its median, and its best box-filter disc: ``(score, x, y, r, pupil_level, iris_level)``."""
    small = np.minimum(small, np.uint8(_median(small)))  # glints and bright skin weigh nothing
    sw = small.shape[1]
    radii = np.maximum(np.geomspace(params.min_radius * sw, params.max_radius * sw, params.radius_steps), 1.0)
    levels = {1: small}  # larger discs are searched on halved copies: the same box sizes relative to the disc
    best = None
    for r in radii:
        step = 2 ** int(math.log2(r / radii[0]))
        if step not in levels:
            levels[step] = cv2.resize(small, (max(1, sw // step), max(1, small.shape[0] // step)), interpolation=cv2.INTER_AREA)
        image = levels[step]
        inner_k = 2 * round(r / step) + 1
        outer_k = 2 * inner_k + 1
        inner = cv2.blur(image, (inner_k, inner_k), borderType=cv2.BORDER_REFLECT)
        outer = cv2.blur(image, (outer_k, outer_k), borderType=cv2.BORDER_REFLECT)
        gain = outer_k**2 / (outer_k**2 - inner_k**2)
        _, top, _, (x, y) = cv2.minMaxLoc(cv2.subtract(outer, inner, dtype=cv2.CV_16S))
        score = gain * top
        if best is None or score > best[0]:
            pupil_level = float(inner[y, x])
            best = (score, (x + 0.5) * step - 0.5, (y + 0.5) * step - 0.5, float(r), pupil_level, pupil_level + score)
    return small, best


def _past_the_edge(best: tuple[float, ...], shape: tuple[int, int]) -> bool:
    """Whether the disc ``best`` (:func:`_darkest_disc`) reaches past an edge of an image of ``shape``."""
    _, x, y, r, _, _ = best
    h, w = shape
    return min(x, y) < r or x + r > w - 1 or y + r > h - 1


def _content_box(small: np.ndarray, span: float) -> tuple[int, int, int, int]:
    """``top, bottom, left, right`` of ``small`` inside the flat bands along its edges.

    A capture card's letterbox (mrgaze's BiasedPupil.png and BadFrame_2.png: 16 rows at 6 DN
    below, columns at 0–10 DN at the sides) is darker than the pupil and bordered by brighter
    image, so the box search took its corner for the pupil. A line of it spans a few DN
    (5th to 95th percentile, so a speck of analog bleed does not count); no line of an eye image
    is that flat. The two lines inside a band, its blurred edge, are left out too. Lines are
    tested from each edge inward until one is not flat. :func:`coarse_search` asks only when
    its best disc reaches past the frame's edge.
    """
    h, w = small.shape

    def flat(line: np.ndarray) -> bool:
        n = len(line)
        low, high = np.partition(line, (n // 20, n - 1 - n // 20))[[n // 20, n - 1 - n // 20]]
        return int(high) - int(low) <= span

    def inward(lines) -> int:
        count = 0
        for line in lines:
            if not flat(line):
                break
            count += 1
        return count + _BAND_EDGE if count else 0

    top = inward(small[i] for i in range(h // 4))
    bottom = h - inward(small[h - 1 - i] for i in range(h // 4))
    left = inward(small[:, i] for i in range(w // 4))
    right = w - inward(small[:, w - 1 - i] for i in range(w // 4))
    return top, bottom, left, right


def _letterboxed(box: tuple[int, int, int, int], shape: tuple[int, int]) -> bool:
    """Whether :func:`_content_box`'s ``box`` leaves flat bands out of an image of ``shape`` yet keeps
    at least half of it each way: a frame flat all over (a covered lens, a test card) is no letterbox,
    and searching what little it leaves would find nothing or nothing to search."""
    top, bottom, left, right = box
    h, w = shape
    return box != (0, h, 0, w) and 2 * (bottom - top) >= h and 2 * (right - left) >= w


#: Lines inside a flat edge band also left out of the coarse search (the band's blurred edge).
_BAND_EDGE = 2


def _median(image: np.ndarray) -> int:
    """The median grey level of an 8-bit image, from its histogram (a sort is ten times slower)."""
    cumulative = np.cumsum(cv2.calcHist([image], [0], None, [256], [0, 256]).ravel())
    return int(np.searchsorted(cumulative, 0.5 * cumulative[-1]))


def _coarse_blob(
    small: np.ndarray, xy: tuple[int, int], radius: float, threshold: float, params: PupilParams
) -> tuple[float, float, float]:
    """Centre and radius of the dark blob at ``xy`` in the coarse image (the box search's if none).

    The box filter finds *where* the pupil is; its outline on the coarse image tells how big it
    is, so the full-resolution region can be as tight as a tracked one.
    """
    contour = dark_blob(small, xy, threshold, params.blob_opening)
    if contour is None:
        return float(xy[0]), float(xy[1]), radius
    (cx, cy), (w, h), _ = cv2.minAreaRect(contour.astype(np.float32))
    if max(w, h) < params.min_axis or math.hypot(cx - xy[0], cy - xy[1]) > params.coarse_max_shift * radius:
        return float(xy[0]), float(xy[1]), radius
    return float(cx), float(cy), 0.5 * max(w, h) + params.coarse_outline_pad


# ---- 2–7. the region, at the working scale --------------------------------------------------------
def working_factor(radius: float, params: PupilParams) -> int:
    """The whole reduction factor that brings a pupil of ``radius`` px nearest above ``work_radius``."""
    return max(1, int(radius // params.work_radius))


def region_of(seed: _Seed, shape: tuple[int, int], margin: float, factor: int = 1) -> Roi:
    """The full-resolution box around a seed (half-size ``margin`` radii), clipped to the frame.

    Its width and height are whole multiples of ``factor``, so the working image's pixel
    ``(i, j)`` is exactly the mean of the frame's ``factor × factor`` block ``(x0 + i·factor, ...)``.
    """
    half = margin * seed.radius + factor
    h, w = shape
    x0, y0 = max(0, int(seed.cx - half)), max(0, int(seed.cy - half))
    x1, y1 = min(w, int(seed.cx + half) + 1), min(h, int(seed.cy + half) + 1)
    return x0, y0, x0 + (x1 - x0) // factor * factor, y0 + (y1 - y0) // factor * factor


def detect_in_region(grey: np.ndarray, seed: _Seed, params: PupilParams, margin: float | None = None) -> Pupil:
    """Steps 2–7 in the region around ``seed`` (half-size ``margin`` × the seed's radius)."""
    factor = working_factor(seed.radius, params)
    roi = region_of(seed, grey.shape, params.roi_margin if margin is None else margin, factor)
    x0, y0, x1, y1 = roi
    if min(x1 - x0, y1 - y0) <= factor * params.min_axis:  # the frame's edge cuts the region to nothing
        return Pupil(None, 0.0, True, roi)
    full = grey[y0:y1, x0:x1]
    patch = full if factor == 1 else cv2.resize(full, None, fx=1 / factor, fy=1 / factor, interpolation=cv2.INTER_AREA)
    glints = _glint_mask(full, seed.iris_level + params.glint_level * (255.0 - seed.iris_level), factor)
    glints = _without_large(glints, params.max_glint_area * math.pi * (seed.radius / factor) ** 2)
    levels = _refine_levels(patch, seed, params)
    if levels is None:
        return Pupil(None, 0.0, True, roi)
    pupil_level, iris_level = levels
    clean, glint_mask = remove_glints(patch, glints, params)
    local_seed = ((seed.cx - x0 + 0.5) / factor - 0.5, (seed.cy - y0 + 0.5) / factor - 0.5)
    firsts = first_ellipses(clean, local_seed, pupil_level + params.blob_level * (iris_level - pupil_level), params)
    if not firsts:
        return Pupil(None, 0.0, True, roi, pupil_level, iris_level)
    # a spurred blob and its cut are both fitted: the outline that looks more like a pupil wins (the uncut on a tie)
    ellipse, confidence = max(
        (_fitted_outline(clean, glint_mask, first, pupil_level, iris_level, params) for first in firsts),
        key=lambda fitted: fitted[1],
    )
    found = ellipse.scaled(1.0 / factor).shifted(x0, y0)
    return Pupil(found, confidence, confidence < params.blink_threshold, roi, pupil_level, iris_level)


def _fitted_outline(
    clean: np.ndarray, glint_mask: np.ndarray, first: Ellipse, pupil_level: float, iris_level: float, params: PupilParams
) -> tuple[Ellipse, float]:
    """Steps 5–8 from the first ellipse: the edges, the fit, its confidence and the placement."""
    points, precise = outline_points(clean, glint_mask, first, iris_level, pupil_level, params)
    every = precise.sum() < 5 or precise.all()  # glints all round: the imprecise rather than none
    fitting = points if every else points[precise]
    fitted = ransac_ellipse(fitting, first, params) if len(fitting) >= 5 else None
    if fitted is None:
        return first, outline_confidence(clean, first, points[:0], pupil_level, iris_level, params)
    ellipse, fit_distance = fitted
    distance = fit_distance if every else ellipse.radial_distance(points)
    inliers = points[distance < inlier_threshold(first, params)]
    confidence = outline_confidence(clean, ellipse, inliers, pupil_level, iris_level, params)
    # the outline is judged as found; the larger consensus and the tightened fit only place it
    ellipse, fit_distance = larger_consensus(ellipse, fit_distance, fitting, first, params)
    return tightened_fit(ellipse, fitting, first, params, fit_distance), confidence


def _glint_mask(full: np.ndarray, threshold: float, factor: int) -> np.ndarray:
    """Working-scale pixels whose ``factor × factor`` block holds a pixel brighter than ``threshold``.

    Thresholded at full resolution: averaged into the working image, a glint of a few pixels
    would fall below the threshold and stay behind as a bright speck. Glints are sparse, so
    their pixels' blocks are marked one by one; a region mostly bright (skin) is reduced
    block by block instead, which costs the same whatever it holds.
    """
    bright = cv2.threshold(full, threshold, 255, cv2.THRESH_BINARY)[1]
    if factor == 1:
        return bright > 0
    shape = (full.shape[0] // factor, full.shape[1] // factor)
    if cv2.countNonZero(bright) > shape[0] * shape[1]:
        # one bright pixel of a block averages to 255/factor² ≥ 1 DN: the block is marked
        return cv2.resize(bright, shape[::-1], interpolation=cv2.INTER_AREA) > 0
    mask = np.zeros(shape, bool)
    found = cv2.findNonZero(bright)
    if found is not None:
        blocks = found.reshape(-1, 2) // factor
        mask[blocks[:, 1], blocks[:, 0]] = True
    return mask


def _without_large(mask: np.ndarray, max_area: float) -> np.ndarray:
    """``mask`` without its connected components larger than ``max_area`` pixels.

    In an overexposed frame (DeepVOG's demo video, frame 20: the iris level 232 DN, the skin
    saturated) everything but the pupil passes the glint threshold; filled from the pupil's
    border, that region turns a dark grey joined to the pupil. Glints are a small fraction of
    the pupil; a larger bright region is left bright, which is what it is.
    """
    if cv2.countNonZero(mask.view(np.uint8)) <= max_area:  # the usual frame: no component can be that large
        return mask
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
    large = stats[1:, cv2.CC_STAT_AREA] > max_area
    if not large.any():
        return mask
    return mask & ~np.isin(labels, 1 + np.flatnonzero(large))


def _refine_levels(patch: np.ndarray, seed: _Seed, params: PupilParams) -> tuple[float, float] | None:
    """Pupil and iris levels: the region's ``dark_percentile`` (+ ``dark_offset``) and the seed's surround level.

    The coarse inner mean mixes pupil and iris at the border; the darkest pixels of the
    region are the pupil itself (capped at the coarse inner mean).
    """
    histogram = np.cumsum(cv2.calcHist([patch], [0], None, [256], [0, 256]).ravel())
    pupil_level = float(np.searchsorted(histogram, params.dark_percentile / 100.0 * histogram[-1])) + params.dark_offset
    pupil_level = min(pupil_level, seed.pupil_level)
    iris_level = seed.iris_level
    if iris_level - pupil_level < params.min_level_gap:
        return None
    return pupil_level, iris_level


def _disc(radius: float) -> np.ndarray:
    size = 2 * int(round(radius)) + 1
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))


def _grown(mask: np.ndarray, radius: float) -> np.ndarray:
    """A boolean ``mask`` dilated by a disc of ``radius`` (:func:`_disc`).

    Only the box around the mask's pixels that the disc can reach is dilated: glints cover a
    small part of a region, and outside that box the dilation is empty anyway.
    """
    x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
    grown = np.zeros_like(mask)
    if w == 0:
        return grown
    reach = int(round(radius))
    box = np.s_[max(0, y - reach) : y + h + reach, max(0, x - reach) : x + w + reach]
    grown[box] = cv2.dilate(mask[box].view(np.uint8), _disc(radius)).view(bool)
    return grown


def remove_glints(patch: np.ndarray, glints: np.ndarray, params: PupilParams) -> tuple[np.ndarray, np.ndarray]:
    """Fill the ``glints`` (a boolean mask) of a region from their surroundings; returns the
    cleaned region and the grown mask.

    Each grown glint pixel takes the mean of the unmasked pixels within ``fill_radius`` (a
    normalised box filter: two box blurs, a tenth of ``cv2.inpaint``'s cost), the radius doubling
    until every glint pixel has unmasked neighbours; a glint on the pupil's border becomes the
    border's mix of pupil and iris, as inpainting would make it.
    """
    if not glints.any():
        return patch, glints
    mask = _grown(glints, params.glint_margin)
    clean = patch.copy()
    todo = mask.copy()
    radius = params.fill_radius
    h, w = patch.shape
    while todo.any() and radius < max(h, w):
        half = int(round(radius))
        # only the glints' bounding box grown by the box's reach: the sums there are the whole region's
        x, y, bw, bh = cv2.boundingRect(todo.view(np.uint8))
        box = np.s_[max(0, y - half) : min(h, y + bh + half), max(0, x - half) : min(w, x + bw + half)]
        keep = (~mask[box]).astype(np.float32)
        weight = cv2.blur(keep, (2 * half + 1,) * 2)
        done = todo[box] & (weight > 0)
        clean[box][done] = np.round(
            cv2.blur(patch[box].astype(np.float32) * keep, (2 * half + 1,) * 2)[done] / weight[done]
        ).astype(np.uint8)
        todo[box] &= ~done
        radius *= 2
    return clean, mask


def dark_blob(clean: np.ndarray, seed_xy: tuple[float, float], threshold: float, opening: int) -> np.ndarray | None:
    """The outer contour (``(n, 2)`` points) of the dark component nearest the seed.

    Pixels below ``threshold``, opened with an ``opening``-sized disc (lashes cut off).
    """
    dark = cv2.threshold(clean, math.ceil(threshold) - 1, 1, cv2.THRESH_BINARY_INV)[1]  # clean < threshold
    dark = cv2.morphologyEx(dark, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (opening, opening)))
    contours, _ = cv2.findContours(dark, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    sx, sy = seed_xy

    def rank(contour: np.ndarray) -> tuple[int, float]:
        inside = cv2.pointPolygonTest(contour, (float(sx), float(sy)), True)
        return (1 if inside >= 0 else 0, inside if inside >= 0 else cv2.contourArea(contour) + inside)

    contour = max(contours, key=rank)
    return contour.reshape(-1, 2) if len(contour) >= 5 else None


def first_ellipses(clean: np.ndarray, seed_xy: tuple[float, float], threshold: float, params: PupilParams) -> tuple[Ellipse, ...]:
    """The ellipse of the dark blob at the seed (:func:`dark_blob`) and, when the blob has a dark
    spur, the ellipse of the blob with the spur cut: none, one or two first estimates.

    A lid's shadow or a row of lashes joined to the pupil survives the ``blob_opening`` and
    pulls the blob's hull, hence the first ellipse, out by a third of the pupil (DeepVOG's
    demo video, frames 445–470: edges on the pupil's real border then fall outside
    ``edge_band`` and the fit follows the shadow). Such a blob fills less than
    ``min_solidity`` of its hull; it is opened again with a disc ``spur_opening`` × its
    ellipse's minor axis wide, which cuts the spur and leaves the pupil whole. The cut is
    offered only when what is left is solid and most of the blob (``spur_max_area``): a closed
    eye's dark crease or lash line, cut so, falls apart into pieces or a fragment (rendered
    blinks: a fifth to two thirds of the area left, or a still ragged outline). Both are
    fitted (:func:`detect_in_region`): where glints cover much of the pupil, the "spur" can be
    pupil between them, and the uncut blob's outline is the better one.
    """
    blob = dark_blob(clean, seed_xy, threshold, params.blob_opening)
    first = None if blob is None else _ellipse_from_contour(blob, params)
    if first is None:
        return ()
    if _solidity(blob) >= params.min_solidity:
        return (first,)
    opening = max(params.blob_opening, 2 * round(0.5 * params.spur_opening * first.minor) + 1)
    cut = dark_blob(clean, seed_xy, threshold, opening)
    if cut is None or _solidity(cut) < params.min_solidity or _area(cut) < (1.0 - params.spur_max_area) * _area(blob):
        return (first,)
    cut_first = _ellipse_from_contour(cut, params)
    return (first,) if cut_first is None else (first, cut_first)


def _area(contour: np.ndarray) -> float:
    return cv2.contourArea(contour.astype(np.float32))


def _solidity(contour: np.ndarray) -> float:
    """The area of a contour over that of its convex hull."""
    hull = cv2.contourArea(cv2.convexHull(contour.astype(np.float32)))
    return 1.0 if hull <= 0 else _area(contour) / hull


def _ellipse_from_contour(points: np.ndarray, params: PupilParams) -> Ellipse | None:
    hull = cv2.convexHull(points.astype(np.float32))
    if len(hull) < 5:
        return None
    ellipse = Ellipse.from_rotated_rect(cv2.fitEllipse(hull))
    return ellipse if ellipse.minor > params.min_axis else None


def outline_points(
    clean: np.ndarray,
    glint_mask: np.ndarray,
    first: Ellipse,
    iris_level: float,
    pupil_level: float,
    params: PupilParams,
) -> tuple[np.ndarray, np.ndarray]:
    """Edge pixels that can be the pupil's outline, with sub-pixel positions along the gradient,
    and which of them are *precise*.

    Kept: Canny edges within ``edge_band`` (relative radius) of the first ellipse, whose
    gradient points outward (dark inside), not on a glint's own edge (``glint_clearance``),
    and whose outside is not far brighter than the iris (an eyelid crossing the pupil).
    Precise: those whose measurement — the smoothing kernel (:data:`_EDGE_SUPPORT_SIGMAS` σ)
    and the sub-pixel stencil, plus ``fit_clearance`` — reads no filled glint pixel, or whose
    outside (``lid_probe`` σ out) is within ``fill_margin`` of the iris level. A glint filled
    on the pupil's border leaves a mid-grey patch whose rim is a false edge up to a few pixels
    inside the pupil, with a mid-grey outside, and the halo a glint's threshold leaves unfilled
    brightens the outside and pulls the edge inward: such points show an outline is there (the
    confidence) but must not place it (the fit).
    """
    sigma = max(params.min_edge_sigma, params.edge_smoothing * first.minor)
    smooth = cv2.GaussianBlur(clean, (0, 0), sigma)
    contrast = iris_level - pupil_level
    edges = cv2.Canny(smooth, params.canny_low * contrast, params.canny_high * contrast, L2gradient=True)
    found = cv2.findNonZero(edges)
    if found is None:
        return np.empty((0, 2)), np.empty(0, bool)
    found = found.reshape(-1, 2)
    keep = np.abs(first.normalised_radius(found) - 1.0) < params.edge_band
    glinted = glint_mask.any()
    if glinted:
        near_glint = _grown(glint_mask, params.glint_clearance)
        keep &= ~near_glint[found[:, 1], found[:, 0]]
    found = found[keep]
    xs, ys = found[:, 0], found[:, 1]
    smooth_f = smooth.astype(np.float32)
    h, w = smooth_f.shape
    gx = smooth_f[ys, np.minimum(xs + 1, w - 1)] - smooth_f[ys, np.maximum(xs - 1, 0)]
    gy = smooth_f[np.minimum(ys + 1, h - 1), xs] - smooth_f[np.maximum(ys - 1, 0), xs]
    pts = found.astype(float)
    radial = pts - first.centre
    radial /= np.maximum(np.sqrt(radial[:, 0] ** 2 + radial[:, 1] ** 2), 1e-9)[:, None]
    gnorm = np.hypot(gx, gy) + 1e-9
    outward = (gx * radial[:, 0] + gy * radial[:, 1]) / gnorm > params.min_outward
    pts, radial, xs, ys = pts[outward], radial[outward], xs[outward], ys[outward]
    direction = np.column_stack([gx[outward], gy[outward]]) / gnorm[outward, None]
    if glinted:
        reach = _EDGE_SUPPORT_SIGMAS * sigma + max(_STENCIL) + params.fit_clearance
        precise = ~_grown(glint_mask, reach)[ys, xs]
    else:
        precise = np.ones(len(pts), bool)
    # one bilinear pass for the lid probe and the five samples of the sub-pixel step
    stencil = np.array(_STENCIL)[:, None]
    probe = radial * params.lid_probe * sigma
    samples = _sample(
        smooth_f,
        np.vstack([pts[:, 0] + probe[:, 0], pts[:, 0] + stencil * direction[:, 0]]),
        np.vstack([pts[:, 1] + probe[:, 1], pts[:, 1] + stencil * direction[:, 1]]),
    )
    not_lid = samples[0] < iris_level + params.lid_margin * contrast
    precise |= np.abs(samples[0] - iris_level) < params.fill_margin * contrast  # the outside is iris: no fill, no halo
    return _subpixel_along(pts[not_lid], direction[not_lid], samples[1:, not_lid].T), precise[not_lid]


def _sample(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``image`` at the points ``(x, y)`` (arrays of one shape; clamped at the border).

    ``cv2.remap`` reads them as one row of maps, or, beyond the :data:`_REMAP_LIMIT` columns
    its maps allow, as rows of 1024.
    """
    shape = np.shape(x)
    xs, ys = np.asarray(x, np.float32).reshape(1, -1), np.asarray(y, np.float32).reshape(1, -1)
    n = xs.shape[1]
    if n == 0:
        return np.empty(shape, np.float32)
    if n >= _REMAP_LIMIT:
        pad = ((0, 0), (0, -n % 1024))
        xs, ys = np.pad(xs, pad).reshape(-1, 1024), np.pad(ys, pad).reshape(-1, 1024)
    samples = cv2.remap(image, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return samples.ravel()[:n].reshape(shape)


#: Columns ``cv2.remap``'s maps must stay below.
_REMAP_LIMIT = 32767


#: Offsets (px, along the gradient) of the five samples the sub-pixel edge step reads.
_STENCIL = (-2.0, -1.0, 0.0, 1.0, 2.0)
#: Half-width of the edge smoothing kernel in σ (OpenCV sizes an 8-bit Gaussian kernel to ±3 σ).
_EDGE_SUPPORT_SIGMAS = 3.0


def _subpixel_along(pts: np.ndarray, direction: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """Move each edge pixel to the peak of the gradient magnitude along its gradient.

    ``samples`` (n, 5) are the smoothed image at the :data:`_STENCIL` offsets along
    ``direction``: they give the gradient at four half-pixel offsets, hence three central
    estimates around the pixel; a parabola through those places the peak, at most one pixel away.
    """
    if len(pts) == 0:
        return pts
    slope = np.diff(samples, axis=1)  # at offsets -1.5, -0.5, 0.5, 1.5
    g_m, g_0, g_p = slope[:, 0] + slope[:, 1], slope[:, 1] + slope[:, 2], slope[:, 2] + slope[:, 3]
    denom = g_m - 2.0 * g_0 + g_p
    flat = np.abs(denom) <= 1e-6
    offset = np.where(flat, 0.0, 0.5 * (g_m - g_p) / np.where(flat, 1.0, denom))
    offset = np.clip(offset, -1.0, 1.0)
    return pts + offset[:, None] * direction


def ransac_ellipse(points: np.ndarray, first: Ellipse, params: PupilParams) -> tuple[Ellipse, np.ndarray] | None:
    """A robust ellipse through ``points``, and every point's radial distance to it: a direct fit
    when they agree, else RANSAC.

    When a least-squares fit of all the points, refitted on its inliers, keeps at least
    ``consensus`` of them (a clean outline: the usual tracked frame), it is the answer; otherwise
    RANSAC over 5-point fits, then a refit on the inliers. Either way the ellipse must be
    plausible next to the first estimate (``max_size_ratio``, ``min_aspect``,
    ``max_centre_shift``), so a lid line or lash arc cannot win.
    """
    threshold = inlier_threshold(first, params)
    direct = _consensus_fit(points, threshold, params.consensus, _plausible_next_to(first, params))
    if direct is not None:
        return direct
    found = Ellipse.ransac(
        points,
        threshold_px=threshold,
        iterations=params.ransac_iterations,
        rng=np.random.default_rng(params.ransac_seed),
        max_points=params.ransac_points,
        accept=_plausible_next_to(first, params),
    )
    return None if found is None else (found[0], found[0].radial_distance(points))


def larger_consensus(
    ellipse: Ellipse, distance: np.ndarray, points: np.ndarray, first: Ellipse, params: PupilParams
) -> tuple[Ellipse, np.ndarray]:
    """``ellipse`` (the robust fit, with the ``points``' radial ``distance`` to it), or ``first``
    refitted on its inliers if more of the points support that.

    RANSAC alone does not place the pupil well on real eye video: five edge points of a short
    arc make a poor ellipse, and its early stop trusts the best sample so far, so with lashes
    and glints in the outline it can settle on 270 of 402 edge points where 330 fit one ellipse
    (DeepVOG's demo video, frame 240), several pixels off. The first estimate (the dark blob's
    ellipse) refitted on its inliers is the other candidate. A robust fit that already holds
    ``consensus`` of the points is kept as it is. This only places the pupil: whether an outline
    was found is judged on the robust fit (on a mostly hidden pupil the blob's ellipse can
    gather a lid's edges too).
    """
    threshold = inlier_threshold(first, params)
    support = np.count_nonzero(distance < threshold)
    if support >= params.consensus * len(points):
        return ellipse, distance
    seeded = _consensus_fit(points, threshold, 0.0, _plausible_next_to(first, params), start=first)
    if seeded is None or np.count_nonzero(seeded[1] < threshold) <= support:
        return ellipse, distance
    return seeded


def tightened_fit(
    ellipse: Ellipse, points: np.ndarray, first: Ellipse, params: PupilParams, distance: np.ndarray | None = None
) -> Ellipse:
    """``ellipse`` refitted on the ``points`` within ``refit_sigmas`` robust σ of it (at least ``refit_floor``).

    The inlier distance (``inlier_px``, 1.5 working px) keeps the whole outline through
    lashes and noise, but also the edges a glint's blurred skirt pushes outward by a pixel or
    so. On a border a glint crosses they bias the centre by up to a quarter of a working pixel
    (1.5 px at 4K), more or less as the working grid happens to fall: the tracked region's
    position, hence the frames before, decided it. A clean outline's robust σ (1.4826 × the
    median radial distance) is a tenth of the inlier distance; ``refit_rounds`` refits on the
    points within ``refit_sigmas`` σ leave the skirt's edges out. A refit that is not plausible
    (:func:`_plausible`) is not taken. ``distance`` is the points' radial distance to
    ``ellipse``, when known.
    """
    kept = None
    for round_ in range(params.refit_rounds):
        if round_ or distance is None:
            distance = ellipse.radial_distance(points)
        middle = len(distance) // 2
        median = float(np.partition(distance, middle)[middle])  # the upper median: a sort is not needed
        keep = distance < max(params.refit_floor, params.refit_sigmas * 1.4826 * median)
        if keep.sum() < 5 or keep.all() or (kept is not None and np.array_equal(keep, kept)):
            break  # too few, nothing to leave out, or the last refit's points again
        try:
            candidate = Ellipse.fit_direct(points[keep])
        except cv2.error:  # degenerate points (a line)
            break
        if not candidate.is_finite() or not _plausible(candidate, first, params):
            break
        ellipse, kept = candidate, keep
    return ellipse


def inlier_threshold(first: Ellipse, params: PupilParams) -> float:
    """Radial distance (working px) within which an edge point supports an ellipse."""
    return max(params.inlier_px, params.inlier_fraction * first.minor)


def _consensus_fit(
    points: np.ndarray,
    threshold: float,
    consensus: float,
    accept: Callable[[Ellipse], bool],
    start: Ellipse | None = None,
) -> tuple[Ellipse, np.ndarray] | None:
    """A direct fit of all ``points`` (or of ``start``'s inliers) refitted on its inliers, if
    ``consensus`` of them stay inliers, and the points' radial distances to it."""
    every = start is None
    inliers = np.ones(len(points), bool) if every else start.radial_distance(points) < threshold
    for _ in range(3):  # fit; refit without the outliers' pull; refit once more to settle
        if inliers.sum() < 5:
            return None
        try:
            ellipse = Ellipse.fit_direct(points if every else points[inliers])
        except cv2.error:  # degenerate points (a line)
            return None
        if not ellipse.is_finite() or not accept(ellipse):
            return None
        distance = ellipse.radial_distance(points)
        fitted_on, inliers, every = inliers, distance < threshold, False
        if inliers.mean() < consensus:
            return None
        if np.array_equal(inliers, fitted_on):  # settled: a refit on the same points is the same ellipse
            break
    return ellipse, distance


def _plausible_next_to(first: Ellipse, params: PupilParams) -> Callable[[Ellipse], bool]:
    return lambda candidate: _plausible(candidate, first, params)


def _plausible(candidate: Ellipse, first: Ellipse, params: PupilParams) -> bool:
    if candidate.minor <= params.min_axis or candidate.minor / candidate.major < params.min_aspect:
        return False
    ratio = candidate.major / first.major
    offset = math.hypot(candidate.cx - first.cx, candidate.cy - first.cy)
    return 1 / params.max_size_ratio < ratio < params.max_size_ratio and offset < params.max_centre_shift * first.major


def outline_confidence(
    clean: np.ndarray, ellipse: Ellipse, inliers: np.ndarray, pupil_level: float, iris_level: float, params: PupilParams
) -> float:
    """How much the fitted outline looks like a pupil border, 0–1.

    The mean of (a) the fraction of ``confidence_directions`` outline directions where the
    image just outside is at least ``confidence_contrast`` of the pupil–iris contrast brighter
    than just inside, and (b) the fraction of those directions with an edge inlier nearby.
    """
    n = params.confidence_directions
    d = max(params.min_confidence_offset, params.confidence_offset * ellipse.minor)
    inside, outside = _sample(clean.astype(np.float32), *_rings(ellipse, n, (-d, d)))
    contrast = float(np.mean(outside - inside > params.confidence_contrast * (iris_level - pupil_level)))
    if len(inliers) == 0:
        return 0.5 * contrast
    c, s = math.cos(math.radians(ellipse.angle)), math.sin(math.radians(ellipse.angle))
    a, b = ellipse.width / 2.0, ellipse.height / 2.0
    rel = inliers - ellipse.centre
    u = rel[:, 0] * c + rel[:, 1] * s
    v = -rel[:, 0] * s + rel[:, 1] * c
    bins = np.floor(np.mod(np.arctan2(v / b, u / a), 2.0 * math.pi) / (2.0 * math.pi) * n).astype(int)
    seen = np.zeros(n, bool)
    seen[np.minimum(bins, n - 1)] = True  # the angle is in [0, 2π]
    return 0.5 * (contrast + int(np.count_nonzero(seen)) / n)


@functools.cache
def _unit_circle(n: int) -> tuple[np.ndarray, np.ndarray]:
    theta = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.cos(theta), np.sin(theta)


def _rings(ellipse: Ellipse, n: int, offsets: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """x and y ``(len(offsets), n)`` of ``ellipse.points(n, offset)`` for each offset: the cosines computed once."""
    cos_t, sin_t = _unit_circle(n)
    c, s = math.cos(math.radians(ellipse.angle)), math.sin(math.radians(ellipse.angle))
    u = np.array([(ellipse.width / 2.0 + k) * cos_t for k in offsets])
    v = np.array([(ellipse.height / 2.0 + k) * sin_t for k in offsets])
    return ellipse.cx + u * c - v * s, ellipse.cy + u * s + v * c
