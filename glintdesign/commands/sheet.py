"""``glint-design sheet``: many markers on sheets of retroreflective sheeting, whole or as packed dots."""

from __future__ import annotations

import argparse

from glintmarkers.cli_support import length_arg, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    from glintdesign.commands.fabrication import add_page_arguments

    parser = subparsers.add_parser(
        "sheet",
        help="put many markers on sheets of sheeting: whole markers or packed dots (PDF, SVG, DXF)",
        description=(
            "Lay the markers of a library (or a bundled library such as paper-3x3) out on sheets. --mode markers "
            "keeps each marker's geometry (cut as one piece, weeded, lifted with transfer tape) inside a weeding "
            "box; --mode patches (the default) packs each marker's dots in a compact group to place on the jig. "
            "Every marker is labelled with its ID and name in the draw layer and is one SVG/DXF group; any two cut "
            "paths are at least --gap apart. The format follows the output's suffix; SVG and DXF write one file "
            "per sheet (sheet-1.svg, sheet-2.svg...). Reports how many sheets it used."
        ),
    )
    parser.add_argument("input", help="library.json, marker.json or a bundled library name")
    parser.add_argument("-o", "--output", required=True, help="sheet.pdf, sheet.svg or sheet.dxf")
    parser.add_argument(
        "--mode", choices=["patches", "markers"], default="patches", help="packed dots (default) or whole markers"
    )
    parser.add_argument("--no-weed-box", action="store_true", help="--mode markers: no weeding box around each marker")
    add_page_arguments(parser)
    parser.add_argument("--copies", type=int, default=1, help="copies of each marker (default 1)")
    parser.add_argument("--ids", help="only these layout IDs, e.g. 0-5,9")
    parser.add_argument(
        "--gap", type=length_arg("--gap", allow_zero=True), default=2.0, help="minimum gap between cut paths (default 2mm)"
    )
    parser.add_argument("--preview", action="store_true", help="also a PNG preview of every sheet")
    parser.add_argument("--force", action="store_true", help="overwrite existing files")
    parser.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from glintdesign.commands.fabrication import single_file
    from glintdesign.export.output import check_targets, write_files
    from glintdesign.export.sheets import SheetOptions, pack_sheets, sheet_files
    from glintdesign.selection import layouts_of, select_layouts

    target, fmt, page, render, kerf = single_file(args)
    options = SheetOptions(page, gap=args.gap, kerf=kerf, copies=args.copies, mode=args.mode, weed_box=not args.no_weed_box)
    markers = layouts_of(args.input)
    layouts = select_layouts(markers, args.ids, args.input)
    plan = pack_sheets(layouts, options)
    name = markers.name or Path(args.input).stem
    files = sheet_files(plan, name, target, fmt, render, preview=args.preview)
    check_targets([planned.path for planned in files], overwrite=args.force)
    written = write_files(files, overwrite=args.force)
    summary = {
        "sheets": plan.sheet_count,
        "markers": plan.marker_count,
        "patches": plan.patch_count,
        "mode": options.mode,
        "page": options.page.label,
        "gap_mm": options.gap,
        "files": [str(p) for p in written],
    }
    if args.json:
        print_json(summary)
    else:
        what = "whole markers" if options.mode == "markers" else "markers"
        print(
            f"Packed {plan.marker_count} {what} ({plan.patch_count} patches) on {plan.sheet_count} "
            f"{options.page.label} sheet{'s' if plan.sheet_count != 1 else ''}, cut paths ≥ {options.gap:g} mm apart"
        )
        for path in written:
            print(f"Wrote {path}")
    return 0
