"""Identify the markers in glint clusters: hypothesise corners, verify the lattice, read the code.

A cluster may hold one marker, several (markers close together), stray glints, or nothing
readable. Identification is hypothesise-and-verify on the marker lattice, so its cost grows
with the number of glints, never with the number of their subsets:

1. **Hypotheses** (per cluster): every glint that is no blend of two unresolved glints
   (markedly more elongated than the rest) is tried as the orientation anchor A, brightest
   first. Its ``max_neighbours`` nearest glints of the cluster at a marker-edge distance
   (``GlintScales.span_px``: the optics over the working range) that do not outshine A by more
   than ``anchor_ratio`` are the candidate adjacent corners B (next, clockwise on the marker)
   and D (previous), so every corner about as bright as the brightest is tried as the anchor:
   a turned board's near corner can rival it, and competing rotations that read different IDs
   make the marker ambiguous, never a guess. A pair is kept when its turn has the corneal
   mirror's handedness (the marker's clockwise order appears *counter-clockwise* in the eye
   image when ``mirrored``), its edge ratio and corner angle are ones a turned marker shows
   (the optics' range over the sweep, widened by ``edge_ratio_margin`` and
   ``corner_angle_margin_deg``: a lattice sheared further runs across neighbouring markers),
   and a glint sits where the parallelogram's fourth corner C falls; the four must be nearly a
   parallelogram (:func:`corner_skew`). At most ``max_neighbours``·(``max_neighbours`` − 1)/2
   pairs per anchor, within a budget per cluster (``budget_per_glint`` × its glints) and per
   frame (:meth:`IdentifyParams.frame_budget`: sized from the glints the library's markers can
   show at once): a cluster whose hypotheses run out is rejected (``budget``).
2. **Verification**, for all clusters' hypotheses at once, vectorised, for every family of
   the library (layouts of one grid and anchor corner): the homography from the four corners
   to the family's lattice maps every glint into cell units. Glints within ``cell_tolerance``
   (Euclidean, in cells) of one of the grid's own cells are inliers (one per cell, the
   nearest); a least-squares homography over them is refitted, and only glints within
   ``inlier_tolerance`` of its cells stay inliers (refitted once more; the worst of them is
   judged by the fit without it, since a fit leans towards every glint it includes). So a
   stray spot a quarter cell from a corner or an empty cell is an *outlier*, and a spot
   exactly on an empty cell is a bit error that only the family's distance can absorb. At
   most ``max_border`` glints may sit on the lattice just outside the grid (a marker's quiet
   zone is empty; a sub-grid of a larger pattern has neighbours there) and at most
   ``max_outlier_fraction`` unexplained glints per inlier inside it (a lattice spanning
   several markers holds their other glints); the RMS residual must stay below
   ``max(max_error_blur × blur σ, max_error_fraction × cell spacing)``.
3. **Code**: a bit is 1 where an inlier sits and 0 where none does — an empty cell is
   evidence — or an *erasure* where the cell lies outside the :class:`ReadableRegion` (off the
   pupil, or under a lid or lashes). The reading decodes to the library codes nearest on the
   unerased bits when ``2·errors + erasures < d`` (d: the family's minimum Hamming distance)
   and errors ≤ ``max_bit_errors``. Glints inside the grid that are not its patches are the
   reading's outliers, reported with it.
4. **Decision**: readings that share glints compete, and the set of non-overlapping readings
   that explains the most glints is kept (greedy by inliers, then improved by exchanging one
   kept reading for several): a sub-grid of a larger pattern, a grid spanning two neighbouring
   markers or a parallelogram of stray spots explains fewer glints than the markers it
   overlaps, so a group of neighbouring markers is read marker by marker. A lattice that fits
   but decodes to no code competes too — it may be the best explanation of its glints (a
   marker with a hidden cell), and then nothing is read there. Ties go to a decoded reading,
   then to fewer unexplained glints in and around the grid, then to the lower error. A kept
   reading is dropped as *ambiguous* — no ID, never a guess — when a reading of another ID on
   its glints, displacing nothing else, explains as many with an error within
   ``ambiguity_ratio`` (plus a slack), or when one reading fits two IDs (one code at two
   pitches). A rival whose own glints read as another ID as well (a lattice without
   orientation: its corners alike, each tried as the anchor) names no ID and is no credible
   rival; kept, such a reading is ambiguous itself. So is a kept reading whose rows or columns
   are spaced more unevenly than a marker's perspective allows (``unevenness_margin``) when
   another ID reads evenly and markedly better on part of its glints: a lattice stretched over
   one marker's rows and the next marker's across the gap. What no reading explains is
   regrouped and reported as rejected, with the furthest stage any hypothesis on it reached.

``mirrored=False`` reads patterns as printed (a camera looking at markers directly).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import cv2
import numpy as np
from scipy.spatial import cKDTree

from glintmarkers.dictionary import MarkerDictionary
from glintmarkers.ellipse import Ellipse
from glintmarkers.glint_model import GlintScales, line_triples, point_blur_sigma_px
from glintmarkers.layout import Corner, MarkerLayout, bit_cells, cell_centre
from glintmarkers.library import LayoutLibrary
from glintmarkers.params import Params, setting
from glintmarkers.pipeline.clusters import ClusterParams, glint_groups
from glintmarkers.pipeline.results import Cluster, Glint, Identification, Pupil, Rejection

#: Corners clockwise as seen from the marker's front, starting top-left (``Corner``'s own order).
_CLOCKWISE = tuple(Corner)

#: Why a cluster yields no marker, in the order identification gets further: a rejected group
#: reports the furthest any of its hypotheses reached.
REASONS = ("no-corners", "residual", "undecodable", "ambiguous")

#: A k-d tree look-up bounded by a distance returns only neighbours strictly nearer: the bound is
#: widened by this factor so a glint exactly at a tolerance is still found (then judged by ``<=``).
_BOUND_SLACK = 1.0 + 1e-9

#: Hypotheses are verified on their local glints only in a frame of more than this many times
#: their count (:func:`_local_glints`): a cost switch, the readings are the same either way.
_LOCAL_ABOVE = 2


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
        return cls(pupil.ellipse, grey, pupil.dark_below)

    def contains(self, points: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
        """For ``(n, 2)`` pixel positions: inside the ellipse, with the median of 8 samples on a
        circle of ``radius`` (one per point, or one for all) around each darker than ``dark_below``."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        ok = self.ellipse.normalised_radius(pts) <= self.inside
        if self.frame is None or not ok.any():
            return ok
        angles = np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)
        radius = np.broadcast_to(np.asarray(radius, dtype=float), (len(pts),))[:, None, None]
        ring = pts[:, None, :] + radius * np.stack([np.cos(angles), np.sin(angles)], axis=-1)[None]
        maps = ring.astype(np.float32)
        samples = cv2.remap(self.frame, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return ok & (np.median(samples.reshape(len(pts), -1), axis=1) < self.dark_below)


@dataclass(frozen=True)
class IdentifyParams(Params):
    """Settings of the identification stage (lengths in cells or in the camera's blur σ, so they hold at any resolution)."""

    title: ClassVar[str] = "The identification stage (`glintmarkers.pipeline.identify`)."

    mirrored: bool = setting(
        True,
        "",
        "Read patterns as the cornea mirrors them (corners counter-clockwise on screen); false for a camera looking at markers directly.",
    )
    anchor_ratio: float = setting(
        1.3,
        "",
        "A corner is tried as the anchor when no other corner outshines it by more than this: an unclear anchor gives competing readings (no ID if they differ).",
    )
    blend_elongation: float = setting(
        1.2,
        "",
        "A glint more elongated than this times the cluster's median is two unresolved glints (single glints stay below 1.11 of it, raw or mp4): never the anchor.",
    )
    max_neighbours: int = setting(
        16,
        "glints",
        "Candidate adjacent corners per anchor (its nearest glints at a marker-edge distance): bounds the hypotheses per glint.",
    )
    span_margin: float = setting(
        0.25,
        "",
        "A marker edge may be this fraction shorter or longer than the optics predict over the working range (camera and eye differ from the model).",
    )
    edge_ratio_margin: float = setting(
        1.25,
        "",
        "A hypothesis' two edges at the anchor may differ by this factor more than the optics predict for a turned marker (≈ 1.4–1.5 at 45° yaw, 30° pitch).",
    )
    corner_angle_margin_deg: float = setting(
        10.0,
        "degrees",
        "Its corner angle may lie this far outside the optics' range (≈ 62°–125°): a lattice sheared further runs across neighbouring markers.",
    )
    max_skew: float = setting(
        0.1,
        "",
        "Largest gap between the corners' diagonal midpoints over their mean length: rendered boards stay below 0.052, three corners and an edge glint give about 0.2.",
    )
    cell_tolerance: float = setting(
        0.3, "cells", "Euclidean distance from a cell within which a glint is taken for the first least-squares fit."
    )
    inlier_tolerance: float = setting(
        0.15,
        "cells",
        "Distance from a cell of the refitted homography within which a glint is an inlier: true glints stay below 0.1 (36 cm board, 1 m); a spot ¼ cell off does not.",
    )
    max_error_blur: float = setting(
        0.45,
        "blur σ",
        "Largest RMS residual of the least-squares homography over the inliers, in units of the camera's point blur (0.5 px on the 4K rig) ...",
    )
    max_error_fraction: float = setting(
        0.04, "cell spacings", "... or this fraction of the cell spacing, if larger (close markers, whose glints are large)."
    )
    unevenness_margin: float = setting(
        1.25,
        "",
        "A reading whose rows or columns are spaced more unevenly than this times the optics' perspective over the sweep ...",
    )
    unevenness_noise_blur: float = setting(
        0.1,
        "blur σ",
        "... plus this many of the camera's point blur is uneven: ambiguous if another ID reads evenly and better on part of its glints (a lattice across two markers).",
    )
    max_bit_errors: int = setting(
        1, "bits", "Most ID bits a reading may differ from its code (and only while 2·errors + erasures < d)."
    )
    max_border: int = setting(
        0,
        "glints",
        "Glints allowed on the lattice just outside a reading's grid, where a marker's quiet zone has none (a sub-grid of a larger pattern or a stretched lattice has).",
    )
    max_outlier_fraction: float = setting(
        0.5,
        "inliers",
        "Most unexplained glints inside a reading's grid, per inlier: stray spots inside a marker are few, a lattice spanning several markers holds their other glints.",
    )
    ambiguity_ratio: float = setting(
        1.5,
        "",
        "A reading of another ID scoring as well and within this factor (plus the slack) of the kept error makes the marker ambiguous: no ID.",
    )
    ambiguity_slack_blur: float = setting(
        0.09,
        "blur σ",
        "Added to that limit so two near-perfect readings (errors of a few hundredths of a pixel) still count as ambiguous.",
    )
    local_glints_per_cell: int = setting(
        8,
        "glints",
        "In a frame of over twice as many, a hypothesis is verified on this many glints per cell of its grid nearest it (on all if it reaches further): same readings.",
    )
    budget_per_glint: int = setting(
        120,
        "hypotheses",
        "Most corner pairs examined per glint of a cluster (the default neighbours need ≤ 120): lower it to bound a cluster harder; past it, `budget`.",
    )
    budget_per_frame: int | None = setting(
        None,
        "hypotheses",
        "Most corner pairs examined per frame, clusters beyond it rejected (`budget`); null sizes it from the library (`frame_budget`): 28 800 for paper-3x3.",
    )
    budget_stray_glints: int = setting(
        32,
        "glints",
        "The library-sized frame budget covers all glints of the library's markers in view at once (each ID once) and this many stray ones (the glint stage's allowance)",
    )

    def frame_budget(self, index: LayoutIndex) -> int:
        """The corner pairs one frame may examine: ``budget_per_frame``, or sized from the library.

        A frame shows each of the library's IDs at most once (a second copy of a marker is never
        reported), so its markers put at most ``index.glints_in_view`` glints in view; with
        ``budget_stray_glints`` more, at ``budget_per_glint`` pairs each, every cluster of a
        frame the library can explain is searched in full, and a frame of junk glints (a
        reflection streak, hundreds of maxima in chains) runs out after as many pairs as the
        library's markers would need: a small library rejects it sooner than a large one.
        """
        if self.budget_per_frame is not None:
            return self.budget_per_frame
        return self.budget_per_glint * (index.glints_in_view + self.budget_stray_glints)


@dataclass(frozen=True)
class Family:
    """Library layouts that share a grid and an anchor corner, hence one reading procedure.

    Geometry is in *cell units* (marker-frame coordinates divided by the pitch), so layouts of
    one grid but different pitches read the same way; the pitch only matters for the pose.
    ``lattice`` holds each cell's (col, row), the coordinates the reading's homography maps;
    ``lines`` every three consecutive cells of a row or column (indices into ``cells``), whose
    glints a reading's evenness is judged by.
    """

    grid: int
    anchor_corner: Corner
    layout_ids: tuple[int, ...]
    codes: np.ndarray
    distance: int
    cells: np.ndarray
    corner_cells: np.ndarray
    bit_cells: np.ndarray
    lattice: np.ndarray = field(repr=False)
    lines: np.ndarray = field(repr=False)


class LayoutIndex:
    """A library prepared for reading: families, cell templates and patch lookup by cell.

    Each family reads against its grid's marker dictionary (``LayoutLibrary.dictionary_for``),
    whose distance was verified when the library was made, so building the index is linear in
    the library's size.
    """

    def __init__(self, library: LayoutLibrary):
        self.library = library
        groups: dict[tuple[int, Corner], list[MarkerLayout]] = {}
        for layout in library:
            groups.setdefault((layout.grid, layout.anchor_corner), []).append(layout)
        self.families = tuple(
            _family(grid, corner, layouts, library.dictionary_for((grid, corner)).decoding_distance)
            for (grid, corner), layouts in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1].value))
        )
        self._patch_of_cell: dict[int, dict[tuple[int, int], int]] = {}  # filled as layouts are read
        #: Glints of every layout of the library, each once: the most its markers can show in one frame.
        self.glints_in_view = sum(len(layout.patches()) for layout in library)

    def layout(self, layout_id: int) -> MarkerLayout:
        return self.library.get(layout_id)

    def patch_index(self, layout_id: int, cell: tuple[int, int]) -> int | None:
        cells = self._patch_of_cell.get(layout_id)
        if cells is None:
            patches = self.layout(layout_id).patches()
            cells = self._patch_of_cell[layout_id] = {(p.row, p.col): i for i, p in enumerate(patches)}
        return cells.get(cell)


