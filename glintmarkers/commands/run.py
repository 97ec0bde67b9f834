"""``glint-markers run``: detect, identify and pose GlintMarkers in a video, a folder or a live camera."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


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
    add_input_arguments(parser)
    add_detector_arguments(parser)
    parser.add_argument("--jsonl", metavar="OUT.jsonl", help="write one JSON line per frame here instead of stdout")
    parser.add_argument("--csv", metavar="OUT.csv", help="also write one CSV row per marker and frame")
    parser.add_argument("--overlay", metavar="OUT.mp4", help="also write a video with the detections drawn")
    parser.add_argument(
        "--lsl",
        nargs="?",
        const="GlintMarkers",
        metavar="NAME",
        help="also stream the results as an LSL outlet (default name GlintMarkers)",
    )
    parser.add_argument(
        "--socket",
        metavar="[HOST:]PORT",
        help="also serve the results as JSON lines to TCP clients (loopback unless HOST is given)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--force", action="store_true", help="overwrite existing output files")
    parser.set_defaults(handler=run)


def add_input_arguments(parser: argparse.ArgumentParser) -> None:
    """INPUT, the library and the input options (shared with ``view``)."""
    parser.add_argument(
        "input",
        metavar="INPUT",
        help="a video file, a folder of images (name order), a Pupil recording folder, camera:N or pupil-capture:HOST[:PORT]",
    )
    parser.add_argument(
        "--library",
        required=True,
        nargs="+",
        action="extend",
        metavar="FILE|NAME",
        help="layout library or layout files, or a bundled name (see 'templates'); several are merged",
    )
    parser.add_argument("--fps", type=float, default=15.0, help="frame rate of an image folder (default 15)")
    parser.add_argument("--eye", type=int, choices=[0, 1], help="Pupil recording or Pupil Capture: which eye (default 0)")
    camera = parser.add_argument_group("live camera (camera:N)")
    camera.add_argument("--resolution", metavar="WxH", help="ask the camera for this frame size, e.g. 1920x1080")
    camera.add_argument("--camera-fps", type=float, metavar="FPS", help="ask the camera for this frame rate")
    camera.add_argument("--exposure", type=float, metavar="V", help="manual exposure in the driver's units (V4L2: 100 µs steps)")
    camera.add_argument("--gain", type=float, metavar="V", help="sensor gain in the driver's units")


def add_detector_arguments(parser: argparse.ArgumentParser) -> None:
    """The detector's options (shared with ``view``)."""
    parser.add_argument(
        "--camera",
        metavar="CAM.yaml",
        help="eye-camera calibration or rig file (OpenCV YAML; a rig.yaml also places the camera and the nominal eye); "
        "default: the paper's 4K prototype",
    )
    parser.add_argument(
        "--calibration",
        metavar="USER.json",
        help="per-user calibration from 'glint-markers calibrate' (gaze, orientation, distance, eye model)",
    )
    parser.add_argument(
        "--pose",
        choices=("planar", "cornea"),
        help="pose method: 'cornea' (model-based, the default) or 'planar' (the paper's IPPE on the glints, needs a "
        "calibration for orientation and distance)",
    )
    parser.add_argument(
        "--params", metavar="PARAMS.json", help="detector settings (write the defaults with 'glint-markers params -o FILE')"
    )
    parser.add_argument(
        "--vote", type=_positive_int, default=5, metavar="N", help="frames in the gazed-ID majority vote (default 5)"
    )
    parser.add_argument(
        "--as-printed", action="store_true", help="read patterns as printed, not mirrored (a camera looking at markers directly)"
    )


def open_input(args: argparse.Namespace):
    """The frame source named by INPUT and the input options."""
    from glintmarkers.errors import UsageError
    from glintmarkers.pipeline.sources import CameraSettings, open_source

    if not 0 < args.fps < float("inf"):
        raise UsageError(f"--fps must be a positive number, got {args.fps:g}")
    width = height = None
    if args.resolution:
        parts = args.resolution.lower().split("x")
        if len(parts) != 2 or not all(p.isdigit() and int(p) > 0 for p in parts):
            raise UsageError(f"--resolution must be WxH in pixels, e.g. 1920x1080, got {args.resolution!r}")
        width, height = int(parts[0]), int(parts[1])
    settings = CameraSettings(width, height, args.camera_fps, args.exposure, args.gain)
    live = args.input.startswith("camera:")
    if settings != CameraSettings() and not live:
        raise UsageError("--resolution, --camera-fps, --exposure and --gain apply to a live camera (camera:N) only")
    source = open_source(args.input, fps=args.fps, eye=args.eye, camera=settings if live else None)
    for warning in getattr(source, "warnings", ()):
        print(warning, file=sys.stderr)
    return source


def open_libraries(specs: list[str]):
    """One library from several library files, layout files or bundled names.

    A layout file without an ID (``glint-design new`` without ``--id``) takes the next free ID;
    two entries with the same ID or the same geometry are an error naming both.
    """
    from glintmarkers.bundled import open_layouts
    from glintmarkers.errors import UsageError

    merged = None
    for spec in specs:
        library = open_layouts(spec)
        unnumbered = len(library) == 1 and _layout_without_id(spec)
        if merged is None:
            merged = library
            continue
        for layout in library:
            if layout.id in merged.ids:
                if not unnumbered:
                    raise UsageError(
                        f"{spec}: layout id {layout.id} ({layout.name or 'unnamed'}) is already taken by "
                        f"{merged.get(layout.id).name or 'an earlier layout'}; give the markers distinct IDs"
                    )
                layout = layout.with_id(merged.next_id())
            merged = merged.with_layout(layout)
    return merged


