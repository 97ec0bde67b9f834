"""Decoding on a second thread (``glintmarkers.pipeline.prefetch``) and what ``run`` reports about speed."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest

from glintmarkers.errors import GlintError
from glintmarkers.pipeline import prefetch
from glintmarkers.pipeline.prefetch import PrefetchSource
from glintmarkers.pipeline.runner import RunSummary, run_stream
from glintmarkers.pipeline.sources import FrameSource, SourceFrame, open_source

WAIT_S = 10.0  # generous: these waits end as soon as the other thread gets there


def _until(condition, what):
    deadline = time.monotonic() + WAIT_S
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.001)


class Frames(FrameSource):
    """``n`` colour frames whose pixels hold their index; records what was read and closed."""

    def __init__(self, n, *, live=False, fail_at=None, after_first=None):
        self.n, self.live, self.fail_at = n, live, fail_at
        self.after_first = after_first  # an Event the camera waits for after its first frame
        self.total = None if live else n
        self.read = []
        self.closed_while_reading = None
        self.reading = False

    def __iter__(self):
        self.reading = True
        try:
            for i in range(self.n):
                if i == self.fail_at:
                    raise GlintError("camera:9: the device went away")
                self.read.append(i)
                yield SourceFrame(i, i / 30.0, np.full((6, 8, 3), i, np.uint8), f"#{i}")
                if i == 0 and self.after_first is not None:
                    assert self.after_first.wait(WAIT_S)
        finally:
            self.reading = False

    def close(self):
        self.closed_while_reading = self.reading


def test_a_file_is_read_ahead_in_order_as_grey_and_nothing_is_lost():
    frames = Frames(6)
    source = PrefetchSource(frames, depth=2)
    items = iter(source)
    first = next(items)
    _until(lambda: len(frames.read) == 4, "the reader to run ahead")  # 1 taken, 2 queued, the 4th read
    time.sleep(0.05)  # room for a wrong reader to run on
    assert frames.read == [0, 1, 2, 3] and source.captured == 3  # the 4th waits for room: back-pressure, not loss
    rest = list(items)
    assert [f.index for f in [first, *rest]] == list(range(6))
    assert all(f.image.shape == (6, 8) and f.image[0, 0] == f.index for f in [first, *rest])
    assert source.dropped == 0 and source.total == 6 and not source.live


def test_a_live_source_keeps_the_newest_frame_and_counts_the_dropped_ones():
    taken = threading.Event()
    frames = Frames(20, live=True, after_first=taken)
    source = PrefetchSource(frames)
    items = iter(source)
    assert next(items).index == 0
    taken.set()
    _until(lambda: source.captured == 20, "the camera to deliver every frame")  # the detector is busy meanwhile
    rest = [f.index for f in items]
    assert rest == [19]  # the newest; 1–18 were replaced before anyone took them
    assert source.dropped == 18 and source.live


def test_an_error_while_reading_reaches_the_consumer():
    with pytest.raises(GlintError, match="went away"):
        list(PrefetchSource(Frames(5, fail_at=3)))


def test_stopping_early_stops_the_reader_before_the_source_is_released():
    frames = Frames(1000)
    source = PrefetchSource(frames)
    for item in source:
        if item.index == 2:
            break
    source.close()
    assert frames.closed_while_reading is False and len(frames.read) < 1000


def test_a_video_file_decodes_through_the_prefetcher(tmp_path):
    path = tmp_path / "eye.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (64, 48), isColor=False)
    for i in range(5):
        writer.write(np.full((48, 64), 40 * i, np.uint8))
    writer.release()
    colour = [cv2.cvtColor(f.image, cv2.COLOR_BGR2GRAY) for f in open_source(str(path))]  # the usual way
    with PrefetchSource(open_source(str(path)), luma=False) as source:
        assert [np.array_equal(f.image, g) for f, g in zip(source, colour)] == [True] * 5
        assert not source.luma
    with PrefetchSource(open_source(str(path))) as source:
        got = list(source)
        assert source.luma  # by default an mp4v file (planar YUV) is decoded to its luma plane only
    assert [f.index for f in got] == list(range(5))
    # and it is exactly the grey the BGR decoding gives, also on levels the first frame lacks
    assert [f.image.ndim == 2 and np.array_equal(f.image, grey) for f, grey in zip(got, colour)] == [True] * 5


def test_luma_decoding_is_refused_for_a_colour_video_whose_grey_is_not_its_luma(tmp_path):
    path = tmp_path / "colour.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (64, 48))
    rng = np.random.default_rng(0)
    for _ in range(3):  # colour noise: subsampled chroma moves each pixel's BGR grey off its luma
        writer.write(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8))
    writer.release()
    colour = [cv2.cvtColor(f.image, cv2.COLOR_BGR2GRAY) for f in open_source(str(path))]
    with PrefetchSource(open_source(str(path))) as source:
        got = [f.image for f in source]
        assert not source.luma
    assert [np.array_equal(g, c) for g, c in zip(got, colour)] == [True] * 3


class SlowDetector:
    """Stands in for the detector: busy on the first frame until ``busy`` is set (so a live source must drop)."""

    def __init__(self, busy: threading.Event):
        self.busy = busy
        self.started = threading.Event()
        self.seen = []

    def process(self, image, t):
        from glintmarkers.pipeline.results import FrameResult, Pupil

        self.seen.append(int(image[0, 0]))
        self.started.set()
        if len(self.seen) == 1:
            self.busy.wait(WAIT_S)  # hold the first frame until the camera has delivered everything
        return FrameResult(t, len(self.seen) - 1, Pupil(None, 0.0, True), None, (), None, None)


def test_run_reports_the_sustained_rate_and_the_frames_a_live_camera_dropped():
    done = threading.Event()
    detector = SlowDetector(done)
    frames = Frames(12, live=True, after_first=detector.started)
    source = PrefetchSource(frames)
    watcher = threading.Thread(target=lambda: (_until(lambda: source.captured == 12, "capture"), done.set()))
    watcher.start()
    summary = run_stream(source, detector, [])
    watcher.join()
    assert detector.seen == [0, 11] and summary.frames == 2 and summary.dropped == 10 and summary.live
    text = summary.describe()
    assert "fps sustained" in text and "10 dropped" in text


def test_a_file_run_is_prefetched_and_reports_no_drops():
    summary = run_stream(Frames(4), SlowDetector(_set()), [])
    assert isinstance(summary, RunSummary) and summary.frames == 4 and summary.dropped == 0 and not summary.live
    assert "dropped" not in summary.describe()


def _set():
    event = threading.Event()
    event.set()
    return event


@pytest.mark.parametrize("which", range(3))
def test_the_fast_range_maps_are_the_tables(which):
    """Full range passes through and limited range truncated is one affine pass: the same grey as the table, every level."""
    levels = np.arange(256, dtype=np.uint8).reshape(16, 16)
    table = prefetch._RANGE_TABLES[which]
    assert np.array_equal(prefetch.to_full_range(levels.copy(), table), cv2.LUT(levels, table))
    learned = table.copy()
    learned[100] += 1  # a table corrected on a frame: looked up as it is
    assert np.array_equal(prefetch.to_full_range(levels.copy(), learned), cv2.LUT(levels, learned))
