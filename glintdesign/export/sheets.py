"""Sticker sheets: the patches of many markers packed onto sheets of retroreflective sheeting.

Each marker becomes a *block*: its orientation anchor on the left, its other patches in a small
grid beside it (the number of rows that makes the block most compact), and its label in a band
below, outside every cut path. Blocks are packed onto sheets first-fit by decreasing height on
shelves (rows of blocks), across every open sheet before a new one is started. Any two cut
circles, within a block or between blocks, are at least ``gap`` apart edge to edge (cut path to
cut path, after kerf compensation).

Examples
--------
>>> from glintmarkers.bundled import open_layouts
>>> from glintdesign.export.pages import page_format
>>> plan = pack_sheets(open_layouts("paper-3x3").layouts, SheetOptions(page_format("a4")))
>>> plan.sheet_count, plan.patch_count
(2, 208)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from glintdesign.export.frame import content_area, frame_elements
from glintdesign.export.glyphs import ASCENT, DESCENT, text_width
from glintdesign.export.pages import Circle, Document, Element, Op, Page, PageFormat, Rect, Text
from glintdesign.export.templates import check_kerf
from glintdesign.naming import marker_label
from glintmarkers.errors import GlintError, UsageError
from glintmarkers.layout import MarkerLayout, PatchRole

LABEL_SIZE_MM = 2.5
MAX_BLOCK_ROWS = 4


@dataclass(frozen=True)
class SheetOptions:
    """How to pack a sheet.

    Parameters
    ----------
    page : PageFormat
        The sheet (paper, sheeting or cutter mat) size and margin.
    gap : float
        Smallest edge-to-edge distance between any two cut paths, mm (default 2 mm).
    kerf : float
        Cut width, mm; cut paths run ``kerf / 2`` outside each patch.
    copies : int
        How many copies of each marker's patches.
    """

    page: PageFormat
    gap: float = 2.0
    kerf: float = 0.0
    copies: int = 1

    def __post_init__(self) -> None:
        if not math.isfinite(self.gap) or self.gap < 0:
            raise UsageError(f"--gap must be zero or positive, got {self.gap!r}")
        if not isinstance(self.copies, int) or self.copies < 1:
            raise UsageError(f"--copies must be a whole number ≥ 1, got {self.copies!r}")


@dataclass(frozen=True)
class Block:
    """One marker's patches and label, relative to the block's lower-left corner (mm).

    ``circles`` holds (x, y, cut radius, is_anchor) per patch.
    """

    layout: MarkerLayout
    circles: tuple[tuple[float, float, float, bool], ...]
    width: float
    height: float
    label: str


@dataclass(frozen=True)
class PlacedBlock:
    """A block at (``x``, ``y``) (its lower-left corner) in page mm."""

    block: Block
    x: float
    y: float

    def elements(self) -> tuple[Element, ...]:
        """The block's cut circles and label, in page mm."""
        cuts = tuple(Circle(self.x + cx, self.y + cy, r, Op.CUT) for cx, cy, r, _ in self.block.circles)
        label = Text(self.x, self.y + DESCENT * LABEL_SIZE_MM, self.block.label, LABEL_SIZE_MM)
        return (*cuts, label)


@dataclass(frozen=True)
class SheetPlan:
    """Where every block goes: ``sheets[i]`` are the blocks on sheet i."""

    options: SheetOptions
    sheets: tuple[tuple[PlacedBlock, ...], ...]

    @property
    def sheet_count(self) -> int:
        return len(self.sheets)

    @property
    def marker_count(self) -> int:
        return sum(len(blocks) for blocks in self.sheets)

    @property
    def patch_count(self) -> int:
        return sum(len(placed.block.circles) for blocks in self.sheets for placed in blocks)


def make_block(layout: MarkerLayout, gap: float, kerf: float, label: str) -> Block:
    """Arrange one marker's patches: anchor left, the rest in the most compact grid, label below."""
    patches = layout.patches()
    anchor = next(p for p in patches if p.role is PatchRole.ANCHOR)
    others = [p for p in patches if p.role is not PatchRole.ANCHOR]
    ra, rp = anchor.radius + kerf / 2, layout.patch_diameter / 2 + kerf / 2
    band = LABEL_SIZE_MM * (ASCENT + DESCENT) + gap / 2
    label_width = text_width(label, LABEL_SIZE_MM)

    def shape(rows: int) -> tuple[float, float, int]:
        cols = math.ceil(len(others) / rows) if others else 0
        grid_h = rows * 2 * rp + (rows - 1) * gap if others else 0.0
        width = 2 * ra + (gap + cols * 2 * rp + (cols - 1) * gap if cols else 0.0)
        return max(width, label_width), max(2 * ra, grid_h) + band, cols

    candidates = [rows for rows in range(1, MAX_BLOCK_ROWS + 1) if rows <= max(1, len(others))]
    rows = min(candidates, key=lambda n: ((shape(n)[0] + gap) * (shape(n)[1] + gap), n))
    width, height, cols = shape(rows)
    top = height
    circles = [(ra, top - ra, ra, True)]
    for index, _ in enumerate(others):
        row, col = divmod(index, cols)
        circles.append((2 * ra + gap + rp + col * (2 * rp + gap), top - rp - row * (2 * rp + gap), rp, False))
    return Block(layout, tuple(circles), width, height, label)


