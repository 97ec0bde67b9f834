"""Sticker sheets: many markers' patches cut from sheets of retroreflective sheeting.

Two modes (:attr:`SheetOptions.mode`):

* ``patches`` packs dots: each marker becomes a *block* of its orientation anchor on the left and
  its other patches in a small grid beside it (the number of rows that makes the block most
  compact), to be placed one by one on the placement jig.
* ``markers`` keeps each marker's geometry: its patches at their places in the layout (front
  view), cut as one piece of sheeting, weeded and lifted with transfer tape in one go, inside a
  cut weeding box that separates it from its neighbours.

Either way each block carries its label (ID and name) in the draw layer, in a band below the
patches, outside every cut path, and is one group of its own in the SVG (``data-marker-id``…)
and the DXF, so the markers of a sheet can be told apart after import. Blocks are packed onto
sheets first-fit by decreasing height on shelves (rows of blocks), across every open sheet
before a new one is started. Any two cut paths, within a block or between blocks, are at least
``gap`` apart edge to edge (after kerf compensation).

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
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from glintdesign.errors import ParameterError
from glintdesign.export.frame import content_area, frame_elements
from glintdesign.export.glyphs import ASCENT, DESCENT, printable, text_width
from glintdesign.export.output import PlannedFile, render_document, write_files
from glintdesign.export.pages import Circle, Document, Element, MarkerGroup, Op, Page, PageFormat, Polygon, Rect, Text
from glintdesign.export.templates import check_kerf
from glintdesign.export.writers import RenderOptions, check_formats
from glintdesign.naming import marker_label, marker_stem
from glintmarkers.errors import GlintError
from glintmarkers.layout import MarkerLayout, PatchRole

LABEL_SIZE_MM = 2.5
MAX_BLOCK_ROWS = 4
SHEET_MODES = ("patches", "markers")


#: The most copies of each marker on a sheet set (every copy is packed and drawn).
MAX_COPIES = 1000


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
    mode : str
        ``patches`` (dots packed per marker) or ``markers`` (each marker's geometry kept).
    weed_box : bool
        ``markers`` mode: cut a weeding box around each marker (its border is ``gap`` wide).
    """

    page: PageFormat
    gap: float = 2.0
    kerf: float = 0.0
    copies: int = 1
    mode: str = "patches"
    weed_box: bool = True

    def __post_init__(self) -> None:
        if not math.isfinite(self.gap) or self.gap < 0:
            raise ParameterError("gap", f"gap must be zero or positive, got {self.gap!r}")
        if not isinstance(self.copies, int) or not 1 <= self.copies <= MAX_COPIES:
            raise ParameterError("copies", f"copies must be a whole number from 1 to {MAX_COPIES}, got {self.copies!r}")
        if self.mode not in SHEET_MODES:
            raise ParameterError("mode", f"unknown sheet mode {self.mode!r} (known: {', '.join(SHEET_MODES)})")


@dataclass(frozen=True)
class Block:
    """One marker's patches and label, relative to the block's lower-left corner (mm).

    ``circles`` holds (x, y, cut radius, is_anchor) per patch; ``box`` says whether the block's
    outline (``width`` × ``height``) is cut as a weeding box; ``key`` names its group.
    """

    layout: MarkerLayout
    circles: tuple[tuple[float, float, float, bool], ...]
    width: float
    height: float
    label: str
    box: bool = False
    key: str = ""
    label_x: float = 0.0
    label_y: float = DESCENT * LABEL_SIZE_MM


@dataclass(frozen=True)
class PlacedBlock:
    """A block at (``x``, ``y``) (its lower-left corner) in page mm."""

    block: Block
    x: float
    y: float

    def elements(self) -> tuple[Element, ...]:
        """The block's cut circles, weeding box and label (draw layer), in page mm, in its group."""
        block, group = self.block, self.block.key or None
        cuts = tuple(Circle(self.x + cx, self.y + cy, r, Op.CUT, group=group) for cx, cy, r, _ in block.circles)
        label = Text(self.x + block.label_x, self.y + block.label_y, block.label, LABEL_SIZE_MM, Op.DRAW, group=group)
        if not block.box:
            return (*cuts, label)
        x0, y0, x1, y1 = self.x, self.y, self.x + block.width, self.y + block.height
        box = Polygon(((x0, y0), (x1, y0), (x1, y1), (x0, y1)), Op.CUT, group=group)
        return (*cuts, box, label)

    def group(self) -> MarkerGroup:
        """How the block's group is named: its label and the marker's ID, name, code and grid."""
        layout = self.block.layout
        attributes = (
            ("marker-id", "" if layout.id is None else str(layout.id)),
            ("marker-name", layout.name),
            ("code", str(layout.code)),
            ("grid", str(layout.grid)),
        )
        return MarkerGroup(self.block.key, self.block.label, attributes)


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


