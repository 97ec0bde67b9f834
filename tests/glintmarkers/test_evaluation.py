"""The evaluation: the paper's scoring rules, ``glint-markers score`` and ``glint-markers evaluate``."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from glintmarkers.cli import main
from glintmarkers.ellipse import Ellipse
from glintmarkers.evaluation.records import FrameRecord, MarkerRecord
from glintmarkers.evaluation.scoring import (
    STAGES,
    IdTally,
    PoseSample,
    distance_accuracy,
    gaze_segments,
    orientation_mae,
    score_ids,
    trial_frames,
    vote_stage,
    vote_windows,
    wrap_deg,
)
from glintmarkers.sim.truth import FrameTruth, PupilTruth


def record(frame: int, gazed: int | None, error: float = 0.1, *, blink: bool = False) -> FrameRecord:
    markers = () if gazed is None else (MarkerRecord(gazed, True, (100.0, 100.0), (), error, None, None, None, None),)
    return FrameRecord(frame, frame / 15.0, blink, None if blink else (100.0, 100.0), gazed, gazed, markers)


def truth(frame: int, gazed: int | None = None, closure: float = 0.0) -> FrameTruth:
    return FrameTruth(
        frame=frame,
        time_s=frame / 15.0,
        gaze_dir_head=(0.0, 0.0, 1.0),
        gazed_marker_id=gazed,
        eyelid_closure=closure,
        blinking=closure > 0.5,
        pupil=PupilTruth(Ellipse(100.0, 100.0, 40.0, 30.0, 0.0), 1.0 - closure),
        cornea_centre_head_mm=(0.0, 0.0, 0.0),
        markers=(),
    )


def test_scored_frames_start_after_the_settle_time_of_each_trial():
    segments = trial_frames([(0.0, 4), (5.0, 2)], fps=15.0, duration_s=10.0, settle_s=3.0)
    assert segments[0] == (list(range(45, 75)), 4)
    assert segments[1] == (list(range(120, 150)), 2)
    # Without trials: runs of the true gazed marker, from settle_s after each change.
    truths = [truth(i, 1 if i < 30 else 2) for i in range(60)]
    assert gaze_segments(truths, 15.0, settle_s=1.0) == [(list(range(15, 30)), 1), (list(range(45, 60)), 2)]


def test_votes_use_non_overlapping_windows_and_break_ties_by_error():
    records = [record(0, 3, 0.5), record(1, 3, 0.5), record(2, 7, 0.1), record(3, 7, 0.1), record(4, None)]
    assert vote_windows(records, 5) == [7]  # 2–2 tie: the lower mean error wins
    assert vote_windows(records + [record(5, 3)], 5) == [7]  # a partial last window is dropped
    assert vote_windows([record(0, None)] * 5, 5) == [None]
    # the runtime's rule: frames without an ID vote for "no ID", blinks abstain
    unsure = [record(0, 3), record(1, None), record(2, None), record(3, 3), record(4, None)]
    assert vote_windows(unsure, 5) == [None]
    blinks = [record(0, 3), record(1, None, blink=True), record(2, None, blink=True), record(3, 3), record(4, None)]
    assert vote_windows(blinks, 5) == [3]
    assert vote_stage([None, None, None, "ID", "ID"]) == "vote"
    assert vote_stage([None, "pupil", "pupil", "ID", None]) == "pupil"


def test_accuracy_counts_answers_and_strict_accuracy_counts_frames():
    tally = IdTally()
    for predicted in (1, 1, 1, 2, None):
        tally.add(1, predicted)
    assert tally.accuracy(1) == 0.75 and tally.strict_accuracy(1) == 0.6
    assert tally.wrong_rate() == 0.25 and tally.none_rate() == 0.2
    document = tally.to_dict()
    assert document["confusion"] == {"1": {"1": 3, "2": 1, "none": 1}}


def test_failure_stages_from_files():
    truths = {i: truth(i, 1, closure=0.9 if i == 2 else 0.0) for i in range(5)}
    records = {0: record(0, 1), 1: record(1, 2), 2: record(2, None, blink=True), 3: record(3, None, blink=True)}
    score = score_ids(records, truths, [([0, 1, 2, 3, 4], 1)], window=5)
    # frame 1 gazed the wrong marker with the target absent and unreadable (no truth markers): hidden;
    # frame 2 is a blink; frame 3 an open eye flagged as a blink: pupil; frame 4 has no result: pupil.
    assert score.per_frame.stages == {"hidden": 1, "blink": 1, "pupil": 2}
    assert score.voted.to_dict()["confusion"] == {"1": {"1": 1}}


def test_orientation_and_distance_are_averaged_within_then_across_participants():
    def sample(p, err, true_d, est_d):
        return PoseSample(p, "", 0, (0.0, 0.0, 0.0), (err, -err, 0.0), true_d, est_d)

    samples = [sample(0, 2.0, 2.0, 2.1)] * 9 + [sample(0, 2.0, 3.0, 3.1)] + [sample(1, 4.0, 2.0, 1.9)]
    o = orientation_mae(samples)
    assert o["yaw"]["mae_deg"] == pytest.approx(3.0) and o["yaw"]["sd_deg"] == pytest.approx(math.sqrt(2.0))
    d = distance_accuracy(samples)
    assert d["mae_m"] == pytest.approx(0.1)
    assert [b["bin_m"] for b in d["bins"]] == [2.0, 3.0]
    assert d["bins"][0]["est_m"] == pytest.approx(2.0)  # participant means 2.1 and 1.9
    assert wrap_deg(350.0) == -10.0 and wrap_deg(-190.0) == 170.0 and wrap_deg(180.0) == 180.0


def test_score_gives_one_line_errors(tmp_path, capsys):
    results, truth_file = tmp_path / "results.jsonl", tmp_path / "truth.jsonl"
    results.write_text('{"frame": 0}\n')
    truth_file.write_text(json.dumps({"format": "glintmarkers.sim.truth", "version": 1, "fps": 15}) + "\n")
    assert main(["score", str(results), str(truth_file)]) == 1
    err = capsys.readouterr().err
    assert "results.jsonl: field 'line 1': not a glint-markers result" in err and err.count("\n") == 1
    assert main(["score", str(tmp_path / "none.jsonl"), str(truth_file)]) == 1
    assert "no such file" in capsys.readouterr().err
    assert main(["score", str(results), str(truth_file), "--vote", "0"]) == 2


# --------------------------------------------------------------------------------------------
# The whole harness, once: evaluate --study all --quick (CI runs it)
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    # OpenCV's thread pool running in this process, as in any long-lived one (a calibration, a
    # viewer): the harness's workers must not inherit it (forked workers deadlocked on its lock).
    cv2.GaussianBlur(np.zeros((2000, 2000), np.float32), (31, 31), 5.0)
    root = tmp_path_factory.mktemp("evaluate")
    out, cache = root / "report", root / "cache"
    argv = ["evaluate", "--study", "all", "--quick", "--jobs", "2", "--conditions", "realistic"]
    assert main([*argv, "--cache", str(cache), "--recordings", "-o", str(out), "--no-progress"]) == 0
    return out, cache


@pytest.mark.slow
def test_quick_evaluation_writes_the_report_with_plots(quick_report):
    out, _ = quick_report
    summary = json.loads((out / "summary.json").read_text())
    index = (out / "index.md").read_text()
    for heading in ("### Study 1", "### Study 2", "### Study 3", "## Gallery", "paper 94–99 %", "0.955"):
        assert heading in index
    assert {p.split("/")[-1] for p in summary["plots"]} >= {
        "study2-confusion-realistic-ippe.png",
        "study1-detection-realistic-ippe.png",
    }
    for name in summary["plots"] + ["gallery/realistic.png"]:
        assert (out / name).stat().st_size > 1000
    realistic = summary["scores"]["realistic/ippe"]["2"]["pooled"]["per_frame"]
    assert 0.9 <= realistic["accuracy"] <= 1.0
    assert set(realistic["failure_stages"]) <= set(STAGES)  # the report says which stage lost a frame
    if realistic["strict_accuracy"] < 1.0:
        assert realistic["failure_stages"]
    rows = (out / "frames.csv").read_text().splitlines()
    assert rows[0].startswith("condition,method,study") and len(rows) > 800


@pytest.mark.slow
def test_score_agrees_with_the_evaluations_own_scoring(quick_report, capsys):
    out, _ = quick_report
    summary = json.loads((out / "summary.json").read_text())
    for condition in ("realistic",):
        people = summary["scores"][f"{condition}/ippe"]["2"]["participants"]
        for p, entry in people.items():
            folder = out / "recordings" / f"{condition}-ippe" / f"study2-p{int(p):02d}"
            capsys.readouterr()
            assert main(["score", str(folder / "results.jsonl"), str(folder / "truth.jsonl"), "--json"]) == 0
            scored = json.loads(capsys.readouterr().out)
            for key in ("per_frame", "voted_5"):
                theirs, ours = scored[key], entry[key]
                assert {k: theirs[k] for k in ("frames", "accuracy", "per_target", "confusion")} == {
                    k: ours[k] for k in ("frames", "accuracy", "per_target", "confusion")
                }
            assert scored["pupil"] == entry["pupil"]


@pytest.mark.slow
def test_a_second_run_comes_from_the_cache_with_the_same_scores(quick_report, tmp_path):
    out, cache = quick_report
    again = tmp_path / "again"
    argv = [
        "evaluate",
        "--study",
        "2",
        "--quick",
        "--conditions",
        "realistic",
        "--cache",
        str(cache),
        "-o",
        str(again),
        "--no-progress",
    ]
    assert main(argv) == 0
    first = json.loads((out / "summary.json").read_text())
    second = json.loads((again / "summary.json").read_text())
    assert second["cached_recordings"] == second["recordings"] == 2
    assert second["scores"]["realistic/ippe"]["2"] == first["scores"]["realistic/ippe"]["2"]
    assert main(argv) == 1  # the report folder is not empty: --force is needed


@pytest.mark.slow
def test_a_pose_calibrator_fills_the_orientation_and_distance_tables(quick_report):
    """The calibration seam with the paper's per-user fit (shared parts from the other participant)."""
    from glintmarkers.evaluation.calibrate import PaperCalibrator
    from glintmarkers.evaluation.studies import QUICK, plan, run_unit, score_board_study

    _, cache = quick_report
    done = [run_unit(u, str(cache)) for u in plan(["1"], ["realistic"], QUICK)]
    assert all(d.cached for d in done)
    scores = score_board_study(done, QUICK, "1", PaperCalibrator())
    assert set(scores["sizes"]) == {12, 24, 36}
    assert scores["orientation"]["0"]["2"]["participants"] == 2
    assert math.isfinite(scores["distance"]["mae_m"]) and scores["distance"]["frames"] > 100
    assert scores["orientation"] == scores["sizes"][24]["orientation"]


