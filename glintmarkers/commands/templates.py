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
    from glintmarkers.bundled import bundled_library, bundled_names

    libraries = [bundled_library(name) for name in bundled_names()]
    if args.json:
        print_json(
            [{"name": name, "layouts": len(lib), "description": lib.description} for name, lib in zip(bundled_names(), libraries)]
        )
        return 0
    for name, lib in zip(bundled_names(), libraries):
        print(f"{name:<18} {len(lib):>3} layouts  {lib.description}")
    return 0
