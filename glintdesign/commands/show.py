"""``glint-design show``: describe a layout or library file (or a bundled library)."""

from __future__ import annotations

import argparse

from glintmarkers.cli_support import print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "show",
        help="describe a layout or library file, or a bundled library by name",
        description="Describe a layout file, a library file, or a bundled library (e.g. paper-3x3).",
    )
    parser.add_argument("file", metavar="FILE|NAME")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from glintdesign.summary import describe_layout, describe_library, layout_summary
    from glintmarkers.bundled import is_bundled, open_layouts
    from glintmarkers.formats import LAYOUT_FORMAT, read_document, read_layout

    library = open_layouts(args.file)
    if not is_bundled(args.file) and read_document(args.file)["format"] == LAYOUT_FORMAT:
        layout = read_layout(args.file)  # as written: without the ID a one-entry library would give it
        print_json(layout_summary(layout)) if args.json else print(describe_layout(layout))
        return 0
    if args.json:
        print_json(library.to_document())
    else:
        print(describe_library(library))
    return 0
