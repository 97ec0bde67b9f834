"""Fitting calibrations: truth files, the paper's protocol, the paper's method and the model-based one (glint level)."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from glintmarkers.bundled import open_library
from glintmarkers.calibrate import PoseScore, Protocol, fit_shared, fit_user, read_truth_file, with_method
from glintmarkers.calibrate.truth import read_truth_csv
from glintmarkers.errors import FormatError, GlintError
from glintmarkers.evaluation.glintlevel import glint_level_recording
from glintmarkers.optics import Rig
from glintmarkers.pipeline.cornea import EyeRig
from glintmarkers.sim import study1

BOARD = open_library("paper-board-4x4")


def test_truth_csv_columns_and_matching_by_time():
    text = (
        "time_s,marker_id,yaw_deg,pitch_deg,roll_deg,x_m,y_m,z_m,gazed\n"
        "0.0,0,10,-5,2,0.1,0,2.0,1\n"
        "0.0,3,0,0,0,0.5,0,2.0,0\n"
        "0.0667,0,11,-5,2,0.1,0,2.0,1\n"
    )
    truth = read_truth_csv(io.StringIO(text), "poses.csv")
    assert len(truth.frames) == 2 and truth.frames[0].gazed_id == 0
    first = truth.frames[0].markers[0]
    assert first.yaw_pitch_roll_deg == pytest.approx((10.0, -5.0, 2.0)) and first.distance_m == pytest.approx(np.hypot(0.1, 2.0))
    assert truth.at(None, 0.07, 1 / 30).time_s == pytest.approx(0.0667)
    assert truth.at(None, 0.5, 1 / 30) is None
    by_frame = read_truth_csv(io.StringIO("frame,marker_id,yaw_deg,pitch_deg,roll_deg,distance_m\n4,0,0,0,0,3\n"), "f.csv")
    assert by_frame.at(4, 123.0, 0.03).markers[0].distance_m == 3.0 and by_frame.at(5, 0.0, 0.03) is None


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("marker_id,yaw_deg,pitch_deg,roll_deg,distance_m\n0,0,0,0,2\n", "field 'time_s': missing column"),
        ("time_s,marker_id,yaw_deg,pitch_deg,roll_deg\n0,0,0,0,0\n", "field 'distance_m': missing column"),
        ("time_s,marker_id,yaw_deg,pitch_deg,roll_deg,distance_m\n0,0,ten,0,0,2\n", "field 'line 2': yaw_deg must be a number"),
        ("time_s,marker_id,yaw_deg,pitch_deg,roll_deg,distance_m\n0,0.5,0,0,0,2\n", "marker_id must be a whole number"),
        ("time_s,marker_id,yaw_deg,pitch_deg,roll_deg,distance_m\n0,0,0,0,0,-1\n", "distance_m must be positive"),
        ("time_s,marker_id,yaw_deg,pitch_deg,roll_deg,distance_m\n", "no pose rows"),
    ],
)
def test_bad_truth_files_get_one_line_errors(text, message):
    with pytest.raises(FormatError) as caught:
        read_truth_csv(io.StringIO(text), "poses.csv")
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_truth_files_by_suffix_and_a_renderer_truth(tmp_path):
    with pytest.raises(FormatError, match="no such file"):
        read_truth_file(tmp_path / "nope.jsonl")
    bad = tmp_path / "truth.jsonl"
    bad.write_text(json.dumps({"format": "something"}) + "\n")
    with pytest.raises(FormatError, match="format"):
        read_truth_file(bad)


def test_the_papers_protocol_selects_prefix_frames():
    from glintmarkers.calibrate import Recording, Truth

    rec = Recording((), Truth((), "x"), calibrates_orientation=True, calibrates_distance=True)
    p = Protocol.paper()
    assert p.calibrates(rec, "orientation", 9.9) and not p.calibrates(rec, "orientation", 10.0)
    assert p.calibrates(rec, "distance", 4.9) and not p.calibrates(rec, "distance", 5.0)
    assert not p.scored(rec, "orientation", 14.9) and p.scored(rec, "orientation", 15.0)
    assert not p.scored(rec, "distance", 9.0) and p.scored(rec, "distance", 10.0)  # orientation frames are calibration frames too
    other = Recording((), Truth((), "x"), calibrates_orientation=False, calibrates_distance=False)
    assert p.scored(other, "orientation", 0.0) and p.scored(other, "distance", 0.0)
    window = Protocol.window(2.0, 4.0)
    assert (
        window.calibrates(rec, "orientation", 3.0)
        and not window.calibrates(rec, "orientation", 1.0)
        and window.scored(rec, "orientation", 4.0)
    )
    with pytest.raises(GlintError):
        Protocol.window(4.0, 2.0)


def sessions(participant, seconds=9.0, step=3):
    out = []
    for distance in (2.0, 4.0):
        scene, person = study1(participant=participant, distance_m=distance, seconds=seconds)
        rig = person.rig(0)
        out.append(
            glint_level_recording(
                scene,
                rig,
                method="cornea",
                step=step,
                seed=participant,
                calibrates_orientation=distance == 2.0,
                name=f"{distance} m",
            )
        )
    return out, EyeRig.from_rig(Rig.paper_prototype(camera=rig.camera))


@pytest.fixture(scope="module")
def users():
    return {p: sessions(p) for p in (1, 2, 3)}


PROTOCOL = Protocol(orientation=(0.0, 5.0), distance=(0.0, 4.0), orientation_guard_s=1.0)


def test_the_papers_method_fitted_leave_one_out_corrects_planar_poses(users):
    test = 3
    planar = {p: with_method(recs, "planar", library=BOARD, model=model) for p, (recs, model) in users.items()}
    shared = fit_shared({str(p): planar[p] for p in users if p != test}, library=BOARD, model=users[1][1], protocol=PROTOCOL)
    assert 0.3 < shared.pitch_scale < 1.5 and shared.fit["users"] == ["1", "2"]
    calibration, report = fit_user(
        planar[test], library=BOARD, model=users[test][1], shared=shared, protocol=PROTOCOL, parts=("planar", "gaze")
    )
    assert calibration.has_orientation and calibration.has_distance and calibration.gaze_offset_px is not None
    assert report["planar"]["rotation_correction"]["inliers"] > 0.8 * report["planar"]["rotation_correction"]["frames"]
    scored = with_method(planar[test], "planar", library=BOARD, model=users[test][1], calibration=calibration)
    score = PoseScore()
    score.add("3", scored, PROTOCOL)
    (yaw, pitch, roll), _ = score.orientation_mae()
    distance, _ = score.distance_mae()
    # the paper's figures (24 cm, real eyes) are yaw 8–10°, pitch 9–10°, roll 3°, 0.12 m
    assert yaw < 8.0 and pitch < 8.0 and roll < 2.0 and distance < 0.10 and score.r2() > 0.97


def test_the_model_calibration_recovers_the_eye_and_poses_true(users):
    recs, nominal = users[2]
    from glintmarkers.sim.participants import participant

    calibration, report = fit_user(recs, library=BOARD, model=nominal, protocol=PROTOCOL, parts=("cornea",), model_frames=20)
    truth_eye = participant(2).eye
    assert calibration.eye.eye.cornea_radius_mm == pytest.approx(truth_eye.cornea_radius_mm, abs=0.05)
    assert report["cornea"]["rms_px_after"] < 0.05 < report["cornea"]["rms_px_before"]
    scored = with_method(recs, "cornea", library=BOARD, model=nominal, calibration=calibration)
    before, after = PoseScore(), PoseScore()
    before.add("2", recs, PROTOCOL)
    after.add("2", scored, PROTOCOL)
    (yaw, pitch, roll), _ = after.orientation_mae()
    assert max(yaw, pitch) < 1.0 and roll < 0.3 and after.distance_mae()[0] < 0.01
    assert after.distance_mae()[0] < before.distance_mae()[0]


def test_fit_user_refuses_unknown_parts_and_missing_frames(users):
    recs, nominal = users[1]
    with pytest.raises(GlintError, match="unknown part"):
        fit_user(recs, library=BOARD, model=nominal, parts=("colour",))
    late = Protocol.window(100.0, 120.0)  # past the end of every recording: nothing to fit
    calibration, _ = fit_user(recs, library=BOARD, model=nominal, protocol=late, parts=("planar", "gaze"), shared=None)
    assert not calibration.has_orientation and not calibration.has_distance and calibration.gaze_offset_px is None


def test_the_evaluations_paper_calibrator_fits_each_participant_from_the_others(users):
    """The evaluation's seam (calibration frames as raw poses and truths) fits the paper's method."""
    from glintmarkers.calibrate.recordings import calibration_samples
    from glintmarkers.evaluation.calibrate import CalibrationFrames, PaperCalibrator, PoseSample

    def pose_samples(recordings, kind):
        return [
            PoseSample(s.marker.pose, s.truth.R_HM, s.truth.yaw_pitch_roll_deg, s.truth.distance_m)
            for s in calibration_samples(recordings, PROTOCOL, kind)
        ]

    planar = {p: with_method(recs, "planar", library=BOARD, model=model) for p, (recs, model) in users.items()}
    frames = [
        CalibrationFrames(p, pose_samples(recs, "orientation"), pose_samples(recs, "distance")) for p, recs in planar.items()
    ]
    calibrations = PaperCalibrator().fit(frames)
    assert set(calibrations) == {1, 2, 3} and all(c.has_orientation and c.has_distance for c in calibrations.values())
    assert calibrations[3].shared_model["digest"] != calibrations[1].shared_model["digest"]  # each without its own frames
    score = PoseScore()
    score.add("3", with_method(planar[3], "planar", library=BOARD, model=users[3][1], calibration=calibrations[3]), PROTOCOL)
    (yaw, pitch, roll), _ = score.orientation_mae()
    assert yaw < 8.0 and pitch < 8.0 and roll < 2.0 and score.distance_mae()[0] < 0.15
    lonely = PaperCalibrator()
    assert set(lonely.fit(frames[:1])) == {1} and "own frames" in lonely.name
    assert PaperCalibrator().fit([CalibrationFrames(5)]) == {}
