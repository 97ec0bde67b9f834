"""Scoring detector output against rendered ground truth, by the paper's rules.

Everything here works on :class:`~glintmarkers.evaluation.records.FrameRecord` (the detector's
JSON output) and :class:`~glintmarkers.sim.truth.FrameTruth`, so ``glint-markers score`` on
files and ``glint-markers evaluate`` run the same code.

Gazed-object identification (Study 2)
    - *Scored frames.* With announced trials (``truth.jsonl``'s header ``trials``, Study 2):
      every frame at least ``settle_s`` (3 s) after a trial's onset, until the next onset — the
      paper's "only frames captured 3 seconds after digit onset". Without trials: every frame
      whose truth names a gazed marker, at least ``settle_s`` after the truth's gazed marker last
      changed. A frame counts only if the truth file has it; a truth frame with no result line is
      a frame with no answer.
    - *Per frame.* Correct when the gazed ID equals the target. No answer (no gazed marker: a
      blink, a marker not found) and a *wrong valid ID* (another library ID) are counted apart.
      ``accuracy`` is correct / answered (the paper's confusion rows are distributions of
      predicted IDs), ``strict_accuracy`` correct / scored (a missing answer counts as wrong).
    - *Voted.* Majority over non-overlapping windows of ``window`` (5) consecutive scored frames
      within a trial (a last partial window is dropped), ties broken by the lowest mean
      reprojection error of the gazed marker, as the paper; a window with no answer is "none".
    - *Confusion.* Per target, the distribution of predicted IDs; "Others" in the report groups
      predictions of IDs that are not targets of the session (the paper's 26 non-target IDs).

Orientation and distance (Studies 1 and 3)
    - Every frame in which the results report a marker with calibrated yaw/pitch/roll or
      distance, and the truth has that marker, gives one error per axis (wrapped to
      (−180°, 180°]) and one distance error. MAE is averaged within each participant, then
      across participants; error bars are the sample standard deviation across participants.
    - Distance is binned in 10 cm bins of true distance; each bin's point is the mean true and
      estimated distance within each participant, then across participants. MAE and R² are
      given per frame (within then across participants) and on the binned means (the figure).

Pupil
    - Centre error over open-eye frames (lid closure < 0.5, more than half the pupil visible); a
      missed or blink-flagged open pupil counts as an infinite error. Frames with the pupil mostly
      hidden count as blinks; the detector should flag them.

Failure stage of a frame that is not correct
    ``blink`` (the eye was closed: not the detector's fault), ``pupil`` (open eye but the pupil
    was missed, flagged as a blink or misplaced by more than ``PUPIL_FAIL_PX``), ``hidden`` (the
    target's glints were not all visible over the pupil: lids, lashes, stray light or the pupil's
    edge hid them), ``glints`` (visible glints the detector did not find), ``cluster`` (found but
    not grouped as one marker), ``ID`` (a cluster at the target that was rejected or read as
    another ID), ``gaze`` (the target was identified but another marker, or none, was chosen as
    gazed) and, for votes, ``vote`` (most frames of the window were right but the vote was not).
    From files alone ``glints``/``cluster``/``ID`` cannot be told apart and are reported as
    ``ID``; the evaluation re-runs the stages on the frame to split them.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from glintmarkers.evaluation.records import FrameRecord
from glintmarkers.pipeline.gaze import BLINK, majority, vote_of

#: Open-eye pupil centre error above which a frame's failure is blamed on the pupil, px.
PUPIL_FAIL_PX = 5.0
#: Distance bin width for the distance figure, m (the paper's 10 cm).
DISTANCE_BIN_M = 0.10
#: The failure stages, in pipeline order (see the module docstring).
STAGES = ("blink", "pupil", "hidden", "glints", "cluster", "ID", "gaze", "vote")


def _finite(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else round(float(value), 6)


# --------------------------------------------------------------------------------------------
# Identification
# --------------------------------------------------------------------------------------------


@dataclass
class IdTally:
    """Per-target counts of correct, wrong-valid-ID and no-ID answers, and the confusion."""

    correct: Counter = field(default_factory=Counter)
    wrong: Counter = field(default_factory=Counter)
    none: Counter = field(default_factory=Counter)
    confusion: Counter = field(default_factory=Counter)
    stages: Counter = field(default_factory=Counter)

    def add(self, target: int, predicted: int | None, stage: str | None = None) -> None:
        self.confusion[(target, predicted)] += 1
        if predicted is None:
            self.none[target] += 1
        elif predicted == target:
            self.correct[target] += 1
        else:
            self.wrong[target] += 1
        if stage is not None:
            self.stages[stage] += 1

    def merge(self, other: IdTally) -> None:
        for mine, theirs in (
            (self.correct, other.correct),
            (self.wrong, other.wrong),
            (self.none, other.none),
            (self.confusion, other.confusion),
            (self.stages, other.stages),
        ):
            mine.update(theirs)

    @property
    def targets(self) -> list[int]:
        return sorted(set(self.correct) | set(self.wrong) | set(self.none))

    @property
    def total(self) -> int:
        return sum(self.correct.values()) + sum(self.wrong.values()) + sum(self.none.values())

    def accuracy(self, target: int | None = None) -> float:
        """Correct / answered (frames with a gazed ID), the paper's per-frame accuracy; all targets when ``None``."""
        correct, wrong = self._counts(target)[:2]
        return correct / (correct + wrong) if correct + wrong else math.nan

    def strict_accuracy(self, target: int | None = None) -> float:
        """Correct / all scored frames (a missing answer counts as wrong)."""
        correct, wrong, none = self._counts(target)
        total = correct + wrong + none
        return correct / total if total else math.nan

    def _counts(self, target: int | None) -> tuple[int, int, int]:
        if target is None:
            return sum(self.correct.values()), sum(self.wrong.values()), sum(self.none.values())
        return self.correct[target], self.wrong[target], self.none[target]

    def wrong_rate(self) -> float:
        """Wrong valid IDs / answered frames, over all targets."""
        correct, wrong, _ = self._counts(None)
        return wrong / (correct + wrong) if correct + wrong else math.nan

    def none_rate(self) -> float:
        """Frames without an answer / scored frames."""
        return sum(self.none.values()) / self.total if self.total else math.nan

    def to_dict(self) -> dict:
        return {
            "frames": self.total,
            "accuracy": _finite(self.accuracy()),
            "strict_accuracy": _finite(self.strict_accuracy()),
            "wrong_valid_id_rate": _finite(self.wrong_rate()),
            "no_id_rate": _finite(self.none_rate()),
            "per_target": {
                str(t): {
                    "correct": self.correct[t], "wrong": self.wrong[t], "none": self.none[t],
                    "accuracy": _finite(self.accuracy(t)), "strict_accuracy": _finite(self.strict_accuracy(t)),
                }
                for t in self.targets
            },
            "confusion": {
                str(t): {("none" if p is None else str(p)): n for (tt, p), n in sorted(self.confusion.items(), key=_order) if tt == t}
                for t in self.targets
            },
            "failure_stages": {s: self.stages[s] for s in STAGES if self.stages[s]},
        }  # fmt: skip

    def describe(self, label: str) -> str:
        per = "  ".join(f"{t}: {100 * self.accuracy(t):5.1f}%" for t in self.targets)
        return (
            f"{label}: {per}  | wrong valid ID {100 * self.wrong_rate():.2f}% of answers, "
            f"no ID {100 * self.none_rate():.2f}% of scored"
        )


