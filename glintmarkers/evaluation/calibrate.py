"""Per-user calibration by the paper's protocol, as the evaluation runs it.

- **Gaze** (Study 2): the participant fixates a known marker on a separate recording; the
  offset is :func:`~glintmarkers.pipeline.gaze.gaze_offset` of those frames
  (:func:`study2_gaze_offset`).
- **Orientation and distance** (Studies 1 and 3): calibration frames are the first seconds of
  recordings (Study 1: orientation from the first 10 s of the 2 m head-aligned recording,
  distance from the first 5 s of every recording; Study 3 the same, from the 10° recordings).
  :class:`CalibrationFrames` collects, per participant, each calibration frame's raw pose with
  the true orientation and distance; a :class:`PoseCalibrator` fits one
  :class:`~glintmarkers.pipeline.calibration.UserCalibration` per participant from all
  participants' frames (the paper fits its pitch scale and distance curve across users, the
  rest per user). :func:`apply_calibration` then turns raw poses into orientation and distance
  exactly as the detector would with that calibration (both are pure functions of the raw pose).

:class:`PaperCalibrator` is the paper's method (``glintmarkers.calibrate.paper``): per user the
rotation correction (rotation averaging on SO(3)), b_u of pitch and s_u, b_u of distance; the
shared α and distance curve f fitted on the *other* participants' calibration frames
(leave-one-participant-out, so no participant's figures use their own shared parts).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

from glintmarkers.evaluation.records import FrameRecord, MarkerRecord
from glintmarkers.pipeline.calibration import UserCalibration
from glintmarkers.pipeline.detector import Detector
from glintmarkers.pipeline.gaze import gaze_offset
from glintmarkers.pipeline.results import RawPose


def raw_pose(marker: MarkerRecord) -> RawPose | None:
    """The raw IPPE pose a result reported for ``marker`` (``None`` without one)."""
    if marker.rotation is None or marker.translation_m is None:
        return None
    return RawPose(marker.rotation, marker.translation_m, marker.error_px, math.inf, 0)


@dataclass(frozen=True)
class PoseSample:
    """One calibration frame: the raw pose, the true orientation (R_HM, yaw/pitch/roll) and distance."""

    pose: RawPose
    true_R_HM: tuple[tuple[float, float, float], ...]
    true_ypr_deg: tuple[float, float, float]
    true_distance_m: float


@dataclass
class CalibrationFrames:
    """One participant's calibration frames for one pose estimate (a layout subset)."""

    participant: int
    orientation: list[PoseSample] = field(default_factory=list)
    distance: list[PoseSample] = field(default_factory=list)


class PoseCalibrator(Protocol):
    """Fits per-user orientation and distance calibrations (the paper's "User Calibration")."""

    name: str

    def fit(self, frames: Sequence[CalibrationFrames]) -> dict[int, UserCalibration]:
        """One calibration per participant, from every participant's calibration frames."""


@dataclass(frozen=True)
class _Posed:
    """A raw pose as ``glintmarkers.calibrate.paper`` reads a marker (``.pose``)."""

    pose: RawPose


@dataclass(frozen=True)
class _Known:
    """A true pose as ``glintmarkers.calibrate.paper`` reads one (``.R_HM``, angles, ``.distance_m``)."""

    R_HM: object
    yaw_pitch_roll_deg: tuple[float, float, float]
    distance_m: float


@dataclass(frozen=True)
class _Item:
    """One calibration frame in the shape of :class:`glintmarkers.calibrate.recordings.Sample`'s pose fields."""

    marker: _Posed
    truth: _Known

    @classmethod
    def of(cls, sample: PoseSample) -> _Item:
        import numpy as np

        known = _Known(np.asarray(sample.true_R_HM, dtype=float), sample.true_ypr_deg, sample.true_distance_m)
        return cls(_Posed(sample.pose), known)


class PaperCalibrator:
    """The paper's per-user calibration of ``planar`` poses, shared parts fitted leave-one-participant-out.

    A participant without orientation or distance calibration frames gets ``None`` for that
    part (never an identity map). With a single participant the shared parts are fitted on
    that participant's own frames, and :attr:`name` says so.
    """

    name = "the paper's calibration (rotation averaging on SO(3), α·θ̃ + b_u, f(‖t‖/s_u) + b_u; α and f leave-one-participant-out)"

    def fit(self, frames: Sequence[CalibrationFrames]) -> dict[int, UserCalibration]:
        from glintmarkers.calibrate.paper import shared_model_from_samples, user_planar_from_samples
        from glintmarkers.errors import GlintError

        items = {cal.participant: ([_Item.of(s) for s in cal.orientation], [_Item.of(s) for s in cal.distance]) for cal in frames}
        usable = {p: (o + d, o, d) for p, (o, d) in items.items() if o and d}
        if len(usable) == 1:
            self.name = PaperCalibrator.name.replace("leave-one-participant-out", "on the one participant's own frames")
        out = {}
        for participant, (orientation, distance) in items.items():
            training = {str(p): v for p, v in usable.items() if p != participant or len(usable) == 1}
            try:
                shared = shared_model_from_samples(training)
                out[participant], _ = user_planar_from_samples(orientation, distance, shared)
            except GlintError:  # too few frames to fit: this participant is not scored
                continue
        return out


def samples(records: Sequence[FrameRecord], truths: dict, marker_id: int, frames: Sequence[int]) -> list[PoseSample]:
    """Calibration samples of ``marker_id`` over ``frames`` (where it is reported with a raw pose)."""
    out = []
    for record in records:
        if record.frame not in frames:
            continue
        marker = record.marker(marker_id)
        pose = None if marker is None else raw_pose(marker)
        if pose is None:
            continue
        true = truths[record.frame].marker(marker_id)
        out.append(PoseSample(pose, true.R_HM, (true.yaw_deg, true.pitch_deg, true.roll_deg), true.distance_m))
    return out


def apply_calibration(record: FrameRecord, calibration: UserCalibration) -> FrameRecord:
    """``record`` with every raw pose turned into orientation and distance by ``calibration``."""
    markers = []
    for marker in record.markers:
        pose = raw_pose(marker)
        if pose is not None:
            marker = replace(marker, yaw_pitch_roll_deg=calibration.orientation(pose), distance_m=calibration.distance(pose))
        markers.append(marker)
    return replace(record, markers=tuple(markers))


def study2_gaze_offset(recording, library, seconds: float, settle_s: float = 1.0) -> tuple[tuple[float, float] | None, int]:
    """The gaze offset of ``recording`` (kind ``study2-calibration``): the participant fixates
    the first trial's marker; frames from ``settle_s`` after its onset for ``seconds`` are used.
    Returns (offset or ``None`` when no frame qualified, frames rendered)."""
    from glintmarkers.evaluation.loop import run_recording

    built = recording.build()
    scene, rig = built[0], built[1]
    onset, target = scene.trials[0]
    frames = range(math.ceil((onset + settle_s) * scene.fps), math.ceil((onset + settle_s + seconds) * scene.fps))
    run = run_recording(recording, Detector(library, rig.camera), [frames], built=built)
    return gaze_offset(run.results, [target] * len(run.results)), len(run.results)
