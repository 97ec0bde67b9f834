"""``glint-design kerf-test``: a page of nested circles and squares to measure a cutter's kerf."""

from __future__ import annotations

import argparse

from glintmarkers.cli_support import print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    from glintdesign.commands.fabrication import add_page_arguments

    parser = subparsers.add_parser(
        "kerf-test",
        help="write a kerf test page: nested circles and squares with their nominal sizes",
        description=(
            "Write a test cut: nested circles (6-30 mm) and squares (10-30 mm) with their nominal sizes in the draw "
            "layer. Cut it from your sheeting, measure the pieces with calipers: a piece k mm under its size means "
            "a k mm kerf; pass it as --kerf to export and sheet. Cut with --kerf, the pieces then measure nominal. "
            "The format follows the output's suffix (pdf, svg, dxf)."
        ),
    )
    parser.add_argument("-o", "--output", required=True, help="kerf-test.pdf, .svg or .dxf")
    add_page_arguments(parser)
    parser.add_argument("--preview", action="store_true", help="also a PNG preview")
    parser.add_argument("--force", action="store_true", help="overwrite an existing file")
    parser.add_argument("--json", action="store_true", help="print a JSON summary")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from glintdesign.commands.fabrication import single_file
    from glintdesign.export.kerftest import kerf_test_page
    from glintdesign.export.output import render_document, write_files

    target, fmt, page, render, kerf = single_file(args)
    document = kerf_test_page(page, kerf)
    files = render_document(document, target.with_suffix(""), fmt, render)
    if args.preview:
        from glintdesign.export.preview import preview_files

        files += preview_files(document, target.with_suffix(""))
    written = write_files(files, overwrite=args.force)
    if args.json:
        print_json({"kerf_mm": kerf, "files": [str(p) for p in written]})
    else:
        for path in written:
            print(f"Wrote {path}")
        print("Cut it, measure each piece with calipers; a piece k mm under its nominal size means --kerf k.")
    return 0
