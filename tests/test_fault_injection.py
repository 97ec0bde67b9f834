"""Fault injection (issue 14): ``run``, ``export``, ``housing``, ``simulate`` and ``library add``
are killed at random points, 50 times each, half by SIGKILL and half by SIGTERM.

After every kill the outputs are the previous state or complete and valid, never torn: a
video or a set of files is absent or exactly what an uninterrupted run writes, a library is
the old one or the new one, a live JSON Lines / CSV log holds whole records of consecutive
frames. After SIGTERM no temporary or staging file remains (SIGKILL cannot clean up; the next
write into the folder removes what it left).

Each killed command is small and is forked from a server that has imported the toolkit once
(``tests/forkserver.py``), so 250 kills take seconds, not minutes. A child that crashes prints
every thread's stack (``faulthandler``) into the stderr a failure shows. ``GLINT_FAULT_KILLS=N``
kills each command N times instead (a stress run: ``GLINT_FAULT_KILLS=1000 python -m pytest -q
tests/test_fault_injection.py -k simulate``).
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import random
import shutil
import signal
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest
from forkserver import ForkServer

KILLS = int(os.environ.get("GLINT_FAULT_KILLS", "50"))
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def servers(fork_server, heavy_fork_server):
    """The light server for most commands, the heavy one (build123d loaded) for housings."""
    return {"light": fork_server.ready(), "heavy": heavy_fork_server.ready()}


@pytest.fixture(scope="module")
def server(servers):
    return servers["light"]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, server):
    """The inputs every trial reads: two small markers, a library, a few small eye images."""
    folder = tmp_path_factory.mktemp("inputs")
    for argv in (
        ["new", "--grid", "2", "--span", "5cm", "--name", "tiny", "-o", "tiny.json"],
        ["new", "--grid", "3", "--span", "15cm", "--code", "10", "--name", "lamp", "-o", "lamp.json"],
        ["new", "--grid", "3", "--span", "15cm", "--code", "17", "--name", "kettle", "-o", "kettle.json"],
        ["library", "add", "lamp.json", "--library", "home.json"],
    ):
        assert run_to_end(server, "design", argv, folder) == 0
    frames = folder / "frames"
    frames.mkdir()
    rng = np.random.default_rng(0)
    for i in range(3):
        image = np.full((120, 160), 120, np.uint8)
        cv2.circle(image, (80, 60), 30, 20, -1)  # a pupil-dark disc
        for x, y in rng.integers(60, 100, (5, 2)):
            cv2.circle(image, (int(x), int(y - 20)), 2, 255, -1)
        cv2.imwrite(str(frames / f"{i:02d}.png"), image)
    return folder


def run_to_end(server: ForkServer, cli: str, argv: list[str], cwd: Path) -> int:
    return server.run(cli, argv, cwd, cwd.parent / f"{cwd.name}.stderr")


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every visible file under ``folder`` (relative path → bytes), but a library's lock file,
    which stays by design (``glintmarkers.fileio.file_lock``)."""
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not _hidden(p, folder) and p.suffix != ".lock"
    }


