"""build123d solids of the designed housings (imports build123d: load lazily).

Each function builds exactly the numbers of a :mod:`~glintdesign.housing.geometry` or
:mod:`~glintdesign.housing.tiling` record, so the exported meshes can be checked against them.
All cutting tools are made first and subtracted in one boolean per part (one boolean over many
tools is much faster than one per tool), and every tool overshoots the faces it opens by 1 mm so
no coplanar faces reach the kernel.
"""

from __future__ import annotations

from collections.abc import Sequence

import build123d as bd

from glintdesign.housing.geometry import SCREW_HEAD_MM, SCREW_HOLE_MM, Label, PlateGeometry, Pocket, WindowFrame
from glintdesign.housing.label import label_shapes
from glintdesign.housing.tiling import Block, Puck, Tile

_OVERSHOOT = 1.0
_BOTTOM = (bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN)


def plate_solid(plate: PlateGeometry) -> bd.Part:
    """The backing plate: chamfered outline with the notch, pockets, label, screws or magnets."""
    body = _outline_body(plate.half_size, plate.corner_radius, plate.notch_depth, plate.thickness)
    body = _chamfer_top(body, plate.options.chamfer)
    tools = [_pocket_tool(p) for p in plate.pockets + plate.magnet_pockets]
    tools += [_countersink_tool(x, y, plate.thickness) for x, y in plate.screws]
    if plate.label is not None:
        tools.append(_label_tool(plate.label, plate.thickness, plate.options.label_depth))
    return body - tools


def tile_solid(plate_part: bd.Part, plate: PlateGeometry, tile: Tile) -> bd.Part:
    """One tile: the plate's solid cut to the tile's rectangle, plus its pins, minus its sockets."""
    z0, z1 = -_OVERSHOOT, plate.thickness + _OVERSHOOT
    keep = _box(Block(tile.x_min, tile.x_max, tile.y_min, tile.y_max, z0, z1))
    piece = plate_part & keep
    if tile.pins:
        piece = piece + [_box(b) for b in tile.pins]
    if tile.sockets:
        piece = piece - [_box(b) for b in tile.sockets]
    return piece


def pucks_solid(pucks: Sequence[Puck], thickness: float, chamfer: float) -> bd.Compound:
    """One bed load of pucks as a compound of separate solids."""
    solids = []
    for puck in pucks:
        body = bd.Pos(puck.x, puck.y, 0.0) * bd.Cylinder(puck.diameter / 2.0, thickness, align=_BOTTOM)
        body = _chamfer_top(body, chamfer)
        tools = [_pocket_tool(puck.pocket)] + ([_pocket_tool(puck.magnet)] if puck.magnet is not None else [])
        solids.extend((body - tools).solids())
    return bd.Compound(children=solids)


def window_frame_solid(frame: WindowFrame) -> bd.Part:
    """The window frame as printed: front face on the bed, the rebate for the sheet opening upwards."""
    body = _outline_body(frame.half_size, frame.corner_radius, frame.notch_depth, frame.thickness)
    opening = bd.Pos(0, 0, -_OVERSHOOT) * bd.extrude(
        bd.RectangleRounded(2 * frame.opening_half, 2 * frame.opening_half, frame.opening_radius),
        frame.thickness + 2 * _OVERSHOOT,
    )
    rebate = bd.Pos(0, 0, frame.lip) * bd.extrude(
        bd.RectangleRounded(2 * frame.rebate_half, 2 * frame.rebate_half, frame.rebate_radius),
        frame.thickness - frame.lip + _OVERSHOOT,
    )
    return body - [opening, rebate]


def _outline_body(half: float, radius: float, notch: float, thickness: float) -> bd.Part:
    outline = bd.RectangleRounded(2 * half, 2 * half, radius)
    if notch > 0:
        # A 90° V: 2·notch wide at the edge, apex ``notch`` deep, overshooting the edge.
        reach = notch + _OVERSHOOT
        outline = outline - bd.Polygon((-reach, half + _OVERSHOOT), (reach, half + _OVERSHOOT), (0.0, half - notch), align=None)
    return bd.extrude(outline, thickness)


def _chamfer_top(body: bd.Part, size: float) -> bd.Part:
    if size <= 0:
        return body
    top = body.faces().sort_by(bd.Axis.Z)[-1]
    return bd.chamfer(top.outer_wire().edges(), size)


def _pocket_tool(pocket: Pocket) -> bd.Part:
    height = pocket.z_top - pocket.z_bottom + _OVERSHOOT
    return bd.Pos(pocket.x, pocket.y, pocket.z_bottom) * bd.Cylinder(pocket.radius, height, align=_BOTTOM)


def _countersink_tool(x: float, y: float, thickness: float) -> bd.Part:
    """An M3 clearance hole with a 90° countersink opening at the top face."""
    hole = bd.Pos(x, y, -_OVERSHOOT) * bd.Cylinder(SCREW_HOLE_MM / 2, thickness + 2 * _OVERSHOOT, align=_BOTTOM)
    sink_depth = (SCREW_HEAD_MM - SCREW_HOLE_MM) / 2
    cone = bd.Pos(x, y, thickness - sink_depth) * bd.Cone(
        SCREW_HOLE_MM / 2, SCREW_HEAD_MM / 2 + _OVERSHOOT, sink_depth + _OVERSHOOT, align=_BOTTOM
    )
    return hole + cone


def _label_tool(label: Label, thickness: float, depth: float) -> bd.Part:
    """The label's glyph regions (planar polygons with holes) extruded down ``depth`` from the top face."""
    faces = [bd.Face(_polygon_wire(outer), [_polygon_wire(hole) for hole in holes]) for outer, holes in label_shapes(label)]
    # Explicit direction: TrueType outer contours run clockwise, so the faces' normals point down.
    return bd.Pos(0, 0, thickness - depth) * bd.extrude(bd.Sketch(faces), depth + _OVERSHOOT, dir=(0, 0, 1))


def _polygon_wire(points) -> bd.Wire:
    return bd.Wire.make_polygon([(float(x), float(y), 0.0) for x, y in points], close=True)


def _box(block: Block) -> bd.Part:
    return bd.Pos(block.x_min, block.y_min, block.z_min) * bd.Box(
        block.x_max - block.x_min,
        block.y_max - block.y_min,
        block.z_max - block.z_min,
        align=(bd.Align.MIN, bd.Align.MIN, bd.Align.MIN),
    )
