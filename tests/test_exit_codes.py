"""One exit-code table for both command-line shells (issue 14), tested per subcommand.

The same kind of error gives the same code in every subcommand: 1 the work cannot be done (a
missing or bad file, an existing output, a conflict), 2 the command line is wrong (an unknown
option, a value out of range, an impossible marker), 3 a check failed. The README's table is
``glintmarkers.cli_support.EXIT_CODES``.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from glintdesign.cli import COMMANDS as DESIGN_COMMANDS
from glintdesign.cli import main as design
from glintmarkers.cli import COMMANDS as MARKERS_COMMANDS
from glintmarkers.cli import main as markers
from glintmarkers.cli_support import EXIT_CODES

REPO = Path(__file__).resolve().parents[1]

#: Per subcommand: an unknown option (2), a value out of range (2), a missing input file (1).
CASES = {
    ("design", "new"): (["--grid", "100", "--span", "15cm"], None),
    ("design", "show"): (None, ["missing.json"]),
    ("design", "library"): (
        ["add", "lamp.json", "--library", "lib.json", "--id", "-1"],
        ["add", "missing.json", "--library", "lib.json"],
    ),
    ("design", "codes"): (["--grid", "5", "--span", "15cm"], None),
    ("design", "check"): (["lamp.json", "--glint-noise", "nan"], ["missing.json"]),
    ("design", "export"): (["lamp.json", "-o", "out", "--page", "1e6x1e6m"], ["missing.json", "-o", "out"]),
    ("design", "sheet"): (["lamp.json", "-o", "s.pdf", "--copies", "0"], ["missing.json", "-o", "s.pdf"]),
    ("design", "housing"): (["lamp.json", "--format", "obj"], ["missing.json"]),
    ("design", "kerf_test"): (["-o", "k.pdf", "--page", "1e6x1e6m"], None),
    ("design", "board"): (["--squares", "0x0", "-o", "b.pdf"], None),
    ("markers", "templates"): (None, None),
    ("markers", "run"): (["frames", "--library", "paper-3x3", "--fps", "-1"], ["missing.mp4", "--library", "paper-3x3"]),
    ("markers", "calibrate"): (
        ["frames", "--user", "a", "-o", "u.json", "--seconds", "5:1"],
        ["missing.mp4", "--truth", "missing.jsonl", "--user", "a", "-o", "u.json"],
    ),
    ("markers", "fit_shared"): (
        ["frames", "--fps", "-1", "-o", "s.json"],
        ["missing.mp4", "--truth", "missing.jsonl", "-o", "s.json"],
    ),
    ("markers", "params"): (None, ["--params", "missing.json"]),
    ("markers", "view"): (["frames", "--library", "paper-3x3", "--port", "99999"], ["missing.mp4", "--library", "paper-3x3"]),
    ("markers", "camera"): (
        ["calibrate", "frames", "-o", "c.yaml", "--squares", "0x0"],
        ["calibrate", "missing.mp4", "-o", "c.yaml"],
    ),
    ("markers", "demo"): (["--participant", "x"], None),
    ("markers", "score"): (["r.jsonl", "t.jsonl", "--vote", "0"], ["missing.jsonl", "t.jsonl"]),
    ("markers", "evaluate"): (["--jobs", "0", "-o", "report"], None),
    ("markers", "simulate"): (
        ["--scenario", "study1", "--seconds", "-1", "-o", "sim"],
        ["--scenario", "custom", "--scene", "missing.json", "-o", "sim"],
    ),
}


def test_every_subcommand_has_its_cases():
    assert set(CASES) == {("design", c) for c in DESIGN_COMMANDS} | {("markers", c) for c in MARKERS_COMMANDS}


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert design(["new", "--grid", "3", "--span", "15cm", "--code", "10", "-o", "lamp.json"]) == 0
    (tmp_path / "frames").mkdir()
    return tmp_path


def exit_code(main, argv) -> int:
    try:
        return main(argv)
    except SystemExit as stop:  # argparse's own usage errors
        return stop.code


@pytest.mark.parametrize("key", sorted(CASES), ids=lambda key: " ".join(key))
def test_the_same_kind_of_error_gives_the_same_code_in_every_subcommand(workdir, capsys, key):
    cli, module = key
    command = module.replace("_", "-")
    main = design if cli == "design" else markers
    out_of_range, missing = CASES[key]
    assert exit_code(main, [command, "--no-such-option"]) == 2
    if out_of_range is not None:
        assert exit_code(main, [command, *out_of_range]) == 2, capsys.readouterr().err
    if missing is not None:
        assert exit_code(main, [command, *missing]) == 1, capsys.readouterr().err
        assert "missing" in capsys.readouterr().err.strip().splitlines()[-1]


def test_a_failed_check_is_3_and_an_existing_output_is_1(workdir, capsys):
    assert design(["new", "--grid", "3", "--span", "5cm", "--code", "31", "-o", "small.json"]) == 0
    assert design(["check", "small.json", "--range", "6m..8m"]) == 3
    assert design(["new", "--grid", "3", "--span", "15cm", "-o", "lamp.json"]) == 1
    assert "already exists; use --force" in capsys.readouterr().err


def test_the_readme_table_is_the_one_the_shells_use():
    text = (REPO / "README.md").read_text()
    section = text[text.index("## Exit codes") :]
    section = section[: section.index("\n## ", 4)]
    rows = dict(re.findall(r"^\| `?(\d+)`? \| (.+?) \|$", section, flags=re.M))
    assert {int(code) for code in rows} == set(EXIT_CODES) | {129, 143}
