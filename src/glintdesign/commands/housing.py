"""``glint-design housing``: 3D-printable plates, tiles, pucks and window frames (STL, 3MF, STEP)."""

from __future__ import annotations

import argparse
import re

from glintmarkers.cli_support import length_arg, print_json
from glintmarkers.errors import UsageError

_PAIR = re.compile(r"^\s*([0-9.]+)\s*([a-z]*)\s*[x×]\s*([0-9.]+)\s*([a-z]*)\s*$", re.IGNORECASE)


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
    parser.add_argument("--bed", type=size_arg("--bed"), default=(220.0, 220.0), metavar="WxD", help="printer bed (default 220x220)")
    parser.add_argument("--style", choices=["plate", "pucks"], default="plate", help="one plate (tiled when larger than the bed) or one puck per patch")
    parser.add_argument("--mount", choices=["adhesive", "screws", "magnets"], default="adhesive", help="flat back (default), countersunk M3 at the corners, or disc magnets")
    parser.add_argument("--magnet", type=size_arg("--magnet"), default=(8.0, 2.0), metavar="DxT", help="disc magnet diameter × thickness (default 8x2)")
    parser.add_argument("--window", type=length_arg("--window"), metavar="T", help="also a frame for a clear IR-pass acrylic window of this thickness, e.g. 2mm")
    parser.add_argument("--thickness", type=length_arg("--thickness"), default=4.0, help="plate thickness (default 4mm)")
    parser.add_argument("--pocket-depth", type=length_arg("--pocket-depth"), default=0.6, help="patch pocket depth (default 0.6mm)")
    parser.add_argument("--clearance", type=length_arg("--clearance"), default=0.4, help="added to each patch diameter (default 0.4mm)")
    parser.add_argument("--margin", type=length_arg("--margin"), default=6.0, help="rim beyond the largest pocket (default 6mm)")
    parser.add_argument("--as-printed-pitch", type=length_arg("--as-printed-pitch"), metavar="P", help="the pitch measured on a test print; pockets are pre-scaled to correct it")
    parser.add_argument("--page", default="a4", help="paper of the placement template written with --style pucks (default a4)")
    parser.add_argument("--no-label", action="store_true", help="leave out the debossed ID and name")
    parser.add_argument("--preview", action="store_true", help="also write a shaded PNG preview of each part")
    parser.add_argument("--force", action="store_true", help="overwrite existing files")
    parser.add_argument("--json", action="store_true", help="print a JSON summary")
    parser.set_defaults(handler=run)


def size_arg(what: str):
    """An argparse ``type`` for ``WxD`` sizes: mm when bare (printer beds are quoted so), or with units."""
    from glintmarkers.units import parse_length

    def parse(text: str) -> tuple[float, float]:
        match = _PAIR.match(text)
        if not match:
            raise argparse.ArgumentTypeError(f"expected WxD such as 220x220 or 10x2mm, got {text!r}")
        a, unit_a, b, unit_b = match.groups()
        unit_a, unit_b = unit_a or unit_b or "mm", unit_b or "mm"
        try:
            return (parse_length(a + unit_a, what=what), parse_length(b + unit_b, what=what))
        except UsageError as error:
            raise argparse.ArgumentTypeError(str(error).removeprefix(f"{what}: ")) from None

    parse.__name__ = "size"
    return parse


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from glintmarkers.bundled import open_layouts
    from glintdesign.housing.export import parse_formats
    from glintdesign.housing.options import HousingOptions, MagnetSize, Mounting, Style
    from glintdesign.housing.tiling import Bed
    from glintdesign.selection import select_layouts

    formats = parse_formats(args.format)
    layouts = list(select_layouts(open_layouts(args.source), args.ids, args.source))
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

    from glintdesign.housing.plan import plan_housing

    plans = [plan_housing(layout, options, bed, Style(args.style)) for layout in layouts]
    if not args.force:
        _refuse_existing(plans, folder, formats, args.preview)
    folder.mkdir(parents=True, exist_ok=True)

    from glintdesign.housing.build import build_plan

    summaries = [_write(build_plan(plan), folder, formats, args) for plan in plans]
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


def _refuse_existing(plans, folder, formats, preview: bool) -> None:
    """Fail before building anything when an output file exists (no --force)."""
    from glintmarkers.errors import GlintError
    from glintdesign.housing.export import file_stem, part_paths
    from glintdesign.housing.options import Style

    for plan in plans:
        stem, names = file_stem(plan.layout), [part.name for part in plan.parts]
        planned = part_paths(folder, stem, names, formats) + ([folder / f"{stem}-{n}.png" for n in names] if preview else [])
        if plan.style is Style.PUCKS:
            planned.append(_placement_path(folder, stem))
        existing = [p for p in planned if p.exists()]
        if existing:
            raise GlintError(f"{existing[0]}: already exists; use --force to overwrite it")


def _write(housing, folder, formats, args) -> dict:
    """Write every part of ``housing``; its JSON summary."""
    from glintmarkers.fileio import atomic_write_bytes
    from glintdesign.housing.export import file_stem, write_part

    stem = file_stem(housing.layout)
    parts = []
    for part in housing.parts:
        files = [str(p) for p in write_part(part.solid, folder, stem, part.name, formats, overwrite=args.force)]
        if args.preview:
            from glintdesign.housing.export import indexed_mesh, stl_bytes
            from glintdesign.housing.render import render_png

            png = folder / f"{stem}-{part.name}.png"
            floor = housing.plate.thickness - housing.plate.options.pocket_depth
            atomic_write_bytes(png, render_png(*indexed_mesh(stl_bytes(part.solid)), highlight_z=floor), overwrite=args.force)
            files.append(str(png))
        (x0, y0, z0), (x1, y1, z1) = part.bounds
        parts.append({"name": f"{stem}-{part.name}", "size_mm": [x1 - x0, y1 - y0, z1 - z0], "pockets": len(part.pockets), "files": files})
    layout = housing.layout
    if housing.style.value == "pucks":
        from glintdesign.export import write_placement_template

        template = write_placement_template(layout, _placement_path(folder, stem), page=args.page, overwrite=args.force)
        parts.append({"name": f"{stem}-placement", "size_mm": None, "pockets": 0, "files": [str(p) for p in template]})
    return {"id": layout.id, "name": layout.name, "style": housing.style.value, "parts": parts, "notes": list(housing.notes)}


def _placement_path(folder, stem: str):
    """Where the pucks' paper placement template goes."""
    return folder / f"{stem}-placement.pdf"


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
