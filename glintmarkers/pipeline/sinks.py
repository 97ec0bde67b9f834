"""The pipeline's output edge: result sinks (JSON Lines, CSV, overlay video).

Sinks take each :class:`~glintmarkers.pipeline.results.FrameResult` (and the frame, for the
overlay). The logs (JSON Lines, CSV) are written to their final names as the run goes, one
complete record per frame handed to the system at once (:class:`~glintmarkers.fileio.StreamingOutput`):
``tail -f`` follows them, and however a run stops (the input's end, Ctrl-C, SIGTERM, SIGHUP,
an error, even a kill) they hold every frame written, up to the last complete line. A video is
only valid once finished, so the overlay goes to a temporary file renamed into place when the
sink is closed. An existing target is refused unless ``overwrite`` is set, and is left as it
was until the first frame arrives.
"""

from __future__ import annotations

import abc
import csv
import io
import json
import os
import sys
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.fileio import AtomicOutput, StreamingOutput
from glintmarkers.pipeline.overlay import draw_overlay
from glintmarkers.pipeline.results import FrameResult


class Sink(abc.ABC):
    """Base of the sinks: :meth:`write` every result, then :meth:`close` once."""

    @abc.abstractmethod
    def write(self, result: FrameResult, frame: np.ndarray | None) -> None:
        """Add one frame's result."""

    def close(self) -> None:
        """Finish the output."""

    def abort(self) -> None:
        """Give up: leave no output behind (a run that failed before it started)."""


class JsonlSink(Sink):
    """One JSON object per frame and line; to a file, or flushed to ``stream`` (stdout) live."""

    def __init__(self, path: str | os.PathLike[str] | None = None, *, overwrite: bool = False, stream: IO[str] | None = None):
        self._file = None if path is None else StreamingOutput(path, overwrite=overwrite)
        self._stream = stream or sys.stdout

    def write(self, result: FrameResult, frame: np.ndarray | None) -> None:
        line = json.dumps(result.to_dict(), separators=(",", ":")) + "\n"
        if self._file is not None:
            self._file.write(line)
        else:
            self._stream.write(line)
            self._stream.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()

    def abort(self) -> None:
        if self._file is not None:
            self._file.close(create=False)


CSV_COLUMNS = (
    "t", "frame", "blink", "pupil_x", "pupil_y", "pupil_confidence", "gaze_x", "gaze_y", "gazed_id",
    "gazed_id_voted", "gazed_reason", "marker_id", "marker_name", "gazed", "glints", "error_px", "norm_t_m",
    "yaw_deg", "pitch_deg", "roll_deg", "distance_m",
)  # fmt: skip


class CsvSink(Sink):
    """One row per identified marker per frame (one row with empty marker fields when none).

    A frame's rows go to the file in one write, after the header, so the file always ends with
    a frame's last row.
    """

    def __init__(self, path: str | os.PathLike[str], *, overwrite: bool = False):
        self._file = StreamingOutput(path, overwrite=overwrite)

    def write(self, result: FrameResult, frame: np.ndarray | None) -> None:
        rows = csv_rows(result)
        self._file.write(_csv_text(rows if self._file.started else [list(CSV_COLUMNS), *rows]))

    def close(self) -> None:
        if not self._file.started:
            self._file.write(_csv_text([list(CSV_COLUMNS)]))
        self._file.close()

    def abort(self) -> None:
        self._file.close(create=False)


def _csv_text(rows: list[list[Any]]) -> str:
    buffer = io.StringIO(newline="")
    csv.writer(buffer).writerows(rows)
    return buffer.getvalue()