def _family(grid: int, anchor_corner: Corner, layouts: list[MarkerLayout], distance: int | None = None) -> Family:
    """The family of ``layouts``; ``distance`` is its dictionary's decoding distance (derived from
    the layouts' codes when not given)."""
    if distance is None:
        distance = MarkerDictionary(grid, tuple(layout.code for layout in layouts), anchor_corner=anchor_corner).decoding_distance
    rows, cols = np.meshgrid(np.arange(grid), np.arange(grid), indexing="ij")
    cells = np.column_stack(cell_centre(grid, 1.0, rows.ravel(), cols.ravel())).astype(float)  # unit pitch
    start = _CLOCKWISE.index(anchor_corner)
    clockwise = [_CLOCKWISE[(start + k) % 4].cell(grid) for k in range(4)]
    corner_cells = np.array([r * grid + c for r, c in clockwise])
    bits = np.array([r * grid + c for r, c in bit_cells(grid)], dtype=int)  # empty for a 2×2 grid
    words = np.array([layout.code for layout in layouts], dtype=np.int64)
    codes = ((words[:, None] >> np.arange(len(bits))) & 1).astype(bool)
    lattice = np.column_stack([cols.ravel(), rows.ravel()]).astype(float)
    lines = np.array([[r * grid + c for r, c in triple] for triple in line_triples(grid)], dtype=int).reshape(-1, 3)
    return Family(grid, anchor_corner, tuple(l.id for l in layouts), codes, distance, cells, corner_cells, bits, lattice, lines)


