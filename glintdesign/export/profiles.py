"""What cutting machines need of a page: mat areas, and print-then-cut registration marks.

A **cutter mat** page (the ``cricut`` SVG profile) is unframed: no header, ruler or footer (Cricut
Design Space would cut them), and its content area is the mat's usable area. Design Space cuts
within 11.5 × 11.5 in of a 12 × 12 in mat and 11.5 × 23.5 in of a 12 × 24 in one, so the mat's
margin is 0.25 in on every side: a 24 cm 4×4 marker (256 mm of cut paths) is one cut file on a
12 × 12 in mat.

**Print then cut** prints artwork on a printer and has the cutter find printed registration marks
before it cuts, so the cut lands on the print:

* ``silhouette``: Silhouette Studio's "Type 1" marks (Cameo, Portrait, Curio), drawn on every
  page at :data:`SILHOUETTE_INSET_MM` from the page edges: a filled 5 mm square at the top left
  and 20 mm L-shaped corners at the top right and bottom left. Set the same style, length,
  thickness and inset in Studio's Registration Marks panel; the content keeps clear of them.
* ``cricut``: Design Space prints its own sensor marks (it reads no others) around a Print Then
  Cut image of at most 6.75 × 9.25 in; the page is that area, unframed, so the upload fills it.

Examples
--------
>>> from glintdesign.export.pages import page_format
>>> mat = mat_page(page_format("12x12in"))
>>> round(mat.width - 2 * mat.margin, 2), mat.framed
(292.1, False)
>>> marks = silhouette_marks(page_format("letter"))
>>> len(marks)  # the square and two L-shaped corners of two strokes each
5
"""

from __future__ import annotations

from dataclasses import replace

from glintdesign.errors import ParameterError
from glintdesign.export.pages import Element, Line, Op, PageFormat, Polygon

INCH_MM = 25.4
#: Unusable border of a Cricut mat on every side (0.25 in): the cut area of a 12 × 12 in mat is 11.5 × 11.5 in.
CRICUT_MAT_MARGIN_MM = 0.25 * INCH_MM
#: Largest Print Then Cut image Design Space accepts (width × height, portrait).
CRICUT_PRINT_THEN_CUT_MM = (6.75 * INCH_MM, 9.25 * INCH_MM)
#: Silhouette Studio Type 1 registration marks: distance from the page edges, square side, L arm
#: length and stroke.
SILHOUETTE_INSET_MM = 10.0
SILHOUETTE_SQUARE_MM = 5.0
SILHOUETTE_ARM_MM = 20.0
SILHOUETTE_STROKE_MM = 0.5
#: Clear space between the marks and anything else on the page.
SILHOUETTE_KEEPOUT_MM = 2.0
PRINT_THEN_CUT = ("silhouette", "cricut")


def mat_page(page: PageFormat, margin: float | None = None) -> PageFormat:
    """``page`` as a cutter mat: unframed, content up to ``margin`` (default 0.25 in) from each edge."""
    return replace(page, framed=False, margin=CRICUT_MAT_MARGIN_MM if margin is None else margin)


def print_then_cut_page(page: PageFormat, machine: str) -> PageFormat:
    """The page for print then cut on ``machine``: room for Silhouette's marks, or Cricut's Print Then Cut area.

    Raises
    ------
    ParameterError
        For an unknown machine.
    """
    if machine == "silhouette":
        keep = SILHOUETTE_INSET_MM + SILHOUETTE_SQUARE_MM + SILHOUETTE_KEEPOUT_MM
        return replace(page, margin=max(page.margin, keep), marks="silhouette")
    if machine == "cricut":
        width, height = CRICUT_PRINT_THEN_CUT_MM
        return PageFormat("cricut-print-then-cut", width, height, margin=0.0, framed=False)
    raise ParameterError("print_then_cut", f"print then cut is for {' or '.join(PRINT_THEN_CUT)}, got {machine!r}")


def mark_keepout(page: PageFormat) -> float:
    """How far from the edges the corners holding ``page``'s L-shaped marks are kept clear, mm (0: no marks)."""
    if page.marks != "silhouette":
        return 0.0
    return SILHOUETTE_INSET_MM + SILHOUETTE_ARM_MM + SILHOUETTE_KEEPOUT_MM


def registration_marks(page: PageFormat) -> tuple[Element, ...]:
    """The print-then-cut marks ``page`` asks for (none unless it names a machine)."""
    return silhouette_marks(page) if page.marks == "silhouette" else ()


def silhouette_marks(page: PageFormat) -> tuple[Element, ...]:
    """Silhouette Type 1 marks in page mm (y up), on the ``REGMARK`` layer, printed black."""
    inset, side, arm, width = SILHOUETTE_INSET_MM, SILHOUETTE_SQUARE_MM, SILHOUETTE_ARM_MM, SILHOUETTE_STROKE_MM
    top, right = page.height - inset, page.width - inset
    square = ((inset, top), (inset + side, top), (inset + side, top - side), (inset, top - side))
    return (
        Polygon(square, Op.INK, width=0.0, filled=True, layer="REGMARK"),
        Line(right - arm, top, right, top, Op.INK, width, layer="REGMARK"),
        Line(right, top, right, top - arm, Op.INK, width, layer="REGMARK"),
        Line(inset, inset, inset + arm, inset, Op.INK, width, layer="REGMARK"),
        Line(inset, inset, inset, inset + arm, Op.INK, width, layer="REGMARK"),
    )
