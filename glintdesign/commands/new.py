"""``glint-design new``: design a marker layout and write its JSON file."""

from __future__ import annotations

import argparse

from glintdesign.commands.options import add_geometry_options, geometry_arguments
from glintmarkers.cli_support import json_output_path, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "new",
        help="design an N×N marker layout and write it as JSON",
        description=(
            "Design an N×N GlintMarker: four corner anchors (one larger orientation anchor) and N²−4 ID bits. "
            "Patch sizes default to the paper's variants: 12 mm patches with a 20 mm anchor below 100 mm pitch "
            "(short/mid range), 16 mm with a 30 mm anchor from 100 mm (long range)."
        ),
    )
    parser.add_argument("--grid", type=int, required=True, metavar="N", help="cells per side, 2–8")
    add_geometry_options(parser, span_example="15cm")
    code = parser.add_mutually_exclusive_group()
    code.add_argument("--code", type=int, help="the ID bits as an integer (bit i ↔ 2^i)")
    code.add_argument("--bits", help="the ID bits in cell order, bit 0 first, e.g. 01010")
    parser.add_argument("--name", default="", help="a label for the marked object, e.g. lamp")
    parser.add_argument("--id", type=int, dest="layout_id", help="the ID the runtime reports (default: assigned by a library)")
    parser.add_argument("-o", "--output", help="output file (.json added when missing; default <name>.json)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output file")
    parser.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from glintdesign.design import design_layout
    from glintdesign.summary import describe_layout, layout_summary
    from glintmarkers.fileio import atomic_write_text
    from glintmarkers.formats import dumps, layout_document

    layout, _ = design_layout(
        grid=args.grid, code=args.code, bits=args.bits, name=args.name, layout_id=args.layout_id, **geometry_arguments(args)
    )
    stem = args.name or f"marker-{layout.grid}x{layout.grid}-code{layout.code}"
    path = json_output_path(args.output, stem)
    atomic_write_text(path, dumps(layout_document(layout)), overwrite=args.force)
    if args.json:
        print_json({"path": str(path), "layout": layout_summary(layout)})
    else:
        print(f"Wrote {path}")
        print(describe_layout(layout))
    return 0
