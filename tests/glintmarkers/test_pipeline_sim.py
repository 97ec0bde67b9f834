"""End to end on rendered frames (``glintmarkers.sim``): pupil, blinks, gazed ID, the board, the demo."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from glintmarkers.bundled import open_library
from glintmarkers.cli import main
from glintmarkers.evaluation.scoring import is_hidden, is_open
from glintmarkers.pipeline.detector import Detector
from glintmarkers.sim import render_frame, study1, study2


def _stream(scene, person, frames, seed=0):
    rig = person.rig(0)
    detector = Detector(open_library("paper-3x3" if scene.name == "study2" else "paper-board-4x4"), rig.camera)
    for i in frames:
        image, truth = render_frame(
            scene, rig, scene.frame_time(i), np.random.default_rng([seed, i]), appearance=person.appearance, frame=i
        )
        yield detector.process(image, scene.frame_time(i)), truth


@pytest.mark.slow
def test_study2_stream_through_a_blink_pupil_gaze_and_ids():
    scene, person = study2(participant=2, seed=0, sweeps=1)
    blink = int(scene.blinks_s[0] * scene.fps)
    pairs = list(_stream(scene, person, range(blink - 8, blink + 10)))
    open_pairs = [(r, t) for r, t in pairs if is_open(t)]
    hidden = [(r, t) for r, t in pairs if is_hidden(t)]
    assert len(open_pairs) >= 12 and hidden
    for result, truth in open_pairs:
        assert not result.blink
        assert math.dist(result.pupil.centre, truth.pupil.ellipse.centre) < 1.0
        if truth.gazed_marker_id is not None:
            assert result.gazed_id == truth.gazed_marker_id
        reported = {m.id for m in result.markers}
        pupil = truth.pupil.ellipse
        well_inside = {  # every glint visible and clear of the pupil's border (one on it is not detectable)
            m.id
            for m in truth.markers
            if all(g.visible for g in m.glints) and np.all(pupil.normalised_radius([g.pixel for g in m.glints]) < 0.95)
        }
        assert reported <= {m.id for m in truth.markers}  # never an ID that is not in the scene
        assert well_inside <= reported
    assert all(r.blink for r, _ in hidden)


@pytest.mark.slow
@pytest.mark.parametrize("distance", [2.0, 3.0, 4.0])
def test_board_detected_with_all_glints_over_the_pupil(distance):
    scene, person = study1(participant=3, distance_m=distance, seconds=6.0)
    checked = 0
    for result, truth in _stream(scene, person, range(0, 90, 9)):
        board = truth.markers[0]
        if not is_open(truth) or not all(g.visible and g.over_pupil for g in board.glints):
            continue
        checked += 1
        assert [m.id for m in result.markers] == [board.id]
        assert len(result.markers[0].glints) == 16
        assert result.markers[0].pose.norm_t > 0
    assert checked >= 5


@pytest.mark.slow
def test_demo_writes_its_outputs_and_scores_well(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "--seconds-per-target", "1.2", "--settle", "0.8"]) == 0
    assert "gazed-ID accuracy per frame" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 108
    per_target = summary["per_frame"]["per_target"]
    assert len(per_target) == 6 and all(v["accuracy"] >= 0.9 for v in per_target.values())
    assert summary["pupil"]["within_1px"] >= 0.99
    assert len((out / "results.jsonl").read_text().splitlines()) == 108
    assert len((out / "truth.jsonl").read_text().splitlines()) == 109  # header + frames
    assert (out / "overlay.mp4").stat().st_size > 0
    # a second run refuses the non-empty folder
    assert main(["demo", "-o", str(out), "--seconds-per-target", "1", "--settle", "0.5"]) == 1
    assert "not empty" in capsys.readouterr().err
