"""Which parts a housing is printed as, decided before any solid is built (no CAD kernel).

:func:`plan_housing` designs the plate, decides between one plate, tiles and pucks for the
printer bed, adds the optional window frame, and lists each part with its name, designed bounds
and pockets. The command checks its output files against the plan before spending seconds on
solids; :func:`glintdesign.housing.build.build_housing` then builds exactly the plan.

Examples
--------
>>> from glintmarkers.bundled import open_layouts
>>> board = open_layouts("paper-board-4x4").layouts[0]
>>> [part.name for part in plan_housing(board, HousingOptions(), Bed(220.0, 220.0)).parts]
['tile-r0c0', 'tile-r0c1', 'tile-r1c0', 'tile-r1c1']
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from glintdesign.errors import ParameterError, ParameterLimit
from glintdesign.housing.geometry import PlateGeometry, Pocket, WindowFrame, plate_geometry, window_frame
from glintdesign.housing.options import HousingOptions, Style
from glintdesign.housing.tiling import Bed, Puck, Tile, fits_bed, plan_pucks, plan_tiles
from glintmarkers.layout import MarkerLayout

Bounds = tuple[tuple[float, float, float], tuple[float, float, float]]


class PartKind(enum.Enum):
    """The kinds of printable part."""

    PLATE = "plate"
    TILE = "tile"
    PUCKS = "pucks"
    WINDOW_FRAME = "window-frame"


@dataclass(frozen=True)
class PartPlan:
    """One printable part.

    Attributes
    ----------
    kind : PartKind
        What the part is.
    name : str
        ``plate``, ``tile-r0c1``, ``pucks-1`` or ``window-frame``: the file-name suffix.
    bounds : ((x, y, z), (x, y, z))
        The designed bounding box, mm, in the part's own coordinates.
    pockets : tuple of Pocket
        The patch pockets on this part (none on a window frame).
    tile : Tile or None
        The tile this part is, for tiles.
    pucks : tuple of Puck
        The pucks of this bed load, for pucks.
    """

    kind: PartKind
    name: str
    bounds: Bounds
    pockets: tuple[Pocket, ...]
    tile: Tile | None = None
    pucks: tuple[Puck, ...] = ()

    @property
    def footprint(self) -> tuple[float, float]:
        """Width and depth on the bed, mm."""
        (x0, y0, _), (x1, y1, _) = self.bounds
        return (x1 - x0, y1 - y0)


@dataclass(frozen=True)
class HousingPlan:
    """All parts of one marker's housing and the designs they come from."""

    layout: MarkerLayout
    plate: PlateGeometry
    style: Style
    parts: tuple[PartPlan, ...]
    tiles: tuple[Tile, ...] = ()
    pucks: tuple[Puck, ...] = ()
    frame: WindowFrame | None = None
    notes: tuple[str, ...] = ()


def plan_housing(
    layout: MarkerLayout, options: HousingOptions, bed: Bed | None = None, style: Style = Style.PLATE
) -> HousingPlan:
    """Plan the housing of ``layout`` for ``bed`` (``None``: no size limit).

    A plate that does not fit the bed is tiled; ``style=Style.PUCKS`` makes one puck per patch.

    Raises
    ------
    UsageError
        For a window frame with pucks.
    GlintError
        When the mounting, tiles or window frame do not fit (the message names the option).
    """
    plate = plate_geometry(layout, options)
    if style is Style.PUCKS:
        if options.window_thickness is not None:
            raise ParameterError(
                "window_thickness", "a window frame goes over a plate, not pucks; drop the window or use the plate style"
            )
        return _pucks_plan(layout, plate, bed or Bed(float("inf"), float("inf")))
    notes: list[str] = []
    tiles: tuple[Tile, ...] = ()
    if bed is None or fits_bed(plate, bed):
        parts = [PartPlan(PartKind.PLATE, "plate", plate.bounds, plate.pockets)]
    else:
        if options.window_thickness is not None:
            raise ParameterLimit(
                "window_thickness",
                f"the {plate.side:.1f} mm plate needs tiles on the {bed.width:g}×{bed.depth:g} mm bed, and a window frame "
                f"must be one piece; drop the window or use a larger bed",
            )
        tiles = plan_tiles(plate, bed)
        first = min(tiles, key=lambda t: (t.row, t.col))
        seams = tuple(sorted({t.y_min for t in tiles} - {-plate.half_size}))
        if options.label:
            plate = plate.with_label_in(first.x_min, first.x_max, seams)
        parts = [
            PartPlan(
                PartKind.TILE,
                f"tile-r{t.row}c{t.col}",
                ((t.bounds[0][0], t.bounds[0][1], 0.0), (t.bounds[1][0], t.bounds[1][1], plate.thickness)),
                tuple(p for p in plate.pockets if t.holds(p)),
                tile=t,
            )
            for t in tiles
        ]
        notes.append(f"the {plate.side:.1f} mm plate is cut into {len(tiles)} tiles joined by alignment pins")
    if options.label and plate.label is None:
        notes.append("no band between pocket rows is tall enough for a legible label; the label is left out")
    frame = None
    if options.window_thickness is not None:
        frame = window_frame(plate)
        parts.append(PartPlan(PartKind.WINDOW_FRAME, "window-frame", frame.bounds, ()))
        notes.append(
            f"window: cut a {frame.sheet_side:.1f}×{frame.sheet_side:.1f}×{frame.window_thickness:g} mm clear IR-pass "
            f"acrylic sheet (corners r {frame.sheet_radius:.1f} mm); print the frame front face down"
        )
    return HousingPlan(layout, plate, Style.PLATE, tuple(parts), tiles=tiles, frame=frame, notes=tuple(notes))


def _pucks_plan(layout: MarkerLayout, plate: PlateGeometry, bed: Bed) -> HousingPlan:
    pucks = plan_pucks(plate, bed)
    thickness = plate.options.thickness
    parts = []
    for sheet in sorted({p.sheet for p in pucks}):
        load = tuple(p for p in pucks if p.sheet == sheet)
        x0 = min(p.x - p.diameter / 2 for p in load)
        x1 = max(p.x + p.diameter / 2 for p in load)
        y0 = min(p.y - p.diameter / 2 for p in load)
        y1 = max(p.y + p.diameter / 2 for p in load)
        parts.append(
            PartPlan(
                PartKind.PUCKS,
                f"pucks-{sheet + 1}",
                ((x0, y0, 0.0), (x1, y1, thickness)),
                tuple(p.pocket for p in load),
                pucks=load,
            )
        )
    note = f"{len(pucks)} pucks on {len(parts)} bed load(s); place them with the marker's placement template"
    return HousingPlan(layout, plate, Style.PUCKS, tuple(parts), pucks=pucks, notes=(note,))
