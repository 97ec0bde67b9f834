"""Text metrics and glyph outlines from the Vera font that reportlab ships.

Every writer sets text in the same font, so a label measured here (to keep it clear of the cut
paths) is the label drawn: the PDF writer embeds Vera, the SVG writer draws the outlines below as
filled paths (cutting software mishandles ``<text>``), the DXF writer uses TEXT entities of the
same height. Nothing depends on system fonts.

Examples
--------
>>> round(text_width("ID 3", 4.0), 3)
8.076
"""

from __future__ import annotations

from functools import cache, lru_cache
from pathlib import Path

import numpy as np
from fontTools.pens.basePen import BasePen
from fontTools.ttLib import TTFont

from glintdesign.export.pages import Rect, Text

#: Vera's ascender and descender as fractions of the em, for label boxes.
ASCENT, DESCENT = 0.76, 0.24


def font_path() -> Path:
    """The bundled Vera.ttf (reportlab's fonts folder)."""
    import reportlab

    return Path(reportlab.__file__).resolve().parent / "fonts" / "Vera.ttf"


@cache
def _font() -> TTFont:
    return TTFont(str(font_path()), lazy=True)


@cache
def _cmap() -> dict[int, str]:
    return _font().getBestCmap()


def printable(text: str) -> str:
    """``text`` with every character the font lacks replaced by ``?``."""
    cmap = _cmap()
    return "".join(ch if ord(ch) in cmap else "?" for ch in text)


def text_width(text: str, size: float) -> float:
    """The advance width of ``text`` at font size ``size`` (mm)."""
    font, cmap = _font(), _cmap()
    metrics = font["hmtx"].metrics
    units = sum(metrics[cmap.get(ord(ch), ".notdef")][0] for ch in text)
    return units * size / font["head"].unitsPerEm


def text_box(text: Text) -> Rect:
    """The box a :class:`~glintdesign.export.pages.Text` occupies (advance width × ascent–descent)."""
    width = text_width(text.text, text.size)
    x0 = text_left(text)
    return Rect(x0, text.y - DESCENT * text.size, x0 + width, text.y + ASCENT * text.size)


def text_left(text: Text) -> float:
    """The x of the left end of the baseline after alignment."""
    width = text_width(text.text, text.size)
    return text.x - {"left": 0.0, "centre": width / 2.0, "right": width}[text.align]


#: One contour of a glyph outline: ("M", p), then ("L", p), ("Q", control, p) or ("C", c1, c2, p)
#: segments, points in page mm (y up); every contour is closed.
Contour = tuple[tuple, ...]


@lru_cache(maxsize=8192)
def outlines(text: Text) -> tuple[Contour, ...]:
    """The glyph contours of ``text`` in page mm (y up), with the font's own Bézier segments.

    Filled with the non-zero rule, they draw the text (TrueType outer contours and counters run
    in opposite directions). Cached: every page repeats its frame's texts (the ruler's numbers,
    the print note).
    """
    font, cmap = _font(), _cmap()
    glyphs = font.getGlyphSet()
    metrics = font["hmtx"].metrics
    scale = text.size / font["head"].unitsPerEm
    x = text_left(text)
    contours: list[Contour] = []
    for ch in text.text:
        name = cmap.get(ord(ch), ".notdef")
        pen = _OutlinePen(glyphs, origin=(x, text.y), scale=scale)
        glyphs[name].draw(pen)
        contours.extend(pen.contours)
        x += metrics[name][0] * scale
    return tuple(contours)


def flatten_contour(contour: Contour, steps: int) -> np.ndarray:
    """One glyph contour as a polygon (n, 2): each Bézier segment split in ``steps`` chords, the
    closing point and repeated points dropped."""
    points = [np.asarray(contour[0][1], float)]
    t = np.linspace(0.0, 1.0, steps + 1)[1:, None]
    for kind, *controls in contour[1:]:
        p0 = points[-1]
        c = [np.asarray(v, float) for v in controls]
        if kind == "L":
            points.append(c[0])
        elif kind == "Q":
            points.extend((1 - t) ** 2 * p0 + 2 * (1 - t) * t * c[0] + t**2 * c[1])
        else:  # "C"
            points.extend((1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * c[0] + 3 * (1 - t) * t**2 * c[1] + t**3 * c[2])
    polygon = np.array(points)
    if np.allclose(polygon[0], polygon[-1]):
        polygon = polygon[:-1]
    keep = np.any(np.abs(np.diff(polygon, axis=0, append=polygon[:1])) > 1e-9, axis=1)
    return polygon[keep]


class _OutlinePen(BasePen):
    """Records a glyph's contours as segments, transformed to page mm."""

    def __init__(self, glyph_set, origin: tuple[float, float], scale: float):
        super().__init__(glyph_set)
        self.origin, self.scale = origin, scale
        self.contours: list[Contour] = []
        self._segments: list[tuple] = []

    def _map(self, point) -> tuple[float, float]:
        return (self.origin[0] + point[0] * self.scale, self.origin[1] + point[1] * self.scale)

    def _moveTo(self, pt) -> None:
        self._segments = [("M", self._map(pt))]

    def _lineTo(self, pt) -> None:
        self._segments.append(("L", self._map(pt)))

    def _qCurveToOne(self, pt1, pt2) -> None:
        self._segments.append(("Q", self._map(pt1), self._map(pt2)))

    def _curveToOne(self, pt1, pt2, pt3) -> None:
        self._segments.append(("C", self._map(pt1), self._map(pt2), self._map(pt3)))

    def _closePath(self) -> None:
        if len(self._segments) > 1:
            self.contours.append(tuple(self._segments))
        self._segments = []

    _endPath = _closePath
