"""``glint-markers view``: run the detector and watch it in a browser (for setting up a rig)."""

from __future__ import annotations

import argparse

from glintmarkers.commands.run import add_detector_arguments, add_input_arguments

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "view",
        help="run the detector and show what it sees in a web page (rig set-up)",
        description=(
            "Run the detector on a camera, a video or a folder and serve a page on this computer showing the eye "
            "image with the pupil, glints, markers, gaze point, per-marker pose and error, stage timings, and "
            "rig-setup figures (glint peaks against saturation, pupil contrast, resolvability). Open the printed "
            "address in a browser; Ctrl-C stops."
        ),
    )
    add_input_arguments(parser)
    add_detector_arguments(parser)
    parser.add_argument("--port", type=int, default=8765, help="port of the page (default 8765)")
    parser.add_argument(
        "--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1: this computer only; others warn)"
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="X",
        help="playback speed of files (default 1 = real time; 0 = as fast as it goes)",
    )
    parser.add_argument("--loop", action="store_true", help="start a file over at its end")
    parser.add_argument(
        "--display-width", type=int, default=800, metavar="PX", help="width of the image sent to the page (default 800)"
    )
    parser.add_argument(
        "--snapshots",
        default="glintmarkers-snapshots",
        metavar="DIR",
        help="folder for saved snapshots (default glintmarkers-snapshots)",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import signal
    import sys
    import threading
    from pathlib import Path

    from glintmarkers.commands.run import detector_from_args, open_input
    from glintmarkers.errors import UsageError
    from glintmarkers.viewer.server import ViewerServer
    from glintmarkers.viewer.session import ViewerSession

    if not 0 < args.port < 65536:
        raise UsageError(f"--port must be from 1 to 65535, got {args.port}")
    if not 0 <= args.speed < float("inf"):
        raise UsageError(f"--speed must be 0 or more, got {args.speed:g}")
    if args.display_width < 64:
        raise UsageError(f"--display-width must be at least 64 px, got {args.display_width}")
    if args.host not in LOOPBACK:
        print(
            f"warning: --host {args.host}: the viewer (eye images of whoever wears the glasses) is visible to "
            "every computer that can reach this address, unencrypted and without a password",
            file=sys.stderr,
        )
    detector = detector_from_args(args)
    source = open_input(args)

    def warn(text: str) -> None:
        print(text, file=sys.stderr)

    session = ViewerSession(source, detector, speed=args.speed, loop=args.loop, reopen=lambda: open_input(args), warn=warn)
    try:
        server = ViewerServer(session, args.host, args.port, snapshots=Path(args.snapshots), display_width=args.display_width)
    except BaseException:
        source.close()
        raise
    stop = threading.Event()

    def request_stop(*_):
        stop.set()

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    serving = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.2}, daemon=True)
    try:
        session.start()
        serving.start()
        print(
            f"Viewer on {server.url} ({source.label if hasattr(source, 'label') else args.input}); Ctrl-C stops", file=sys.stderr
        )
        while not stop.wait(0.5):
            pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        server.shutdown()
        server.server_close()
        session.stop()
        stats = session.stats()
        print(f"viewer stopped: {stats['processed']} frames processed, {stats['skipped']} skipped", file=sys.stderr)
    return 0
