"""The one render → detect loop: every evaluation, the demo and the accuracy benchmarks run it.

A :class:`Recording` names one simulated recording completely (study, participant, session,
distance, head turn or gaze offset, length, imaging condition, seed), so it can be rebuilt
anywhere (a worker process, a later run) and hashed for the cache. :func:`run_recording` renders
the frames asked for and runs one detector over them as a live stream, segment by segment (the
detector starts afresh at each segment: a Study 2 trial's scored frames follow a gap).

Frame ``i`` of a recording is rendered with ``numpy.random.default_rng([seed, participant, i])``
(the calibration recordings add a fourth entry), so any frame can be re-rendered on its own.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.pipeline.detector import Detector
from glintmarkers.pipeline.results import FrameResult

#: What a recording can be: the paper's three studies, and Study 2's gaze-calibration fixation.
KINDS = ("study1", "study2", "study3", "study2-calibration")


@dataclass(frozen=True)
class Recording:
    """One simulated recording, fully specified.

    ``kind`` is one of ``KINDS``; ``condition`` a key of
    :data:`glintmarkers.sim.realism.CONDITIONS`. Study 1/3 use ``distance_m``, ``head_turn_deg``
    (Study 1) or ``gaze_offset_deg`` (Study 3) and ``seconds``; Study 2 uses ``sweeps`` and
    ``fixation_s``. ``session`` is the glasses session (0: the nominal fit; ≥ 1 adds that
    session's slip, see :meth:`~glintmarkers.sim.participants.Participant.rig`) and the realism
    visit.
    """

    kind: str
    participant: int
    condition: str = "clean"
    seed: int = 0
    session: int = 0
    distance_m: float = 3.0
    head_turn_deg: float = 0.0
    gaze_offset_deg: float = 0.0
    seconds: float = 60.0
    sweeps: int = 3
    fixation_s: float = 5.0

    def __post_init__(self) -> None:
        from glintmarkers.sim.realism import CONDITIONS

        if self.kind not in KINDS:
            raise GlintError(f"recording: kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.condition not in CONDITIONS:
            raise GlintError(f"recording: condition must be one of {', '.join(CONDITIONS)}, got {self.condition!r}")
        if min(self.participant, self.seed, self.session) < 0:
            raise GlintError("recording: participant, seed and session must be ≥ 0")

    @property
    def label(self) -> str:
        """A short, file-name-safe name, e.g. ``study1-p03-2.0m-turn20``."""
        base = f"{self.kind}-p{self.participant:02d}"
        if self.kind == "study1":
            return f"{base}-{self.distance_m:g}m-turn{self.head_turn_deg:g}"
        if self.kind == "study3":
            return f"{base}-{self.distance_m:g}m-offset{self.gaze_offset_deg:g}"
        return base

    def to_dict(self) -> dict:
        return asdict(self)

    def build(self):
        """(scene, rig, appearance, render settings) of this recording under its condition."""
        from glintmarkers.sim import study1, study2, study3
        from glintmarkers.sim.realism import CONDITIONS, apply_conditions

        if self.kind == "study1":
            scene, person = study1(
                self.participant,
                distance_m=self.distance_m,
                head_turn_deg=self.head_turn_deg,
                seconds=self.seconds,
                seed=self.seed,
            )
        elif self.kind == "study3":
            scene, person = study3(
                self.participant,
                distance_m=self.distance_m,
                gaze_offset_deg=self.gaze_offset_deg,
                seconds=self.seconds,
                seed=self.seed,
            )
        else:
            scene, person = study2(self.participant, sweeps=self.sweeps, fixation_s=self.fixation_s, seed=self.seed)
        scene, appearance, settings = apply_conditions(scene, person, CONDITIONS[self.condition], session=self.session)
        return scene, person.rig(self.session), appearance, settings

    def frame_rng(self, index: int) -> np.random.Generator:
        entropy = [self.seed, self.participant, index] + ([1] if self.kind == "study2-calibration" else [])
        return np.random.default_rng(entropy)


@dataclass
class RecordingRun:
    """What :func:`run_recording` produced: results and truths of the processed frames, in order."""

    recording: Recording
    results: list[FrameResult] = field(default_factory=list)
    truths: list = field(default_factory=list)
    render_s: float = 0.0
    detect_s: float = 0.0


def run_recording(
    recording: Recording,
    detector: Detector,
    segments: Sequence[Iterable[int]] | None = None,
    *,
    on_frame: Callable[[np.ndarray, FrameResult, object], None] | None = None,
    built=None,
) -> RecordingRun:
    """Render ``recording``'s frames and run ``detector`` over them.

    ``segments`` lists runs of frame indices (default: one run of every frame); the detector is
    reset before each run. ``on_frame(image, result, truth)`` sees every processed frame (sinks,
    diagnosis, gallery). ``built`` is ``recording.build()`` when the caller already has it.
    """
    from glintmarkers.sim import render_frame

    scene, rig, appearance, settings = built if built is not None else recording.build()
    if segments is None:
        segments = [range(scene.frame_count)]
    run = RecordingRun(recording)
    for segment in segments:
        detector.reset()
        for i in segment:
            t = scene.frame_time(i)
            start = time.perf_counter()
            image, truth = render_frame(scene, rig, t, recording.frame_rng(i), appearance=appearance, settings=settings, frame=i)
            middle = time.perf_counter()
            result = detector.process(image, t)
            run.detect_s += time.perf_counter() - middle
            run.render_s += middle - start
            if on_frame is not None:
                on_frame(image, result, truth)
            run.results.append(result)
            run.truths.append(truth)
    return run