def test_score_reads_files_and_prints_a_summary(tmp_path, capsys):
    """A tiny recording: two trials, the second read as another ID once."""
    header = {"format": "glintmarkers.sim.truth", "version": 1, "fps": 15.0, "frames": 20,
              "trials": [{"onset_s": 0.0, "marker_id": 1}, {"onset_s": 0.6, "marker_id": 2}]}  # fmt: skip
    truths = [truth(i, 1 if i < 9 else 2) for i in range(20)]
    answers = [1] * 9 + [2, 2, 2, 5, 2, 2, 2, 2, 2, 2, 2]
    results = [{**_result_dict(record(i, a)), "frame": i} for i, a in enumerate(answers)]
    (tmp_path / "truth.jsonl").write_text("\n".join([json.dumps(header)] + [json.dumps(t.to_dict()) for t in truths]) + "\n")
    (tmp_path / "results.jsonl").write_text("\n".join(json.dumps(r) for r in results) + "\n")
    assert main(["score", str(tmp_path / "results.jsonl"), str(tmp_path / "truth.jsonl"), "--settle", "0.2", "--json"]) == 0
    scores = json.loads(capsys.readouterr().out)
    assert scores["scored_frames"] == 6 + 8  # frames 3–8 and 12–19
    assert scores["per_frame"]["per_target"]["2"] == {
        "correct": 7,
        "wrong": 1,
        "none": 0,
        "accuracy": 0.875,
        "strict_accuracy": 0.875,
    }
    assert scores["voted_5"]["confusion"] == {"1": {"1": 1}, "2": {"2": 1}}
    assert main(["score", str(tmp_path / "results.jsonl"), str(tmp_path / "truth.jsonl"), "--settle", "0.2"]) == 0
    assert "gazed ID per frame: 92.9% of answered" in capsys.readouterr().out


def _result_dict(r: FrameRecord) -> dict:
    return {
        "t": r.t, "frame": r.frame, "blink": r.blink, "gazed_id": r.gazed_id, "gazed_id_voted": r.gazed_id_voted,
        "pupil": {"ellipse": {"centre": list(r.pupil_centre), "axes": [40, 30], "angle_deg": 0}, "confidence": 1.0},
        "markers": [{"id": m.id, "gazed": m.gazed, "centroid": list(m.centroid), "glints": [], "error_px": m.error_px,
                     "pose": None, "yaw_pitch_roll_deg": None, "distance_m": None} for m in r.markers],
    }  # fmt: skip


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--conditions", "foggy"], "--conditions"),
        (["--jobs", "0"], "--jobs"),
        (["--participants", "0"], "--participants"),
        (["--seconds", "10"], "--seconds must exceed the calibration prefix (15 s)"),
    ],
)
def test_evaluate_refuses_bad_options_before_rendering(tmp_path, capsys, argv, message):
    assert main(["evaluate", *argv, "-o", str(tmp_path / "r"), "--no-cache"]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
