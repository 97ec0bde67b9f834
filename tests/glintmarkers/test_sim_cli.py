"""Tests of ``glint-markers simulate``: outputs, their formats, and one-line errors."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from glintmarkers.cli import main
from glintmarkers.optics import Rig
from glintmarkers.sim import participant, read_truth

SMALL = ["--resolution", "960x540", "--seconds", "1"]


def test_study1_writes_video_truth_rig_and_preview(tmp_path, capsys):
    out = tmp_path / "s1"
    code = main(["simulate", "--scenario", "study1", "--participant", "2", "--distance", "2m", *SMALL,
                 "-o", str(out), "--preview", str(tmp_path / "sheet.png")])
    assert code == 0
    captured = capsys.readouterr()
    assert "Wrote 15 frames" in captured.out and "rendering 15/15" in captured.err
    video = cv2.VideoCapture(str(out / "eye.mp4"))
    frames = 0
    while True:
        ok, frame = video.read()
        if not ok:
            break
        frames += 1
        assert frame.shape[:2] == (540, 960)
    assert frames == 15
    header, truths = read_truth(out / "truth.jsonl")
    assert header["participant"] == 2 and header["frames"] == 15 and len(truths) == 15
    assert truths[0].markers[0].distance_m == pytest.approx(2.0)
    rig = Rig.from_yaml(out / "rig.yaml")
    assert (rig.camera.width, rig.camera.height) == (960, 540)
    # The written rig is the participant's, at the requested resolution.
    expected = participant(2).rig()
    assert rig.camera == expected.camera.scaled(960, 540) and rig.eye == expected.eye
    np.testing.assert_allclose(rig.camera_position, expected.camera_position, atol=1e-9)
    sheet = cv2.imread(str(tmp_path / "sheet.png"))
    assert sheet is not None and sheet.shape[1] == 4 * 480


def test_frames_mode_writes_numbered_pngs_matching_the_truth(tmp_path):
    out = tmp_path / "s2"
    assert main(["simulate", "--scenario", "study2", "--participant", "1", "--seconds", "0.2", "--resolution",
                 "1920x1080", "--frames", "--no-noise", "-o", str(out)]) == 0
    files = sorted(out.glob("frame-*.png"))
    assert [f.name for f in files] == ["frame-000000.png", "frame-000001.png", "frame-000002.png"]
    header, truths = read_truth(out / "truth.jsonl")
    assert len(header["trials"]) == 18 and {m["id"] for m in header["markers"]} == {1, 2, 3, 4, 5, 6}
    image = cv2.imread(str(files[0]), cv2.IMREAD_UNCHANGED)
    assert image.dtype == np.uint8 and image.shape == (1080, 1920)
    visible = [g for m in truths[0].markers for g in m.glints if g.visible]
    assert visible and all(image[int(round(g.pixel[1])), int(round(g.pixel[0]))] > 200 for g in visible)


def test_custom_scene_and_rig_file(tmp_path):
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"format": "glintmarkers.sim.scene", "seconds": 0.2, "markers": [
        {"library": "paper-3x3", "id": 7, "position_m": [0.0, 0.0, 2.5], "angles_deg": [0, 20, 0]}]}))
    rig_file = Rig.paper_prototype(angle_below_deg=30.0).camera.scaled(640, 360).to_yaml(tmp_path / "calib.yaml")
    out = tmp_path / "c"
    assert main(["simulate", "--scenario", "custom", "--scene", str(scene), "--rig", str(rig_file), "--frames",
                 "-o", str(out)]) == 0
    _, truths = read_truth(out / "truth.jsonl")
    assert truths[0].markers[0].id == 7 and truths[0].markers[0].pitch_deg == pytest.approx(20.0)
    assert cv2.imread(str(out / "frame-000000.png"), cv2.IMREAD_UNCHANGED).shape == (360, 640)


@pytest.mark.parametrize("argv, code, message", [
    (["--scenario", "study2", "--distance", "3m"], 2, "--distance applies to study1 and study3 only"),
    (["--scenario", "custom"], 2, "--scene FILE goes with --scenario custom"),
    (["--scenario", "study1", "--resolution", "big"], 2, "--resolution: expected WIDTHxHEIGHT"),
    (["--scenario", "study1", "--seconds", "-1"], 2, "--seconds must be positive"),
    (["--scenario", "study1", "--bit-depth", "16"], 2, "16-bit frames need --frames"),
    (["--scenario", "custom", "--scene", "missing.json"], 1, "missing.json: cannot read"),
    (["--scenario", "study1", "--rig", "missing.yaml"], 1, "missing.yaml: no such file"),
])
def test_bad_parameters_get_one_line_errors(tmp_path, capsys, monkeypatch, argv, code, message):
    monkeypatch.chdir(tmp_path)
    defaults = [flag_value for flag, value in (("--seconds", "0.2"), ("--resolution", "320x180")) if flag not in argv
                for flag_value in (flag, value)]
    assert main(["simulate", *argv, *defaults, "-o", str(tmp_path / "o")]) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_existing_outputs_are_not_overwritten_without_force(tmp_path, capsys):
    args = ["simulate", "--scenario", "study1", "--resolution", "320x180", "--seconds", "0.2", "--frames", "-o", str(tmp_path)]
    assert main(args) == 0
    assert main(args) == 1
    assert "already exists; use --force" in capsys.readouterr().err
    assert main([*args, "--force"]) == 0
