"""``glint-design check`` and the range argument."""

from __future__ import annotations

import json

import pytest

from glintdesign.cli import main
from glintmarkers.errors import UsageError
from glintmarkers.optics import Rig
from glintmarkers.units import parse_length_range


def test_parse_length_range():
    assert parse_length_range("2m..4m") == (2000.0, 4000.0)
    assert parse_length_range("150cm..3m") == (1500.0, 3000.0)
    for bad in ("2m-4m", "4m..2m", "2..4"):
        with pytest.raises(UsageError):
            parse_length_range(bad)


def test_check_bundled_paper_family_warns_about_distance_one(capsys):
    assert main(["check", "paper-3x3"]) == 0  # warnings only: exit 0
    out = capsys.readouterr().out
    assert "| Code distance | WARN |" in out
    assert "minimum distance d = 1" in out and "single missed glint" in out
    assert "--min-distance 2" in out


def test_check_fails_with_exit_3_for_a_short_range_marker_at_4m(tmp_path, capsys):
    small = tmp_path / "small.json"
    assert main(["new", "--grid", "3", "--span", "10cm", "--bits", "11111", "-o", str(small)]) == 0
    capsys.readouterr()
    assert main(["check", str(small), "--json"]) == 3
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    statuses = {check["check"]: check["status"] for check in report["checks"]}
    assert statuses["resolvability"] == "fail" and report["status"] == "fail"
    assert "resolvability" in captured.err
    assert main(["check", str(small), "--range", "2m..3m"]) == 0


def test_check_with_a_rig_file_and_report_output(tmp_path, capsys):
    rig = tmp_path / "rig.yaml"
    Rig.paper_prototype().to_yaml(rig)
    out = tmp_path / "report.md"
    assert main(["check", "paper-board-4x4", "--rig", str(rig), "-o", str(out)]) == 0
    assert out.read_text().startswith("# Check report: paper-board-4x4")
    assert "Farthest distance" in capsys.readouterr().out
    assert main(["check", "paper-board-4x4", "-o", str(out)]) == 1  # exists, no --force


def test_check_rejects_a_reversed_range(capsys):
    assert main(["check", "paper-3x3", "--range", "4m..2m"]) == 2
    assert "near end" in capsys.readouterr().err


def test_check_names_a_layout_file_without_an_id_by_its_code(tmp_path, capsys):
    small = tmp_path / "small.json"
    assert main(["new", "--grid", "3", "--span", "10cm", "--bits", "11111", "-o", str(small)]) == 0
    capsys.readouterr()
    assert main(["check", str(small), "--range", "2m..3m"]) == 0
    out = capsys.readouterr().out
    assert "code 31 (90/180/270°)" in out  # the symmetric code, named by its code
    assert "id 0" not in out and "id None" not in out


def test_check_rejects_a_library_with_no_layouts(tmp_path, capsys):
    from glintmarkers.library import LayoutLibrary, save_library

    empty = tmp_path / "empty.json"
    save_library(LayoutLibrary(name="empty"), empty)
    assert main(["check", str(empty)]) == 1
    captured = capsys.readouterr()
    assert "empty.json: the library has no layouts" in captured.err and "Farthest" not in captured.out
