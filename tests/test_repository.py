"""The repository's promises: the README's commands and CI run the same thing."""

import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    blocks = re.findall(r"```sh\n(.*?)```", (REPO / "README.md").read_text(), flags=re.S)
    return [block.strip() for block in blocks[:2]]


def test_ci_runs_the_readme_test_command():
    install_and_run, test = readme_commands()
    assert "pytest" in test and "glint-" in install_and_run
    ci_lines = [line.strip() for line in (REPO / ".ci" / "run").read_text().splitlines()]
    assert test in ci_lines
    assert "set -euo pipefail" in ci_lines


@pytest.mark.slow
def test_wheel_ships_the_bundled_templates(tmp_path):
    """The tests run against an editable install; this checks what a normal install gets."""
    result = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", str(REPO), "-w", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    (wheel,) = tmp_path.glob("glintmarkers-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    bundled = {
        "glintmarkers/templates/" + path.relative_to(REPO / "templates").as_posix()
        for path in (REPO / "templates").rglob("*")
        if path.is_file() and "__pycache__" not in path.parts
    }
    assert bundled and bundled <= names
    assert {"glintmarkers/cli.py", "glintdesign/cli.py"} <= names


def test_top_level_is_the_design_cards():
    """pyproject.toml, glintdesign, glintmarkers, templates, tests, README.md (plus docs, benchmarks, CI)."""
    assert {"pyproject.toml", "glintdesign", "glintmarkers", "templates", "tests", "README.md"} <= {
        p.name for p in REPO.iterdir()
    }
    assert not (REPO / "src").exists()


def test_every_package_in_the_tree_is_installed():
    """The explicit package list in pyproject.toml names every package folder, and nothing else."""
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {
        ".".join(init.parent.relative_to(REPO).parts)
        for top in ("glintmarkers", "glintdesign")
        for init in (REPO / top).rglob("__init__.py")
    }
    assert listed == found | {"glintmarkers.templates"}


def test_ruff_lint_and_format_are_clean():
    """The linter and the formatter configured in pyproject.toml find nothing to change."""
    ruff = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    if ruff is None:
        pytest.skip("ruff is not installed (the test extra installs it)")
    lint = subprocess.run([ruff, "check", "--no-cache", str(REPO)], capture_output=True, text=True)
    assert lint.returncode == 0, lint.stdout + lint.stderr
    form = subprocess.run([ruff, "format", "--check", "--no-cache", str(REPO)], capture_output=True, text=True)
    assert form.returncode == 0, form.stdout + form.stderr
