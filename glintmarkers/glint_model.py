"""The glint image model: where each patch's glint falls, how big and bright it is, what a detector must expect.

One model for the designer's range checks (``glintdesign.checks``) and the runtime detector
(``glintmarkers.pipeline``), so that "check says the glints resolve" and "the detector finds
them" rest on the same numbers. A marker is placed on the calibration gaze axis at distance D
(centre at (0, 0, D) in the head frame, the wearer fixating it) and turned through an
orientation sweep. For every patch:

* its glint pixel is the optics model's exact forward projection of the patch centre
  (:meth:`glintmarkers.optics.Rig.project_to_glints`), and its footprint diameter g the mean
  extent of the projected rim;
* its blob is the footprint (a disc: variance g²/16) blurred by the camera: σ² = σ_blur² + g²/16,
  where σ_blur combines the lens PSF, the defocus disc and pixel integration
  (:func:`point_blur_sigma_px`; the renderer, ``glintmarkers.sim.render``, blurs by the same figure);
* its integrated signal follows :func:`glintmarkers.photometry.patch_glint_energy` (area,
  retroreflection at the observation and entrance angles, 1/D⁴, corneal Fresnel reflectance),
  scaled so that the calibration patch at the calibration distance has a peak of exactly
  ``detection_snr`` noise units; the peak is signal / (2πσ²);
* two glints are *resolved* when their summed profile midway between them falls to half the
  peak: for Gaussian blobs of σ₁ and σ₂ that is a separation ≥ √(8·ln 4)·σ₁₂ ≈ 3.33·σ₁₂ with
  σ₁₂² = (σ₁² + σ₂²)/2 — a threshold from the blur and the glint size alone.

:func:`expected_glints` condenses the model for a detector: for a library, a camera and a working
range, the blob sizes, neighbour spacings, marker spans and resolution margins the detector's
scales, windows, linking radii and lattice searches are derived from, so the same settings work
at 640×480, 1080p, 4K and 8K.

Examples
--------
>>> from glintmarkers.bundled import open_library
>>> from glintmarkers.optics import Camera, Rig
>>> scales = expected_glints(open_library("paper-3x3"), GlintImaging(), 2.0, 4.0)
>>> round(scales.cell_px[0], 1), round(scales.cell_px[1], 1), scales.resolvable_at_near
(5.3, 15.5, True)
>>> small = GlintImaging(rig=Rig.paper_prototype(Camera.paper_default().scaled(640, 480)))
>>> expected_glints(open_library("paper-3x3"), small, 2.0, 2.0).resolvable_at_all
False
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from glintmarkers.errors import UsageError
from glintmarkers.frames import marker_points_in_head, rotation_from_angles
from glintmarkers.layout import MarkerLayout, Patch, PatchRole
from glintmarkers.optics import Rig
from glintmarkers.photometry import SHEETINGS, patch_glint_energy

#: Gaussian PSF of the paper prototype's lens at the cornea, px (σ_spot ≈ 1 px, ``optics.md``).
LENS_PSF_SIGMA_PX = 1.0
#: Radius of its defocus disc, px.
DEFOCUS_RADIUS_PX = 0.8
#: Separation, in blob standard deviations, at which two equal Gaussian glints dip to half their peak.
RESOLUTION_FACTOR = float(np.sqrt(8.0 * np.log(4.0)))
#: Unit offsets of the four rim points used to measure a glint's footprint.
_RIM = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


def point_blur_sigma_px(psf_sigma_px: float = LENS_PSF_SIGMA_PX, defocus_radius_px: float = DEFOCUS_RADIUS_PX) -> float:
    """Total blur of a point glint, px: lens PSF, defocus disc (radius²/4) and pixel box (1/12) in quadrature.

    >>> round(point_blur_sigma_px(), 3)
    1.115
    """
    return math.sqrt(psf_sigma_px**2 + defocus_radius_px**2 / 4.0 + 1.0 / 12.0)


def marker_pose(orientation_deg: np.ndarray, distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """R_HM and the marker centre (metres) for yaw/pitch/roll on the calibration gaze axis."""
    yaw, pitch, roll = (float(a) for a in orientation_deg)
    return rotation_from_angles(yaw, pitch, roll), np.array([0.0, 0.0, float(distance_m)])


@dataclass(frozen=True)
class GlintImaging:
    """How the eye camera images a glint, and the orientations a marker is judged over.

    Parameters
    ----------
    rig : Rig
        Eye camera, eye and LED (default: the paper's prototype).
    psf_sigma_px : float
        Standard deviation of the camera's blur on a point glint, pixels; by default the
        renderer's (:func:`point_blur_sigma_px`: lens PSF 1.0 px, defocus disc of radius 0.8 px
        and pixel integration in quadrature, ≈ 1.115 px), so that checks, renders and the
        detector agree.
    sheeting : str
        Retroreflective material of every patch (``glintmarkers.photometry.SHEETINGS``).
    noise_dn : float
        Image noise on the pupil background (shot noise of ≈ 22 DN plus read noise), DN.
    headroom_dn : float
        Glint headroom above the pupil background before clipping (255 − 22 DN).
    detection_snr : float
        Peak signal-to-noise a glint needs to be detected reliably.
    calibration_patch_mm, calibration_distance_m, calibration_fraction : float
        The photometric calibration: this patch at this distance reaches ``detection_snr`` in this
        fraction of the sweep's orientations (the paper's patch-size study: 16 mm patches were
        detected in 89–91 % of frames at 5 m).
    yaw_limit_deg, pitch_limit_deg, sweep_step_deg : float
        The orientation sweep (the paper's robot arm: yaw ±45°, pitch ±30°).
    """

    rig: Rig = field(default_factory=Rig.paper_prototype)
    psf_sigma_px: float = point_blur_sigma_px()
    sheeting: str = "diamond-grade"
    noise_dn: float = 5.0
    headroom_dn: float = 233.0
    detection_snr: float = 5.0
    calibration_patch_mm: float = 16.0
    calibration_distance_m: float = 5.0
    calibration_fraction: float = 0.90
    yaw_limit_deg: float = 45.0
    pitch_limit_deg: float = 30.0
    sweep_step_deg: float = 15.0

    def __post_init__(self) -> None:
        for label, value in (("the PSF sigma", self.psf_sigma_px), ("the image noise", self.noise_dn)):
            if not 0 < value < math.inf:
                raise UsageError(f"{label} must be a positive number, got {value:g}")
        if self.sheeting not in SHEETINGS:
            raise UsageError(f"unknown sheeting {self.sheeting!r} (known: {', '.join(SHEETINGS)})")

    def orientations(self) -> np.ndarray:
        """The sweep as (k, 3) yaw, pitch, roll in degrees (roll 0), limits included."""
        yaws = _symmetric_steps(self.yaw_limit_deg, self.sweep_step_deg)
        pitches = _symmetric_steps(self.pitch_limit_deg, self.sweep_step_deg)
        return np.array([(yaw, pitch, 0.0) for yaw in yaws for pitch in pitches])


def _symmetric_steps(limit: float, step: float) -> np.ndarray:
    count = max(1, int(np.ceil(limit / step - 1e-9)))
    return np.linspace(-limit, limit, 2 * count + 1)


@dataclass(frozen=True)
class GlintImages:
    """Glints of a set of patches over k poses (arrays shaped (k, n) or (k, n, 2)).

    ``signal_dn_px2`` is the integrated glint signal, ``peak_dn`` its unclipped peak above the
    pupil background, ``snr`` the clipped peak over the image noise; ``pair_thresholds_px`` is the
    separation each pair of glints needs to be resolved.
    """

    pixels: np.ndarray
    visible: np.ndarray
    over_pupil: np.ndarray
    footprint_px: np.ndarray
    sigma_px: np.ndarray
    signal_dn_px2: np.ndarray
    peak_dn: np.ndarray
    snr: np.ndarray

    @cached_property
    def separations_px(self) -> np.ndarray:
        """Pairwise glint distances (k, n, n), infinite on the diagonal."""
        diff = self.pixels[:, :, None, :] - self.pixels[:, None, :, :]
        distances = np.linalg.norm(diff, axis=-1)
        n = distances.shape[1]
        distances[:, np.arange(n), np.arange(n)] = np.inf
        return distances

    @cached_property
    def pair_thresholds_px(self) -> np.ndarray:
        variance = self.sigma_px**2
        return RESOLUTION_FACTOR * np.sqrt(0.5 * (variance[:, :, None] + variance[:, None, :]))


class GlintModel:
    """Evaluate :class:`GlintImages` of patches for an imaging model (photometry calibrated once)."""

    def __init__(self, imaging: GlintImaging):
        self.settings = imaging
        self.rig: Rig = imaging.rig
        self.sheeting = SHEETINGS[imaging.sheeting]
        reference = Patch(0.0, 0.0, imaging.calibration_patch_mm, PatchRole.CORNER, 0, 0)
        energy, sigma = self._energy_and_sigma([reference], imaging.orientations(), imaging.calibration_distance_m)
        relative_peak = np.quantile(energy / (2.0 * np.pi * sigma**2), 1.0 - imaging.calibration_fraction)
        self._peak_per_energy = imaging.detection_snr * imaging.noise_dn / relative_peak

    def images(self, patches: tuple[Patch, ...] | list[Patch], orientations: np.ndarray, distance_m: float) -> GlintImages:
        """Glints of ``patches`` for every orientation (k, 3) at ``distance_m``."""
        orientations = np.atleast_2d(np.asarray(orientations, dtype=float))
        projection, rim = self._project(patches, orientations, distance_m)
        energy, sigma = self._photometry(patches, orientations, distance_m, projection, rim)
        signal = self._peak_per_energy * energy
        peak = signal / (2.0 * np.pi * sigma**2)
        headroom = self.settings.headroom_dn
        return GlintImages(
            pixels=projection["pixels"],
            visible=projection["visible"],
            over_pupil=projection["over_pupil"],
            footprint_px=rim,
            sigma_px=sigma,
            signal_dn_px2=signal,
            peak_dn=peak,
            snr=np.minimum(peak, headroom) / self.settings.noise_dn,
        )

    # ---- internals -----------------------------------------------------------------------------
    def _energy_and_sigma(self, patches, orientations, distance_m):
        projection, rim = self._project(patches, orientations, distance_m)
        return self._photometry(patches, orientations, distance_m, projection, rim)

    def _project(self, patches, orientations, distance_m):
        """One vectorised projection of every patch centre and rim point for every orientation."""
        centres = np.array([[p.x, p.y] for p in patches])
        radii = np.array([p.diameter / 2.0 for p in patches])
        rims = centres[:, None, :] + radii[:, None, None] * _RIM[None, :, :]
        local = np.concatenate([centres, rims.reshape(-1, 2)])
        head = np.stack([marker_points_in_head(local, *marker_pose(o, distance_m)) for o in orientations])
        k, n = len(orientations), len(patches)
        glints = self.rig.project_to_glints(head.reshape(-1, 3))
        pixels = glints.pixels.reshape(k, -1, 2)
        rim_px = pixels[:, n:].reshape(k, n, 4, 2)
        footprint = 0.5 * (
            np.linalg.norm(rim_px[:, :, 0] - rim_px[:, :, 1], axis=-1)
            + np.linalg.norm(rim_px[:, :, 2] - rim_px[:, :, 3], axis=-1)
        )
        projection = {
            "pixels": pixels[:, :n],
            "visible": glints.visible.reshape(k, -1)[:, :n],
            "over_pupil": glints.over_pupil.reshape(k, -1)[:, :n],
            "reflection_mm": glints.reflection_points_head_mm.reshape(k, -1, 3)[:, :n],
            "points_mm": head[:, :n] * 1000.0,
        }
        return projection, footprint

    def _photometry(self, patches, orientations, distance_m, projection, footprint):
        rig = self.rig
        normals = np.stack([marker_pose(o, distance_m)[0][:, 2] for o in orientations])[:, None, :]
        diameters = np.array([p.diameter for p in patches])[None, :]
        energy, _ = patch_glint_energy(
            projection["points_mm"],
            projection["reflection_mm"],
            normals,
            diameters,
            rig.camera_position,
            rig.led_position,
            self.sheeting,
        )
        sigma = np.sqrt(self.settings.psf_sigma_px**2 + footprint**2 / 16.0)
        return energy, sigma


def full_grid(layout: MarkerLayout) -> MarkerLayout:
    """The same geometry with every cell filled: the superset of every code's patches."""
    return replace(layout, code=(1 << layout.n_bits) - 1, id=None, name="")


def geometries(library) -> dict[tuple, list[MarkerLayout]]:
    """The library's layouts grouped by geometry (grid, pitch, sizes, anchor corner)."""
    groups: dict[tuple, list[MarkerLayout]] = {}
    for layout in library:
        key = (layout.grid, round(layout.pitch, 3), layout.patch_diameter, layout.anchor_diameter, layout.anchor_corner.value)
        groups.setdefault(key, []).append(layout)
    return groups


def line_triples(grid: int) -> list[tuple[tuple[int, int], tuple[int, int], tuple[int, int]]]:
    """Every three consecutive (row, col) cells along a row or a column of a ``grid``×``grid`` marker."""
    rows = [((r, c), (r, c + 1), (r, c + 2)) for r in range(grid) for c in range(grid - 2)]
    return rows + [((r, c), (r + 1, c), (r + 2, c)) for c in range(grid) for r in range(grid - 2)]


def line_unevenness(points: np.ndarray) -> np.ndarray:
    """For ``(..., 3, 2)`` glints on three consecutive cells of a line: ``|p₀ − 2p₁ + p₂|`` over the product of the two gaps (1/px).

    0 for evenly spaced glints; perspective gives about the gaps' change over their product,
    which the glints' spreading (a nearer marker) grows in step with its depth over its distance.
    """
    first, second = points[..., 1, :] - points[..., 0, :], points[..., 2, :] - points[..., 1, :]
    product = np.linalg.norm(first, axis=-1) * np.linalg.norm(second, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.linalg.norm(second - first, axis=-1) / product


# ---- what a detector must expect -----------------------------------------------------------------
@dataclass(frozen=True)
class GlintScales:
    """What a library's glints look like on one camera over a working range (pixels).

    Every interval is (smallest, largest) over the library's geometries, the distances
    ``near_m``..``far_m`` and the orientation sweep.

    Attributes
    ----------
    blob_sigma_px : (float, float)
        Standard deviation of a glint's blob (blur and footprint).
    point_sigma_px : float
        The blur of a point glint (a spurious spot, a far patch).
    cell_px : (float, float)
        Image distance between glints of adjacent cells (row or column neighbours).
    span_px : (float, float)
        Image length of a marker's edge, corner to adjacent corner.
    edge_ratio : float
        Largest ratio of a marker's two adjacent edge lengths (foreshortening).
    corner_angle_deg : (float, float)
        Smallest and largest image angle at a marker corner.
    unevenness_per_px : float
        Largest unevenness of a marker's rows and columns, per pixel of their spacing: for
        three glints on consecutive cells of a row or column, the length of their second
        difference (``p₀ − 2p₁ + p₂``, 0 for evenly spaced cells) over the product of their two
        gaps. Perspective makes it: the marker's depth over its distance, which grows as its
        glints spread (about 0.004 per px on the 4K prototype at 1–5 m).
    threshold_px : float
        Separation two point-sized glints need to be resolved (:data:`RESOLUTION_FACTOR` · σ).
    margin_near, margin_far : float
        Worst neighbour separation over its resolution threshold at ``near_m`` and ``far_m``
        (below 1: some neighbouring glints merge), as ``glint-design check`` judges it.
    worst_near_px : (float, float)
        That worst pair at ``near_m``: its separation and the separation it needs.
    facing_margin_near : float
        The same margin for the marker facing the eye at ``near_m``: the most favourable case,
        below 1 when no glint of the library can be resolved anywhere in the range.
    max_dots : int
        The most glints one marker of the library shows.
    grids : tuple of int
        The library's grid sizes.
    """

    near_m: float
    far_m: float
    blob_sigma_px: tuple[float, float]
    point_sigma_px: float
    cell_px: tuple[float, float]
    span_px: tuple[float, float]
    edge_ratio: float
    corner_angle_deg: tuple[float, float]
    unevenness_per_px: float
    threshold_px: float
    margin_near: float
    margin_far: float
    worst_near_px: tuple[float, float]
    facing_margin_near: float
    max_dots: int
    grids: tuple[int, ...]

    @classmethod
    def prototype(cls) -> GlintScales:
        """The paper's two bundled libraries on its 4K prototype camera over 1–5 m.

        What a stage called without the optics assumes (the detector always passes its own).
        """
        return _prototype_scales()

    @property
    def resolvable_at_near(self) -> bool:
        """Whether neighbouring glints resolve at the near end of the range in every orientation of the sweep."""
        return self.margin_near >= 1.0

    @property
    def resolvable_at_all(self) -> bool:
        """Whether they resolve in the most favourable case (near end, facing the eye); if not, nothing can be read."""
        return self.facing_margin_near >= 1.0

    def marker_area_px2(self) -> float:
        """The image area one marker needs at the far end, with a quiet zone of one cell around it."""
        return (self.span_px[0] + 2.0 * self.cell_px[0]) ** 2

    def describe(self) -> dict[str, Any]:
        """JSON-ready numbers, rounded for a report."""
        return {
            "range_m": [self.near_m, self.far_m],
            "blob_sigma_px": [round(v, 3) for v in self.blob_sigma_px],
            "cell_px": [round(v, 3) for v in self.cell_px],
            "span_px": [round(v, 3) for v in self.span_px],
            "threshold_px": round(self.threshold_px, 3),
            "margin_near": round(self.margin_near, 3),
            "margin_far": round(self.margin_far, 3),
        }


@functools.lru_cache(maxsize=1)
def _prototype_scales() -> GlintScales:
    from glintmarkers.bundled import open_library

    layouts = [layout for name in ("paper-3x3", "paper-board-4x4") for layout in open_library(name)]
    return expected_glints(layouts, GlintImaging(), 1.0, 5.0)


def expected_glints(library, imaging: GlintImaging, near_m: float, far_m: float) -> GlintScales:
    """:class:`GlintScales` of ``library`` (any iterable of layouts) on ``imaging.rig`` over ``near_m``..``far_m``.

    Evaluates the full grid of every geometry at both ends of the range over the sweep (plus the
    marker facing the eye); the middle of the range lies between them, since glint spacing and
    size shrink monotonically with distance.
    """
    if not 0 < near_m <= far_m:
        raise UsageError(f"range must satisfy 0 < near ≤ far, got {near_m:g} m..{far_m:g} m")
    groups = geometries(library)
    if not groups:
        raise UsageError("the library has no layouts")
    model = GlintModel(imaging)
    orientations = np.vstack([np.zeros((1, 3)), imaging.orientations()])
    sigma, cell, span, ratio, angles, margins = [], [], [], [], [], {near_m: [], far_m: []}
    unevenness = []
    worst, facing = (np.inf, np.nan, np.nan), np.inf
    for layouts in groups.values():
        grid_layout = full_grid(layouts[0])
        patches = grid_layout.patches()
        index = {(p.row, p.col): i for i, p in enumerate(patches)}
        g = grid_layout.grid
        adjacent = [
            (index[(r, c)], index[(r + dr, c + dc)])
            for (r, c) in index
            for dr, dc in ((0, 1), (1, 0))
            if (r + dr, c + dc) in index
        ]
        corners = [index[cell] for cell in ((0, 0), (0, g - 1), (g - 1, g - 1), (g - 1, 0))]
        lines = np.array([[index[cell] for cell in triple] for triple in line_triples(g)], dtype=int).reshape(-1, 3)
        for distance in dict.fromkeys((near_m, far_m)):
            images = model.images(patches, orientations, distance)
            seen = images.visible.all(axis=1)
            if not seen.any():
                continue
            pixels = images.pixels[seen]
            sigma.append(images.sigma_px[seen].ravel())
            a, b = np.array(adjacent).T
            cell.append(np.linalg.norm(pixels[:, a] - pixels[:, b], axis=-1).ravel())
            quad = pixels[:, corners]
            edges = np.roll(quad, -1, axis=1) - quad
            lengths = np.linalg.norm(edges, axis=-1)
            span.append(lengths.ravel())
            ratio.append(np.maximum(lengths, np.roll(lengths, 1, axis=1)) / np.minimum(lengths, np.roll(lengths, 1, axis=1)))
            cosine = -np.sum(edges * np.roll(edges, 1, axis=1), axis=-1) / (lengths * np.roll(lengths, 1, axis=1))
            angles.append(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))).ravel())
            unevenness.append(line_unevenness(pixels[:, lines]).ravel())
            separation, needed = images.separations_px[seen], images.pair_thresholds_px[seen]
            margin = separation / needed
            at = np.unravel_index(np.nanargmin(margin), margin.shape)
            margins[distance].append(float(margin[at]))
            if distance == near_m and margin[at] < worst[0]:
                worst = (float(margin[at]), float(separation[at]), float(needed[at]))
            if distance == near_m and seen[0]:
                facing = min(facing, float(np.nanmin(margin[0])))  # orientation 0 faces the eye
    if not sigma:
        raise UsageError(f"no marker of the library is visible on the cornea at {near_m:g}–{far_m:g} m")
    cell_all, span_all, angle_all = np.concatenate(cell), np.concatenate(span), np.concatenate(angles)
    sigma_all = np.concatenate(sigma)
    return GlintScales(
        near_m=float(near_m),
        far_m=float(far_m),
        blob_sigma_px=(float(sigma_all.min()), float(sigma_all.max())),
        point_sigma_px=float(imaging.psf_sigma_px),
        cell_px=(float(cell_all.min()), float(cell_all.max())),
        span_px=(float(span_all.min()), float(span_all.max())),
        edge_ratio=float(np.concatenate([r.ravel() for r in ratio]).max()),
        corner_angle_deg=(float(angle_all.min()), float(angle_all.max())),
        unevenness_per_px=float(np.concatenate(unevenness).max(initial=0.0)),
        threshold_px=RESOLUTION_FACTOR * float(imaging.psf_sigma_px),
        margin_near=min(margins[near_m], default=0.0),
        margin_far=min(margins[far_m], default=0.0),
        worst_near_px=(worst[1], worst[2]),
        facing_margin_near=facing if np.isfinite(facing) else 0.0,
        max_dots=max(layout.dot_count for layout in library),
        grids=tuple(sorted({layout.grid for layout in library})),
    )
