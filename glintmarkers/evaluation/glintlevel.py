"""Pose and calibration experiments at glint level: the detector's pose stage on simulated glints.

Rendering and detecting a 4K frame costs ~70 ms; the pose stage and the calibrations need only
the glints, their patches and the pupil. :func:`glint_level_recording` simulates those with
:func:`glintmarkers.sim.glintlevel.glint_frames` (exact optics, Gaussian noise at the level the
detector reaches on rendered frames), runs :class:`~glintmarkers.pipeline.pose.PoseStage` on them
as one stream, and returns a :class:`~glintmarkers.calibrate.Recording` whose results have the
detector's shape, so the calibration fits and the scoring run on it unchanged. End-to-end
figures come from rendered frames (``benchmarks/bench_pose.py --rendered``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from glintmarkers.calibrate import Recording, Truth, TruthFrame
from glintmarkers.calibrate.truth import MarkerPoseTruth
from glintmarkers.optics import Rig
from glintmarkers.pipeline.calibration import UserCalibration, reported
from glintmarkers.pipeline.cornea import EyeRig
from glintmarkers.pipeline.pose import PoseParams, PoseStage
from glintmarkers.pipeline.results import FrameResult, MarkerResult, Pupil
from glintmarkers.sim.glintlevel import glint_frames
from glintmarkers.sim.scene import Scene


def glint_level_recording(
    scene: Scene,
    rig: Rig,
    *,
    method: str = "cornea",
    model: EyeRig | None = None,
    params: PoseParams | None = None,
    calibration: UserCalibration | None = None,
    step: int = 1,
    seed: int = 0,
    glint_noise_px: float = 0.02,
    pupil_noise_px: float = 0.03,
    patches: Sequence[int] | None = None,
    min_glints: int = 4,
    name: str = "",
    calibrates_orientation: bool = False,
    calibrates_distance: bool = True,
) -> Recording:
    """Simulate ``scene`` through ``rig`` at glint level and pose every marker with ``method``.

    ``model`` is the pose stage's eye/rig model (default: the paper prototype with ``rig``'s
    camera, i.e. what the detector assumes without a rig file); ``patches`` restricts every
    marker to those patch indices (the board's four-corner subsets); only glints over the pupil
    are seen, and a marker needs ``min_glints`` of them.
    """
    model = model or EyeRig.from_rig(Rig.paper_prototype(camera=rig.camera))
    if calibration is not None and calibration.eye is not None:
        model = calibration.eye.rig(rig.camera)
    stage = PoseStage(replace(params or PoseParams(), method=method), model, rig.camera)
    rng = np.random.default_rng([seed, 20267])
    frames = glint_frames(
        scene, rig, range(0, scene.frame_count, step), rng, glint_noise_px=glint_noise_px, pupil_noise_px=pupil_noise_px
    )
    results, truths = [], []
    for f in frames:
        truths.append(_truth(scene, f))
        if f.pupil is None:
            results.append(FrameResult(f.time_s, f.index, Pupil(None, 0.0, True), None, (), None, None))
            continue
        stage.begin_frame(f.pupil)
        markers = []
        for m in f.markers:
            use = m.seen.copy()
            if patches is not None:
                mask = np.zeros(len(use), bool)
                mask[list(patches)] = True
                use &= mask
            if use.sum() < min_glints:
                continue
            index = np.flatnonzero(use)
            measurement = stage.measure(m.patches_mm[index], m.pixels[index])
            if measurement is None:
                continue
            pose = stage.choose(m.id, measurement, f.time_s, f.index)
            ypr, distance = reported(pose, calibration)
            glints = tuple(tuple(float(v) for v in p) for p in m.pixels[index])
            markers.append(
                MarkerResult(
                    id=m.id,
                    name="",
                    glints=glints,
                    centroid=tuple(m.pixels[index].mean(axis=0)),
                    pose=pose,
                    error_px=pose.error_px,
                    gazed=False,
                    yaw_pitch_roll_deg=ypr,
                    distance_m=distance,
                    patch_indices=tuple(int(i) for i in index),
                )
            )
        results.append(FrameResult(f.time_s, f.index, Pupil(f.pupil, 1.0, False), f.pupil.centre, tuple(markers), None, None))
    truth = Truth(tuple(truths), name or scene.name, fps=scene.fps)
    return Recording(
        tuple(results),
        truth,
        name=name or scene.name,
        calibrates_orientation=calibrates_orientation,
        calibrates_distance=calibrates_distance,
        fps=scene.fps,
    )


def _truth(scene: Scene, frame) -> TruthFrame:
    markers = {m.id: MarkerPoseTruth(m.id, m.R_HM, m.distance_m, m.position_m) for m in frame.markers}
    gazed, best = None, scene.gaze_tolerance_deg
    for m in frame.markers:
        angle = math.degrees(math.acos(np.clip(frame.gaze_dir_head @ (m.position_m / np.linalg.norm(m.position_m)), -1, 1)))
        if angle <= best:
            gazed, best = m.id, angle
    return TruthFrame(frame.time_s, markers, frame.index, gazed, frame.gaze_dir_head)
