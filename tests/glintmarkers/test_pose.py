"""The pose stage: rotations on SO(3), the sequential test between IPPE's solutions, both methods on simulated glints."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glintmarkers.errors import GlintError
from glintmarkers.evaluation.glintlevel import glint_level_recording
from glintmarkers.frames import (
    angles_from_rotation,
    is_rotation,
    nearest_rotation,
    pose_std,
    rot_x,
    rot_y,
    rot_z,
    rotation_angle_deg,
    rotation_mean,
    rotation_median,
    so3_exp,
    so3_log,
)
from glintmarkers.optics import Rig
from glintmarkers.pipeline.cornea import EyeRig
from glintmarkers.pipeline.pose import MIRROR_TURN, PoseParams, PoseStage, Solution, SolutionTracker, _through_cornea
from glintmarkers.sim import study1
from glintmarkers.sim.scenarios import turned_start

vectors = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3).map(np.array)


@given(vectors)
@settings(max_examples=60)
def test_so3_exp_and_log_invert_each_other(omega):
    if np.linalg.norm(omega) > math.pi - 1e-3:
        omega = omega / np.linalg.norm(omega) * (math.pi - 1e-3)
    R = so3_exp(omega)
    assert is_rotation(R, 1e-10)
    np.testing.assert_allclose(so3_log(R), omega, atol=1e-7)


def test_so3_log_near_a_half_turn_and_the_nearest_rotation():
    for axis in (np.array([1.0, 0.0, 0.0]), np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])):
        R = so3_exp(axis * (math.pi - 1e-7))
        np.testing.assert_allclose(so3_exp(so3_log(R)), R, atol=1e-6)
    noisy = rot_y(30.0) + np.random.default_rng(0).normal(0, 1e-3, (3, 3))
    assert is_rotation(nearest_rotation(noisy), 1e-12) and rotation_angle_deg(nearest_rotation(noisy), rot_y(30.0)) < 0.2
    assert not is_rotation(np.diag([1.0, 1.0, -1.0]))  # a reflection is not a rotation


def test_rotation_averaging_is_on_so3_and_the_median_resists_outliers():
    rng = np.random.default_rng(2)
    centre = rot_z(40.0) @ rot_x(70.0)
    spread = [centre @ so3_exp(rng.normal(0, 0.05, 3)) for _ in range(40)]
    assert rotation_angle_deg(rotation_mean(np.stack(spread)), centre) < 1.5
    # Euler-angle averaging would fail here: yaw ±179° average to 0, not 180.
    a, b = rot_y(179.0), rot_y(-179.0)
    assert rotation_angle_deg(rotation_mean(np.stack([a, b])), rot_y(180.0)) < 1e-6
    outliers = [centre @ rot_x(70.0) for _ in range(8)]
    assert rotation_angle_deg(rotation_median(np.stack(spread + outliers)), centre) < 2.0
    assert rotation_angle_deg(rotation_mean(np.stack(spread + outliers)), centre) > 8.0


def test_pose_std_propagates_the_covariance():
    R, p = np.eye(3) @ rot_y(10.0), np.array([0.0, 0.0, 3.0])
    cov = np.diag([math.radians(1.0) ** 2] * 3 + [0.01**2] * 3)
    std = pose_std(R, p, cov)
    assert std["distance_m"] == pytest.approx(0.01, rel=1e-3)
    assert 0.9 < std["roll_deg"] < 1.2 and 0.9 < std["yaw_deg"] < 1.2


def solution(R, cost):
    return Solution(R, np.zeros(3), math.sqrt(cost / 16.0), cost, 26, R)


def test_one_frame_never_commits_and_consistent_evidence_decides():
    tracker = SolutionTracker(PoseParams())
    A, B = rot_y(20.0), rot_y(-20.0)
    choice, confidence = tracker.update([solution(A, 1.0), solution(B, 100.0)], 0.0)
    assert choice == 0 and confidence <= 1.0 / (1.0 + math.exp(-PoseParams().max_frame_evidence)) + 1e-9
    for k in range(1, 6):
        choice, confidence = tracker.update([solution(A, 1.0), solution(B, 1.3)], k / 15.0)
    assert choice == 0 and confidence > 0.99


def test_the_test_follows_a_hypothesis_when_ippe_reorders_its_solutions():
    tracker = SolutionTracker(PoseParams())
    for k in range(8):
        A, B = rot_y(20.0 + k), rot_y(-20.0 - k)
        solutions = [solution(A, 1.0), solution(B, 1.5)]
        choice, _ = tracker.update(solutions[::-1] if k % 2 else solutions, k / 15.0)
        chosen = (solutions[::-1] if k % 2 else solutions)[choice]
        assert chosen.rotation is A  # the same (right) hypothesis whatever the order
    # a frame with equal residuals keeps the accumulated choice
    A, B = rot_y(28.0), rot_y(-28.0)
    choice, confidence = tracker.update([solution(B, 1.0), solution(A, 1.0)], 8 / 15.0)
    assert choice == 1 and confidence > 0.9


def test_the_test_changes_its_mind_when_the_evidence_turns():
    tracker = SolutionTracker(PoseParams())
    A, B = rot_y(20.0), rot_y(-20.0)
    for k in range(10):
        tracker.update([solution(A, 1.0), solution(B, 2.0)], k / 15.0)
    for k in range(10, 20):
        choice, _ = tracker.update([solution(A, 4.0), solution(B, 1.0)], k / 15.0)
    assert choice == 1


def test_a_single_solution_is_kept_with_certainty():
    assert SolutionTracker().update([solution(np.eye(3), 1.0)], 0.0) == (0, 1.0)


def test_cornea_needs_a_model_and_methods_are_checked():
    with pytest.raises(GlintError, match="needs an eye/rig model"):
        PoseStage(PoseParams(method="cornea"), None)
    with pytest.raises(GlintError, match="method must be one of"):
        PoseParams(method="sphere")


def test_cornea_poses_simulated_glints_in_the_head_frame():
    scene, person = study1(participant=2, distance_m=3.0, seconds=3.0)
    rig = person.rig(0)
    recording = glint_level_recording(scene, rig, method="cornea", model=EyeRig.from_rig(rig), step=2)
    errors, distance = [], []
    for result in recording.results:
        truth = recording.truth.at(result.index, result.t, 0.05)
        for m in result.markers:
            errors.append(rotation_angle_deg(np.array(m.pose.rotation), truth.markers[m.id].R_HM))
            distance.append(abs(m.distance_m - truth.markers[m.id].distance_m))
            assert m.yaw_pitch_roll_deg == pytest.approx(angles_from_rotation(np.array(m.pose.rotation)))
            assert m.pose.covariance is not None and m.pose.std()["distance_m"] < 0.01
    assert len(errors) > 15
    assert np.median(errors) < 0.3 and np.median(distance) < 0.005  # the true eye model: noise-limited


def test_the_turned_start_session_settles_on_the_right_solution_within_a_second():
    scene, person = turned_start(4, distance_m=3.0, yaw_deg=-30.0, seconds=2.0, seed=3)
    assert scene.name == "turned-start" and scene.markers[0].pose_at(0.0).yaw_pitch_roll_deg[0] == pytest.approx(-30.0)
    rig = person.rig(0)
    recording = glint_level_recording(scene, rig, method="cornea", seed=3)
    for result in recording.results:
        truth = recording.truth.at(result.index, result.t, 0.05)
        for m in result.markers:
            R, alt = np.array(m.pose.rotation), np.array(m.pose.alternative_rotation)
            right = rotation_angle_deg(R, truth.markers[m.id].R_HM) <= rotation_angle_deg(alt, truth.markers[m.id].R_HM)
            if result.t >= 1.0:
                assert right
            if result.index == 0:
                assert 0.5 <= m.pose.confidence < 0.96  # the first frame decides nothing for sure


def _planar_mapped_onto(targets, model, normal):
    """Planar solutions whose mirror images (``_through_cornea``'s map) are ``targets``."""
    turn = 2.0 * np.outer(normal, normal) - np.eye(3)
    rotations = [turn @ model.R_hc.T @ M @ MIRROR_TURN.T for M in targets]
    return tuple(Solution(R, np.zeros(3), 0.05, 4 * 0.05**2, 2, R) for R in rotations)


def test_a_planar_solution_takes_the_model_residuals_when_the_pairing_is_five_degrees_clear():
    model = EyeRig.from_rig(Rig.paper_prototype())
    normal = np.array([0.0, 0.6, -0.8])
    model_based = (
        Solution(rot_y(10.0), np.zeros(3), 0.3, 0.36, 2, rot_y(10.0)),
        Solution(rot_y(-10.0), np.zeros(3), 0.1, 0.04, 2, rot_y(-10.0)),
    )
    # mirror images 8° nearer the direct pairing than the swapped one (direct 16°, swapped 24°)
    planar = _planar_mapped_onto([rot_y(2.0), rot_y(-2.0)], model, normal)
    scored = _through_cornea(planar, model_based, model, normal, PoseParams().association_margin_deg)
    assert [s.cost for s in scored] == [0.36, 0.04] and all(s.model_scored for s in scored)
    assert all(s.rotation is p.rotation for s, p in zip(scored, planar))  # tracked by their planar rotations
    swapped = _through_cornea(planar[::-1], model_based, model, normal, PoseParams().association_margin_deg)
    assert [s.cost for s in swapped] == [0.04, 0.36]
    # a pairing less clear than the margin leaves the planar residuals
    unclear = _through_cornea(planar, model_based, model, normal, 10.0)
    assert [s.cost for s in unclear] == [p.cost for p in planar] and not any(s.model_scored for s in unclear)


def test_the_model_residuals_weigh_up_to_their_own_cap():
    params = PoseParams()
    assert params.max_model_evidence > params.max_frame_evidence
    A, B = rot_y(20.0), rot_y(-20.0)
    planar = [solution(A, 1.0), solution(B, 100.0)]
    _, confidence = SolutionTracker(params).update(planar, 0.0)
    assert confidence == pytest.approx(1.0 / (1.0 + math.exp(-params.max_frame_evidence)))
    scored = [replace(s, model_scored=True) for s in planar]
    _, confidence = SolutionTracker(params).update(scored, 0.0)
    assert confidence == pytest.approx(1.0 / (1.0 + math.exp(-params.max_model_evidence)))
    mixed = [scored[0], planar[1]]  # only a pair scored alike is weighed by the model's cap
    _, confidence = SolutionTracker(params).update(mixed, 0.0)
    assert confidence == pytest.approx(1.0 / (1.0 + math.exp(-params.max_frame_evidence)))
