"""``glint-design board``: a true-scale printable eye-camera calibration board (ChArUco or chessboard).

The board's geometry is :class:`glintmarkers.camera_calibration.CalibrationBoard`, the one the
runtime's ``glint-markers camera calibrate`` looks for with the same options; this command only
lays its black rectangles on a page with the fabrication frame (title, 100 mm ruler, 1-inch
square) and writes it with the template writers.
"""

from __future__ import annotations

import argparse

from glintmarkers.cli_support import length_arg
from glintmarkers.commands.camera import add_board_arguments

#: Printed shapes are stroked by the writers; a hairline this wide, drawn this far inside each
#: rectangle, keeps the black area exactly the designed one.
_HAIRLINE_MM = 0.02


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "board",
        help="write a true-scale printable calibration board for the eye camera (PDF, SVG)",
        description=(
            "Write a ChArUco (default) or chessboard calibration board at true scale, with a 100 mm ruler and a "
            "1-inch square to check the print. Film it with the eye camera and run 'glint-markers camera calibrate' "
            "with the same board options (printed on the page). Print with a laser printer: carbon toner is black "
            "in the near infrared, many inkjet inks are not."
        ),
    )
    add_board_arguments(parser)
    parser.add_argument("-o", "--output", metavar="FILE", help="output file; its suffix is the format (default: <board>.pdf)")
    parser.add_argument("--format", help="comma-separated formats to write with the output's stem: pdf, svg")
    parser.add_argument("--page", default="a4", help="a4, letter, ... or WxH<unit> (default a4)")
    parser.add_argument("--margin", type=length_arg("--margin", allow_zero=True), default=10.0, help="page margin (default 10mm)")
    parser.add_argument("--force", action="store_true", help="overwrite existing files")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from glintdesign.export import RenderOptions, check_formats, page_format
    from glintdesign.export.output import render_document, write_files
    from glintmarkers.commands.camera import board_from_args
    from glintmarkers.errors import UsageError

    board = board_from_args(args)
    cols, rows = board.squares
    stem = Path(args.output) if args.output else Path(f"{board.kind}-{cols}x{rows}-{board.square_mm:g}mm.pdf")
    formats = check_formats(args.format.split(",") if args.format else [stem.suffix or "pdf"])
    if "dxf" in formats:
        raise UsageError("a calibration board is printed: use pdf or svg")
    document = board_document(board, page_format(args.page, margin=args.margin))
    files = [f for fmt in formats for f in render_document(document, stem.with_suffix(""), fmt, RenderOptions())]
    for path in write_files(files, overwrite=args.force):
        print(f"Wrote {path}")
    print(f"Board: {board.describe()}; calibrate with: glint-markers camera calibrate VIDEO {board.options()} -o eye-camera.yaml")
    return 0


def board_document(board, page):
    """The board centred on one page, between the fabrication frame's header and footer."""
    from glintdesign.export import Document, Op, Page
    from glintdesign.export.frame import content_area, frame_elements
    from glintdesign.export.pages import Polygon, Text
    from glintmarkers.errors import UsageError

    area = content_area(page)
    width, height = board.size_mm
    text_mm = 12.0
    if width > area.width or height + text_mm > area.height:
        raise UsageError(
            f"the board ({width:g}×{height:g} mm) does not fit on page {page.label} "
            f"({area.width:g}×{area.height - text_mm:g} mm free): use fewer or smaller squares, or a larger --page"
        )
    left = area.x0 + (area.width - width) / 2
    top = area.y1 - (area.height - text_mm - height) / 2
    inset = _HAIRLINE_MM / 2
    elements = []
    for x0, y0, x1, y1 in board.black_rectangles():  # board frame: +y down from the top-left corner
        a, b = left + x0 + inset, left + x1 - inset
        c, d = top - y1 + inset, top - y0 - inset
        elements.append(Polygon(((a, c), (b, c), (b, d), (a, d)), Op.INK, width=_HAIRLINE_MM, filled=True))
    below = top - height - 5.0
    elements.append(Text(area.x0 + area.width / 2, below, board.describe(), 3.0, align="centre"))
    elements.append(
        Text(
            area.x0 + area.width / 2,
            below - 4.5,
            f"Check: {board.squares[0]} squares measure {width:g} mm across. Keep the board flat (glue it to card). "
            f"Calibrate with: glint-markers camera calibrate VIDEO {board.options()} -o eye-camera.yaml",
            2.6,
            align="centre",
        )
    )
    frame = frame_elements(page, "Eye-camera calibration board", board.describe(), "true scale")
    return Document(
        title=f"Calibration board: {board.describe()}",
        subject="Eye-camera calibration board for glint-markers camera calibrate",
        pages=(Page(page.width, page.height, frame + tuple(elements)),),
        keywords=("GlintMarkers", "calibration", board.kind),
    )
