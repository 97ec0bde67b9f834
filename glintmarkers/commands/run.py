"""``glint-markers run``: detect, identify and pose GlintMarkers in a video, a folder or a live camera."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "run",
        help="run the detector on a video file, a folder of images or a live camera",
        description=(
            "Detect the pupil, the glints and the GlintMarkers in every eye-camera frame; report each marker's ID, "
            "raw pose (and orientation and distance with a calibration) and which one the wearer looks at. "
            "Writes one JSON line per frame to stdout unless --jsonl is given; runs until the input ends or Ctrl-C."
        ),
    )
    parser.add_argument("input", metavar="INPUT", help="a video file, a folder of images (name order) or camera:N")
    parser.add_argument(
        "--library", required=True, metavar="FILE|NAME", help="layout library file or bundled name (see 'templates')"
    )
    parser.add_argument(
        "--camera", metavar="CAM.yaml", help="eye-camera calibration (OpenCV YAML); default: the paper's 4K camera"
    )
    parser.add_argument("--calibration", metavar="USER.json", help="per-user calibration (gaze offset, orientation, distance)")
    parser.add_argument(
        "--params", metavar="PARAMS.json", help="detector settings (write the defaults with 'glint-markers params -o FILE')"
    )
    parser.add_argument("--jsonl", metavar="OUT.jsonl", help="write one JSON line per frame here instead of stdout")
    parser.add_argument("--csv", metavar="OUT.csv", help="also write one CSV row per marker and frame")
    parser.add_argument("--overlay", metavar="OUT.mp4", help="also write a video with the detections drawn")
    parser.add_argument(
        "--vote", type=_positive_int, default=5, metavar="N", help="frames in the gazed-ID majority vote (default 5)"
    )
    parser.add_argument("--fps", type=float, default=15.0, help="frame rate of an image folder (default 15)")
    parser.add_argument(
        "--as-printed", action="store_true", help="read patterns as printed, not mirrored (a camera looking at markers directly)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--force", action="store_true", help="overwrite existing output files")
    parser.set_defaults(handler=run)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from glintmarkers.bundled import open_library
    from glintmarkers.errors import UsageError
    from glintmarkers.params import load_params
    from glintmarkers.pipeline.calibration import load_calibration
    from glintmarkers.pipeline.camera import load_camera
    from glintmarkers.pipeline.detector import Detector, DetectorParams
    from glintmarkers.pipeline.runner import run_stream
    from glintmarkers.pipeline.sinks import CsvSink, JsonlSink, OverlaySink
    from glintmarkers.pipeline.sources import open_source

    if not 0 < args.fps < float("inf"):
        raise UsageError(f"--fps must be a positive number, got {args.fps:g}")
    library = open_library(args.library)
    camera = load_camera(args.camera)
    calibration = None if args.calibration is None else load_calibration(args.calibration)
    params = DetectorParams() if args.params is None else load_params(DetectorParams, args.params)
    if args.as_printed:
        params = replace(params, identify=replace(params.identify, mirrored=False))
    detector = Detector(library, camera, calibration, vote=args.vote, params=params)
    source = open_source(args.input, fps=args.fps)
    sinks = []
    try:
        sinks.append(JsonlSink(args.jsonl, overwrite=args.force))
        if args.csv:
            sinks.append(CsvSink(args.csv, overwrite=args.force))
        if args.overlay:
            sinks.append(OverlaySink(args.overlay, source.fps, overwrite=args.force))
    except BaseException:
        for sink in sinks:
            sink.abort()
        source.close()
        raise
    show_progress = not args.no_progress and source.total is not None and sys.stderr.isatty()
    with source:
        summary = run_stream(source, detector, sinks, progress=sys.stderr if show_progress else None)
    print(summary.describe(), file=sys.stderr)
    return 0
