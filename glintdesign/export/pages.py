"""The format-neutral page model every fabrication writer renders.

A template or sheet is built once as a :class:`Document`: pages of plain geometric elements
(circles, lines, polygons, text) in millimetres, in the *page frame*: origin at the bottom-left
corner of the page, +x right, +y up (the PDF and DXF convention; the SVG writer flips y). Each
element carries an :class:`Op`, the operation a machine performs on it, so a writer can map
operations to colours, layers or groups. An element may also name a ``layer`` (a named part of
its operation that gets its own DXF layer and SVG sub-group: the placement jig's ``ANCHOR`` and
``EMPTY`` cells) and a ``group`` (the marker it belongs to on a sheet: one SVG group and one DXF
``GROUP`` per marker, described by :attr:`Page.groups`). Nothing here knows about PDF, SVG or
DXF: adding an output format is adding a writer module over this model.

Examples
--------
>>> page = Page(210.0, 297.0, (Circle(105.0, 148.5, 6.0, Op.CUT),))
>>> page.circles(Op.CUT)[0].r
6.0
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable
from dataclasses import dataclass, field, replace

from glintdesign.errors import ParameterError
from glintmarkers.errors import UsageError


class Op(enum.Enum):
    """What a machine does with an element.

    ``CUT``: a closed cut path (laser, vinyl cutter): red hairline, the ``CUT`` layer.
    ``DRAW``: what the cutter itself draws or engraves on the cut material: a marker's ID and name
    on a sheet, the registration crosses of a tiled cut. Its own SVG group and DXF layer, so it
    can be set to Cricut's "Draw", Silhouette's "Sketch" or a LightBurn engrave layer.
    ``GUIDE``: printed or scored guides (patch outlines, crosshairs, overlap marks).
    ``INK``: printed or engraved artwork and text (labels, arrows, the scale ruler).
    """

    CUT = "cut"
    DRAW = "draw"
    GUIDE = "guide"
    INK = "ink"


@dataclass(frozen=True)
class Circle:
    """A circle of radius ``r`` at (``x``, ``y``), mm; ``fill`` is a ``#RRGGBB`` colour or ``None``."""

    x: float
    y: float
    r: float
    op: Op
    width: float = 0.2
    fill: str | None = None
    stroke: bool = True
    layer: str | None = None
    group: str | None = None


@dataclass(frozen=True)
class Line:
    """A straight stroke from (``x0``, ``y0``) to (``x1``, ``y1``), mm."""

    x0: float
    y0: float
    x1: float
    y1: float
    op: Op
    width: float = 0.2
    dashed: bool = False
    layer: str | None = None
    group: str | None = None


@dataclass(frozen=True)
class Polygon:
    """A closed polygon (arrow heads, the 1-inch square), stroked, optionally filled black."""

    points: tuple[tuple[float, float], ...]
    op: Op
    width: float = 0.2
    filled: bool = False
    layer: str | None = None
    group: str | None = None


@dataclass(frozen=True)
class Text:
    """One line of text; (``x``, ``y``) is the baseline point given by ``align`` (left, centre, right).

    ``size`` is the font size (em height) in mm. Writers draw it with the bundled Vera font, as
    glyph outlines where the format has no reliable text (SVG).
    """

    x: float
    y: float
    text: str
    size: float
    op: Op = Op.INK
    align: str = "left"
    layer: str | None = None
    group: str | None = None


Element = Circle | Line | Polygon | Text


@dataclass(frozen=True)
class MarkerGroup:
    """The elements of one marker on a page (those whose ``group`` is ``key``) and how to name them.

    ``label`` is the printed label (``ID 10 lamp``); ``attributes`` are written on the SVG group
    as ``data-`` attributes (``marker-id``, ``marker-name``, ``code``), so software can tell the
    markers of a sheet apart without reading glyphs.
    """

    key: str
    label: str
    attributes: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class Page:
    """One page (or one cutter mat) of ``width`` × ``height`` mm holding ``elements``.

    ``label`` names the page (``page 2 of 4, tile row 1/2, column 2/2``; SVG ``<desc>``, DXF
    metadata) also where no header is printed; ``groups`` describe the markers on a sheet.
    """

    width: float
    height: float
    elements: tuple[Element, ...]
    label: str = ""
    groups: tuple[MarkerGroup, ...] = ()

    def circles(self, op: Op | None = None) -> tuple[Circle, ...]:
        """The page's circles, optionally only those of one operation."""
        return tuple(e for e in self.elements if isinstance(e, Circle) and (op is None or e.op is op))


@dataclass(frozen=True)
class Document:
    """A titled sequence of pages; ``title``/``subject`` become the PDF metadata."""

    title: str
    subject: str
    pages: tuple[Page, ...]
    keywords: tuple[str, ...] = field(default=())


@dataclass(frozen=True)
class PageFormat:
    """A page size and the blank margin kept on every side, mm.

    ``framed`` pages carry the header and the footer with the scale ruler (everything printed);
    a cutter mat's page is unframed: its content area is the whole page inside the margin, the
    machine's usable area. ``marks`` names the machine whose print-then-cut registration marks
    every page carries (``silhouette``; :mod:`glintdesign.export.profiles`).
    """

    name: str
    width: float
    height: float
    margin: float = 10.0
    framed: bool = True
    marks: str | None = None

    def landscape(self) -> PageFormat:
        """The same page turned by 90° (width and height swapped)."""
        return replace(self, width=self.height, height=self.width)

    @property
    def label(self) -> str:
        """A short human name: ``A4``, ``letter`` or ``304.8×304.8 mm``."""
        return _LABELS.get(self.name, f"{self.width:g}×{self.height:g} mm")


