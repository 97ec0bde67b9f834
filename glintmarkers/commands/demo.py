"""``glint-markers demo``: render a short Study-2-style clip, detect on it, score against the truth."""

from __future__ import annotations

import argparse
import sys

from glintmarkers.commands.evaluate import CONDITION_NAMES


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="render a short simulated clip, run the detector on it and score it (start here)",
        description=(
            "Render a Study-2-style clip (six 15 cm 3×3 markers 2 m away, the wearer fixating each in turn) with the "
            "built-in NIR eye simulator, run the detector on every frame, and write the overlay video, the per-frame "
            "JSON lines, the ground truth and a summary of gazed-ID accuracy against it."
        ),
    )
    parser.add_argument(
        "-o", "--output", default="glintmarkers-demo", metavar="DIR", help="output folder (default glintmarkers-demo)"
    )
    parser.add_argument(
        "--participant", type=int, default=0, metavar="N", help="simulated participant (0 = nominal eye; default 0)"
    )
    parser.add_argument("--seconds-per-target", type=float, default=2.0, metavar="S", help="fixation per marker, s (default 2)")
    parser.add_argument(
        "--settle", type=float, default=1.0, metavar="S", help="score frames this long after each target onset (default 1)"
    )
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="random seed of the scene and sensor noise (0 or more)")
    parser.add_argument(
        "--condition",
        choices=CONDITION_NAMES,
        default="clean",
        help="imaging condition: clean, realistic (noise, MJPEG, lashes, stray lights, blur, head and pupil motion) or hard",
    )
    parser.add_argument("--force", action="store_true", help="write into an existing, non-empty output folder")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from glintmarkers.cli_support import print_json
    from glintmarkers.errors import UsageError
    from glintmarkers.evaluation.demo import run_demo

    if not args.seconds_per_target > 0 or args.settle < 0 or args.settle >= args.seconds_per_target:
        raise UsageError("--seconds-per-target must be positive and --settle between 0 and it")
    if args.participant < 0:
        raise UsageError("--participant must be 0 or more")
    if args.seed < 0:
        raise UsageError("--seed must be 0 or more")
    summary = run_demo(
        Path(args.output),
        participant=args.participant,
        seconds_per_target=args.seconds_per_target,
        settle_s=args.settle,
        seed=args.seed,
        condition=args.condition,
        overwrite=args.force,
        progress=sys.stderr if sys.stderr.isatty() else None,
    )
    if args.json:
        print_json({key: value for key, value in summary.items() if key != "text"})
    else:
        print(summary["text"])
    return 0
