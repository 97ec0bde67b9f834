"""The marker layout model shared by the designer and the runtime.

A GlintMarker is an N×N grid of circular retroreflective patches. The four corner cells are
always filled: they are the pose anchors, and one of them (the *orientation anchor*, top-right by
default) is larger so that its glint is the brightest. Every other cell is an ID bit: a patch
means 1, an empty cell 0. Coordinates follow the marker frame M of ``docs/frames.md``: millimetres,
origin at the centre of the four corners, +x right and +y up as seen from the front.

Examples
--------
>>> layout = MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=10)
>>> layout.span
150.0
>>> layout.bits_string
'01010'
>>> [p.role.value for p in layout.patches()]
['corner', 'anchor', 'bit', 'bit', 'corner', 'corner']
"""

from __future__ import annotations

import enum
import functools
import itertools
import math
import numbers
from dataclasses import dataclass, field, replace
from functools import cached_property

from glintmarkers.errors import LayoutError

MIN_GRID = 2
MAX_GRID = 8
#: The largest pitch: 1 m, an 8×8 marker 7 m across (templates and housings of more would be absurd).
MAX_PITCH_MM = 1000.0
#: The largest layout ID (a signed 32-bit integer, safe in every JSON reader).
MAX_ID = 2**31 - 1
#: The orientation anchor must be at least this much larger in diameter than the corners.
MIN_ANCHOR_RATIO = 1.25
#: Default minimum edge-to-edge gap: max(2 mm, 25 % of the patch diameter).
MIN_GAP_FLOOR_MM = 2.0
MIN_GAP_FRACTION = 0.25


class PatchRole(enum.Enum):
    """What a patch is for: the orientation anchor, another corner anchor, or an ID bit."""

    ANCHOR = "anchor"
    CORNER = "corner"
    BIT = "bit"


class Corner(enum.Enum):
    """A corner of the grid, as seen from the front of the marker."""

    TOP_LEFT = "top-left"
    TOP_RIGHT = "top-right"
    BOTTOM_RIGHT = "bottom-right"
    BOTTOM_LEFT = "bottom-left"

    def cell(self, grid: int) -> tuple[int, int]:
        """The (row, col) of this corner in an N×N grid (row 0 at the top)."""
        last = grid - 1
        return {
            Corner.TOP_LEFT: (0, 0),
            Corner.TOP_RIGHT: (0, last),
            Corner.BOTTOM_RIGHT: (last, last),
            Corner.BOTTOM_LEFT: (last, 0),
        }[self]


@dataclass(frozen=True)
class Patch:
    """One retroreflective patch in the marker frame (millimetres).

    ``row`` and ``col`` name its grid cell (row 0 at the top, seen from the front); ``bit`` is
    the ID bit it carries, or ``None`` for the four corners.
    """

    x: float
    y: float
    diameter: float
    role: PatchRole
    row: int
    col: int
    bit: int | None = None

    @property
    def radius(self) -> float:
        return self.diameter / 2.0


def corner_cells(grid: int) -> tuple[tuple[int, int], ...]:
    """The four corner cells of an N×N grid, clockwise from the top-left as seen from the front."""
    return tuple(corner.cell(grid) for corner in Corner)


def bit_cells(grid: int) -> tuple[tuple[int, int], ...]:
    """The ID-bit cells of an N×N grid in bit order: row-major, corners skipped."""
    corners = set(corner_cells(grid))
    return tuple(cell for cell in itertools.product(range(grid), repeat=2) if cell not in corners)


def bit_count(grid: int) -> int:
    """The number of ID bits of an N×N grid: N² − 4."""
    return grid * grid - 4


def cell_centre(grid: int, pitch: float, row: int, col: int) -> tuple[float, float]:
    """The centre of cell (row, col) in the marker frame: x = (col − (N−1)/2)·p, y = ((N−1)/2 − row)·p.

    ``row`` and ``col`` may be numpy arrays (the result is then a pair of arrays).
    """
    half = (grid - 1) / 2.0
    return ((col - half) * pitch, (half - row) * pitch)


