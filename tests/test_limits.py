"""Bounded inputs and one-line errors (issue 14): every case of the issue, with its exact input.

Each bad input is refused before any work, with one line naming the user's path and plain
numbers, and the exit code of the README's table.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from glintdesign.cli import main as design
from glintmarkers.cli import main as markers

DEEP = "[" * 100_000  # issue 14's nesting: a RecursionError in every reader


@pytest.fixture
def files(tmp_path, monkeypatch):
    """A layout, a frame folder and the deeply nested files, in the test's working folder."""
    monkeypatch.chdir(tmp_path)
    assert design(["new", "--grid", "3", "--span", "15cm", "--code", "10", "--name", "lamp", "-o", "lamp.json"]) == 0
    (tmp_path / "deep.json").write_text(DEEP)
    (tmp_path / "deep.yaml").write_text("%YAML:1.0\n---\ncamera_matrix: " + DEEP + "\n")
    (tmp_path / "broken.yaml").write_text("%YAML:1.0\n---\ncamera_matrix: [1, 2\n")
    (tmp_path / "frames").mkdir()
    return tmp_path


def one_line(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert "Traceback" not in lines[0] and "np." not in lines[0] and ".tmp" not in lines[0]
    return lines[0]


@pytest.mark.parametrize(
    "argv",
    [
        ["design", "show", "deep.json"],
        ["design", "check", "deep.json"],
        ["design", "export", "deep.json", "-o", "out"],
        ["design", "library", "add", "deep.json", "--library", "lib.json"],
        ["design", "library", "list", "--library", "deep.json"],
        ["markers", "run", "frames", "--library", "deep.json"],
        ["markers", "run", "frames", "--library", "paper-3x3", "--params", "deep.json"],
        ["markers", "run", "frames", "--library", "paper-3x3", "--calibration", "deep.json"],
        ["markers", "params", "--params", "deep.json"],
        ["markers", "simulate", "--scenario", "custom", "--scene", "deep.json", "-o", "sim"],
    ],
    ids=lambda argv: " ".join(argv[:3]),
)
def test_issue14_deep_json_is_one_line_in_every_reader(files, capsys, argv):
    main = design if argv[0] == "design" else markers
    assert main(argv[1:]) == 1
    line = one_line(capsys)
    assert "deep.json: nests arrays or objects 100000 deep; at most 64 levels are read" in line


def test_issue14_deep_json_in_a_results_file(tmp_path):
    from glintmarkers.errors import FormatError
    from glintmarkers.results_file import read_results

    (tmp_path / "r.jsonl").write_text(DEEP + "\n")
    with pytest.raises(FormatError, match=r"r.jsonl: field 'line 1': nests arrays or objects 100000 deep"):
        read_results(tmp_path / "r.jsonl", as_frame=False)


def test_issue14_deep_json_in_a_truth_file(tmp_path):
    from glintmarkers.errors import FormatError
    from glintmarkers.sim import read_truth

    (tmp_path / "truth.jsonl").write_text('{"format": "glintmarkers.sim.truth", "version": 1}\n' + DEEP + "\n")
    with pytest.raises(FormatError, match=r"truth.jsonl: field 'line 2': nests arrays or objects 100000 deep"):
        read_truth(tmp_path / "truth.jsonl")


@pytest.mark.parametrize(
    "argv",
    [
        ["markers", "run", "frames", "--library", "paper-3x3", "--camera", "{}"],
        ["design", "check", "lamp.json", "--rig", "{}"],
        ["markers", "simulate", "--scenario", "study1", "--seconds", "0.1", "--rig", "{}", "-o", "sim"],
    ],
    ids=["run --camera", "check --rig", "simulate --rig"],
)
@pytest.mark.parametrize("name", ["deep.yaml", "broken.yaml"])
def test_issue14_a_malformed_camera_yaml_is_one_line(files, capsys, argv, name):
    """cv2.FileStorage raised SystemError on these; now one line with OpenCV's reason and line."""
    argv = [name if a == "{}" else a for a in argv]
    main = design if argv[0] == "design" else markers
    assert main(argv[1:]) == 1
    line = one_line(capsys)
    assert f"{name}: not a valid OpenCV FileStorage YAML/JSON file (line 3: " in line
    assert ("Too many nested collections" if name == "deep.yaml" else "Missing , between the elements") in line


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["check", "lamp.json", "--glint-noise", "nan"], "--glint-noise must be a positive number, got nan"),
        (["check", "lamp.json", "--glint-noise", "inf"], "--glint-noise must be a positive number, got inf"),
        (["codes", "--grid", "3", "--span", "15cm", "--time-budget", "-5"], "--time-budget must be a positive number of seconds"),
        (["codes", "--grid", "3", "--span", "15cm", "--iterations", "-1"], "--iterations must be a whole number ≥ 0, got -1"),
        (["export", "lamp.json", "-o", "out", "--ids", "0-1000000000"], "names 1000000001 IDs; a library holds at most 65536"),
        (["housing", "lamp.json", "-o", "out", "--ids", "0-1000000000"], "names 1000000001 IDs"),
        (["new", "--grid", "3", "--span", "1e9m"], "pitch must be at most 1000 mm (span 2000 mm on a 3×3 grid), got 5e+11 mm"),
        (["codes", "--grid", "3", "--span", "1e9m"], "pitch must be at most 1000 mm"),
        (["export", "lamp.json", "-o", "out", "--page", "1e6x1e6m"], "a side is at most 5080 mm (200 in, the largest PDF page)"),
        (["sheet", "lamp.json", "-o", "s.pdf", "--copies", "1000000000"], "--copies must be a whole number from 1 to 1000"),
        (["new", "--grid", "100", "--span", "15cm"], "grid must be between 2 and 8, got 100"),
        (["codes", "--grid", "5", "--span", "15cm"], "code families are searched for grids 2–4"),
    ],
)
def test_issue14_limits_and_values_are_refused_at_once(files, capsys, argv, message):
    start = time.monotonic()
    assert design(argv) == 2
    assert message in one_line(capsys)
    assert time.monotonic() - start < 30  # refused before any search, render or allocation (a loose bound)
    assert not (files / "out").exists() and not (files / "s.pdf").exists()