def _order(item) -> tuple:
    (target, predicted), _ = item
    return (target, math.inf if predicted is None else predicted)


def vote_windows(records: Sequence[FrameRecord | None], window: int = 5) -> list[int | None]:
    """Majority gazed ID over consecutive, non-overlapping windows of ``window`` frames, by the
    runtime's rule (:func:`~glintmarkers.pipeline.gaze.vote_of`): a frame without a gazed ID votes
    for "no ID", a blink or a frame without a result abstains; ties go to the lowest mean
    reprojection error."""
    out = []
    for start in range(0, len(records) - window + 1, window):
        chunk = [r for r in records[start : start + window] if r is not None]
        votes = [vote_of(r.gazed_id, BLINK if r.blink else None) for r in chunk]
        out.append(majority(votes, [r.gazed_error_px for r in chunk]))
    return out


def trial_frames(
    trials: Sequence[tuple[float, int]], fps: float, duration_s: float, settle_s: float = 3.0
) -> list[tuple[list[int], int]]:
    """For each trial, the frame indices at least ``settle_s`` after onset (until the next onset) and its target."""
    out = []
    ends = [t for t, _ in trials[1:]] + [duration_s]
    for (onset, target), end in zip(trials, ends):
        first, last = math.ceil((onset + settle_s) * fps - 1e-9), math.ceil(end * fps - 1e-9)
        out.append((list(range(first, last)), target))
    return out