# ---- readings --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Reading:
    """One verified hypothesis: which cluster glints sit on which cells, and what they decode to.

    Indices (``glints``, ``outliers``) index the frame's glints; ``cells`` the (row, col)
    of each of ``glints``; ``homography`` maps the family's (col, row) lattice to pixels.
    ``layout_ids`` is empty when the lattice fits but its cells decode to no code. ``lines``
    counts its rows and columns with glints on three consecutive cells, and ``uneven`` says one
    of them is spaced more unevenly than perspective makes a marker's (:func:`_unevenly_spaced`).
    """

    family: Family
    layout_ids: tuple[int, ...]
    bit_errors: int
    glints: tuple[int, ...]
    cells: tuple[tuple[int, int], ...]
    erasures: tuple[int, ...]
    outliers: tuple[int, ...]
    border: int
    homography: np.ndarray
    error_px: float
    spacing_px: float
    lines: int
    uneven: bool

    @property
    def score(self) -> int:
        """The glints it explains (its inliers)."""
        return len(self.glints)

    @property
    def decoded(self) -> bool:
        """Whether the cells decode to a library code (an undecodable lattice fit still explains its glints)."""
        return bool(self.layout_ids)

    @property
    def rank(self) -> tuple[int, bool, int, float]:
        """Best first: more inliers, then decoded before undecodable, then fewer unexplained glints in and
        just around its grid, then lower error."""
        return (-self.score, not self.decoded, len(self.outliers) + self.border, self.error_px)


@dataclass
class Budget:
    """Corner hypotheses left to examine in one frame (shared by its clusters)."""

    left: int

    def take(self, used: int) -> None:
        self.left = max(0, self.left - used)


@dataclass(frozen=True)
class FrameIdentification:
    """The identification stage's output for one frame: the markers read and the groups rejected."""

    identifications: tuple[Identification, ...]
    rejected: tuple[Rejection, ...]


def identify_clusters(
    glints: Sequence[Glint],
    clusters: Sequence[Cluster],
    index: LayoutIndex,
    readable: ReadableRegion | None = None,
    scales: GlintScales | None = None,
    params: IdentifyParams | None = None,
    cluster_params: ClusterParams | None = None,
) -> FrameIdentification:
    """Every marker in every cluster, and every group of glints that could have been one but was not read.

    ``scales`` (the optics' expectation for this library and camera) narrows the corner search
    to marker-sized edges; without it any edge length is tried. Hypotheses come from each
    cluster's glints and are verified for the whole frame at once (every glint counts as
    evidence for and against them). Glints a cluster leaves unread are regrouped as the
    clustering stage groups (``cluster_params``) and reported.
    """
    params = params or IdentifyParams()
    cluster_params = cluster_params or ClusterParams()
    n = len(glints)
    points = np.array([g.xy for g in glints], dtype=float).reshape(-1, 2)
    label = np.full(n, -1)
    brightness = np.zeros(n)
    for k, cluster in enumerate(clusters):
        members = np.asarray(cluster.indices)
        label[members] = k
        brightness[members] = _anchor_brightness([glints[i] for i in members], params)
    tree = cKDTree(points)
    grids = sorted({family.grid for family in index.families})
    quads, complete = _corner_hypotheses(
        points, tree, brightness, label, scales, params, Budget(params.frame_budget(index)), grids
    )
    blur = point_blur_sigma_px() if scales is None else scales.point_sigma_px
    unevenness = (scales or GlintScales.prototype()).unevenness_per_px  # per px of spacing: the prototype's without the optics
    reached = np.zeros(n, int)  # per glint, the furthest REASONS stage a hypothesis on it reached
    readings = []
    if len(quads):
        for family in index.families:
            readings += _verify(points, tree, quads, family, index, readable, blur, params, reached, unevenness)
    kept, ambiguous = _decide(_distinct(readings, _flux_order(glints, brightness), blur, params), blur, params)
    for reading in ambiguous:
        reached[list(reading.glints)] = np.maximum(reached[list(reading.glints)], REASONS.index("ambiguous"))
    undecodable = np.zeros(n, bool)  # glints best explained by a lattice that reads as no code
    for reading in kept:
        undecodable[list(reading.glints)] |= not reading.decoded
    kept = [reading for reading in kept if reading.decoded]
    used = np.zeros(n, bool)
    for reading in kept:
        used[list(reading.glints) + list(reading.outliers)] = True
    rejected = []
    for k, cluster in enumerate(clusters):
        left = np.asarray(cluster.indices)[~used[np.asarray(cluster.indices)]]
        for group in glint_groups(points[left], cluster_params, scales):
            group = left[group]
            if len(group) < 2:  # a stray spot, not a candidate
                continue
            stage = REASONS.index("undecodable") if undecodable[group].any() else int(reached[group].max())
            reason = "budget" if not complete[k] and stage < REASONS.index("ambiguous") else REASONS[stage]
            rejected.append(Rejection.of("identify", reason, _DETAILS[reason], group, points[group]))
    found = sorted(kept, key=lambda r: min(r.glints))
    return FrameIdentification(tuple(_identification(r, index) for r in found), tuple(rejected))


def identify(
    glints: Sequence[Glint],
    cluster: Cluster,
    index: LayoutIndex,
    readable: ReadableRegion | None = None,
    params: IdentifyParams | None = None,
    scales: GlintScales | None = None,
) -> Identification | None:
    """The one marker this cluster shows, or ``None`` when it shows none, or several."""
    found = identify_clusters(glints, (cluster,), index, readable, scales, params).identifications
    return found[0] if len(found) == 1 else None


def _anchor_brightness(glints: Sequence[Glint], params: IdentifyParams) -> np.ndarray:
    """The brightness the anchor rule compares: 0 for a blend (markedly more elongated than the cluster's glints).

    Two unresolved glints (a stray spot on a corner) are as bright as both: such a blend must
    neither pose as the anchor nor outshine it, so it never decides which corner the anchor is.
    """
    elongation = np.array([g.elongation for g in glints])
    blend = elongation > params.blend_elongation * np.median(elongation)
    return np.where(blend, 0.0, np.array([g.brightness for g in glints], dtype=float))


def _distinct(readings: list[Reading], flux: list[tuple[bool, float]], blur: float, params: IdentifyParams) -> list[Reading]:
    """One reading per (glints, IDs): hypotheses on the same marker converge to the same reading.

    Readings of the same glints as the same ID may still differ in which corner is the anchor: a
    code that reads the same turned (a full board, a symmetric code) fits its lattice equally
    well in every turn, so the error cannot choose between them. Of those as good as the best
    (same inliers and unexplained glints, error within the ambiguity limit) the one whose anchor
    glint reflects the most light (:func:`_flux_order`) is kept: the orientation anchor is the
    larger reflector. Otherwise the lower error decides.
    """
    groups: dict[tuple, list[Reading]] = {}
    for reading in readings:
        groups.setdefault((frozenset(reading.glints), reading.layout_ids), []).append(reading)
    out = []
    for group in groups.values():
        best = min(group, key=lambda r: r.rank)
        limit = _ambiguity_limit(best, blur, params)
        tied = [r for r in group if r.rank[:3] == best.rank[:3] and r.error_px <= limit]
        out.append(max(tied, key=lambda r: (_anchor_glint_flux(r, flux), -r.error_px)))
    return out


def _flux_order(glints: Sequence[Glint], brightness: np.ndarray) -> list[tuple[bool, float]]:
    """Per glint, a key that sorts glints by the light they reflect.

    A clipped glint outshines any unclipped one. Among clipped glints the summed brightness
    saturates with the clip, and neighbours' windows cut it short, but the area above half the
    peak keeps growing with the light, so the area orders them. Unclipped glints are ordered by
    the anchor rule's brightness (``brightness``: 0 for a blend, which is never an anchor).
    """
    return [
        (False, 0.0) if b <= 0 else (True, float(g.area)) if g.saturated else (False, float(b))
        for g, b in zip(glints, brightness)
    ]


