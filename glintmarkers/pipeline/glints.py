"""Glint detection inside the pupil: multi-scale DoG candidates, one per spot, and sub-pixel centres.

The pupil is a dark, flat background, so every marker glint is a bright spot on it. Every
length comes from :class:`~glintmarkers.glint_model.GlintScales` — what the optics predict for
the library's glints on this camera over the working range — so the same settings hold at
640×480, 1080p, 4K and 8K. Steps, all on the pupil's bounding box only (never the whole frame):

1. **Candidates**: Difference-of-Gaussians ``G(σ) − G(1.6σ)`` at scales spanning the expected
   glint blobs (σ_DoG = σ_blob/√1.6 responds most to a blob of σ_blob); the per-pixel maximum
   over scales has local maxima (3×3) at glints. A candidate must lie inside the pupil ellipse
   and exceed ``k_noise`` times the robust noise (1.4826·MAD) of that response over the pupil,
   so the threshold follows the local noise, not a fixed level. Maxima nearer than
   ``min_separation_blur`` point-blur σ to a stronger one are the same spot. A maximum on a
   *streak* — a ridge of the response, along which it keeps above ``streak_floor`` of its peak
   for ``streak_reach`` of the largest blob's σ (a glint smeared by a saccade during the
   exposure; noise makes chains of maxima along it) — is no glint. At most a cap of
   candidates is kept, strongest first: as many as markers of the library fit in the pupil at
   the far end of the range (each with a one-cell quiet zone) times its largest dot count, plus
   ``spurious_allowance``.
2. **One glint per clipped spot**: a connected region of clipped pixels is one glint (a clipped
   anchor's flat top makes a ring of DoG maxima, whatever its width), unless it has a neck:
   two glints whose plateaus touch leave two *cores* (``plateau_core``), one glint each.
3. **Centres**: each candidate's window (half-width ≥ 3σ of the largest expected blob, and
   around its clipped plateau) is clipped to its Voronoi cell (pixels nearer to it than to any
   of its nearest other candidates); the background is the median of an annulus around it
   (ignoring pixels nearer to other candidates), and the centre is the background-subtracted,
   intensity-weighted centroid.
4. **Saturated spots**: where the peak clips, the centre comes from a Gaussian fitted (weighted
   linear least squares on the logarithm) to the unsaturated pixels only, and the brightness is
   the fitted Gaussian's volume, which the clipped sum would underestimate.
5. **On the pupil's background only**: a candidate whose annulus is not at least half
   pupil-dark (below ``dark_below``, midway between pupil and iris), whose peak barely rises
   above the brightest part of its annulus (``min_prominence``), or which lies in a bright
   expanse entering from the pupil's edge (``max_bright_area``) sits on a lid, skin or iris
   edge inside the fitted ellipse, not on the pupil: an edge maximum, never a glint.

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

import functools
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np
from scipy.spatial import cKDTree

from glintmarkers.ellipse import Ellipse
from glintmarkers.glint_model import GlintScales
from glintmarkers.params import Params, setting
from glintmarkers.pipeline.results import Glint

#: Ratio of the two blurs of a DoG level, and between successive levels (blurs are shared).
DOG_RATIO = 1.6
#: A centroid window reaches this many blob σ (``optics.md``: ≥ 3σ_spot), around a clipped plateau's rim too.
WINDOW_SIGMAS = 3.0


@dataclass(frozen=True)
class GlintParams(Params):
    """Settings of the glint detector (DN, or lengths in the camera's blur σ and the optics' predictions)."""

    title: ClassVar[str] = "The glint stage (`glintmarkers.pipeline.glints`)."

    max_scales: int = setting(
        4,
        "",
        "Most DoG scales: they step by 1.6 from the smallest expected glint blob to the largest (3 on the 4K rig over 1–5 m).",
    )
    k_noise: float = setting(
        8.0,
        "noise σ",
        "A candidate's DoG response must exceed this many robust noise units (1.4826·MAD of the response over the pupil).",
    )
    min_response: float = setting(2.0, "DN", "Floor of that threshold, for a pupil so clean its noise estimate is near zero.")
    min_separation_blur: float = setting(
        2.2,
        "blur σ",
        "Maxima closer than this to a stronger one are the same spot (2.5 px on the 4K rig; two glints need 3.3 σ to resolve).",
    )
    spurious_allowance: int = setting(
        32, "glints", "Candidates kept beyond what the library's markers can fill the pupil with (stray reflections)."
    )
    inside: float = setting(
        0.98, "pupil radii", "Candidates must lie inside the pupil ellipse shrunk by this factor (the dark, flat background)."
    )
    saturation: float = setting(
        250.0, "DN", "A peak at or above this is clipped: its centre comes from a Gaussian fitted to the unclipped pixels."
    )
    fit_ceiling: float = setting(
        0.9,
        "clip levels",
        "A clipped spot's Gaussian is fitted to its pixels below this fraction of the clip level (above the background): mp4 rings just below the clip.",
    )
    plateau_core: float = setting(
        0.6,
        "",
        "A clipped region is one glint per core, where its depth (distance to its edge) reaches this fraction of its largest: touching plateaus leave a thin neck.",
    )
    min_prominence: float = setting(
        0.2,
        "",
        "A candidate's peak must rise above the brightest tenth of its annulus by this fraction of its height over the annulus median: a lid-edge maximum does not.",
    )
    max_bright_area: float = setting(
        4.0,
        "largest glints",
        "A bright region entering from the pupil's edge larger than this many of the largest glint blobs (3σ around) is a lid or skin: its maxima are edges.",
    )
    streak_reach: float = setting(
        2.0,
        "largest glints' σ",
        "A candidate whose DoG response stays above `streak_floor` of its peak this far along its flattest direction, "
        "on either side, lies on a streak (a glint smeared by a saccade, a specular ridge): a glint's has fallen below it.",
    )
    streak_floor: float = setting(
        0.6,
        "",
        "The fraction of its peak a candidate's response must keep along that stretch to be a streak: a row of glints at the "
        "resolution limit (3.3 point-blur σ apart) dips below it between its glints.",
    )
    dark_ring_fraction: float = setting(
        0.5,
        "",
        "Fraction of a candidate's annulus that must be pupil-dark: maxima on a lid or skin edge inside the ellipse have less; a glint at the pupil's rim ≈ 0.55.",
    )


def detect_glints(
    grey: np.ndarray,
    pupil: Ellipse,
    params: GlintParams | None = None,
    scales: GlintScales | None = None,
    *,
    dark_below: float = math.inf,
) -> tuple[Glint, ...]:
    """All glints inside ``pupil`` in the 8-bit frame ``grey``, strongest response first.

    ``scales`` are the optics' expectations for the library on this camera (default: the
    prototype's 4K camera over 1–5 m, :meth:`GlintScales.prototype`); ``dark_below`` the
    pupil/iris threshold (:attr:`~glintmarkers.pipeline.results.Pupil.dark_below`), without
    which edge maxima are not told from glints.
    """
    params = params or GlintParams()
    scales = scales or GlintScales.prototype()
    sigmas = dog_sigmas(scales, params.max_scales)
    blob = scales.blob_sigma_px[1]
    box = _pupil_box(pupil, grey.shape, pad=int(math.ceil(WINDOW_SIGMAS * (blob + DOG_RATIO * max(sigmas)))) + 2)
    x0, y0, x1, y1 = box
    patch = _WORKSPACE.array("patch", (y1 - y0, x1 - x0), np.float32)
    np.copyto(patch, grey[y0:y1, x0:x1], casting="unsafe")
    if patch.shape[0] < 5 or patch.shape[1] < 5:
        return ()
    local = Ellipse(pupil.cx - x0, pupil.cy - y0, pupil.width, pupil.height, pupil.angle)
    levels = dog_levels(patch, sigmas, _WORKSPACE)
    response = functools.reduce(lambda a, b: np.maximum(a, b, out=a), levels[1:], _WORKSPACE.copy("response", levels[0]))
    mask = _ellipse_mask(local, patch.shape, params.inside)
    cap = candidate_cap(pupil, scales, params)
    peaks = find_candidates(response, mask, params.min_separation_blur * scales.point_sigma_px, params)
    keep = near_clipped(patch, peaks, params.saturation)
    keep[~keep] = ~on_streak(levels, peaks[~keep], params.streak_reach * blob, params.streak_floor)
    peaks = peaks[keep][:cap]
    if len(peaks) == 0:
        return ()
    largest_glint = math.pi * (WINDOW_SIGMAS * blob) ** 2
    peaks = peaks[~on_bright_expanse(patch, mask, peaks, dark_below, params.max_bright_area * largest_glint)]
    if len(peaks) == 0:
        return ()
    peaks, plateau = merge_plateaus(patch, peaks, params.saturation, params.plateau_core)
    sigma = np.asarray(sigmas, np.float32)[np.argmax([level[peaks[:, 1], peaks[:, 0]] for level in levels], axis=0)]
    radius = window_radius(sigma, plateau, scales.point_sigma_px)
    glints, dark = refine_centres(patch, peaks, radius, sigma, params, dark_below)
    inside = local.normalised_radius([(g.x, g.y) for g in glints]) < 1.0
    return tuple(
        Glint(g.x + x0, g.y + y0, g.brightness, g.area, g.peak, g.scale, g.saturated, g.elongation)
        for g, keep in zip(glints, inside & dark)
        if keep
    )


def window_radius(sigma: np.ndarray, plateau: np.ndarray, point_sigma_px: float) -> np.ndarray:
    """The refinement window's radius (px) of each glint found at DoG scale ``sigma`` on a clipped
    plateau ``plateau`` px deep (0 when unclipped): ``WINDOW_SIGMAS`` blob σ (the blob a DoG scale
    responds to most, √``DOG_RATIO`` × its σ), or the plateau plus that many point-blur σ."""
    blob_sigma = math.sqrt(DOG_RATIO) * np.asarray(sigma, float)
    return np.ceil(WINDOW_SIGMAS * np.maximum(blob_sigma, np.asarray(plateau, float) / WINDOW_SIGMAS + point_sigma_px))


def on_bright_expanse(patch: np.ndarray, mask: np.ndarray, peaks: np.ndarray, dark_below: float, largest: float) -> np.ndarray:
    """Which candidates lie in (or on the rim of) a bright expanse reaching in from the pupil's edge.

    Inside ``mask`` (the pupil), regions brighter than ``dark_below`` are glints — small
    islands, even where a far marker's glints merge — or a lid or skin entering from outside
    the pupil: a region touching the mask's edge and larger than ``largest`` px².
    """
    if not math.isfinite(dark_below):
        return np.zeros(len(peaks), bool)
    bright = np.greater(patch, dark_below, out=_WORKSPACE.array("bright", patch.shape, bool))
    bright = np.logical_and(bright, mask, out=bright).view(np.uint8)
    eroded = cv2.erode(mask.view(np.uint8), np.ones((3, 3), np.uint8), dst=_WORKSPACE.array("eroded", mask.shape, np.uint8))
    edge = np.greater(mask.view(np.uint8), eroded, out=_WORKSPACE.array("edge", mask.shape, bool))
    if not bright[edge].any():  # nothing enters from the pupil's edge: an open eye
        return np.zeros(len(peaks), bool)
    labels = _WORKSPACE.array("labels", bright.shape, np.int32)
    count, labels = cv2.connectedComponents(bright, labels, connectivity=8)
    touching = np.zeros(count, bool)
    touching[labels[edge]] = True
    touching[0] = False  # the dark background
    around = _around(labels, peaks)  # on the expanse, or on its rim
    large = np.zeros(count, bool)
    for label in np.unique(around[touching[around]]):  # only regions a candidate touches are measured
        large[label] = np.count_nonzero(labels == label) > largest
    return large[around].any(axis=(1, 2))


def dog_sigmas(scales: GlintScales, most: int) -> tuple[float, ...]:
    """DoG scales from the smallest expected blob to the largest in steps of 1.6 (at least one, at most ``most``)."""
    low, high = scales.blob_sigma_px
    count = 1 + int(round(math.log(max(high / low, 1.0)) / math.log(DOG_RATIO)))
    first = low / math.sqrt(DOG_RATIO)
    return tuple(round(first * DOG_RATIO**k, 4) for k in range(max(1, min(count, most))))


def candidate_cap(pupil: Ellipse, scales: GlintScales, params: GlintParams) -> int:
    """Most candidates kept in this pupil: its area over one marker's at the far end, times the largest dot count, plus the allowance."""
    area = math.pi * pupil.width * pupil.height / 4.0
    return int(math.ceil(area / scales.marker_area_px2())) * scales.max_dots + params.spurious_allowance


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
    mask = _WORKSPACE.array("mask", shape, np.uint8)
    mask.fill(0)
    axes = (max(1, int(ellipse.width * inside / 2.0)), max(1, int(ellipse.height * inside / 2.0)))
    cv2.ellipse(mask, (int(round(ellipse.cx)), int(round(ellipse.cy))), axes, ellipse.angle, 0, 360, 1, -1)
    return mask.view(bool)  # 0 or 1: a valid boolean array


