"""Fitting housings on a printer bed: tiles with alignment pins, or one puck per patch.

A plate larger than the bed is cut into tiles along lines halfway between cell columns and
rows, so no pocket is ever split. Each tile carries alignment pins on its right and top seams
and sockets on its left and bottom seams. Pins and sockets sit on the bed side, in the lower
half of the floor under the pockets: a pin's flat bottom lies on the bed and a socket is a slot
open to the bed side whose roof is a short bridge, so neither needs support; the assembled
back stays flat. Tiles keep their marker-frame coordinates (a slicer centres each on the bed).

Pucks are the alternative: one small round housing per patch, laid out on as few bed loads as
needed, placed on the object with a placement template.

Examples
--------
>>> from glintmarkers.bundled import open_layouts
>>> from glintdesign.housing.geometry import plate_geometry
>>> from glintdesign.housing.options import HousingOptions
>>> board = open_layouts("paper-board-4x4").layouts[0]
>>> tiles = plan_tiles(plate_geometry(board, HousingOptions()), Bed(220.0, 220.0))
>>> len(tiles), all(Bed(220.0, 220.0).fits(t.size) for t in tiles)
(4, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from glintdesign.errors import ParameterError, ParameterLimit
from glintdesign.housing.geometry import PlateGeometry, Pocket, magnet_pocket_below
from glintdesign.housing.options import MIN_WALL_MM, HousingOptions, Mounting

#: Alignment pin: protrusion past the seam, width; its height is half the floor under the pockets.
PIN_LENGTH_MM = 5.0
PIN_WIDTH_MM = 5.0
#: Pins overlap into their own tile by this much so the union is a clean solid.
PIN_ROOT_MM = 1.0
#: Gap between pucks on the bed.
PUCK_GAP_MM = 5.0


@dataclass(frozen=True)
class Bed:
    """A printer's bed: usable width (x) and depth (y), mm."""

    width: float
    depth: float

    def __post_init__(self) -> None:
        # Infinite is allowed (no size limit); NaN fails both comparisons.
        if not (self.width > 0 and self.depth > 0):
            raise ParameterError("bed", f"the bed must have a positive size, got {self.width!r}×{self.depth!r} mm")

    def fits(self, size: tuple[float, float]) -> bool:
        """Whether a part of footprint ``(width, depth)`` fits, as placed or turned by 90°."""
        w, d = size
        eps = 1e-9
        return (w <= self.width + eps and d <= self.depth + eps) or (d <= self.width + eps and w <= self.depth + eps)


@dataclass(frozen=True)
class Block:
    """An axis-aligned box (mm): a pin added to a tile or a socket cut from one."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    z_min: float
    z_max: float

    def distance_to(self, x: float, y: float) -> float:
        """Distance in the xy plane from the point (x, y) to this box's footprint (0 inside)."""
        dx = max(self.x_min - x, 0.0, x - self.x_max)
        dy = max(self.y_min - y, 0.0, y - self.y_max)
        return math.hypot(dx, dy)


@dataclass(frozen=True)
class Tile:
    """One printable piece of a tiled plate; row 0 is the top row of tiles, col 0 the left.

    ``x_min..x_max`` × ``y_min..y_max`` is the piece of the plate it keeps; ``pins`` stick out
    past its right and top seams, ``sockets`` are cut at its left and bottom seams.
    """

    row: int
    col: int
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    pins: tuple[Block, ...]
    sockets: tuple[Block, ...]

    @property
    def bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Footprint including the pins ((xmin, ymin), (xmax, ymax))."""
        xs = [self.x_min, self.x_max] + [v for b in self.pins for v in (b.x_min, b.x_max)]
        ys = [self.y_min, self.y_max] + [v for b in self.pins for v in (b.y_min, b.y_max)]
        return ((min(xs), min(ys)), (max(xs), max(ys)))

    @property
    def size(self) -> tuple[float, float]:
        (x0, y0), (x1, y1) = self.bounds
        return (x1 - x0, y1 - y0)

    def holds(self, pocket: Pocket) -> bool:
        """Whether ``pocket``'s centre lies on this tile."""
        return self.x_min <= pocket.x <= self.x_max and self.y_min <= pocket.y <= self.y_max


