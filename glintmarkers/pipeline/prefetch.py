"""Decode or capture frames on a second thread, so decoding overlaps detection on two cores.

:class:`PrefetchSource` wraps any :class:`~glintmarkers.pipeline.sources.FrameSource`. A
background thread pulls frames from it and reduces them to 8-bit grey
(:func:`~glintmarkers.pipeline.pupil.to_grey`) while the detector works on the previous one;
OpenCV's decoders and colour conversions release the interpreter lock, so the two really run
at once.

- **A file or a folder** is read ahead by at most ``depth`` frames and never loses one: when the
  detector falls behind, the reader waits (back-pressure).
- **A live camera** must not queue: a queued frame is an old frame, and latency would grow
  without bound. The reader keeps capturing at the camera's rate and keeps only the newest
  frame; a frame replaced before the detector took it is *dropped* and counted
  (:attr:`PrefetchSource.dropped`), so a run reports how far behind it was.
- **A video file** whose frames are planar YUV (MPEG-4, H.264, ... as ``cv2.VideoCapture``
  decodes them) is decoded to its luma plane only (``luma=True``, the default), mapped to
  full range by a table: the grey the detector wants without FFmpeg's conversion to BGR and
  OpenCV's back to grey (about a third of a 4K mp4v frame's decoding CPU, measured by
  ``benchmarks/bench_pipeline.py speed --video``). The first frame is decoded both ways when
  the file is opened; the table is the range mapping FFmpeg's BGR conversion applies
  (limited range truncated, as libswscale does, or full range), corrected to the grey the BGR
  path gave for every level that frame holds, and the luma path is used only when the two
  then agree within ``LUMA_TOLERANCE`` DN. On a grey video (an NIR eye camera's) they agree
  exactly (every frame of the benchmark's 4K mp4v clip), so the detector sees the frames the
  BGR path would give it; a colour video whose BGR grey is not its luma keeps the BGR path.

Examples
--------
>>> import numpy as np
>>> from glintmarkers.pipeline.sources import FrameSource, SourceFrame
>>> class Frames(FrameSource):
...     def __iter__(self):
...         for i in range(3):
...             yield SourceFrame(i, i / 15.0, np.full((4, 4, 3), 10 * i, np.uint8), f"#{i}")
>>> with PrefetchSource(Frames()) as source:
...     [(f.index, f.image.shape) for f in source]
[(0, (4, 4)), (1, (4, 4)), (2, (4, 4))]
"""

from __future__ import annotations

import abc
import queue
import threading
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.pipeline.pupil import to_grey
from glintmarkers.pipeline.sources import FrameSource, SourceFrame, VideoSource, quiet_opencv

#: How long (s) a waiting thread sleeps before looking whether it was asked to stop.
_POLL_S = 0.05
#: Largest difference (DN) between luma-only and BGR-then-grey decoding of a file's first frame
#: for which the luma path is used (another build's rounding may differ by one on levels that frame lacks).
LUMA_TOLERANCE = 2
#: Video (MPEG, "limited") range luma 16–235 to full range 0–255, truncated as libswscale's
#: BGR conversion does (then rounded, for another build), and full range unchanged.
_LEVELS = np.arange(256)
_LIMITED_GAIN = 255.0 / 219.0
#: Added to the half-pixel offset that turns rounding into truncation: below the map's smallest
#: fraction (1/219), above float32's error on it.
_TRUNCATE = 1e-3
_RANGE_TABLES = tuple(
    np.clip(table, 0, 255).astype(np.uint8)
    for table in (np.floor((_LEVELS - 16) * _LIMITED_GAIN), np.round((_LEVELS - 16) * _LIMITED_GAIN), _LEVELS)
)


