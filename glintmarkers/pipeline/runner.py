"""Drive a detector over a source into sinks: the loop behind ``glint-markers run`` and ``demo``."""

from __future__ import annotations

import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import IO

from glintmarkers.fileio import held_signals
from glintmarkers.pipeline.detector import Detector
from glintmarkers.pipeline.prefetch import PrefetchSource
from glintmarkers.pipeline.sinks import Sink
from glintmarkers.pipeline.sources import FrameSource


@dataclass(frozen=True)
class RunSummary:
    """What a run did: frames processed and skipped, blinks, speed, how often each ID was gazed,
    and what stopped it before the input's end (``"SIGINT"``, ``"SIGTERM"``, ``"SIGHUP"``, or ``None``).

    ``seconds`` runs from the first frame's arrival to the last one's results (opening the input
    is not counted), so :attr:`fps` is the rate the run sustained. ``dropped`` counts the frames
    a live camera delivered while the detector was still busy (newer frames replaced them).
    """

    frames: int
    skipped: int
    blinks: int
    seconds: float
    gazed: dict[int, int] = field(default_factory=dict)
    stopped_by: str | None = None
    dropped: int = 0
    live: bool = False

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    def describe(self) -> str:
        gazed = ", ".join(f"{k}: {v}" for k, v in sorted(self.gazed.items())) or "none"
        stop = "" if self.stopped_by is None else f"; stopped by {self.stopped_by}, the outputs keep every frame processed"
        dropped = f", {self.dropped} dropped (the camera outpaced the detector)" if self.live else ""
        return (
            f"{self.frames} frames in {self.seconds:.1f} s ({self.fps:.1f} fps sustained), {self.skipped} skipped{dropped}, "
            f"{self.blinks} blinks; gazed IDs (frames): {gazed}{stop}"
        )


def run_stream(
    source: FrameSource,
    detector: Detector,
    sinks: Sequence[Sink],
    *,
    progress: IO[str] | None = None,
    warn: Callable[[str], None] = lambda text: print(text, file=sys.stderr),
    return_on_stop: bool = False,
    prefetch: bool = True,
) -> RunSummary:
    """Process every frame of ``source``; undecodable frames are skipped with a warning.

    With ``prefetch`` (the default) frames are decoded or captured on a second thread
    (:class:`~glintmarkers.pipeline.prefetch.PrefetchSource`), overlapping detection; a live
    camera then drops the frames the detector had no time for instead of queueing them.

    Results keep the source's frame numbers (a skipped frame leaves a gap, it does not shift the
    frames after it). However the run ends, every sink is closed, so a live camera's recording
    is kept. A stop (Ctrl-C, or SIGTERM and SIGHUP under :func:`glintmarkers.fileio.stop_on_signals`)
    propagates after that, unless ``return_on_stop``: then it ends the run like the input's end
    and the summary says what stopped it.
    """
    reader = PrefetchSource(source) if prefetch and not isinstance(source, PrefetchSource) else source
    frames = skipped = blinks = 0
    gazed: Counter[int] = Counter()
    start = end = None
    stopped_by = None
    items = iter(reader)
    try:
        for item in items:
            start = time.perf_counter() if start is None else start
            if item.image is None:
                skipped += 1
                warn(f"warning: {item.label}: cannot decode this frame; skipped")
                continue
            result = replace(detector.process(item.image, item.t), index=item.index)
            frames += 1
            blinks += result.blink
            if result.gazed_id is not None:
                gazed[result.gazed_id] += 1
            with held_signals():  # a stop lands between frames: every output holds the same frames
                for sink in sinks:
                    sink.write(result, item.image)
            end = time.perf_counter()
            if progress is not None:
                print_progress(progress, frames + skipped, source.total, end - start)
    except KeyboardInterrupt as stop:
        if not return_on_stop:
            raise
        stopped_by = getattr(stop, "name", "SIGINT")
    finally:
        close = getattr(items, "close", None)
        if close is not None:  # stop the reading thread before anything is released
            close()
        close_all(sinks)
        if progress is not None:
            progress.write("\n")
    seconds = 0.0 if start is None or end is None else end - start
    live = bool(getattr(reader, "live", False))
    dropped = int(getattr(reader, "dropped", 0))
    return RunSummary(frames, skipped, blinks, seconds, dict(gazed), stopped_by, dropped, live)


def close_all(sinks: Sequence[Sink]) -> None:
    """Close every sink, even when one fails; the first failure is raised afterwards."""
    failure: BaseException | None = None
    for sink in sinks:
        try:
            sink.close()
        except BaseException as error:
            failure = failure or error
    if failure is not None:
        raise failure


def print_progress(stream: IO[str], done: int, total: int | None, elapsed: float) -> None:
    rate = done / elapsed if elapsed > 0 else 0.0
    if total:
        filled = int(30 * min(done, total) / total)
        stream.write(f"\r[{'#' * filled}{'.' * (30 - filled)}] {done}/{total} frames {rate:5.1f} fps")
    else:
        stream.write(f"\r{done} frames {rate:5.1f} fps")
    stream.flush()