def gaze_segments(truths: Sequence, fps: float, settle_s: float = 3.0) -> list[tuple[list[int], int]]:
    """Without trials: runs of frames with the same true gazed marker, each from ``settle_s``
    after the change that began it."""
    out: list[tuple[list[int], int]] = []
    start_t, current = None, None
    for truth in sorted(truths, key=lambda tr: tr.frame):
        if truth.gazed_marker_id != current:
            current, start_t = truth.gazed_marker_id, truth.time_s
            if current is not None:
                out.append(([], current))
        if current is not None and truth.time_s >= start_t + settle_s - 1e-9:
            out[-1][0].append(truth.frame)
    return [(frames, target) for frames, target in out if frames]


def scored_segments(header: dict, truths: Sequence, settle_s: float = 3.0) -> list[tuple[list[int], int]]:
    """The scored frames of a recording, per trial or gaze segment, by the rules above (only
    frames the truth file has)."""
    fps = float(header.get("fps", 15.0))
    have = {t.frame for t in truths}
    if header.get("trials"):
        trials = [(float(t["onset_s"]), int(t["marker_id"])) for t in header["trials"]]
        duration = float(header.get("frames", 0)) / fps or (max(have) + 1) / fps
        segments = trial_frames(trials, fps, duration, settle_s)
    else:
        segments = gaze_segments(truths, fps, settle_s)
    return [(kept, target) for frames, target in segments if (kept := [i for i in frames if i in have])]


# --------------------------------------------------------------------------------------------
# Frame classes and failure stages
# --------------------------------------------------------------------------------------------


def is_open(truth) -> bool:
    """An open-eye frame: the lid up (closure < 0.5) and most of the pupil visible."""
    return truth.eyelid_closure < 0.5 and truth.pupil.visible_fraction > 0.5


def is_hidden(truth) -> bool:
    """A blink frame for the pupil detector: less than half the pupil visible."""
    return truth.pupil.visible_fraction < 0.5


def pupil_error_px(record: FrameRecord | None, truth) -> float:
    """Centre error of an open-eye frame (infinite when missed or flagged as a blink)."""
    if record is None or record.blink or record.pupil_centre is None:
        return math.inf
    return math.dist(record.pupil_centre, truth.pupil.ellipse.centre)


def readable(truth, marker_id: int) -> bool:
    """Every glint of the marker visible and over the pupil (what the detector needs to read it)."""
    try:
        marker = truth.marker(marker_id)
    except KeyError:
        return False
    return all(g.visible and g.over_pupil for g in marker.glints)


def file_stage(record: FrameRecord | None, truth, target: int, *, gazed: bool = True) -> str | None:
    """The failure stage of a frame whose gazed ID should be ``target`` (``gazed=False``: in
    which marker ``target`` should merely be reported), from files alone; ``None`` when the
    frame is correct."""
    reported = record is not None and record.marker(target) is not None
    if (record is not None and record.gazed_id == target) or (reported and not gazed):
        return None
    if is_hidden(truth) or truth.eyelid_closure >= 0.5:
        return "blink"
    if pupil_error_px(record, truth) > PUPIL_FAIL_PX:
        return "pupil"
    if reported:
        return "gaze"
    if not readable(truth, target):
        return "hidden"
    return "ID"


def vote_stage(frame_stages: Sequence[str | None]) -> str:
    """A wrong vote's stage: ``vote`` when most of its frames were right, else their commonest stage."""
    failures = [s for s in frame_stages if s is not None]
    if len(failures) * 2 < len(frame_stages) or not failures:
        return "vote"
    return Counter(failures).most_common(1)[0][0]


# --------------------------------------------------------------------------------------------
# One recording: identification and pupil
# --------------------------------------------------------------------------------------------


@dataclass
class PupilScore:
    """Pupil centre errors over open-eye frames and blink flags over hidden-pupil frames."""

    errors: list[float] = field(default_factory=list)
    false_blinks: int = 0
    hidden_frames: int = 0
    hidden_flagged: int = 0

    def add(self, record: FrameRecord | None, truth) -> None:
        if is_hidden(truth):
            self.hidden_frames += 1
            self.hidden_flagged += bool(record is None or record.blink)
        elif is_open(truth):
            self.errors.append(pupil_error_px(record, truth))
            self.false_blinks += bool(record is not None and record.blink)

    def merge(self, other: PupilScore) -> None:
        self.errors += other.errors
        self.false_blinks += other.false_blinks
        self.hidden_frames += other.hidden_frames
        self.hidden_flagged += other.hidden_flagged

    def within(self, px: float = 1.0) -> float:
        return float(np.mean(np.asarray(self.errors) <= px)) if self.errors else math.nan

    def to_dict(self) -> dict:
        errors = np.asarray(self.errors)
        finite = errors[np.isfinite(errors)]
        return {
            "open_frames": len(errors),
            "open_frames_flagged_blink": self.false_blinks,
            "within_1px": _finite(self.within(1.0)),
            "median_error_px": _finite(float(np.median(errors))) if len(errors) else None,
            "mean_error_px_found": _finite(float(finite.mean())) if len(finite) else None,
            "hidden_frames": self.hidden_frames,
            "hidden_frames_flagged_blink": self.hidden_flagged,
        }


