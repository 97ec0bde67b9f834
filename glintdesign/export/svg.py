"""SVG writer for laser cutters, vinyl cutters and printing: one file per page.

Written directly (no library), per ``docs/fabrication.md``: ``width``/``height`` in real units
matching the ``viewBox``, y down, plain ``<circle>``/``<line>``/``<path>`` elements with
coordinates written out, no ``transform``, no ``<text>`` (text becomes filled glyph outlines),
one ``<g>`` per operation: ``cut`` pure red ``#FF0000`` hairline (0.01 mm), ``draw`` green (the
cutter's pen or engrave layer: labels, registration crosses of a tiled cut), ``guide`` blue,
``ink`` black, so LightBurn and similar map each to a layer. Each marker of a sheet is a group of
its own.

Profiles: ``standard`` is 1 user unit = 1 mm with every operation; ``cricut`` writes the size in
inches with 72 user units per inch (what Cricut Design Space assumes) and only the cut paths and
the draw layer (set it to "Draw" in Design Space), since Design Space would cut every other shape
too; a page with nothing to cut (a placement jig, for printing) keeps all its artwork.
"""

from __future__ import annotations

from functools import lru_cache

from glintdesign.export.glyphs import outlines
from glintdesign.export.pages import Circle, Document, Element, Line, Op, Page, Polygon, Text
from glintdesign.export.writers import RenderOptions

SUFFIX = ".svg"
CUT_STROKE_MM = 0.01
#: Stroke colours per operation: LightBurn (and similar) map each colour to its own layer.
COLOURS = {Op.CUT: "#FF0000", Op.DRAW: "#00E000", Op.GUIDE: "#0000FF", Op.INK: "#000000"}
_COLOUR = COLOURS
_ORDER = (Op.INK, Op.GUIDE, Op.DRAW, Op.CUT)
#: What a cutter profile keeps of a page that has cut paths (a page without any is printed whole).
_PROFILE_OPS = {"standard": _ORDER, "cricut": (Op.DRAW, Op.CUT)}
_PRINTED = (Op.INK, Op.GUIDE)


def render(document: Document, options: RenderOptions) -> tuple[bytes, ...]:
    """One SVG file per page of ``document``."""
    return tuple(
        page_svg(page, document.title, options.svg_profile, print_then_cut=options.print_then_cut == "cricut").encode("utf-8")
        for page in document.pages
    )


def page_svg(page: Page, title: str, profile: str = "standard", *, print_then_cut: bool = False) -> str:
    """The SVG text of one page.

    Elements outside any marker group are grouped by operation (``ink``, ``guide``, ``draw``,
    ``cut``), a named ``layer`` in a sub-group of its operation (``guide-anchor``); each marker of
    a sheet is one ``<g id="marker-…">`` with a ``<title>`` (its label), ``data-`` attributes
    and a sub-group per operation. With ``print_then_cut`` (Cricut), a cricut page keeps its
    printed artwork and its labels in a ``print`` group (``marker-…-print-…`` in a marker's
    group) for Design Space's Print Then Cut, beside the cut paths.
    """
    scale = 72.0 / 25.4 if profile == "cricut" else 1.0
    writer = _Writer(page.height, scale)
    if profile == "cricut":
        size = f'width="{_num(page.width / 25.4)}in" height="{_num(page.height / 25.4)}in"'
    else:
        size = f'width="{_num(page.width)}mm" height="{_num(page.height)}mm"'
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" {size} '
        f'viewBox="0 0 {_num(page.width * scale)} {_num(page.height * scale)}">',
        f"<title>{_escape(title)}</title>",
    ]
    if page.label:
        lines.append(f"<desc>{_escape(page.label)}</desc>")
    has_cuts = any(e.op is Op.CUT for e in page.elements)
    kept = _PROFILE_OPS[profile] if has_cuts else _ORDER
    printed: tuple[Op, ...] = ()
    if profile == "cricut" and has_cuts and print_then_cut:
        # Print then cut: the labels are printed rather than pen-drawn, with the rest of the artwork.
        kept, printed = (Op.CUT,), (*_PRINTED, Op.DRAW)
    ungrouped = [e for e in page.elements if e.group is None]
    if any(e.op in printed for e in ungrouped):
        lines.append('<g id="print">')
        lines.extend(_op_group(writer, "print-" + op.value, op, [e for e in ungrouped if e.op is op]) for op in printed)
        lines.append("</g>")
    for op in kept:
        lines.append(_op_group(writer, op.value, op, [e for e in ungrouped if e.op is op]))
    for group in page.groups:
        members = [e for e in page.elements if e.group == group.key]
        attributes = "".join(f' data-{name}="{_escape(value)}"' for name, value in group.attributes)
        lines.append(f'<g id="marker-{_escape(group.key)}"{attributes}>')
        lines.append(f"<title>{_escape(group.label)}</title>")
        for op in (*printed, *kept):
            ident = f"marker-{group.key}-{'print-' if op in printed else ''}{op.value}"
            lines.append(_op_group(writer, ident, op, [e for e in members if e.op is op]))
        lines.append("</g>")
    lines.append("</svg>")
    return "\n".join(line for line in lines if line) + "\n"


