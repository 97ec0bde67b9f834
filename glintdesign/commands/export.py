"""``glint-design export``: true-scale cutting and placement templates as PDF, SVG and DXF."""

from __future__ import annotations

import argparse

from glintmarkers.cli_support import print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    from glintdesign.commands.fabrication import add_page_arguments, add_progress_arguments

    parser = subparsers.add_parser(
        "export",
        help="write true-scale cutting and placement templates (PDF, SVG, DXF)",
        description=(
            "For every marker of a layout or library file (or a bundled library such as paper-3x3), write a "
            "cutting template (one cut circle per patch, at its place in the layout) and a placement template "
            "(a paper jig with crosshairs, the anchor highlighted, an up arrow and the span), and with --assembly "
            "an assembly page (steps, orientation, what to measure). PDF pages carry a 100 mm ruler and a 1-inch "
            "square: print at 100 % / actual size. Markers larger than the page are tiled with registration "
            "crosses; the cricut SVG profile lays cutting templates on the mat's usable area. Nothing is written "
            "unless every file can be."
        ),
    )
    parser.add_argument("input", help="marker.json, library.json or a bundled library name")
    parser.add_argument("--format", default="pdf", help="comma-separated: pdf, svg, dxf (default pdf)")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder (created when missing)")
    add_page_arguments(parser)
    parser.add_argument("--ids", help="only these layout IDs, e.g. 0-5,9")
    parser.add_argument("--assembly", action="store_true", help="also an assembly page per marker")
    parser.add_argument("--preview", action="store_true", help="also a PNG preview of every page")
    add_progress_arguments(parser)
    parser.add_argument("--force", action="store_true", help="overwrite existing files")
    parser.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
    parser.set_defaults(handler=run)


def _inputs(source: str) -> list[tuple[str, str]]:
    """The input file (a bundled name is no file): no output may be it."""
    from glintmarkers.bundled import is_bundled

    return [] if is_bundled(source) else [("INPUT", source)]


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from glintdesign.commands.fabrication import material_and_kerf, pages, progress_printer
    from glintdesign.export import TemplateOptions, check_formats, export_files
    from glintdesign.export.output import write_files
    from glintdesign.selection import layouts_of, select_layouts
    from glintmarkers.errors import GlintError

    formats = check_formats(args.format.split(","))
    page, svg_page, render = pages(args, svg="svg" in formats)
    preset, kerf = material_and_kerf(args)
    template = TemplateOptions(page, kerf=kerf)
    layouts = select_layouts(layouts_of(args.input), args.ids, args.input)
    folder = Path(args.output)
    if folder.exists() and not folder.is_dir():
        raise GlintError(f"{folder}: exists and is not a folder")
    kinds = ("cut", "placement", "assembly") if args.assembly else ("cut", "placement")
    progress = progress_printer(args, "export")
    try:
        files = export_files(
            layouts,
            folder,
            formats,
            template,
            render,
            svg_page=svg_page,
            kinds=kinds,
            material=preset.name if preset else "",
            preview=args.preview,
            progress=progress,
        )
    finally:
        if progress is not None:
            progress.close()
    written = write_files(files, overwrite=args.force, inputs=_inputs(args.input))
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
        if "svg" in formats and args.svg_profile == "cricut":
            print(
                "Design Space: select the whole upload and Attach it, or it re-arranges the circles; set the draw layer to Draw."
            )
    return 0