@dataclass(frozen=True)
class Puck:
    """One puck: the patch pocket it carries, its outer diameter and its centre on the bed load."""

    pocket: Pocket
    magnet: Pocket | None
    diameter: float
    x: float
    y: float
    sheet: int


def fits_bed(plate: PlateGeometry, bed: Bed) -> bool:
    """Whether the whole plate fits the bed."""
    return bed.fits((plate.side, plate.side))


def plan_tiles(plate: PlateGeometry, bed: Bed) -> tuple[Tile, ...]:
    """Cut ``plate`` into the fewest tiles (per axis) whose footprints, pins included, fit ``bed``.

    Raises
    ------
    GlintError
        When a single cell column or row with its pins is wider than the bed (use pucks), or a
        pin would cut into a magnet pocket or screw hole.
    """
    lines = plate.cell_boundaries()
    h = plate.half_size
    xs = _partition(-h, h, lines, bed.width, "column")
    ys = _partition(-h, h, lines, bed.depth, "row")
    n_cols, n_rows = len(xs) - 1, len(ys) - 1
    options = plate.options
    pin_height = (options.thickness - options.pocket_depth) / 2.0
    fit, lift = options.clearance, options.z_clearance
    if pin_height + lift + 2 * options.layer_height > options.thickness - options.pocket_depth + 1e-9:
        raise ParameterLimit(
            "thickness",
            f"a {options.thickness:g} mm plate leaves no roof over the alignment sockets at {options.layer_height:g} mm "
            f"layers; use a thicker plate or thinner layers",
        )
    tiles = []
    for row in range(n_rows):
        y_min, y_max = ys[n_rows - row - 1], ys[n_rows - row]
        for col in range(n_cols):
            x_min, x_max = xs[col], xs[col + 1]
            pins, sockets = [], []
            if col < n_cols - 1:
                pins += [_pin_x(x_max, y, pin_height) for y in _quarters(y_min, y_max)]
            if col > 0:
                sockets += [_socket_x(x_min, y, pin_height, fit, lift) for y in _quarters(y_min, y_max)]
            if row > 0:
                pins += [_pin_y(y_max, x, pin_height) for x in _quarters(x_min, x_max)]
            if row < n_rows - 1:
                sockets += [_socket_y(y_min, x, pin_height, fit, lift) for x in _quarters(x_min, x_max)]
            tiles.append(Tile(row, col, x_min, x_max, y_min, y_max, tuple(pins), tuple(sockets)))
    _check_clear(plate, tiles)
    return tuple(tiles)


def plan_pucks(plate: PlateGeometry, bed: Bed) -> tuple[Puck, ...]:
    """One puck per patch (rim = the margin), packed in rows on as many bed loads as needed.

    Each bed load is centred on the origin. Magnet mounting puts a magnet under every puck's
    pocket; screws need a plate.

    Raises
    ------
    UsageError
        For screw mounting.
    GlintError
        When the largest puck alone does not fit the bed.
    """
    options = plate.options
    if options.mounting is Mounting.SCREWS:
        raise ParameterError("mounting", "pucks are stuck on with adhesive or magnets; screws need the plate style")
    diameters = [p.diameter + 2.0 * options.margin for p in plate.pockets]
    order = sorted(range(len(plate.pockets)), key=lambda i: (-diameters[i], i))
    if not bed.fits((diameters[order[0]], diameters[order[0]])):
        raise ParameterLimit("bed", f"a {diameters[order[0]]:g} mm puck does not fit the {bed.width:g}×{bed.depth:g} mm bed")
    sheets: list[list[tuple[int, float, float]]] = [[]]
    x = y = 0.0
    shelf = 0.0
    for i in order:
        d = diameters[i]
        if x > 0 and x + d > bed.width + 1e-9:
            x, y, shelf = 0.0, y + shelf + PUCK_GAP_MM, 0.0
        if y + d > bed.depth + 1e-9:
            sheets.append([])
            x = y = shelf = 0.0
        sheets[-1].append((i, x + d / 2.0, y + d / 2.0))
        x += d + PUCK_GAP_MM
        shelf = max(shelf, d)
    pucks = []
    for index, sheet in enumerate(sheets):
        x0 = min(cx - diameters[i] / 2.0 for i, cx, _ in sheet)
        x1 = max(cx + diameters[i] / 2.0 for i, cx, _ in sheet)
        y0 = min(cy - diameters[i] / 2.0 for i, _, cy in sheet)
        y1 = max(cy + diameters[i] / 2.0 for i, _, cy in sheet)
        for i, cx, cy in sheet:
            pucks.append(_puck(plate.pockets[i], options, diameters[i], cx - (x0 + x1) / 2.0, cy - (y0 + y1) / 2.0, index))
    return tuple(pucks)


