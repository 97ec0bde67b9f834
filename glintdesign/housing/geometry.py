"""The designed geometry of a backing plate, as plain numbers (no CAD kernel needed).

:func:`plate_geometry` turns a layout and :class:`~glintdesign.housing.options.HousingOptions`
into a :class:`PlateGeometry`: the rounded square outline, one pocket per patch, the orientation
notch, screw holes or magnet pockets, and where the label goes. The solid modeller
(:mod:`glintdesign.housing.solids`) builds exactly this, and the tests measure the printed meshes
against it. Coordinates are the marker frame M of ``docs/frames.md`` (mm, origin at the marker
centre, +x right, +y up seen from the front); the bed side of the plate is z = 0, its top (the
retroreflective side) z = thickness.

Examples
--------
>>> from glintmarkers.layout import MarkerLayout
>>> layout = MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=10, id=10)
>>> plate = plate_geometry(layout, HousingOptions())
>>> round(plate.half_size, 3), len(plate.pockets), max(p.diameter for p in plate.pockets)
(91.2, 6, 20.4)
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

from glintdesign.errors import ParameterError, ParameterLimit
from glintdesign.housing.options import MIN_FLOOR_MM, MIN_WALL_MM, HousingOptions, Mounting
from glintdesign.naming import marker_label
from glintmarkers.layout import MarkerLayout, PatchRole, cell_centre

#: ISO 10642 M3 countersunk screw: clearance hole, head diameter (90° countersink).
SCREW_HOLE_MM = 3.4
SCREW_HEAD_MM = 6.8
#: Distance of a screw centre from the two plate edges at its corner (also the corner radius).
SCREW_EDGE_MM = 5.0
#: A magnet pocket is this much deeper than the magnet, so the magnet never stands proud.
MAGNET_DEPTH_ALLOWANCE_MM = 0.2
#: The orientation notch in the top edge: at most this deep (and at most half the margin).
NOTCH_MAX_MM = 3.0
#: Label height limits: Vera set smaller than 3 mm is not legible when printed.
LABEL_MAX_MM = 8.0
LABEL_MIN_MM = 3.0
#: Clear space kept between a label and the pockets above and below it.
LABEL_GAP_MM = 1.0
#: Window frame: lip over the window, border around the pattern, window overlap, rebate corners.
WINDOW_LIP_MM = 1.2
WINDOW_BORDER_MM = 1.0
WINDOW_OVERLAP_MM = 2.5
WINDOW_SEAT_ALLOWANCE_MM = 0.1
WINDOW_REBATE_RADIUS_MM = 1.0


@dataclass(frozen=True)
class Pocket:
    """A cylindrical recess opened from the top: centre, diameter, and its z range (mm)."""

    x: float
    y: float
    diameter: float
    z_bottom: float
    z_top: float
    role: PatchRole | None = None
    row: int | None = None
    col: int | None = None

    @property
    def radius(self) -> float:
        return self.diameter / 2.0


@dataclass(frozen=True)
class Label:
    """Text debossed on the top face, fitted into a box centred at (x, y)."""

    text: str
    x: float
    y: float
    max_width: float
    max_height: float


@dataclass(frozen=True)
class PlateGeometry:
    """Everything the plate's solid is made of (mm, marker frame, bed side at z = 0).

    Attributes
    ----------
    layout : MarkerLayout
        The marker the plate carries.
    options : HousingOptions
        The printing parameters.
    model_pitch : float
        The pitch the pockets are placed at: the layout's pitch, pre-scaled by
        ``pitch / as_printed_pitch`` when a measured pitch was given.
    half_size : float
        Half the side of the square outline.
    corner_radius : float
        Radius of the outline's rounded corners (concentric with the corner pockets, or with the
        screw holes when screwed).
    notch_depth : float
        Depth (and half-width) of the V notch in the top edge that marks "up".
    pockets : tuple of Pocket
        One pocket per patch, in :meth:`MarkerLayout.patches` order.
    magnet_pockets : tuple of Pocket
        Disc-magnet pockets below the corner pockets (magnet mounting only).
    screws : tuple of (x, y)
        Centres of the countersunk M3 holes (screw mounting only).
    label : Label or None
        The debossed ID and name, or ``None`` when disabled or when no band between two rows
        is tall enough for legible text.
    """

    layout: MarkerLayout
    options: HousingOptions
    model_pitch: float
    half_size: float
    corner_radius: float
    notch_depth: float
    pockets: tuple[Pocket, ...]
    magnet_pockets: tuple[Pocket, ...]
    screws: tuple[tuple[float, float], ...]
    label: Label | None

    @property
    def thickness(self) -> float:
        return self.options.thickness

    @property
    def side(self) -> float:
        """Side of the square outline."""
        return 2.0 * self.half_size

    @property
    def bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Designed bounding box ((xmin, ymin, zmin), (xmax, ymax, zmax))."""
        h = self.half_size
        return ((-h, -h, 0.0), (h, h, self.thickness))

    def cell_boundaries(self) -> tuple[float, ...]:
        """Coordinates halfway between adjacent cell columns (the same values serve for rows)."""
        n, pitch = self.layout.grid, self.model_pitch
        columns = [cell_centre(n, pitch, 0, col)[0] for col in range(n)]
        return tuple((left + right) / 2.0 for left, right in itertools.pairwise(columns))

    def deep_features(self) -> tuple[tuple[float, float, float], ...]:
        """Circles (x, y, r) that reach below the pockets: magnet pockets and screw heads."""
        magnets = tuple((m.x, m.y, m.radius) for m in self.magnet_pockets)
        screws = tuple((x, y, SCREW_HEAD_MM / 2.0) for x, y in self.screws)
        return magnets + screws

    def with_label_in(self, x_min: float, x_max: float, avoid_y: tuple[float, ...] = ()) -> PlateGeometry:
        """A copy whose label sits between ``x_min`` and ``x_max`` and clear of the lines y = ``avoid_y``.

        Tiling uses this to keep the label on one tile instead of cutting it at a seam.
        """
        return replace(self, label=_label(self.layout, self.options, self.pockets, self.model_pitch, x_min, x_max, avoid_y))


