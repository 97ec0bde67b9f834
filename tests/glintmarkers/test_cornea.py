"""The model-based pose: optics helpers, the cornea placed from the pupil, poses through it, covariance."""

from __future__ import annotations

import numpy as np
import pytest

from glintmarkers.ellipse import Ellipse
from glintmarkers.frames import marker_points_in_head, rotation_angle_deg, rotation_from_angles
from glintmarkers.optics import (
    EyeModel,
    Rig,
    circle_image,
    reflection_points,
    virtual_camera,
)
from glintmarkers.pipeline.cornea import CorneaParams, EyeRig, estimate_cornea, solve_cornea_pose
from glintmarkers.pipeline.pose import PoseParams, PoseStage
from glintmarkers.sim.glintlevel import pupil_ellipse

ASPHERIC = Rig.paper_prototype(eye=EyeModel(cornea_radius_mm=7.6, asphericity=-0.3, kappa_deg=(4.0, 1.0)), angle_side_deg=4.0)
SQUARE = np.array([[x, y] for y in (120.0, 40.0, -40.0, -120.0) for x in (-120.0, -40.0, 40.0, 120.0)])


def glints(rig, R, position, gaze=(0.0, 0.0, 1.0), points=SQUARE):
    return rig.project_to_glints(marker_points_in_head(points, R, position), gaze).pixels


def test_reflection_points_from_a_start_agree_with_the_bisection():
    rig = ASPHERIC
    pose = rig.eye_pose((0.1, -0.05, 1.0))
    P = marker_points_in_head(SQUARE, rotation_from_angles(20, -10, 5), (0.2, 0.1, 3.0)) * 1000.0
    exact = reflection_points(rig.camera_position, pose, rig.eye, P)
    start = reflection_points(rig.camera_position, pose, rig.eye, P + np.random.default_rng(0).normal(0, 5.0, P.shape))
    assert np.abs(start - exact).max() > 1e-3  # a genuinely different start
    np.testing.assert_allclose(reflection_points(rig.camera_position, pose, rig.eye, P, start=start), exact, atol=1e-9)


def test_virtual_camera_bearings_are_the_rays_in_its_frame():
    rng = np.random.default_rng(1)
    d = rng.normal([0.1, -0.2, 1.0], 0.05, (6, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    R, bearings = virtual_camera(d)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], d.mean(axis=0) / np.linalg.norm(d.mean(axis=0)))
    local = d @ R
    np.testing.assert_allclose(bearings, local[:, :2] / local[:, 2:], atol=1e-12)
    R_many, b_many = virtual_camera(np.stack([d, d[::-1]]))
    np.testing.assert_allclose(R_many[0], R)
    np.testing.assert_allclose(b_many[1], bearings[::-1])


def test_the_conic_of_an_imaged_circle_is_the_ellipse_fitted_to_its_points():
    centre, normal, radius = np.array([1.5, -2.0, 30.0]), np.array([0.3, -0.5, -0.8]), 2.2
    n = normal / np.linalg.norm(normal)
    u = np.cross(n, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    th = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    pts = centre + radius * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)
    fitted = Ellipse.fit(1000.0 * pts[:, :2] / pts[:, 2:])
    cx, cy, major, minor = circle_image(centre, normal, radius)
    c = np.array([cx, cy])
    np.testing.assert_allclose(1000.0 * c, fitted.centre, atol=1e-6)
    np.testing.assert_allclose((2000.0 * major, 2000.0 * minor), (fitted.width, fitted.height), rtol=1e-6)
    assert np.linalg.norm(c - centre[:2] / centre[2]) > 1e-4  # not the image of the centre


def test_the_model_of_a_rig_puts_the_head_origin_at_the_rest_corneal_centre():
    model = EyeRig.from_rig(ASPHERIC)
    np.testing.assert_allclose(model.head_origin_cam_mm, ASPHERIC.head_to_cam(np.zeros((1, 3)))[0], atol=1e-9)
    rest = ASPHERIC.eye_pose()
    np.testing.assert_allclose(model.R_hc @ model.rest_axis_cam, rest.optical_axis_head, atol=1e-12)


