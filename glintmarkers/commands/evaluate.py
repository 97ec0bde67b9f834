"""``glint-markers evaluate``: the paper's three studies in simulation, scored and reported."""

from __future__ import annotations

import argparse
import sys

#: Kept here so ``--help`` imports nothing heavy (``glintmarkers.sim.realism.CONDITIONS`` has them).
CONDITION_NAMES = ("clean", "realistic", "hard")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "evaluate",
        help="reproduce the paper's studies in simulation and write a report",
        description=(
            "Render each simulated participant's recordings of the paper's Study 1 (orientation and distance), "
            "Study 2 (object identification) and Study 3 (peripheral markers), run the detector on them, calibrate "
            "and score them by the paper's protocol, and write report/index.md (every table beside the paper's "
            "figure), summary.json, frames.csv (one row per frame, with the stage that failed), PNG plots (with the "
            "plots extra) and a gallery frame per condition. Recordings are cached by content hash."
        ),
    )
    parser.add_argument("--study", default="all", choices=("1", "2", "3", "all"), help="which study (default all)")
    parser.add_argument(
        "--participants",
        type=int,
        metavar="N",
        help="simulated participants per study (default 10; Study 3 at most 6, as the paper; --quick: 2)",
    )
    parser.add_argument("--jobs", type=int, default=1, metavar="J", help="worker processes (default 1)")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="2 participants, 2 s board recordings, one Study 2 sweep of 4 s fixations: minutes, not hours",
    )
    parser.add_argument(
        "--seconds", type=float, metavar="S", help="length of each Study 1/3 recording (default 60, the paper's; --quick 2)"
    )
    parser.add_argument(
        "--conditions",
        default="realistic",
        metavar="NAMES",
        help="imaging conditions, comma-separated: " + ", ".join(CONDITION_NAMES) + " (default realistic)",
    )
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="seed of every recording (default 0)")
    parser.add_argument(
        "--cache", metavar="DIR", help="cache folder (default $GLINTMARKERS_CACHE or ~/.cache/glintmarkers/evaluate)"
    )
    parser.add_argument("--no-cache", action="store_true", help="render everything, store nothing")
    parser.add_argument(
        "--recordings", action="store_true", help="also write each recording's results.jsonl and truth.jsonl (for score)"
    )
    parser.add_argument("-o", "--output", default="report", metavar="DIR", help="report folder (default report/)")
    parser.add_argument("--force", action="store_true", help="write into an existing, non-empty report folder")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from glintmarkers.errors import UsageError
    from glintmarkers.evaluation.calibrate import PaperCalibrator
    from glintmarkers.evaluation.harness import default_cache, evaluate
    from glintmarkers.evaluation.studies import QUICK, STUDIES, Protocol

    conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
    unknown = [c for c in conditions if c not in CONDITION_NAMES]
    if unknown or not conditions:
        raise UsageError(f"--conditions: expected names among {', '.join(CONDITION_NAMES)}, got {args.conditions!r}")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be 1 or more, got {args.jobs}")
    if args.seed < 0:
        raise UsageError(f"--seed must be 0 or more, got {args.seed}")
    protocol = QUICK if args.quick else Protocol()
    if args.participants is not None:
        if args.participants < 1:
            raise UsageError(f"--participants must be 1 or more, got {args.participants}")
        protocol = replace(protocol, participants=args.participants, study3_participants=min(args.participants, 6))
    if args.seconds is not None:
        if not args.seconds > protocol.orientation_calibration_s + protocol.orientation_skip_s:
            raise UsageError(
                f"--seconds must exceed the calibration prefix ({protocol.orientation_calibration_s + protocol.orientation_skip_s:g} s)"
            )
        protocol = replace(protocol, session_s=args.seconds)
    protocol = replace(protocol, seed=args.seed)
    cache = None if args.no_cache else (args.cache or default_cache())
    summary = evaluate(
        args.output,
        studies=STUDIES if args.study == "all" else (args.study,),
        conditions=conditions,
        protocol=protocol,
        jobs=args.jobs,
        cache=cache,
        calibrator=PaperCalibrator(),
        recordings=args.recordings,
        overwrite=args.force,
        command=_command(args),
        progress=None if args.no_progress else sys.stderr,
    )
    print(
        f"{summary['recordings']} recordings, {summary['frames']} frames ({summary['cached_recordings']} recordings from the cache) "
        f"in {summary['wall_s']:.0f} s → {args.output}/index.md"
    )
    for key, entry in summary["scores"].items():
        if "2" in entry:
            pf, voted = entry["2"]["pooled"]["per_frame"], entry["2"]["pooled"]["voted_5"]
            print(
                f"  {key}: Study 2 gazed ID {100 * (pf['accuracy'] or 0):.1f}% per frame, {100 * (voted['accuracy'] or 0):.1f}% voted"
            )
        for study in ("1", "3"):
            if study in entry:
                det = entry[study]["detection"]
                reported = sum(d["reported"] for d in det.values())
                readable = sum(d["readable_frames"] for d in det.values())
                print(f"  {key}: Study {study} board reported in {reported}/{readable} readable frames")
    return 0


def _command(args: argparse.Namespace) -> str:
    """The command line that reproduces this run (its output folder aside)."""
    parts = ["glint-markers evaluate", f"--study {args.study}"]
    if args.quick:
        parts.append("--quick")
    for flag, value in (("--participants", args.participants), ("--seconds", args.seconds), ("--jobs", args.jobs)):
        if value is not None:
            parts.append(f"{flag} {value:g}" if isinstance(value, float) else f"{flag} {value}")
    parts.append(f"--conditions {args.conditions}")
    if args.seed:
        parts.append(f"--seed {args.seed}")
    return " ".join(parts + [f"-o {args.output}"])
