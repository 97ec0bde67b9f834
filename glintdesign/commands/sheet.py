"""``glint-design sheet``: pack the patches of many markers onto sheets of retroreflective sheeting."""

from __future__ import annotations

import argparse

from glintmarkers.cli_support import length_arg, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "sheet",
        help="pack many markers' patches onto sticker sheets (PDF, SVG, DXF)",
        description=(
            "Pack the patches of every marker of a library (or a bundled library such as paper-3x3) onto sheets, "
            "each marker's patches grouped with a label outside the cut paths, every two cut circles at least "
            "--gap apart. The format follows the output's suffix; SVG and DXF write one file per sheet "
            "(sheet-1.svg, sheet-2.svg...). Reports how many sheets it used."
        ),
    )
    parser.add_argument("input", help="library.json, marker.json or a bundled library name")
    parser.add_argument("-o", "--output", required=True, help="sheet.pdf, sheet.svg or sheet.dxf")
    parser.add_argument("--page", default="a4", help="a4, a3, letter, legal, 12x12in or WxH<unit> (default a4)")
    parser.add_argument(
        "--margin", type=length_arg("--margin", allow_zero=True), default=10.0, help="blank margin on every side (default 10mm)"
    )
    parser.add_argument("--copies", type=int, default=1, help="copies of each marker's patches (default 1)")
    parser.add_argument("--ids", help="only these layout IDs, e.g. 0-5,9")
    parser.add_argument(
        "--gap", type=length_arg("--gap", allow_zero=True), default=2.0, help="minimum gap between cut circles (default 2mm)"
    )
    parser.add_argument(
        "--kerf",
        type=length_arg("--kerf", allow_zero=True),
        default=0.0,
        help="cut width to compensate, e.g. 0.1mm (default none)",
    )
    parser.add_argument(
        "--svg-profile", choices=["standard", "cricut"], default="standard", help="SVG flavour (default standard)"
    )
    parser.add_argument(
        "--printer-scale", default="1.0,1.0", metavar="X,Y", help="PDF scale correction for a printer that measured off"
    )
    parser.add_argument("--force", action="store_true", help="overwrite existing files")
    parser.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from glintdesign.export import RenderOptions, check_formats, page_format
    from glintdesign.export.output import render_document, write_files
    from glintdesign.export.sheets import SheetOptions, pack_sheets, sheet_document
    from glintdesign.export.writers import parse_printer_scale
    from glintdesign.selection import layouts_of, select_layouts
    from glintmarkers.errors import UsageError

    target = Path(args.output)
    if not target.suffix:
        raise UsageError(f"-o {args.output}: give a file name ending in .pdf, .svg or .dxf")
    fmt = check_formats([target.suffix])[0]
    render = RenderOptions(svg_profile=args.svg_profile, printer_scale=parse_printer_scale(args.printer_scale))
    options = SheetOptions(page_format(args.page, margin=args.margin), gap=args.gap, kerf=args.kerf, copies=args.copies)
    markers = layouts_of(args.input)
    layouts = select_layouts(markers, args.ids, args.input)
    plan = pack_sheets(layouts, options)
    name = markers.name or Path(args.input).stem
    files = render_document(sheet_document(plan, name), target.with_suffix(""), fmt, render)
    written = write_files(files, overwrite=args.force)
    summary = {
        "sheets": plan.sheet_count,
        "markers": plan.marker_count,
        "patches": plan.patch_count,
        "page": options.page.label,
        "gap_mm": options.gap,
        "files": [str(p) for p in written],
    }
    if args.json:
        print_json(summary)
    else:
        print(
            f"Packed {plan.marker_count} markers ({plan.patch_count} patches) on {plan.sheet_count} "
            f"{options.page.label} sheet{'s' if plan.sheet_count != 1 else ''}, cut paths ≥ {options.gap:g} mm apart"
        )
        for path in written:
            print(f"Wrote {path}")
    return 0