def make_marker_block(layout: MarkerLayout, gap: float, kerf: float, label: str, *, box: bool = True) -> Block:
    """One marker with its geometry kept (front view), its label below, inside an optional weeding box.

    The box's border is ``gap`` (at least 1 mm) wide on every side, so the box keeps the gap to
    the patches and the label; without a box the block is the patches' and label's extent.
    """
    patches = layout.patches()
    grow = kerf / 2
    border = max(gap, 1.0) if box else 0.0
    band = LABEL_SIZE_MM * (ASCENT + DESCENT) + max(gap, 1.0)
    x0 = min(p.x - p.radius - grow for p in patches)
    x1 = max(p.x + p.radius + grow for p in patches)
    y0 = min(p.y - p.radius - grow for p in patches)
    y1 = max(p.y + p.radius + grow for p in patches)
    label_width = text_width(label, LABEL_SIZE_MM)
    width = max(x1 - x0, label_width) + 2 * border
    height = (y1 - y0) + band + 2 * border
    dx = border + (width - 2 * border - (x1 - x0)) / 2 - x0
    dy = border + band - y0
    circles = tuple((p.x + dx, p.y + dy, p.radius + grow, p.role is PatchRole.ANCHOR) for p in patches)
    label_x = border + (width - 2 * border - label_width) / 2
    return Block(layout, circles, width, height, label, box=box, label_x=label_x, label_y=border + DESCENT * LABEL_SIZE_MM)


def pack_sheets(layouts: Sequence[MarkerLayout], options: SheetOptions) -> SheetPlan:
    """Pack ``options.copies`` of every layout onto as few sheets as the shelves allow.

    Raises
    ------
    GlintError
        When there is nothing to pack, or one marker's block is larger than a sheet's content area.
    ParameterError
        For a kerf not smaller than the smallest patch radius, or a page too small for its margins.
    """
    if not layouts:
        raise GlintError("no layouts to put on a sheet")
    check_kerf(layouts, options.kerf)
    area = content_area(options.page)
    blocks = []
    for layout in layouts:
        for copy in range(options.copies):
            suffix = f" ({copy + 1}/{options.copies})" if options.copies > 1 else ""
            label = marker_label(layout) + suffix
            key = marker_stem(layout).removeprefix("marker-") + (f"-{copy + 1}" if options.copies > 1 else "")
            if options.mode == "markers":
                block = make_marker_block(layout, options.gap, options.kerf, label, box=options.weed_box)
            else:
                block = make_block(layout, options.gap, options.kerf, label)
            blocks.append(replace(block, key=key))
    for block in blocks:
        if block.width > area.width + 1e-9 or block.height > area.height + 1e-9:
            what = f"{block.label} as a whole marker does" if options.mode == "markers" else f"the patches of {block.label} do"
            raise GlintError(
                f"{what} not fit ({block.width:.0f}×{block.height:.0f} mm) the "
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
        if plan.options.mode == "markers":
            how = "each marker whole, front view: weed, lift with transfer tape, place by the anchor."
        else:
            how = "each group: the largest circle is the orientation anchor."
        subtitle = f"{len(blocks)} markers, {count} patches; cut paths at least {plan.options.gap:g} mm apart{kerf}; {how}"
        label = f"sheet {number} of {plan.sheet_count}"
        elements: list[Element] = list(frame_elements(page, title, printable(subtitle), label))
        for placed in blocks:
            elements.extend(placed.elements())
        groups = tuple(placed.group() for placed in blocks)
        pages.append(Page(page.width, page.height, tuple(elements), label=label, groups=groups))
    subject = (
        f"sticker sheet of {plan.marker_count} GlintMarkers ({name}), "
        f"{plan.patch_count} patches on {plan.sheet_count} {page.label} sheets"
    )
    return Document(
        title=f"GlintMarkers sticker sheet: {name}", subject=subject, pages=tuple(pages), keywords=("GlintMarkers", "sheet")
    )


def sheet_files(
    plan: SheetPlan, name: str, target: Path, fmt: str, render: RenderOptions = RenderOptions(), *, preview: bool = False
) -> tuple[PlannedFile, ...]:
    """The sheets of ``plan`` rendered in memory as ``target`` (``sheet.pdf``; ``sheet-1.svg``… per sheet),
    with ``preview`` also ``sheet-preview.png`` (``-preview-1.png``… per sheet)."""
    document = sheet_document(plan, name)
    stem = target.with_suffix("")
    files = render_document(document, stem, fmt, render)
    if preview:
        from glintdesign.export.preview import preview_files

        files += preview_files(document, stem)
    return files


def write_sheets(
    layouts: Sequence[MarkerLayout],
    target: str | os.PathLike[str],
    options: SheetOptions,
    render: RenderOptions = RenderOptions(),
    *,
    name: str = "",
    overwrite: bool = False,
) -> tuple[SheetPlan, tuple[Path, ...]]:
    """Pack ``layouts`` and write the sheets to ``target`` (its suffix gives the format); returns the plan and the paths."""
    path = Path(target)
    fmt = check_formats([path.suffix or ".pdf"])[0]
    plan = pack_sheets(layouts, options)
    return plan, write_files(sheet_files(plan, name or path.stem, path, fmt, render), overwrite=overwrite)
