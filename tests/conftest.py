"""Shared test helpers: paths to the real fixtures beside the repository."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_FIXTURES = REPO.parent / "shared" / "fixtures"


@pytest.fixture
def nir_eye_fixtures() -> Path:
    """The folder of real NIR eye images in ../shared (skipped when absent, e.g. in a user's clone)."""
    folder = SHARED_FIXTURES / "nir-eyes"
    if not folder.is_dir():
        pytest.skip(f"real NIR eye fixtures not found at {folder}")
    return folder


@pytest.fixture(scope="session")
def fork_server():
    """A fork server with the runtime and the light designer commands imported (``tests/forkserver.py``)."""
    from forkserver import ForkServer

    server = ForkServer()
    yield server
    server.close()


@pytest.fixture(scope="session")
def heavy_fork_server():
    """A fork server that has imported build123d too, for housings."""
    from forkserver import HEAVY, ForkServer

    server = ForkServer(HEAVY)
    yield server
    server.close()
