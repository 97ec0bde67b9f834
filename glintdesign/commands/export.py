"""``glint-design export``: true-scale cutting and placement templates as PDF, SVG and DXF."""

from __future__ import annotations

import argparse

from glintmarkers.cli_support import length_arg, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "export",
        help="write true-scale cutting and placement templates (PDF, SVG, DXF)",
        description=(
            "For every marker of a layout or library file (or a bundled library such as paper-3x3), write a "
            "cutting template (one cut circle per patch, at its place in the layout) and a placement template "
            "(a paper jig with crosshairs, the anchor highlighted, an up arrow and the span). PDF pages carry a "
            "100 mm ruler and a 1-inch square: print at 100 % / actual size. Markers larger than the page are "
            "tiled with overlap marks. Nothing is written unless every file can be."
        ),
    )
    parser.add_argument("input", help="marker.json, library.json or a bundled library name")
    parser.add_argument("--format", default="pdf", help="comma-separated: pdf, svg, dxf (default pdf)")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder (created when missing)")
    parser.add_argument("--page", default="a4", help="a4, a3, letter, legal, 12x12in or WxH<unit> (default a4)")
    parser.add_argument(
        "--margin", type=length_arg("--margin", allow_zero=True), default=10.0, help="blank margin on every side (default 10mm)"
    )
    parser.add_argument(
        "--svg-profile", choices=["standard", "cricut"], default="standard", help="SVG flavour (default standard)"
    )
    parser.add_argument(
        "--kerf",
        type=length_arg("--kerf", allow_zero=True),
        default=0.0,
        help="cut width to compensate, e.g. 0.1mm (default none)",
    )
    parser.add_argument(
        "--printer-scale", default="1.0,1.0", metavar="X,Y", help="PDF scale correction for a printer that measured off"
    )
    parser.add_argument("--ids", help="only these layout IDs, e.g. 0-5,9")
    parser.add_argument("--force", action="store_true", help="overwrite existing files")
    parser.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from glintdesign.export import RenderOptions, TemplateOptions, check_formats, export_files, page_format
    from glintdesign.export.output import write_files
    from glintdesign.export.writers import parse_printer_scale
    from glintdesign.selection import layouts_of, select_layouts
    from glintmarkers.errors import GlintError

    formats = check_formats(args.format.split(","))
    template = TemplateOptions(page_format(args.page, margin=args.margin), kerf=args.kerf)
    render = RenderOptions(svg_profile=args.svg_profile, printer_scale=parse_printer_scale(args.printer_scale))
    layouts = select_layouts(layouts_of(args.input), args.ids, args.input)
    folder = Path(args.output)
    if folder.exists() and not folder.is_dir():
        raise GlintError(f"{folder}: exists and is not a folder")
    files = export_files(layouts, folder, formats, template, render)
    folder.mkdir(parents=True, exist_ok=True)
    written = write_files(files, overwrite=args.force)
    if args.json:
        print_json({"markers": len(layouts), "files": [str(p) for p in written]})
    else:
        print(
            f"Wrote {len(written)} files for {len(layouts)} marker(s) to {folder}/ ({', '.join(formats)}, page {template.page.label})"
        )
        for path in written:
            print(f"  {path.name}")
        if "pdf" in formats:
            print("Print PDFs at 100 % / actual size and check the 100 mm ruler before cutting.")
    return 0