class PrefetchSource(FrameSource):
    """Frames of ``source``, read on a background thread (see the module docstring).

    Parameters
    ----------
    source : FrameSource
        What to read; closed with this source.
    live : bool or None
        Keep only the newest frame and count the dropped ones (a camera); ``None`` takes the
        source's own ``live`` attribute (false when it has none).
    depth : int
        Frames read ahead of the detector for a file or folder.
    grey : bool
        Reduce frames to 8-bit grey on the reading thread (the detector's input).
    luma : bool
        With ``grey``, decode a planar-YUV video file to its luma plane only when that gives
        the BGR path's grey (see the module docstring); false always decodes to BGR.
    """

    def __init__(self, source: FrameSource, *, live: bool | None = None, depth: int = 2, grey: bool = True, luma: bool = True):
        if depth < 1:
            raise GlintError(f"prefetch depth must be at least 1, got {depth}")
        self.source = source
        self.live = bool(getattr(source, "live", False)) if live is None else live
        self.depth = depth
        self.grey = grey
        self.use_luma = luma
        self.total = source.total
        self.fps = source.fps
        #: Frames the reading thread handed over (taken since, waiting, or dropped).
        self.captured = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._channel: _Channel | None = None

    @property
    def dropped(self) -> int:
        """Live frames replaced by a newer one before the detector took them (0 for files)."""
        return 0 if self._channel is None else self._channel.dropped

    def __iter__(self) -> Iterator[SourceFrame]:
        if self._thread is not None:
            raise GlintError("a prefetched source can be iterated once")
        self._luma = luma_table(self.source) if self.grey and self.use_luma else None
        channel: _Channel = _Latest() if self.live else _Queue(self.depth)
        self._channel = channel
        self._thread = threading.Thread(target=self._read, args=(channel,), name="glintmarkers-prefetch", daemon=True)
        self._thread.start()
        try:
            while True:
                item = channel.take(self._stop)
                if item is _END:
                    break
                if isinstance(item, _Failure):
                    raise item.error
                yield item
        finally:
            self._halt()

    def _read(self, channel: _Channel) -> None:
        """The reading thread: frames from the source into the channel until the end or a stop."""
        try:
            for item in self.source:
                if self._stop.is_set():
                    break
                if self.grey and item.image is not None:
                    item = replace(item, image=self._grey(item.image))
                channel.give(item, self._stop)
                self.captured += 1
        except BaseException as error:  # handed to the consuming thread, which raises it
            channel.give(_Failure(error), self._stop)
        finally:
            channel.give(_END, self._stop, last=True)

    def _grey(self, image: np.ndarray) -> np.ndarray | None:
        """8-bit grey (luma mapped to full range on the luma path); ``None`` for an unusable frame."""
        if self._luma is not None and image.ndim == 2:
            return to_full_range(image, self._luma)
        try:
            return to_grey(image)
        except GlintError:
            return None

    @property
    def luma(self) -> bool:
        """Whether the video is decoded to its luma plane only (known once iteration began)."""
        return getattr(self, "_luma", None) is not None

    def _halt(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join()

    def close(self) -> None:
        """Stop the reading thread, then release the wrapped source (never while it is being read)."""
        self._halt()
        self.source.close()


def luma_table(source: FrameSource) -> np.ndarray | None:
    """Switch a video file's decoder to luma only, if that gives the grey BGR decoding gives.

    Returns the table mapping its luma to full-range grey (``cv2.LUT``), or ``None`` (and the
    source untouched) for anything but a :class:`VideoSource` file not yet read whose first
    frame decodes, both ways, to the same grey within :data:`LUMA_TOLERANCE` DN. The table is
    the range mapping closest to the BGR path on that frame, with every level the frame holds
    mapped to the grey the BGR path gave it (when that is one grey per level).
    """
    if not isinstance(source, VideoSource) or source.live or not Path(source.label).is_file():
        return None
    if source.capture.get(cv2.CAP_PROP_POS_FRAMES) != 0:
        return None
    colour, plane = cv2.VideoCapture(source.label), cv2.VideoCapture(source.label)
    try:
        with quiet_opencv():  # OpenCV warns that raw planes are "at your own risk": the check below is ours
            plane.set(cv2.CAP_PROP_CONVERT_RGB, 0)
            ok_plane, y = plane.read()
        ok_colour, bgr = colour.read()
    finally:
        colour.release()
        plane.release()
    if not (ok_colour and ok_plane) or y.ndim != 2 or y.shape != bgr.shape[:2]:
        return None
    grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    table = _fitted_table(y, grey)
    if np.abs(cv2.LUT(y, table).astype(np.int16) - grey).max() > LUMA_TOLERANCE:
        return None
    source.decode_luma()
    return table


def _fitted_table(y: np.ndarray, grey: np.ndarray) -> np.ndarray:
    """The range table that maps luma ``y`` closest to ``grey`` (fewest pixels off), with each
    level of ``y`` that the frame shows as one grey set to that grey."""
    pixels = [np.count_nonzero(cv2.LUT(y, table) != grey) for table in _RANGE_TABLES]
    table = _RANGE_TABLES[int(np.argmin(pixels))].copy()
    pairs = np.unique(y.astype(np.int32).ravel() * 256 + grey.ravel())
    levels, counts = np.unique(pairs // 256, return_counts=True)
    single = np.isin(pairs // 256, levels[counts == 1])
    table[pairs[single] // 256] = pairs[single] % 256
    return table


def to_full_range(luma: np.ndarray, table: np.ndarray) -> np.ndarray:
    """A decoded luma plane (the decoder's own buffer, overwritten) through ``table``.

    The standard tables take the fast way: full range is returned as it is, and limited range
    truncated is one affine pass (``cv2.addWeighted``, which rounds: the half-pixel offset
    makes that the truncation, exact since the map's fractions are multiples of 1/219), about
    half a table lookup's time on a 4K frame; any other table is a lookup.
    """
    if table is _RANGE_TABLES[2] or np.array_equal(table, _RANGE_TABLES[2]):
        return luma
    if np.array_equal(table, _RANGE_TABLES[0]):
        return cv2.addWeighted(luma, _LIMITED_GAIN, luma, 0.0, -16.0 * _LIMITED_GAIN - 0.5 + _TRUNCATE, dst=luma)
    return cv2.LUT(luma, table, dst=luma)


class _Failure:
    """An exception raised on the reading thread, carried to the consuming one."""

    def __init__(self, error: BaseException):
        self.error = error


_END = object()


class _Channel(abc.ABC):
    """Hands items from the reading thread to the consuming one."""

    dropped = 0

    @abc.abstractmethod
    def give(self, item: object, stop: threading.Event, last: bool = False) -> None:
        """Hand ``item`` over (``last``: the end of the stream), unless ``stop`` is set meanwhile."""

    @abc.abstractmethod
    def take(self, stop: threading.Event) -> object:
        """The next item, or the end once ``stop`` is set."""


class _Queue(_Channel):
    """At most ``depth`` items in flight; the reader waits for room (nothing is lost)."""

    def __init__(self, depth: int):
        self._items: queue.Queue = queue.Queue(maxsize=depth)

    def give(self, item: object, stop: threading.Event, last: bool = False) -> None:
        while not stop.is_set():
            try:
                self._items.put(item, timeout=_POLL_S)
                return
            except queue.Full:
                continue

    def take(self, stop: threading.Event) -> object:
        while True:
            try:
                return self._items.get(timeout=_POLL_S)
            except queue.Empty:
                if stop.is_set():
                    return _END


class _Latest(_Channel):
    """One slot holding the newest frame; a frame replaced before it was taken is dropped.

    The end of the stream and a failure are never replaced: they wait for the consumer.
    """

    def __init__(self):
        self._slot: object | None = None
        self._final: list[object] = []
        self._ready = threading.Condition()
        self.dropped = 0

    def give(self, item: object, stop: threading.Event, last: bool = False) -> None:
        with self._ready:
            if last or isinstance(item, _Failure):
                self._final.append(item)
            else:
                if self._slot is not None:
                    self.dropped += 1
                self._slot = item
            self._ready.notify()

    def take(self, stop: threading.Event) -> object:
        with self._ready:
            while self._slot is None and not self._final:
                if stop.is_set():
                    return _END
                self._ready.wait(_POLL_S)
            if self._slot is not None:
                item, self._slot = self._slot, None
                return item
            return self._final.pop(0)