def dog_levels(patch: np.ndarray, sigmas: tuple[float, ...], workspace: Workspace | None = None) -> list[np.ndarray]:
    """``G(σ) − G(1.6σ)`` for every σ, one ``(h, w)`` array each (in ``workspace``'s buffers if given).

    Blurs are shared between scales when the σ form a 1.6 progression, to 0.1 % (the 4K rig's
    two scales need three blurs, not four). Kept as separate arrays: stacking them and
    reducing over the stack costs more than the blurs themselves.
    """
    workspace = workspace or Workspace()
    levels = sorted({_blur_key(v) for s in sigmas for v in (s, DOG_RATIO * s)})
    blurred = {
        v: cv2.GaussianBlur(patch, (2 * math.ceil(3 * v) + 1,) * 2, v, dst=workspace.array(f"blur{k}", patch.shape, patch.dtype))
        for k, v in enumerate(levels)
    }
    return [
        np.subtract(
            blurred[_blur_key(s)], blurred[_blur_key(DOG_RATIO * s)], out=workspace.array(f"dog{k}", patch.shape, patch.dtype)
        )
        for k, s in enumerate(sigmas)
    ]


def _blur_key(sigma: float) -> float:
    """A blur's σ to 0.1 % (3 decimals of a pixel): 1.6 × one rounded level and the next rounded level are the same blur."""
    return round(sigma, 3)


