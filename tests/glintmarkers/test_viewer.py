"""``glint-markers view`` end to end: a real server process, headless Chromium, the DOM against the JSONL.

The viewer plays the shared simulated clip in a loop (the detector is reset at each start, so
every pass gives the frames ``glint-markers run`` gives); the page's frame number, marker IDs
and gazed marker, read from the DOM while it plays, must be the JSONL's for that frame.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from browser import Browser, browser_available, free_port

from glintmarkers.cli import main
from glintmarkers.errors import GlintError
from glintmarkers.viewer.diagnostics import RESOLVED_SIGMAS, measure_glints

needs_browser = pytest.mark.skipif(not browser_available(), reason="Debian chromium and chromium-driver are not installed")

#: What the page shows of one frame, read from the DOM.
READ_DOM = """
const rows = [...document.querySelectorAll('#marker-table tbody tr[data-id]')];
return {frame: document.getElementById('frame-index').textContent,
        gazed: document.getElementById('gazed-id').textContent,
        voted: document.getElementById('gazed-voted').textContent,
        ids: rows.map(r => Number(r.dataset.id)),
        gazedRow: rows.filter(r => r.classList.contains('gazed')).map(r => Number(r.dataset.id)),
        shown: Number(document.getElementById('shown-count').textContent),
        dropped: Number(document.getElementById('dropped-count').textContent),
        browsers: document.getElementById('browsers').textContent,
        message: document.getElementById('message').textContent};
