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
    code = main(
        [
            "simulate",
            "--scenario",
            "study1",
            "--participant",
            "2",
            "--distance",
            "2m",
            *SMALL,
            "-o",
            str(out),
            "--preview",
            str(tmp_path / "sheet.png"),
        ]
    )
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
    assert (
        main(
            [
                "simulate",
                "--scenario",
                "study2",
                "--participant",
                "1",
                "--seconds",
                "0.2",
                "--resolution",
                "1920x1080",
                "--frames",
                "--no-noise",
                "-o",
                str(out),
            ]
        )
        == 0
    )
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
    scene.write_text(
        json.dumps(
            {
                "format": "glintmarkers.sim.scene",
                "seconds": 0.2,
                "markers": [{"library": "paper-3x3", "id": 7, "position_m": [0.0, 0.0, 2.5], "angles_deg": [0, 20, 0]}],
            }
        )
    )
    rig_file = Rig.paper_prototype(angle_below_deg=30.0).camera.scaled(640, 360).to_yaml(tmp_path / "calib.yaml")
    out = tmp_path / "c"
    assert (
        main(["simulate", "--scenario", "custom", "--scene", str(scene), "--rig", str(rig_file), "--frames", "-o", str(out)]) == 0
    )
    _, truths = read_truth(out / "truth.jsonl")
    assert truths[0].markers[0].id == 7 and truths[0].markers[0].pitch_deg == pytest.approx(20.0)
    assert cv2.imread(str(out / "frame-000000.png"), cv2.IMREAD_UNCHANGED).shape == (360, 640)


@pytest.mark.parametrize(
    "argv, code, message",
    [
        (["--scenario", "study2", "--distance", "3m"], 2, "--distance applies to study1 and study3 only"),
        (["--scenario", "custom"], 2, "--scene FILE goes with --scenario custom"),
        (["--scenario", "study1", "--resolution", "big"], 2, "--resolution: expected WIDTHxHEIGHT"),
        (["--scenario", "study1", "--seconds", "-1"], 2, "--seconds must be a positive number"),
        (["--scenario", "study1", "--bit-depth", "16"], 2, "16-bit frames need --frames"),
        (["--scenario", "custom", "--scene", "missing.json"], 1, "missing.json: no such file"),
        (["--scenario", "study1", "--rig", "missing.yaml"], 1, "missing.yaml: no such file"),
    ],
)
def test_bad_parameters_get_one_line_errors(tmp_path, capsys, monkeypatch, argv, code, message):
    monkeypatch.chdir(tmp_path)
    defaults = [
        flag_value
        for flag, value in (("--seconds", "0.2"), ("--resolution", "320x180"))
        if flag not in argv
        for flag_value in (flag, value)
    ]
    assert main(["simulate", *argv, *defaults, "-o", str(tmp_path / "o")]) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_existing_outputs_are_not_overwritten_without_force(tmp_path, capsys):
    args = ["simulate", "--scenario", "study1", "--resolution", "320x180", "--seconds", "0.2", "--frames", "-o", str(tmp_path)]
    assert main(args) == 0
    assert main(args) == 1
    assert "already exists; use --force" in capsys.readouterr().err
    assert main([*args, "--force"]) == 0


def _scene_file(tmp_path, **extra):
    scene = tmp_path / "scene.json"
    scene.write_text(
        json.dumps(
            {
                "format": "glintmarkers.sim.scene",
                "seconds": 0.4,
                "markers": [{"library": "paper-3x3", "id": 7, "position_m": [0.0, 0.0, 2.5]}],
                **extra,
            }
        )
    )
    return scene


@pytest.mark.parametrize("fps_args, expected_fps, expected_frames", [([], 5.0, 2), (["--fps", "10"], 10.0, 4)])
def test_custom_scene_keeps_its_own_fps_unless_fps_is_given(tmp_path, fps_args, expected_fps, expected_frames):
    scene = _scene_file(tmp_path, fps=5)
    out = tmp_path / "c"
    assert (
        main(
            [
                "simulate",
                "--scenario",
                "custom",
                "--scene",
                str(scene),
                "--resolution",
                "320x180",
                "--frames",
                *fps_args,
                "-o",
                str(out),
            ]
        )
        == 0
    )
    header, truths = read_truth(out / "truth.jsonl")
    assert header["fps"] == expected_fps and len(truths) == expected_frames