def cell_of(grid: int, pitch: float, x: float, y: float) -> tuple[float, float]:
    """The inverse of :func:`cell_centre`: the fractional (row, col) of the marker-frame point (x, y).

    Whole numbers at the cell centres, halves midway between them; ``x`` and ``y`` may be numpy
    arrays.

    Examples
    --------
    >>> cell_of(3, 75.0, *cell_centre(3, 75.0, 0, 2))
    (0.0, 2.0)
    >>> cell_of(4, 1.0, 0.0, 0.0)   # the centre of a 4×4 marker lies between four cells
    (1.5, 1.5)
    """
    half = (grid - 1) / 2.0
    return (half - y / pitch, x / pitch + half)


def bits_to_code(bits: str) -> int:
    """Read a bit string in cell order (bit 0 first) as a code: ``'01010'`` → 10."""
    if not bits or set(bits) - {"0", "1"}:
        raise LayoutError(f"bits must be a string of 0s and 1s, got {bits!r}")
    return sum(1 << i for i, ch in enumerate(bits) if ch == "1")


def code_to_bits(code: int, grid: int) -> str:
    """Write a code as a bit string in cell order (bit 0 first): 10 on a 3×3 grid → ``'01010'``."""
    return "".join("1" if code >> i & 1 else "0" for i in range(bit_count(grid)))


def default_min_gap(patch_diameter: float) -> float:
    """The default minimum edge gap between patches: max(2 mm, 25 % of the patch diameter)."""
    return max(MIN_GAP_FLOOR_MM, MIN_GAP_FRACTION * patch_diameter)


