"""PDF writer (reportlab): every page of a document in one file, byte-identical run to run.

Conventions (``docs/fabrication.md``): ``invariant=1`` (no timestamps or random IDs, so the same
input gives the same bytes), ``PrintScaling`` set to ``None`` so viewers default to "actual
size", title and subject metadata, text in the embedded Vera font. Cut paths are red 0.1 mm
lines (hairlines of width 0 vanish on some printers), the draw layer dark green, guides dark grey,
ink black. A printer
scale correction (measured X and Y errors of a printer) scales the whole page artwork.
"""

from __future__ import annotations

import io

from glintdesign.export.glyphs import font_path
from glintdesign.export.pages import Circle, Document, Element, Line, Op, Polygon, Text
from glintdesign.export.writers import RenderOptions

SUFFIX = ".pdf"
FONT = "GlintVera"
_STROKE = {Op.CUT: (1.0, 0.0, 0.0), Op.DRAW: (0.0, 0.45, 0.0), Op.GUIDE: (0.25, 0.25, 0.25), Op.INK: (0.0, 0.0, 0.0)}
CUT_WIDTH_MM = 0.1


def render(document: Document, options: RenderOptions) -> tuple[bytes, ...]:
    """The whole document as one PDF file."""
    from reportlab.lib.units import mm
    from reportlab.pdfbase import pdfmetrics
    from reportlab.pdfbase.ttfonts import TTFont
    from reportlab.pdfgen.canvas import Canvas

    if FONT not in pdfmetrics.getRegisteredFontNames():
        pdfmetrics.registerFont(TTFont(FONT, str(font_path())))
    buffer = io.BytesIO()
    first = document.pages[0]
    canvas = Canvas(buffer, pagesize=(first.width * mm, first.height * mm), invariant=1, pageCompression=1)
    canvas.setTitle(document.title)
    canvas.setSubject(document.subject)
    canvas.setAuthor("GlintMarkers")
    canvas.setCreator("glint-design")
    canvas.setKeywords(", ".join(document.keywords))
    canvas.setViewerPreference("PrintScaling", "None")
    sx, sy = options.printer_scale
    for page in document.pages:
        canvas.setPageSize((page.width * mm, page.height * mm))
        canvas.saveState()
        canvas.scale(sx * mm, sy * mm)
        for element in page.elements:
            _draw(canvas, element)
        canvas.restoreState()
        canvas.showPage()
    canvas.save()
    return (buffer.getvalue(),)


def _draw(canvas, element: Element) -> None:
    canvas.setStrokeColorRGB(*_STROKE[element.op])
    if not isinstance(element, Text):
        canvas.setLineWidth(CUT_WIDTH_MM if element.op is Op.CUT else element.width)
    if isinstance(element, Circle):
        if element.fill:
            canvas.setFillColor(element.fill)
        canvas.circle(element.x, element.y, element.r, stroke=int(element.stroke), fill=int(element.fill is not None))
    elif isinstance(element, Line):
        canvas.setDash([1.5, 1.0] if element.dashed else [])
        canvas.line(element.x0, element.y0, element.x1, element.y1)
        canvas.setDash([])
    elif isinstance(element, Polygon):
        path = canvas.beginPath()
        path.moveTo(*element.points[0])
        for point in element.points[1:]:
            path.lineTo(*point)
        path.close()
        canvas.setFillColorRGB(*_STROKE[element.op])
        canvas.drawPath(path, stroke=int(element.width > 0), fill=int(element.filled))
    elif isinstance(element, Text):
        canvas.setFillColorRGB(*_STROKE[element.op])
        canvas.setFont(FONT, element.size)
        draw = {"left": canvas.drawString, "centre": canvas.drawCentredString, "right": canvas.drawRightString}[element.align]
        draw(element.x, element.y, element.text)
