"""``glint-design library add|list|remove|show``: manage a layout library file.

Changes go through :func:`glintmarkers.library.update_library`: locked, atomic, validated.
Bundled libraries can be listed and shown by name but not changed.
"""

from __future__ import annotations

import argparse

from glintmarkers.cli_support import print_json
from glintmarkers.errors import GlintError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "library",
        help="add, list, remove or show the layouts of a library",
        description="Manage a layout library: the file the runtime loads to recognise markers.",
    )
    actions = parser.add_subparsers(title="actions", metavar="ACTION")

    add = actions.add_parser("add", help="add layout files to a library (created when missing)")
    add.add_argument("layouts", nargs="+", metavar="LAYOUT.json")
    add.add_argument(
        "--id", type=int, dest="layout_id", help="the ID to give (one layout only; default: its own or the next free)"
    )
    _library_option(add)
    add.set_defaults(handler=run_add)

    listing = actions.add_parser("list", help="list a library's layouts")
    _library_option(listing)
    listing.add_argument("--json", action="store_true", help="print the library document")
    listing.set_defaults(handler=run_list)

    remove = actions.add_parser("remove", help="remove a layout by ID")
    remove.add_argument("layout_id", type=int, metavar="ID")
    _library_option(remove)
    remove.set_defaults(handler=run_remove)

    show = actions.add_parser("show", help="describe one layout by ID")
    show.add_argument("layout_id", type=int, metavar="ID")
    _library_option(show)
    show.add_argument("--json", action="store_true", help="print JSON instead of text")
    show.set_defaults(handler=run_show)


def _library_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--library", required=True, metavar="FILE|NAME", help="library file (or a bundled name, read-only)")


def _writable(name: str) -> str:
    from glintmarkers.bundled import is_bundled

    if is_bundled(name):
        raise GlintError(
            f"{name} is a bundled library and read-only; copy it first (glint-design show {name} --json > mine.json)"
        )
    return name


def run_add(args: argparse.Namespace) -> int:
    from pathlib import Path

    from glintmarkers.errors import LayoutError, UsageError
    from glintmarkers.fileio import check_outputs
    from glintmarkers.formats import read_layout
    from glintmarkers.library import update_library

    path = _writable(args.library)
    if args.layout_id is not None and len(args.layouts) != 1:
        raise UsageError("--id goes with a single layout file")
    check_outputs([("--library", path)], [("LAYOUT.json", file) for file in args.layouts])
    layouts = [read_layout(file) for file in args.layouts]
    if args.layout_id is not None:
        layouts = [layouts[0].with_id(args.layout_id)]
    existed = Path(path).exists()
    before = set()

    def add_all(library):
        before.update(library.ids)
        for file, layout in zip(args.layouts, layouts):
            try:
                library = library.with_layout(layout)
            except LayoutError as error:  # a conflict with what is there: the file is fine, the addition is not
                raise GlintError(f"cannot add {file} to {path}: {error}; nothing was added") from None
        return library

    updated = update_library(path, add_all, create=True, name=Path(path).stem)
    added = [layout for layout in updated if layout.id not in before]
    verb = "Added to" if existed else "Created"
    print(f"{verb} {path}: " + ", ".join(f"id {layout.id} ({layout.name or 'unnamed'}, code {layout.code})" for layout in added))
    return 0


def run_list(args: argparse.Namespace) -> int:
    from glintdesign.summary import describe_library
    from glintmarkers.bundled import open_library

    library = open_library(args.library)
    print_json(library.to_document()) if args.json else print(describe_library(library))
    return 0


def run_remove(args: argparse.Namespace) -> int:
    from glintmarkers.library import update_library

    path = _writable(args.library)
    update_library(path, lambda library: library.without(args.layout_id))
    print(f"Removed id {args.layout_id} from {path}")
    return 0


def run_show(args: argparse.Namespace) -> int:
    from glintdesign.summary import describe_layout, layout_summary
    from glintmarkers.bundled import open_library

    layout = open_library(args.library).get(args.layout_id)
    print_json(layout_summary(layout)) if args.json else print(describe_layout(layout))
    return 0
