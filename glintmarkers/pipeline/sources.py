"""The pipeline's input edge: frame sources (video file, image folder, live camera).

Sources yield :class:`SourceFrame` records; a frame that cannot be decoded comes through with
``image=None`` so the caller can warn and go on. An input that cannot be opened at all raises
:class:`~glintmarkers.errors.GlintError` (one line, exit 1 on the command line).
"""

from __future__ import annotations

import abc
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.pipeline.pupil import to_grey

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
