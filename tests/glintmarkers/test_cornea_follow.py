"""The model-based pose on tracked frames: warm-started from the last frame's solutions, re-verified."""

from __future__ import annotations

import numpy as np
import pytest

from glintmarkers.bundled import open_library
from glintmarkers.calibrate import repose
from glintmarkers.calibrate.recordings import pose_stage
from glintmarkers.evaluation.glintlevel import glint_level_recording
from glintmarkers.frames import marker_points_in_head, rotation_angle_deg, rotation_from_angles
from glintmarkers.optics import EyeModel, Rig
from glintmarkers.pipeline.cornea import (
    CorneaParams,
    EyeRig,
    estimate_cornea,
    follow_cornea_pose,
    follow_cornea_poses,
    solve_cornea_pose,
    solve_cornea_poses,
)
from glintmarkers.pipeline.pose import PoseParams, PoseStage
from glintmarkers.sim import study1
from glintmarkers.sim.glintlevel import pupil_ellipse

ASPHERIC = Rig.paper_prototype(eye=EyeModel(cornea_radius_mm=7.6, asphericity=-0.3, kappa_deg=(4.0, 1.0)), angle_side_deg=4.0)
SQUARE = np.array([[x, y] for y in (120.0, 40.0, -40.0, -120.0) for x in (-120.0, -40.0, 40.0, 120.0)])
MODEL = EyeRig.from_rig(ASPHERIC)
GAZE = np.array([0.1, 0.0, 1.0])


def glints(yaw, pitch, roll, position, gaze=GAZE):
    points = marker_points_in_head(SQUARE, rotation_from_angles(yaw, pitch, roll), position)
    return ASPHERIC.project_to_glints(points, gaze).pixels


def forward_rms(solution, pixels, gaze=GAZE):
    """The renderer's own reprojection error of a solution (the independent oracle of ``error_px``)."""
    projected = ASPHERIC.project_to_glints(marker_points_in_head(SQUARE, solution.rotation, solution.position_m), gaze)
    return float(np.sqrt(((projected.pixels - pixels) ** 2).sum(axis=1).mean()))


def sweep(frames, step_deg, noise, seed=0):
    """Glints of a marker turning by ``step_deg`` of yaw per frame at 3 m, with glint noise."""
    rng = np.random.default_rng(seed)
    return [glints(20.0 + step_deg * k, -8.0, 4.0, (0.2, -0.1, 3.0)) + rng.normal(0, noise, (16, 2)) for k in range(frames)]


def test_followed_poses_stay_on_the_poses_from_scratch_and_report_their_true_error():
    cornea = estimate_cornea(MODEL, pupil_ellipse(ASPHERIC, GAZE))
    frames = sweep(8, 1.0, 0.02)
    last = solve_cornea_pose(SQUARE, frames[0], MODEL, cornea)
    for pixels in frames[1:]:
        followed = follow_cornea_pose(pixels, last, SQUARE, MODEL, cornea)
        assert followed is not None and len(followed) == 2  # both hypotheses, for the sequential test
        scratch = solve_cornea_pose(SQUARE, pixels, MODEL, cornea)
        for f in followed:
            nearest = min(scratch, key=lambda s: rotation_angle_deg(s.rotation, f.rotation))
            sd_deg = np.degrees(np.sqrt(np.trace(nearest.covariance[:3, :3]) / 3.0))
            assert rotation_angle_deg(f.rotation, nearest.rotation) < sd_deg  # within one standard deviation
            assert f.error_px == pytest.approx(nearest.error_px, rel=0.02, abs=0.005)
            assert f.error_px == pytest.approx(forward_rms(f, pixels), abs=1e-3)  # re-verified, not assumed
        truth = rotation_from_angles(20.0 + len(frames) - 1, -8.0, 4.0)
        last = followed
    best = min(followed, key=lambda f: rotation_angle_deg(f.rotation, truth))
    assert rotation_angle_deg(best.rotation, truth) < 3.0 * np.degrees(np.sqrt(np.trace(best.covariance[:3, :3])))


def test_glints_that_did_not_move_keep_the_last_pose_and_a_jump_is_posed_from_scratch():
    cornea = estimate_cornea(MODEL, pupil_ellipse(ASPHERIC, GAZE))
    pixels = glints(20.0, -8.0, 4.0, (0.2, -0.1, 3.0))
    last = solve_cornea_pose(SQUARE, pixels, MODEL, cornea)
    still = follow_cornea_pose(pixels + 0.001, last, SQUARE, MODEL, cornea)
    assert still is not None
    for s, l in zip(still, last):
        np.testing.assert_array_equal(s.R_cam, l.R_cam)  # no step taken
        assert not s.motion.any()
        assert s.error_px == pytest.approx(forward_rms(s, pixels + 0.001), abs=1e-3)
    jumped = glints(45.0, 10.0, 4.0, (0.2, -0.1, 3.0))  # 25° in one frame: the last linearisation does not reach it
    assert follow_cornea_pose(jumped, last, SQUARE, MODEL, cornea) is None
    assert follow_cornea_pose(pixels[:8], last, SQUARE[:8], MODEL, cornea) is None  # other glints: no warm start


