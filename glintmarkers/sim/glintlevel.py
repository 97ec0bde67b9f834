"""Glint-level simulation: what the detector would measure in a frame, without drawing the frame.

Rendering a 4K eye image costs ~50 ms; a pose or calibration experiment needs only the glints
and the pupil. :func:`glint_frames` computes, per frame of a scene, the exact glint pixels of
every patch (``Rig.project_to_glints``, the renderer's optics) with independent Gaussian noise,
the pupil ellipse (the image of the entrance-pupil circle, as the renderer draws it) with
Gaussian noise on its centre, and the ground truth of the same frame. A glint counts as seen
when the optics model calls it visible and over the pupil; frames during a blink (lid more than
half closed) have no glints and no pupil.

The noise defaults are what the detector achieves on rendered frames (glints ≈ 0.02 px RMS,
pupil centre ≈ 0.03 px median; ``benchmarks/bench_pose.py``).

Examples
--------
>>> import numpy as np
>>> from glintmarkers.sim.scenarios import study1
>>> scene, person = study1(participant=1, distance_m=3.0, seconds=1.0)
>>> frames = glint_frames(scene, person.rig(), range(3), np.random.default_rng(0))
>>> len(frames), int(frames[0].markers[0].seen.sum())
(3, 16)
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from glintmarkers.ellipse import Ellipse
from glintmarkers.optics import Rig
from glintmarkers.sim.scene import Scene


@dataclass(frozen=True)
class GlintMarker:
    """One marker in one glint-level frame: noisy glints of every patch (``layout.patches()``
    order), which of them are seen, and the truth (R_HM, centre in H in metres, yaw/pitch/roll)."""

    id: int
    patches_mm: np.ndarray
    pixels: np.ndarray
    seen: np.ndarray
    R_HM: np.ndarray
    position_m: np.ndarray
    yaw_pitch_roll_deg: tuple[float, float, float]

    @property
    def distance_m(self) -> float:
        return float(np.linalg.norm(self.position_m))


@dataclass(frozen=True)
class GlintFrame:
    """One frame: time, gaze (head frame), the noisy pupil ellipse (``None`` during a blink) and the markers."""

    index: int
    time_s: float
    gaze_dir_head: np.ndarray
    pupil: Ellipse | None
    markers: tuple[GlintMarker, ...]


def glint_frames(
    scene: Scene,
    rig: Rig,
    frames: Iterable[int],
    rng: np.random.Generator,
    *,
    glint_noise_px: float = 0.02,
    pupil_noise_px: float = 0.03,
) -> list[GlintFrame]:
    """Glint-level frames of ``scene`` seen through ``rig`` (frame indices at the scene's rate)."""
    out = []
    for index in frames:
        t = scene.frame_time(index)
        gaze = scene.gaze.direction_at(t)
        if scene.eyelid_closure(t) > 0.5:
            out.append(GlintFrame(index, t, gaze, None, ()))
            continue
        markers = []
        for track in scene.markers:
            pose = track.pose_at(t)
            proj = rig.project_to_glints(track.patch_points_head_m(pose), gaze)
            noisy = proj.pixels + rng.normal(0.0, glint_noise_px, proj.pixels.shape)
            patches = np.array([[p.x, p.y] for p in track.layout.patches()])
            marker_id = -1 if track.layout.id is None else int(track.layout.id)
            markers.append(
                GlintMarker(
                    marker_id, patches, noisy, proj.over_pupil.copy(), pose.R_HM, pose.position_m, pose.yaw_pitch_roll_deg
                )
            )
        pupil = pupil_ellipse(rig, gaze).shifted(*rng.normal(0.0, pupil_noise_px, 2))
        out.append(GlintFrame(index, t, gaze, pupil, tuple(markers)))
    return out


def pupil_ellipse(rig: Rig, gaze_dir_head, points: int = 72) -> Ellipse:
    """The image ellipse of the entrance pupil for the eye turned to ``gaze_dir_head``."""
    pose = rig.eye_pose(gaze_dir_head)
    o = pose.optical_axis_head
    helper = np.array([1.0, 0.0, 0.0]) if abs(o[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(o, helper)
    u /= np.linalg.norm(u)
    v = np.cross(o, u)
    th = np.linspace(0.0, 2.0 * math.pi, points, endpoint=False)
    radius = rig.eye.entrance_pupil_radius_mm
    circle = pose.pupil_centre_head_mm + radius * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)
    return Ellipse.fit(rig.project_head_points(circle))
