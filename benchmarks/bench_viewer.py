"""Does the live viewer keep up, and what does it cost the detector? (``glint-markers view``)

Renders the Study 2 stream of ``bench_pipeline.py speed`` at the paper camera's 3840×2160
(participant 0, six 3×3 markers at 2 m; OpenCV on one thread, as there), holds the frames in memory (no decoding in the measurement) and plays them in a loop at
15 fps through a :class:`~glintmarkers.viewer.session.ViewerSession` served by the real
:class:`~glintmarkers.viewer.server.ViewerServer`. The run alternates blocks of ``--block``
seconds with no browser and with a headless Chromium showing the page, and reports:

- the detector's median per-frame time (``to_grey`` + ``Detector.process``, timed inside the
  session) in each kind of block, and their ratio — the viewer's cost to the detector, JPEG
  encoding and Chromium's drawing included, on the same machine in the same run;
- from the page, once a second: frames shown, frames dropped (counted by the page and the
  server) and how many frames the page is behind the detector — the backlog must not grow.

Run::

    python benchmarks/bench_viewer.py --seconds 60
    python benchmarks/bench_viewer.py --screenshot docs/images/viewer.png   # the docs' picture
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from bench_pipeline import render_stream  # noqa: E402  (and OpenCV on one thread, as there)
from browser import Browser, browser_available, free_port  # noqa: E402

from glintmarkers.bundled import open_library  # noqa: E402
from glintmarkers.pipeline.detector import Detector  # noqa: E402
from glintmarkers.pipeline.sources import FrameSource, SourceFrame  # noqa: E402
from glintmarkers.viewer.server import ViewerServer  # noqa: E402
from glintmarkers.viewer.session import ViewerSession  # noqa: E402

PAGE_STATE = """return {shown: Number(document.getElementById('shown-count').textContent),
  dropped: Number(document.getElementById('dropped-count').textContent),
  behind: Number(document.getElementById('behind').textContent)};"""


class MemorySource(FrameSource):
    """Pre-rendered frames (``fps`` for pacing); the session loops them, resetting the detector."""

    def __init__(self, frames: list[np.ndarray], fps: float):
        self.frames, self.fps, self.total, self.label = frames, fps, len(frames), f"{len(frames)} rendered 4K frames (loop)"

    def __iter__(self) -> Iterator[SourceFrame]:
        for index, frame in enumerate(self.frames):
            yield SourceFrame(index, index / self.fps, frame, f"#{index}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0, help="total measured time (default 60)")
    parser.add_argument("--block", type=float, default=10.0, help="length of each with/without-browser block (default 10)")
    parser.add_argument("--frames", type=int, default=45, help="distinct rendered frames, looped (default 45)")
    parser.add_argument(
        "--start", type=float, default=8.0, help="scene time of the first frame, s (default 8, as bench_pipeline)"
    )
    parser.add_argument("--screenshot", type=Path, help="only take a screenshot of the page into this PNG")
    args = parser.parse_args()
    if not browser_available():
        print("needs Debian's chromium and chromium-driver", file=sys.stderr)
        return 1
    frames, camera = render_stream(args.frames, args.start)
    times: list[float] = []
    source = MemorySource(frames, 15.0)
    detector = Detector(open_library("paper-3x3"), camera)
    session = ViewerSession(source, detector, loop=True, reopen=lambda: source, observe=times.append)
    port = free_port()
    server = ViewerServer(session, "127.0.0.1", port, snapshots=Path(tempfile.mkdtemp()))
    threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.2}, daemon=True).start()
    session.start()
    url = f"http://127.0.0.1:{port}/"
    try:
        with Browser(1500, 1100) as browser:
            if args.screenshot:
                browser.open(url)
                browser.wait_for("return Number(document.getElementById('shown-count').textContent) > 20", timeout_s=60)
                browser.screenshot(args.screenshot)
                print(f"wrote {args.screenshot}")
                return 0
            return measure(server, browser, url, args, times)
    finally:
        server.shutdown()
        server.server_close()
        session.stop()


def measure(server: ViewerServer, browser: Browser, url: str, args: argparse.Namespace, times: list[float]) -> int:
    print(f"frames: 3840×2160, {args.frames} rendered Study 2 frames looped at 15 fps")
    keep_up(server, browser, url, args.seconds)
    overhead(browser, url, args.seconds, args.block, times)
    return 0


def keep_up(server: ViewerServer, browser: Browser, url: str, seconds: float) -> None:
    """The page open for ``seconds``: once a second, frames shown, dropped and behind."""
    session = server.session
    browser.open(url)
    browser.wait_for("return Number(document.getElementById('shown-count').textContent) > 0", timeout_s=30)
    processed = session.processed
    samples = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(1.0)
        samples.append(browser.script(PAGE_STATE))
    processed = session.processed - processed
    behind = [s["behind"] for s in samples]
    third = max(1, len(behind) // 3)
    print(f"keep-up, page open {seconds:g} s: detector processed {processed} frames, page showed {samples[-1]['shown']}, "
          f"dropped {samples[-1]['dropped']} (counted and shown on the page)")  # fmt: skip
    print(f"  frames behind the detector, sampled 1/s: max {max(behind)}; mean first third {statistics.mean(behind[:third]):.2f}, "
          f"last third {statistics.mean(behind[-third:]):.2f}")  # fmt: skip
    counters = server.counters()
    print(f"  viewer work per frame in the detector's thread: {counters['viewer_ms']} ms (publishing); "
          f"{counters['encode_ms']} ms per JPEG in the server's threads; detector {counters['detector_ms']} ms")  # fmt: skip


def overhead(browser: Browser, url: str, seconds: float, block: float, times: list[float]) -> None:
    """Blocks with and without the page open, alternating: the detector's mean per-frame time in each."""
    per_frame: dict[str, list[float]] = {"no browser": [], "browser": []}
    blocks = max(2, 2 * round(seconds / block / 2))
    for index in range(blocks):
        kind = "browser" if index % 2 else "no browser"
        browser.open(url if kind == "browser" else "about:blank")
        if kind == "browser":
            browser.wait_for("return Number(document.getElementById('shown-count').textContent) > 0", timeout_s=30)
        time.sleep(1.0)  # settle
        first = len(times)
        time.sleep(block)
        per_frame[kind].extend(times[first:])
    print(f"cost to the detector, {blocks} alternating blocks of {block:g} s:")
    base = {}
    for kind, values in per_frame.items():
        base[kind] = (1000 * statistics.median(values), 1000 * statistics.mean(values), len(values) / (blocks / 2 * block))
        print(
            f"  {kind:10s}: median {base[kind][0]:6.1f} ms, mean {base[kind][1]:6.1f} ms per frame; {base[kind][2]:5.2f} frames/s"
        )
    (m0, a0, f0), (m1, a1, f1) = base["no browser"], base["browser"]
    print(f"  browser / no browser: median {m1 / m0:.3f}, mean {a1 / a0:.3f}, throughput {f1 / f0:.3f}")


if __name__ == "__main__":
    raise SystemExit(main())
