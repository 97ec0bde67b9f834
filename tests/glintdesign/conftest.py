"""Layouts shared by the designer's tests."""

import pytest

from glintmarkers.bundled import open_layouts


@pytest.fixture(scope="module")
def marker():
    """The paper's 3×3 marker with code 10 (six patches)."""
    return open_layouts("paper-3x3").get(10)


@pytest.fixture(scope="module")
def board():
    """The paper's 4×4 evaluation board (every cell filled)."""
    return open_layouts("paper-board-4x4").layouts[0]
