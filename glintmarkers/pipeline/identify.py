"""Identify a glint cluster against a layout library: corners, anchor, code, subset matching.

For one cluster and one subset of its glints (all of them first, then with up to
``max_dropped`` left out as spurious):

1. **Corners**: the four convex-hull vertices that span the largest quadrilateral (the paper's
   "four glints farthest from the centroid", made robust to strong foreshortening).
2. **Anchor**: the brightest corner (brightness includes the spot's size); every corner within
   ``anchor_ratio`` of the brightest is tried, so an unclear anchor yields competing readings
   and, if they disagree, no ID.
3. **Corner order**: the cornea is a convex mirror, so the marker's clockwise corner order (seen
   from its front) appears *counter-clockwise* in the eye image. ``mirrored=True`` (the default)
   walks the image corners counter-clockwise from the anchor; ``False`` reads a pattern as
   printed (a camera looking at the marker directly).
4. **Cells**: the corners must be nearly a parallelogram (the corneal image of a flat marker is
   nearly affine; :func:`corner_skew`), then the homography from them predicts every cell;
   each glint must sit within ``cell_tolerance`` of a cell spacing of one cell, or the reading
   fails.
5. **Code**: a bit is 1 where a glint sits, 0 where none does, and an *erasure* where the cell
   lies outside the readable region. The reading matches a library code when
   ``2·errors + erasures < d`` (d: the family's minimum Hamming distance) with at most
   ``max_bit_errors`` errors, and no other code is as close. The readable region
   (:class:`~glintmarkers.pipeline.glints.ReadableRegion`) is the pupil ellipse where the
   background around the cell is pupil-dark, so a lid or lashes over the pupil erase cells too.
6. **Error**: a least-squares homography over all matched glints; its RMS residual must be
   below ``max(max_error_px, max_error_fraction × spacing)``.

A dropped glint must not sit on the reading's cell lattice (that reading would be a sub-grid of
a larger pattern). The readings that pass at the smallest number of dropped glints compete:
the lowest error wins, unless a reading of *another* ID is nearly as good (within
``ambiguity_ratio`` plus ``ambiguity_slack_px``), in which case the cluster gets no ID — never
a guess.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np

from glintmarkers.dictionary import MarkerDictionary
from glintmarkers.layout import Corner, MarkerLayout, bit_cells, cell_centre, cell_of
from glintmarkers.library import LayoutLibrary
from glintmarkers.params import Params, setting
from glintmarkers.pipeline.glints import ReadableRegion
from glintmarkers.pipeline.results import Cluster, Glint, Identification

#: Corners clockwise as seen from the marker's front, starting top-left (``Corner``'s own order).
_CLOCKWISE = tuple(Corner)


@dataclass(frozen=True)
class IdentifyParams(Params):
    """Settings of the identification stage."""

    title: ClassVar[str] = "The identification stage (`glintmarkers.pipeline.identify`)."

    mirrored: bool = setting(
        True,
        "",
        "Read patterns as the cornea mirrors them (corners counter-clockwise on screen); false for a camera looking at markers directly.",
    )
    max_dropped: int = setting(2, "glints", "Most glints of a cluster left out as spurious (the paper: usually one or two).")
    anchor_ratio: float = setting(
        1.3,
        "",
        "Every corner within this factor of the brightest is tried as the orientation anchor, so an unclear anchor gives competing readings instead of a guess.",
    )
    cell_tolerance: float = setting(0.3, "cell spacings", "Largest distance of a glint from its predicted cell centre.")
    max_error_px: float = setting(
        0.5,
        "px",
        "Largest RMS residual of the least-squares homography over the matched glints (or the fraction below, if larger).",
    )
    max_error_fraction: float = setting(
        0.04, "cell spacings", "The same limit relative to the cell spacing, for close markers whose glints are large."
    )
    max_bit_errors: int = setting(
        1, "bits", "Most ID bits a reading may differ from its code (and only while 2·errors + erasures < d)."
    )
    max_skew: float = setting(
        0.1,
        "",
        "Largest gap between the corners' diagonal midpoints over their mean length: rendered boards stay below 0.052, three corners and an edge glint give about 0.2.",
    )
    ambiguity_ratio: float = setting(
        1.5,
        "",
        "A reading of another ID within this factor (plus the slack) of the best error makes the cluster ambiguous: no ID.",
    )
    ambiguity_slack_px: float = setting(
        0.1, "px", "Added to that limit so two near-perfect readings (errors of a few hundredths) still count as ambiguous."
    )


@dataclass(frozen=True)
class Family:
    """Library layouts that share a grid and an anchor corner, hence one reading procedure.

    Geometry is in *cell units* (marker-frame coordinates divided by the pitch), so layouts of
    one grid but different pitches read the same way; the pitch only matters for the pose.
    """

    grid: int
    anchor_corner: Corner
    layout_ids: tuple[int, ...]
    codes: np.ndarray
    distance: int
    cells: np.ndarray
    corner_cells: np.ndarray
    bit_cells: np.ndarray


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
    return Family(grid, anchor_corner, tuple(l.id for l in layouts), codes, distance, cells, corner_cells, bits)


@dataclass(frozen=True)
class Reading:
    """One passing reading of a glint subset: the layouts it decodes to and how well it fits.

    ``glints`` index the cluster's glints matched to patches of the (first) layout, ``cells``
    the (row, col) each one sits on.
    """

    layout_ids: tuple[int, ...]
    error_px: float
    glints: tuple[int, ...]
    cells: tuple[tuple[int, int], ...]
    erasures: tuple[int, ...]
    homography: np.ndarray
    spacing_px: float


def identify(
    glints: Sequence[Glint],
    cluster: Cluster,
    index: LayoutIndex,
    readable: ReadableRegion | None = None,
    params: IdentifyParams | None = None,
) -> Identification | None:
    """The layout this cluster shows, or ``None`` when nothing or more than one ID fits."""
    params = params or IdentifyParams()
    members = np.asarray(cluster.indices)
    points = np.array([glints[i].xy for i in members], dtype=float)
    brightness = np.array([glints[i].brightness for i in members], dtype=float)
    for k in range(min(params.max_dropped, len(members) - 4) + 1):
        readings = []
        for dropped in itertools.combinations(range(len(members)), k):
            keep = np.setdiff1d(np.arange(len(members)), dropped)
            readings += read_subset(points[keep], brightness[keep], keep, index, readable, params, points[list(dropped)])
        if readings:
            return _decide(readings, members, index, params)
    return None


def read_subset(
    points: np.ndarray,
    brightness: np.ndarray,
    positions: np.ndarray,
    index: LayoutIndex,
    readable: ReadableRegion | None,
    params: IdentifyParams,
    dropped: np.ndarray | None = None,
) -> list[Reading]:
    """Every passing reading of one glint subset (``positions`` index the cluster's glints).

    ``dropped`` are the cluster's other glints (pixels), left out as spurious: a reading is
    refused when one of them sits on its cell lattice, since a marker glint the reading
    cannot place (a sub-grid read off a larger pattern) is more likely than a spurious glint
    landing on the lattice.
    """
    dropped = np.empty((0, 2)) if dropped is None else np.asarray(dropped, dtype=float).reshape(-1, 2)
    corners = _corner_candidates(points)
    if corners is None:
        return []
    anchors = [i for i in range(4) if brightness[corners[i]] * params.anchor_ratio >= brightness[corners].max()]
    out = []
    for a in anchors:
        step = -1 if params.mirrored else 1
        image_corners = points[[corners[(a + step * k) % 4] for k in range(4)]]
        for family in index.families:
            reading = _read(points, positions, image_corners, family, index, readable, params, dropped)
            if reading is not None:
                out.append(reading)
    return out


def _corner_candidates(points: np.ndarray) -> np.ndarray | None:
    """Indices of the four corner glints, clockwise on screen; ``None`` when there is no quadrilateral.

    The corners are the four convex-hull vertices spanning the largest area. For mild views
    these are the paper's "four glints farthest from the centroid"; under strong foreshortening
    (a 4×4 board turned 35° at 2 m) an edge glint can be farther from the shifted centroid than a
    corner, but it is never a vertex of the largest hull quadrilateral, since edge glints lie on
    the lines between corners.
    """
    hull = cv2.convexHull(points.astype(np.float32), returnPoints=False)
    if hull is None or len(hull) < 4:
        return None
    hull = hull.ravel()  # counter-clockwise or clockwise, in order: any 4 of them form a convex quad
    if len(hull) > 4:
        quads = np.array(list(itertools.combinations(range(len(hull)), 4)))
        q = points[hull[quads]]  # (m, 4, 2)
        area = 0.5 * np.abs(
            np.sum(q[..., 0] * np.roll(q[..., 1], -1, axis=1) - np.roll(q[..., 0], -1, axis=1) * q[..., 1], axis=1)
        )
        hull = hull[quads[int(np.argmax(area))]]
    quad = points[hull]
    middle = quad.mean(axis=0)
    return hull[np.argsort(np.arctan2(quad[:, 1] - middle[1], quad[:, 0] - middle[0]))]


def corner_skew(corners: np.ndarray) -> float:
    """How far four corners (in cyclic order) are from a parallelogram, 0 for one.

    The distance between the midpoints of the two diagonals over their mean length. A marker's
    corneal image is nearly affine: rendered 4×4 boards at 2–4 m, turned up to 45° with the head
    turned 20°, stay below 0.052; three corners and an edge glint (what a missed corner leaves)
    give about 0.2. Four glints always fit a homography exactly, so without this check any
    four glints would read as a corners-only code.
    """
    c = np.asarray(corners, dtype=float)
    gap = np.linalg.norm((c[0] + c[2]) / 2.0 - (c[1] + c[3]) / 2.0)
    return float(gap / (0.5 * (np.linalg.norm(c[0] - c[2]) + np.linalg.norm(c[1] - c[3]))))


def _read(
    points: np.ndarray,
    positions: np.ndarray,
    image_corners: np.ndarray,
    family: Family,
    index: LayoutIndex,
    readable: ReadableRegion | None,
    params: IdentifyParams,
    dropped: np.ndarray,
) -> Reading | None:
    if corner_skew(image_corners) > params.max_skew:
        return None
    H = cv2.getPerspectiveTransform(family.cells[family.corner_cells].astype(np.float32), image_corners.astype(np.float32))
    if len(dropped) and _on_lattice(dropped, H, family.grid, params.cell_tolerance).any():
        return None
    predicted = cv2.perspectiveTransform(family.cells.reshape(-1, 1, 2), H).reshape(-1, 2)
    corner_px = predicted[family.corner_cells]
    spacing = float(np.mean(np.linalg.norm(np.roll(corner_px, -1, axis=0) - corner_px, axis=1))) / (family.grid - 1)
    d = np.linalg.norm(points[:, None, :] - predicted[None, :, :], axis=-1)
    cell_of = np.argmin(d, axis=1)
    if np.any(d[np.arange(len(points)), cell_of] > params.cell_tolerance * spacing):
        return None
    if len(np.unique(cell_of)) != len(cell_of):
        return None
    occupied = np.zeros(len(family.cells), bool)
    occupied[cell_of] = True
    if not occupied[family.corner_cells].all():
        return None
    read = occupied[family.bit_cells]
    erased = np.zeros(len(read), bool)
    if readable is not None:
        erased = ~read & ~readable.contains(predicted[family.bit_cells], 0.4 * spacing)
    decoded = _decode(read, erased, family, params)
    if decoded is None:
        return None
    best_ids, _errors = decoded
    layout = index.layout(best_ids[0])
    filled = {(p.row, p.col) for p in layout.patches()}
    grid = family.grid
    cells = [(int(c) // grid, int(c) % grid) for c in cell_of]
    matched = [i for i, cell in enumerate(cells) if cell in filled]
    error = _fit_error(family.cells[cell_of[matched]], points[matched])
    if error > max(params.max_error_px, params.max_error_fraction * spacing):
        return None
    return Reading(
        best_ids,
        error,
        tuple(int(positions[i]) for i in matched),
        tuple(cells[i] for i in matched),
        tuple(int(b) for b in np.flatnonzero(erased)),
        H,
        spacing,
    )


def _on_lattice(pixels: np.ndarray, H: np.ndarray, grid: int, tolerance: float) -> np.ndarray:
    """Whether each pixel maps (through H⁻¹) to within ``tolerance`` cells of a lattice point."""
    cells = cv2.perspectiveTransform(pixels.reshape(-1, 1, 2).astype(np.float64), np.linalg.inv(H)).reshape(-1, 2)
    index = np.column_stack(cell_of(grid, 1.0, cells[:, 0], cells[:, 1]))  # (row, col), integers on the lattice
    return np.all(np.abs(index - np.round(index)) < tolerance, axis=1)


def _decode(read: np.ndarray, erased: np.ndarray, family: Family, params: IdentifyParams) -> tuple[tuple[int, ...], int] | None:
    """The family's layouts closest to the reading on the unerased bits, if the match is decodable."""
    distance = (family.codes[:, ~erased] != read[~erased]).sum(axis=1)
    best = int(distance.min())
    if best > params.max_bit_errors or 2 * best + int(erased.sum()) >= family.distance:
        return None
    ids = tuple(family.layout_ids[i] for i in np.flatnonzero(distance == best))
    return ids, best


def _fit_error(cells: np.ndarray, points: np.ndarray) -> float:
    """RMS residual (px) of the least-squares homography from cell units to the glints."""
    if len(points) <= 4:
        return 0.0
    H, _ = cv2.findHomography(cells.astype(np.float64), points.astype(np.float64), 0)
    if H is None:
        return math.inf
    fitted = cv2.perspectiveTransform(cells.reshape(-1, 1, 2).astype(np.float64), H).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum((fitted - points) ** 2, axis=1))))


def _decide(readings: list[Reading], members: np.ndarray, index: LayoutIndex, params: IdentifyParams) -> Identification | None:
    """Lowest error wins, unless another ID reads nearly as well (or one reading fits two IDs)."""
    readings = sorted(readings, key=lambda r: r.error_px)
    best = readings[0]
    if len(best.layout_ids) > 1:
        return None
    limit = params.ambiguity_ratio * best.error_px + params.ambiguity_slack_px
    if any(set(r.layout_ids) - set(best.layout_ids) and r.error_px <= limit for r in readings[1:]):
        return None
    layout_id = best.layout_ids[0]
    layout = index.layout(layout_id)
    glint_indices = tuple(int(members[i]) for i in best.glints)
    patch_indices = tuple(index.patch_index(layout_id, cell) for cell in best.cells)
    used = set(best.glints)
    dropped = tuple(int(members[i]) for i in range(len(members)) if i not in used)
    return Identification(
        layout_id=layout_id,
        layout_name=layout.name,
        glint_indices=glint_indices,
        patch_indices=patch_indices,
        dropped=dropped,
        erasures=best.erasures,
        homography=tuple(tuple(float(v) for v in row) for row in best.homography),
        error_px=best.error_px,
        spacing_px=best.spacing_px,
    )
