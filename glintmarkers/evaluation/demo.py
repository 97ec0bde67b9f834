"""The demo behind ``glint-markers demo``: render, detect, write the outputs, score against the truth.

The clip is Study 2 in miniature: the paper's six 15 cm 3×3 markers 2 m away, participant
``participant`` fixating each once for ``seconds_per_target`` seconds, after a 2 s calibration on
a separate recording with known marker poses (:func:`calibrate_user`: the paper's gaze offset and
the model-based eye calibration of the ``cornea`` pose), so every marker's orientation and
distance are reported and scored too. Every frame is rendered
at the rig's resolution (3840×2160), run through one :class:`Detector` as a live stream, and
written to ``overlay.mp4`` and ``results.jsonl``; the renderer's truth goes to ``truth.jsonl``.
Frames at least ``settle_s`` after each target's onset are scored (gazed ID vs the target,
per frame and with non-overlapping 5-frame votes; pupil centre error) into ``summary.json``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import IO, Any

import numpy as np

from glintmarkers.bundled import open_library
from glintmarkers.errors import GlintError
from glintmarkers.evaluation.loop import Recording, run_recording
from glintmarkers.evaluation.records import FrameRecord
from glintmarkers.evaluation.report import prepare_folder
from glintmarkers.evaluation.scoring import IdScore, score_ids, trial_frames
from glintmarkers.fileio import atomic_write_text
from glintmarkers.pipeline.calibration import UserCalibration
from glintmarkers.pipeline.detector import Detector
from glintmarkers.pipeline.runner import print_progress
from glintmarkers.pipeline.sinks import JsonlSink, OverlaySink

OUTPUTS = ("overlay.mp4", "results.jsonl", "truth.jsonl", "summary.json")
#: Seconds of the gaze-calibration fixation (after a 1 s settle).
GAZE_CALIBRATION_S = 2.0


def run_demo(
    folder: Path,
    *,
    participant: int = 0,
    seconds_per_target: float = 2.0,
    settle_s: float = 1.0,
    seed: int = 0,
    condition: str = "clean",
    overwrite: bool = False,
    progress: IO[str] | None = None,
) -> dict[str, Any]:
    """Run the demo into ``folder`` (created); returns the summary of ``summary.json`` plus its
    human-readable ``text``. ``condition`` is an imaging condition of
    :data:`glintmarkers.sim.realism.CONDITIONS` (``clean``, ``realistic``, ``hard``)."""
    from glintmarkers.sim.output import session_header
    from glintmarkers.sim.truth import truth_line

    if seed < 0 or participant < 0:
        raise GlintError(f"demo: seed and participant must be ≥ 0, got {seed} and {participant}")
    recording = Recording("study2", participant, condition, seed, sweeps=1, fixation_s=seconds_per_target)
    prepare_folder(folder, overwrite)
    library = open_library("paper-3x3")
    gaze_recording = replace(recording, kind="study2-calibration", seed=seed + 1000, fixation_s=1.0 + GAZE_CALIBRATION_S)
    calibration = calibrate_user(gaze_recording, library, GAZE_CALIBRATION_S)
    offset = calibration.gaze_offset_px
    built = recording.build()
    scene, rig, appearance = built[0], built[1], built[2]
    detector = Detector(library, rig.camera, calibration)
    sinks = [
        JsonlSink(folder / "results.jsonl", overwrite=True),
        OverlaySink(folder / "overlay.mp4", scene.fps, overwrite=True, max_width=1280),
    ]
    lines = [json.dumps(session_header(scene, participant, rig, appearance, scene.frame_count))]
    start = time.perf_counter()

    def on_frame(image, result, truth) -> None:
        for sink in sinks:
            sink.write(result, image)
        lines.append(truth_line(truth))
        if progress is not None:
            print_progress(progress, truth.frame + 1, scene.frame_count, time.perf_counter() - start)

    try:
        run = run_recording(recording, detector, on_frame=on_frame, built=built)
    except BaseException:
        for sink in sinks:
            sink.abort()
        raise
    for sink in sinks:
        sink.close()
    if progress is not None:
        progress.write("\n")
    atomic_write_text(folder / "truth.jsonl", "\n".join(lines) + "\n")
    records = {t.frame: FrameRecord.from_dict({**r.to_dict(), "frame": t.frame}) for r, t in zip(run.results, run.truths)}
    truths = {t.frame: t for t in run.truths}
    segments = trial_frames(scene.trials, scene.fps, scene.duration_s, settle_s)
    score = score_ids(records, truths, segments)
    scored = {i for frames, _ in segments for i in frames}
    frames = len(run.results)
    summary = {
        "folder": str(folder),
        "frames": frames,
        "resolution": [rig.camera.width, rig.camera.height],
        "participant": participant,
        "condition": condition,
        "gaze_offset_px": None if offset is None else [round(offset[0], 2), round(offset[1], 2)],
        "settle_s": settle_s,
        "detector_ms_per_frame": round(1000.0 * run.detect_s / max(1, frames), 2),
        "render_ms_per_frame": round(1000.0 * run.render_s / max(1, frames), 2),
        **score.to_dict(),
        "pose": _pose_errors([(r, t) for r, t in zip(run.results, run.truths) if t.frame in scored]),
    }
    atomic_write_text(folder / "summary.json", json.dumps(summary, indent=2) + "\n")
    return {**summary, "text": _describe(summary, score)}


def calibrate_user(recording: Recording, library, seconds: float = GAZE_CALIBRATION_S) -> UserCalibration:
    """The participant's calibration from a separate recording with known marker poses.

    ``recording`` (kind ``study2-calibration``, another seed than the scored one, so no scored
    frame is reused): the participant fixates the first marker; the ``seconds`` after a 1 s
    settle calibrate. :func:`glintmarkers.calibrate.fit_user` fits the gaze offset and the eye
    model on those frames.
    """
    from glintmarkers.calibrate import Protocol, fit_user
    from glintmarkers.calibrate import Recording as CalibrationRecording
    from glintmarkers.calibrate.truth import truth_from_frames

    built = recording.build()
    scene, rig = built[0], built[1]
    detector = Detector(library, rig.camera)
    frames = range(math.ceil(scene.fps), math.ceil((1.0 + seconds) * scene.fps))
    run = run_recording(recording, detector, [frames], built=built)
    truth = truth_from_frames(run.truths, fps=scene.fps)
    calibration, _ = fit_user(
        [CalibrationRecording(tuple(run.results), truth, "calibration", calibrates_orientation=True)],
        library=library,
        model=detector.eye_model(rig.camera),
        protocol=Protocol.window(0.0, seconds + 1.0),
        parts=("gaze", "cornea"),
    )
    return calibration


def _pose_errors(pairs) -> dict[str, Any]:
    """Mean absolute errors of every reported marker's yaw, pitch, roll (degrees) and distance (m)."""
    from glintmarkers.frames import wrap_degrees

    rows = []
    for result, truth in pairs:
        known = {m.id: m for m in truth.markers}
        for m in result.markers:
            if m.yaw_pitch_roll_deg is None or m.distance_m is None or m.id not in known:
                continue
            t = known[m.id]
            angle = np.abs(wrap_degrees(np.subtract(m.yaw_pitch_roll_deg, (t.yaw_deg, t.pitch_deg, t.roll_deg))))
            rows.append([*angle, abs(m.distance_m - t.distance_m)])
    if not rows:
        return {"markers": 0}
    mae = np.mean(np.array(rows), axis=0)
    return {"markers": len(rows), "yaw_mae_deg": round(float(mae[0]), 3), "pitch_mae_deg": round(float(mae[1]), 3),
            "roll_mae_deg": round(float(mae[2]), 3), "distance_mae_m": round(float(mae[3]), 4)}  # fmt: skip


