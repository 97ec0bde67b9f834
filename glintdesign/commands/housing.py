"""``glint-design housing``: 3D-printable plates, tiles, pucks and window frames (STL, 3MF, STEP)."""

from __future__ import annotations

import argparse

from glintmarkers.cli_support import length_arg, print_json, size_arg
from glintmarkers.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "housing",
        help="3D-printable housings (plate, tiles or pucks) as STL, 3MF and STEP",
        description=(
            "Design a printable backing plate for each marker: a pocket per patch (diameter + clearance), "
            "an orientation notch in the top edge, the ID and name debossed, chamfered top edges and a flat "
            "bed side. Plates larger than the printer bed are cut into tiles with alignment pins; --style pucks "
            "makes one puck per patch instead. build123d is loaded only by this command."
        ),
        epilog="WxD sizes (--bed, --magnet) are in mm unless a unit follows: 220x220, 10x2, 22cmx22cm.",
    )
    parser.add_argument("source", metavar="LAYOUT|LIBRARY", help="a layout or library file, or a bundled library name")
    parser.add_argument("--ids", help="which library IDs, e.g. 0-5,9 (default: every layout)")
    parser.add_argument("--format", default="stl", help="comma-separated: stl, 3mf, step (default stl)")
    parser.add_argument("-o", "--output", default=".", metavar="DIR", help="output folder, created if missing (default .)")
    parser.add_argument(
        "--bed",
        type=size_arg("--bed", bare_unit="mm"),
        default=(220.0, 220.0),
        metavar="WxD",
        help="printer bed (default 220x220)",
    )
    parser.add_argument(
        "--style",
        choices=["plate", "pucks"],
        default="plate",
        help="one plate (tiled when larger than the bed) or one puck per patch",
    )
    parser.add_argument(
        "--mount",
        choices=["adhesive", "screws", "magnets"],
        default="adhesive",
        help="flat back (default), countersunk M3 at the corners, or disc magnets",
    )
    parser.add_argument(
        "--magnet",
        type=size_arg("--magnet", bare_unit="mm"),
        default=(8.0, 2.0),
        metavar="DxT",
        help="disc magnet diameter × thickness (default 8x2)",
    )
    parser.add_argument(
        "--window",
        type=length_arg("--window"),
        metavar="T",
        help="also a frame for a clear IR-pass acrylic window of this thickness, e.g. 2mm",
    )
    parser.add_argument("--thickness", type=length_arg("--thickness"), default=4.0, help="plate thickness (default 4mm)")
    parser.add_argument(
        "--pocket-depth", type=length_arg("--pocket-depth"), default=0.6, help="patch pocket depth (default 0.6mm)"
    )
    parser.add_argument(
        "--clearance",
        type=length_arg("--clearance", allow_zero=True),
        default=0.4,
        help="added to each patch diameter (default 0.4mm)",
    )
    parser.add_argument("--margin", type=length_arg("--margin"), default=6.0, help="rim beyond the largest pocket (default 6mm)")
    parser.add_argument(
        "--as-printed-pitch",
        type=length_arg("--as-printed-pitch"),
        metavar="P",
        help="the pitch measured on a test print; pockets are pre-scaled to correct it",
    )
    parser.add_argument("--page", default="a4", help="paper of the placement template written with --style pucks (default a4)")
    parser.add_argument("--no-label", action="store_true", help="leave out the debossed ID and name")
    parser.add_argument("--preview", action="store_true", help="also write a shaded PNG preview of each part")
    parser.add_argument("--force", action="store_true", help="overwrite existing files")
    parser.add_argument("--json", action="store_true", help="print a JSON summary")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Check every input and output, build and encode every part in memory, then write all files."""
    from pathlib import Path

    from glintdesign.export import page_format
    from glintdesign.export.frame import content_area
    from glintdesign.export.output import check_targets, write_files
    from glintdesign.housing.export import parse_formats
    from glintdesign.housing.options import HousingOptions, MagnetSize, Mounting, Style
    from glintdesign.housing.plan import plan_housing
    from glintdesign.housing.tiling import Bed
    from glintdesign.selection import layouts_of, select_layouts
    from glintmarkers.errors import GlintError

    formats = parse_formats(args.format)
    style = Style(args.style)
    page = page_format(args.page)
    content_area(page)  # a page too small for the placement template fails here, not after the build
    layouts = list(select_layouts(layouts_of(args.source), args.ids, args.source))
    if args.as_printed_pitch is not None:
        _check_as_printed(layouts, args.as_printed_pitch)
    options = HousingOptions(
        thickness=args.thickness,
        pocket_depth=args.pocket_depth,
        clearance=args.clearance,
        margin=args.margin,
        mounting=Mounting(args.mount),
        magnet=MagnetSize(*args.magnet),
        as_printed_pitch=args.as_printed_pitch,
        label=not args.no_label,
        window_thickness=args.window,
    )
    bed = Bed(*args.bed)
    folder = Path(args.output)
    if folder.exists() and not folder.is_dir():
        raise GlintError(f"{folder}: exists and is not a folder")
    plans = [plan_housing(layout, options, bed, style) for layout in layouts]
    check_targets([path for plan in plans for path in _planned_paths(plan, folder, formats, args.preview)], overwrite=args.force)

    from glintdesign.housing.build import build_plan

    encoded = [_encode(build_plan(plan), folder, formats, page, args.preview) for plan in plans]
    folder.mkdir(parents=True, exist_ok=True)
    write_files([planned for files, _ in encoded for planned in files], overwrite=args.force)
    summaries = [summary for _, summary in encoded]
    if args.json:
        print_json({"housings": summaries})
    else:
        for summary in summaries:
            for part in summary["parts"]:
                if part["size_mm"] is None:
                    print(f"{part['name']}: {', '.join(part['files'])}")
                    continue
                w, d, h = part["size_mm"]
                print(f"{part['name']}: {w:.1f}×{d:.1f}×{h:.1f} mm, {part['pockets']} pockets → {', '.join(part['files'])}")
            for note in summary["notes"]:
                print(f"  note: {note}")
    return 0


def _planned_paths(plan, folder, formats, preview: bool) -> list:
    """Every file the housing of ``plan`` is written to, in the order :func:`_encode` renders them."""
    from glintdesign.housing.options import Style
    from glintdesign.naming import marker_stem

    stem = marker_stem(plan.layout)
    paths = []
    for part in plan.parts:
        paths += [_part_path(folder, stem, part.name, fmt.value) for fmt in formats]
        paths += [_part_path(folder, stem, part.name, "png")] if preview else []
    if plan.style is Style.PUCKS:
        paths.append(_part_path(folder, stem, "placement", "pdf"))
    return paths


def _encode(housing, folder, formats, page, preview: bool) -> tuple[list, dict]:
    """Every file of ``housing`` rendered in memory (``PlannedFile``), and its JSON summary."""
    from glintdesign.export import RenderOptions, TemplateOptions, placement_template
    from glintdesign.export.output import PlannedFile, render_document
    from glintdesign.housing.export import encode_part
    from glintdesign.housing.options import Style
    from glintdesign.naming import marker_stem

    stem = marker_stem(housing.layout)
    files, parts = [], []
    for part in housing.parts:
        data = encode_part(part.solid, formats, f"{stem}-{part.name}")
        planned = [PlannedFile(_part_path(folder, stem, part.name, fmt.value), data[fmt]) for fmt in formats]
        if preview:
            from glintdesign.housing.export import indexed_mesh, stl_bytes
            from glintdesign.housing.render import render_png

            floor = housing.plate.thickness - housing.plate.options.pocket_depth
            png = render_png(*indexed_mesh(stl_bytes(part.solid)), highlight_z=floor)
            planned.append(PlannedFile(_part_path(folder, stem, part.name, "png"), png))
        files += planned
        (x0, y0, z0), (x1, y1, z1) = part.bounds
        size = [x1 - x0, y1 - y0, z1 - z0]
        parts.append(
            {
                "name": f"{stem}-{part.name}",
                "size_mm": size,
                "pockets": len(part.pockets),
                "files": [str(f.path) for f in planned],
            }
        )
    if housing.style is Style.PUCKS:
        jig = placement_template(housing.layout, TemplateOptions(page))
        template = render_document(jig, _part_path(folder, stem, "placement", "pdf").with_suffix(""), "pdf", RenderOptions())
        files += template
        parts.append({"name": f"{stem}-placement", "size_mm": None, "pockets": 0, "files": [str(f.path) for f in template]})
    layout = housing.layout
    summary = {"id": layout.id, "name": layout.name, "style": housing.style.value, "parts": parts, "notes": list(housing.notes)}
    return files, summary


def _part_path(folder, stem: str, part: str, suffix: str):
    """``<folder>/<stem>-<part>.<suffix>``: where one part (or the pucks' placement template) goes."""
    return folder / f"{stem}-{part}.{suffix}"


def _check_as_printed(layouts, measured: float) -> None:
    pitches = {round(layout.pitch, 6) for layout in layouts}
    if len(pitches) > 1:
        raise UsageError("--as-printed-pitch corrects one pitch; the selected layouts have several (pick them with --ids)")
    pitch = layouts[0].pitch
    if abs(measured / pitch - 1.0) > 0.05:
        raise UsageError(
            f"--as-printed-pitch {measured:g} mm is {abs(measured / pitch - 1) * 100:.0f} % off the {pitch:g} mm pitch; "
            f"measure the centre distance of two adjacent pockets on the test print"
        )
