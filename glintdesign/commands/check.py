"""``glint-design check``: will this marker be read? Pass / warn / fail per check, exit 3 on a failure."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    from glintdesign.commands.fabrication import add_material_argument, add_progress_arguments

    parser = subparsers.add_parser(
        "check",
        help="check a marker or library: code distance, geometry, anchor, resolvability at range, pose quality",
        description=(
            "Check a marker layout or a library (a file or a bundled name such as paper-3x3) against the optics "
            "of a rig (default: the paper's prototype): code distance and the effect of one missed or extra glint, "
            "gaps and symmetry, anchor brightness, glint separation and SNR at the far end of the range over yaw "
            "±45° and pitch ±30°, Cramér–Rao bounds and IPPE flips at near, middle and far, and the farthest "
            "distance at which every range check passes. Exit code 3 when a check fails."
        ),
    )
    parser.add_argument("target", metavar="marker.json|library.json|NAME", help="layout or library file, or a bundled library")
    parser.add_argument(
        "--rig", metavar="FILE", help="rig or camera calibration (OpenCV FileStorage YAML); default: the paper prototype"
    )
    parser.add_argument("--range", default="2m..4m", metavar="NEAR..FAR", help="working range (default 2m..4m)")
    parser.add_argument(
        "--glint-noise",
        type=float,
        default=0.2,
        metavar="PX",
        help="glint localisation noise for the pose bounds (default 0.2 px)",
    )
    sheeting = parser.add_mutually_exclusive_group()
    sheeting.add_argument(
        "--sheeting",
        default="diamond-grade",
        help="retroreflective sheeting: engineer, high-intensity, diamond-grade (default) or long-distance",
    )
    add_material_argument(sheeting)
    add_progress_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print the report as JSON instead of Markdown")
    parser.add_argument("-o", "--output", metavar="FILE", help="also write the report (Markdown, or JSON with --json)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing report file")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from glintdesign.checks import CheckSettings, run_checks
    from glintdesign.commands.fabrication import progress_printer
    from glintdesign.materials import material
    from glintdesign.selection import layouts_of
    from glintmarkers.errors import CheckFailed
    from glintmarkers.fileio import atomic_write_text
    from glintmarkers.optics import Rig
    from glintmarkers.units import parse_length_range

    near_mm, far_mm = parse_length_range(args.range, what="--range")
    markers = layouts_of(args.target)
    rig = Rig.from_yaml(args.rig) if args.rig else Rig.paper_prototype()
    sheeting = material(args.material).sheeting if args.material else args.sheeting
    settings = CheckSettings(
        rig=rig, near_m=near_mm / 1000.0, far_m=far_mm / 1000.0, glint_noise_px=args.glint_noise, sheeting=sheeting
    )
    progress = progress_printer(args, "check")
    try:
        report = run_checks(markers, settings, subject=str(args.target), progress=progress)
    finally:
        if progress is not None:
            progress.close()
    text = report.to_json() if args.json else report.to_markdown()
    if args.output:
        atomic_write_text(args.output, text if text.endswith("\n") else text + "\n", overwrite=args.force)
    print(text)
    if report.failed:
        raise CheckFailed(", ".join(f"{r.title.lower()}: {r.summary}" for r in report.failed))
    return 0