def _op_group(writer: _Writer, ident: str, op: Op, elements: list[Element]) -> str:
    """A ``<g>`` of one operation's elements, each named layer in a sub-group; "" when empty."""
    if not elements:
        return ""
    width = CUT_STROKE_MM if op is Op.CUT else 0.2
    out = [f'<g id="{_escape(ident)}" fill="none" stroke="{_COLOUR[op]}" stroke-width="{_num(width * writer.scale)}">']
    out.extend(writer.element(e) for e in elements if e.layer is None)
    for layer in dict.fromkeys(e.layer for e in elements if e.layer is not None):
        out.append(f'<g id="{_escape(ident)}-{_escape(layer.lower())}">')
        out.extend(writer.element(e) for e in elements if e.layer == layer)
        out.append("</g>")
    out.append("</g>")
    return "\n".join(out)


class _Writer:
    """Maps page mm (y up) to SVG user units (y down) and writes elements."""

    def __init__(self, height: float, scale: float):
        self.height, self.scale = height, scale

    def x(self, value: float) -> str:
        return _num(value * self.scale)

    def y(self, value: float) -> str:
        return _num((self.height - value) * self.scale)

    def length(self, value: float) -> str:
        return _num(value * self.scale)

    def element(self, element: Element) -> str:
        if isinstance(element, Circle):
            return self.circle(element)
        if isinstance(element, Line):
            dash = f' stroke-dasharray="{self.length(1.5)} {self.length(1.0)}"' if element.dashed else ""
            return (
                f'<line x1="{self.x(element.x0)}" y1="{self.y(element.y0)}" x2="{self.x(element.x1)}" '
                f'y2="{self.y(element.y1)}"{self._width(element)}{dash}/>'
            )
        if isinstance(element, Polygon):
            fill = f' fill="{_COLOUR[element.op]}"' if element.filled else ""
            return f'<path d="{self.path(element.points)}"{fill}{self._width(element)}/>'
        return self.text(element)

    def circle(self, circle: Circle) -> str:
        attrs = f'cx="{self.x(circle.x)}" cy="{self.y(circle.y)}" r="{self.length(circle.r)}"'
        if circle.fill:
            attrs += f' fill="{circle.fill}"'
        if not circle.stroke:
            attrs += ' stroke="none"'
        elif circle.op is not Op.CUT:
            attrs += self._width(circle)
        return f"<circle {attrs}/>"

    def text(self, text: Text) -> str:
        return f'<path d="{_text_path(text, self.height, self.scale)}" fill="{_COLOUR[text.op]}" stroke="none"/>'

    def path(self, points) -> str:
        head, *rest = points
        return f"M{self.x(head[0])} {self.y(head[1])}" + "".join(f"L{self.x(x)} {self.y(y)}" for x, y in rest) + "Z"

    def contour(self, segments) -> str:
        parts = []
        for command, *points in segments:
            parts.append(command + " ".join(f"{self.x(x)} {self.y(y)}" for x, y in points))
        return "".join(parts) + "Z"

    def _width(self, element: Element) -> str:
        return "" if element.op is Op.CUT else f' stroke-width="{self.length(element.width)}"'


@lru_cache(maxsize=8192)
def _text_path(text: Text, height: float, scale: float) -> str:
    """The SVG path data of a text's glyph outlines on a page of ``height`` mm (cached: every page
    of a document repeats its frame's texts)."""
    writer = _Writer(height, scale)
    return "".join(writer.contour(contour) for contour in outlines(text))


def _num(value: float) -> str:
    """A coordinate with 4 decimals (0.1 µm in mm), trailing zeros dropped."""
    text = f"{value:.4f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
