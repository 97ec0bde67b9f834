"""Research inputs and outputs: Pupil Labs recordings and live frames, LSL, the JSON socket, read_results.

The input is one short rendered Study-2 clip (the session fixture ``sim_clip``); the Pupil
recording is that clip laid out as Pupil Capture writes it, with odd (Pupil-time) timestamps.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

import glintmarkers as gm
from glintmarkers.bundled import open_library
from glintmarkers.cli import main
from glintmarkers.errors import GlintError
from glintmarkers.pipeline.detector import Detector
from glintmarkers.pipeline.pupil_labs import PupilCaptureSource, PupilRecording, decode_frame
from glintmarkers.pipeline.runner import run_stream
from glintmarkers.pipeline.sinks import JsonlSink
from glintmarkers.pipeline.sources import CameraSettings, apply_camera_settings, open_source
from glintmarkers.pipeline.streams import SocketSink
from glintmarkers.results_file import COLUMNS, read_results

REPO = Path(__file__).resolve().parents[2]
FRAMES = 8  # the frames of conftest.sim_clip


@pytest.fixture(scope="module")
def pupil_folder(sim_clip, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("pupil") / "000"
    folder.mkdir()
    (folder / "eye0.mp4").write_bytes((sim_clip / "eye.mp4").read_bytes())
    stamps = 81234.5 + np.cumsum(np.r_[0.0, np.full(FRAMES - 1, 1 / 15)] + np.linspace(0, 0.003, FRAMES))
    np.save(folder / "eye0_timestamps.npy", stamps.round(6))
    (folder / "info.player.json").write_text("{}")
    return folder


def _results(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.mark.slow
def test_pupil_recording_runs_and_keeps_its_timestamps(pupil_folder, sim_clip, tmp_path):
    out = tmp_path / "r.jsonl"
    args = ["run", str(pupil_folder), "--library", "paper-3x3", "--camera", str(sim_clip / "rig.yaml"), "--jsonl", str(out)]
    assert main(args) == 0
    results = _results(out)
    stamps = np.load(pupil_folder / "eye0_timestamps.npy")
    assert [r["t"] for r in results] == [round(float(t), 6) for t in stamps]
    assert any(r["gazed_id"] is not None for r in results)


def test_pupil_recording_errors(tmp_path):
    (tmp_path / "eye1.mp4").write_bytes(b"")
    with pytest.raises(GlintError, match=r"eye1_timestamps\.npy: missing"):
        PupilRecording(tmp_path)
    with pytest.raises(GlintError, match=r"no eye0\.mp4 or eye0\.mjpeg"):
        open_source(str(tmp_path), eye=0)


@pytest.mark.slow
def test_csv_and_jsonl_read_back_as_the_same_table(sim_clip, tmp_path):
    jsonl, csv = tmp_path / "r.jsonl", tmp_path / "r.csv"
    args = ["run", str(sim_clip / "eye.mp4"), "--library", "paper-3x3", "--camera", str(sim_clip / "rig.yaml")]
    assert main([*args, "--jsonl", str(jsonl), "--csv", str(csv)]) == 0
    rows_j, rows_c = read_results(jsonl, as_frame=False), gm.read_results(csv, as_frame=False)
    assert rows_j == rows_c and len(rows_j) >= FRAMES
    assert set(rows_j[0]) == set(COLUMNS)
    pd = pytest.importorskip("pandas")
    frame = read_results(csv)
    assert isinstance(frame, pd.DataFrame) and list(frame.columns) == list(COLUMNS)
    assert frame["marker_id"].dtype == "Int64"
    gazed = frame[frame["gazed"].fillna(False)].groupby("frame")["marker_id"].first()
    by_frame = {r["frame"]: r["gazed_id"] for r in _results(jsonl)}
    assert all(by_frame[f] == i for f, i in gazed.items())


def test_read_results_names_the_bad_line(tmp_path):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"t": 1}\n')
    with pytest.raises(GlintError, match=r"bad\.jsonl: field 'line 1'"):
        read_results(bad)


def _fake_pupil_capture(frames: list[np.ndarray], stamps: list[float]):
    """A stand-in for Pupil Capture on loopback: Pupil Remote (REQ/REP) and the frame publisher."""
    msgpack = pytest.importorskip("msgpack")
    zmq = pytest.importorskip("zmq")
    context = zmq.Context.instance()
    remote, pub = context.socket(zmq.REP), context.socket(zmq.PUB)
    remote_port = remote.bind_to_random_port("tcp://127.0.0.1")
    pub_port = pub.bind_to_random_port("tcp://127.0.0.1")
    started = threading.Event()

    def serve():
        while True:
            parts = remote.recv_multipart()
            if parts[0] == b"SUB_PORT":
                remote.send_string(str(pub_port))
            else:
                assert msgpack.unpackb(parts[1])["name"] == "Frame_Publisher"
                remote.send_string("Notification received")
                break
        time.sleep(0.3)  # let the subscriber's subscription arrive
        for frame, t in zip(frames, stamps):
            meta = {"topic": "frame.eye.0", "width": frame.shape[1], "height": frame.shape[0], "format": "gray", "timestamp": t}
            pub.send_multipart([b"frame.eye.0", msgpack.packb(meta), frame.tobytes()])
            time.sleep(0.02)
        started.set()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    return remote_port, thread, (remote, pub)


def test_pupil_capture_frames_arrive_with_their_timestamps():
    frames = [np.full((48, 64), 10 * i, np.uint8) for i in range(5)]
    stamps = [500.0 + i / 120 for i in range(5)]
    port, thread, sockets = _fake_pupil_capture(frames, stamps)
    with open_source(f"pupil-capture:127.0.0.1:{port}") as source:
        assert isinstance(source, PupilCaptureSource)
        got = []
        for item in source:
            got.append(item)
            if len(got) == len(frames):
                break
    thread.join(5)
    for sock in sockets:
        sock.close()
    assert [g.t for g in got] == stamps
    assert all(np.array_equal(g.image, f) for g, f in zip(got, frames))


def test_pupil_capture_not_running_is_one_line():
    pytest.importorskip("zmq")
    with pytest.raises(GlintError, match="Pupil Remote does not answer"):
        PupilCaptureSource("127.0.0.1", 9, timeout_s=0.3)


def test_frame_publisher_formats():
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4)
    assert np.array_equal(decode_frame({"width": 4, "height": 3, "format": "gray"}, grey.tobytes()), grey)
    _, jpeg = cv2.imencode(".jpg", np.full((8, 8), 77, np.uint8))
    assert decode_frame({"width": 8, "height": 8, "format": "jpeg"}, jpeg.tobytes()).shape == (8, 8)
    assert decode_frame({"width": 5, "height": 3, "format": "gray"}, grey.tobytes()) is None


class _FakeCapture:
    """A camera that takes some settings and rounds others (as UVC cameras do)."""

    def __init__(self):
        self.props = {}

    def set(self, prop, value):
        self.props[prop] = 30.0 if prop == cv2.CAP_PROP_FPS else value
        return True

    def get(self, prop):
        return self.props.get(prop, 0.0)


def test_camera_settings_are_applied_and_refusals_reported():
    capture = _FakeCapture()
    warnings = apply_camera_settings(capture, CameraSettings(1280, 720, 60.0, exposure=50.0), "camera:0")
    assert capture.props[cv2.CAP_PROP_FRAME_WIDTH] == 1280 and capture.props[cv2.CAP_PROP_EXPOSURE] == 50.0
    assert capture.props[cv2.CAP_PROP_AUTO_EXPOSURE] == 1
    assert warnings == ["warning: camera:0: asked for fps 60, the camera gives 30"]


def test_missing_camera_and_misplaced_options_are_one_line(capsys):
    assert main(["run", "camera:97", "--library", "paper-3x3"]) == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == "glint-markers: error: camera:97: cannot open this camera"
    assert main(["run", "x.mp4", "--library", "paper-3x3", "--exposure", "10"]) == 2
    assert "apply to a live camera" in capsys.readouterr().err


def test_run_accepts_single_layout_files_and_several(tmp_path, capsys):
    from glintmarkers.commands.run import open_libraries
    from glintmarkers.formats import layout_document
    from glintmarkers.library import save_library

    library = open_library("paper-3x3")
    a, b = library.get(3), library.get(5)
    for name, layout in (("a.json", a.with_id(None)), ("b.json", b.with_id(None))):
        (tmp_path / name).write_text(json.dumps(layout_document(layout)))
    merged = open_libraries([str(tmp_path / "a.json"), str(tmp_path / "b.json")])
    assert merged.ids == (0, 1) and [m.code for m in merged] == [a.code, b.code]
    save_library(library, tmp_path / "lib.json")
    with pytest.raises(GlintError, match="already taken"):
        open_libraries([str(tmp_path / "lib.json"), "paper-3x3"])


def _short_stream(clip: Path, sinks) -> None:
    detector = Detector(open_library("paper-3x3"))
    with open_source(str(clip / "eye.mp4")) as source:
        run_stream(source, detector, sinks)


@pytest.mark.slow
def test_socket_client_example_prints_what_the_jsonl_holds(sim_clip, tmp_path):
    example = REPO / "examples" / "socket_client.py"
    assert len(example.read_text().splitlines()) <= 20
    sink = SocketSink(0)
    client = subprocess.Popen([sys.executable, str(example), str(sink.port)], stdout=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 10
    while sink.clients == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    jsonl = tmp_path / "r.jsonl"
    _short_stream(sim_clip, [JsonlSink(jsonl), sink])
    out, _ = client.communicate(timeout=20)
    records = _results(jsonl)
    lines = out.strip().splitlines()
    assert len(lines) == len(records) == FRAMES
    for line, record in zip(lines, records):
        assert line.startswith(f"t={record['t']:.3f} gazed={record['gazed_id_voted']} ")
        assert all(f"{m['id']}" in line for m in record["markers"])


def test_socket_port_in_use_is_one_line():
    first = SocketSink(0)
    try:
        with pytest.raises(GlintError, match=rf"127.0.0.1:{first.port}: cannot listen"):
            SocketSink(first.port)
    finally:
        first.close()


@pytest.mark.slow
def test_lsl_inlet_receives_the_jsonl_records(sim_clip, tmp_path):
    pylsl = pytest.importorskip("pylsl")
    from glintmarkers.pipeline.streams import LslSink

    name = f"GlintMarkersTest{time.monotonic_ns()}"
    sink = LslSink(name, fps=15.0)
    (info,) = pylsl.resolve_byprop("name", name, timeout=5)
    inlet = pylsl.StreamInlet(info, max_buflen=60)
    inlet.open_stream(timeout=5)
    jsonl = tmp_path / "r.jsonl"
    _short_stream(sim_clip, [JsonlSink(jsonl), sink])
    samples, stamps = [], []
    deadline = time.monotonic() + 10
    while len(samples) < FRAMES and time.monotonic() < deadline:
        sample, stamp = inlet.pull_sample(timeout=1.0)
        if sample is not None:
            samples.append(sample[0])
            stamps.append(stamp)
    assert samples == jsonl.read_text().splitlines()
    ts = [json.loads(s)["t"] for s in samples]
    assert np.allclose(np.diff(stamps), np.diff(ts), atol=1e-6)  # the camera's own spacing, on the LSL clock
