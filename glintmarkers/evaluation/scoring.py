"""Scoring detector output against rendered ground truth (``glintmarkers.sim``), the paper's way.

- Pupil: centre error of every open-eye frame; blink frames flagged or not.
- Study 2 (object identification): frames at least ``settle_s`` after each target's onset;
  a frame is correct when the gazed ID equals the announced target. Frames where the detector
  names no gazed marker are counted apart (``none``), and a *wrong valid ID* (another library
  ID) apart from those; majority voting uses non-overlapping windows of ``window`` frames
  within a trial, ties broken by the lowest mean reprojection error (the paper's rule).
- Study 1 (board detection): among frames where every board glint is visible over the pupil,
  the fraction in which the detector reports the board.

:func:`run_study2` renders and scores a whole Study 2 session for one simulated participant.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from glintmarkers.pipeline.detector import Detector
from glintmarkers.pipeline.gaze import gaze_offset, majority
from glintmarkers.pipeline.results import FrameResult


@dataclass
class IdTally:
    """Per-target counts of correct, wrong-valid-ID and no-ID answers."""

    correct: Counter = field(default_factory=Counter)
    wrong: Counter = field(default_factory=Counter)
    none: Counter = field(default_factory=Counter)
    confusion: Counter = field(default_factory=Counter)

    def add(self, target: int, predicted: int | None) -> None:
        self.confusion[(target, predicted)] += 1
        if predicted is None:
            self.none[target] += 1
        elif predicted == target:
            self.correct[target] += 1
        else:
            self.wrong[target] += 1

    def merge(self, other: IdTally) -> None:
        for mine, theirs in (
            (self.correct, other.correct),
            (self.wrong, other.wrong),
            (self.none, other.none),
            (self.confusion, other.confusion),
        ):
            mine.update(theirs)

    @property
    def targets(self) -> list[int]:
        return sorted(set(self.correct) | set(self.wrong) | set(self.none))

    def accuracy(self, target: int) -> float:
        """Correct / answered (frames with a gazed ID), the paper's per-frame accuracy."""
        answered = self.correct[target] + self.wrong[target]
        return self.correct[target] / answered if answered else math.nan

    def strict_accuracy(self, target: int) -> float:
        """Correct / all scored frames (a missing answer counts as wrong)."""
        total = self.correct[target] + self.wrong[target] + self.none[target]
        return self.correct[target] / total if total else math.nan

    def wrong_rate(self) -> float:
        """Wrong valid IDs / answered frames, over all targets."""
        answered = sum(self.correct.values()) + sum(self.wrong.values())
        return sum(self.wrong.values()) / answered if answered else math.nan

    def none_rate(self) -> float:
        total = sum(self.correct.values()) + sum(self.wrong.values()) + sum(self.none.values())
        return sum(self.none.values()) / total if total else math.nan

    def to_dict(self) -> dict:
        return {
            "per_target": {
                str(t): {
                    "correct": self.correct[t], "wrong": self.wrong[t], "none": self.none[t],
                    "accuracy": _finite(self.accuracy(t)), "strict_accuracy": _finite(self.strict_accuracy(t)),
                }
                for t in self.targets
            },
            "wrong_valid_id_rate": _finite(self.wrong_rate()),
            "no_id_rate": _finite(self.none_rate()),
        }  # fmt: skip

    def describe(self, label: str) -> str:
        per = "  ".join(f"{t}: {100 * self.accuracy(t):5.1f}%" for t in self.targets)
        return (
            f"{label}: {per}  | wrong valid ID {100 * self.wrong_rate():.2f}% of answers, "
            f"no ID {100 * self.none_rate():.2f}% of scored"
        )


def _finite(value: float) -> float | None:
    return None if not math.isfinite(value) else round(value, 6)


def gazed_error(result: FrameResult) -> float:
    """The reprojection error of the frame's gazed marker (0 when none is gazed)."""
    return next((m.error_px for m in result.markers if m.gazed), 0.0)


def vote_windows(results: Sequence[FrameResult], window: int = 5) -> list[int | None]:
    """Majority gazed ID over consecutive, non-overlapping windows of ``window`` frames."""
    out = []
    for start in range(0, len(results) - window + 1, window):
        chunk = results[start : start + window]
        out.append(majority([r.gazed_id for r in chunk], [gazed_error(r) for r in chunk]))
    return out


def study2_scored_frames(
    trials: Sequence[tuple[float, int]], fps: float, duration_s: float, settle_s: float = 3.0
) -> list[tuple[list[int], int]]:
    """For each trial, the frame indices at least ``settle_s`` after onset (until the next onset) and its target."""
    out = []
    ends = [t for t, _ in trials[1:]] + [duration_s]
    for (onset, target), end in zip(trials, ends):
        first, last = math.ceil((onset + settle_s) * fps - 1e-9), math.ceil(end * fps - 1e-9)
        out.append((list(range(first, last)), target))
    return out


