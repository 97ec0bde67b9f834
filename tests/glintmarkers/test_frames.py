import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from glintmarkers.frames import (
    R_FACE,
    angles_from_rotation,
    distance_m,
    marker_points_in_head,
    rotation_from_angles,
    so3_exp,
    so3_exp_many,
    so3_exp_rows,
    so3_log,
    so3_log_many,
    so3_log_rows,
    wrap_degrees,
)


@given(
    st.floats(-179.0, 179.0),
    st.floats(-89.0, 89.0),
    st.floats(-179.0, 179.0),
)
def test_angles_round_trip(yaw, pitch, roll):
    R = rotation_from_angles(yaw, pitch, roll)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    assert np.allclose(angles_from_rotation(R), (yaw, pitch, roll), atol=1e-7)


def test_reference_pose_faces_the_wearer_upright():
    R = rotation_from_angles(0, 0, 0)
    assert np.array_equal(R, R_FACE)
    assert np.allclose(R @ [0, 0, 1], [0, 0, -1])  # marker normal points at the eye
    assert np.allclose(R @ [0, 1, 0], [0, -1, 0])  # marker up is head up (−y of H)


def test_sign_conventions_in_words():
    # positive yaw turns the marker's right edge away from the wearer (+z of H is forward)
    assert (rotation_from_angles(30, 0, 0) @ [1, 0, 0])[2] > 0
    # positive pitch tips the top edge toward the wearer
    assert (rotation_from_angles(0, 30, 0) @ [0, 1, 0])[2] < 0
    # positive roll is counter-clockwise as the wearer sees it: +x of M turns toward up (−y of H)
    assert (rotation_from_angles(0, 0, 30) @ [1, 0, 0])[1] < 0


def test_gimbal_lock_keeps_the_rotation():
    R = rotation_from_angles(20, 90, 10)
    assert np.allclose(rotation_from_angles(*angles_from_rotation(R)), R, atol=1e-9)


def test_wrap_degrees():
    assert wrap_degrees(190.0) == pytest.approx(-170.0)
    assert wrap_degrees(-180.0) == 180.0
    assert np.allclose(wrap_degrees(np.array([360.0, -190.0, 180.0])), [0.0, 170.0, 180.0])


@given(st.floats(-1e4, 1e4))
def test_wrap_degrees_of_one_float_is_the_array_form(angle):
    assert wrap_degrees(angle) == wrap_degrees(np.array([angle]))[0]


@given(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3), st.sampled_from([1e-9, 1e-3, 1.0, 3.0, np.pi - 1e-5]))
def test_plain_float_rotation_vectors_agree_with_scipy(direction, angle):
    axis = np.asarray(direction)
    if np.linalg.norm(axis) < 1e-3:
        return
    omega = axis / np.linalg.norm(axis) * angle
    rows = so3_exp_rows(*omega.tolist())
    assert np.allclose(rows, Rotation.from_rotvec(omega).as_matrix(), atol=1e-12)
    near_half_turn = np.pi - angle <= 1e-4  # there the axis is read from (R + I) / 2, exact only at π itself
    assert np.allclose(
        so3_log_rows(Rotation.from_rotvec(omega).as_matrix().tolist()), omega, atol=1e-4 if near_half_turn else 1e-8
    )


def test_batched_rotation_vectors_are_the_one_at_a_time_ones():
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(4, 5, 3))
    angles = np.array([0.0, 1e-9, 1e-3, 1.0, np.pi - 1e-5])[None, :, None]
    omegas = axes / np.linalg.norm(axes, axis=-1, keepdims=True) * angles
    rotations = so3_exp_many(omegas)
    assert rotations.shape == (4, 5, 3, 3)
    assert np.array_equal(rotations, np.array([[so3_exp(w) for w in row] for row in omegas]))
    assert np.array_equal(so3_log_many(rotations), np.array([[so3_log(R) for R in row] for row in rotations]))
    assert so3_exp_many(np.zeros((0, 3))).shape == (0, 3, 3)


def test_marker_points_in_head():
    t = np.array([0.0, 0.0, 2.0])
    pts = marker_points_in_head(np.array([[100.0, 50.0]]), rotation_from_angles(0, 0, 0), t)
    assert np.allclose(pts, [[0.1, -0.05, 2.0]])
    assert distance_m(t) == 2.0
