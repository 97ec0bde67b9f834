"""The README's Python examples run as written: every ``>>>`` line of README.md is a doctest."""

from __future__ import annotations

import doctest
import io
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def readme_examples() -> doctest.DocTest:
    """The interactive examples of the README's ```python blocks as one doctest, in order (a block
    without ``>>>`` is plain code and holds no example; each block's output ends at its fence)."""
    blocks = re.findall(r"```python\n(.*?)```", (REPO / "README.md").read_text(), flags=re.S)
    return doctest.DocTestParser().get_doctest("\n".join(blocks), {}, "README.md", str(REPO / "README.md"), 0)


def test_the_readme_has_python_examples_for_the_designer():
    sources = "".join(example.source for example in readme_examples().examples)
    for call in ("design_layout", "search_family", "run_checks", "write_templates", "write_sheets", "write_housings"):
        assert f"gd.{call}(" in sources


@pytest.mark.slow
def test_the_readme_python_examples_run(tmp_path, monkeypatch):
    """Run in an empty folder (the examples write files), with the same flags as the package doctests."""
    monkeypatch.chdir(tmp_path)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    report = io.StringIO()
    runner.run(readme_examples(), out=report.write)
    assert runner.failures == 0, report.getvalue()
    assert runner.tries >= 18
