"""The assembly page of one marker: the steps from sheeting to a placed marker, and what to measure.

One printed page per marker: what you need, numbered steps (print the jig, cut, weed, lift with
transfer tape, orient by the anchor, place, measure), a small drawing of the marker (not to scale)
with its anchor and top marked, and the distances to check once it is stuck down: the span, the
diagonal and every patch's centre. A span that is off biases every distance the detector
reports by the same fraction, so the page prints that sensitivity.

Examples
--------
>>> from glintmarkers.layout import MarkerLayout
>>> from glintdesign.export.pages import page_format
>>> lamp = MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=10, name="lamp", id=3)
>>> doc = assembly_page(lamp, AssemblyOptions(page_format("a4")))
>>> len(doc.pages), doc.title
(1, 'GlintMarker ID 3 lamp: assembly')
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from glintdesign.errors import ParameterLimit
from glintdesign.export.frame import content_area, frame_elements
from glintdesign.export.glyphs import printable
from glintdesign.export.pages import Circle, Document, Element, Line, Op, Page, PageFormat, Polygon, Text
from glintdesign.naming import marker_label, marker_stem
from glintmarkers.layout import MarkerLayout, PatchRole

#: Size of the drawing of the marker on the page (its extent, mm): a sketch, not to scale.
SKETCH_MM = 60.0
#: Patches listed one per line up to this many (larger grids: the layout file has them).
MAX_LISTED_PATCHES = 16
_LINE_MM = 4.6
_TEXT_MM = 3.0


@dataclass(frozen=True)
class AssemblyOptions:
    """What the assembly page says besides the layout.

    Parameters
    ----------
    page : PageFormat
        The paper the page is printed on.
    material : str
        The sheeting's name (from :mod:`glintdesign.materials`), or "" when unknown.
    kerf : float
        The kerf the cutting template was compensated for, mm.
    """

    page: PageFormat
    material: str = ""
    kerf: float = 0.0


def assembly_page(layout: MarkerLayout, options: AssemblyOptions) -> Document:
    """The one-page assembly instructions of ``layout``."""
    page = options.page
    area = content_area(page)
    label = marker_label(layout)
    title = f"GlintMarker {label}: assembly"
    subtitle = (
        f"{layout.grid}×{layout.grid}, span {layout.span:g} mm, code {layout.code}; steps, orientation and what to measure."
    )
    elements: list[Element] = list(frame_elements(page, title, printable(subtitle), "assembly"))
    y = area.y1 - _TEXT_MM
    x = area.x0
    for line in _steps(layout, options):
        elements.append(Text(x, y, printable(line), _TEXT_MM if not line.startswith("  ") else 2.7))
        y -= _LINE_MM
    for line in _measurements(layout):
        elements.append(Text(x, y, printable(line), 2.7))
        y -= _LINE_MM * 0.85
    sketch_y = y - SKETCH_MM / 2 - 12.0
    if sketch_y - SKETCH_MM / 2 - 8.0 < area.y0:
        raise ParameterLimit("page", f"the assembly page of {label} does not fit a {page.label} page; use a larger page")
    elements.extend(_sketch(layout, (area.x0 + area.x1) / 2, sketch_y))
    subject = f"assembly page of GlintMarker {label} ({layout.grid}x{layout.grid}, span {layout.span:g} mm)"
    return Document(title=title, subject=subject, pages=(Page(page.width, page.height, tuple(elements), label="assembly"),))


def _steps(layout: MarkerLayout, options: AssemblyOptions) -> list[str]:
    stem = marker_stem(layout)
    corner = layout.anchor_corner.value
    sheeting = options.material or "retroreflective sheeting"
    cut = f"Cut {stem}-cut from {sheeting}" + (f" (kerf compensated: {options.kerf:g} mm)." if options.kerf else ".")
    return [
        "You need: the sheeting, transfer tape, the cutting template, the placement template, calipers.",
        f"1. Print {stem}-placement at 100 % / actual size; its ruler must measure 100 mm.",
        f"2. {cut} Never laser-cut PVC-based sheeting.",
        f"3. Weed the sheeting around the {layout.dot_count} patches; keep every patch on its liner.",
        "4. Lay transfer tape over all patches and lift them together: the geometry stays exact.",
        f"5. Orient it: seen from the front, the large orientation anchor ({layout.anchor_diameter:g} mm) is {corner}.",
        "6. Tape the placement template on the object (or use the housing: its notch is up) and",
        "   press each patch down centred on its crosshair; peel the tape off slowly.",
        "7. Measure (calipers, centre to centre; each patch's edges, averaged):",
    ]


def _measurements(layout: MarkerLayout) -> list[str]:
    span, diagonal = layout.span, layout.span * math.sqrt(2.0)
    per_mm = 100.0 / span
    lines = [
        f"  span (adjacent corners): {span:.1f} mm; diagonal (opposite corners): {diagonal:.1f} mm",
        f"  1 mm of span error biases every distance reading by {per_mm:.2f} %; aim for ±0.3 mm",
        f"  patches {layout.patch_diameter:g} mm, anchor {layout.anchor_diameter:g} mm (front view, mm from the centre):",
    ]
    patches = layout.patches()
    if len(patches) > MAX_LISTED_PATCHES:
        return lines + [f"  {len(patches)} patches: their centres are in the layout file (x_mm, y_mm)"]
    for patch in patches:
        role = "anchor" if patch.role is PatchRole.ANCHOR else patch.role.value
        lines.append(f"    row {patch.row + 1}, column {patch.col + 1}: x {patch.x:+.1f}, y {patch.y:+.1f}  ({role})")
    return lines


def _sketch(layout: MarkerLayout, cx: float, cy: float) -> tuple[Element, ...]:
    """A small drawing of the marker (anchor filled, bits grey, "TOP" arrow), labelled not to scale."""
    scale = SKETCH_MM / max(layout.extent, 1e-9)
    out: list[Element] = []
    for patch in layout.patches():
        anchor = patch.role is PatchRole.ANCHOR
        fill = "#F2A65A" if anchor else "#808080"
        out.append(Circle(cx + patch.x * scale, cy + patch.y * scale, patch.radius * scale, Op.INK, fill=fill, width=0.2))
    top = cy + SKETCH_MM / 2 + 3.0
    out += [
        Line(cx, top, cx, top + 5.0, Op.INK, 0.4),
        Polygon(((cx - 1.5, top + 5.0), (cx + 1.5, top + 5.0), (cx, top + 7.5)), Op.INK, 0.2, filled=True),
        Text(cx + 2.5, top + 2.0, "TOP", 2.6),
        Text(cx, cy - SKETCH_MM / 2 - 5.0, "front view, not to scale", 2.4, align="centre"),
    ]
    return tuple(out)