def test_a_glint_that_jumped_shows_in_the_followed_error():
    cornea = estimate_cornea(MODEL, None)
    pixels = glints(20.0, -8.0, 4.0, (0.2, -0.1, 3.0), gaze=(0.0, 0.0, 1.0))
    last = solve_cornea_pose(SQUARE, pixels, MODEL, cornea)
    moved = pixels.copy()
    moved[5] += (3.0, -2.0)
    followed = follow_cornea_pose(moved, last, SQUARE, MODEL, cornea, CorneaParams(follow_steps=4))
    scratch = solve_cornea_pose(SQUARE, moved, MODEL, cornea)
    reported = min(s.error_px for s in (followed or scratch))
    assert reported > 0.5 and reported == pytest.approx(min(s.error_px for s in scratch), rel=0.02)


def test_the_pose_stage_warm_starts_tracked_frames_only_for_the_same_patches():
    stage = PoseStage(PoseParams(), MODEL)
    ellipse = pupil_ellipse(ASPHERIC, GAZE)
    frames = sweep(6, 0.5, 0.02, seed=1)
    patches = tuple(range(16))
    poses = []
    for k, pixels in enumerate(frames):
        stage.begin_frame(ellipse)
        measurement = stage.measure(SQUARE, pixels, (7, patches), tracked=k > 0)
        poses.append(stage.choose(7, measurement, k / 15.0, k))
    assert stage.follow_outcomes["followed"] + stage.follow_outcomes["still"] == 5
    truth = rotation_from_angles(22.5, -8.0, 4.0)
    sd_deg = np.degrees(np.sqrt(np.trace(np.array(poses[-1].covariance)[:3, :3])))
    assert rotation_angle_deg(np.array(poses[-1].rotation), truth) < 3.0 * sd_deg
    stage.begin_frame(ellipse)  # other patches: from scratch
    stage.measure(SQUARE[:12], frames[-1][:12], (7, patches[:12]), tracked=True)
    assert stage.follow_outcomes["from scratch"] == 1
    stage.begin_frame(ellipse)  # two readings of one ID in a frame: neither warm-starts the next
    stage.measure(SQUARE, frames[-1], (7, patches))
    stage.measure(SQUARE, frames[-1], (7, patches))
    stage.begin_frame(ellipse)
    stage.measure(SQUARE, frames[-1], (7, patches), tracked=True)
    assert stage.follow_outcomes["from scratch"] == 2


def test_a_recording_posed_as_tracked_frames_keeps_the_solutions_posed_from_scratch():
    scene, person = study1(participant=2, distance_m=3.0, seconds=3.0)
    rig = person.rig(0)
    recording = glint_level_recording(scene, rig, method="cornea", model=EyeRig.from_rig(rig))
    board = open_library("paper-board-4x4")
    scratch = repose(recording, board, pose_stage("cornea", EyeRig.from_rig(rig), rig.camera))
    stage = pose_stage("cornea", EyeRig.from_rig(rig), rig.camera)
    tracked = repose(recording, board, stage, redetect_frames=8)
    outcomes = stage.follow_outcomes
    warm, attempts = outcomes["followed"] + outcomes["still"], sum(outcomes.values())
    assert attempts > 0.7 * len(recording.results)  # all frames but every 8th are tracked
    assert warm > 0.4 * attempts  # the others: not converged, or a close call between the solutions
    kept = [
        (a.pose, b.pose)
        for ra, rb in zip(scratch.results, tracked.results)
        for a, b in zip(ra.markers, rb.markers)
        if a.pose.alternative_rotation is not None
    ]
    assert len(kept) > 30
    same = [
        rotation_angle_deg(np.array(a.rotation), np.array(b.rotation))
        < rotation_angle_deg(np.array(a.alternative_rotation), np.array(b.rotation))
        for a, b in kept
    ]
    assert np.mean(same) == 1.0


