"""Drive a detector over a source into sinks: the loop behind ``glint-markers run`` and ``demo``."""

from __future__ import annotations

import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import IO

from glintmarkers.pipeline.detector import Detector
from glintmarkers.pipeline.sinks import Sink
from glintmarkers.pipeline.sources import FrameSource


@dataclass(frozen=True)
class RunSummary:
    """What a run did: frames processed and skipped, blinks, speed, and how often each ID was gazed."""

    frames: int
    skipped: int
    blinks: int
    seconds: float
    gazed: dict[int, int] = field(default_factory=dict)

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    def describe(self) -> str:
        gazed = ", ".join(f"{k}: {v}" for k, v in sorted(self.gazed.items())) or "none"
        return (
            f"{self.frames} frames in {self.seconds:.1f} s ({self.fps:.1f} fps), {self.skipped} skipped, "
            f"{self.blinks} blinks; gazed IDs (frames): {gazed}"
        )


def run_stream(
    source: FrameSource,
    detector: Detector,
    sinks: Sequence[Sink],
    *,
    progress: IO[str] | None = None,
    warn: Callable[[str], None] = lambda text: print(text, file=sys.stderr),
) -> RunSummary:
    """Process every frame of ``source``; undecodable frames are skipped with a warning.

    The sinks are closed (their files committed) even when the run is interrupted, so Ctrl-C on a
    live camera keeps what was recorded.
    """
    frames = skipped = blinks = 0
    gazed: Counter[int] = Counter()
    start = time.perf_counter()
    try:
        for item in source:
            if item.image is None:
                skipped += 1
                warn(f"warning: {item.label}: cannot decode this frame; skipped")
                continue
            result = detector.process(item.image, item.t)
            frames += 1
            blinks += result.blink
            if result.gazed_id is not None:
                gazed[result.gazed_id] += 1
            for sink in sinks:
                sink.write(result, item.image)
            if progress is not None:
                print_progress(progress, frames + skipped, source.total, time.perf_counter() - start)
    finally:
        for sink in sinks:
            sink.close()
        if progress is not None:
            progress.write("\n")
    return RunSummary(frames, skipped, blinks, time.perf_counter() - start, dict(gazed))


def print_progress(stream: IO[str], done: int, total: int | None, elapsed: float) -> None:
    rate = done / elapsed if elapsed > 0 else 0.0
    if total:
        filled = int(30 * done / total)
        stream.write(f"\r[{'#' * filled}{'.' * (30 - filled)}] {done}/{total} frames {rate:5.1f} fps")
    else:
        stream.write(f"\r{done} frames {rate:5.1f} fps")
    stream.flush()