def csv_rows(result: FrameResult) -> list[list[Any]]:
    """The CSV rows of one frame, in :data:`CSV_COLUMNS` order."""
    e = result.pupil.ellipse
    gaze = result.gaze_point
    head = [
        f"{result.t:.6f}", result.index, int(result.blink),
        "" if e is None else f"{e.cx:.3f}", "" if e is None else f"{e.cy:.3f}", f"{result.pupil.confidence:.3f}",
        "" if gaze is None else f"{gaze[0]:.3f}", "" if gaze is None else f"{gaze[1]:.3f}",
        _blank(result.gazed_id), _blank(result.gazed_id_voted), _blank(result.gazed_reason),
    ]  # fmt: skip
    if not result.markers:
        return [head + [""] * (len(CSV_COLUMNS) - len(head))]
    rows = []
    for m in result.markers:
        ypr = m.yaw_pitch_roll_deg or (None, None, None)
        rows.append(
            head
            + [m.id, m.name, int(m.gazed), len(m.glints), f"{m.error_px:.4f}", "" if m.pose is None else f"{m.pose.norm_t:.6f}"]
            + [_blank(v, "{:.3f}") for v in ypr]
            + [_blank(m.distance_m, "{:.4f}")]
        )
    return rows


def _blank(value: Any, fmt: str = "{}") -> str:
    return "" if value is None else fmt.format(value)


#: Overlay video suffixes and the codec each is written with.
OVERLAY_CODECS = {".mp4": "mp4v", ".m4v": "mp4v", ".mov": "mp4v", ".avi": "MJPG", ".mkv": "MJPG"}


class OverlaySink(Sink):
    """A video of the frames with the pupil, gaze point, glints and marker IDs drawn on them.

    Frames wider than ``max_width`` are scaled down first (a 4K overlay would be slow to encode
    and large); drawing happens at the output scale. The video takes the size of the first frame
    drawn; a later frame of another size (an image folder of mixed sizes) is scaled to fit it and
    centred on black bars, never dropped (a video writer silently drops frames of another size).
    The suffix and the encoder are checked when the sink is made (a probe writer is opened on
    the temporary file), so a video that cannot be written is refused before any frame is
    processed.
    """

    def __init__(self, path: str | os.PathLike[str], fps: float, *, overwrite: bool = False, max_width: int = 1920):
        target = Path(path)
        codec = OVERLAY_CODECS.get(target.suffix.lower())
        if codec is None:
            raise GlintError(
                f"{target}: cannot write an overlay video with suffix {target.suffix or '(none)'!r}; "
                f"use one of {', '.join(OVERLAY_CODECS)}"
            )
        if not 0 < fps < float("inf"):
            raise GlintError(f"{target}: the overlay frame rate must be a positive number, got {fps:g}")
        self._pending = AtomicOutput(target, overwrite=overwrite)
        self._fourcc = cv2.VideoWriter_fourcc(*codec)
        self._fps = fps
        self._max_width = max_width
        self._writer: cv2.VideoWriter | None = None
        self._size: tuple[int, int] | None = None
        probe = cv2.VideoWriter(str(self._pending.temp), self._fourcc, fps, (64, 64))
        opened = probe.isOpened()
        probe.release()
        if not opened:
            self._pending.discard()
            raise GlintError(f"{target}: OpenCV cannot write a {codec} video here")

    def write(self, result: FrameResult, frame: np.ndarray | None) -> None:
        if frame is None:
            return
        image = draw_overlay(frame, result, self._max_width)
        if self._writer is None:
            self._size = (image.shape[1], image.shape[0])
            writer = cv2.VideoWriter(str(self._pending.temp), self._fourcc, self._fps, self._size)
            if not writer.isOpened():
                self._pending.discard()
                raise GlintError(f"{self._pending.target}: OpenCV cannot write a video of {self._size[0]}×{self._size[1]} here")
            self._writer = writer
        self._writer.write(fit_frame(image, self._size))

    def close(self) -> None:
        if self._writer is None:
            self._pending.discard()
            return
        self._writer.release()
        self._pending.commit()

    def abort(self) -> None:
        if self._writer is not None:
            self._writer.release()
        self._pending.discard()


def fit_frame(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``image`` scaled to fit ``size`` (width, height) with its aspect kept, centred on black bars.

    >>> fit_frame(np.full((10, 40, 3), 255, np.uint8), (20, 20)).shape
    (20, 20, 3)
    """
    width, height = size
    if (image.shape[1], image.shape[0]) == (width, height):
        return image
    scale = min(width / image.shape[1], height / image.shape[0])
    w, h = max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale))
    out = np.zeros((height, width, 3), np.uint8)
    x0, y0 = (width - w) // 2, (height - h) // 2
    out[y0 : y0 + h, x0 : x0 + w] = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    return out