@dataclass(frozen=True)
class WindowFrame:
    """A frame that holds a clear IR-pass acrylic window over the pattern, printed front face down.

    z = 0 is the frame's front (the bed side when printed); the lip over the window runs to
    ``lip``, the rebate for the window from there to ``thickness``. The frame is glued or taped on
    the plate's top with the window between them (after any screws are driven).

    Attributes
    ----------
    half_size, corner_radius, notch_depth : float
        The plate's outline, so the frame lines up with it.
    opening_half, opening_radius : float
        The through opening over the pattern (concentric with the corner pockets).
    rebate_half, rebate_radius : float
        The recess the window sheet sits in.
    lip, thickness : float
        Lip thickness and overall frame thickness.
    sheet_side, sheet_radius : float
        The window sheet to cut: a square of this side with corners rounded to this radius.
    window_thickness : float
        The acrylic sheet's thickness.
    """

    half_size: float
    corner_radius: float
    notch_depth: float
    opening_half: float
    opening_radius: float
    rebate_half: float
    rebate_radius: float
    lip: float
    thickness: float
    sheet_side: float
    sheet_radius: float
    window_thickness: float

    @property
    def bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        h = self.half_size
        return ((-h, -h, 0.0), (h, h, self.thickness))


def plate_geometry(layout: MarkerLayout, options: HousingOptions) -> PlateGeometry:
    """Design the backing plate of ``layout``.

    Raises
    ------
    GlintError
        When the mounting does not fit: screws too close to the corner pockets, magnets wider than
        the corner pockets or too thick for the plate. The message says which option to change.
    """
    scale = 1.0 if options.as_printed_pitch is None else layout.pitch / options.as_printed_pitch
    model_pitch = layout.pitch * scale
    t = options.thickness
    pockets = tuple(
        Pocket(
            x=patch.x * scale,
            y=patch.y * scale,
            diameter=options.pocket_diameter(patch.diameter),
            z_bottom=t - options.pocket_depth,
            z_top=t,
            role=patch.role,
            row=patch.row,
            col=patch.col,
        )
        for patch in layout.patches()
    )
    largest = max(p.radius for p in pockets)
    half_span = (layout.grid - 1) * model_pitch / 2.0
    half_size = half_span + largest + options.margin
    corners = tuple(p for p in pockets if p.role is not PatchRole.BIT)
    screws: tuple[tuple[float, float], ...] = ()
    magnets: tuple[Pocket, ...] = ()
    if options.mounting is Mounting.SCREWS:
        corner_radius = SCREW_EDGE_MM
        screws = _screw_positions(half_size, half_span, largest, corners, options)
    else:
        corner_radius = largest + options.margin
        if options.mounting is Mounting.MAGNETS:
            magnets = _magnet_pockets(corners, options)
    notch = min(NOTCH_MAX_MM, options.margin / 2.0, half_size - corner_radius)
    label = _label(layout, options, pockets, model_pitch, -half_size, half_size, ()) if options.label else None
    return PlateGeometry(
        layout=layout,
        options=options,
        model_pitch=model_pitch,
        half_size=half_size,
        corner_radius=corner_radius,
        notch_depth=notch,
        pockets=pockets,
        magnet_pockets=magnets,
        screws=screws,
        label=label,
    )