@dataclass(frozen=True)
class MarkerLayout:
    """An N×N GlintMarker layout; validated on construction.

    Parameters
    ----------
    grid : int
        N, the number of cells per side (2–8).
    pitch : float
        Centre-to-centre distance of adjacent cells, mm.
    patch_diameter : float
        Diameter of the corner and bit patches, mm.
    anchor_diameter : float
        Diameter of the orientation anchor, mm; at least 1.25× ``patch_diameter``.
    code : int
        The ID bits as an integer (bit i ↔ 2^i, bits in row-major cell order, corners skipped).
        A board with every cell filled has ``code = 2**(N*N-4) - 1``.
    anchor_corner : Corner
        Which corner carries the orientation anchor (top-right by default).
    name : str
        A human label (``"lamp"``).
    id : int or None
        The identifier reported by the runtime; assigned when the layout joins a library.
    min_gap : float or None
        The smallest allowed edge-to-edge gap between patches, mm; ``None`` means the default
        max(2 mm, 25 % of the patch diameter).

    Raises
    ------
    LayoutError
        When the grid, sizes or code are out of range, the anchor is not distinct enough, or
        patches of the full grid (every cell filled, so that every code fits) overlap or sit
        closer than ``min_gap``.
    """

    grid: int
    pitch: float
    patch_diameter: float
    anchor_diameter: float
    code: int = 0
    anchor_corner: Corner = Corner.TOP_RIGHT
    name: str = ""
    id: int | None = None
    min_gap: float | None = field(default=None)

    def __post_init__(self) -> None:
        if isinstance(self.anchor_corner, str):
            object.__setattr__(self, "anchor_corner", _parse_corner(self.anchor_corner))
        _validate(self)

    # ---- derived geometry -------------------------------------------------------------------
    @property
    def span(self) -> float:
        """Distance between the centres of two adjacent corner anchors, (N−1)·pitch, mm."""
        return (self.grid - 1) * self.pitch

    @property
    def n_bits(self) -> int:
        """Number of ID bits, N² − 4."""
        return bit_count(self.grid)

    @property
    def bit_cells(self) -> tuple[tuple[int, int], ...]:
        """The (row, col) of every ID bit, in bit order."""
        return bit_cells(self.grid)

    @property
    def bits(self) -> tuple[bool, ...]:
        """The ID bits in bit order."""
        return tuple(bool(self.code >> i & 1) for i in range(self.n_bits))

    @property
    def bits_string(self) -> str:
        """The ID bits as a string in bit order, bit 0 first (``'01010'``)."""
        return code_to_bits(self.code, self.grid)

    @property
    def dot_count(self) -> int:
        """Number of patches: four corners plus the set bits."""
        return 4 + sum(self.bits)

    @property
    def effective_min_gap(self) -> float:
        """The minimum edge gap this layout is validated against, mm."""
        return default_min_gap(self.patch_diameter) if self.min_gap is None else self.min_gap

    @property
    def extent(self) -> float:
        """Side of the square that holds every patch (span plus the largest diameter), mm."""
        return self.span + max(self.patch_diameter, self.anchor_diameter)

    def patches(self) -> tuple[Patch, ...]:
        """Every patch in the marker frame, row-major over the filled cells."""
        return self._patches

    @cached_property
    def _patches(self) -> tuple[Patch, ...]:
        anchor = self.anchor_corner.cell(self.grid)
        corners = set(corner_cells(self.grid))
        bit_of = {cell: i for i, cell in enumerate(self.bit_cells)}
        out = []
        for row, col in itertools.product(range(self.grid), repeat=2):
            bit = bit_of.get((row, col))
            if bit is not None and not self.code >> bit & 1:
                continue
            if (row, col) == anchor:
                role, diameter = PatchRole.ANCHOR, self.anchor_diameter
            elif (row, col) in corners:
                role, diameter = PatchRole.CORNER, self.patch_diameter
            else:
                role, diameter = PatchRole.BIT, self.patch_diameter
            x, y = cell_centre(self.grid, self.pitch, row, col)
            out.append(Patch(x, y, diameter, role, row, col, bit))
        return tuple(out)

    def with_id(self, new_id: int | None) -> MarkerLayout:
        """A copy with another ID."""
        return replace(self, id=new_id)

    def geometry_key(self) -> tuple[int, float, int]:
        """What makes two layouts the same marker for a reader: grid, pitch (to 1 µm) and code."""
        return (self.grid, round(self.pitch, 3), self.code)

    def text_drawing(self) -> str:
        """A small text picture of the dots as seen from the front: ``O`` anchor, ``o`` patch, ``·`` empty."""
        filled = {(p.row, p.col): p.role for p in self.patches()}
        symbol = {PatchRole.ANCHOR: "O", PatchRole.CORNER: "o", PatchRole.BIT: "o"}
        return "\n".join(
            " ".join(symbol[filled[(r, c)]] if (r, c) in filled else "·" for c in range(self.grid)) for r in range(self.grid)
        )


def _parse_corner(text: str) -> Corner:
    try:
        return Corner(text)
    except ValueError:
        known = ", ".join(c.value for c in Corner)
        raise LayoutError(f"anchor corner must be one of {known}, got {text!r}") from None


def _validate(layout: MarkerLayout) -> None:
    _validate_numbers(layout)
    _validate_code(layout)
    _validate_spacing(layout)


