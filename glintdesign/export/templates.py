"""Cutting and placement templates of one marker, as format-neutral documents.

Both are drawn at true scale in the marker frame (mm, origin at the marker centre, +y up, seen
from the front, so the orientation anchor of a default layout is at the top right) and then laid
onto pages by :mod:`glintdesign.export.tiles`.

* The **cutting template** has one closed cut circle per patch at its place in the layout, so a
  vinyl-cut marker can be weeded and moved to the object in one piece with transfer tape. With a
  kerf the cut path runs ``kerf / 2`` outside the patch edge, so the piece that falls out has the
  designed diameter.
* The **placement template** is a paper jig: every patch filled and outlined with a crosshair at
  its centre, the orientation anchor highlighted, empty bit cells dashed, an "up" arrow, the span
  dimensioned, and the marker's ID, name, code and the definition of span printed beside it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from glintdesign.errors import ParameterError
from glintdesign.export.frame import content_area, frame_elements
from glintdesign.export.glyphs import printable
from glintdesign.export.pages import Circle, Document, Element, Line, Op, Page, PageFormat, Polygon, Text
from glintdesign.export.tiles import tile_drawing
from glintdesign.naming import marker_label
from glintmarkers.layout import MarkerLayout, PatchRole, cell_centre

#: Fill of a patch on the placement template, and of the orientation anchor (highlighted).
PATCH_FILL = "#C8C8C8"
ANCHOR_FILL = "#F2A65A"
#: Stroke width of the printed patch outlines (centred on the patch edge), mm.
OUTLINE_WIDTH_MM = 0.25
#: How far crosshair arms reach beyond a patch's edge, mm.
CROSSHAIR_ARM_MM = 4.0
#: Layers of the jig's orientation anchor and empty bit cells (their own DXF layers and SVG sub-groups).
ANCHOR_LAYER = "ANCHOR"
EMPTY_LAYER = "EMPTY"


@dataclass(frozen=True)
class TemplateOptions:
    """Geometry options shared by the templates.

    Parameters
    ----------
    page : PageFormat
        The paper or cutter-mat size and margin.
    kerf : float
        Width of the cut (laser spot, blade), mm; cut paths move out by half of it. 0 = none.
    """

    page: PageFormat
    kerf: float = 0.0


def check_kerf(layouts: Sequence[MarkerLayout], kerf: float) -> None:
    """Reject a kerf that is negative or not smaller than the smallest patch radius."""
    check_kerf_value(kerf, min(layout.patch_diameter for layout in layouts) / 2.0, "patch radius")


def check_kerf_value(kerf: float, smallest_radius: float, what: str = "radius") -> None:
    """Reject a kerf that is negative or not smaller than ``smallest_radius`` (mm)."""
    if not math.isfinite(kerf) or kerf < 0:
        raise ParameterError("kerf", f"kerf must be zero or positive, got {kerf:g} mm")
    if kerf >= smallest_radius:
        raise ParameterError("kerf", f"kerf {kerf:g} mm is not smaller than the smallest {what} ({smallest_radius:g} mm)")


def cutting_template(layout: MarkerLayout, options: TemplateOptions) -> Document:
    """The cutting template of ``layout``: one cut circle per patch, anchor marked, kerf applied.

    On an unframed page (a cutter mat) the only text is the marker's label, in the draw layer,
    so the cutter can pen it beside the pattern; a tiled cut carries its registration crosses in
    the draw layer too.
    """
    check_kerf([layout], options.kerf)
    drawing: list[Element] = []
    mat = not options.page.framed
    for patch in layout.patches():
        drawing.append(Circle(patch.x, patch.y, patch.radius + options.kerf / 2.0, Op.CUT))
        if patch.role is PatchRole.ANCHOR and not mat:
            drawing.append(Text(patch.x, patch.y - patch.radius - 4.5, "anchor", 3.0, align="centre"))
    bottom = -layout.span / 2 - max(layout.patch_diameter, layout.anchor_diameter) / 2 - 10.0
    if mat:
        label = f"{marker_label(layout)}: anchor {layout.anchor_corner.value}, front view"
        drawing.append(Text(0.0, bottom, printable(label), 3.0, Op.DRAW, align="centre"))
    else:
        counts = (
            f"{layout.dot_count} patches: 1× {layout.anchor_diameter:g} mm anchor, "
            f"{layout.dot_count - 1}× {layout.patch_diameter:g} mm"
        )
        kerf = f", cut paths {options.kerf / 2:g} mm outside for a {options.kerf:g} mm kerf" if options.kerf else ""
        drawing.append(Text(0.0, bottom, f"{marker_label(layout)}: {counts}{kerf}", 3.0, align="centre"))
    title = f"GlintMarker {marker_label(layout)}: cutting template"
    subtitle = f"{layout.grid}×{layout.grid}, span {layout.span:g} mm, code {layout.code}; front view, true scale."
    return _document(tuple(drawing), layout, options, title, subtitle, kind="cutting", mark_op=Op.DRAW)


def placement_template(layout: MarkerLayout, options: TemplateOptions) -> Document:
    """The placement jig of ``layout``: outlines, crosshairs, anchor, up arrow, span and labels."""
    drawing: list[Element] = []
    filled = {(p.row, p.col) for p in layout.patches()}
    for patch in layout.patches():
        anchor = patch.role is PatchRole.ANCHOR
        layer = ANCHOR_LAYER if anchor else None
        fill = ANCHOR_FILL if anchor else PATCH_FILL
        drawing.append(Circle(patch.x, patch.y, patch.radius, Op.INK, fill=fill, stroke=False, layer=layer))
        drawing.append(Circle(patch.x, patch.y, patch.radius, Op.GUIDE, width=OUTLINE_WIDTH_MM, layer=layer))
        drawing.extend(_crosshair(patch.x, patch.y, patch.radius + CROSSHAIR_ARM_MM))
        if anchor:
            y = patch.y - patch.radius - CROSSHAIR_ARM_MM - 3.5
            drawing.append(Text(patch.x, y, "orientation anchor", 2.8, align="centre", layer=ANCHOR_LAYER))
    for row, col in layout.bit_cells:
        if (row, col) not in filled:
            x, y = cell_centre(layout.grid, layout.pitch, row, col)
            drawing.append(Circle(x, y, layout.patch_diameter / 2, Op.GUIDE, width=0.15, fill=None, layer=EMPTY_LAYER))
            drawing.append(Text(x, y - 1.0, "empty", 2.4, align="centre", layer=EMPTY_LAYER))
    drawing.extend(_span_dimension(layout))
    drawing.extend(_up_arrow(layout))
    drawing.extend(_definition(layout))
    title = f"GlintMarker {marker_label(layout)}: placement template"
    subtitle = "Front view, true scale: centre each patch on its crosshair; orange = orientation anchor."
    return _document(tuple(drawing), layout, options, title, subtitle, kind="placement")


def _document(
    drawing: tuple[Element, ...],
    layout: MarkerLayout,
    options: TemplateOptions,
    title: str,
    subtitle: str,
    *,
    kind: str,
    mark_op: Op = Op.GUIDE,
) -> Document:
    largest = max(layout.patch_diameter, layout.anchor_diameter)
    overlap = max(20.0, largest + 2 * CROSSHAIR_ARM_MM + 6.0)
    page = options.page
    tiles = tile_drawing(drawing, content_area(page), overlap, mark_op=mark_op)
    if len(tiles) > 1:
        turned = page.landscape()
        turned_tiles = tile_drawing(drawing, content_area(turned), overlap, mark_op=mark_op)
        if len(turned_tiles) < len(tiles):
            page, tiles = turned, turned_tiles
    pages = []
    for number, tile in enumerate(tiles, start=1):
        label = f"page {number} of {len(tiles)}" + (f", {tile.label}" if tile.label else "")
        note = subtitle + (" Tiles overlap: align the crosses." if tile.label else "")
        frame = frame_elements(page, title, note, label)
        pages.append(Page(page.width, page.height, frame + tile.elements, label=label))
    geometry = f"{layout.grid}x{layout.grid}, span {layout.span:g} mm, code {layout.code}"
    subject = f"{kind} template of GlintMarker {marker_label(layout)} ({geometry})"
    return Document(title=title, subject=subject, pages=tuple(pages), keywords=("GlintMarkers", kind))


def _crosshair(x: float, y: float, reach: float) -> tuple[Line, Line]:
    return (Line(x - reach, y, x + reach, y, Op.GUIDE, 0.2), Line(x, y - reach, x, y + reach, Op.GUIDE, 0.2))


def _span_dimension(layout: MarkerLayout) -> tuple[Element, ...]:
    """A dimension line between the two top corner centres, labelled with the span."""
    half = layout.span / 2
    y = half + max(layout.patch_diameter, layout.anchor_diameter) / 2 + CROSSHAIR_ARM_MM + 6.0
    return (
        Line(-half, y, half, y, Op.INK, 0.2),
        Line(-half, y - 2.5, -half, y + 2.5, Op.INK, 0.2),
        Line(half, y - 2.5, half, y + 2.5, Op.INK, 0.2),
        Line(-half, y - 2.5, -half, half, Op.GUIDE, 0.1, dashed=True),
        Line(half, y - 2.5, half, half, Op.GUIDE, 0.1, dashed=True),
        Text(0.0, y + 1.5, f"span {layout.span:g} mm", 3.2, align="centre"),
    )


def _up_arrow(layout: MarkerLayout) -> tuple[Element, ...]:
    """An arrow pointing to the marker's top, left of the drawing, labelled UP."""
    x = -layout.span / 2 - layout.patch_diameter / 2 - CROSSHAIR_ARM_MM - 5.0
    length = min(40.0, layout.span / 2)
    head = ((x - 3.0, length / 2 - 5.0), (x + 3.0, length / 2 - 5.0), (x, length / 2 + 1.0))
    return (
        Line(x, -length / 2, x, length / 2 - 5.0, Op.INK, 0.6),
        Polygon(head, Op.INK, 0.2, filled=True),
        Text(x, length / 2 + 3.0, "UP", 3.5, align="centre"),
    )


def _definition(layout: MarkerLayout) -> tuple[Text, ...]:
    """The lines printed under the marker: identity, code, sizes and what "span" means."""
    y = -layout.span / 2 - max(layout.patch_diameter, layout.anchor_diameter) / 2 - CROSSHAIR_ARM_MM - 9.0
    bits = f"bits {layout.bits_string or '-'}, bit 0 first"
    sizes = f"patches {layout.patch_diameter:g} mm, orientation anchor {layout.anchor_diameter:g} mm"
    lines = (
        f"{marker_label(layout)}: {layout.grid}×{layout.grid} grid, code {layout.code} ({bits}), {layout.dot_count} patches",
        f"span = distance between the centres of two adjacent corner anchors = (N−1) × pitch = {layout.span:g} mm",
        f"pitch {layout.pitch:g} mm, {sizes} ({layout.anchor_corner.value})",
    )
    return tuple(Text(0.0, y - 4.2 * i, printable(text), 2.8, align="centre") for i, text in enumerate(lines))
