"""``glint-markers calibrate``: fit one user's calibration from recordings with known marker poses."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "calibrate",
        help="fit a user's calibration (gaze offset, orientation, distance, eye model) from recordings with known poses",
        description=(
            "Run the detector over each RECORDING, pair its frames with the known marker poses (--truth) and fit the "
            "user's calibration: the gaze offset, the paper's orientation and distance correction of 'planar' poses "
            "(with a shared model: --shared, default the bundled one) and the eye model of 'cornea' poses. Frames: the "
            "paper's prefix protocol (orientation from the first 10 s of the first RECORDING, distance from the first "
            "5 s of each), or --seconds START:END of every recording. Prints each part's residuals; writes user.json. "
            "See docs/calibration.md."
        ),
    )
    add_recording_arguments(parser)
    parser.add_argument("--user", required=True, metavar="NAME", help="the user's name, stored in the file")
    parser.add_argument("--shared", metavar="FILE", help="shared model (shared-model.json); default: the bundled one")
    parser.add_argument(
        "--seconds",
        metavar="START:END",
        help="calibrate on this window (seconds from each recording's start) instead of the paper's prefix protocol",
    )
    parser.add_argument(
        "--parts",
        default="gaze,planar,cornea",
        metavar="LIST",
        help="which parts to fit: a comma list of gaze, planar, cornea (default all)",
    )
    parser.add_argument("-o", "--output", required=True, metavar="USER.json", help="the calibration file to write")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output file")
    parser.add_argument("--json", action="store_true", help="print the fit report as JSON")
    parser.set_defaults(handler=run)


def add_recording_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments ``calibrate`` and ``fit-shared`` share: recordings, truth, library, camera, pose."""
    parser.add_argument(
        "recordings",
        nargs="+",
        metavar="RECORDING",
        help="a video file, a folder of images, or a folder written by 'glint-markers simulate' (its truth and rig are used)",
    )
    parser.add_argument(
        "--truth",
        action="append",
        metavar="TRUTH",
        help="known marker poses for each RECORDING, in order: the renderer's truth.jsonl or a CSV (docs/calibration.md)",
    )
    parser.add_argument(
        "--library",
        default="paper-board-4x4",
        metavar="FILE|NAME",
        help="layout library of the markers in the recordings (default paper-board-4x4, the evaluation board)",
    )
    parser.add_argument(
        "--camera",
        metavar="RIG.yaml",
        help="eye-camera calibration or rig file (OpenCV YAML; a rig.yaml adds the camera's placement and the nominal eye)",
    )
    parser.add_argument("--pose", choices=("planar", "cornea"), help="pose method of the detector run (default: the detector's)")
    parser.add_argument("--params", metavar="PARAMS.json", help="detector settings (glint-markers params -o FILE)")
    parser.add_argument("--fps", type=float, default=15.0, help="frame rate of an image folder (default 15)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from glintmarkers.calibrate import PARTS, Protocol, fit_user
    from glintmarkers.cli_support import print_json
    from glintmarkers.errors import GlintError, UsageError
    from glintmarkers.pipeline.calibration import load_shared_model, save_calibration

    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    bad = [p for p in parts if p not in PARTS]
    if bad or not parts:
        raise UsageError(f"--parts: expected a comma list of {', '.join(PARTS)}, got {args.parts!r}")
    protocol = parse_seconds(args.seconds) if args.seconds else Protocol.paper()
    output = Path(args.output)
    if output.exists() and not args.force:
        raise GlintError(f"{output}: already exists; use --force to overwrite it")
    shared = load_shared_model(args.shared) if args.shared else None
    library, model, params, recordings = load_recordings(args, orientation_first=True)
    try:
        calibration, report = fit_user(
            recordings,
            library=library,
            model=model,
            shared=shared,
            protocol=protocol,
            user=args.user,
            params=params.pose,
            parts=parts,
        )
    except GlintError as error:
        raise GlintError(f"calibration of {args.user!r}: {error}") from None
    save_calibration(calibration, output, overwrite=args.force)
    if args.json:
        print_json({"output": str(output), **report})
    else:
        print(describe_fit(args.user, recordings, protocol, report, calibration))
        print(f"Wrote {output}")
    return 0


def parse_seconds(text: str):
    """``START:END`` seconds as a :class:`~glintmarkers.calibrate.Protocol` window."""
    from glintmarkers.calibrate import Protocol
    from glintmarkers.errors import UsageError

    try:
        start, end = (float(v) for v in text.split(":"))
        return Protocol.window(start, end)
    except (ValueError, TypeError):
        raise UsageError(f"--seconds: expected START:END in seconds with 0 ≤ START < END, got {text!r}") from None
    except Exception as error:
        raise UsageError(f"--seconds: {error}") from None


def load_recordings(args: argparse.Namespace, *, orientation_first: bool):
    """Library, nominal eye model, detector settings and the detected recordings named on the command line."""
    from dataclasses import replace

    from glintmarkers.bundled import open_library
    from glintmarkers.calibrate.recordings import detect_recording, recording_files
    from glintmarkers.calibrate.truth import read_truth_file
    from glintmarkers.errors import UsageError
    from glintmarkers.optics import Rig
    from glintmarkers.params import load_params
    from glintmarkers.pipeline.detector import DetectorParams

    if not 0 < args.fps < float("inf"):
        raise UsageError(f"--fps must be a positive number, got {args.fps:g}")
    library = open_library(args.library)
    params = DetectorParams() if args.params is None else load_params(DetectorParams, args.params)
    if args.pose:
        params = replace(params, pose=replace(params.pose, method=args.pose))
    truths = args.truth or []
    if truths and len(truths) != len(args.recordings):
        raise UsageError(f"--truth: give one per RECORDING ({len(args.recordings)}), got {len(truths)}")
    recordings, model = [], None
    for k, spec in enumerate(args.recordings):
        frames, truth_path, rig_path = recording_files(spec)
        truth_path = truths[k] if truths else truth_path
        if truth_path is None:
            raise UsageError(f"{spec}: no truth for this recording; give --truth TRUTH (truth.jsonl or a CSV of marker poses)")
        camera_file = args.camera or rig_path
        truth = read_truth_file(truth_path)
        print(f"detecting {spec} ...", file=sys.stderr, flush=True)
        recording, nominal = detect_recording(
            frames,
            truth,
            library=library,
            rig=Rig.from_yaml(camera_file) if camera_file else None,
            params=params,
            fps=args.fps,
            name=str(spec),
            calibrates_orientation=orientation_first and k == 0,
            progress=sys.stderr if sys.stderr.isatty() else None,
        )
        recordings.append(recording)
        model = model or nominal
    return library, model, params, recordings


def describe_fit(user: str, recordings, protocol, report: dict, calibration) -> str:
    """A human summary of a user fit: frames used and each part's residuals."""
    lines = [f"Calibrated {user!r} from {len(recordings)} recording(s); {_protocol_text(protocol, recordings)}"]
    gaze = report.get("gaze")
    if gaze is not None:
        if calibration.gaze_offset_px is None:
            lines.append("  gaze offset: not fitted (no frame with a known fixation: a 'gazed' column or renderer truth)")
        else:
            dx, dy = calibration.gaze_offset_px
            lines.append(
                f"  gaze offset: ({dx:+.1f}, {dy:+.1f}) px from {gaze['frames']} frames (median spread {gaze['median_spread_px']:.2f} px)"
            )
    planar = report.get("planar")
    if planar is not None:
        rot = planar.get("rotation_correction")
        if rot:
            lines.append(
                f"  planar orientation: rotation correction from {rot['frames']} frames ({rot['inliers']} inliers), residual "
                f"median {rot['residual_deg_median']:.2f}°; pitch offset {calibration.pitch_offset_deg:+.2f}° with α = "
                f"{calibration.pitch_scale:.3f} (shared), residual {planar['pitch_residual_deg']:.2f}°"
            )
        else:
            lines.append("  planar orientation: not fitted (no orientation calibration frame with a planar pose)")
        dist = planar.get("distance")
        if dist:
            lines.append(
                f"  planar distance: scale s_u = {calibration.distance_scale:.4f}, offset b_u = {calibration.distance_offset_m:+.4f} m "
                f"from {dist['frames']} frames, residual {dist['residual_m']:.4f} m"
            )
        else:
            lines.append("  planar distance: not fitted (no distance calibration frame)")
    cornea = report.get("cornea")
    if cornea is not None:
        kept = cornea.get("residual_rotation_deg")
        residual = "not needed" if kept is None else f"kept, {kept:.2f}°"
        lines.append(
            f"  cornea model: radius {cornea['cornea_radius_mm']:.3f} mm, asphericity {cornea['asphericity']:+.3f}, kappa "
            f"({cornea['kappa_deg'][0]:+.2f}°, {cornea['kappa_deg'][1]:+.2f}°), rotation centre moved "
            f"{_norm(cornea['rotation_centre_shift_mm']):.2f} mm (± {cornea['rotation_centre_sd_mm']:.3f}), head axes turned "
            f"{cornea['head_axes_turn_deg']:.2f}°; glints {cornea['rms_px_before']:.3f} → {cornea['rms_px_after']:.3f} px RMS over "
            f"{cornea['frames']} frames ({cornea['frames_dropped']} left out: glints far off the model); residual rotation "
            f"{residual} (held-out {cornea.get('held_out_error_deg', float('nan')):.2f}° → "
            f"{cornea.get('held_out_error_with_residual_deg', float('nan')):.2f}°)"
        )
    return "\n".join(lines)


def _norm(v) -> float:
    return sum(x * x for x in v) ** 0.5


def _protocol_text(protocol, recordings) -> str:
    o, d = protocol.orientation, protocol.distance
    first = recordings[0].name if recordings else "?"
    if protocol.orientation_guard_s == 0 and o == d:
        return f"calibration frames {o[0]:g}–{o[1]:g} s of every recording"
    return f"orientation from {o[0]:g}–{o[1]:g} s of {first}, distance from {d[0]:g}–{d[1]:g} s of each"
