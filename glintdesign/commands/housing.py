"""``glint-design housing``: 3D-printable plates, tiles, pucks and window frames (STL, 3MF, STEP).

A thin shell over :func:`glintdesign.housing.files.write_housings`, which scripts call too.
"""

from __future__ import annotations

import argparse

from glintmarkers.cli_support import length_arg, print_json, size_arg


def register(subparsers: argparse._SubParsersAction) -> None:
    from glintdesign.commands.fabrication import add_material_argument, add_progress_arguments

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
        "--pocket-depth",
        type=length_arg("--pocket-depth"),
        help="patch pocket depth (default 0.6mm; with --material: its thickness in whole layers)",
    )
    parser.add_argument(
        "--clearance",
        type=length_arg("--clearance", allow_zero=True),
        help="added to each patch diameter (default 0.4mm; with --material: 0.2mm + its edge allowance)",
    )
    parser.add_argument(
        "--layer-height",
        type=length_arg("--layer-height"),
        default=0.2,
        help="the print's layer height: tile pins get 1.5 layers of vertical clearance (default 0.2mm)",
    )
    add_material_argument(parser)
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
    add_progress_arguments(parser)
    parser.add_argument("--force", action="store_true", help="overwrite existing files")
    parser.add_argument("--json", action="store_true", help="print a JSON summary")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Read the options, call :func:`glintdesign.housing.files.write_housings`, print what it wrote."""
    from glintdesign.commands.fabrication import progress_printer
    from glintdesign.housing.files import write_housings
    from glintdesign.housing.options import HousingOptions, MagnetSize, Mounting, Style
    from glintdesign.housing.tiling import Bed
    from glintdesign.selection import layouts_of, select_layouts

    layouts = select_layouts(layouts_of(args.source), args.ids, args.source)
    options = _options(args, HousingOptions, MagnetSize, Mounting)
    progress = progress_printer(args, "housing")
    try:
        summaries = write_housings(
            layouts,
            args.output,
            options=options,
            bed=Bed(*args.bed),
            style=Style(args.style),
            formats=args.format,
            page=args.page,
            preview=args.preview,
            overwrite=args.force,
            progress=progress,
        )
    finally:
        if progress is not None:
            progress.close()
    if args.json:
        print_json({"housings": [summary.to_dict() for summary in summaries]})
        return 0
    for summary in summaries:
        for part in summary.parts:
            files = ", ".join(str(f) for f in part.files)
            if part.size_mm is None:
                print(f"{part.name}: {files}")
                continue
            w, d, h = part.size_mm
            print(f"{part.name}: {w:.1f}×{d:.1f}×{h:.1f} mm, {part.pockets} pockets → {files}")
        for note in summary.notes:
            print(f"  note: {note}")
    return 0


def _options(args: argparse.Namespace, HousingOptions, MagnetSize, Mounting):
    """The housing options the flags give; ``--material`` derives pocket depth and clearance unless given."""
    given = {
        "thickness": args.thickness,
        "margin": args.margin,
        "mounting": Mounting(args.mount),
        "magnet": MagnetSize(*args.magnet),
        "as_printed_pitch": args.as_printed_pitch,
        "label": not args.no_label,
        "window_thickness": args.window,
        "layer_height": args.layer_height,
    }
    if args.pocket_depth is not None:
        given["pocket_depth"] = args.pocket_depth
    if args.clearance is not None:
        given["clearance"] = args.clearance
    if args.material:
        return HousingOptions.for_material(args.material, **given)
    return HousingOptions(**given)
