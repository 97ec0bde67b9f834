"""The designer's public API: one lazy import, library errors in parameters, flags on the command line."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

import glintdesign as gd
from glintdesign.cli import main
from glintdesign.errors import ParameterError, ParameterLimit, flag_message

PACKAGE = Path(gd.__file__).parent


def test_one_import_gives_every_task_and_loads_no_back_end():
    """``import glintdesign`` names layouts, families, checks, exports, housings, materials; each
    back-end loads on first use only."""
    script = (
        "import sys, glintdesign as gd\n"
        "heavy = ('reportlab', 'build123d', 'trimesh', 'OCP', 'cv2', 'ezdxf', 'sklearn', 'scipy')\n"
        "before = [m for m in heavy if m in sys.modules]\n"
        "names = [n for n in gd.__all__ if getattr(gd, n) is None]\n"
        "print(before, names, sorted(set(dir(gd)) >= set(gd.__all__) and ['ok'] or []))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[] [] ['ok']"
    for name in ("design_layout", "search_family", "run_checks", "write_templates", "write_sheets", "write_housings"):
        assert name in gd.__all__
    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        gd.nothing  # noqa: B018


def _raise_messages(path: Path):
    """Every string constant inside a ``raise`` statement of one module, with its line."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Raise) and node.exc is not None:
            for sub in ast.walk(node.exc):
                if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
                    yield node.lineno, sub.value


def test_library_errors_name_parameters_not_flags():
    """No error raised by a library module names a command-line flag (the CLI adds them)."""
    flagged = [
        f"{path.relative_to(PACKAGE)}:{line}: {text!r}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if "commands" not in path.parts and path.name != "cli.py"
        for line, text in _raise_messages(path)
        if re.search(r"(^|[\s(])--[a-z]", text)
    ]
    assert flagged == []


def test_the_scan_catches_a_flag_in_a_library_error(tmp_path):
    module = tmp_path / "bad.py"
    module.write_text('def f(x):\n    raise ValueError(f"--kerf must be positive, got {x}")\n')
    assert [text for _, text in _raise_messages(module)] == ["--kerf must be positive, got "]


@pytest.mark.parametrize(
    ("error", "library", "command_line"),
    [
        (
            ParameterError("kerf", "kerf 6 mm is not smaller than 6 mm"),
            "kerf 6 mm is not smaller than 6 mm",
            "--kerf 6 mm is not smaller than 6 mm",
        ),
        (
            ParameterError("pocket_depth", "pocket depth must be positive"),
            "pocket depth must be positive",
            "--pocket-depth must be positive",
        ),
        (ParameterError("span", "give {span} or {pitch}", also=("pitch",)), "give span or pitch", "give --span or --pitch"),
        (ParameterLimit("window_thickness", "drop the window"), "drop the window", "drop the window (--window)"),
        (
            ParameterLimit("overwrite", "x: already exists; use {overwrite} to overwrite it"),
            "x: already exists; use overwrite=True to overwrite it",
            "x: already exists; use --force to overwrite it",
        ),
    ],
)
def test_parameter_errors_read_as_parameters_in_python_and_as_flags_on_the_command_line(error, library, command_line):
    assert str(error) == library
    assert flag_message(error) == command_line


def test_the_command_line_turns_parameters_into_flags(tmp_path, capsys):
    assert main(["sheet", "paper-3x3", "-o", str(tmp_path / "s.pdf"), "--kerf", "7mm"]) == 2
    assert (
        capsys.readouterr().err.strip() == "glint-design: error: --kerf 7 mm is not smaller than the smallest patch radius (6 mm)"
    )
    with pytest.raises(ParameterError, match=r"^kerf 7 mm is not smaller") as error:
        gd.write_templates(gd.layouts_of("paper-3x3"), tmp_path / "t", kerf=7.0)
    assert error.value.parameter == "kerf"


def test_check_takes_the_photometry_of_a_material(tmp_path, capsys, monkeypatch):
    import glintdesign.checks as checks

    seen = []
    monkeypatch.setattr(checks, "run_checks", lambda markers, settings, **kw: seen.append(settings) or _stop())
    lamp = tmp_path / "lamp.json"
    assert main(["new", "--grid", "3", "--span", "15cm", "--code", "10", "-o", str(lamp)]) == 0
    with pytest.raises(_Stop):
        main(["check", str(lamp), "--material", "glass-bead"])
    assert seen[0].sheeting == gd.material("glass-bead").sheeting == "engineer"
    with pytest.raises(SystemExit):  # a material is a sheeting: not both
        main(["check", str(lamp), "--material", "3m-983", "--sheeting", "engineer"])


class _Stop(Exception):
    pass


def _stop():
    raise _Stop


def test_checking_a_library_reports_each_step():
    steps = []
    report = gd.run_checks(gd.layouts_of("paper-3x3"), gd.CheckSettings(ippe_trials=5), progress=lambda *step: steps.append(step))
    assert [(done, total, what) for done, total, what in steps] == [
        (1, 6, "code distance"),
        (2, 6, "geometry"),
        (3, 6, "anchor"),
        (4, 6, "resolvability"),
        (5, 6, "pose"),
        (6, 6, "farthest distance"),
    ]
    assert report.result("code-distance").status.value == "warn"


def test_a_family_search_reports_its_rounds():
    steps = []
    family = gd.search_family(
        gd.FamilySpec(grid=3, min_distance=2, rotation_aware=True), iterations=300, seed=1, progress=lambda *s: steps.append(s)
    )
    assert steps and [done for done, _, _ in steps] == list(range(0, 300, 3))[: len(steps)]
    assert {total for _, total, _ in steps} == {300}
    assert all(what.endswith(" codes") and int(what.split()[0]) <= family.size for *_, what in steps)
