"""``glint-markers templates``: list the bundled layout libraries."""

from __future__ import annotations

import argparse

from glintmarkers.cli_support import print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "templates",
        help="list the bundled layout libraries (usable by name as --library NAME)",
        description="List the bundled layout libraries; each name works wherever a library file does.",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from glintmarkers.bundled import RECOMMENDED, bundled_library, bundled_names

    libraries = {name: bundled_library(name) for name in bundled_names()}
    if args.json:
        print_json(
            [
                {
                    "name": name,
                    "layouts": len(lib),
                    "description": lib.description,
                    "recommended": name == RECOMMENDED,
                    "dictionaries": [d.summary() for d in lib.dictionaries_in_use],
                }
                for name, lib in libraries.items()
            ]
        )
        return 0
    for name, lib in libraries.items():
        families = "; ".join(d.summary() for d in lib.dictionaries_in_use)
        note = "  ← recommended for new designs" if name == RECOMMENDED else ""
        print(f"{name:<18} {len(lib):>3} layouts  {families}{note}")
        print(f"{'':<18} {lib.description}")
    return 0
