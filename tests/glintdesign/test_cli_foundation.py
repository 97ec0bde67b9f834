"""glint-design new / show / library: files written, summaries, exit codes, no-overwrite rule."""

import json
import subprocess
import sys

import pytest

from glintdesign.cli import main
from glintmarkers.formats import read_layout
from glintmarkers.library import load_library


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_readme_first_command_writes_the_paper_marker(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, _ = run(capsys, "new", "--grid", "3", "--span", "15cm", "-o", "my-marker")
    assert code == 0
    layout = read_layout(tmp_path / "my-marker.json")
    assert (layout.grid, layout.pitch, layout.patch_diameter, layout.anchor_diameter) == (3, 75.0, 12.0, 20.0)
    assert layout.dot_count == 4
    assert "short/mid-range defaults" in out and "pitch 75 mm" in out and "o · O" in out


def test_long_range_defaults_chosen_by_pitch(tmp_path, capsys):
    code, out, _ = run(capsys, "new", "--grid", "4", "--span", "36cm", "--code", "4095", "-o", str(tmp_path / "b.json"))
    assert code == 0
    layout = read_layout(tmp_path / "b.json")
    assert (layout.pitch, layout.patch_diameter, layout.anchor_diameter, layout.dot_count) == (120.0, 16.0, 30.0, 16)
    assert "long-range defaults" in out


def test_bits_and_code_agree(tmp_path, capsys):
    run(capsys, "new", "--grid", "3", "--span", "15cm", "--bits", "01010", "-o", str(tmp_path / "a"))
    run(capsys, "new", "--grid", "3", "--pitch", "75mm", "--code", "10", "-o", str(tmp_path / "b"))
    assert read_layout(tmp_path / "a.json") == read_layout(tmp_path / "b.json")


def test_json_summary(tmp_path, capsys):
    code, out, _ = run(capsys, "new", "--grid", "3", "--span", "6in", "--name", "lamp", "--json", "-o", str(tmp_path / "l"))
    summary = json.loads(out)
    assert code == 0 and summary["layout"]["name"] == "lamp" and summary["layout"]["span_mm"] == pytest.approx(152.4)


def test_existing_file_is_not_overwritten_without_force(tmp_path, capsys):
    target = tmp_path / "m.json"
    assert run(capsys, "new", "--grid", "3", "--span", "15cm", "--code", "1", "-o", str(target))[0] == 0
    before = target.read_bytes()
    code, _, err = run(capsys, "new", "--grid", "3", "--span", "15cm", "--code", "2", "-o", str(target))
    assert code == 1 and "already exists; use --force" in err and target.read_bytes() == before
    assert run(capsys, "new", "--grid", "3", "--span", "15cm", "--code", "2", "-o", str(target), "--force")[0] == 0
    assert read_layout(target).code == 2


@pytest.mark.parametrize(
    ("argv", "exit_code", "message"),
    [
        (["new", "--grid", "3", "--span", "15"], 2, "did you mean 15mm or 15cm?"),
        (["new", "--grid", "3"], 2, "give --span"),
        (["new", "--grid", "3", "--span", "15cm", "--pitch", "80mm"], 2, "disagree"),
        (["new", "--grid", "3", "--span", "15cm", "--code", "1", "--bits", "10000"], 2, "not allowed with"),
        (["new", "--grid", "9", "--span", "15cm"], 2, "grid must be between 2 and 8"),
        (["new", "--grid", "3", "--span", "15cm", "--code", "32"], 2, "code must be a whole number from 0 to 31"),
        (["new", "--grid", "3", "--span", "3cm"], 2, "overlap"),
        (["new", "--grid", "3", "--span", "15cm", "--anchor", "13mm"], 2, "orientation anchor"),
        (["show", "nothing-here.json"], 1, "no such file, nor a bundled library"),
        ([], 2, ""),
    ],
)
def test_errors_and_exit_codes(tmp_path, capsys, monkeypatch, argv, exit_code, message):
    monkeypatch.chdir(tmp_path)
    try:
        code, _, err = run(capsys, *argv)
    except SystemExit as stop:  # argparse usage errors
        code, err = stop.code, capsys.readouterr().err
    assert code == exit_code
    assert message in err
    assert list(tmp_path.iterdir()) == []


def test_show_layout_and_bundled_library(tmp_path, capsys):
    run(capsys, "new", "--grid", "3", "--span", "15cm", "--code", "10", "-o", str(tmp_path / "m"))
    code, out, _ = run(capsys, "show", str(tmp_path / "m.json"))
    assert code == 0 and "code    10 (bits 01010" in out
    code, out, _ = run(capsys, "show", "paper-3x3")
    assert code == 0 and out.startswith("paper-3x3: 32 layouts") and len(out.strip().splitlines()) == 34


def test_library_add_list_show_remove(tmp_path, capsys):
    lib = tmp_path / "home.json"
    for code in (10, 17):
        run(capsys, "new", "--grid", "3", "--span", "15cm", "--code", str(code), "-o", str(tmp_path / f"m{code}"))
    code, out, _ = run(capsys, "library", "add", str(tmp_path / "m10.json"), "--library", str(lib))
    assert code == 0 and out.startswith("Created") and "id 0" in out
    code, out, _ = run(capsys, "library", "add", str(tmp_path / "m17.json"), "--id", "5", "--library", str(lib))
    assert code == 0 and "id 5" in out
    assert load_library(lib).ids == (0, 5)
    before = lib.read_bytes()
    code, _, err = run(capsys, "library", "add", str(tmp_path / "m10.json"), "--library", str(lib))
    assert code == 1 and "same grid, pitch and code as id 0" in err and lib.read_bytes() == before
    code, out, _ = run(capsys, "library", "show", "5", "--library", str(lib))
    assert code == 0 and "code    17" in out
    code, out, _ = run(capsys, "library", "list", "--library", str(lib))
    assert code == 0 and "2 layouts" in out
    assert run(capsys, "library", "remove", "0", "--library", str(lib))[0] == 0
    assert load_library(lib).ids == (5,)
    code, _, err = run(capsys, "library", "remove", "0", "--library", str(lib))
    assert code == 1 and "no layout with id 0" in err


def test_bundled_libraries_are_read_only(capsys, tmp_path):
    run(capsys, "new", "--grid", "3", "--span", "15cm", "-o", str(tmp_path / "m"))
    code, _, err = run(capsys, "library", "add", str(tmp_path / "m.json"), "--library", "paper-3x3")
    assert code == 1 and "bundled library and read-only" in err
    assert run(capsys, "library", "show", "31", "--library", "paper-3x3")[0] == 0


def test_help_imports_no_heavy_dependency():
    script = (
        "import sys, contextlib, io\n"
        "from glintdesign.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try: main(['--help'])\n"
        "    except SystemExit: pass\n"
        "heavy = [m for m in ('build123d', 'reportlab', 'trimesh', 'OCP', 'cv2', 'sklearn', 'scipy') if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == ""


def test_console_scripts_exit_codes(tmp_path):
    scripts = {"glint-design": ["new", "--grid", "3", "--span", "15"], "glint-markers": ["templates"]}
    bindir = __import__("pathlib").Path(sys.executable).parent
    usage = subprocess.run([bindir / "glint-design", *scripts["glint-design"]], capture_output=True, text=True)
    assert usage.returncode == 2 and "did you mean" in usage.stderr
    listing = subprocess.run([bindir / "glint-markers", *scripts["glint-markers"]], capture_output=True, text=True)
    assert listing.returncode == 0 and "paper-3x3" in listing.stdout and "paper-board-4x4" in listing.stdout


def test_library_in_a_missing_folder_is_a_one_line_error(tmp_path, capsys):
    run(capsys, "new", "--grid", "3", "--span", "15cm", "-o", str(tmp_path / "m"))
    code, _, err = run(capsys, "library", "add", str(tmp_path / "m.json"), "--library", str(tmp_path / "nodir" / "home.json"))
    assert code == 1 and "cannot lock the file for writing" in err and len(err.strip().splitlines()) == 1


def test_os_errors_become_one_line_errors(tmp_path, capsys):
    folder = tmp_path / "taken.json"
    folder.mkdir()  # a folder where the output file should go
    code, _, err = run(capsys, "new", "--grid", "3", "--span", "15cm", "-o", str(folder), "--force")
    assert code == 1 and err.strip() == f"glint-design: error: {folder}: is a folder, not a file"


def test_zero_min_gap_is_accepted(tmp_path, capsys):
    target = tmp_path / "m.json"
    assert run(capsys, "new", "--grid", "3", "--span", "15cm", "--min-gap", "0mm", "-o", str(target))[0] == 0
    assert read_layout(target).min_gap == 0.0
