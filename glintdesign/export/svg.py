"""SVG writer for laser cutters, vinyl cutters and printing: one file per page.

Written directly (no library), per ``docs/fabrication.md``: ``width``/``height`` in real units
matching the ``viewBox``, y down, plain ``<circle>``/``<line>``/``<path>`` elements with
coordinates written out, no ``transform``, no ``<text>`` (text becomes filled glyph outlines),
one ``<g>`` per operation: ``cut`` pure red ``#FF0000`` hairline (0.01 mm), ``guide`` blue,
``ink`` black, so LightBurn and similar map each to a layer.

Profiles: ``standard`` is 1 user unit = 1 mm with every operation; ``cricut`` writes the size in
inches with 72 user units per inch (what Cricut Design Space assumes) and only the cut paths,
since Design Space would cut every other shape too; a page with nothing to cut (a placement jig,
for printing) keeps all its artwork.
"""

from __future__ import annotations

from glintdesign.export.glyphs import outlines
from glintdesign.export.pages import Circle, Document, Element, Line, Op, Page, Polygon, Text
from glintdesign.export.writers import RenderOptions

SUFFIX = ".svg"
CUT_STROKE_MM = 0.01
_COLOUR = {Op.CUT: "#FF0000", Op.GUIDE: "#0000FF", Op.INK: "#000000"}
_ORDER = (Op.INK, Op.GUIDE, Op.CUT)
_PROFILE_OPS = {"standard": _ORDER, "cricut": (Op.CUT,)}


def render(document: Document, options: RenderOptions) -> tuple[bytes, ...]:
    """One SVG file per page of ``document``."""
    return tuple(page_svg(page, document.title, options.svg_profile).encode("utf-8") for page in document.pages)


def page_svg(page: Page, title: str, profile: str = "standard") -> str:
    """The SVG text of one page."""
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
    has_cuts = any(e.op is Op.CUT for e in page.elements)
    for op in _PROFILE_OPS[profile] if has_cuts else _ORDER:
        elements = [e for e in page.elements if e.op is op]
        if not elements:
            continue
        width = CUT_STROKE_MM if op is Op.CUT else 0.2
        lines.append(f'<g id="{op.value}" fill="none" stroke="{_COLOUR[op]}" stroke-width="{_num(width * scale)}">')
        lines.extend(writer.element(e) for e in elements)
        lines.append("</g>")
    lines.append("</svg>")
    return "\n".join(lines) + "\n"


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
        d = "".join(self.contour(contour) for contour in outlines(text))
        return f'<path d="{d}" fill="{_COLOUR[text.op]}" stroke="none"/>'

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


def _num(value: float) -> str:
    """A coordinate with 4 decimals (0.1 µm in mm), trailing zeros dropped."""
    text = f"{value:.4f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