@dataclass
class IdScore:
    """Per-frame and voted identification tallies of one or more recordings, with the pupil."""

    per_frame: IdTally = field(default_factory=IdTally)
    voted: IdTally = field(default_factory=IdTally)
    pupil: PupilScore = field(default_factory=PupilScore)

    def merge(self, other: IdScore) -> None:
        self.per_frame.merge(other.per_frame)
        self.voted.merge(other.voted)
        self.pupil.merge(other.pupil)

    def to_dict(self) -> dict:
        return {"per_frame": self.per_frame.to_dict(), "voted_5": self.voted.to_dict(), "pupil": self.pupil.to_dict()}


def score_ids(
    records: dict[int, FrameRecord],
    truths: dict[int, object],
    segments: Sequence[tuple[list[int], int]],
    *,
    window: int = 5,
    stages: dict[int, str] | None = None,
) -> IdScore:
    """Score the gazed ID over ``segments`` (frame indices, target) of one recording.

    ``records`` and ``truths`` map frame index → record/truth; ``stages`` optionally gives a
    finer failure stage per frame (the evaluation's stage re-run) that replaces the file-only one.
    """
    score = IdScore()
    for frames, target in segments:
        frame_stages = []
        for i in frames:
            record, truth = records.get(i), truths[i]
            stage = file_stage(record, truth, target)
            if stage is not None and stages is not None and i in stages:
                stage = stages[i]
            frame_stages.append(stage)
            score.per_frame.add(target, None if record is None else record.gazed_id, stage)
            score.pupil.add(record, truth)
        chunk = [records.get(i) for i in frames]
        for k, voted in enumerate(vote_windows(chunk, window)):
            stage = None if voted == target else vote_stage(frame_stages[k * window : (k + 1) * window])
            score.voted.add(target, voted, stage)
    return score


# --------------------------------------------------------------------------------------------
# Orientation and distance
# --------------------------------------------------------------------------------------------


def wrap_deg(angle: float) -> float:
    """An angle difference wrapped to (−180°, 180°]."""
    return -((-angle + 180.0) % 360.0 - 180.0)


@dataclass(frozen=True)
class PoseSample:
    """One frame's calibrated estimate of one marker against the truth (``None`` where not reported)."""

    participant: int
    condition: str
    frame: int
    true_ypr: tuple[float, float, float]
    est_ypr: tuple[float, float, float] | None
    true_distance: float
    est_distance: float | None

    @property
    def errors(self) -> tuple[float, float, float] | None:
        """Absolute yaw, pitch, roll errors, degrees."""
        if self.est_ypr is None:
            return None
        return tuple(abs(wrap_deg(e - t)) for e, t in zip(self.est_ypr, self.true_ypr))


def pose_samples(records: dict[int, FrameRecord], truths: dict[int, object], marker_id: int, frames, participant=0, condition=""):
    """The :class:`PoseSample` s of ``marker_id`` over ``frames`` (frames where it is reported with a calibrated value)."""
    out = []
    for i in frames:
        record, truth = records.get(i), truths.get(i)
        marker = None if record is None else record.marker(marker_id)
        if marker is None or truth is None or (marker.yaw_pitch_roll_deg is None and marker.distance_m is None):
            continue
        true = truth.marker(marker_id)
        out.append(
            PoseSample(
                participant,
                condition,
                i,
                (true.yaw_deg, true.pitch_deg, true.roll_deg),
                marker.yaw_pitch_roll_deg,
                true.distance_m,
                marker.distance_m,
            )
        )
    return out


def _mean_sd(values: Sequence[float]) -> tuple[float, float]:
    values = [v for v in values if math.isfinite(v)]
    if not values:
        return math.nan, math.nan
    return float(np.mean(values)), float(np.std(values, ddof=1)) if len(values) > 1 else 0.0