#: The largest page side: 200 in, the most a PDF page can be (14 400 units of 1/72 in).
MAX_PAGE_SIDE_MM = 5080.0

#: Named page sizes (width, height) in mm, portrait. Any ``WxH<unit>`` (``12x12in``,
#: ``300x200mm``) is accepted besides these names.
PAGE_SIZES: dict[str, tuple[float, float]] = {
    "a4": (210.0, 297.0),
    "a3": (297.0, 420.0),
    "letter": (215.9, 279.4),
    "legal": (215.9, 355.6),
    "12x12in": (304.8, 304.8),
    "12x24in": (304.8, 609.6),
}
_LABELS = {"a4": "A4", "a3": "A3", "letter": "letter", "legal": "legal", "12x12in": "12×12 in", "12x24in": "12×24 in"}


def page_format(text: str, *, margin: float = 10.0) -> PageFormat:
    """Read a page name (``a4``, ``letter``, ``12x12in``) or a size ``WxH<unit>`` (``300x200mm``).

    Raises
    ------
    UsageError
        For an unknown name, an unreadable size (units are required), a side beyond
        :data:`MAX_PAGE_SIDE_MM`, or a negative margin.
    """
    from glintmarkers.units import parse_size

    key = text.strip().lower()
    if margin < 0 or not math.isfinite(margin):
        raise ParameterError("margin", f"margin must be zero or positive, got {margin!r}")
    if key in PAGE_SIZES:
        width, height = PAGE_SIZES[key]
        return PageFormat(key, width, height, margin)
    try:
        width, height = parse_size(key, what="page")
    except UsageError as error:
        reason = str(error).removeprefix("page: ")
        raise ParameterError("page", f"unknown page {text!r}: {reason} (named pages: {', '.join(PAGE_SIZES)})") from None
    if max(width, height) > MAX_PAGE_SIDE_MM:
        raise ParameterError(
            "page",
            f"page {text!r} is {width:g}×{height:g} mm; a side is at most {MAX_PAGE_SIDE_MM:g} mm (200 in, the largest PDF page)",
        )
    return PageFormat(key, width, height, margin)


@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle, mm (``x0 <= x1``, ``y0 <= y1``)."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def width(self) -> float:
        return self.x1 - self.x0

    @property
    def height(self) -> float:
        return self.y1 - self.y0

    def contains(self, other: Rect, tol: float = 1e-9) -> bool:
        """Whether ``other`` lies wholly inside this rectangle."""
        return other.x0 >= self.x0 - tol and other.y0 >= self.y0 - tol and other.x1 <= self.x1 + tol and other.y1 <= self.y1 + tol


def bounds(elements: Iterable[Element]) -> Rect:
    """The bounding box of ``elements`` (text by its font metrics), mm."""
    boxes = [element_bounds(e) for e in elements]
    if not boxes:
        return Rect(0.0, 0.0, 0.0, 0.0)
    return Rect(min(b.x0 for b in boxes), min(b.y0 for b in boxes), max(b.x1 for b in boxes), max(b.y1 for b in boxes))


def element_bounds(element: Element) -> Rect:
    """The bounding box of one element, mm (strokes by their centre line)."""
    if isinstance(element, Circle):
        return Rect(element.x - element.r, element.y - element.r, element.x + element.r, element.y + element.r)
    if isinstance(element, Line):
        return Rect(
            min(element.x0, element.x1), min(element.y0, element.y1), max(element.x0, element.x1), max(element.y0, element.y1)
        )
    if isinstance(element, Polygon):
        xs, ys = zip(*element.points)
        return Rect(min(xs), min(ys), max(xs), max(ys))
    from glintdesign.export.glyphs import text_box

    return text_box(element)


def translate(element: Element, dx: float, dy: float) -> Element:
    """A copy of ``element`` moved by (``dx``, ``dy``) mm."""
    if isinstance(element, (Circle, Text)):
        return replace(element, x=element.x + dx, y=element.y + dy)
    if isinstance(element, Line):
        return replace(element, x0=element.x0 + dx, y0=element.y0 + dy, x1=element.x1 + dx, y1=element.y1 + dy)
    return replace(element, points=tuple((x + dx, y + dy) for x, y in element.points))


def clip_line(line: Line, window: Rect) -> Line | None:
    """The part of ``line`` inside ``window`` (Liang–Barsky), or ``None`` when none is."""
    dx, dy = line.x1 - line.x0, line.y1 - line.y0
    t0, t1 = 0.0, 1.0
    for p, q in (
        (-dx, line.x0 - window.x0),
        (dx, window.x1 - line.x0),
        (-dy, line.y0 - window.y0),
        (dy, window.y1 - line.y0),
    ):
        if p == 0:
            if q < 0:
                return None
            continue
        t = q / p
        if p < 0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 > t1:
            return None
    return replace(line, x0=line.x0 + t0 * dx, y0=line.y0 + t0 * dy, x1=line.x0 + t1 * dx, y1=line.y0 + t1 * dy)