def pack_sheets(layouts: Sequence[MarkerLayout], options: SheetOptions) -> SheetPlan:
    """Pack ``options.copies`` of every layout's patches onto as few sheets as the shelves allow.

    Raises
    ------
    GlintError
        When there is nothing to pack, or one marker's block is larger than a sheet's content area.
    UsageError
        For a kerf not smaller than the smallest patch radius, or a page too small for its margins.
    """
    if not layouts:
        raise GlintError("no layouts to put on a sheet")
    check_kerf(layouts, options.kerf)
    area = content_area(options.page)
    blocks = []
    for layout in layouts:
        for copy in range(options.copies):
            label = marker_label(layout) + (f" ({copy + 1}/{options.copies})" if options.copies > 1 else "")
            blocks.append(make_block(layout, options.gap, options.kerf, label))
    for block in blocks:
        if block.width > area.width + 1e-9 or block.height > area.height + 1e-9:
            raise GlintError(
                f"the patches of {block.label} ({block.width:.0f}×{block.height:.0f} mm) do not fit the "
                f"{area.width:.0f}×{area.height:.0f} mm content area of a {options.page.label} sheet"
            )
    order = sorted(range(len(blocks)), key=lambda i: (-blocks[i].height, -blocks[i].width, i))
    return SheetPlan(options, _shelf_pack([blocks[i] for i in order], area, options.gap))


def _shelf_pack(blocks: list[Block], area: Rect, gap: float) -> tuple[tuple[PlacedBlock, ...], ...]:
    """First-fit decreasing-height shelf packing over every open sheet."""
    sheets: list[list[PlacedBlock]] = []
    shelves: list[list[float]] = []  # per shelf: [sheet, top y, height, next free x]
    sheet_floor: list[float] = []  # per sheet: the y below its lowest shelf (next shelf's top)
    for block in blocks:
        shelf = next((s for s in shelves if s[2] >= block.height - 1e-9 and s[3] + block.width <= area.x1 + 1e-9), None)
        if shelf is None:
            sheet = next((i for i, floor in enumerate(sheet_floor) if floor - block.height >= area.y0 - 1e-9), None)
            if sheet is None:
                sheets.append([])
                sheet_floor.append(area.y1)
                sheet = len(sheets) - 1
            shelf = [sheet, sheet_floor[sheet], block.height, area.x0]
            shelves.append(shelf)
            sheet_floor[sheet] -= block.height + gap
        sheets[int(shelf[0])].append(PlacedBlock(block, shelf[3], shelf[1] - block.height))
        shelf[3] += block.width + gap
    return tuple(tuple(sheet) for sheet in sheets)


def sheet_document(plan: SheetPlan, name: str) -> Document:
    """The sheets of ``plan`` as pages: frame, cut circles and a label under each marker's group."""
    page = plan.options.page
    pages = []
    kerf = f", kerf {plan.options.kerf:g} mm" if plan.options.kerf else ""
    for number, blocks in enumerate(plan.sheets, start=1):
        count = sum(len(placed.block.circles) for placed in blocks)
        title = f"GlintMarkers sticker sheet {number} of {plan.sheet_count}: {name}"
        subtitle = (
            f"{len(blocks)} markers, {count} patches; cut paths at least {plan.options.gap:g} mm apart{kerf}. "
            "Each group: the largest circle is the orientation anchor."
        )
        elements: list[Element] = list(frame_elements(page, title, subtitle, f"sheet {number} of {plan.sheet_count}"))
        for placed in blocks:
            elements.extend(placed.elements())
        pages.append(Page(page.width, page.height, tuple(elements)))
    subject = (
        f"sticker sheet of {plan.marker_count} GlintMarkers ({name}), "
        f"{plan.patch_count} patches on {plan.sheet_count} {page.label} sheets"
    )
    return Document(
        title=f"GlintMarkers sticker sheet: {name}", subject=subject, pages=tuple(pages), keywords=("GlintMarkers", "sheet")
    )