def _puck(pocket: Pocket, options: HousingOptions, diameter: float, x: float, y: float, sheet: int) -> Puck:
    moved = Pocket(x, y, pocket.diameter, pocket.z_bottom, pocket.z_top, pocket.role, pocket.row, pocket.col)
    magnet = magnet_pocket_below(moved, options) if options.mounting is Mounting.MAGNETS else None
    return Puck(moved, magnet, diameter, x, y, sheet)


def _partition(start: float, stop: float, lines: tuple[float, ...], capacity: float, what: str) -> list[float]:
    """Greedy cut of [start, stop] at ``lines``: each piece plus the pins on its high side fits ``capacity``.

    Greedy (always the farthest line that still fits) gives the fewest pieces for an interval.
    """
    cuts = [start]
    while stop - cuts[-1] > capacity + 1e-9:
        fitting = [c for c in lines if c > cuts[-1] + 1e-9 and c - cuts[-1] + PIN_LENGTH_MM <= capacity + 1e-9]
        if not fitting:
            raise ParameterLimit(
                "bed",
                f"one cell {what} of the plate does not fit the bed ({capacity:g} mm) with its alignment pins; "
                f"use pucks or a larger bed",
            )
        cuts.append(max(fitting))
    cuts.append(stop)
    return cuts


def _quarters(low: float, high: float) -> tuple[float, float]:
    span = high - low
    return (low + span / 4.0, low + 3.0 * span / 4.0)


def _pin_x(seam: float, y: float, height: float) -> Block:
    w = PIN_WIDTH_MM / 2.0
    return Block(seam - PIN_ROOT_MM, seam + PIN_LENGTH_MM, y - w, y + w, 0.0, height)


def _pin_y(seam: float, x: float, height: float) -> Block:
    w = PIN_WIDTH_MM / 2.0
    return Block(x - w, x + w, seam - PIN_ROOT_MM, seam + PIN_LENGTH_MM, 0.0, height)


def _socket_x(seam: float, y: float, height: float, fit: float, lift: float) -> Block:
    w = (PIN_WIDTH_MM + fit) / 2.0
    return Block(seam - PIN_ROOT_MM, seam + PIN_LENGTH_MM + fit, y - w, y + w, -1.0, height + lift)


def _socket_y(seam: float, x: float, height: float, fit: float, lift: float) -> Block:
    w = (PIN_WIDTH_MM + fit) / 2.0
    return Block(x - w, x + w, seam - PIN_ROOT_MM, seam + PIN_LENGTH_MM + fit, -1.0, height + lift)


def _check_clear(plate: PlateGeometry, tiles: list[Tile]) -> None:
    for tile in tiles:
        for block in tile.pins + tile.sockets:
            for x, y, r in plate.deep_features():
                if block.distance_to(x, y) < r + MIN_WALL_MM:
                    raise ParameterLimit(
                        "bed",
                        f"an alignment pin of tile r{tile.row}c{tile.col} would cut into a magnet pocket or screw hole at "
                        f"({x:.1f}, {y:.1f}) mm; try another bed size or pucks",
                    )
