"""Fixtures shared by the runtime's end-to-end tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from glintmarkers.cli import main

#: Frames of the shared simulated clip (Study 2, 1920×1080, 15 fps).
CLIP_FRAMES = 8


@pytest.fixture(scope="session")
def sim_clip(tmp_path_factory) -> Path:
    """A rendered Study-2 clip written by ``glint-markers simulate``: ``eye.mp4``, ``rig.yaml``, ``truth.jsonl``."""
    out = tmp_path_factory.mktemp("sim-clip")
    args = ["simulate", "--scenario", "study2", "--seconds", str(CLIP_FRAMES / 15), "--resolution", "1920x1080"]
    assert main([*args, "-o", str(out), "--force"]) == 0
    return out