def test_issue14_a_layout_file_with_a_huge_pitch_is_refused_when_read(files, capsys):
    doc = json.loads((files / "lamp.json").read_text())
    doc["layout"]["pitch_mm"] = 1e12
    (files / "huge.json").write_text(json.dumps(doc))
    assert design(["export", "huge.json", "-o", "out"]) == 1
    assert "huge.json: field 'layout': pitch must be at most 1000 mm" in one_line(capsys)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"secnds": 5}, "secnds"),
        ({"markers": [{"library": "paper-3x3", "id": 5, "postion_m": [0, 0, 2]}]}, "markers[0].postion_m"),
        ({"spurious": [{"kind": "lens", "strenght": 2.0}]}, "spurious[0].strenght"),
    ],
)
def test_issue14_unknown_fields_in_scene_files_are_refused(files, capsys, change, field):
    scene = {
        "format": "glintmarkers.sim.scene",
        "seconds": 0.1,
        "markers": [{"library": "paper-3x3", "id": 5, "position_m": [0, 0, 2]}],
    }
    scene.update(change)
    (files / "scene.json").write_text(json.dumps(scene))
    assert markers(["simulate", "--scenario", "custom", "--scene", "scene.json", "--resolution", "160x90", "-o", "sim"]) == 1
    assert f"scene.json: field '{field}': unknown field" in one_line(capsys)
    assert not (files / "sim").exists()


def test_issue14_a_gaze_with_two_targets_is_refused(files, capsys):
    scene = {
        "format": "glintmarkers.sim.scene",
        "markers": [{"library": "paper-3x3", "id": 5, "position_m": [0, 0, 2]}],
        "gaze": {"marker": 0, "typo": 1},
    }
    (files / "scene.json").write_text(json.dumps(scene))
    assert markers(["simulate", "--scenario", "custom", "--scene", "scene.json", "-o", "sim"]) == 1
    assert "scene.json: field 'gaze'" in one_line(capsys)


def test_issue14_errors_name_the_target_not_a_hidden_temp_file(tmp_path, monkeypatch, capsys):
    """A full disk while a file is written: the message names the user's path."""
    import errno

    def full(self, data):
        raise OSError(errno.ENOSPC, "No space left on device", str(self))

    monkeypatch.setattr(Path, "write_bytes", full)
    assert design(["new", "--grid", "3", "--span", "15cm", "-o", str(tmp_path / "m.json")]) == 1
    line = one_line(capsys)
    assert line == f"glint-design: error: {tmp_path / 'm.json'}: cannot write it (No space left on device)"
    assert list(tmp_path.iterdir()) == []


def test_numbers_in_messages_are_plain():
    from glintmarkers.errors import LayoutError
    from glintmarkers.layout import MarkerLayout

    np = pytest.importorskip("numpy")
    with pytest.raises(LayoutError) as error:
        MarkerLayout(grid=3, pitch=np.float64(-2.5), patch_diameter=12.0, anchor_diameter=20.0)
    assert str(error.value) == "pitch must be a positive length in mm, got -2.5"


@pytest.mark.slow
def test_issue14_third_party_log_lines_do_not_precede_our_message(tmp_path, fork_server):
    """FFmpeg printed "moov atom not found" before our one-line error; now our line stands alone."""
    (tmp_path / "g.mp4").write_bytes(b"garbage" * 100)
    code = fork_server.run("markers", ["run", "g.mp4", "--library", "paper-3x3"], tmp_path, tmp_path / "stderr.txt")
    assert code == 1
    assert (tmp_path / "stderr.txt").read_text().splitlines() == ["glint-markers: error: g.mp4: cannot open this video file"]
