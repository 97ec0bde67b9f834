"""Pupil Labs inputs: Core/Capture recording folders and Pupil Capture's live frame publisher.

A **recording folder** (what Pupil Capture writes) holds ``eye0.mp4`` / ``eye1.mp4`` with
``eye0_timestamps.npy`` / ``eye1_timestamps.npy``: one float64 per frame, in Pupil time
(seconds). :class:`PupilRecording` plays one eye's video and stamps each frame with its
recorded timestamp, so results line up with everything else Pupil recorded.

**Live**, Pupil Capture's network API: :class:`PupilCaptureSource` asks Pupil Remote (default
port 50020) for its publisher port, starts the Frame Publisher plugin (grey frames) and
subscribes to ``frame.eye.<N>``; each frame carries its Pupil timestamp. It needs ``pyzmq`` and
``msgpack`` (``pip install "glintmarkers[pupil]"``).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.pipeline.sources import FrameSource, SourceFrame, VideoSource

#: Eye videos a Pupil recording may hold, in the order they are looked for.
EYE_VIDEOS = ("eye0.mp4", "eye1.mp4", "eye0.mjpeg", "eye1.mjpeg")
DEFAULT_REMOTE_PORT = 50020


def is_pupil_recording(folder: Path) -> bool:
    """Whether ``folder`` looks like a Pupil Capture recording (an eye video with its timestamps)."""
    return any((folder / name).is_file() and _timestamps_path(folder / name).is_file() for name in EYE_VIDEOS)


def _timestamps_path(video: Path) -> Path:
    return video.with_name(f"{video.stem}_timestamps.npy")


class PupilRecording(FrameSource):
    """One eye of a Pupil Capture recording folder, each frame stamped with its recorded Pupil time.

    Parameters
    ----------
    folder : Path
        The recording folder.
    eye : int or None
        0 or 1; ``None`` takes eye 0 when it was recorded, else eye 1.
    """

    def __init__(self, folder: Path, eye: int | None = None):
        videos = [folder / f"eye{e}{ext}" for e in ((0, 1) if eye is None else (eye,)) for ext in (".mp4", ".mjpeg")]
        found = [v for v in videos if v.is_file()]
        if not found:
            raise GlintError(f"{folder}: no {' or '.join(v.name for v in videos)} in this Pupil recording")
        self.video = found[0]
        self.eye = int(self.video.stem[-1])
        stamps = _timestamps_path(self.video)
        if not stamps.is_file():
            raise GlintError(f"{stamps}: missing (Pupil Capture writes it beside {self.video.name})")
        try:
            self.timestamps = np.load(stamps, allow_pickle=False).astype(float).ravel()
        except (ValueError, OSError) as error:
            raise GlintError(f"{stamps}: not a NumPy array of timestamps ({error})") from None
        if len(self.timestamps) == 0 or not np.all(np.isfinite(self.timestamps)):
            raise GlintError(f"{stamps}: empty or not finite")
        self._video = VideoSource(str(self.video), live=False)
        self.label = str(self.video)
        frames = self._video.total
        self.total = len(self.timestamps) if frames is None else min(frames, len(self.timestamps))
        self.fps = float(1.0 / np.median(np.diff(self.timestamps))) if len(self.timestamps) > 1 else self._video.fps
        #: Frames of the video without a timestamp (or timestamps without a frame), reported, not guessed.
        self.unmatched = 0 if frames is None else abs(frames - len(self.timestamps))

    def __iter__(self) -> Iterator[SourceFrame]:
        for item in self._video:
            if item.index >= len(self.timestamps):
                return
            yield SourceFrame(item.index, float(self.timestamps[item.index]), item.image, item.label)

    def close(self) -> None:
        self._video.close()


class PupilCaptureSource(FrameSource):
    """Live eye frames from Pupil Capture's Frame Publisher over its network API.

    Parameters
    ----------
    host, port : str, int
        Where Pupil Remote listens (Pupil Capture's "Network API" plugin; default 127.0.0.1:50020).
    eye : int
        Which eye camera (0 or 1).
    timeout_s : float
        How long to wait for Pupil Remote's answers and for each frame before giving up.
    """

    live = True

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_REMOTE_PORT, eye: int = 0, *, timeout_s: float = 5.0):
        try:
            import msgpack
            import zmq
        except ImportError:
            raise GlintError('Pupil Capture input needs pyzmq and msgpack: pip install "glintmarkers[pupil]"') from None
        self.label = f"pupil-capture:{host}:{port}/eye{eye}"
        self.total = None
        self.fps = 120.0
        self._msgpack = msgpack
        self._zmq = zmq
        self._timeout_ms = int(timeout_s * 1000)
        self._context = zmq.Context.instance()
        self._remote = self._context.socket(zmq.REQ)
        self._remote.setsockopt(zmq.LINGER, 0)
        self._remote.setsockopt(zmq.RCVTIMEO, self._timeout_ms)
        self._remote.setsockopt(zmq.SNDTIMEO, self._timeout_ms)
        self._remote.connect(f"tcp://{host}:{port}")
        self._frames = None
        try:
            sub_port = self._ask("SUB_PORT")
            self._ask_notify({"subject": "start_plugin", "name": "Frame_Publisher", "args": {"format": "gray"}})
            self._frames = self._context.socket(zmq.SUB)
            self._frames.setsockopt(zmq.LINGER, 0)
            self._frames.setsockopt(zmq.RCVTIMEO, self._timeout_ms)
            self._frames.connect(f"tcp://{host}:{sub_port}")
            self._frames.setsockopt_string(zmq.SUBSCRIBE, f"frame.eye.{eye}")
        except BaseException:
            self.close()
            raise

    def _ask(self, request: str) -> str:
        try:
            self._remote.send_string(request)
            return self._remote.recv_string()
        except self._zmq.Again:
            raise GlintError(
                f"{self.label}: Pupil Remote does not answer (is Pupil Capture running with its Network API on?)"
            ) from None

    def _ask_notify(self, notification: dict) -> None:
        try:
            self._remote.send_string(f"notify.{notification['subject']}", flags=self._zmq.SNDMORE)
            self._remote.send(self._msgpack.packb(notification, use_bin_type=True))
            self._remote.recv_string()
        except self._zmq.Again:
            raise GlintError(f"{self.label}: Pupil Remote did not confirm starting the Frame Publisher") from None

    def __iter__(self) -> Iterator[SourceFrame]:
        index = 0
        while True:
            try:
                parts = self._frames.recv_multipart()
            except self._zmq.Again:
                raise GlintError(f"{self.label}: no frame for {self._timeout_ms / 1000:g} s (is the eye camera on?)") from None
            if len(parts) < 3:
                continue  # a frame message is topic, metadata and the pixels
            meta = self._msgpack.unpackb(parts[1], raw=False)
            image = decode_frame(meta, parts[2])
            yield SourceFrame(index, float(meta.get("timestamp", time.monotonic())), image, f"{self.label}#{index}")
            index += 1

    def close(self) -> None:
        for sock in (self._frames, self._remote):
            if sock is not None:
                sock.close()


def decode_frame(meta: dict, data: bytes) -> np.ndarray | None:
    """The pixels of a Frame Publisher message (``gray``, ``bgr``, ``jpeg`` or ``yuv``), or ``None``."""
    import cv2

    width, height, fmt = int(meta.get("width", 0)), int(meta.get("height", 0)), meta.get("format", "gray")
    buffer = np.frombuffer(data, dtype=np.uint8)
    if fmt == "jpeg":
        return cv2.imdecode(buffer, cv2.IMREAD_GRAYSCALE)
    if fmt == "gray" and buffer.size == width * height:
        return buffer.reshape(height, width)
    if fmt == "bgr" and buffer.size == width * height * 3:
        return buffer.reshape(height, width, 3)
    if fmt == "yuv" and buffer.size >= width * height:  # planar YUV 4:2:2: the Y plane first
        return buffer[: width * height].reshape(height, width)
    return None