"""


def _start_view(clip: Path, port: int, *extra: str) -> subprocess.Popen:
    args = ["view", str(clip / "eye.mp4"), "--library", "paper-3x3", "--camera", str(clip / "rig.yaml"), "--port", str(port)]
    process = subprocess.Popen(
        [sys.executable, "-m", "glintmarkers.cli", *args, *extra], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/stats", timeout=2) as response:
                if json.loads(response.read())["processed"] > 0:
                    return process
        except OSError:
            if process.poll() is not None:
                raise AssertionError(process.stderr.read()) from None
        time.sleep(0.2)
    process.kill()
    raise AssertionError("the viewer did not start")


def _stop(process: subprocess.Popen) -> str:
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=20)
    assert process.returncode == 0, err
    return err


def _expected(record: dict) -> dict:
    gazed = record["gazed_id"]
    return {
        "frame": str(record["frame"]),
        "gazed": "–" if gazed is None else str(gazed),
        "voted": "–" if record["gazed_id_voted"] is None else str(record["gazed_id_voted"]),
        "ids": [m["id"] for m in record["markers"]],
        "gazedRow": [] if gazed is None else [gazed],
    }


def _read_sse_frames(port: int, count: int) -> list[dict]:
    """A second, plain client of the event stream (as another browser would be)."""
    frames = []
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/events", timeout=10) as stream:
        event = None
        for raw in stream:
            line = raw.decode().strip()
            if line.startswith("event: "):
                event = line.removeprefix("event: ")
            elif line.startswith("data: ") and event == "frame":
                frames.append(json.loads(line.removeprefix("data: ")))
                if len(frames) == count:
                    return frames
    return frames


@pytest.mark.slow
@needs_browser
def test_page_shows_the_ids_and_gazed_marker_of_the_jsonl(sim_clip, tmp_path):
    reference = tmp_path / "run.jsonl"
    run = ["run", str(sim_clip / "eye.mp4"), "--library", "paper-3x3", "--camera", str(sim_clip / "rig.yaml")]
    assert main([*run, "--jsonl", str(reference)]) == 0
    expected = {r["frame"]: _expected(r) for r in map(json.loads, reference.read_text().splitlines())}

    port = free_port()
    snapshots = tmp_path / "snaps"
    viewer = _start_view(sim_clip, port, "--loop", "--speed", "0.5", "--snapshots", str(snapshots))
    try:
        with Browser() as browser:
            browser.open(f"http://127.0.0.1:{port}/")
            browser.wait_for("return Number(document.getElementById('shown-count').textContent) > 0")
            seen = {}
            deadline = time.monotonic() + 8
            while time.monotonic() < deadline and len(seen) < 6:
                state = browser.script(READ_DOM)
                seen[state["frame"]] = state
                time.sleep(0.15)
            assert len(seen) >= 4
            for frame, state in seen.items():
                assert {k: state[k] for k in ("frame", "gazed", "voted", "ids", "gazedRow")} == expected[int(frame)], frame
            assert any(state["ids"] for state in seen.values())

            other = _read_sse_frames(port, 3)  # a second client at the same time
            assert len(other) == 3 and other[0]["stats"]["browsers"] == 2
            for event in other:
                assert _expected(event["result"]) == expected[event["result"]["frame"]]

            browser.script("document.getElementById('pause').click()")
            browser.wait_for("return document.getElementById('message').textContent === 'paused'")
            time.sleep(0.5)
            before = browser.script(READ_DOM)
            browser.script("document.getElementById('step').click()")
            after = browser.wait_for(
                f"const f = document.getElementById('frame-index').textContent; return f !== '{before['frame']}' && f"
            )
            assert int(after) == (int(before["frame"]) + 1) % len(expected)
            browser.script("document.getElementById('snapshot').click()")
            message = browser.wait_for(
                "const m = document.getElementById('message').textContent; return m.startsWith('saved') && m"
            )
            (png,) = snapshots.glob("*.png")
            assert png.name in message
            saved = json.loads(png.with_suffix(".json").read_text())
            assert saved["result"]["frame"] == int(after) and saved["size"] == [1920, 1080]
            shot = browser.screenshot(tmp_path / "viewer.png")
            assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    finally:
        err = _stop(viewer)
    assert "viewer stopped" in err


def test_port_in_use_and_public_host_warn_in_one_line(sim_clip, capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        args = ["view", str(sim_clip / "eye.mp4"), "--library", "paper-3x3", "--port", str(port)]
        assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        err[-1]
        == f"glint-markers: error: 127.0.0.1:{port}: cannot serve the viewer: port in use (another viewer? choose one with --port)"
    )
    assert main(["view", "camera:93", "--library", "paper-3x3", "--host", "127.0.0.2", "--port", str(port)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith("warning: --host 127.0.0.2: the viewer") and err[-1].endswith("camera:93: cannot open this camera")


def test_glint_measures_and_resolvability_criterion():
    import numpy as np

    y, x = np.mgrid[0:41, 0:41]
    sigma = 1.5
    spot = 20 + 200 * np.exp(-((x - 20.2) ** 2 + (y - 19.7) ** 2) / (2 * sigma**2))
    (measure,) = measure_glints(spot.astype(np.uint8), [(20.2, 19.7)], 6)
    assert measure.peak == pytest.approx(214, abs=2) and measure.background == pytest.approx(20, abs=1)
    assert measure.sigma_px == pytest.approx(sigma, rel=0.15)
    # the criterion itself: two spots RESOLVED_SIGMAS·σ apart dip to half their peak midway
    d = RESOLVED_SIGMAS * sigma
    profile = lambda u: np.exp(-(u**2) / (2 * sigma**2)) + np.exp(-((u - d) ** 2) / (2 * sigma**2))  # noqa: E731
    assert profile(d / 2) == pytest.approx(0.5 * profile(0.0), rel=0.02)


def test_viewer_server_refuses_a_bound_port_with_glint_error(sim_clip):
    from glintmarkers.bundled import open_library
    from glintmarkers.pipeline.detector import Detector
    from glintmarkers.pipeline.sources import open_source
    from glintmarkers.viewer.server import ViewerServer
    from glintmarkers.viewer.session import ViewerSession

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        session = ViewerSession(open_source(str(sim_clip / "eye.mp4")), Detector(open_library("paper-3x3")))
        with pytest.raises(GlintError, match="port in use"):
            ViewerServer(session, "127.0.0.1", taken.getsockname()[1], snapshots=Path("unused"))
        session.stop()
