"""Recordings with known truth, the paper's prefix protocol, and re-running the pose stage.

A :class:`Recording` pairs the detector's per-frame results on one session with its truth.
:class:`Protocol` says which frames calibrate and which are scored: the paper ("Study 1")
calibrated orientation on the first 10 s of the 2 m head-aligned recording and distance on the
first 5 s at each distance, and excluded the calibration frames from scoring, and for
orientation the next 5 s as well. :func:`repose` re-runs only the pose stage on a recording's
glints (the identified patches are kept in every result), so one detector run serves both pose
methods and every candidate eye model a fit tries.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from glintmarkers.calibrate.truth import MarkerPoseTruth, Truth
from glintmarkers.errors import GlintError
from glintmarkers.library import LayoutLibrary
from glintmarkers.pipeline.calibration import UserCalibration, reported
from glintmarkers.pipeline.pose import PoseParams, PoseStage
from glintmarkers.pipeline.results import FrameResult, MarkerResult

#: The paper's protocol (seconds from a recording's first frame).
ORIENTATION_SECONDS = 10.0
DISTANCE_SECONDS = 5.0
ORIENTATION_GUARD_SECONDS = 5.0


@dataclass(frozen=True)
class Recording:
    """One session: the detector's results, frame by frame, and the truth they are fitted against.

    Parameters
    ----------
    results : sequence of FrameResult
        The detector's output on every processed frame, in order (``Detector.process``).
    truth : Truth
        Known marker poses (:func:`~glintmarkers.calibrate.truth.read_truth_file`).
    name : str
        For reports.
    calibrates_orientation, calibrates_distance : bool
        Whether this recording's prefix calibrates orientation (the paper: the 2 m head-aligned
        session) and distance (the paper: the head-aligned session at each distance).
    fps : float
        Frame rate, for matching truth by time (half a frame of tolerance).
    """

    results: Sequence[FrameResult]
    truth: Truth
    name: str = ""
    calibrates_orientation: bool = False
    calibrates_distance: bool = True
    fps: float = 15.0

    @property
    def start_s(self) -> float:
        return self.results[0].t if self.results else 0.0


@dataclass(frozen=True)
class Sample:
    """One identified marker in one frame with its known pose.

    ``time_s`` counts from the recording's first frame; ``gazed`` says the truth has the wearer
    looking at this marker; ``gaze_dir_head`` is the truth's visual axis when it has one.
    """

    recording: int
    index: int
    time_s: float
    result: FrameResult = field(repr=False)
    marker: MarkerResult = field(repr=False)
    truth: MarkerPoseTruth = field(repr=False)
    gazed: bool
    gaze_dir_head: np.ndarray | None = field(default=None, repr=False)


@dataclass(frozen=True)
class Protocol:
    """Which frames calibrate and which are scored (seconds from each recording's first frame).

    :meth:`paper` is the paper's prefix protocol; :meth:`window` uses one window ``[start, end)``
    of every recording for both parts and scores the rest.
    """

    orientation: tuple[float, float] = (0.0, ORIENTATION_SECONDS)
    distance: tuple[float, float] = (0.0, DISTANCE_SECONDS)
    orientation_guard_s: float = ORIENTATION_GUARD_SECONDS

    @classmethod
    def paper(cls) -> Protocol:
        return cls()

    @classmethod
    def window(cls, start_s: float, end_s: float) -> Protocol:
        if not 0.0 <= start_s < end_s:
            raise GlintError(f"calibration window must satisfy 0 ≤ start < end, got {start_s:g}:{end_s:g}")
        return cls((start_s, end_s), (start_s, end_s), 0.0)

    def calibrates(self, recording: Recording, kind: str, t: float) -> bool:
        """Whether a frame at ``t`` (s from the start) of ``recording`` calibrates ``kind``."""
        if kind == "orientation":
            return recording.calibrates_orientation and self.orientation[0] <= t < self.orientation[1]
        return recording.calibrates_distance and self.distance[0] <= t < self.distance[1]

    def scored(self, recording: Recording, kind: str, t: float) -> bool:
        """Whether a frame is scored for ``kind``: not a calibration frame of either part, and for
        orientation not in the guard after the orientation window either."""
        if self.calibrates(recording, "orientation", t) or self.calibrates(recording, "distance", t):
            return False
        guard_end = self.orientation[1] + self.orientation_guard_s
        return not (kind == "orientation" and recording.calibrates_orientation and t < guard_end)


def samples(recordings: Sequence[Recording], keep=None) -> Iterator[Sample]:
    """Every identified marker with a known pose, over the recordings; ``keep(recording, t)``
    filters by time from each recording's start."""
    for r, recording in enumerate(recordings):
        tolerance = 0.5 / recording.fps
        start = recording.start_s
        for i, result in enumerate(recording.results):
            t = result.t - start
            if keep is not None and not keep(recording, t):
                continue
            truth = recording.truth.at(result.index, result.t, tolerance)
            if truth is None:
                continue
            for marker in result.markers:
                known = truth.markers.get(marker.id)
                if known is not None and marker.pose is not None:
                    yield Sample(r, i, t, result, marker, known, truth.gazed_id == marker.id, truth.gaze_dir_head)


def calibration_samples(recordings: Sequence[Recording], protocol: Protocol, kind: str) -> list[Sample]:
    return list(samples(recordings, lambda rec, t: protocol.calibrates(rec, kind, t)))


def scored_samples(recordings: Sequence[Recording], protocol: Protocol, kind: str) -> list[Sample]:
    return list(samples(recordings, lambda rec, t: protocol.scored(rec, kind, t)))


def repose(
    recording: Recording,
    library: LayoutLibrary,
    stage: PoseStage,
    calibration: UserCalibration | None = None,
    redetect_frames: int = 0,
) -> Recording:
    """The recording with every marker's pose measured again by ``stage`` from its kept glints
    and patches (frames in order, one stream), and its reported orientation and distance
    recomputed with ``calibration``.

    ``redetect_frames`` > 0 poses the frames as the detector's tracked frames would be, warm-started
    from the last frame's poses (``PoseStage.measure`` with ``tracked``), except every that many
    frames and after a blink, where the detector detects afresh (``TrackParams.redetect_frames``).
    """
    layouts = {layout.id: np.array([[p.x, p.y] for p in layout.patches()]) for layout in library.layouts}
    stage.reset()
    out = []
    since_detection = -1
    for result in recording.results:
        since_detection = (since_detection + 1) % redetect_frames if redetect_frames else 0
        tracked = since_detection != 0 and not result.blink
        if not result.markers or result.blink:  # the tracks are lost: the next frame is detected
            since_detection = -1
        if not result.markers:
            out.append(result)
            continue
        stage.begin_frame(None if result.blink else result.pupil.ellipse)
        markers = []
        for marker in result.markers:
            if marker.id not in layouts or not marker.patch_indices:
                raise GlintError(f"{recording.name or 'recording'}: marker {marker.id} has no patch correspondences to re-pose")
            obj = layouts[marker.id][list(marker.patch_indices)]
            measurement = stage.measure(obj, np.array(marker.glints), (marker.id, marker.patch_indices), tracked)
            if measurement is None:
                continue
            pose = stage.choose(marker.id, measurement, result.t, result.index)
            ypr, distance = reported(pose, calibration)
            markers.append(replace(marker, pose=pose, error_px=pose.error_px, yaw_pitch_roll_deg=ypr, distance_m=distance))
        out.append(replace(result, markers=tuple(markers)))
    return replace(recording, results=tuple(out))


def report_with(recording: Recording, calibration: UserCalibration | None) -> Recording:
    """The recording with every marker's orientation and distance as ``calibration`` reports its pose."""
    out = []
    for result in recording.results:
        markers = []
        for marker in result.markers:
            ypr, distance = (None, None) if marker.pose is None else reported(marker.pose, calibration)
            markers.append(replace(marker, yaw_pitch_roll_deg=ypr, distance_m=distance))
        out.append(replace(result, markers=tuple(markers)))
    return replace(recording, results=tuple(out))


def pose_stage(method: str, model, camera, params: PoseParams | None = None) -> PoseStage:
    """A fresh :class:`PoseStage` for ``method`` with the eye/rig ``model`` (``EyeRig``) on ``camera``."""
    params = replace(params or PoseParams(), method=method)
    return PoseStage(params, None if model is None else model.with_camera(camera), camera)


def recording_files(path: str | os.PathLike[str]) -> tuple[str, Path | None, Path | None]:
    """What a RECORDING argument names: (the frames to detect on, its truth file, its rig file).

    A folder written by ``glint-markers simulate`` (``truth.jsonl`` beside ``eye.mp4`` or the
    frame PNGs) gives all three; a video file or an image folder gives only the frames.
    """
    folder = Path(path)
    if folder.is_dir() and (folder / "truth.jsonl").is_file():
        video = folder / "eye.mp4"
        rig = folder / "rig.yaml"
        return (str(video) if video.is_file() else str(folder)), folder / "truth.jsonl", (rig if rig.is_file() else None)
    return str(path), None, None


def detect_recording(
    frames: str,
    truth: Truth,
    *,
    library: LayoutLibrary,
    rig=None,
    params=None,
    fps: float = 15.0,
    name: str = "",
    calibrates_orientation: bool = False,
    calibrates_distance: bool = True,
    progress=None,
) -> tuple[Recording, object]:
    """Run the detector over a video file or an image folder and pair its results with ``truth``.

    ``rig`` (a :class:`~glintmarkers.optics.Rig`) gives the camera and the nominal eye; ``params``
    the detector's settings (``DetectorParams``). Undecodable frames are skipped. Returns the
    recording and the detector's nominal eye model for its frames (an ``EyeRig``).
    """
    import time

    from glintmarkers.pipeline.detector import Detector
    from glintmarkers.pipeline.runner import print_progress
    from glintmarkers.pipeline.sources import open_source

    detector = Detector(library, None, None, params=params, rig=rig)
    results, size = [], None
    start = time.perf_counter()
    with open_source(frames, fps=fps) as source:
        for item in source:
            if item.image is not None:  # numbered as the source numbers its frames (the truth's frame index)
                results.append(replace(detector.process(item.image, item.t), index=item.index))
                size = (item.image.shape[1], item.image.shape[0])
            if progress is not None:
                print_progress(progress, item.index + 1, source.total, time.perf_counter() - start)
        rate = source.fps
    if progress is not None:
        progress.write("\n")
    if not results:
        raise GlintError(f"{frames}: no frame could be decoded")
    recording = Recording(
        tuple(results), truth, name or str(frames), calibrates_orientation, calibrates_distance, truth.fps or rate
    )
    return recording, detector.eye_model(detector.camera_for(*size))