class Workspace(threading.local):
    """Named arrays kept from one frame to the next, one set per thread.

    The glint stage's full-patch arrays (the float patch, its blurs, the DoG levels) are
    hundreds of kilobytes each. Allocated afresh, every one of their pages faults in again on
    every frame, which costs more than the blurs that fill them (3 µs per 4 KB page on the
    benchmark machine's VM; a 4K pupil's patch is ~180 pages of float32); kept, they do not.
    """

    def __init__(self) -> None:
        self._buffers: dict[str, np.ndarray] = {}

    def array(self, name: str, shape: tuple[int, int], dtype: type) -> np.ndarray:
        """A C-contiguous ``shape`` array of ``dtype`` named ``name`` (uninitialised; valid until the next request of that name)."""
        size = shape[0] * shape[1]
        buffer = self._buffers.get(name)
        if buffer is None or buffer.size < size or buffer.dtype != dtype:
            buffer = self._buffers[name] = np.empty(size + size // 4, dtype)  # room for the next, slightly larger pupil
        return buffer[:size].reshape(shape)

    def copy(self, name: str, values: np.ndarray) -> np.ndarray:
        """``values`` copied into the array named ``name``."""
        out = self.array(name, values.shape, values.dtype)
        np.copyto(out, values)
        return out


#: The glint stage's own arrays (:class:`Workspace`); :func:`detect_glints` returns nothing that lives in them.
_WORKSPACE = Workspace()


def find_candidates(response: np.ndarray, mask: np.ndarray, separation: float, params: GlintParams) -> np.ndarray:
    """Local maxima of ``response`` inside ``mask`` above the noise threshold, as ``(n, 2)`` (x, y), strongest first.

    Maxima closer than ``separation`` (px) to a stronger one are dropped.
    """
    values = response[::3, ::3][mask[::3, ::3]]  # every third row and column estimates the noise as well, at a ninth of the cost
    if values.size == 0:
        return np.empty((0, 2), int)
    noise = 1.4826 * float(np.median(np.abs(values - np.median(values))))
    threshold = max(params.min_response, params.k_noise * noise)
    above = np.greater(response, threshold, out=_WORKSPACE.array("above", response.shape, bool))
    above = cv2.findNonZero(np.logical_and(above, mask, out=above).view(np.uint8))  # few pixels: maxima are tested there only
    if above is None:
        return np.empty((0, 2), int)
    xs, ys = above.reshape(-1, 2).T  # row-major, as np.nonzero
    value = response[ys, xs]
    dilated = cv2.dilate(response, np.ones((3, 3), np.uint8), dst=_WORKSPACE.array("dilated", response.shape, response.dtype))
    top = value >= dilated[ys, xs]
    xs, ys, value = xs[top], ys[top], value[top]
    order = np.argsort(-value, kind="stable")
    xy = np.column_stack([xs[order], ys[order]]).astype(int)
    return _suppress_close(xy, separation)


def _around(image: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The 3×3 neighbourhood of each point (``(n, 2)`` x, y) in ``image``, ``(n, 3, 3)`` (edge pixels repeated at the border)."""
    h, w = image.shape
    step = np.array([-1, 0, 1])
    ys = np.clip(points[:, 1, None, None] + step[:, None], 0, h - 1)
    xs = np.clip(points[:, 0, None, None] + step[None, :], 0, w - 1)
    return image[ys, xs]


def max_around(image: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The largest value of ``image`` in the 3×3 neighbourhood of each point (``(n, 2)`` x, y), within the image."""
    return _around(image, points).max(axis=(1, 2))


def near_clipped(patch: np.ndarray, peaks: np.ndarray, saturation: float) -> np.ndarray:
    """Which candidates (``(n, 2)`` x, y) have a clipped pixel (≥ ``saturation``) in their 3×3 neighbourhood."""
    return max_around(patch, peaks) >= saturation if len(peaks) else np.zeros(0, bool)


def on_streak(levels: Sequence[np.ndarray], peaks: np.ndarray, reach: float, floor: float) -> np.ndarray:
    """Which candidates lie on a streak: a ridge of the DoG response rather than a spot.

    A glint is the camera's blur of a point, at most the largest expected blob: its DoG
    response falls below ``floor`` of its peak within ``reach`` px in every direction (between
    two resolved glints it dips lower still). A glint smeared by a saccade during the exposure,
    or a specular ridge, is a line: along it — the direction of the peak's flattest curvature
    (the Hessian's eigenvector of the larger eigenvalue) — the response keeps above ``floor``
    of the peak for ``reach`` px on at least one side (on both inside the streak, on one near
    its end). Noise makes chains of such maxima a few pixels apart along every streak, which
    no marker's lattice explains. Each candidate is tested on its own DoG level (where its
    response peaks): a coarser level blurs a row of resolved glints into a ridge. Unclipped
    spots only: a clipped plateau's rim is a ring of maxima (:func:`merge_plateaus`).
    """
    ridge = np.zeros(len(peaks), bool)
    if len(peaks) == 0:
        return ridge
    own = np.argmax([level[peaks[:, 1], peaks[:, 0]] for level in levels], axis=0)
    steps = np.arange(1, int(math.ceil(reach)) + 1, dtype=np.float32)
    for k, response in enumerate(levels):
        which = np.flatnonzero(own == k)
        if not len(which):
            continue
        x, y = peaks[which, 0], peaks[which, 1]
        h, w = response.shape
        xm, xp = np.maximum(x - 1, 0), np.minimum(x + 1, w - 1)
        ym, yp = np.maximum(y - 1, 0), np.minimum(y + 1, h - 1)
        centre = response[y, x]
        dxx = response[y, xp] + response[y, xm] - 2.0 * centre
        dyy = response[yp, x] + response[ym, x] - 2.0 * centre
        dxy = 0.25 * (response[yp, xp] - response[yp, xm] - response[ym, xp] + response[ym, xm])
        angle = 0.5 * np.arctan2(2.0 * dxy, dxx - dyy)  # the flattest direction at a maximum
        for side in (1.0, -1.0):
            qx = (x[:, None] + side * steps * np.cos(angle)[:, None]).astype(np.float32)
            qy = (y[:, None] + side * steps * np.sin(angle)[:, None]).astype(np.float32)
            along = cv2.remap(response, qx, qy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            ridge[which] |= along.min(axis=1) >= floor * centre
    return ridge


def _suppress_close(xy: np.ndarray, radius: float) -> np.ndarray:
    """Greedy non-maximum suppression over candidates already sorted strongest first (neighbours from a k-d tree)."""
    if len(xy) <= 1:
        return xy
    pairs = cKDTree(xy).query_pairs(radius * (1.0 - 1e-9), output_type="ndarray")
    keep = np.ones(len(xy), bool)
    for i, j in pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]:  # i < j: i is the stronger
        if keep[i]:
            keep[j] = False
    return xy[keep]


def merge_plateaus(patch: np.ndarray, peaks: np.ndarray, saturation: float, core: float) -> tuple[np.ndarray, np.ndarray]:
    """One candidate per core of each clipped region, and each kept candidate's plateau radius (px, 0 if unclipped).

    A clipped region's *cores* are where its distance to the region's edge is at least ``core``
    times its largest: one disc for a glint's plateau however wide (its flat top gives a ring of
    DoG maxima), two for two glints whose plateaus touch (the neck between them is thin). Every
    candidate on or within a pixel of a region joins the nearest core; the strongest of a core's
    candidates is kept, moved to the core's centroid.
    """
    clipped = _WORKSPACE.array("clipped", patch.shape, np.uint8)
    cv2.compare(patch, saturation, cv2.CMP_GE, dst=clipped)  # 255 where clipped
    bx, by, bw, bh = cv2.boundingRect(clipped)
    if bw == 0:
        return peaks, np.zeros(len(peaks))
    x0, y0 = max(bx - 2, 0), max(by - 2, 0)  # the clipped pixels' box: transforms stay small
    box = clipped[y0 : by + bh + 2, x0 : bx + bw + 2] // 255
    count, labels = cv2.connectedComponents(box, connectivity=8)
    depth = cv2.distanceTransform(box, cv2.DIST_L2, 3)
    xs, ys = cv2.findNonZero(box).reshape(-1, 2).T
    deepest = np.zeros(count)
    np.maximum.at(deepest, labels[ys, xs], depth[ys, xs])
    cores = (box > 0) & (depth >= core * deepest[labels])
    _, nearest_core = cv2.distanceTransformWithLabels((~cores).astype(np.uint8), cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_CCOMP)
    core_size = np.bincount(nearest_core[cores], minlength=nearest_core.max() + 1)
    cy, cx = np.nonzero(cores)
    core_x = x0 + np.bincount(nearest_core[cores], weights=cx, minlength=len(core_size)) / np.maximum(core_size, 1)
    core_y = y0 + np.bincount(nearest_core[cores], weights=cy, minlength=len(core_size)) / np.maximum(core_size, 1)
    bx = np.clip(peaks[:, 0] - x0, 0, box.shape[1] - 1)
    by = np.clip(peaks[:, 1] - y0, 0, box.shape[0] - 1)
    within = (peaks[:, 0] - x0 == bx) & (peaks[:, 1] - y0 == by)
    near = np.where(within, max_around(labels, np.column_stack([bx, by])), 0)
    which = nearest_core[by, bx]
    keep = np.ones(len(peaks), bool)
    out, plateau = peaks.copy(), np.zeros(len(peaks))
    seen: set[int] = set()
    for i in np.flatnonzero(near > 0):  # candidates are strongest first
        if which[i] in seen:
            keep[i] = False
            continue
        seen.add(int(which[i]))
        out[i] = (int(round(core_x[which[i]])), int(round(core_y[which[i]])))
        plateau[i] = deepest[near[i]] + 1.0
    return out[keep], plateau[keep]


def refine_centres(
    patch: np.ndarray,
    peaks: np.ndarray,
    radius: np.ndarray,
    sigma: np.ndarray,
    params: GlintParams,
    dark_below: float = math.inf,
    origin: tuple[float, float] = (0.0, 0.0),
) -> tuple[list[Glint], np.ndarray]:
    """Sub-pixel centres, brightness and area for every candidate, vectorised over candidates.

    ``radius`` is each candidate's window radius (px); its annulus reaches √2 times farther
    (pixels within another candidate's window left out). Also returns whether each candidate
    is on the pupil's background: its annulus pupil-dark (``dark_ring_fraction`` of it below
    ``dark_below``; every one without it) and its peak prominent over it (``min_prominence``).
    The glints' centres are in the frame whose ``origin`` (x, y) is the patch's corner.
    """
    half = int(math.ceil(math.sqrt(2.0) * float(radius.max())))
    grid = _window_grid(half)
    values, valid = windows_around(patch, peaks, half)
    own = grid.own[None]  # squared distance to the window's own candidate
    r2 = (radius + 0.5)[:, None, None] ** 2
    nearest_other, in_other = _nearest_others(peaks, grid.offsets, radius, 2.0 * half)
    window = valid & (own <= nearest_other) & (own <= r2)
    ring = valid & (own > r2) & (own <= 2.0 * r2) & ~in_other
    count = ring.sum(axis=(1, 2))
    background, bright = _ring_levels(values, ring, count)
    dark = (
        ((values < dark_below) & ring).sum(axis=(1, 2)) >= params.dark_ring_fraction * count
        if math.isfinite(dark_below)
        else True
    )
    level = values - background[:, None, None]
    signal = np.where(window, np.maximum(level, 0.0), 0.0)
    total = signal.sum(axis=(1, 2))
    safe = np.where(total > 0, total, 1.0)
    moments = (signal.reshape(len(peaks), -1) @ grid.moments) / safe[:, None]  # x, y, x², y², xy
    mx, my = moments[:, 0], moments[:, 1]
    cx, cy = peaks[:, 0] + mx, peaks[:, 1] + my
    elongation = _elongation(moments)
    peak = np.where(window, values, 0.0).max(axis=(1, 2))
    prominent = (count == 0) | (peak - bright >= params.min_prominence * (peak - background))
    area = (window & (level > 0.5 * (peak - background)[:, None, None])).sum(axis=(1, 2))
    fitted = peak >= params.saturation  # only a clipped spot's centre and brightness come from a fit
    brightness = total.astype(float)  # a fitted volume's precision
    if fitted.any():
        clipped = np.flatnonzero(fitted)
        dx, dy, volume, fitted[clipped] = fit_gaussians_masked(
            level[clipped], window[clipped], params.saturation - background[clipped], grid, params.fit_ceiling
        )
        cx[clipped] = np.where(fitted[clipped], peaks[clipped, 0] + dx, cx[clipped])
        cy[clipped] = np.where(fitted[clipped], peaks[clipped, 1] + dy, cy[clipped])
        brightness[clipped] = np.where(fitted[clipped], np.maximum(total[clipped], volume), total[clipped])
    columns = (cx + origin[0], cy + origin[1], brightness, area.astype(float), peak.astype(float), sigma.astype(float))
    glints = [
        Glint(*numbers, clipped, stretch)
        for *numbers, clipped, stretch in zip(*(c.tolist() for c in columns), fitted.tolist(), elongation.tolist())
    ]
    return glints, dark & prominent


@dataclass(frozen=True, eq=False)
class _WindowGrid:
    """The pixel offsets of a refinement window of half-width ``half`` and what every refinement
    derives from them alone, built once per half-width (read-only: shared by every call).

    ``offsets`` run from ``-half`` to ``half``; ``own`` ``(k, k)`` is each pixel's squared
    distance to the centre; ``basis`` ``(4, k²)`` holds the Gaussian fit's
    terms ``1, x, y, x² + y²`` at each pixel and ``products`` ``(k², 16)`` their pairwise
    products, the normal matrix's entries before weighting; ``moments`` ``(k², 5)`` holds
    ``x, y, x², y², xy``, whose weighted sums are a spot's centroid and second moments.
    """

    offsets: np.ndarray
    own: np.ndarray
    basis: np.ndarray
    products: np.ndarray
    moments: np.ndarray


@functools.lru_cache(maxsize=16)
def _window_grid(half: int) -> _WindowGrid:
    offsets = np.arange(-half, half + 1)
    ox, oy = np.meshgrid(offsets, offsets)
    basis = np.stack([np.ones_like(ox), ox, oy, ox * ox + oy * oy]).astype(float).reshape(4, -1)
    products = (basis[:, None] * basis[None]).reshape(16, -1).T.copy()
    moments = np.column_stack([ox.ravel(), oy.ravel(), (ox * ox).ravel(), (oy * oy).ravel(), (ox * oy).ravel()]).astype(float)
    arrays = (offsets, ox * ox + oy * oy, basis, products, moments)
    for array in arrays:
        array.flags.writeable = False
    return _WindowGrid(*arrays)


def windows_around(patch: np.ndarray, peaks: np.ndarray, half: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``(n, k, k)`` window of ``patch`` around each peak (``(n, 2)`` x, y; k = 2·half + 1) and
    which of its pixels lie in the patch (edge pixels repeated outside it: they are masked out).

    Windows wholly inside the patch (the usual case: the patch is padded) are read as views of
    one strided array, one copy for all; otherwise every pixel is gathered by index.
    """
    h, w = patch.shape
    x, y = peaks[:, 0], peaks[:, 1]
    low, high = (peaks.min(axis=0), peaks.max(axis=0)) if len(peaks) else ((-1, -1), (w, h))
    if min(low) >= half and high[0] < w - half and high[1] < h - half:
        k = 2 * half + 1
        views = np.lib.stride_tricks.as_strided(patch, (h - k + 1, w - k + 1, k, k), patch.strides * 2, writeable=False)
        return views[y - half, x - half], np.True_
    offsets = np.arange(-half, half + 1)
    px = x[:, None] + offsets  # (n, k): the windows' columns and rows
    py = y[:, None] + offsets
    valid = ((py >= 0) & (py < h))[:, :, None] & ((px >= 0) & (px < w))[:, None, :]
    return patch[np.clip(py, 0, h - 1)[:, :, None], np.clip(px, 0, w - 1)[:, None, :]], valid


def _elongation(moments: np.ndarray) -> np.ndarray:
    """√(λ_max/λ_min) of each spot's second moments about its centroid, from its raw moments
    ``(n, 5)`` (x, y, x², y², xy, each over its total): ≈ 1 for one round glint, more for two
    blended ones."""
    mx, my = moments[:, 0], moments[:, 1]
    xx, yy, xy = moments[:, 2] - mx * mx, moments[:, 3] - my * my, moments[:, 4] - mx * my
    half_trace, half_gap = 0.5 * (xx + yy), np.sqrt(0.25 * (xx - yy) ** 2 + xy * xy)
    return np.sqrt((half_trace + half_gap) / np.maximum(half_trace - half_gap, 1e-9))


def _ring_levels(values: np.ndarray, ring: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The median and the 90th percentile of each candidate's annulus (``count`` pixels).

    Where crowding leaves no annulus, the window's 10th percentile stands for both. Sorted with
    the pixels outside the annulus last, so one sort serves every candidate.
    """
    n = len(values)
    ordered = np.sort(np.where(ring, values, np.inf).reshape(n, -1), axis=1)
    last = np.maximum(count - 1, 0)
    rows = np.arange(n)
    median = 0.5 * (ordered[rows, last // 2] + ordered[rows, (last + 1) // 2])
    high = ordered[rows, np.round(0.9 * last).astype(int)]
    if count.all():
        return median, high
    fallback = np.percentile(values, 10, axis=(1, 2))
    return np.where(count > 0, median, fallback), np.where(count > 0, high, fallback)


def _nearest_others(
    peaks: np.ndarray, offsets: np.ndarray, radius: np.ndarray, reach: float, neighbours: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """For every window pixel of every candidate (``peaks`` plus ``offsets`` in x and y): the
    squared distance to the nearest *other* candidate, and whether it lies within another
    candidate's window (``radius``), each ``(n, k, k)``.

    Only each candidate's ``neighbours`` nearest others within ``reach`` can come near its
    window, so only those are measured (cost linear in candidates), all at once: each
    candidate's others are laid out in slots (unused ones infinitely far), a squared distance
    is the sum of its x and y parts, and the slots are reduced (a minimum and an "any").
    """
    n, k = len(peaks), len(offsets)
    rows, other = _neighbour_pairs(peaks, reach, neighbours) if n > 1 else (np.zeros(0, int),) * 2
    if not len(rows):
        return np.full((n, k, k), np.inf, np.float32), np.zeros((n, k, k), bool)
    first = np.flatnonzero(np.diff(rows, prepend=-1))  # rows are sorted: each candidate's first pair
    slot = np.arange(len(rows)) - np.repeat(first, np.diff(np.append(first, len(rows))))
    gap = np.full((n, int(slot.max()) + 1, 2), np.inf, np.float32)
    gap[rows, slot] = peaks[rows] - peaks[other]
    reach2 = np.zeros(gap.shape[:2], np.float32)
    reach2[rows, slot] = (radius[other] + 0.5) ** 2
    step = offsets.astype(np.float32)
    d2 = ((gap[..., 1, None] + step) ** 2)[..., :, None] + ((gap[..., 0, None] + step) ** 2)[..., None, :]
    return d2.min(axis=1), (d2 <= reach2[..., None, None]).any(axis=1)


#: Up to this many candidates, their neighbours come from all pairwise distances (a k-d tree
#: costs more to build than a few hundred differences).
_PAIRWISE_CANDIDATES = 48


def _neighbour_pairs(peaks: np.ndarray, reach: float, neighbours: int) -> tuple[np.ndarray, np.ndarray]:
    """Each candidate's ``neighbours`` nearest others nearer than ``reach``, as pairs
    ``(candidate, other)`` sorted by candidate: the k-d tree's choice, from all pairwise
    distances where every candidate has at most ``neighbours`` such others (then the choice is
    all of them)."""
    n = len(peaks)
    if n <= _PAIRWISE_CANDIDATES:
        x, y = peaks[:, 0], peaks[:, 1]
        within = (x[:, None] - x) ** 2 + (y[:, None] - y) ** 2 < reach * reach
        within.flat[:: n + 1] = False  # not its own neighbour
        if within.sum(axis=1).max() <= neighbours:
            return np.nonzero(within)
    distance, others = cKDTree(peaks).query(peaks, k=min(n, neighbours + 1), distance_upper_bound=reach)
    rows, rank = np.nonzero(np.isfinite(distance[:, 1:]))  # rank 0 is the candidate itself
    return rows, others[rows, rank + 1]


def fit_gaussians_masked(
    level: np.ndarray, window: np.ndarray, top: np.ndarray, grid: _WindowGrid, ceiling: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Fit ``A·exp(−r²/2s²)`` to the unsaturated pixels of every candidate's window at once.

    A weighted linear least-squares fit of ``ln(I − b) = c0 + c1·x + c2·y + c3·(x² + y²)``
    (weights ``(I − b)²``, which undo the logarithm's noise amplification) over window pixels
    from 5 % to ``ceiling`` of the clip level above the background (a compressed frame rings
    just below the clip level: a clipped anchor's plateau shows 238–249 DN dips that would read
    as its peak). ``level`` ``(n, k, k)`` is each window above its background, ``top`` the clip
    level above it, ``grid`` the window's offsets from the peak pixel. Batched over candidates:
    one 4×4 normal system each. Returns the centre offsets, the Gaussian's volume ``2π·A·s²``
    and whether the fit is a peak inside the window.
    """
    top = top[:, None, None]
    use = window & (level < ceiling * top) & (level > 0.05 * top)
    weight = np.multiply(level, level, where=use, out=np.zeros_like(level))
    log_level = np.log(level, where=use, out=np.zeros_like(level))  # 0 (the log of 1) outside
    n = len(level)
    normal = (weight.reshape(n, -1) @ grid.products).reshape(n, 4, 4)
    rhs = (weight * log_level).reshape(n, -1) @ grid.basis.T
    ok = use.sum(axis=(1, 2)) >= 6
    safe = normal if ok.all() else np.where(ok[:, None, None], normal, np.eye(4))
    ok &= np.abs(np.linalg.det(safe)) > 1e-9
    if not ok.all():  # no system (the identity, solved for 0) where too few pixels or a singular one
        safe, rhs = np.where(ok[:, None, None], safe, np.eye(4)), np.where(ok[:, None], rhs, 0.0)
    coef = np.linalg.solve(safe, rhs[..., None])[..., 0]
    c0, c1, c2, c3 = coef.T
    ok &= c3 < 0
    c3 = np.where(ok, c3, -1.0)
    x0, y0 = -c1 / (2 * c3), -c2 / (2 * c3)
    half = grid.offsets[-1]
    ok &= (np.abs(x0) <= half) & (np.abs(y0) <= half)
    s2 = -1.0 / (2 * c3)
    volume = 2 * np.pi * np.exp(np.clip(c0 - c3 * (x0 * x0 + y0 * y0), -50, 50)) * s2
    return x0, y0, volume, ok