def _anchor_glint_flux(reading: Reading, flux: list[tuple[bool, float]]) -> tuple[bool, float]:
    """:func:`_flux_order`'s key of the glint on ``reading``'s anchor cell (lowest when that cell has none)."""
    family = reading.family
    anchor = divmod(int(family.corner_cells[0]), family.grid)
    for glint, cell in zip(reading.glints, reading.cells):
        if cell == anchor:
            return flux[glint]
    return (False, 0.0)


# ---- 1. corner hypotheses ------------------------------------------------------------------------
def _corner_hypotheses(
    points: np.ndarray,
    tree: cKDTree,
    brightness: np.ndarray,
    label: np.ndarray,
    scales: GlintScales | None,
    params: IdentifyParams,
    budget: Budget,
    grids: Sequence[int] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """``(q, 4)`` glint indices (anchor, next, opposite, previous) of the parallelograms worth verifying.

    The four glints of a hypothesis share a cluster (``label``, −1 for glints in none);
    ``brightness`` is :func:`_anchor_brightness` (0: a blend, never the anchor). Also returns,
    per cluster, whether every one of its anchors was examined (``False``: the cluster's or the
    frame's budget ran out first).

    With the library's ``grids``, an anchor's edge to a candidate corner is first looked at on
    its own: half of a hypothesis' quiet-zone places (:func:`_quiet_corners`) lie one cell
    behind the anchor and one beyond the corner, along that edge, so a pair of edges whose
    places already hold more than ``max_border`` glints (for every grid) is never expanded: in
    a crowd most edges run into the neighbouring marker. The same places are checked again,
    with the rest, when the hypothesis is verified: this only skips what would fail there.
    """
    n = len(points)
    clusters = int(label.max()) + 1 if len(label) else 0
    if clusters == 0:
        return np.empty((0, 4), int), np.ones(0, bool)
    lo, hi = (
        (0.0, math.inf)
        if scales is None
        else (
            scales.span_px[0] * (1.0 - params.span_margin),
            scales.span_px[1] * (1.0 + params.span_margin),
        )
    )
    k = params.max_neighbours
    anchors, complete = [], np.ones(clusters, bool)
    for c in range(clusters):  # the budget: a cluster's brightest anchors first, as many as it allows
        members = np.flatnonzero(label == c)
        k_c = min(k, len(members) - 1)
        pairs_per_anchor = max(k_c * (k_c - 1) // 2, 1)
        eligible = members[brightness[members] > 0]  # a blend (brightness 0) is no anchor
        allowed = min(params.budget_per_glint * len(members), budget.left) // pairs_per_anchor if len(members) >= 4 else 0
        chosen = eligible[np.argsort(-brightness[eligible], kind="stable")][:allowed]
        budget.take(len(chosen) * pairs_per_anchor)
        complete[c] = len(chosen) == len(eligible)
        anchors.append(chosen)
    anchors = np.concatenate(anchors) if anchors else np.empty(0, int)
    if len(anchors) == 0:
        return np.empty((0, 4), int), complete
    reach = min(n, 2 * k + 1)  # glints nearer than the shortest edge are few (duplicates, far markers)
    distance, neighbour = tree.query(points[anchors], k=reach, distance_upper_bound=hi)
    distance, neighbour = distance[:, 1:], np.minimum(neighbour[:, 1:], n - 1)  # each glint is its own nearest
    usable = (distance >= lo) & (distance > 0) & np.isfinite(distance) & (label[neighbour] == label[anchors][:, None])
    usable &= brightness[neighbour] <= params.anchor_ratio * brightness[anchors][:, None]
    order = np.argsort(~usable, axis=1, kind="stable")[:, :k]  # the k nearest usable neighbours
    neighbour = np.take_along_axis(neighbour, order, axis=1)
    usable = np.take_along_axis(usable, order, axis=1)
    i, j = np.triu_indices(neighbour.shape[1], 1)
    a = np.repeat(anchors, len(i))
    b, d = neighbour[:, i].ravel(), neighbour[:, j].ravel()
    ok = usable[:, i] & usable[:, j]
    if len(grids):
        crowded = _edge_quiet_counts(points, tree, points[anchors], neighbour, usable, grids, params.cell_tolerance)
        ok &= ((crowded[:, :, i] + crowded[:, :, j]) <= params.max_border).any(axis=0)
    ok = ok.ravel()
    a, b, d = a[ok], b[ok], d[ok]
    ab, ad = points[b] - points[a], points[d] - points[a]
    cross = ab[:, 0] * ad[:, 1] - ab[:, 1] * ad[:, 0]
    swap = cross > 0 if params.mirrored else cross < 0  # B must be the next corner clockwise on the marker
    b, d = np.where(swap, d, b), np.where(swap, b, d)
    ab, ad = points[b] - points[a], points[d] - points[a]
    la, ld = np.linalg.norm(ab, axis=1), np.linalg.norm(ad, axis=1)
    angle = np.degrees(np.arccos(np.clip(np.sum(ab * ad, axis=1) / (la * ld), -1.0, 1.0)))
    shape = scales or GlintScales.prototype()  # edge ratios and angles do not depend on the camera's size
    ratio, (low, high), margin = shape.edge_ratio, shape.corner_angle_deg, params.corner_angle_margin_deg
    ok = (
        (np.maximum(la, ld) <= params.edge_ratio_margin * ratio * np.minimum(la, ld))
        & (angle >= low - margin)
        & (angle <= high + margin)
    )
    a, b, d = a[ok], b[ok], d[ok]
    predicted = points[b] + points[d] - points[a]
    diagonal = 0.5 * (np.linalg.norm(predicted - points[a], axis=1) + np.linalg.norm(points[b] - points[d], axis=1))
    gap, c = tree.query(
        predicted, k=1, distance_upper_bound=_BOUND_SLACK * 2.0 * params.max_skew * float(diagonal.max(initial=0.0))
    )
    c = np.minimum(c, n - 1)
    ok = (gap <= 2.0 * params.max_skew * diagonal) & (c != a) & (c != b) & (c != d) & (label[c] == label[a])
    ok &= brightness[c] <= params.anchor_ratio * brightness[a]
    quads = np.column_stack([a, b, c, d])[ok]
    return quads[_skews(points[quads]) <= params.max_skew], complete


def _edge_quiet_counts(
    points: np.ndarray,
    tree: cKDTree,
    anchor_xy: np.ndarray,
    neighbour: np.ndarray,
    usable: np.ndarray,
    grids: Sequence[int],
    tolerance: float,
) -> np.ndarray:
    """``(grids, anchors, k)``: glints one cell behind each anchor and one cell beyond each usable neighbour, along their edge.

    The places and reaches are computed exactly as :func:`_quiet_corners` computes them for a
    hypothesis with that edge (the anchor's step towards the next corner or back to the
    previous one), so the counts are a lower bound of that check's.
    """
    rows, cols = np.nonzero(usable)
    counts = np.zeros((len(grids),) + neighbour.shape, int)
    if not len(rows):
        return counts
    a, corner = anchor_xy[rows], points[neighbour[rows, cols]]
    for k, grid in enumerate(grids):
        step = (corner - a) / (grid - 1)
        places = np.stack([a - step, corner + step], axis=1)  # (pairs, 2, 2)
        reach = tolerance * np.linalg.norm(step, axis=-1)
        distance = tree.query(places.reshape(-1, 2), k=1, distance_upper_bound=_BOUND_SLACK * float(reach.max()))[0]
        counts[k, rows, cols] = (distance.reshape(-1, 2) <= reach[:, None]).sum(axis=1)
    return counts


def _skews(corners: np.ndarray) -> np.ndarray:
    """:func:`corner_skew` of every quadruple ``(q, 4, 2)`` at once."""
    gap = np.linalg.norm((corners[:, 0] + corners[:, 2]) / 2.0 - (corners[:, 1] + corners[:, 3]) / 2.0, axis=-1)
    diagonals = np.linalg.norm(corners[:, 0] - corners[:, 2], axis=-1) + np.linalg.norm(corners[:, 1] - corners[:, 3], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return gap / (0.5 * diagonals)


def corner_skew(corners: np.ndarray) -> float:
    """How far four corners (in cyclic order) are from a parallelogram, 0 for one.

    The distance between the midpoints of the two diagonals over their mean length. A marker's
    corneal image is nearly affine: rendered 4×4 boards at 2–4 m, turned up to 45° with the head
    turned 20°, stay below 0.052; three corners and an edge glint (what a missed corner leaves)
    give about 0.2. Four glints always fit a homography exactly, so without this check any
    four glints would read as a corners-only code.
    """
    return float(_skews(np.asarray(corners, dtype=float)[None])[0])


# ---- 2.–3. verification and code -------------------------------------------------------------------
@dataclass(frozen=True)
class _Lattice:
    """Where a cluster's glints fall in cell units under each of ``q`` homographies."""

    cells: np.ndarray  # (q, n, 2) fractional (col, row)
    nearest: np.ndarray  # (q, n, 2) the nearest lattice point
    offset: np.ndarray  # (q, n) Euclidean distance to it, cells

    @classmethod
    def of(cls, points: np.ndarray, H: np.ndarray) -> _Lattice:
        cells = _apply(_inverse(H), points)
        nearest = np.round(cells)
        return cls(cells, nearest, np.linalg.norm(cells - nearest, axis=-1))

    def assign(self, grid: int, tolerance: float) -> np.ndarray:
        """``(q, g²)``: the glint on each cell of the grid (−1 for none): within ``tolerance``, the nearest one winning."""
        q = len(self.cells)
        on_grid = np.all((self.nearest >= 0) & (self.nearest <= grid - 1), axis=-1) & (self.offset <= tolerance)
        assign = np.full((q, grid * grid), -1, dtype=int)
        hq, hn = np.nonzero(on_grid)
        if len(hq):
            order = np.argsort(-self.offset[hq, hn], kind="stable")  # nearest written last, so it wins its cell
            hq, hn = hq[order], hn[order]
            cell = (self.nearest[hq, hn, 1] * grid + self.nearest[hq, hn, 0]).astype(int)
            assign[hq, cell] = hn
        return assign

    def inside(self, grid: int) -> np.ndarray:
        """``(q, n)``: glints within the grid (half a cell around its outer cells)."""
        return np.all((self.cells >= -0.5) & (self.cells <= grid - 0.5), axis=-1)

    def border(self, grid: int, tolerance: float) -> np.ndarray:
        """``(q,)``: glints within ``tolerance`` of a lattice point of the ring just outside the grid."""
        ring = np.all((self.nearest >= -1) & (self.nearest <= grid), axis=-1)
        ring &= ~np.all((self.nearest >= 0) & (self.nearest <= grid - 1), axis=-1)
        return (ring & (self.offset <= tolerance)).sum(axis=1)


def _verify(
    points: np.ndarray,
    tree: cKDTree,
    quads: np.ndarray,
    family: Family,
    index: LayoutIndex,
    readable: ReadableRegion | None,
    blur: float,
    params: IdentifyParams,
    reached: np.ndarray,
    unevenness_per_px: float,
) -> list[Reading]:
    """The readings of ``family`` that the corner hypotheses ``quads`` verify (vectorised over hypotheses).

    Each hypothesis is judged on its *local* glints (:func:`_local_glints`): the few that can
    fall on, inside or just around its grid, instead of every glint of the frame, so a frame
    of hundreds of glints costs what its hypotheses' neighbourhoods cost. A hypothesis whose
    homographies reach beyond its local glints is judged again on all of them, so the readings
    are exactly those the whole frame gives.
    """
    g, lattice = family.grid, family.lattice
    quads = quads[_quiet_corners(points, tree, quads, g, params.cell_tolerance, params.max_border)]
    if not len(quads):
        return []
    reached[quads.ravel()] = np.maximum(reached[quads.ravel()], REASONS.index("residual"))  # corners with a quiet zone
    H = _four_point_homographies(lattice[family.corner_cells], points[quads])
    local = _local_glints(points, tree, quads, g, params)
    judge = _Judge(family, index, readable, blur, params, reached, unevenness_per_px)
    found, covered = [], np.zeros(len(quads), bool)
    if local is not None:
        members, cover = local
        covered, found = _verify_hypotheses(points, members, cover, quads, H, judge)
    if not covered.all():
        rows = np.flatnonzero(~covered)
        _, more = _verify_hypotheses(points, None, None, quads[rows], H[rows], judge)
        found += [(rows[q], reading) for q, reading in more]
    return [reading for _, reading in sorted(found, key=lambda item: item[0])]


def _unevenly_spaced(
    positions: np.ndarray, matched: np.ndarray, lines: np.ndarray, judge: _Judge
) -> tuple[np.ndarray, np.ndarray]:
    """``(q,)`` each: how many rows and columns of a reading show three glints on consecutive cells, and
    whether one of them is more unevenly spaced than a marker's perspective can make it.

    ``positions`` ``(q, g², 2)`` are the glints on each cell (where ``matched``). For three
    glints on consecutive cells of a line, the second difference ``p₀ − 2p₁ + p₂`` vanishes on
    an evenly spaced line; perspective (the marker's depth over its distance) makes it grow
    with the product of the two gaps, by at most the optics' ``unevenness_per_px``
    (:class:`GlintScales`) over the sweep, here widened by ``unevenness_margin`` and by
    ``unevenness_noise_blur`` blur σ for the glints' localisation. A lattice spanning the gap
    between two markers has one step inside a marker and the next across the gap, which the
    markers' spacing sets, not their cells; its least-squares homography can absorb that as
    perspective within the residual limit.
    """
    if not len(lines) or not len(positions):  # a 2×2 grid has no three cells in a line
        return np.zeros(len(positions), int), np.zeros(len(positions), bool)
    full = matched[:, lines].all(axis=-1)  # (q, lines)
    triples = positions[:, lines]  # (q, lines, 3, 2)
    first, second = triples[..., 1, :] - triples[..., 0, :], triples[..., 2, :] - triples[..., 1, :]
    product = np.linalg.norm(first, axis=-1) * np.linalg.norm(second, axis=-1)
    params = judge.params
    allowed = params.unevenness_margin * judge.unevenness_per_px * product + params.unevenness_noise_blur * judge.blur
    return full.sum(axis=1), (full & (np.linalg.norm(second - first, axis=-1) > allowed)).any(axis=1)


def _region_margin(params: IdentifyParams) -> float:
    """How far beyond the grid's outer cells (cells) a glint can still count: on the ring just outside, within a tolerance."""
    return 1.0 + max(params.cell_tolerance, params.inlier_tolerance, 0.5)


def _region_radius(H: np.ndarray, grid: int, margin: float, centre: np.ndarray) -> np.ndarray:
    """Per homography, the pixel radius around ``centre`` that holds every pixel whose cells lie within
    ``margin`` of the grid (the image of that square, convex while it keeps to one side of the
    homography's vanishing line); infinite where it does not."""
    low, high = -margin, grid - 1 + margin
    square = np.array([[low, low], [high, low], [high, high], [low, high]])
    w = square @ H[:, 2, :2].T + H[:, 2, 2]  # (4, q): the homogeneous scale at the square's corners
    with np.errstate(invalid="ignore"):
        one_side = np.all(w > 0, axis=0) | np.all(w < 0, axis=0)
        radius = np.linalg.norm(_apply(H, square) - centre[:, None], axis=-1).max(axis=1)
    return np.where(one_side & np.isfinite(radius), radius, np.inf)


def _local_glints(
    points: np.ndarray, tree: cKDTree, quads: np.ndarray, grid: int, params: IdentifyParams
) -> tuple[np.ndarray, np.ndarray] | None:
    """Each hypothesis' local glints: the ``(q, k)`` nearest its centre, and the radius ``(q,)`` they cover.

    ``k`` is ``local_glints_per_cell`` per cell of the grid; every glint nearer the centre than
    the returned radius (the k-th distance) is among them. ``None`` when the frame has no more
    than ``_LOCAL_ABOVE`` × k glints: then every glint is every hypothesis' glint, which costs
    less than gathering each one's (30 markers' 111 glints: 0.9× the time on 72 local ones).
    """
    k = params.local_glints_per_cell * grid * grid
    if len(points) <= _LOCAL_ABOVE * k:
        return None
    distance, members = tree.query(points[quads].mean(axis=1), k=k)
    return members, distance[:, -1]


@dataclass(frozen=True, eq=False)
class _Judge:
    """What one family's hypotheses are judged by (``reached`` is updated in place, per glint)."""

    family: Family
    index: LayoutIndex
    readable: ReadableRegion | None
    blur: float
    params: IdentifyParams
    reached: np.ndarray
    unevenness_per_px: float


def _verify_hypotheses(
    points: np.ndarray, members: np.ndarray | None, cover: np.ndarray | None, quads: np.ndarray, H: np.ndarray, judge: _Judge
) -> tuple[np.ndarray, list[tuple[int, Reading]]]:
    """Which hypotheses the local glints ``members`` cover, and the readings of those (with their row).

    Without ``members`` every glint is every hypothesis' glint (all covered). Glint indices in
    the lattices are then positions in each hypothesis' row of ``members``.
    """
    family, index, readable, blur, params, reached = (
        judge.family,
        judge.index,
        judge.readable,
        judge.blur,
        judge.params,
        judge.reached,
    )
    g, lattice = family.grid, family.lattice
    if members is None:
        pts, glint_of = points, None
        covered = np.ones(len(quads), bool)
    else:
        pts = points[members]  # (q, k, 2)
        glint_of = members
        centre = points[quads].mean(axis=1)
        margin = _region_margin(params)

        def covers(homographies: np.ndarray, rows: np.ndarray) -> np.ndarray:
            return _region_radius(homographies, g, margin, centre[rows]) < cover[rows]

        covered = covers(H, np.arange(len(quads)))
    assign = _Lattice.of(pts, H).assign(g, params.cell_tolerance)
    more = (assign >= 0).sum(axis=1) > 4  # four corners alone fit their homography exactly: nothing to refit
    if more.any():
        rows = np.flatnonzero(more)
        refit, coarse, local = H[rows], assign[rows], _rows(pts, rows)
        for _ in range(2):  # least-squares refit, then inliers by the finer tolerance, refit once more
            refit = _fit_homographies(lattice, local, coarse)
            coarse = _Lattice.of(local, refit).assign(g, params.inlier_tolerance)
            if members is not None:
                covered[rows] &= covers(refit, rows)
        H = H.copy()
        H[rows] = _without_doubtful(lattice, local, refit, coarse, family.corner_cells, params.inlier_tolerance)
        if members is not None:
            covered[rows] &= covers(H[rows], rows)
    keep = np.flatnonzero(covered)
    H, quads, pts = H[keep], quads[keep], _rows(pts, keep)
    glint_of = None if glint_of is None else glint_of[keep]
    where = _Lattice.of(pts, H)
    assign = where.assign(g, params.inlier_tolerance)
    glint_assign = (
        assign if glint_of is None else np.where(assign >= 0, np.take_along_axis(glint_of, np.maximum(assign, 0), 1), -1)
    )
    stays = np.all(glint_assign[:, family.corner_cells] == quads, axis=1)  # the hypothesis' corners stay its corners
    if not stays.any():
        return covered, []
    H, quads, assign, glint_assign, keep = H[stays], quads[stays], assign[stays], glint_assign[stays], keep[stays]
    pts = _rows(pts, np.flatnonzero(stays))
    glint_of = None if glint_of is None else glint_of[stays]
    where = _Lattice(where.cells[stays], where.nearest[stays], where.offset[stays])
    predicted = _apply(H, lattice)  # (q, g², 2)
    corner_px = predicted[:, family.corner_cells]
    spacing = np.mean(np.linalg.norm(np.roll(corner_px, -1, axis=1) - corner_px, axis=-1), axis=1) / (g - 1)
    matched = assign >= 0
    residual = np.where(matched, np.linalg.norm(predicted - _gather(pts, assign), axis=-1), 0.0)
    error = np.sqrt((residual**2).sum(axis=1) / matched.sum(axis=1))
    limit = np.maximum(params.max_error_blur * blur, params.max_error_fraction * spacing)
    read = matched[:, family.bit_cells]
    erased = np.zeros_like(read)
    empty = np.nonzero(~read)
    if readable is not None and len(empty[0]):
        erased[empty] = ~readable.contains(predicted[:, family.bit_cells][empty], 0.4 * spacing[empty[0]])
    known = ~erased[:, None, :]
    distance = ((family.codes[None] != read[:, None, :]) & known).sum(axis=-1)  # (q, codes)
    best = distance.min(axis=1)
    decodable = (best <= params.max_bit_errors) & (2 * best + erased.sum(axis=1) < family.distance)
    inside, border = where.inside(g), where.border(g, params.inlier_tolerance)
    inliers = (assign >= 0).sum(axis=1)
    outliers = inside.sum(axis=1) - inliers
    fits = (error <= limit) & (border <= params.max_border) & (outliers <= params.max_outlier_fraction * inliers)
    reached[quads[fits]] = np.maximum(reached[quads[fits]], REASONS.index("undecodable"))
    reached[quads[fits & decodable]] = np.maximum(reached[quads[fits & decodable]], REASONS.index("ambiguous"))
    # An undecodable fit competes (it may be the best explanation of its glints), but one of only
    # its four corners can never outscore a decodable reading on them: it explains nothing more.
    competes = fits & (decodable | (matched.sum(axis=1) > 4))
    rows = np.flatnonzero(competes)
    lines, uneven = _unevenly_spaced(_gather(_rows(pts, rows), assign[rows]), matched[rows], family.lines, judge)
    out = []
    for k, q in enumerate(rows):
        ids = tuple(family.layout_ids[i] for i in np.flatnonzero(distance[q] == best[q])) if decodable[q] else ()
        on_cells = [(int(glint_assign[q, c]), (int(c) // g, int(c) % g)) for c in np.flatnonzero(matched[q])]
        filled = {(p.row, p.col) for p in index.layout(ids[0]).patches()} if ids else {cell for _, cell in on_cells}
        glints = tuple(glint for glint, cell in on_cells if cell in filled)
        inside_glints = np.flatnonzero(inside[q]) if glint_of is None else glint_of[q, inside[q]]
        outliers = set(inside_glints.tolist()) - set(glints)  # a glint on an empty cell is one too
        reading = Reading(
            family=family,
            layout_ids=ids,
            bit_errors=int(best[q]),
            glints=glints,
            cells=tuple(cell for _, cell in on_cells if cell in filled),
            erasures=tuple(int(b) for b in np.flatnonzero(erased[q])),
            outliers=tuple(sorted(outliers)),
            border=int(border[q]),
            homography=H[q],
            error_px=float(error[q]),
            spacing_px=float(spacing[q]),
            lines=int(lines[k]),
            uneven=bool(uneven[k]),
        )
        out.append((int(keep[q]), reading))
    return covered, out


def _rows(points: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The glints of hypotheses ``rows``: all of them when shared ``(n, 2)``, those rows when per hypothesis ``(q, k, 2)``."""
    return points if points.ndim == 2 else points[rows]


def _gather(points: np.ndarray, assign: np.ndarray) -> np.ndarray:
    """``(q, m, 2)``: the glint at each of ``assign``'s ``(q, m)`` indices (−1 reads the first), shared or per hypothesis."""
    safe = np.maximum(assign, 0)
    return points[safe] if points.ndim == 2 else np.take_along_axis(points, safe[..., None], axis=1)


def _without_doubtful(
    lattice: np.ndarray, points: np.ndarray, H: np.ndarray, assign: np.ndarray, corners: np.ndarray, tolerance: float
) -> np.ndarray:
    """The homographies refitted without each hypothesis' worst inlier where that inlier is judged off its cell.

    A least-squares fit leans towards every glint it includes, so a stray spot a quarter cell
    from an empty cell can pull itself within the tolerance. The worst non-corner inlier beyond
    half the tolerance is judged by the residual *without* it: refitted without it, it is off
    its cell by more than ``tolerance`` (and so no inlier) or it stays.
    """
    offset = _Lattice.of(points, H).offset
    q = np.arange(len(H))
    on = assign >= 0
    on[:, corners] = False
    off = np.where(on, offset[q[:, None], np.maximum(assign, 0)], -1.0)
    worst = off.argmax(axis=1)
    doubtful = (off[q, worst] > 0.5 * tolerance) & ((assign >= 0).sum(axis=1) > 4)
    if not doubtful.any():
        return H
    rows = np.flatnonzero(doubtful)
    without = assign[rows].copy()
    without[np.arange(len(rows)), worst[rows]] = -1
    refit = _fit_homographies(lattice, _rows(points, rows), without)
    glint = assign[rows, worst[rows]]
    away = _Lattice.of(_rows(points, rows), refit).offset[np.arange(len(rows)), glint] > tolerance
    H = H.copy()
    H[rows[away]] = refit[away]
    return H


def _quiet_corners(points: np.ndarray, tree: cKDTree, quads: np.ndarray, grid: int, tolerance: float, allowed: int) -> np.ndarray:
    """Which hypotheses have at most ``allowed`` glints one cell beyond their corners along their two edges (8 places each).

    A cheap, affine look at the quiet zone before the lattice is fitted: a sub-grid of a larger
    pattern (most parallelograms of a dense board, or of neighbouring markers) has glints
    there, a marker none. The places are looked up corner by corner, and only for hypotheses
    still within ``allowed``: most fail at their first corner, so a crowd's thousands of
    hypotheses cost about two look-ups each rather than eight.
    """
    corners = points[quads]  # (q, 4, 2) in cyclic order
    step = (np.roll(corners, -1, axis=1) - corners) / (grid - 1)  # towards the next corner, one cell
    back = (np.roll(corners, 1, axis=1) - corners) / (grid - 1)  # towards the previous one
    outside = np.stack([corners - step, corners - back], axis=2)  # (q, 4, 2 places, 2)
    reach = tolerance * np.stack([np.linalg.norm(step, axis=-1), np.linalg.norm(back, axis=-1)], axis=2)  # (q, 4, 2)
    count = np.zeros(len(quads), int)
    alive = np.arange(len(quads))
    for k in range(4):
        if not len(alive):
            break
        near = reach[alive, k]
        distance = tree.query(outside[alive, k].reshape(-1, 2), k=1, distance_upper_bound=_BOUND_SLACK * float(near.max()))[0]
        count[alive] += (distance.reshape(-1, 2) <= near).sum(axis=1)
        alive = alive[count[alive] <= allowed]
    quiet = np.zeros(len(quads), bool)
    quiet[alive] = True
    return quiet


def _four_point_homographies(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Homographies ``(q, 3, 3)`` mapping the four ``src`` points onto each ``dst`` quadruple ``(q, 4, 2)``.

    Solved on normalised image coordinates; a degenerate quadruple gives NaNs.
    """
    centre = dst.mean(axis=1)
    scale = np.linalg.norm(dst - centre[:, None], axis=-1).mean(axis=1)
    scale = np.where(scale > 0, scale, 1.0)
    u = (dst - centre[:, None]) / scale[:, None, None]
    x, y = src[:, 0][None], src[:, 1][None]
    q = len(dst)
    A = np.zeros((q, 8, 8))
    A[:, 0::2, 0], A[:, 0::2, 1], A[:, 0::2, 2] = x, y, 1.0
    A[:, 1::2, 3], A[:, 1::2, 4], A[:, 1::2, 5] = x, y, 1.0
    A[:, 0::2, 6], A[:, 0::2, 7] = -u[..., 0] * x, -u[..., 0] * y
    A[:, 1::2, 6], A[:, 1::2, 7] = -u[..., 1] * x, -u[..., 1] * y
    with np.errstate(divide="ignore", invalid="ignore"):
        solvable = np.abs(np.linalg.det(A)) > 1e-12
    h = np.full((q, 8), np.nan)
    if solvable.any():
        h[solvable] = np.linalg.solve(A[solvable], u.reshape(q, 8)[solvable][..., None])[..., 0]
    H = np.concatenate([h, np.ones((q, 1))], axis=1).reshape(q, 3, 3)
    return _denormalise(H, centre, scale)


def _fit_homographies(lattice: np.ndarray, points: np.ndarray, assign: np.ndarray) -> np.ndarray:
    """Least-squares homographies (``(q, 3, 3)``) from the lattice to the assigned glints.

    The algebraic least squares with h₃₃ = 1 on image coordinates centred on the glints and
    scaled to unit RMS (so h₃₃ stays near 1): one batched 8×8 normal system per hypothesis.
    """
    q = len(assign)
    mask = (assign >= 0).astype(float)  # (q, m)
    dst = _gather(points, assign)  # (q, m, 2)
    enough = mask.sum(axis=1) >= 4  # a homography needs four glints (a lost hypothesis has none)
    count = np.maximum(mask.sum(axis=1), 1.0)
    centre = (dst * mask[..., None]).sum(axis=1) / count[:, None]
    scale = np.sqrt((np.sum((dst - centre[:, None]) ** 2, axis=-1) * mask).sum(axis=1) / count)
    scale = np.where(scale > 0, scale, 1.0)
    u = (dst - centre[:, None]) / scale[:, None, None] * mask[..., None]
    x, y = lattice[:, 0] * mask, lattice[:, 1] * mask
    zero = np.zeros_like(x)
    rows_u = np.stack([x, y, mask, zero, zero, zero, -u[..., 0] * x, -u[..., 0] * y], axis=-1)  # (q, m, 8)
    rows_v = np.stack([zero, zero, zero, x, y, mask, -u[..., 1] * x, -u[..., 1] * y], axis=-1)
    A = np.concatenate([rows_u, rows_v], axis=1)  # (q, 2m, 8)
    rhs = np.concatenate([u[..., 0], u[..., 1]], axis=1)[..., None]
    normal = np.swapaxes(A, 1, 2) @ A
    with np.errstate(divide="ignore", invalid="ignore"):
        solvable = enough & (np.abs(np.linalg.det(normal)) > 1e-12)
    h = np.full((q, 8), np.nan)
    if solvable.any():
        h[solvable] = np.linalg.solve(normal[solvable], (np.swapaxes(A, 1, 2) @ rhs)[solvable])[..., 0]
    H = np.concatenate([h, np.ones((q, 1))], axis=1).reshape(q, 3, 3)
    return _denormalise(H, centre, scale)


def _denormalise(H: np.ndarray, centre: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``T⁻¹·H`` for image coordinates normalised as ``(p − centre) / scale``."""
    T = np.zeros_like(H)
    T[:, 0, 0] = T[:, 1, 1] = scale
    T[:, 0, 2], T[:, 1, 2] = centre[:, 0], centre[:, 1]
    T[:, 2, 2] = 1.0
    return T @ H


def _inverse(H: np.ndarray) -> np.ndarray:
    """The inverse of every homography (its adjugate: a homography is defined up to scale); NaN for a degenerate one."""
    a, b, c = H[:, 0, 0], H[:, 0, 1], H[:, 0, 2]
    d, e, f = H[:, 1, 0], H[:, 1, 1], H[:, 1, 2]
    g, h, i = H[:, 2, 0], H[:, 2, 1], H[:, 2, 2]
    adjugate = np.stack(
        [
            e * i - f * h,
            c * h - b * i,
            b * f - c * e,
            f * g - d * i,
            a * i - c * g,
            c * d - a * f,
            d * h - e * g,
            b * g - a * h,
            a * e - b * d,
        ],
        axis=-1,
    ).reshape(-1, 3, 3)
    det = a * adjugate[:, 0, 0] + b * adjugate[:, 1, 0] + c * adjugate[:, 2, 0]
    with np.errstate(invalid="ignore"):
        scale = np.abs(H).max(axis=(1, 2), initial=0.0)
        good = np.isfinite(det) & (np.abs(det) > 1e-12 * scale**3)
    return np.where(good[:, None, None], adjugate, np.nan)


def _apply(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``points`` ``(m, 2)`` mapped by every homography of ``H`` ``(q, 3, 3)``: ``(q, m, 2)``."""
    mapped = points @ np.swapaxes(H[:, :, :2], 1, 2) + H[:, None, :, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return mapped[..., :2] / mapped[..., 2:3]


# ---- 4. decision -----------------------------------------------------------------------------------
def _decide(readings: list[Reading], blur: float, params: IdentifyParams) -> tuple[list[Reading], list[Reading]]:
    """The non-overlapping readings kept, and those dropped as ambiguous.

    Greedy by rank (score, then error), improved by exchanging one kept reading for several
    compatible ones of a larger total score; then each kept reading is checked against its
    credible rivals: another ID on its glints, overlapping no other kept reading, and oriented
    (:func:`_unoriented`).
    """
    if not readings:
        return [], []
    readings = sorted(readings, key=lambda r: r.rank)
    size = 1 + max(max(r.glints) for r in readings)
    incidence = np.zeros((len(readings), size), bool)
    for i, r in enumerate(readings):
        incidence[i, list(r.glints)] = True
    overlap = (incidence.astype(np.int32) @ incidence.T.astype(np.int32)) > 0
    score = np.array([r.score for r in readings])
    kept = _improve(score, overlap, _greedy(overlap, np.arange(len(readings)), np.zeros(len(readings), bool)))
    unoriented = _unoriented(readings, blur, params)
    accepted, ambiguous = [], []
    for i in np.flatnonzero(kept):
        reading = readings[i]
        others = kept.copy()
        others[i] = False
        credible = overlap[i] & ~overlap[:, others].any(axis=1) & ~unoriented
        credible[i] = False
        limit = _ambiguity_limit(reading, blur, params)
        rival = any(
            readings[j].decoded
            and set(readings[j].layout_ids) - set(reading.layout_ids)
            and score[j] >= score[i]
            and readings[j].error_px <= limit
            for j in np.flatnonzero(credible)
        )
        doubtful = rival or unoriented[i] or len(reading.layout_ids) > 1
        doubtful = doubtful or (reading.uneven and _read_evenly_within(i, readings, overlap[i], blur, params))
        (ambiguous if doubtful else accepted).append(reading)
    return accepted, ambiguous


def _read_evenly_within(i: int, readings: list[Reading], overlapping: np.ndarray, blur: float, params: IdentifyParams) -> bool:
    """Whether reading ``i`` is unevenly spaced and another ID reads better, evenly spaced, mostly on its glints.

    The other reading must have most of its glints among ``i``'s, show a line of three glints
    (four corners fit any lattice exactly) and fit markedly better: ``i``'s error beyond the
    other's ambiguity limit (:func:`_ambiguity_limit`).

    An uneven lattice (:func:`_unevenly_spaced`) that explains more glints than an even one
    inside it is what a lattice spanning two markers looks like: one marker's rows, the row
    after the gap, and the lattice stretched over both. Its perspective is no marker's, yet
    the glints' localisation on rendered frames leaves a few true markers uneven (a glint
    pulled by its neighbour), so unevenness alone rejects nothing: with an even reading of
    another ID on its glints, neither ID is credible, and the marker is ambiguous.
    """
    reading = readings[i]
    if not reading.uneven or not reading.decoded:
        return False
    glints = set(reading.glints)
    return any(
        readings[j].decoded
        and readings[j].lines
        and not readings[j].uneven
        and set(readings[j].layout_ids) - set(reading.layout_ids)
        and 2 * len(glints.intersection(readings[j].glints)) > readings[j].score
        and reading.error_px > _ambiguity_limit(readings[j], blur, params)
        for j in np.flatnonzero(overlapping)
    )


def _ambiguity_limit(reading: Reading, blur: float, params: IdentifyParams) -> float:
    """The error (px) up to which a reading of another ID on the same glints reads as well as ``reading``."""
    return params.ambiguity_ratio * reading.error_px + params.ambiguity_slack_blur * blur


def _unoriented(readings: list[Reading], blur: float, params: IdentifyParams) -> np.ndarray:
    """Per reading, whether its very glints also read as another ID about as well: a lattice without orientation.

    Such a lattice's corners are alike (no one stands out as the orientation anchor, so each is
    tried as it), and its rotations read as different codes on the same glints. It names no ID,
    so it is no credible rival to a reading that has one: with thirty markers in view, a lattice
    across the gap between two markers (three glints of one, two of the next) reads as three IDs
    at twice the error of the marker it overlaps, and made that marker ambiguous.
    """
    by_glints: dict[frozenset, list[int]] = {}
    for i, reading in enumerate(readings):
        if reading.decoded:
            by_glints.setdefault(frozenset(reading.glints), []).append(i)
    unoriented = np.zeros(len(readings), bool)
    for same in by_glints.values():
        for i in same:
            limit = _ambiguity_limit(readings[i], blur, params)
            unoriented[i] = any(
                set(readings[j].layout_ids) != set(readings[i].layout_ids) and readings[j].error_px <= limit for j in same
            )
    return unoriented


def _greedy(overlap: np.ndarray, order: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """Add the readings of ``order`` in turn to ``kept`` when they overlap none kept."""
    kept = kept.copy()
    for i in order:
        if not overlap[i, kept].any():
            kept[i] = True
    return kept


def _improve(score: np.ndarray, overlap: np.ndarray, kept: np.ndarray, passes: int = 3) -> np.ndarray:
    """One-for-many exchanges: drop a kept reading when the readings it blocks, taken greedily, score more."""
    for _ in range(passes):
        changed = False
        for i in np.flatnonzero(kept):
            others = kept.copy()
            others[i] = False
            blocked = np.flatnonzero(overlap[i] & ~overlap[:, others].any(axis=1) & ~others)
            taken = _greedy(overlap, blocked, others) & ~others
            if score[taken].sum() > score[i] + 1e-9:
                kept, changed = others | taken, True
        if not changed:
            break
    return kept


# ---- records -------------------------------------------------------------------------------------
def _identification(reading: Reading, index: LayoutIndex) -> Identification:
    layout_id = reading.layout_ids[0]
    layout = index.layout(layout_id)
    half = (layout.grid - 1) / 2.0
    to_lattice = np.array([[1.0 / layout.pitch, 0.0, half], [0.0, -1.0 / layout.pitch, half], [0.0, 0.0, 1.0]])
    homography_mm = reading.homography @ to_lattice  # marker-frame mm (x right, y up) → pixels
    homography_mm = homography_mm / homography_mm[2, 2]
    return Identification(
        layout_id=layout_id,
        layout_name=layout.name,
        glint_indices=tuple(int(i) for i in reading.glints),
        patch_indices=tuple(index.patch_index(layout_id, cell) for cell in reading.cells),
        outliers=tuple(int(i) for i in reading.outliers),
        erasures=reading.erasures,
        homography=tuple(tuple(float(v) for v in row) for row in homography_mm),
        error_px=reading.error_px,
        spacing_px=reading.spacing_px,
        bit_errors=reading.bit_errors,
    )


_DETAILS = {
    "no-corners": "no four glints form a marker's corners with a distinct anchor and a quiet zone around them",
    "undecodable": "a lattice fits, but its cells are no code of the library within the family's distance",
    "residual": "the glints fit the lattice worse than the residual limit",
    "ambiguous": "another ID reads as well",
    "budget": "the hypothesis budget ran out before the cluster was searched",
}