def window_frame(plate: PlateGeometry) -> WindowFrame:
    """Design the window frame of ``plate`` for an acrylic sheet of ``options.window_thickness``.

    Raises
    ------
    GlintError
        When no window thickness was given, or the margin leaves no wall around the window.
    """
    window_t = plate.options.window_thickness
    if window_t is None:
        raise ParameterError("window_thickness", "a window frame needs the window's thickness (window_thickness)")
    largest = max(p.radius for p in plate.pockets)
    half_span = (plate.layout.grid - 1) * plate.model_pitch / 2.0
    opening_half = half_span + largest + WINDOW_BORDER_MM
    rebate_half = opening_half + WINDOW_OVERLAP_MM
    wall = plate.half_size - rebate_half
    if wall < MIN_WALL_MM - 1e-9:
        need = plate.options.margin + MIN_WALL_MM - wall
        raise ParameterLimit(
            "margin",
            f"a window frame needs a margin of {need:.3g} mm or more (the wall around the window would be {wall:.2g} mm)",
        )
    clearance = plate.options.clearance
    return WindowFrame(
        half_size=plate.half_size,
        corner_radius=plate.corner_radius,
        notch_depth=plate.notch_depth,
        opening_half=opening_half,
        opening_radius=largest + WINDOW_BORDER_MM,
        rebate_half=rebate_half,
        rebate_radius=WINDOW_REBATE_RADIUS_MM,
        lip=WINDOW_LIP_MM,
        thickness=WINDOW_LIP_MM + window_t + WINDOW_SEAT_ALLOWANCE_MM,
        sheet_side=2.0 * rebate_half - clearance,
        sheet_radius=max(WINDOW_REBATE_RADIUS_MM - clearance / 2.0, 0.0),
        window_thickness=window_t,
    )