def _layout_without_id(spec: str) -> bool:
    """Whether ``spec`` is a single-layout file that gives its layout no ID."""
    from pathlib import Path

    from glintmarkers.formats import LAYOUT_FORMAT, read_document

    if not Path(spec).is_file():
        return False
    document = read_document(spec)
    return document.get("format") == LAYOUT_FORMAT and (document.get("layout") or {}).get("id") is None


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def run(args: argparse.Namespace) -> int:
    import signal

    from glintmarkers.errors import Interrupted
    from glintmarkers.pipeline.runner import run_stream

    _check_paths(args)
    detector = detector_from_args(args)
    with _open_source(args) as (source, sinks):
        show_progress = not args.no_progress and source.total is not None and sys.stderr.isatty()
        summary = run_stream(source, detector, sinks, progress=sys.stderr if show_progress else None, return_on_stop=True)
    print(summary.describe(), file=sys.stderr)
    if summary.stopped_by is not None:
        raise Interrupted(signal.Signals[summary.stopped_by])
    return 0


def _check_paths(args: argparse.Namespace) -> None:
    """Refuse, before the first frame, outputs that coincide with each other or with an input."""
    from glintmarkers.bundled import is_bundled
    from glintmarkers.fileio import check_outputs

    outputs = [(flag, path) for flag, path in (("--jsonl", args.jsonl), ("--csv", args.csv), ("--overlay", args.overlay)) if path]
    inputs = [("INPUT", args.input)] if ":" not in args.input or Path(args.input).exists() else []
    inputs += [
        (flag, path)
        for flag, path in (("--camera", args.camera), ("--calibration", args.calibration), ("--params", args.params))
        if path
    ]
    inputs += [("--library", spec) for spec in args.library if not is_bundled(spec)]
    check_outputs(outputs, inputs)


class _open_source:
    """The source and the sinks of a run; on the way out the source is closed and unused sinks
    are aborted (an output is never created or truncated when the run fails before its first frame)."""

    def __init__(self, args: argparse.Namespace):
        self.args = args
        self.sinks: list = []

    def __enter__(self):
        from glintmarkers.pipeline.sinks import CsvSink, JsonlSink, OverlaySink

        args = self.args
        self.source = open_input(args)
        try:
            self.sinks.append(JsonlSink(args.jsonl, overwrite=args.force))
            if args.csv:
                self.sinks.append(CsvSink(args.csv, overwrite=args.force))
            if args.overlay:
                self.sinks.append(OverlaySink(args.overlay, self.source.fps, overwrite=args.force))
            self.sinks.extend(stream_sinks(args, self.source.fps))
        except BaseException:
            self.__exit__()
            raise
        return self.source, self.sinks

    def __exit__(self, *exc: object) -> None:
        for sink in self.sinks:
            sink.abort()  # after run_stream closed them, a no-op
        self.source.close()


def detector_from_args(args: argparse.Namespace):
    """The detector for ``--library``, ``--camera``, ``--calibration``, ``--pose``, ``--vote`` and ``--as-printed``.

    ``--camera`` may be a rig file (``rig.yaml``): it then also places the camera and gives the
    nominal eye of the ``cornea`` pose; a plain calibration gets the paper prototype's placement.
    """
    from dataclasses import replace

    from glintmarkers.optics import Rig
    from glintmarkers.params import load_params
    from glintmarkers.pipeline.calibration import load_calibration
    from glintmarkers.pipeline.detector import Detector, DetectorParams

    library = open_libraries(args.library)
    rig = None if args.camera is None else Rig.from_yaml(args.camera)
    calibration = None if args.calibration is None else load_calibration(args.calibration)
    params = DetectorParams() if args.params is None else load_params(DetectorParams, args.params)
    if args.as_printed:
        params = replace(params, identify=replace(params.identify, mirrored=False))
    if args.pose:
        params = replace(params, pose=replace(params.pose, method=args.pose))
    return Detector(library, None, calibration, vote=args.vote, params=params, rig=rig)


def stream_sinks(args: argparse.Namespace, fps: float) -> list:
    """The live streams asked for: an LSL outlet (``--lsl``), a JSON-lines socket (``--socket``)."""
    from glintmarkers.errors import UsageError
    from glintmarkers.pipeline.streams import LslSink, SocketSink

    sinks = []
    if args.lsl:
        sinks.append(LslSink(args.lsl, fps))
    if args.socket:
        host, _, port = args.socket.rpartition(":")
        if not port.isdigit() or not 0 < int(port) < 65536:
            raise UsageError(f"--socket must be [HOST:]PORT with a port from 1 to 65535, got {args.socket!r}")
        host = host.strip("[]") or "127.0.0.1"
        if host not in ("127.0.0.1", "localhost", "::1"):
            print(f"warning: --socket {args.socket}: results are served beyond this computer, unencrypted", file=sys.stderr)
        sinks.append(SocketSink(int(port), host))
    return sinks
