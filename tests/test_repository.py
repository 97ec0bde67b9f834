"""The repository's promises: the README's commands and CI run the same thing."""

import re
import subprocess
import sys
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
        capture_output=True, text=True, timeout=600,
    )
    assert result.returncode == 0, result.stderr
    (wheel,) = tmp_path.glob("glintmarkers-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    bundled = {
        path.relative_to(REPO / "src").as_posix()
        for path in (REPO / "src" / "glintmarkers" / "templates").rglob("*")
        if path.is_file()
    }
    assert bundled and bundled <= names
    assert {"glintmarkers/cli.py", "glintdesign/cli.py"} <= names
