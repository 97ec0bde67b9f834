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


@dataclass(frozen=True)
class CameraSettings:
    """What to ask of a live (UVC) camera; ``None`` leaves the camera's own setting.

    ``exposure`` is in the driver's units (V4L2 on Linux: 100 µs steps; DirectShow: log2
    seconds) and turns auto exposure off. The camera may round or refuse a request:
    :func:`apply_camera_settings` reports what it got.
    """

    width: int | None = None
    height: int | None = None
    fps: float | None = None
    exposure: float | None = None
    gain: float | None = None


def apply_camera_settings(capture, settings: CameraSettings, label: str) -> list[str]:
    """Ask ``capture`` for ``settings``; returns a warning for each setting the camera did not take."""
    requests = []
    if settings.width is not None and settings.height is not None:
        requests += [("width", cv2.CAP_PROP_FRAME_WIDTH, settings.width), ("height", cv2.CAP_PROP_FRAME_HEIGHT, settings.height)]
    if settings.fps is not None:
        requests.append(("fps", cv2.CAP_PROP_FPS, settings.fps))
    if settings.exposure is not None:
        capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, 1)  # V4L2: 1 = manual (3 = auto)
        requests.append(("exposure", cv2.CAP_PROP_EXPOSURE, settings.exposure))
    if settings.gain is not None:
        requests.append(("gain", cv2.CAP_PROP_GAIN, settings.gain))
    for _, prop, value in requests:
        capture.set(prop, float(value))
    warnings = []
    for name, prop, value in requests:
        got = capture.get(prop)
        if abs(got - float(value)) > 1e-3 * max(1.0, abs(float(value))):
            warnings.append(f"warning: {label}: asked for {name} {value:g}, the camera gives {got:g}")
    return warnings


class VideoSource(FrameSource):
    """Frames of a video file or a live camera (``cv2.VideoCapture``).

    Files report their own timestamps; a live camera's frames are stamped with the time since
    the first one. Up to ``max_bad`` consecutive undecodable frames inside a file are reported as
    corrupt and skipped; the stream ends at the file's end. ``settings`` (live cameras) are
    applied on opening; the ones the camera did not take are in :attr:`warnings`.
    """

    def __init__(self, spec: str | int, *, live: bool, max_bad: int = 25, settings: CameraSettings | None = None):
        self.capture = cv2.VideoCapture(spec)
        self.live = live
        self.label = f"camera:{spec}" if live else str(spec)
        if not self.capture.isOpened():
            raise GlintError(f"{self.label}: cannot open this {'camera' if live else 'video file'}")
        self.warnings = [] if settings is None else apply_camera_settings(self.capture, settings, self.label)
        count = int(self.capture.get(cv2.CAP_PROP_FRAME_COUNT))
        self.total = None if live or count <= 0 else count
        fps = self.capture.get(cv2.CAP_PROP_FPS)
        self.fps = fps if fps and fps > 0 else 15.0
        self.max_bad = max_bad
        self._raw = False

    def decode_luma(self) -> None:
        """Decode planar-YUV frames to their luma plane only from now on (raw, not range-mapped:
        :func:`glintmarkers.pipeline.prefetch.luma_table` checks and maps it)."""
        with quiet_opencv():  # OpenCV warns on switching, and on a raw frame until a warning gets through
            self.capture.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        self._raw = True

    def __iter__(self) -> Iterator[SourceFrame]:
        index, bad, start = 0, 0, None
        while True:
            if self._raw:
                with quiet_opencv():
                    ok, image = self.capture.read()
            else:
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


class quiet_opencv:
    """OpenCV's log held at errors for a ``with`` block, its level restored after (the level is
    the process's: keep the block short)."""

    def __enter__(self) -> None:
        self._level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)

    def __exit__(self, *exc: object) -> None:
        cv2.utils.logging.setLogLevel(self._level)


def open_source(spec: str, *, fps: float = 15.0, eye: int | None = None, camera: CameraSettings | None = None) -> FrameSource:
    """A source from a command-line INPUT.

    ``camera:N`` (a UVC camera by index, with ``camera`` settings), ``pupil-capture:HOST[:PORT]``
    (Pupil Capture's live frame publisher), a Pupil recording folder (``eye0.mp4`` +
    ``eye0_timestamps.npy``; ``eye`` picks the eye), a folder of images, or a video file.
    """
    from glintmarkers.pipeline import pupil_labs

    if spec.startswith("camera:"):
        number = spec.removeprefix("camera:")
        if not number.isdigit():
            raise GlintError(f"{spec}: a live camera is camera:N with N a device number, e.g. camera:0")
        return VideoSource(int(number), live=True, settings=camera)
    if spec.startswith("pupil-capture:"):
        host, _, port = spec.removeprefix("pupil-capture:").partition(":")
        if not host or (port and not port.isdigit()):
            raise GlintError(f"{spec}: Pupil Capture is pupil-capture:HOST[:PORT], e.g. pupil-capture:127.0.0.1:50020")
        return pupil_labs.PupilCaptureSource(host, int(port or pupil_labs.DEFAULT_REMOTE_PORT), eye or 0)
    path = Path(spec)
    if path.is_dir() and (eye is not None or pupil_labs.is_pupil_recording(path)):
        return pupil_labs.PupilRecording(path, eye)
    if path.is_dir():
        return ImageFolder(path, fps)
    if not path.exists():
        raise GlintError(f"{spec}: no such file or folder")
    return VideoSource(str(path), live=False)
