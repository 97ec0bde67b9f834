"""The pipeline's output edge: result sinks (JSON Lines, CSV, overlay video).

Sinks take each :class:`~glintmarkers.pipeline.results.FrameResult` (and the frame, for the
overlay). File sinks write to a temporary file beside the target and rename it into place when
closed, so a reader never sees a torn file; an existing target is refused unless
``overwrite`` is set.
"""

from __future__ import annotations

import abc
import csv
import json
import os
import sys
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.fileio import AtomicOutput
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
        self._pending = None if path is None else AtomicOutput(path, overwrite=overwrite)
        self._handle = (stream or sys.stdout) if self._pending is None else open(self._pending.temp, "w", encoding="utf-8")

    def write(self, result: FrameResult, frame: np.ndarray | None) -> None:
        self._handle.write(json.dumps(result.to_dict(), separators=(",", ":")) + "\n")
        self._handle.flush()

    def close(self) -> None:
        if self._pending is not None:
            self._handle.close()
            self._pending.commit()

    def abort(self) -> None:
        if self._pending is not None:
            self._handle.close()
            self._pending.discard()


CSV_COLUMNS = (
    "t", "frame", "blink", "pupil_x", "pupil_y", "pupil_confidence", "gaze_x", "gaze_y", "gazed_id",
    "gazed_id_voted", "marker_id", "marker_name", "gazed", "glints", "error_px", "norm_t_m", "yaw_deg",
    "pitch_deg", "roll_deg", "distance_m",
)  # fmt: skip


class CsvSink(Sink):
    """One row per identified marker per frame (one row with empty marker fields when none)."""

    def __init__(self, path: str | os.PathLike[str], *, overwrite: bool = False):
        self._pending = AtomicOutput(path, overwrite=overwrite)
        self._handle = open(self._pending.temp, "w", encoding="utf-8", newline="")
        self._writer = csv.writer(self._handle)
        self._writer.writerow(CSV_COLUMNS)

    def write(self, result: FrameResult, frame: np.ndarray | None) -> None:
        for row in csv_rows(result):
            self._writer.writerow(row)

    def close(self) -> None:
        self._handle.close()
        self._pending.commit()

    def abort(self) -> None:
        self._handle.close()
        self._pending.discard()


def csv_rows(result: FrameResult) -> list[list[Any]]:
    """The CSV rows of one frame, in :data:`CSV_COLUMNS` order."""
    e = result.pupil.ellipse
    gaze = result.gaze_point
    head = [
        f"{result.t:.6f}", result.index, int(result.blink),
        "" if e is None else f"{e.cx:.3f}", "" if e is None else f"{e.cy:.3f}", f"{result.pupil.confidence:.3f}",
        "" if gaze is None else f"{gaze[0]:.3f}", "" if gaze is None else f"{gaze[1]:.3f}",
        _blank(result.gazed_id), _blank(result.gazed_id_voted),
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
    and large); drawing happens at the output scale. The suffix and the encoder are checked when
    the sink is made (a probe writer is opened on the temporary file), so a video that cannot be
    written is refused before any frame is processed.
    """

    def __init__(self, path: str | os.PathLike[str], fps: float, *, overwrite: bool = False, max_width: int = 1920):
        target = Path(path)
        codec = OVERLAY_CODECS.get(target.suffix.lower())
        if codec is None:
            raise GlintError(
                f"{target}: cannot write an overlay video with suffix {target.suffix or '(none)'!r}; "
                f"use one of {', '.join(OVERLAY_CODECS)}"
            )
        if not fps > 0:
            raise GlintError(f"{target}: the overlay frame rate must be positive, got {fps}")
        self._pending = AtomicOutput(target, overwrite=overwrite)
        self._fourcc = cv2.VideoWriter_fourcc(*codec)
        self._fps = fps
        self._max_width = max_width
        self._writer: cv2.VideoWriter | None = None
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
            writer = cv2.VideoWriter(str(self._pending.temp), self._fourcc, self._fps, (image.shape[1], image.shape[0]))
            if not writer.isOpened():
                self._pending.discard()
                raise GlintError(f"{self._pending.target}: OpenCV cannot write a video of {image.shape[1]}×{image.shape[0]} here")
            self._writer = writer
        self._writer.write(image)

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
