"""Splitting a drawing larger than a page into overlapping tiles with registration marks.

A drawing that fits the content area is centred on one page. A larger one is cut into a grid of
windows the size of the content area that overlap by ``overlap`` mm; because the overlap is at
least the largest circle's diameter, every circle fits wholly in some window. Cut circles are
put on exactly one tile (the first that holds them whole) so nothing is cut twice; printed
circles appear on every tile that holds them whole; lines are clipped to each window. Every text
is drawn once and whole: on the first tile that holds it whole, or, when no window does (a wide
line under a tiled marker), on the tile that needs the shortest slide to hold it, slid inside.
Registration crosses sit in the middle of every overlap strip, at the same drawing position on
both neighbouring tiles (slid along the strip, when needed, to keep clear of the drawing), and
dashed lines mark where the neighbour's window begins: lay the tiles over each other until the
crosses coincide, then tape. The crosses are ``mark_op``: printed guides on paper, the cutter's
draw layer on a cut (Cricut "Draw", Silhouette "Sketch"), so every profile keeps them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from glintdesign.export.pages import Circle, Element, Line, Op, Rect, Text, bounds, clip_line, element_bounds, translate
from glintmarkers.errors import UsageError

CROSS_MM = 5.0
#: Clear space kept between a registration cross and the drawing, and the step it slides by.
CROSS_CLEARANCE_MM = 1.5
_SLIDE_STEP_MM = 0.5


@dataclass(frozen=True)
class Tile:
    """One page's share of a drawing: its elements in page mm and its place in the tile grid."""

    elements: tuple[Element, ...]
    row: int
    col: int
    rows: int
    cols: int

    @property
    def label(self) -> str:
        """``"tile row 1/2, column 2/2"`` (from the top-left), or ``""`` for an untiled drawing."""
        if self.rows == self.cols == 1:
            return ""
        return f"tile row {self.row + 1}/{self.rows}, column {self.col + 1}/{self.cols}"


def tile_drawing(drawing: tuple[Element, ...], area: Rect, overlap: float, *, mark_op: Op = Op.GUIDE) -> tuple[Tile, ...]:
    """Lay ``drawing`` (in any mm frame) onto pages whose content area is ``area``.

    Tiles come row-major from the top-left of the drawing, as a person reads them; registration
    crosses (on tiled drawings) are drawn as ``mark_op``.

    Raises
    ------
    UsageError
        When the content area is no larger than the overlap, so tiling cannot advance.
    """
    box = bounds(drawing)
    xs = _windows(box.x0, box.x1, area.width, overlap)
    ys = _windows(box.y0, box.y1, area.height, overlap)[::-1]
    windows = [(r, c, Rect(x, y, x + area.width, y + area.height)) for r, y in enumerate(ys) for c, x in enumerate(xs)]
    marks = _registration_marks(xs, ys, area, overlap, drawing, mark_op) if len(windows) > 1 else ()
    elements = (*drawing, *marks)
    texts = {
        index: _text_placement(element, [window for *_, window in windows])
        for index, element in enumerate(elements)
        if isinstance(element, Text)
    }
    placed_cuts: set[int] = set()
    tiles = []
    for number, (row, col, window) in enumerate(windows):
        dx, dy = area.x0 - window.x0, area.y0 - window.y0
        kept = []
        for index, element in enumerate(elements):
            if index in texts:
                home, text = texts[index]
                piece = text if home == number else None
            else:
                piece = _piece(element, window, index, placed_cuts, is_mark=index >= len(drawing))
            if piece is not None:
                kept.append(translate(piece, dx, dy))
        tiles.append(Tile(tuple(kept), row, col, len(ys), len(xs)))
    return tuple(tiles)


def _text_placement(text: Text, windows: list[Rect]) -> tuple[int, Text]:
    """The one window a text goes on, and the text there: the first window holding it whole, else
    the window it needs the shortest slide to fit in, slid inside it (never cut at a tile edge)."""
    box = element_bounds(text)
    for number, window in enumerate(windows):
        if window.contains(box):
            return number, text
    slides = [(_slide(box.x0, box.x1, window.x0, window.x1), _slide(box.y0, box.y1, window.y0, window.y1)) for window in windows]
    number = min(range(len(windows)), key=lambda k: math.hypot(*slides[k]))
    return number, translate(text, *slides[number])


