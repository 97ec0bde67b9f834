"""A kerf test page: nested circles and squares with their nominal sizes, to measure a cutter.

Cut it from the sheeting you will use, with the settings you will use, then measure the pieces
with calipers: a disc or square that comes out smaller than its printed nominal size by *k*
means the cut is *k* wide (a laser's beam, a blade's drag); pass it as the kerf and every cut
path is moved out by *k*/2, so the next cut comes out at size. Cut with that kerf, the page
itself checks the compensation: the pieces then measure their nominal sizes. The nominal sizes
are in the draw layer, so a cutter can pen them beside the shapes.

Examples
--------
>>> from glintdesign.export.pages import page_format
>>> doc = kerf_test_page(page_format("a4"))
>>> sorted(round(2 * c.r, 3) for c in doc.pages[0].circles(Op.CUT))
[6.0, 10.0, 12.0, 16.0, 20.0, 24.0, 30.0]
"""

from __future__ import annotations

import os
from pathlib import Path

from glintdesign.export.frame import content_area, frame_elements
from glintdesign.export.output import render_document, write_files
from glintdesign.export.pages import Circle, Document, Element, Op, Page, PageFormat, Polygon, Text, page_format
from glintdesign.export.templates import check_kerf_value
from glintdesign.export.writers import RenderOptions, check_formats

#: Nested circle sets (diameters, mm): the paper's patch and anchor sizes and their neighbours.
KERF_CIRCLES_MM = ((6.0, 12.0, 20.0, 30.0), (10.0, 16.0, 24.0))
#: Nested squares (sides, mm).
KERF_SQUARES_MM = (10.0, 20.0, 30.0)
_SET_GAP_MM = 12.0
_LABEL_MM = 2.0


def kerf_test_page(page: PageFormat, kerf: float = 0.0) -> Document:
    """The kerf test page on ``page``; cut paths moved out by ``kerf`` / 2 (0: nominal).

    Raises
    ------
    ParameterError
        For a negative kerf or one that would close the smallest disc.
    """
    check_kerf_value(kerf, min(min(d) for d in KERF_CIRCLES_MM) / 2.0)
    area = content_area(page)
    sizes = [max(d) for d in KERF_CIRCLES_MM] + [max(KERF_SQUARES_MM)]
    total = sum(sizes) + _SET_GAP_MM * (len(sizes) - 1)
    x = (area.x0 + area.x1 - total) / 2
    y = area.y1 - max(sizes) / 2 - 2.0
    drawing: list[Element] = []
    for diameters, size in zip(KERF_CIRCLES_MM, sizes):
        drawing += _nested_circles(x + size / 2, y, diameters, kerf)
        x += size + _SET_GAP_MM
    drawing += _nested_squares(x + sizes[-1] / 2, y, KERF_SQUARES_MM, kerf)
    compensated = f"cut paths {kerf / 2:g} mm outside for a {kerf:g} mm kerf" if kerf else "no kerf compensation"
    notes = (
        f"Nominal sizes in mm ({compensated}). Cut, then measure each disc and square with calipers:",
        "a piece k mm under its size means a k mm kerf; cut again with that kerf: they then measure nominal.",
    )
    for i, note in enumerate(notes):
        drawing.append(Text((area.x0 + area.x1) / 2, y - max(sizes) / 2 - 6.0 - 4.0 * i, note, 2.8, align="centre"))
    title = "GlintMarkers kerf test"
    subtitle = "Nested circles and squares at their nominal sizes; true scale."
    elements = frame_elements(page, title, subtitle, "kerf test") + tuple(drawing)
    document_page = Page(page.width, page.height, elements, label="kerf test")
    subject = f"kerf test page ({compensated})"
    return Document(title=title, subject=subject, pages=(document_page,), keywords=("GlintMarkers", "kerf test"))


def _nested_circles(cx: float, cy: float, diameters: tuple[float, ...], kerf: float) -> list[Element]:
    out: list[Element] = []
    ordered = sorted(diameters)
    for inner, diameter in zip([0.0, *ordered], ordered):
        out.append(Circle(cx, cy, diameter / 2 + kerf / 2, Op.CUT))
        label_y = cy + (inner + diameter) / 4 - _LABEL_MM * 0.38
        out.append(Text(cx, label_y, f"{diameter:g}", _LABEL_MM, Op.DRAW, align="centre"))
    return out


def _nested_squares(cx: float, cy: float, sides: tuple[float, ...], kerf: float) -> list[Element]:
    out: list[Element] = []
    ordered = sorted(sides)
    for inner, side in zip([0.0, *ordered], ordered):
        h = side / 2 + kerf / 2
        out.append(Polygon(((cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)), Op.CUT))
        label_y = cy + (inner + side) / 4 - _LABEL_MM * 0.38
        out.append(Text(cx, label_y, f"{side:g}", _LABEL_MM, Op.DRAW, align="centre"))
    return out


def write_kerf_test(
    path: str | os.PathLike[str],
    *,
    page: str | PageFormat = "a4",
    kerf: float = 0.0,
    render: RenderOptions = RenderOptions(),
    overwrite: bool = False,
) -> tuple[Path, ...]:
    """Write the kerf test page to ``path`` (its suffix gives the format); returns the paths written."""
    target = Path(path)
    fmt = check_formats([target.suffix or ".pdf"])[0]
    page_spec = page if isinstance(page, PageFormat) else page_format(page)
    return write_files(render_document(kerf_test_page(page_spec, kerf), target.with_suffix(""), fmt, render), overwrite=overwrite)