def _validate_numbers(layout: MarkerLayout) -> None:
    if not isinstance(layout.grid, int) or isinstance(layout.grid, bool):
        raise LayoutError(f"grid must be a whole number, got {layout.grid!r}")
    if not MIN_GRID <= layout.grid <= MAX_GRID:
        raise LayoutError(f"grid must be between {MIN_GRID} and {MAX_GRID}, got {layout.grid}")
    for label, value in (
        ("pitch", layout.pitch),
        ("patch diameter", layout.patch_diameter),
        ("anchor diameter", layout.anchor_diameter),
    ):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise LayoutError(f"{label} must be a positive length in mm, got {_plain(value)}")
    if layout.pitch > MAX_PITCH_MM:
        raise LayoutError(
            f"pitch must be at most {MAX_PITCH_MM:g} mm (span {(layout.grid - 1) * MAX_PITCH_MM:g} mm on a "
            f"{layout.grid}×{layout.grid} grid), got {layout.pitch:g} mm"
        )
    if layout.min_gap is not None and (not math.isfinite(layout.min_gap) or layout.min_gap < 0):
        raise LayoutError(f"minimum gap must be zero or a positive length in mm, got {_plain(layout.min_gap)}")
    if layout.anchor_diameter < MIN_ANCHOR_RATIO * layout.patch_diameter - 1e-9:
        raise LayoutError(
            f"orientation anchor ({layout.anchor_diameter:g} mm) must be at least "
            f"{MIN_ANCHOR_RATIO:g}× the corner patches ({layout.patch_diameter:g} mm), i.e. "
            f"≥ {MIN_ANCHOR_RATIO * layout.patch_diameter:g} mm, so its glint stands out"
        )
    if layout.id is not None and (not isinstance(layout.id, int) or isinstance(layout.id, bool) or not 0 <= layout.id <= MAX_ID):
        raise LayoutError(f"id must be a whole number from 0 to {MAX_ID}, got {_plain(layout.id)}")


def _plain(value: object) -> str:
    """A number as people write it (``5e+11``, ``-3``), never a numpy repr such as ``np.float64(5.0)``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return repr(value)
    return str(int(value)) if isinstance(value, numbers.Integral) else f"{float(value):g}"


def _validate_code(layout: MarkerLayout) -> None:
    limit = 1 << bit_count(layout.grid)
    if not isinstance(layout.code, int) or isinstance(layout.code, bool) or not 0 <= layout.code < limit:
        raise LayoutError(
            f"code must be a whole number from 0 to {limit - 1} for a {layout.grid}×{layout.grid} grid "
            f"({bit_count(layout.grid)} ID bits), got {_plain(layout.code)}"
        )


def _validate_spacing(layout: MarkerLayout) -> None:
    """Check the gaps of the full grid, so that every code of this geometry is valid too.

    The answer depends on the geometry alone, not the code, so it is computed once per geometry
    (a library of 50 000 layouts of one geometry is checked once).
    """
    problem = _spacing_problem(
        layout.grid, layout.pitch, layout.patch_diameter, layout.anchor_diameter, layout.anchor_corner, layout.effective_min_gap
    )
    if problem is not None:
        raise LayoutError(problem)


@functools.lru_cache(maxsize=4096)
def _spacing_problem(grid: int, pitch: float, patch: float, anchor: float, corner: Corner, min_gap: float) -> str | None:
    """What is wrong with the full grid's gaps, or ``None``.

    Only neighbouring cells (right, below, both diagonals) can be closest, so those pairs suffice.
    """
    anchor_cell = corner.cell(grid)
    diameters = {cell: anchor if cell == anchor_cell else patch for cell in itertools.product(range(grid), repeat=2)}
    worst: tuple[float, tuple[int, int], tuple[int, int]] | None = None
    for (row, col), diameter in diameters.items():
        for d_row, d_col in ((0, 1), (1, 0), (1, 1), (1, -1)):
            other = (row + d_row, col + d_col)
            if other not in diameters:
                continue
            centre_distance = pitch * math.hypot(d_row, d_col)
            gap = centre_distance - (diameter + diameters[other]) / 2.0
            if worst is None or gap < worst[0]:
                worst = (gap, (row, col), other)
    if worst is None:
        return None
    gap, a, b = worst
    where = f"cells {a} and {b}"
    if gap < 0:
        return (
            f"patches at {where} would overlap by {-gap:.3g} mm at {pitch:.4g} mm pitch; "
            f"increase the span/pitch or reduce the patch or anchor diameter"
        )
    if gap < min_gap - 1e-9:
        return (
            f"patches at {where} would be {gap:.3g} mm apart edge to edge, below the minimum gap of "
            f"{min_gap:.3g} mm; increase the span/pitch or reduce the patch or anchor diameter"
        )
    return None