def leftovers(folder: Path) -> list[str]:
    """Temporary and staging files and folders (hidden names) under ``folder``."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob(".*"))


def _hidden(path: Path, root: Path) -> bool:
    return any(part.startswith(".") for part in path.relative_to(root).parts)


# ---- what each command is, and what may be found after it was killed -------------------------
def prepare_fresh(trial: Path, inputs: Path) -> None:
    trial.mkdir()


def prepare_library(trial: Path, inputs: Path) -> None:
    trial.mkdir()
    shutil.copy(inputs / "home.json", trial / "home.json")


COMMANDS = {
    "run": (
        "markers",
        lambda i: [
            "run",
            str(i / "frames"),
            "--library",
            "paper-3x3",
            "--jsonl",
            "o.jsonl",
            "--csv",
            "o.csv",
            "--overlay",
            "o.avi",
        ],
        prepare_fresh,
    ),
    "export": ("design", lambda i: ["export", str(i / "lamp.json"), "-o", "out", "--format", "pdf"], prepare_fresh),
    "housing": ("design", lambda i: ["housing", str(i / "tiny.json"), "-o", "out", "--no-label"], prepare_fresh),
    "simulate": (
        "markers",
        lambda i: ["simulate", "--scenario", "study1", "--seconds", "0.1", "--resolution", "160x90", "--frames", "-o", "sim"],
        prepare_fresh,
    ),
    "library add": ("design", lambda i: ["library", "add", str(i / "kettle.json"), "--library", "home.json"], prepare_library),
}


def check_run(trial: Path, complete: dict[str, bytes], previous: dict[str, bytes]) -> None:
    """Live logs: whole records of consecutive frames; the overlay absent or a finished video."""
    lines = (trial / "o.jsonl").read_text().splitlines() if (trial / "o.jsonl").exists() else []
    frames = [json.loads(line)["frame"] for line in lines]  # every line is a whole JSON record
    assert frames == list(range(len(frames)))
    if (trial / "o.csv").exists():
        rows = list(csv.reader((trial / "o.csv").read_text().splitlines()))
        assert rows[0][:2] == ["t", "frame"] and len(rows) == len(frames) + 1
        assert all(len(row) == len(rows[0]) for row in rows) and [int(row[1]) for row in rows[1:]] == frames
    if (trial / "o.avi").exists():
        assert cv2.VideoCapture(str(trial / "o.avi")).get(cv2.CAP_PROP_FRAME_COUNT) >= len(frames) >= 1


def check_set(trial: Path, complete: dict[str, bytes], previous: dict[str, bytes]) -> None:
    """A set of files: exactly the previous state, or exactly what an uninterrupted run writes."""
    assert snapshot(trial) in (previous, complete)


CHECKS = {"run": check_run, "export": check_set, "housing": check_set, "simulate": check_set, "library add": check_set}


@pytest.mark.parametrize("name", list(COMMANDS))
def test_killed_at_random_points_leaves_the_previous_or_the_complete_state(name, servers, inputs, tmp_path):
    cli, argv_of, prepare = COMMANDS[name]
    server = servers["heavy" if name == "housing" else "light"]
    argv = argv_of(inputs)
    reference = tmp_path / "reference"
    prepare(reference, inputs)
    previous = snapshot(reference)
    start = time.monotonic()
    assert run_to_end(server, cli, argv, reference) == 0, (reference.parent / "reference.stderr").read_text()
    duration = time.monotonic() - start
    complete = snapshot(reference)
    assert complete != previous and leftovers(reference) == []

    def trial(number: int) -> int:
        folder = tmp_path / f"trial-{number:02d}"
        stderr = tmp_path / f"trial-{number:02d}.stderr"
        prepare(folder, inputs)
        signum = signal.SIGKILL if number % 2 else signal.SIGTERM
        pid = server.start(cli, argv, folder, stderr)
        time.sleep(random.Random(1400 + number).uniform(0.0, duration))
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signum)
        code = server.wait(pid)
        try:
            CHECKS[name](folder, complete, previous)
            if signum == signal.SIGTERM:
                assert code in (0, 143, -signal.SIGTERM), code
                assert leftovers(folder) == [], code
        except AssertionError as failure:
            raise AssertionError(
                f"trial {number} ({signal.Signals(signum).name}, exit {code}): {failure}\n{stderr.read_text()}"
            ) from None
        shutil.rmtree(folder)
        return code

    with ThreadPoolExecutor(max_workers=2) as pool:  # two commands at a time, each killed on its own clock
        outcomes = list(pool.map(trial, range(KILLS)))
    stopped = sum(code in (143, -signal.SIGTERM, -signal.SIGKILL) for code in outcomes)
    assert stopped >= KILLS // 4, f"too few kills landed before the end: {outcomes}"