def test_studies_default_to_15_fps(tmp_path):
    out = tmp_path / "s"
    assert (
        main(["simulate", "--scenario", "study2", "--seconds", "0.2", "--resolution", "320x180", "--frames", "-o", str(out)]) == 0
    )
    header, truths = read_truth(out / "truth.jsonl")
    assert header["fps"] == 15.0 and len(truths) == 3


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--scenario", "study1", "--seed", "-1"], "--seed must be ≥ 0"),
        (["--scenario", "study1", "--session", "-2"], "--session must be ≥ 0"),
        (["--scenario", "study2", "--head-turn", "10"], "--head-turn applies to study1 only"),
        (["--scenario", "study1", "--gaze-offset", "10"], "--gaze-offset applies to study3 only"),
        (["--scenario", "study1", "--session", "1", "--rig", "r.yaml"], "--session does not apply with --rig"),
    ],
)
def test_negative_and_inapplicable_options_are_usage_errors(tmp_path, capsys, argv, message):
    assert main(["simulate", *argv, "--seconds", "0.2", "--resolution", "320x180", "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "o").exists()


def test_demo_refuses_a_negative_seed(tmp_path, capsys):
    assert main(["demo", "-o", str(tmp_path / "d"), "--seed", "-1"]) == 2
    assert "--seed must be 0 or more" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def test_a_left_head_turn_renders(tmp_path):
    out = tmp_path / "left"
    assert (
        main(
            [
                "simulate",
                "--scenario",
                "study1",
                "--head-turn",
                "-20",
                "--seconds",
                "0.2",
                "--resolution",
                "320x180",
                "--frames",
                "--no-noise",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    _, truths = read_truth(out / "truth.jsonl")
    assert truths[0].markers[0].distance_m == pytest.approx(3.0)


def test_failed_render_leaves_no_files_and_a_rerun_works(tmp_path, monkeypatch):
    from glintmarkers.sim import output

    real = output.render_session

    def failing(*args, **kwargs):
        for k, item in enumerate(real(*args, **kwargs)):
            if k == 2:
                raise KeyboardInterrupt
            yield item

    monkeypatch.setattr(output, "render_session", failing)
    out = tmp_path / "o"
    args = ["simulate", "--scenario", "study1", "--seconds", "0.4", "--resolution", "320x180", "--frames", "-o", str(out)]
    assert main(args) == 130  # Ctrl-C
    assert not out.exists()  # no frames, no rig.yaml, no temp files, not even the folder it made
    out.mkdir()
    assert main(args) == 130
    assert list(out.iterdir()) == []
    monkeypatch.setattr(output, "render_session", real)
    assert main(args) == 0  # no "already exists"
    assert sorted(p.name for p in out.iterdir()) == [f"frame-00000{i}.png" for i in range(6)] + ["rig.yaml", "truth.jsonl"]


def test_video_failure_leaves_no_video_or_temp(tmp_path, monkeypatch):
    from glintmarkers.sim import output

    real = output.render_session

    def failing(*args, **kwargs):
        for k, item in enumerate(real(*args, **kwargs)):
            if k == 1:
                raise RuntimeError("renderer broke")
            yield item

    monkeypatch.setattr(output, "render_session", failing)
    out = tmp_path / "o"
    out.mkdir()
    with pytest.raises(RuntimeError):
        main(["simulate", "--scenario", "study1", "--seconds", "0.4", "--resolution", "320x180", "-o", str(out)])
    assert list(out.iterdir()) == []


def test_preview_in_a_missing_folder_is_refused_before_rendering(tmp_path, capsys, monkeypatch):
    from glintmarkers.sim import output

    def never(*args, **kwargs):
        raise AssertionError("rendered before checking the outputs")

    monkeypatch.setattr(output, "render_session", never)
    code = main(
        [
            "simulate",
            "--scenario",
            "study1",
            "--seconds",
            "0.2",
            "--resolution",
            "320x180",
            "-o",
            str(tmp_path / "o"),
            "--preview",
            str(tmp_path / "missing" / "sheet.png"),
        ]
    )
    assert code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing" in err[0] and "does not exist" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_png_that_cannot_be_encoded_is_an_error_not_a_bad_file(tmp_path, monkeypatch):
    from glintmarkers.errors import GlintError
    from glintmarkers.sim import output

    monkeypatch.setattr(output.cv2, "imencode", lambda *a: (False, None))
    scene, person = __import__("glintmarkers.sim", fromlist=["study1"]).study1(seconds=0.2)
    rig = person.rig().with_camera(person.rig().camera.scaled(320, 180))
    with pytest.raises(GlintError, match="could not encode"):
        output.write_session(scene, rig, person, tmp_path / "o", as_frames=True)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("as_frames", [True, False])
def test_a_stop_while_the_encoder_thread_starts_waits_for_that_thread(tmp_path, monkeypatch, as_frames):
    """SIGTERM landing inside the encoder pool's ``submit``, after its thread started and before
    the pool registered it, left that thread running past the pool's exit: the main thread then
    released the video writer under a ``VideoWriter.write`` (a segmentation fault at 4K), or, with
    ``--frames``, removed the staging folder under the thread still encoding into it."""
    import os
    import signal
    import threading
    import time

    from glintmarkers.errors import Interrupted
    from glintmarkers.fileio import stop_on_signals
    from glintmarkers.sim import output, study1

    scene, person = study1(seconds=0.2)
    rig = person.rig().with_camera(person.rig().camera.scaled(160, 90))
    masks = []

    def slow(write):  # the encoder still busy when the main thread has unwound
        def encode(*args):
            masks.append(signal.pthread_sigmask(signal.SIG_BLOCK, []))
            time.sleep(0.3)
            return write(*args)

        return encode

    if as_frames:
        monkeypatch.setattr(output, "_png", slow(output._png))
    else:
        real_open = output._open_video

        def open_video(*args):
            writer = real_open(*args)
            return type("SlowWriter", (), {"write": staticmethod(slow(writer.write)), "release": writer.release})()

        monkeypatch.setattr(output, "_open_video", open_video)
    real_start = threading.Thread.start

    def start_then_stop(thread):
        real_start(thread)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)  # the handler runs here, inside submit

    monkeypatch.setattr(threading.Thread, "start", start_then_stop)
    before = set(threading.enumerate())
    with stop_on_signals(), pytest.raises(Interrupted):
        output.write_session(scene, rig, person, tmp_path / "o", as_frames=as_frames)
    monkeypatch.undo()
    assert set(threading.enumerate()) - before == set()  # the encoder thread was joined
    assert list(tmp_path.iterdir()) == []
    assert masks and all(signal.SIGTERM in mask for mask in masks)  # stops go to the main thread