def magnet_pocket_below(pocket: Pocket, options: HousingOptions) -> Pocket:
    """The magnet pocket under a patch pocket: magnet diameter + clearance, opened from that pocket's floor.

    Raises
    ------
    GlintError
        When the magnet is wider than the pocket or leaves less than the minimum floor.
    """
    magnet = options.magnet
    diameter = magnet.diameter + options.clearance
    if diameter > pocket.diameter + 1e-9:
        raise ParameterLimit(
            "magnet",
            f"{magnet.diameter:g} mm magnets (+{options.clearance:g} mm clearance) do not fit under "
            f"the {pocket.diameter:g} mm corner pockets; use magnets of diameter ≤ {pocket.diameter - options.clearance:g} mm",
        )
    depth = magnet.thickness + MAGNET_DEPTH_ALLOWANCE_MM
    bottom = pocket.z_bottom - depth
    if bottom < MIN_FLOOR_MM - 1e-9:
        need = options.thickness + MIN_FLOOR_MM - bottom
        raise ParameterLimit(
            "thickness", f"{magnet.thickness:g} mm thick magnets need a plate thickness of {need:.3g} mm or more"
        )
    return Pocket(pocket.x, pocket.y, diameter, bottom, pocket.z_bottom, pocket.role, pocket.row, pocket.col)


def _magnet_pockets(corners: tuple[Pocket, ...], options: HousingOptions) -> tuple[Pocket, ...]:
    return tuple(magnet_pocket_below(p, options) for p in corners)


def _screw_positions(
    half_size: float, half_span: float, largest: float, corners: tuple[Pocket, ...], options: HousingOptions
) -> tuple[tuple[float, float], ...]:
    if options.thickness < (SCREW_HEAD_MM - SCREW_HOLE_MM) / 2.0 + MIN_FLOOR_MM:
        need = (SCREW_HEAD_MM - SCREW_HOLE_MM) / 2.0 + MIN_FLOOR_MM
        raise ParameterLimit("thickness", f"countersunk M3 screws need a plate thickness of {need:.3g} mm or more")
    offset = half_size - SCREW_EDGE_MM
    positions = tuple((sx * offset, sy * offset) for sy in (1.0, -1.0) for sx in (-1.0, 1.0))
    for pocket in corners:
        sx, sy = math.copysign(1.0, pocket.x), math.copysign(1.0, pocket.y)
        distance = math.hypot(sx * offset - pocket.x, sy * offset - pocket.y)
        needed = pocket.radius + SCREW_HEAD_MM / 2.0 + MIN_WALL_MM
        if distance < needed - 1e-9:
            margin = needed / math.sqrt(2.0) + SCREW_EDGE_MM - largest
            raise ParameterLimit(
                "margin", f"M3 screws at the corners need a margin of {margin:.3g} mm or more to clear the corner pockets"
            )
    return positions


def _label(
    layout: MarkerLayout,
    options: HousingOptions,
    pockets: tuple[Pocket, ...],
    pitch: float,
    x_min: float,
    x_max: float,
    avoid_y: tuple[float, ...],
) -> Label | None:
    """Fit the label in the tallest clear band between two pocket rows (topmost on ties).

    A band spans the whole width (patches stay within their row), so it is clear of pockets,
    screws (outside the grid) and magnets (under the corner pockets).
    """
    if not options.label:
        return None
    n = layout.grid
    best: tuple[float, float] | None = None
    for row in range(n - 1):
        upper = max((p.radius for p in pockets if p.row == row), default=0.0)
        lower = max((p.radius for p in pockets if p.row == row + 1), default=0.0)
        y_hi = cell_centre(n, pitch, row, 0)[1] - upper - LABEL_GAP_MM
        y_lo = cell_centre(n, pitch, row + 1, 0)[1] + lower + LABEL_GAP_MM
        if any(y_lo - LABEL_GAP_MM < y < y_hi + LABEL_GAP_MM for y in avoid_y):
            continue
        height = y_hi - y_lo
        if best is None or height > best[0] + 1e-9:
            best = (height, (y_hi + y_lo) / 2.0)
    width = x_max - x_min - 2.0 * options.margin
    if best is None or min(best[0], LABEL_MAX_MM) < LABEL_MIN_MM or width < 4 * LABEL_MIN_MM:
        return None
    height, y = best
    return Label(marker_label(layout), (x_min + x_max) / 2.0, y, width, min(height, LABEL_MAX_MM))