def _describe_pose(pose: dict[str, Any]) -> str:
    if not pose.get("markers"):
        return "  orientation and distance: no marker reported them"
    return (
        f"  orientation and distance of every marker ({pose['markers']} readings, model-based pose after the calibration): "
        f"MAE yaw {pose['yaw_mae_deg']:.2f}°, pitch {pose['pitch_mae_deg']:.2f}°, roll {pose['roll_mae_deg']:.2f}°, "
        f"distance {100 * pose['distance_mae_m']:.1f} cm"
    )


def _px(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f} px"


def _describe(summary: dict[str, Any], score: IdScore) -> str:
    pupil = summary["pupil"]
    return "\n".join(
        [
            f"Demo: {summary['frames']} frames of {summary['resolution'][0]}×{summary['resolution'][1]} "
            f"(six paper-3x3 markers at 2 m, participant {summary['participant']}, {summary['condition']} imaging) → {summary['folder']}/",
            f"  detector {summary['detector_ms_per_frame']:.1f} ms/frame, renderer {summary['render_ms_per_frame']:.1f} ms/frame; "
            f"gaze offset and eye model from a 2 s calibration fixation: offset {summary['gaze_offset_px']} px",
            f"  scored frames: ≥ {summary['settle_s']:g} s after each target onset",
            "  " + score.per_frame.describe("gazed-ID accuracy per frame"),
            "  " + score.voted.describe("with 5-frame votes"),
            _describe_pose(summary["pose"]),
            f"  pupil centre within 1 px in {100 * (pupil['within_1px'] or 0):.1f}% of {pupil['open_frames']} open-eye frames "
            f"(median {_px(pupil['median_error_px'])}); {score.pupil.hidden_flagged}/{score.pupil.hidden_frames} hidden-pupil frames flagged as blinks",
            "  files: " + ", ".join(OUTPUTS),
        ]
    )
