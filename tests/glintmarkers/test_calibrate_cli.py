"""`glint-markers calibrate` end to end on a rendered recording, and the commands' one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from glintmarkers.cli import main
from glintmarkers.frames import wrap_degrees
from glintmarkers.optics import Camera
from glintmarkers.pipeline.calibration import load_calibration


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """4 s of the Study 1 board at 2 m, participant 3, rendered at 4K."""
    folder = tmp_path_factory.mktemp("rec") / "p3-2m"
    args = ["simulate", "--scenario", "study1", "--participant", "3", "--distance", "2m", "--seconds", "4", "-o", str(folder)]
    assert main(args) == 0
    return folder


def errors_after(results_path, truth_path, start_s):
    """|error| of yaw, pitch, roll and distance of every reported board pose from ``start_s`` on, and
    the number of readings whose glints identification matched to the wrong patches (a 4×4 board
    of 16 dots read a quarter-turn off: not a pose error, so counted apart)."""
    truth = {json.loads(line)["frame"]: json.loads(line) for line in truth_path.read_text().splitlines()[1:]}
    rows, misread = [], 0
    for line in results_path.read_text().splitlines():
        result = json.loads(line)
        for m in result["markers"]:
            known = truth[result["frame"]]["markers"][0]
            if result["t"] < start_s or m["yaw_pitch_roll_deg"] is None:
                continue
            expected = np.array([known["glints"][p]["pixel"] for p in m["patches"]])
            if np.max(np.linalg.norm(expected - np.array(m["glints"]), axis=1)) > 2.0:
                misread += 1
                continue
            angle = np.abs(
                wrap_degrees(np.subtract(m["yaw_pitch_roll_deg"], [known["yaw_deg"], known["pitch_deg"], known["roll_deg"]]))
            )
            rows.append([*angle, abs(m["distance_m"] - known["distance_m"])])
    return np.array(rows), misread


@pytest.mark.slow
def test_calibrate_from_a_prefix_then_run_on_the_rest(recording, tmp_path, capsys):
    user = tmp_path / "user.json"
    camera = Camera.paper_default().to_yaml(tmp_path / "camera.yaml")  # intrinsics only: the eye is not known
    code = main(["calibrate", str(recording), "--user", "p3", "--seconds", "0:2", "--camera", str(camera), "-o", str(user)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "planar orientation: rotation correction" in out and "cornea model: radius" in out and f"Wrote {user}" in out
    calibration = load_calibration(user)
    assert calibration.user == "p3" and calibration.has_orientation and calibration.has_distance and calibration.eye is not None
    # planar roll: the paper reports ≈ 3° (2 s of calibration frames here, not its 10 s)
    for pose, limits in (("planar", (6.0, 6.0, 3.0, 0.10)), ("cornea", (3.0, 3.0, 1.0, 0.04))):
        results = tmp_path / f"{pose}.jsonl"
        args = ["run", str(recording / "eye.mp4"), "--library", "paper-board-4x4", "--calibration", str(user)]
        assert main([*args, "--pose", pose, "--jsonl", str(results), "--no-progress"]) == 0
        errors, misread = errors_after(results, recording / "truth.jsonl", 2.0)
        assert len(errors) >= 20 and misread <= 0.15 * len(errors), (pose, len(errors), misread)
        mae = errors.mean(axis=0)
        assert np.all(mae <= limits), f"{pose}: MAE yaw/pitch/roll/distance {mae} above {limits}"
    # an existing calibration is not overwritten without --force
    assert main(["calibrate", str(recording), "--user", "p3", "--camera", str(camera), "-o", str(user)]) == 1
    assert "already exists" in capsys.readouterr().err


def test_calibrate_and_fit_shared_refuse_bad_input_in_one_line(tmp_path, capsys):
    folder = tmp_path / "frames"
    folder.mkdir()
    assert main(["calibrate", str(folder), "--user", "u", "-o", str(tmp_path / "u.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no truth for this recording" in err[0]
    truth = tmp_path / "poses.csv"
    truth.write_text("time_s,marker_id,yaw_deg\n0,0,1\n")
    assert main(["calibrate", str(folder), "--truth", str(truth), "--user", "u", "-o", str(tmp_path / "u.json")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "poses.csv" in err[0] and "pitch_deg" in err[0]
    assert main(["calibrate", str(folder), "--user", "u", "--seconds", "5:2", "-o", str(tmp_path / "u.json")]) == 2
    assert "--seconds" in capsys.readouterr().err
    assert main(["calibrate", str(folder), "--user", "u", "--parts", "gaze,colour", "-o", str(tmp_path / "u.json")]) == 2
    assert "--parts" in capsys.readouterr().err
    assert main(["fit-shared", str(folder), "--users", "a,b", "-o", str(tmp_path / "s.json")]) == 2
    assert "--users" in capsys.readouterr().err


def test_run_refuses_a_bad_calibration_naming_the_field(tmp_path, capsys):
    bad = tmp_path / "user.json"
    bad.write_text(
        json.dumps(
            {
                "format": "glintmarkers.calibration",
                "version": 2,
                "planar": {"rotation_correction": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]},
            }
        )
    )
    folder = tmp_path / "frames"
    folder.mkdir()
    assert main(["run", str(folder), "--library", "paper-3x3", "--calibration", str(bad)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "planar.rotation_correction" in err[0] and "rotation" in err[0]
