"""Applying calibrations at run time: honest output, the files (versions, bad fields), the bundled shared model."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from glintmarkers.errors import FormatError
from glintmarkers.frames import angles_from_rotation, rot_x, rot_y, rotation_from_angles
from glintmarkers.optics import EyeModel
from glintmarkers.pipeline.calibration import (
    DistanceCurve,
    EyeFit,
    SharedModel,
    UserCalibration,
    default_shared_model,
    load_calibration,
    load_shared_model,
    reported,
    save_calibration,
    save_shared_model,
)
from glintmarkers.pipeline.pose import MIRROR_TURN
from glintmarkers.pipeline.results import RawPose

CURVE = DistanceCurve((10.0, 20.0, 30.0), (2.0, 3.0, 4.1), slope=0.105, intercept=0.95, weight=0.3)


def planar_pose(R, t=(0.1, -0.2, 24.0)):
    return RawPose(tuple(map(tuple, R)), t, 0.1, 0.12, 0, method="planar")


def full_calibration():
    return UserCalibration(
        gaze_offset_px=(12.0, -3.0),
        rotation_correction=tuple(map(tuple, rot_x(12.0) @ rot_y(-4.0))),
        pitch_scale=0.9,
        pitch_offset_deg=1.5,
        distance_curve=CURVE,
        distance_scale=8.0,
        distance_offset_m=0.02,
        eye=EyeFit(EyeModel(cornea_radius_mm=7.6, asphericity=-0.2), (0.5, 18.0, 33.0), tuple(map(tuple, rot_x(-120.0)))),
        user="alice",
    )


def test_the_distance_curve_blends_isotonic_and_linear_and_extrapolates():
    assert CURVE(20.0) == pytest.approx(0.7 * 3.0 + 0.3 * (0.105 * 20.0 + 0.95))
    # beyond the knots the isotonic part is clipped, the linear part goes on
    assert CURVE(40.0) - CURVE(35.0) == pytest.approx(0.3 * 0.105 * 5.0)
    np.testing.assert_allclose(CURVE(np.array([10.0, 30.0])), [CURVE(10.0), CURVE(30.0)])


def test_a_full_calibration_maps_planar_poses_with_the_papers_equations():
    cal = full_calibration()
    R_raw = rot_y(25.0) @ rot_x(-160.0)
    pose = planar_pose(R_raw)
    yaw, pitch, roll = angles_from_rotation(np.array(cal.rotation_correction) @ R_raw @ MIRROR_TURN)
    assert cal.orientation(pose) == pytest.approx((yaw, 0.9 * pitch + 1.5, roll))
    assert cal.distance(pose) == pytest.approx(CURVE(pose.norm_t / 8.0) + 0.02)
    assert reported(pose, cal) == (cal.orientation(pose), cal.distance(pose))


def test_partial_calibrations_report_null_never_an_identity():
    pose = planar_pose(rot_x(170.0))
    gaze_only = UserCalibration(gaze_offset_px=(3.0, 1.0))
    assert reported(pose, gaze_only) == (None, None)
    assert reported(pose, None) == (None, None)
    orientation_only = UserCalibration(rotation_correction=tuple(map(tuple, np.eye(3))), pitch_scale=1.0, pitch_offset_deg=0.0)
    assert orientation_only.orientation(pose) is not None and orientation_only.distance(pose) is None
    no_alpha = UserCalibration(rotation_correction=tuple(map(tuple, np.eye(3))), pitch_offset_deg=0.0)
    assert no_alpha.orientation(pose) is None


def test_cornea_poses_report_themselves_and_planar_parts_do_not_touch_them():
    R = rotation_from_angles(10.0, -5.0, 3.0)
    pose = RawPose(tuple(map(tuple, R)), (0.0, 0.1, 2.0), 0.02, 0.3, 0, method="cornea")
    ypr, distance = reported(pose, full_calibration())
    assert ypr == pytest.approx((10.0, -5.0, 3.0)) and distance == pytest.approx(math.hypot(0.1, 2.0))
    assert full_calibration().orientation(pose) is None


def test_a_rotation_correction_must_be_a_rotation():
    with pytest.raises(ValueError, match="proper rotation"):
        UserCalibration(rotation_correction=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)))


def test_user_and_shared_files_round_trip(tmp_path):
    cal = full_calibration()
    path = save_calibration(cal, tmp_path / "user.json")
    again = load_calibration(path)
    assert again.orientation(planar_pose(rot_x(150.0))) == pytest.approx(cal.orientation(planar_pose(rot_x(150.0))))
    assert again.distance(planar_pose(rot_x(150.0))) == pytest.approx(cal.distance(planar_pose(rot_x(150.0))))
    assert again.eye.eye.cornea_radius_mm == pytest.approx(7.6) and again.user == "alice"
    assert json.loads(path.read_text())["version"] == 2
    with pytest.raises(Exception, match="already exists"):
        save_calibration(cal, path)
    shared = SharedModel(0.93, CURVE, name="lab")
    loaded = load_shared_model(save_shared_model(shared, tmp_path / "shared.json"))
    assert loaded.pitch_scale == pytest.approx(0.93) and loaded.distance_curve(25.0) == pytest.approx(CURVE(25.0))
    assert loaded.digest == shared.digest
    partial = load_calibration(save_calibration(UserCalibration(gaze_offset_px=(1.0, 2.0)), tmp_path / "gaze.json"))
    assert (
        partial.gaze_offset_px == (1.0, 2.0) and not partial.has_orientation and not partial.has_distance and partial.eye is None
    )


def write(tmp_path, document, name="user.json"):
    path = tmp_path / name
    path.write_text(json.dumps(document))
    return path


def test_version_1_files_load_with_their_fields_meaning(tmp_path):
    v1 = {"format": "glintmarkers.calibration", "version": 1, "gaze_offset_px": [40.0, 0.0]}
    cal = load_calibration(write(tmp_path, v1))
    assert cal.gaze_offset_px == (40.0, 0.0) and reported(planar_pose(rot_x(170.0)), cal) == (None, None)
    v1.update(distance_scale=10.0, distance_curve=[[0.0, 0.0], [10.0, 20.0]], rotation_correction=np.eye(3).tolist())
    cal = load_calibration(write(tmp_path, v1))
    pose = planar_pose(rot_x(170.0))
    assert cal.distance(pose) == pytest.approx(2.0 * pose.norm_t / 10.0)  # linear beyond the knots too
    assert cal.orientation(pose) == pytest.approx(angles_from_rotation(rot_x(170.0)))  # v1: no half-turn
    v1["distance_curve"] = [[1.0, 1.5]]
    assert load_calibration(write(tmp_path, v1)).distance(pose) == pytest.approx(pose.norm_t / 10.0 + 0.5)


@pytest.mark.parametrize(
    ("document", "field"),
    [
        ({"version": 2, "planar": {"rotation_correction": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]}}, "planar.rotation_correction"),
        ({"version": 2, "planar": {"distance_scale": -2.0}}, "planar.distance_scale"),
        (
            {"version": 2, "planar": {"distance_curve": {"isotonic": {"x": [2, 1], "y": [1, 2]}}}},
            "planar.distance_curve.isotonic",
        ),
        ({"version": 2, "gaze_offset_px": [1.0]}, "gaze_offset_px"),
        ({"version": 2, "cornea": {"cornea_radius_mm": 7.8, "rotation_centre_cam_mm": [0, 0]}}, "cornea.rotation_centre_cam_mm"),
        ({"version": 2, "colour": "blue"}, "colour"),
        ({"version": 3}, "version"),
        ({"version": 1, "pitch_scale": "x"}, "pitch_scale"),
        ({"version": 1, "rotation_correction": [[2, 0, 0], [0, 1, 0], [0, 0, 1]]}, "rotation_correction"),
    ],
)
def test_bad_calibration_files_name_the_field_in_one_line(tmp_path, document, field):
    path = write(tmp_path, {"format": "glintmarkers.calibration", **document})
    with pytest.raises(FormatError) as caught:
        load_calibration(path)
    message = str(caught.value)
    assert f"field '{field}'" in message and "\n" not in message and str(path) in message


def test_bad_shared_model_files_are_refused(tmp_path):
    with pytest.raises(FormatError, match="format"):
        load_shared_model(write(tmp_path, {"format": "glintmarkers.calibration", "version": 2}, "s.json"))
    with pytest.raises(FormatError, match="linear_weight"):
        load_shared_model(
            write(
                tmp_path,
                {
                    "format": "glintmarkers.shared-model",
                    "version": 1,
                    "pitch_scale": 1.0,
                    "distance_curve": {
                        "isotonic": {"x": [1], "y": [1]},
                        "linear": {"slope": 1, "intercept": 0},
                        "linear_weight": 2,
                    },
                },
                "s.json",
            )
        )
    with pytest.raises(FormatError, match="no such file"):
        load_calibration(tmp_path / "missing.json")


def test_the_bundled_shared_model_loads_and_is_increasing():
    shared = default_shared_model()
    assert 0.5 < shared.pitch_scale < 1.5
    x = np.linspace(1.5, 4.5, 31)
    assert np.all(np.diff(shared.distance_curve(x)) >= 0)
    assert "participants" in shared.fit.get("source", "")
