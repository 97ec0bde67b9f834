"""The viewer's detector loop: one thread reads the source, runs the detector, publishes the latest frame.

Only the latest frame is kept for display (plus a few before it, so an image request that
arrives late still finds its frame): a slow browser sees fewer frames, never older ones, and
nothing queues up. The detector itself sees every frame of a file, in order, so what the page
shows is what ``glint-markers run`` writes for the same frame. Images are encoded lazily, when
a browser asks for them, in the server's threads.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from glintmarkers.pipeline.detector import Detector
from glintmarkers.pipeline.pupil import to_grey
from glintmarkers.pipeline.results import FrameResult
from glintmarkers.pipeline.sources import FrameSource
from glintmarkers.viewer.diagnostics import frame_diagnostics, pupil_crop

#: Frames kept for late image requests.
KEEP_FRAMES = 8


@dataclass
class Published:
    """One processed frame as the viewer holds it: pixels, result, and lazily made page JSON and images.

    :attr:`event` (the result's JSON, the stage timings, the rig-setup figures) is built on first
    use, in the server's thread that sends it, so frames no browser asks for cost the
    detector's thread nothing but keeping a reference.
    """

    seq: int
    grey: np.ndarray = field(repr=False)
    result: FrameResult
    images: dict[str, bytes] = field(default_factory=dict, repr=False)
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _event: dict[str, Any] | None = field(default=None, repr=False)

    @property
    def event(self) -> dict[str, Any]:
        with self.lock:
            if self._event is None:
                self._event = page_event(self.seq, self.grey, self.result)
            return self._event


def page_event(seq: int, grey: np.ndarray, result: FrameResult) -> dict[str, Any]:
    """What the page gets of one frame (see ``glintmarkers.viewer.server``)."""
    record = result.to_dict()
    rejected = getattr(result, "rejected", None)  # clusters identification turned down, with a reason
    if rejected is not None and "rejected" not in record:
        record["rejected"] = [r.to_dict() if hasattr(r, "to_dict") else r for r in rejected]
    height, width = grey.shape
    return {
        "seq": seq,
        "result": record,
        "timings_ms": {k: round(v, 2) for k, v in result.timings_ms.items()},
        "diagnostics": frame_diagnostics(grey, result),
        "size": [width, height],
        "crop": pupil_crop(result, width, height),
    }


class ViewerSession:
    """Runs ``detector`` over ``source`` in a thread and keeps the latest frames for the page.

    Parameters
    ----------
    source : FrameSource
        Frames to process (a file is paced at its own frame rate times ``speed``).
    detector : Detector
    speed : float
        Playback speed of files (1 = real time); 0 processes as fast as the detector goes.
        Live sources are never paced.
    loop : bool
        Start a file over at its end (the detector's state is reset).
    reopen : callable or None
        Makes a fresh source for ``loop``.
    observe : callable or None
        Called with each frame's detector time (s), in the detector's thread (benchmarks).
    """

    def __init__(
        self,
        source: FrameSource,
        detector: Detector,
        *,
        speed: float = 1.0,
        loop: bool = False,
        reopen: Callable[[], FrameSource] | None = None,
        warn: Callable[[str], None] = print,
        observe: Callable[[float], None] | None = None,
    ):
        self.source = source
        self.detector = detector
        self.speed = speed
        self.loop = loop and reopen is not None
        self._reopen = reopen
        self._warn = warn
        self._observe = observe
        self.live = bool(getattr(source, "live", False))
        self._frames: OrderedDict[int, Published] = OrderedDict()
        self._changed = threading.Condition()
        self._seq = 0
        self._stop = threading.Event()
        self._running = threading.Event()
        self._running.set()
        self._steps = 0
        self._durations: deque[float] = deque(maxlen=30)
        self._publishing: deque[float] = deque(maxlen=30)
        self._stamps: deque[float] = deque(maxlen=30)
        self.processed = 0
        self.skipped = 0
        self.ended = False
        self.error: str | None = None
        self._thread = threading.Thread(target=self._run, name="glintmarkers-viewer", daemon=True)

    # -- control ---------------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the loop and release the source."""
        self._stop.set()
        self._running.set()
        with self._changed:
            self._changed.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout)
        self.source.close()

    @property
    def paused(self) -> bool:
        return not self._running.is_set()

    def pause(self) -> None:
        self._running.clear()
        self._notify()

    def resume(self) -> None:
        self._steps = 0
        self._running.set()
        self._notify()

    def step(self) -> None:
        """While paused: process exactly one more frame."""
        if self.paused:
            self._steps += 1
            self._running.set()

    # -- reading ---------------------------------------------------------------------------
    def latest(self) -> Published | None:
        with self._changed:
            return next(reversed(self._frames.values()), None)

    def frame(self, seq: int) -> Published | None:
        with self._changed:
            return self._frames.get(seq)

    def wait_newer(self, seq: int, timeout: float) -> Published | None:
        """The latest frame once it is newer than ``seq`` (``None`` after ``timeout`` or on stop)."""
        with self._changed:
            self._changed.wait_for(lambda: self._seq > seq or self._stop.is_set(), timeout)
            latest = next(reversed(self._frames.values()), None)
            return latest if latest is not None and latest.seq > seq else None

    def stats(self) -> dict[str, Any]:
        """Throughput of the detector thread and the state of the session."""
        span = self._stamps[-1] - self._stamps[0] if len(self._stamps) > 1 else 0.0
        mean_ms = 1000.0 * float(np.mean(self._durations)) if self._durations else None
        return {
            "processed": self.processed,
            "skipped": self.skipped,
            "fps": round((len(self._stamps) - 1) / span, 2) if span > 0 else None,
            "detector_ms": None if mean_ms is None else round(mean_ms, 1),
            "viewer_ms": round(1000.0 * float(np.mean(self._publishing)), 2) if self._publishing else None,
            "paused": self.paused,
            "ended": self.ended,
            "live": self.live,
            "error": self.error,
            "source": getattr(self.source, "label", ""),
            "source_fps": getattr(self.source, "fps", None),
        }

    # -- the loop --------------------------------------------------------------------------
    def _notify(self) -> None:
        with self._changed:
            self._changed.notify_all()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._play(self.source)
                if self._stop.is_set() or not self.loop:
                    break
                self.source.close()
                self.source = self._reopen()
                self.detector.reset()
        except Exception as error:  # shown on the page and printed; the server stays up
            self.error = str(error).splitlines()[0] if str(error) else type(error).__name__
            self._warn(f"error: {self.error}")
        self.ended = True
        self._notify()

    def _play(self, source: FrameSource) -> None:
        pace = 0.0 if self.live or not self.speed else 1.0 / (source.fps * self.speed)
        due = time.perf_counter()
        for item in source:
            self._running.wait()
            if self._stop.is_set():
                return
            if item.image is None:
                self.skipped += 1
                self._warn(f"warning: {item.label}: cannot decode this frame; skipped")
                continue
            start = time.perf_counter()
            grey = to_grey(item.image)
            result = self.detector.process(grey, item.t)
            took = time.perf_counter() - start
            if self._observe is not None:
                self._observe(took)
            self._publish(grey, result, took)
            if self._steps:
                self._steps -= 1
                if not self._steps:
                    self._running.clear()
            if pace:
                due = max(due + pace, time.perf_counter() - pace)  # never race to catch up after a pause
                self._stop.wait(max(0.0, due - time.perf_counter()))

    def _publish(self, grey: np.ndarray, result: FrameResult, took: float) -> None:
        """Make the frame the latest; what this costs the detector's thread is ``stats()['viewer_ms']``."""
        start = time.perf_counter()
        self.processed += 1
        self._durations.append(took)
        self._stamps.append(time.perf_counter())
        with self._changed:
            self._seq += 1
            self._frames[self._seq] = Published(self._seq, grey, result)
            while len(self._frames) > KEEP_FRAMES:
                self._frames.popitem(last=False)
            self._changed.notify_all()
        self._publishing.append(time.perf_counter() - start)
