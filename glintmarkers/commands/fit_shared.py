"""``glint-markers fit-shared``: fit the paper's shared calibration parts across several users."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "fit-shared",
        help="fit the shared calibration model (α of pitch, the distance curve f) from several users' recordings",
        description=(
            "Run the detector over every RECORDING, pair it with its known marker poses and fit the parts of the paper's "
            "calibration shared across users: the pitch scale α and the distance curve f (an isotonic regression blended "
            "with a weighted linear term). Recordings are grouped by user (--users, else the renderer truth's participant, "
            "else one user per recording); each user's first recording calibrates their orientation, the first 5 s of "
            "each their distance. Prints the residuals; writes shared-model.json. See docs/calibration.md."
        ),
    )
    from glintmarkers.commands.calibrate import add_recording_arguments

    add_recording_arguments(parser)
    parser.add_argument(
        "--users", metavar="LIST", help="comma list naming the user of each RECORDING, in order (recordings of one user group)"
    )
    parser.add_argument("--name", default="shared", help="a name stored in the model and in user files fitted with it")
    parser.add_argument("-o", "--output", required=True, metavar="SHARED.json", help="the shared model to write")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output file")
    parser.add_argument("--json", action="store_true", help="print the fit report as JSON")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace
    from pathlib import Path

    from glintmarkers.calibrate import fit_shared
    from glintmarkers.cli_support import print_json
    from glintmarkers.commands.calibrate import load_recordings
    from glintmarkers.errors import GlintError, UsageError
    from glintmarkers.pipeline.calibration import save_shared_model

    output = Path(args.output)
    if output.exists() and not args.force:
        raise GlintError(f"{output}: already exists; use --force to overwrite it")
    names = None
    if args.users:
        names = [u.strip() for u in args.users.split(",")]
        if len(names) != len(args.recordings) or not all(names):
            raise UsageError(f"--users: give one name per RECORDING ({len(args.recordings)}), got {args.users!r}")
    library, model, params, recordings = load_recordings(args, orientation_first=False)
    users: dict[str, list] = {}
    for k, recording in enumerate(recordings):
        participant = recording.truth.participant
        user = names[k] if names else (f"participant {participant}" if participant is not None else recording.name)
        first = user not in users
        users.setdefault(user, []).append(replace(recording, calibrates_orientation=first))
    if len(users) < 2:
        raise UsageError("fit-shared needs recordings of at least two users (see --users)")
    shared = fit_shared(users, library=library, model=model, name=args.name, params=params.pose)
    save_shared_model(shared, output, overwrite=args.force)
    if args.json:
        print_json({"output": str(output), **shared.to_dict()})
        return 0
    fit = shared.fit
    print(
        f"Fitted the shared model {shared.name!r} on {len(users)} users, {fit['frames']} frames: α = {shared.pitch_scale:.4f} "
        f"(pitch residual {fit['pitch_scale_residual_deg']:.2f}°), distance curve with {len(shared.distance_curve.x)} isotonic knots "
        f"and linear weight {shared.distance_curve.weight:g} (distance residual {fit['distance_residual_m']:.4f} m)"
    )
    print(f"Wrote {output}")
    return 0
