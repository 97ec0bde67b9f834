"""``glint-markers camera calibrate``: eye-camera intrinsics and distortion from a filmed board."""

from __future__ import annotations

import argparse

from glintmarkers.cli_support import length_arg


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "camera",
        help="calibrate an eye camera (intrinsics, distortion) from a video of a printed board",
        description="Eye-camera calibration. Print the board with 'glint-design board', film it with the eye camera, calibrate.",
    )
    commands = parser.add_subparsers(title="camera commands", metavar="COMMAND")
    calibrate = commands.add_parser(
        "calibrate",
        help="calibrate from a video or a folder of images of the board",
        description=(
            "Find the board in the frames of VIDEO (or the images of FOLDER), calibrate the camera with OpenCV, drop "
            "views that fit far worse than the rest and calibrate again, then write OpenCV FileStorage YAML for "
            "'glint-markers run --camera'. The board options must match the printed board (its page states them)."
        ),
    )
    calibrate.add_argument("input", metavar="VIDEO|FOLDER", help="a video file, a folder of images, or camera:N")
    add_board_arguments(calibrate)
    calibrate.add_argument("-o", "--output", required=True, metavar="CAM.yaml", help="the calibration file to write")
    calibrate.add_argument(
        "--model",
        choices=["standard", "radial2", "rational"],
        default="standard",
        help="distortion model: OpenCV's 5 coefficients (default), 2 radial only, or the 8-coefficient rational model",
    )
    calibrate.add_argument("--step", type=_positive_int, default=1, metavar="N", help="look at every N-th frame (default 1)")
    calibrate.add_argument(
        "--max-views", type=_positive_int, default=60, metavar="N", help="calibrate from at most N views (default 60)"
    )
    calibrate.add_argument(
        "--max-frames", type=_positive_int, metavar="N", help="stop after N frames (a live camera: required, e.g. 300)"
    )
    calibrate.add_argument("--force", action="store_true", help="overwrite the output file")
    calibrate.add_argument("--json", action="store_true", help="print the result as JSON")
    calibrate.set_defaults(handler=run_calibrate)
    parser.set_defaults(handler=lambda args: parser.print_help() or 2)


def add_board_arguments(parser: argparse.ArgumentParser) -> None:
    """The board options (shared with ``glint-design board``, which prints the same board)."""
    parser.add_argument("--board", choices=["charuco", "chessboard"], default="charuco", help="board type (default charuco)")
    parser.add_argument("--squares", type=_grid, default=(7, 5), metavar="COLSxROWS", help="squares across × down (default 7x5)")
    parser.add_argument("--square", type=length_arg("--square"), default=4.0, metavar="LENGTH", help="square side (default 4mm)")
    parser.add_argument(
        "--marker", type=length_arg("--marker"), default=3.0, metavar="LENGTH", help="ChArUco marker side (default 3mm)"
    )
    parser.add_argument("--dictionary", default="4x4_50", help="ChArUco ArUco dictionary (default 4x4_50)")


def board_from_args(args: argparse.Namespace):
    from glintmarkers.camera_calibration import CalibrationBoard

    return CalibrationBoard(args.board, args.squares, args.square, args.marker, args.dictionary)


def _grid(text: str) -> tuple[int, int]:
    parts = text.lower().replace("×", "x").split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise argparse.ArgumentTypeError(f"expected COLSxROWS, e.g. 7x5, got {text!r}")
    return (int(parts[0]), int(parts[1]))


def _positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of at least 1, got {text!r}")
    return int(text)


def run_calibrate(args: argparse.Namespace) -> int:
    import itertools
    import sys
    from pathlib import Path

    from glintmarkers.camera_calibration import calibrate, collect_views
    from glintmarkers.cli_support import print_json
    from glintmarkers.errors import GlintError, UsageError
    from glintmarkers.fileio import AtomicOutput
    from glintmarkers.pipeline.pupil import to_grey
    from glintmarkers.pipeline.sources import open_source

    board = board_from_args(args)
    target = Path(args.output)
    if target.suffix.lower() not in (".yaml", ".yml", ".json", ".xml"):
        raise UsageError(f"{target}: the calibration is written as OpenCV FileStorage: use .yaml, .yml, .json or .xml")
    AtomicOutput(target, overwrite=args.force).discard()  # refuse an existing file before the slow part
    source = open_source(args.input)
    if getattr(source, "live", False) and args.max_frames is None:
        raise UsageError("a live camera needs --max-frames N (how many frames to look at)")
    with source:
        frames = ((item.label, item.t, None if item.image is None else to_grey(item.image)) for item in source)
        views, examined, size = collect_views(itertools.islice(frames, args.max_frames), board, step=args.step)
    if size is None:
        raise GlintError(f"{args.input}: no frame could be read")
    result = calibrate(views, size, board, model=args.model, max_views=args.max_views, frames_examined=examined)
    written = result.write(target, overwrite=args.force)
    if args.json:
        print_json({**result.to_dict(), "output": str(written)})
    else:
        print(result.describe())
        print(f"Wrote {written}", file=sys.stdout)
    return 0