def test_a_frames_markers_followed_together_are_each_followed_alone():
    """The batch (glints padded to the most glints of a marker) gives each marker its own result:
    the same poses and errors, a marker without a usable warm start None, one that moved too far None."""
    cornea = estimate_cornea(MODEL, pupil_ellipse(ASPHERIC, GAZE))
    frames = sweep(3, 1.0, 0.02)
    subsets = [np.arange(16), np.arange(12), np.array([0, 3, 5, 6, 9, 12, 15])]
    markers, alone = [], []
    for keep in subsets:
        last = solve_cornea_pose(SQUARE[keep], frames[0][keep], MODEL, cornea)
        markers.append((frames[1][keep], last, SQUARE[keep]))
    markers.append((frames[1][:8], markers[0][1], SQUARE[:8]))  # other glints than its last solutions: no warm start
    jumped = glints(35.0, -8.0, 4.0, (0.3, -0.1, 3.0))
    markers.append((jumped, markers[0][1], SQUARE))  # too far for the last linearisation
    alone = [follow_cornea_pose(*marker, MODEL, cornea) for marker in markers]
    together = follow_cornea_poses(markers, MODEL, cornea)
    assert alone[3] is None and together[3] is None and alone[4] is None and together[4] is None
    missed = follow_cornea_poses(markers[:3] + [(frames[1] + 3000.0, markers[0][1], SQUARE)], MODEL, cornea)
    assert missed[3] is None  # its rays miss the cornea: only that marker gives way
    assert [m[0].error_px for m in missed[:3]] == pytest.approx([t[0].error_px for t in together[:3]], abs=1e-9)
    for a, b in zip(alone[:3], together[:3]):
        assert a is not None and b is not None and len(a) == len(b) == 2
        for s, t in zip(a, b):
            assert s.jacobian.shape == t.jacobian.shape
            assert np.allclose(s.R_cam, t.R_cam, rtol=0, atol=1e-9) and np.allclose(s.t_cam_mm, t.t_cam_mm, rtol=0, atol=1e-9)
            assert s.error_px == pytest.approx(t.error_px, abs=1e-9)
            assert np.allclose(s.covariance, t.covariance, rtol=1e-9, atol=0) and np.allclose(s.motion, t.motion, atol=1e-9)


def test_a_frames_markers_posed_from_scratch_together_are_each_posed_alone():
    """The batch of poses from scratch (markers with the same number of glints back-projected and
    refined together) gives each marker its own result, bit for bit: two markers of 16 glints, two
    of 12, one of 7, one too small, one whose rays miss the cornea and one IPPE cannot solve."""
    cornea = estimate_cornea(MODEL, pupil_ellipse(ASPHERIC, GAZE))
    rng = np.random.default_rng(5)
    full = [glints(20.0 + 10.0 * k, -8.0, 4.0, (0.2 - 0.4 * k, -0.1, 3.0)) + rng.normal(0, 0.02, (16, 2)) for k in range(2)]
    some = np.array([0, 3, 5, 6, 9, 12, 15])
    row = np.arange(4)  # one row of glints: collinear, no IPPE solution
    markers = [(SQUARE, full[0]), (SQUARE[:12], full[1][:12]), (SQUARE[some], full[0][some]), (SQUARE, full[1])]
    markers += [(SQUARE[:12], full[0][:12]), (SQUARE[:3], full[0][:3]), (SQUARE, full[0] + 3000.0), (SQUARE[row], full[0][row])]
    together = solve_cornea_poses(markers, MODEL, cornea)
    alone = [solve_cornea_pose(obj, px, MODEL, cornea) for obj, px in markers]
    assert [len(a) for a in alone] == [len(t) for t in together] == [2, 2, 2, 2, 2, 0, 0, 0]
    for a, b in zip(alone, together):
        for s, t in zip(a, b):
            assert s.error_px == t.error_px and np.array_equal(s.R_cam, t.R_cam) and np.array_equal(s.t_cam_mm, t.t_cam_mm)
            assert np.array_equal(s.covariance, t.covariance) and np.array_equal(s.jacobian, t.jacobian)
            assert np.array_equal(s.normal_inverse, t.normal_inverse) and np.array_equal(s.position_m, t.position_m)


def test_measure_frame_gives_what_one_marker_at_a_time_gives():
    """PoseStage.measure_frame (warm starts stepped together) against measure per marker, on a stream
    of two markers of which one is read twice on one frame (its readings are not warm-started)."""
    ellipse = pupil_ellipse(ASPHERIC, GAZE)
    frames = sweep(5, 0.5, 0.02, seed=2)
    keep = np.arange(12)
    batched, single = PoseStage(PoseParams(), MODEL), PoseStage(PoseParams(), MODEL)
    for k, pixels in enumerate(frames):
        markers = [(SQUARE, pixels, (7, tuple(range(16)))), (SQUARE[keep], pixels[keep] + 40.0, (9, tuple(keep)))]
        if k == 3:
            markers.append((SQUARE, pixels + 0.01, (7, tuple(range(16)))))
        batched.begin_frame(ellipse)
        single.begin_frame(ellipse)
        together = batched.measure_frame(markers, tracked=k > 0)
        alone = [single.measure(*marker, tracked=k > 0) for marker in markers]
        for a, b, (_, _, (marker_id, _)) in zip(alone, together, markers):
            assert [s.error_px for s in a.solutions] == pytest.approx([s.error_px for s in b.solutions], abs=1e-9)
            pa, pb = single.choose(marker_id, a, k / 15.0, k), batched.choose(marker_id, b, k / 15.0, k)
            assert np.allclose(pa.rotation, pb.rotation, atol=1e-9) and pa.solution == pb.solution
    assert batched.follow_outcomes == single.follow_outcomes
    assert batched.follow_outcomes["followed"] + batched.follow_outcomes["still"] >= 6