def _slide(lo: float, hi: float, window_lo: float, window_hi: float) -> float:
    """The shortest shift that brings [lo, hi] inside [window_lo, window_hi] (left-aligned when too long)."""
    if lo < window_lo or hi - lo > window_hi - window_lo:
        return window_lo - lo
    return min(0.0, window_hi - hi)


def _windows(lo: float, hi: float, size: float, overlap: float) -> list[float]:
    """Window starts along one axis, stepping by size − overlap, the whole run centred on the drawing."""
    length = hi - lo
    if length <= size + 1e-9:
        return [lo - (size - length) / 2.0]
    step = size - overlap
    if step <= 0:
        raise UsageError(f"the page's content area ({size:g} mm) is too small to tile with a {overlap:g} mm overlap")
    count = math.ceil((length - overlap) / step - 1e-9)
    start = lo - (count * step + overlap - length) / 2.0
    return [start + k * step for k in range(count)]


def _piece(element: Element, window: Rect, index: int, placed_cuts: set[int], *, is_mark: bool) -> Element | None:
    if isinstance(element, Line):
        return clip_line(element, window)
    box = element_bounds(element)
    if isinstance(element, Circle) and element.op is Op.CUT:
        if index in placed_cuts or not window.contains(box):
            return None
        placed_cuts.add(index)
        return element
    if window.contains(box):
        return element
    centre_x, centre_y = (box.x0 + box.x1) / 2, (box.y0 + box.y1) / 2
    inside_centre = window.x0 <= centre_x < window.x1 and window.y0 <= centre_y < window.y1
    return element if inside_centre and not is_mark and not isinstance(element, Circle) else None


def _registration_marks(
    xs: list[float], ys: list[float], area: Rect, overlap: float, drawing: tuple[Element, ...], op: Op
) -> tuple[Element, ...]:
    """Crosses in the middle of every overlap strip and dashed lines at the strip edges."""
    out: list[Element] = []
    obstacles = [element_bounds(e) for e in drawing]
    low_y, high_y = min(ys), max(ys) + area.height
    low_x, high_x = min(xs), max(xs) + area.width
    for x in xs[1:]:
        out += [Line(x, low_y, x, high_y, Op.GUIDE, 0.15, dashed=True)]
        out += [Line(x + overlap, low_y, x + overlap, high_y, Op.GUIDE, 0.15, dashed=True)]
        for y in ys:
            spot = _clear_spot(x + overlap / 2, (y, y + area.height), obstacles, along_y=True)
            out += _cross(*spot, op)
    for y in sorted(ys)[1:]:
        out += [Line(low_x, y, high_x, y, Op.GUIDE, 0.15, dashed=True)]
        out += [Line(low_x, y + overlap, high_x, y + overlap, Op.GUIDE, 0.15, dashed=True)]
        for x in xs:
            spot = _clear_spot(y + overlap / 2, (x, x + area.width), obstacles, along_y=False)
            out += _cross(*spot, op)
    return tuple(out)


def _clear_spot(fixed: float, window: tuple[float, float], obstacles: list[Rect], *, along_y: bool) -> tuple[float, float]:
    """The point nearest the middle of ``window`` (on the strip's centre line at ``fixed``) where a
    cross keeps clear of every obstacle; the middle itself when the strip has no clear point."""
    reach = CROSS_MM / 2 + CROSS_CLEARANCE_MM
    low, high = window[0] + reach, window[1] - reach
    middle = (window[0] + window[1]) / 2
    steps = int((high - low) / 2 / _SLIDE_STEP_MM)
    for k in range(2 * steps + 1):
        offset = (k + 1) // 2 * _SLIDE_STEP_MM * (1 if k % 2 else -1)
        point = (fixed, middle + offset) if along_y else (middle + offset, fixed)
        box = Rect(point[0] - reach, point[1] - reach, point[0] + reach, point[1] + reach)
        if not any(_overlaps(box, other) for other in obstacles):
            return point
    return (fixed, middle) if along_y else (middle, fixed)


def _overlaps(a: Rect, b: Rect) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def _cross(x: float, y: float, op: Op = Op.GUIDE) -> tuple[Element, ...]:
    half = CROSS_MM / 2
    return (
        Line(x - half, y, x + half, y, op, 0.15),
        Line(x, y - half, x, y + half, op, 0.15),
        Circle(x, y, half * 0.6, op, 0.15),
    )