@pytest.mark.parametrize("gaze", [(0.0, 0.0, 1.0), (0.35, -0.1, 1.0), (-0.2, 0.25, 1.0)])
def test_the_cornea_is_placed_from_the_pupil_ellipse(gaze):
    rig, model = ASPHERIC, EyeRig.from_rig(ASPHERIC)
    truth = rig.eye_pose(gaze)
    cornea = estimate_cornea(model, pupil_ellipse(rig, gaze))
    assert cornea.source == "pupil"
    np.testing.assert_allclose(cornea.centre_mm, rig.head_to_cam(truth.cornea_centre_head_mm[None])[0], atol=2e-4)
    assert cornea.centre_sd_mm < 0.6
    fixed = estimate_cornea(model, None)
    assert fixed.source == "fixed"
    np.testing.assert_allclose(fixed.centre_mm, model.head_origin_cam_mm, atol=1e-12)
    assert estimate_cornea(model, pupil_ellipse(rig, gaze), CorneaParams(use_pupil=False)).source == "fixed"


@pytest.mark.parametrize(("angles", "distance"), [((25.0, -10.0, 5.0), 2.0), ((-30.0, 15.0, -20.0), 4.0)])
def test_the_model_based_pose_recovers_the_truth_with_both_solutions(angles, distance):
    rig, model = ASPHERIC, EyeRig.from_rig(ASPHERIC)
    gaze = np.array([0.1, 0.0, 1.0])
    R, position = rotation_from_angles(*angles), np.array([0.3, -0.1, distance])
    cornea = estimate_cornea(model, pupil_ellipse(rig, gaze))
    solutions = solve_cornea_pose(SQUARE, glints(rig, R, position, gaze), model, cornea)
    assert len(solutions) == 2
    best = min(solutions, key=lambda s: s.error_px)
    other = max(solutions, key=lambda s: s.error_px)
    assert rotation_angle_deg(best.rotation, R) < 0.02
    np.testing.assert_allclose(best.position_m, position, atol=2e-4)
    assert best.error_px < 1e-3 < other.error_px
    assert rotation_angle_deg(other.rotation, R) > 10.0  # the turned-over alternative is kept, not merged


def test_the_covariance_predicts_the_scatter_of_noisy_poses():
    rig, model = ASPHERIC, EyeRig.from_rig(ASPHERIC)
    R, position, noise = rotation_from_angles(20.0, 10.0, 0.0), np.array([0.0, 0.0, 3.0]), 0.1
    cornea = estimate_cornea(model, None)
    clean = glints(rig, R, position)
    rng = np.random.default_rng(3)
    rows, predicted = [], []
    for _ in range(40):
        solutions = solve_cornea_pose(SQUARE, clean + rng.normal(0, noise, clean.shape), model, cornea, CorneaParams())
        s = min(solutions, key=lambda s: rotation_angle_deg(s.rotation, R))
        rows.append(np.linalg.norm(s.position_m) - 3.0)
        predicted.append(np.sqrt(s.covariance[5, 5]))
    measured = float(np.std(rows))
    # distance scatter ≈ the covariance's prediction (a sample of 40: within a factor 1.6)
    assert measured / np.median(predicted) == pytest.approx(1.0, abs=0.6)
    assert np.allclose(s.covariance, s.covariance.T) and np.all(np.linalg.eigvalsh(s.covariance) > -1e-18)


def test_fewer_than_four_glints_give_no_pose():
    model = EyeRig.from_rig(ASPHERIC)
    assert solve_cornea_pose(SQUARE[:3], np.zeros((3, 2)), model, estimate_cornea(model, None)) == ()


def test_one_column_of_glints_gives_no_pose_rather_than_nan():
    """Four collinear patches (a board seen by one column, as at Study 3's gaze offsets) leave IPPE
    undetermined: it returns NaN, which neither method may report."""
    model = EyeRig.from_rig(ASPHERIC)
    column = SQUARE[[1, 5, 9, 13]]
    pixels = glints(ASPHERIC, rotation_from_angles(10.0, 5.0, 0.0), (0.0, 0.0, 2.0), points=column)
    assert solve_cornea_pose(column, pixels, model, estimate_cornea(model, None)) == ()
    stage = PoseStage(PoseParams(method="planar"), model)
    stage.begin_frame(None)
    assert stage.measure(column, pixels) is None