def orientation_mae(samples: Sequence[PoseSample]) -> dict:
    """Yaw/pitch/roll MAE averaged within each participant, then across: mean and SD (degrees)."""
    by_person: dict[int, list] = {}
    for s in samples:
        if s.errors is not None:
            by_person.setdefault(s.participant, []).append(s.errors)
    per_person = {p: np.mean(np.asarray(v), axis=0) for p, v in by_person.items()}
    out = {"participants": len(per_person), "frames": sum(len(v) for v in by_person.values())}
    for k, axis in enumerate(("yaw", "pitch", "roll")):
        mean, sd = _mean_sd([float(v[k]) for v in per_person.values()])
        out[axis] = {"mae_deg": _finite(mean), "sd_deg": _finite(sd)}
    return out


def r_squared(true: Sequence[float], est: Sequence[float]) -> float:
    true, est = np.asarray(true, float), np.asarray(est, float)
    if len(true) < 2:
        return math.nan
    total = float(np.sum((true - true.mean()) ** 2))
    return 1.0 - float(np.sum((est - true) ** 2)) / total if total > 0 else math.nan


def distance_accuracy(samples: Sequence[PoseSample], bin_m: float = DISTANCE_BIN_M) -> dict:
    """Distance MAE and R², per frame (within then across participants) and on the binned means."""
    rows = [s for s in samples if s.est_distance is not None]
    by_person: dict[int, list[PoseSample]] = {}
    for s in rows:
        by_person.setdefault(s.participant, []).append(s)
    mae_person = [float(np.mean([abs(s.est_distance - s.true_distance) for s in v])) for v in by_person.values()]
    mae, mae_sd = _mean_sd(mae_person)
    bins: dict[int, dict[int, list[PoseSample]]] = {}
    for s in rows:
        bins.setdefault(int(math.floor(s.true_distance / bin_m + 1e-9)), {}).setdefault(s.participant, []).append(s)
    points = []
    for b in sorted(bins):
        people = bins[b]
        true_means = [float(np.mean([s.true_distance for s in v])) for v in people.values()]
        est_means = [float(np.mean([s.est_distance for s in v])) for v in people.values()]
        est, est_sd = _mean_sd(est_means)
        points.append(
            {
                "bin_m": round(b * bin_m, 3),
                "true_m": _finite(float(np.mean(true_means))),
                "est_m": _finite(est),
                "sd_m": _finite(est_sd),
                "participants": len(people),
            }
        )
    binned_true = [p["true_m"] for p in points]
    binned_est = [p["est_m"] for p in points]
    return {
        "participants": len(by_person),
        "frames": len(rows),
        "mae_m": _finite(mae),
        "mae_sd_m": _finite(mae_sd),
        "r2_frames": _finite(r_squared([s.true_distance for s in rows], [s.est_distance for s in rows])),
        "mae_binned_m": _finite(float(np.mean(np.abs(np.subtract(binned_est, binned_true))))) if points else None,
        "r2_binned": _finite(r_squared(binned_true, binned_est)),
        "bins": points,
    }


# --------------------------------------------------------------------------------------------
# A whole recording from files: what ``glint-markers score`` prints
# --------------------------------------------------------------------------------------------


def score_recording(
    records: Sequence[FrameRecord], header: dict, truths: Sequence, *, settle_s: float = 3.0, window: int = 5
) -> dict:
    """Score one recording (results and its ``truth.jsonl``) by the rules in the module docstring."""
    by_frame = {r.frame: r for r in records}
    truth_by_frame = {t.frame: t for t in truths}
    segments = scored_segments(header, truths, settle_s)
    ids = score_ids(by_frame, truth_by_frame, segments, window=window)
    samples = []
    for marker_id in sorted({m.id for t in truths for m in t.markers}):
        samples += pose_samples(by_frame, truth_by_frame, marker_id, sorted(truth_by_frame), header.get("participant", 0))
    document = {
        "frames": {"truth": len(truths), "results": len(records), "matched": len(set(by_frame) & set(truth_by_frame))},
        "settle_s": settle_s,
        "vote_window": window,
        "scored_frames": sum(len(f) for f, _ in segments),
        "targets": sorted({t for _, t in segments}),
        **ids.to_dict(),
    }
    if any(s.est_ypr is not None for s in samples):
        document["orientation"] = orientation_mae(samples)
    if any(s.est_distance is not None for s in samples):
        document["distance"] = distance_accuracy(samples)
    return document
