"""The pipeline's edges: frame sources (video file, image folder, live camera) and result sinks.

Sources yield :class:`SourceFrame` records; a frame that cannot be decoded comes through with
``image=None`` so the caller can warn and go on. An input that cannot be opened at all raises
:class:`~glintmarkers.errors.GlintError` (one line, exit 1 on the command line).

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
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.fileio import AtomicOutput
from glintmarkers.pipeline.pupil import to_grey
from glintmarkers.pipeline.results import FrameResult

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")


@dataclass(frozen=True)
class SourceFrame:
    """One frame from a source: its position, time (s), pixels (``None`` if corrupt) and label."""

    index: int
    t: float
    image: np.ndarray | None
    label: str


class FrameSource(abc.ABC):
    """Base of the sources: iterate for frames; ``total`` is the frame count when known."""

    total: int | None = None
    fps: float = 15.0

    @abc.abstractmethod
    def __iter__(self) -> Iterator[SourceFrame]:
        """The frames, in order."""

    def close(self) -> None:
        """Release the device or file."""

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ImageFolder(FrameSource):
    """The images of a folder in name order, at ``fps`` (their times are ``index / fps``)."""

    def __init__(self, folder: Path, fps: float = 15.0):
        self.paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.paths:
            raise GlintError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)}) in this folder")
        self.total = len(self.paths)
        self.fps = fps

    def __iter__(self) -> Iterator[SourceFrame]:
        for i, path in enumerate(self.paths):
            yield SourceFrame(i, i / self.fps, read_grey8(path), path.name)


def read_grey8(path: Path) -> np.ndarray | None:
    """An image file as 8-bit grey, or ``None`` when it cannot be decoded.

    Read unchanged and then reduced by :func:`~glintmarkers.pipeline.pupil.to_grey`, so a 16-bit
    PNG keeps its levels (``>> 8``) instead of saturating, and an alpha channel is dropped.
    """
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        return None
    try:
        return to_grey(image)
    except GlintError:
        return None


class VideoSource(FrameSource):
    """Frames of a video file or a live camera (``cv2.VideoCapture``).

    Files report their own timestamps; a live camera's frames are stamped with the time since
    the first one. Up to ``max_bad`` consecutive undecodable frames inside a file are reported as
    corrupt and skipped; the stream ends at the file's end.
    """

    def __init__(self, spec: str | int, *, live: bool, max_bad: int = 25):
        self.capture = cv2.VideoCapture(spec)
        self.live = live
        self.label = f"camera:{spec}" if live else str(spec)
        if not self.capture.isOpened():
            raise GlintError(f"{self.label}: cannot open this {'camera' if live else 'video file'}")
        count = int(self.capture.get(cv2.CAP_PROP_FRAME_COUNT))
        self.total = None if live or count <= 0 else count
        fps = self.capture.get(cv2.CAP_PROP_FPS)
        self.fps = fps if fps and fps > 0 else 15.0
        self.max_bad = max_bad

    def __iter__(self) -> Iterator[SourceFrame]:
        index, bad, start = 0, 0, None
        while True:
            ok, image = self.capture.read()
            if not ok:
                if self.live or self.total is None or index >= self.total or bad >= self.max_bad:
                    return
                bad += 1
                yield SourceFrame(index, index / self.fps, None, f"{self.label}#{index}")
                index += 1
                continue
            bad = 0
            if self.live:
                now = time.monotonic()
                start = now if start is None else start
                t = now - start
            else:
                ms = self.capture.get(cv2.CAP_PROP_POS_MSEC)
                t = ms / 1000.0 if ms > 0 or index == 0 else index / self.fps
            yield SourceFrame(index, t, image, f"{self.label}#{index}")
            index += 1

    def close(self) -> None:
        self.capture.release()


def open_source(spec: str, *, fps: float = 15.0) -> FrameSource:
    """A source from a command-line INPUT: ``camera:N``, a folder of images, or a video file."""
    if spec.startswith("camera:"):
        number = spec.removeprefix("camera:")
        if not number.isdigit():
            raise GlintError(f"{spec}: a live camera is camera:N with N a device number, e.g. camera:0")
        return VideoSource(int(number), live=True)
    path = Path(spec)
    if path.is_dir():
        return ImageFolder(path, fps)
    if not path.exists():
        raise GlintError(f"{spec}: no such file or folder")
    return VideoSource(str(path), live=False)


# ---- sinks ---------------------------------------------------------------------------------------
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


def draw_overlay(frame: np.ndarray, result: FrameResult, max_width: int = 1920) -> np.ndarray:
    """A BGR copy of ``frame`` at most ``max_width`` wide with the frame's findings drawn on it.

    The pupil region is also shown enlarged in the top-right corner, where the glints of a
    marker 2–4 m away (a few tens of pixels in a 4K frame) can be told apart.
    """
    image = frame if frame.ndim == 3 else cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    scale = min(1.0, max_width / image.shape[1])
    out = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) if scale < 1 else image.copy()
    _draw_findings(out, result, scale, (0.0, 0.0), labels=False)
    e = result.pupil.ellipse
    if e is not None and not result.blink:
        half = 0.6 * e.major
        x0, y0 = max(0, int(e.cx - half)), max(0, int(e.cy - half))
        x1, y1 = min(image.shape[1], int(e.cx + half)), min(image.shape[0], int(e.cy + half))
        side = out.shape[0] // 2
        if x1 > x0 and y1 > y0:
            zoom = side / max(x1 - x0, y1 - y0)
            inset = cv2.resize(image[y0:y1, x0:x1], None, fx=zoom, fy=zoom, interpolation=cv2.INTER_LINEAR)
            _draw_findings(inset, result, zoom, (x0, y0), labels=True)
            h, w = inset.shape[:2]
            out[:h, out.shape[1] - w :] = inset
            cv2.rectangle(out, (out.shape[1] - w, 0), (out.shape[1] - 1, h - 1), (255, 255, 255), 1)
    status = f"t={result.t:.2f}s  gazed={result.gazed_id}  voted={result.gazed_id_voted}" + ("  BLINK" if result.blink else "")
    thick = max(1, round(out.shape[1] / 1280))
    cv2.putText(
        out, status, (10, out.shape[0] - 12 * thick), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * thick, (255, 255, 255), thick, cv2.LINE_AA
    )
    return out


def _draw_findings(image: np.ndarray, result: FrameResult, scale: float, origin: tuple[float, float], *, labels: bool) -> None:
    """Draw the pupil, gaze point, glints and IDs of ``result`` on ``image`` (frame px → image px)."""
    thick = max(1, round(image.shape[1] / 640))

    def at(xy: tuple[float, float]) -> tuple[int, int]:
        return (round((xy[0] - origin[0] + 0.5) * scale - 0.5), round((xy[1] - origin[1] + 0.5) * scale - 0.5))

    e = result.pupil.ellipse
    if e is not None:
        colour = (0, 0, 255) if result.blink else (0, 255, 0)
        cv2.ellipse(image, (at(e.centre), (e.width * scale, e.height * scale), e.angle), colour, thick, cv2.LINE_AA)
    if result.gaze_point is not None:
        cv2.drawMarker(image, at(result.gaze_point), (255, 255, 0), cv2.MARKER_CROSS, 10 * thick, thick)
    for m in result.markers:
        colour = (0, 200, 255) if m.gazed else (255, 128, 0)
        for g in m.glints:
            cv2.circle(
                image, at(g), max(2, round(0.6 * scale)) if labels else thick, colour, -1 if not labels else thick, cv2.LINE_AA
            )
        if labels:
            x = max(at(g)[0] for g in m.glints)
            y = min(at(g)[1] for g in m.glints)
            cv2.putText(
                image,
                str(m.id),
                (x + 4 * thick, y + 4 * thick),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45 * thick,
                colour,
                thick,
                cv2.LINE_AA,
            )