@dataclass
class Study2Score:
    """Per-frame and voted tallies, and the pupil errors and blink flags seen on the way."""

    per_frame: IdTally = field(default_factory=IdTally)
    voted: IdTally = field(default_factory=IdTally)
    blink_frames: int = 0
    pupil_errors: list[float] = field(default_factory=list)
    blinks_flagged: int = 0
    false_blinks: int = 0

    def merge(self, other: Study2Score) -> None:
        self.per_frame.merge(other.per_frame)
        self.voted.merge(other.voted)
        self.blink_frames += other.blink_frames
        self.pupil_errors += other.pupil_errors
        self.blinks_flagged += other.blinks_flagged
        self.false_blinks += other.false_blinks

    def pupil_within(self, px: float = 1.0) -> float:
        return float(np.mean(np.asarray(self.pupil_errors) <= px)) if self.pupil_errors else math.nan

    def to_dict(self) -> dict:
        errors = np.asarray(self.pupil_errors)
        return {
            "per_frame": self.per_frame.to_dict(),
            "voted_5": self.voted.to_dict(),
            "pupil_hidden_frames": self.blink_frames,
            "pupil_hidden_frames_flagged_blink": self.blinks_flagged,
            "pupil": {
                "open_frames": len(errors),
                "open_frames_flagged_blink": self.false_blinks,
                "within_1px": _finite(self.pupil_within(1.0)),
                "median_error_px": _finite(float(np.median(errors))) if len(errors) else None,
            },
        }


def is_open(truth) -> bool:
    """An open-eye frame: the lid up (closure < 0.5) and most of the pupil visible."""
    return truth.eyelid_closure < 0.5 and truth.pupil.visible_fraction > 0.5


def is_hidden(truth) -> bool:
    """A blink frame for the pupil detector: less than half the pupil visible."""
    return truth.pupil.visible_fraction < 0.5


def score_trial(results: Sequence[FrameResult], truths: Sequence, target: int, window: int = 5) -> Study2Score:
    """Score one trial's frames (results and their ``FrameTruth``, in order).

    Every frame counts for identification (a blink frame simply has no answer); pupil errors
    are taken over open-eye frames (a missed or blink-flagged open pupil counts as an infinite
    error), blink flags over frames with the pupil mostly hidden.
    """
    score = Study2Score()
    for result, truth in zip(results, truths):
        score.per_frame.add(target, result.gazed_id)
        if is_hidden(truth):
            score.blink_frames += 1
            score.blinks_flagged += result.blink
        elif is_open(truth):
            found = result.pupil.centre is not None and not result.blink
            score.pupil_errors.append(math.dist(result.pupil.centre, truth.pupil.ellipse.centre) if found else math.inf)
            score.false_blinks += result.blink
    for voted in vote_windows(results, window):
        score.voted.add(target, voted)
    return score


def calibrate_gaze_study2(participant: int, library, *, seed: int = 0, seconds: float = 2.0) -> tuple[float, float] | None:
    """The participant's gaze offset from a separate calibration recording.

    The participant fixates the first marker of a fresh Study 2 session (another seed, so no
    scored frame is reused) for ``seconds`` after settling; :func:`~glintmarkers.pipeline.gaze.gaze_offset`
    of those frames is the offset.
    """
    from glintmarkers.sim import render_frame, study2

    scene, person = study2(participant=participant, seed=seed + 1000, sweeps=1, fixation_s=1.0 + seconds)
    rig = person.rig(0)
    detector = Detector(library, rig.camera)
    onset, target = scene.trials[0]
    results = []
    for i in range(math.ceil((onset + 1.0) * scene.fps), math.ceil((onset + 1.0 + seconds) * scene.fps)):
        image, _ = render_frame(
            scene, rig, scene.frame_time(i), np.random.default_rng([seed, participant, i, 1]), appearance=person.appearance
        )
        results.append(detector.process(image, scene.frame_time(i)))
    return gaze_offset(results, [target] * len(results))


def run_study2(
    participant: int,
    detector_factory,
    *,
    settle_s: float = 3.0,
    window: int = 5,
    seed: int = 0,
    sweeps: int = 3,
    fixation_s: float = 5.0,
    on_frame=None,
) -> Study2Score:
    """Render participant ``participant``'s Study 2 session and score the detector on it.

    ``detector_factory(camera)`` builds a fresh detector (with the participant's calibration, if
    any); each trial's scored frames are run as one consecutive stream (the detector's state
    carries across them, not across the unscored gaps). ``on_frame(image, result, truth)`` sees
    every processed frame (for sinks).
    """
    from glintmarkers.sim import render_frame, study2

    scene, person = study2(participant=participant, seed=seed, sweeps=sweeps, fixation_s=fixation_s)
    rig = person.rig(0)
    total = Study2Score()
    for frames, target in study2_scored_frames(scene.trials, scene.fps, scene.duration_s, settle_s):
        detector = detector_factory(rig.camera)
        results, truths = [], []
        for i in frames:
            image, truth = render_frame(
                scene,
                rig,
                scene.frame_time(i),
                np.random.default_rng([seed, participant, i]),
                appearance=person.appearance,
                frame=i,
            )
            result = detector.process(image, scene.frame_time(i))
            if on_frame is not None:
                on_frame(image, result, truth)
            results.append(result)
            truths.append(truth)
        total.merge(score_trial(results, truths, target, window))
    return total


def board_detection_rate(pairs: Iterable[tuple[FrameResult, object]], board_id: int) -> tuple[int, int]:
    """(detected, eligible): frames with all board glints visible over the pupil, and those with the board reported."""
    detected = eligible = 0
    for result, truth in pairs:
        marker = truth.marker(board_id)
        if not is_open(truth) or not all(g.visible and g.over_pupil for g in marker.glints):
            continue
        eligible += 1
        detected += any(m.id == board_id for m in result.markers)
    return detected, eligible
