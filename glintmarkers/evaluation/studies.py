"""The paper's three studies, simulated: which recordings, how they are calibrated and scored.

:func:`plan` lists the work (one :class:`Unit` per recording); :func:`run_unit` renders and
detects one recording (or reads it from the cache) in any process; :func:`score_studies`
scores what came back by the paper's protocol (:mod:`~glintmarkers.evaluation.scoring` has the
rules):

- **Study 1** — the 4×4 board (12 cm pitch) sweeping pitch ±30°, yaw and roll ±45° at 2, 3 and
  4 m, head aligned and turned 20°, gaze on the board; orientation per axis per distance and
  head condition, distance MAE/R² in 10 cm bins, and the 12/24/36 cm four-corner size table.
  Calibration: orientation from the first 10 s of the 2 m head-aligned recording, distance from
  the first 5 s of each recording; those frames are not scored, nor (for orientation) the next 5 s.
- **Study 2** — six 15 cm 3×3 markers at 2 m; 3 sweeps of 6 randomised 5 s fixations; frames
  ≥ 3 s after each onset; per-frame and 5-frame-voted gazed ID with "Others"; gaze offset
  calibrated on a separate fixation.
- **Study 3** — Study 1's board and motion with gaze 10° and 20° beside it (6 participants);
  calibration from the 10° recordings by the same prefix protocol.

Board detection (the board reported in frames where all its glints are visible over the
pupil) is scored in Studies 1 and 3 whatever the calibration. Orientation and distance need a
:class:`~glintmarkers.evaluation.calibrate.PoseCalibrator`; without one they are reported as
not measured.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace

from glintmarkers.bundled import open_library
from glintmarkers.evaluation.cache import Cache, key_of
from glintmarkers.evaluation.calibrate import CalibrationFrames, PoseCalibrator, apply_calibration, samples, study2_gaze_offset
from glintmarkers.evaluation.loop import Recording, run_recording
from glintmarkers.evaluation.records import FrameRecord
from glintmarkers.evaluation.scoring import (
    IdScore,
    distance_accuracy,
    file_stage,
    is_open,
    orientation_mae,
    pose_samples,
    readable,
    score_ids,
    trial_frames,
)
from glintmarkers.pipeline.detector import Detector, DetectorParams

STUDIES = ("1", "2", "3")
#: Pose methods the evaluation runs: name → what it is. Each is a detector configuration.
POSE_METHODS = {
    "ippe": "IPPE on the glint pixels (pose method planar), both solutions kept, chosen by a sequential test over time"
}
#: Libraries of the studies (bundled names).
BOARD_LIBRARY = "paper-board-4x4"
STUDY2_LIBRARY = "paper-3x3"


@dataclass(frozen=True)
class Protocol:
    """Sizes and times of the studies (the paper's by default; :data:`QUICK` for a fast check)."""

    participants: int = 10
    study3_participants: int = 6
    session_s: float = 60.0
    distances_m: tuple[float, ...] = (2.0, 3.0, 4.0)
    head_turns_deg: tuple[float, ...] = (0.0, 20.0)
    gaze_offsets_deg: tuple[float, ...] = (10.0, 20.0)
    orientation_calibration_s: float = 10.0
    orientation_skip_s: float = 5.0
    distance_calibration_s: float = 5.0
    sweeps: int = 3
    fixation_s: float = 5.0
    settle_s: float = 3.0
    vote_window: int = 5
    gaze_calibration_s: float = 2.0
    seed: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


#: A few participants, short recordings: every table gets a row, in a couple of minutes.
QUICK = Protocol(
    participants=2,
    study3_participants=2,
    session_s=2.0,
    orientation_calibration_s=0.5,
    orientation_skip_s=0.25,
    distance_calibration_s=0.5,
    sweeps=1,
    fixation_s=4.0,
    gaze_calibration_s=1.0,
)


@dataclass(frozen=True)
class Unit:
    """One recording to evaluate with one pose method."""

    recording: Recording
    method: str
    protocol: Protocol

    @property
    def study(self) -> str:
        return self.recording.kind.removeprefix("study")

    @property
    def library(self) -> str:
        return STUDY2_LIBRARY if self.study == "2" else BOARD_LIBRARY

    def key(self) -> str:
        protocol = self.protocol
        relevant = {"settle_s": protocol.settle_s, "gaze_calibration_s": protocol.gaze_calibration_s} if self.study == "2" else {}
        return key_of(
            {
                "recording": self.recording.to_dict(),
                "method": self.method,
                "library": self.library,
                "params": detector_params(self.method).to_dict(),
                **relevant,
            }
        )

    def frame_count(self) -> int:
        """Frames this unit renders (for the progress bar)."""
        r, p = self.recording, self.protocol
        if self.study != "2":
            return int(round(r.seconds * 15.0))
        scored = max(0, math.ceil((r.fixation_s - p.settle_s) * 15.0 - 1e-9))
        return 6 * r.sweeps * scored + int(round(p.gaze_calibration_s * 15.0))


def detector_params(method: str) -> DetectorParams:
    """The detector configuration of a pose method."""
    if method not in POSE_METHODS:
        raise ValueError(f"unknown pose method {method!r}; known: {', '.join(POSE_METHODS)}")
    defaults = DetectorParams()
    return replace(defaults, pose=replace(defaults.pose, method="planar"))


def plan(studies: Sequence[str], conditions: Sequence[str], protocol: Protocol, methods: Sequence[str] = tuple(POSE_METHODS)):
    """Every unit of work, Study 2 first (it is the shortest per participant)."""
    units = []
    for condition in conditions:
        for method in methods:
            if "2" in studies:
                for p in range(protocol.participants):
                    recording = Recording(
                        "study2", p, condition, protocol.seed, sweeps=protocol.sweeps, fixation_s=protocol.fixation_s
                    )
                    units.append(Unit(recording, method, protocol))
            for study, people, variants in (
                ("1", protocol.participants, [("head_turn_deg", v) for v in protocol.head_turns_deg]),
                ("3", protocol.study3_participants, [("gaze_offset_deg", v) for v in protocol.gaze_offsets_deg]),
            ):
                if study not in studies:
                    continue
                for p in range(people):
                    for d in protocol.distances_m:
                        for name, value in variants:
                            recording = Recording(
                                f"study{study}",
                                p,
                                condition,
                                protocol.seed,
                                distance_m=d,
                                seconds=protocol.session_s,
                                **{name: value},
                            )
                            units.append(Unit(recording, method, protocol))
    return units


# --------------------------------------------------------------------------------------------
# One unit, in any process
# --------------------------------------------------------------------------------------------


@dataclass
class UnitResult:
    """What one unit produced: the files' text (for the cache, the report and ``score``) and parsed records."""

    unit: Unit
    results_text: str
    truth_text: str
    extra: dict
    cached: bool = False
    records: list[FrameRecord] = field(default_factory=list)
    header: dict = field(default_factory=dict)
    truths: dict = field(default_factory=dict)

    def parse(self) -> UnitResult:
        from glintmarkers.sim.truth import FrameTruth

        lines = self.truth_text.splitlines()
        self.header = json.loads(lines[0])
        self.truths = {t.frame: t for t in (FrameTruth.from_dict(json.loads(line)) for line in lines[1:])}
        self.records = [FrameRecord.from_dict(json.loads(line)) for line in self.results_text.splitlines()]
        return self

    @property
    def stages(self) -> dict[int, str]:
        return {int(k): v for k, v in self.extra.get("stages", {}).items()}


def run_unit(unit: Unit, cache_root: str | None = None) -> UnitResult:
    """Render and detect ``unit``'s recording, or read it from the cache at ``cache_root``."""
    import cv2

    from glintmarkers.evaluation.diagnose import failure_stage
    from glintmarkers.pipeline.calibration import UserCalibration
    from glintmarkers.sim.output import session_header
    from glintmarkers.sim.truth import truth_line

    cv2.setNumThreads(1)
    cache = Cache(cache_root)
    key = unit.key()
    hit = cache.get(key)
    if hit is not None:
        return UnitResult(unit, hit[0], hit[1], hit[2], cached=True).parse()
    recording, protocol = unit.recording, unit.protocol
    params = detector_params(unit.method)
    library = open_library(unit.library)
    built = recording.build()
    scene, rig, appearance = built[0], built[1], built[2]
    extra: dict = {"key": key}
    if unit.study == "2":
        calibration_recording = replace(
            recording,
            kind="study2-calibration",
            seed=recording.seed + 1000,
            sweeps=1,
            fixation_s=1.0 + protocol.gaze_calibration_s,
        )
        offset, frames = study2_gaze_offset(calibration_recording, library, protocol.gaze_calibration_s)
        extra.update(gaze_offset_px=offset, calibration_frames=frames)
        calibration = None if offset is None else UserCalibration(gaze_offset_px=offset)
        segments = trial_frames(scene.trials, scene.fps, scene.duration_s, protocol.settle_s)
        target_of = {i: target for frames_, target in segments for i in frames_}
        frame_runs = [frames_ for frames_, _ in segments]
    else:
        calibration = None
        board = library.layouts[0].id
        target_of = {}
        frame_runs = None
    detector = Detector(library, rig.camera, calibration, params=params)
    stages: dict[int, str] = {}
    truths, lines = [], []

    def on_frame(image, result, truth) -> None:
        gazed = unit.study == "2"
        target = target_of.get(truth.frame) if gazed else board
        if target is None or (not gazed and not is_open(truth)):
            return
        stage = failure_stage(image, result, truth, target, params, gazed=gazed)
        if stage is not None:
            stages[truth.frame] = stage

    run = run_recording(recording, detector, frame_runs, on_frame=on_frame, built=built)
    for result, truth in zip(run.results, run.truths):
        lines.append(json.dumps({**result.to_dict(), "frame": truth.frame, "t": truth.time_s}, separators=(",", ":")))
        truths.append(truth_line(truth))
    header = session_header(scene, recording.participant, rig, appearance, scene.frame_count)
    header["recording"] = recording.to_dict()
    extra.update(
        stages={str(k): v for k, v in stages.items()}, render_s=run.render_s, detect_s=run.detect_s, frames=len(run.results)
    )
    results_text = "\n".join(lines) + "\n"
    truth_text = "\n".join([json.dumps(header), *truths]) + "\n"
    cache.put(key, results_text, truth_text, extra)
    return UnitResult(unit, results_text, truth_text, extra).parse()


# --------------------------------------------------------------------------------------------
# Scoring the studies
# --------------------------------------------------------------------------------------------


def score_study2(done: Sequence[UnitResult], protocol: Protocol) -> dict:
    """Pooled and per-participant identification scores (per frame and voted), with the gaze offsets."""
    total = IdScore()
    people = {}
    for item in done:
        segments = trial_frames(
            [(float(t["onset_s"]), int(t["marker_id"])) for t in item.header["trials"]],
            float(item.header["fps"]),
            item.header["frames"] / float(item.header["fps"]),
            protocol.settle_s,
        )
        by_frame = {r.frame: r for r in item.records}
        segments = [([i for i in frames if i in item.truths], target) for frames, target in segments]
        score = score_ids(by_frame, item.truths, segments, window=protocol.vote_window, stages=item.stages)
        total.merge(score)
        people[item.unit.recording.participant] = {"gaze_offset_px": item.extra.get("gaze_offset_px"), **score.to_dict()}
    return {"pooled": total.to_dict(), "participants": people, "targets": sorted(total.per_frame.targets)}


def _board_detection(item: UnitResult, board: int) -> tuple[int, int, Counter]:
    """(reported, readable frames, failure stages over open-eye frames) of one board recording."""
    reported = eligible = 0
    stages: Counter = Counter()
    by_frame = {r.frame: r for r in item.records}
    for frame, truth in item.truths.items():
        record = by_frame.get(frame)
        if is_open(truth) and readable(truth, board):
            eligible += 1
            reported += record is not None and record.marker(board) is not None
        if is_open(truth):
            stage = item.stages.get(frame) or file_stage(record, truth, board, gazed=False)
            if stage is not None:
                stages[stage] += 1
    return reported, eligible, stages


def score_board_study(
    done: Sequence[UnitResult], protocol: Protocol, study: str, calibrator: PoseCalibrator | None = None
) -> dict:
    """Study 1 or 3: board detection per recording condition and, with a calibrator, orientation
    and distance (main figure on the 24 cm subset; the size table on 12, 24 and 36 cm)."""
    from glintmarkers.evaluation.subsets import SUBSETS_CM, subset_records

    board_layout = open_library(BOARD_LIBRARY).layouts[0]
    board = board_layout.id
    variant = "head_turn_deg" if study == "1" else "gaze_offset_deg"
    detection: dict[str, dict] = {}
    for item in done:
        r = item.unit.recording
        name = f"{r.distance_m:g} m, {variant.split('_')[0].replace('head', 'head turn').replace('gaze', 'gaze offset')} {getattr(r, variant):g}°"
        reported, eligible, stages = _board_detection(item, board)
        entry = detection.setdefault(name, {"reported": 0, "readable_frames": 0, "failure_stages": Counter()})
        entry["reported"] += reported
        entry["readable_frames"] += eligible
        entry["failure_stages"].update(stages)
    for entry in detection.values():
        entry["rate"] = entry["reported"] / entry["readable_frames"] if entry["readable_frames"] else None
        entry["failure_stages"] = dict(entry["failure_stages"])
    out: dict = {"detection": detection}
    if calibrator is None:
        out["orientation"] = out["distance"] = out["sizes"] = None
        out["calibration"] = "not measured: no orientation/distance calibration fitting is available in this build"
        return out
    camera_of = {id(item): item.unit.recording.build()[1].camera for item in done}
    sizes = {}
    for span in sorted(SUBSETS_CM):
        subsets = {id(item): subset_records(item.records, board_layout, camera_of[id(item)], span) for item in done}
        sizes[span] = _calibrate_and_score(done, subsets, protocol, study, calibrator, board)
    out.update(orientation=sizes[24]["orientation"], distance=sizes[24]["distance"], sizes=sizes, calibration=calibrator.name)
    return out


def _calibrate_and_score(done, subsets: dict, protocol: Protocol, study: str, calibrator: PoseCalibrator, board: int) -> dict:
    """Fit each participant's calibration on the protocol's prefix frames, apply it, score the rest."""
    fps = 15.0
    prefix_o = math.ceil(protocol.orientation_calibration_s * fps - 1e-9)
    skip_o = math.ceil((protocol.orientation_calibration_s + protocol.orientation_skip_s) * fps - 1e-9)
    prefix_d = math.ceil(protocol.distance_calibration_s * fps - 1e-9)
    first = protocol.distances_m[0]
    calibration_variant = protocol.head_turns_deg[0] if study == "1" else protocol.gaze_offsets_deg[0]
    frames: dict[int, CalibrationFrames] = {}
    for item in done:
        r = item.unit.recording
        variant = r.head_turn_deg if study == "1" else r.gaze_offset_deg
        cal = frames.setdefault(r.participant, CalibrationFrames(r.participant))
        records = subsets[id(item)]
        if r.distance_m == first and variant == calibration_variant:
            cal.orientation += samples(records, item.truths, board, range(prefix_o))
        if study == "1" or variant == calibration_variant:
            cal.distance += samples(records, item.truths, board, range(prefix_d))
    calibrations = calibrator.fit(list(frames.values()))
    orientation: dict[str, dict] = {}
    distance_samples = []
    for item in done:
        r = item.unit.recording
        variant = r.head_turn_deg if study == "1" else r.gaze_offset_deg
        calibration = calibrations.get(r.participant)
        if calibration is None:
            continue
        records = {rec.frame: apply_calibration(rec, calibration) for rec in subsets[id(item)]}
        start = skip_o if (r.distance_m == first and variant == calibration_variant) else prefix_d
        scored = [i for i in sorted(item.truths) if i >= start]
        name = f"{variant:g}"
        orientation.setdefault(name, {}).setdefault(f"{r.distance_m:g}", []).extend(
            pose_samples(records, item.truths, board, scored, r.participant)
        )
        distance_samples += pose_samples(
            records, item.truths, board, [i for i in sorted(item.truths) if i >= prefix_d], r.participant
        )
    return {
        "orientation": {v: {d: orientation_mae(s) for d, s in per.items()} for v, per in orientation.items()},
        "orientation_aligned": orientation_mae([s for v in orientation.get(f"{calibration_variant:g}", {}).values() for s in v]),
        "distance": distance_accuracy(distance_samples),
    }
