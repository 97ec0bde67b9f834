"""PNG previews of fabrication pages, drawn from the page model with OpenCV (no PDF renderer).

A preview is a true-scale raster (``dpi`` pixels per inch, 100 by default) of one page in the SVG's
colours: cut paths red, the draw layer green, guides blue, artwork black, fills as designed, text
as the glyph outlines every writer uses. It is a quick look before printing or cutting — which
markers landed on which sheet, how a marker is tiled — and, being true scale, it can be measured.

Examples
--------
>>> from glintdesign.export.pages import Circle, Op, Page
>>> image = page_image(Page(20.0, 10.0, (Circle(10.0, 5.0, 3.0, Op.CUT),)), dpi=254)
>>> image.shape, tuple(int(v) for v in image[50, 70])  # 10 px per mm; the ring's left edge at x = 7 mm
((100, 200, 3), (255, 0, 0))
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from glintdesign.export.glyphs import flatten_contour, outlines
from glintdesign.export.output import PlannedFile
from glintdesign.export.pages import Circle, Document, Element, Line, Op, Page, Polygon, Text
from glintdesign.export.writers import file_names

DEFAULT_DPI = 100.0
#: Colours (RGB) per operation, as the SVG writer's.
COLOURS_RGB = {Op.CUT: (255, 0, 0), Op.DRAW: (0, 224, 0), Op.GUIDE: (0, 0, 255), Op.INK: (0, 0, 0)}
_SHIFT = 4  # fixed-point bits of sub-pixel coordinates
_ONE = 1 << _SHIFT
_CURVE_STEPS = 4
_DASH_MM = (1.5, 1.0)


def page_image(page: Page, dpi: float = DEFAULT_DPI) -> np.ndarray:
    """An RGB raster (uint8) of ``page`` at ``dpi``, white background, y down."""
    px = dpi / 25.4
    image = np.full((round(page.height * px), round(page.width * px), 3), 255, np.uint8)
    painter = _Painter(image, px, page.height)
    for element in page.elements:
        painter.draw(element)
    return image


def page_png(page: Page, dpi: float = DEFAULT_DPI) -> bytes:
    """``page`` as PNG bytes (see :func:`page_image`)."""
    ok, data = cv2.imencode(".png", cv2.cvtColor(page_image(page, dpi), cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise RuntimeError("OpenCV could not encode the preview")
    return data.tobytes()


def preview_files(document: Document, stem: Path, dpi: float = DEFAULT_DPI) -> tuple[PlannedFile, ...]:
    """One PNG per page: ``<stem>-preview.png``, or ``-preview-1.png``… for several pages."""
    names = file_names(stem.with_name(stem.name + "-preview"), ".png", len(document.pages))
    return tuple(PlannedFile(name, page_png(page, dpi)) for name, page in zip(names, document.pages))


class _Painter:
    """Maps page mm (y up) to fixed-point pixels (y down) and paints elements."""

    def __init__(self, image: np.ndarray, px_per_mm: float, height_mm: float):
        self.image, self.px, self.height = image, px_per_mm, height_mm

    def point(self, x: float, y: float) -> tuple[int, int]:
        return (round(x * self.px * _ONE), round((self.height - y) * self.px * _ONE))

    def thickness(self, width_mm: float) -> int:
        return max(1, round(width_mm * self.px))

    def draw(self, element: Element) -> None:
        colour = COLOURS_RGB[element.op]
        if isinstance(element, Circle):
            centre, radius = self.point(element.x, element.y), round(element.r * self.px * _ONE)
            if element.fill:
                cv2.circle(self.image, centre, radius, _rgb(element.fill), -1, cv2.LINE_AA, _SHIFT)
            if element.stroke:
                cv2.circle(self.image, centre, radius, colour, self.thickness(element.width), cv2.LINE_AA, _SHIFT)
        elif isinstance(element, Line):
            for x0, y0, x1, y1 in _dashes(element) if element.dashed else [(element.x0, element.y0, element.x1, element.y1)]:
                cv2.line(
                    self.image, self.point(x0, y0), self.point(x1, y1), colour, self.thickness(element.width), cv2.LINE_AA, _SHIFT
                )
        elif isinstance(element, Polygon):
            points = np.array([self.point(x, y) for x, y in element.points], np.int32)
            if element.filled:
                cv2.fillPoly(self.image, [points], colour, cv2.LINE_AA, _SHIFT)
            if element.width > 0:
                cv2.polylines(self.image, [points], True, colour, self.thickness(element.width), cv2.LINE_AA, _SHIFT)
        elif isinstance(element, Text):
            contours = [flatten_contour(c, _CURVE_STEPS) for c in outlines(element)]
            polygons = [np.array([self.point(x, y) for x, y in c], np.int32) for c in contours if len(c) >= 3]
            if polygons:
                cv2.fillPoly(self.image, polygons, colour, cv2.LINE_AA, _SHIFT)


def _dashes(line: Line) -> list[tuple[float, float, float, float]]:
    """The dash segments of a dashed line (1.5 mm on, 1 mm off, as the PDF and SVG draw it)."""
    length = math.hypot(line.x1 - line.x0, line.y1 - line.y0)
    if length == 0:
        return []
    on, off = _DASH_MM
    ux, uy = (line.x1 - line.x0) / length, (line.y1 - line.y0) / length
    out, start = [], 0.0
    while start < length:
        end = min(start + on, length)
        out.append((line.x0 + ux * start, line.y0 + uy * start, line.x0 + ux * end, line.y0 + uy * end))
        start += on + off
    return out


def _rgb(colour: str) -> tuple[int, int, int]:
    value = colour.lstrip("#")
    return (int(value[0:2], 16), int(value[2:4], 16), int(value[4:6], 16))
