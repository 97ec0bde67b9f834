"""What every fabrication page carries around its content: header, scale checks, footer.

Each page has a title band at the top and, at the bottom, a 100 mm ruler with millimetre ticks,
a 1-inch square and the words "print at 100 % / actual size": a 1 cm check only catches a 10 %
scaling error, a 100 mm line catches 0.5 %. The content (a marker drawing or a packed sheet)
goes in :func:`content_area`, the rectangle between the bands. An unframed page (a cutter mat,
:mod:`glintdesign.export.profiles`) has neither band: its content area is the page inside its
margin, and it carries no header or ruler (check the scale on the PDF).
"""

from __future__ import annotations

from glintdesign.errors import ParameterError
from glintdesign.export.glyphs import printable
from glintdesign.export.pages import Element, Line, Op, PageFormat, Polygon, Rect, Text

HEADER_MM = 14.0
FOOTER_MM = 30.0
RULER_MM = 100.0
INCH_MM = 25.4
#: Tick heights of the ruler: every mm, every 5 mm, every 10 mm, and the two ends.
TICK_MM = {1: 1.5, 5: 2.5, 10: 3.5}
END_TICK_MM = 6.0
_RULER_GAP = 8.0
_MIN_CONTENT_MM = 20.0
PRINT_NOTE = "Print at 100 % / actual size (not 'fit to page'): the ruler must measure 100 mm, the square 1 inch."


def content_area(page: PageFormat) -> Rect:
    """The part of ``page`` left for content between the margins, header and footer.

    Raises
    ------
    ParameterError
        When the page cannot hold its margins, the header, the footer with the 100 mm ruler and
        the 1-inch square, and at least 20 mm of content (an unframed page: its margins and
        20 mm of content).
    """
    size = "" if page.label.endswith(" mm") else f" ({page.width:g}×{page.height:g} mm)"
    if not page.framed:
        need = 2 * page.margin + _MIN_CONTENT_MM
        if page.width < need or page.height < need:
            raise ParameterError(
                "page",
                f"page {page.label}{size} is too small for {page.margin:g} mm margins: it needs at least {need:g}×{need:g} mm",
            )
        return Rect(page.margin, page.margin, page.width - page.margin, page.height - page.margin)
    need_width = 2 * page.margin + max(RULER_MM + _RULER_GAP + INCH_MM, _MIN_CONTENT_MM)
    need_height = 2 * page.margin + HEADER_MM + FOOTER_MM + _MIN_CONTENT_MM
    if page.width < need_width or page.height < need_height:
        raise ParameterError(
            "page",
            f"page {page.label}{size} is too small for {page.margin:g} mm margins, "
            f"the 100 mm scale ruler and the content: it needs at least {need_width:g}×{need_height:g} mm",
        )
    top = page.height - max(page.margin + HEADER_MM, _corner(page))
    return Rect(page.margin, page.margin + FOOTER_MM, page.width - page.margin, top)


def _corner(page: PageFormat) -> float:
    """How far from the page's edges the corners of a page with print-then-cut marks are kept clear (0: none)."""
    from glintdesign.export.profiles import mark_keepout

    return mark_keepout(page)


def frame_elements(page: PageFormat, title: str, subtitle: str, page_label: str) -> tuple[Element, ...]:
    """The header (title, subtitle, page label), the footer (note, ruler, inch square) and any
    print-then-cut marks; an unframed page carries only the marks."""
    from glintdesign.export.profiles import registration_marks

    marks = registration_marks(page)
    if not page.framed:
        return marks
    top = page.height - page.margin
    left, right = page.margin, page.width - page.margin
    corner = _corner(page)  # print-then-cut marks in the top-right and bottom-left corners
    header_right = page.width - max(page.margin, corner)
    header = (
        Text(left, top - 4.5, printable(title), 4.2),
        Text(left, top - 10.0, printable(subtitle), 2.8),
        Text(header_right, top - 4.5, printable(page_label), 3.0, align="right"),
        Line(left, top - HEADER_MM + 1.5, header_right, top - HEADER_MM + 1.5, Op.GUIDE, width=0.15),
    )
    base = page.margin + 8.0
    footer_left = max(left, corner + 2.0 if corner else left)
    footer = (
        Text(footer_left, page.margin + FOOTER_MM - 4.0, PRINT_NOTE, 2.6),
        *ruler(footer_left, base),
        *inch_square(right - INCH_MM, page.margin + 1.0),
    )
    return header + footer + marks


def ruler(x0: float, y0: float) -> tuple[Element, ...]:
    """A 100 mm ruler whose base line starts at (``x0``, ``y0``): ticks up, centimetre numbers below."""
    out: list[Element] = [Line(x0, y0, x0 + RULER_MM, y0, Op.INK, width=0.15)]
    for mm_ in range(int(RULER_MM) + 1):
        if mm_ in (0, int(RULER_MM)):
            height = END_TICK_MM
        else:
            height = TICK_MM[10] if mm_ % 10 == 0 else TICK_MM[5] if mm_ % 5 == 0 else TICK_MM[1]
        out.append(Line(x0 + mm_, y0, x0 + mm_, y0 + height, Op.INK, width=0.12))
        if mm_ % 10 == 0:
            out.append(Text(x0 + mm_, y0 - 3.2, str(mm_ // 10), 2.4, align="centre"))
    out.append(Text(x0 + RULER_MM + 1.5, y0 + 1.0, "cm", 2.4))
    return tuple(out)


def inch_square(x0: float, y0: float) -> tuple[Element, ...]:
    """A 1-inch square with its lower-left corner at (``x0``, ``y0``), labelled inside."""
    square = ((x0, y0), (x0 + INCH_MM, y0), (x0 + INCH_MM, y0 + INCH_MM), (x0, y0 + INCH_MM))
    return (
        Polygon(square, Op.INK, width=0.15),
        Text(x0 + INCH_MM / 2, y0 + INCH_MM / 2 - 1.0, "1 inch", 2.6, align="centre"),
    )
