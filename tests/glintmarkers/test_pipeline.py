"""The detector and `glint-markers run` on drawn eye frames with known pupils and marker glints."""

from __future__ import annotations

import csv
import json
import math

import cv2
import numpy as np
import pytest

from glintmarkers.bundled import open_library
from glintmarkers.cli import main
from glintmarkers.errors import FormatError
from glintmarkers.optics import Camera
from glintmarkers.pipeline.calibration import UserCalibration, load_calibration
from glintmarkers.pipeline.detector import Detector, DetectorParams
from glintmarkers.pipeline.gaze import gaze_offset
from glintmarkers.pipeline.pose import PoseParams

PAPER = open_library("paper-3x3")
#: The drawn frames are flat patterns, not a view through a cornea: pose them the paper's way.
PLANAR = DetectorParams(pose=PoseParams(method="planar", through_cornea=False))
A, B = PAPER.lookup(0b10110)[0], PAPER.lookup(0b01101)[0]
#: The camera the drawn frames correspond to: their 15 cm markers span ≈ 20 px, as a 640×480
#: camera with f = 2300 px sees them at about 2 m (the detector expects glint spacings from it).
DRAWN = Camera.paper_default(640, 480, 2300.0)


def drawn_camera(folder) -> str:
    """``DRAWN`` as a calibration file for ``run --camera``."""
    path = folder / "drawn-camera.yaml"
    DRAWN.to_yaml(path)
    return str(path)


def marker_spots(layout, centre, px_per_mm, angle_deg):
    """Mirrored glint positions and amplitudes (∝ patch area) of a layout seen in the cornea."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    out = []
    for p in layout.patches():
        u, v = -p.x, -p.y
        out.append(((centre[0] + px_per_mm * (c * u - s * v), centre[1] + px_per_mm * (s * u + c * v)), 0.45 * p.diameter**2))
    return out


def eye_frame(pupil_centre, spots, *, closed=False, seed=0, size=(480, 640)):
    """Skin, iris, an anti-aliased pupil of 120 px and Gaussian glints; a lid line when closed."""
    rng = np.random.default_rng(seed)
    h, w = size
    frame = np.full(size, 135.0)
    if not closed:
        cv2.circle(frame, (int(pupil_centre[0]), int(pupil_centre[1])), 150, 90.0, -1, cv2.LINE_AA)
        big = np.zeros((h * 4, w * 4), np.uint8)
        cv2.ellipse(big, ((pupil_centre[0] * 4 + 1.5, pupil_centre[1] * 4 + 1.5), (480.0, 440.0), 10.0), 255, -1)
        coverage = cv2.resize(big.astype(np.float32) / 255.0, (w, h), interpolation=cv2.INTER_AREA)
        frame = frame * (1 - coverage) + 22.0 * coverage
        yy, xx = np.mgrid[0:h, 0:w].astype(float)
        for (x, y), amplitude in spots:
            x0, y0 = int(x) - 6, int(y) - 6
            sub = (slice(y0, y0 + 13), slice(x0, x0 + 13))
            frame[sub] += amplitude * np.exp(-((xx[sub] - x) ** 2 + (yy[sub] - y) ** 2) / (2 * 1.1**2))
    else:
        cv2.line(frame, (60, 250), (580, 262), 60.0, 3)
    frame += rng.normal(0.0, 1.5, size)
    return np.clip(np.round(frame), 0, 255).astype(np.uint8)


def clip(n=8, blink_at=(5,)):
    """Frames of a gaze moving from marker A to marker B, with a blink; returns frames and gazed truth."""
    frames, gazed = [], []
    for i in range(n):
        pupil = (300.0 + 4 * i, 240.0 - i)
        centre_a, centre_b = (pupil[0] - 22.0, pupil[1] + 4.0), (pupil[0] + 26.0, pupil[1] - 6.0)
        gaze_on_a = i < n // 2
        offset = -8.0 if gaze_on_a else 8.0  # the pupil centre lies nearer the gazed marker
        spots = marker_spots(A, (centre_a[0] - offset, centre_a[1]), 0.13, 8.0) + marker_spots(
            B, (centre_b[0] - offset, centre_b[1]), 0.13, -4.0
        )
        closed = i in blink_at
        frames.append(eye_frame(pupil, spots, closed=closed, seed=i))
        gazed.append(None if closed else (A.id if gaze_on_a else B.id))
    return frames, gazed


def test_detector_identifies_both_markers_and_the_gazed_one():
    frames, gazed = clip()
    detector = Detector(PAPER, DRAWN, params=PLANAR)
    results = [detector.process(f, i / 15.0) for i, f in enumerate(frames)]
    for result, truth in zip(results, gazed):
        if truth is None:
            assert result.blink and result.markers == () and result.gazed_id is None
            continue
        assert not result.blink
        assert sorted(m.id for m in result.markers) == sorted([A.id, B.id])
        assert result.gazed_id == truth
        assert all(m.pose is not None and m.error_px < 0.5 for m in result.markers)
        assert all(m.yaw_pitch_roll_deg is None and m.distance_m is None for m in result.markers)  # uncalibrated
    json.dumps([r.to_dict() for r in results])  # JSON-serialisable as it is
    # the 5-frame vote lags the switch from A to B and ignores the blink; frame 6 is a 2–2 tie
    voted = [r.gazed_id_voted for r in results]
    assert voted[:6] == [A.id] * 6 and voted[7] == B.id

    def mean_error(frames, marker_id):
        return np.mean([next(m.error_px for m in results[i].markers if m.id == marker_id) for i in frames])

    assert voted[6] == (A.id if mean_error([2, 3], A.id) < mean_error([4, 6], B.id) else B.id)


def test_calibration_offsets_the_gaze_and_reports_orientation_and_distance(tmp_path):
    frames, _ = clip(n=2, blink_at=())
    path = tmp_path / "user.json"
    path.write_text(
        json.dumps(
            {
                "format": "glintmarkers.calibration",
                "version": 1,
                "gaze_offset_px": [40.0, 0.0],
                "distance_scale": 10.0,
                "distance_curve": [[0.0, 0.0], [10.0, 20.0]],
            }
        )
    )
    calibration = load_calibration(path)
    result = Detector(PAPER, DRAWN, calibration=calibration, params=PLANAR).process(frames[0], 0.0)
    # the offset moves the gaze point 40 px right, from marker A onto marker B
    assert result.gazed_id == B.id
    marker = result.markers[0]
    assert marker.distance_m == pytest.approx(2.0 * marker.pose.norm_t / 10.0)
    assert marker.yaw_pitch_roll_deg is None  # no rotation correction in the file: no orientation


def test_gaze_offset_is_the_median_marker_to_pupil_offset():
    frames, _gazed = clip(n=4, blink_at=())
    detector = Detector(PAPER, DRAWN, params=PLANAR)
    results = [detector.process(f, i / 15.0) for i, f in enumerate(frames)]
    expected = np.median(
        [np.subtract(next(m.centroid for m in r.markers if m.id == A.id), r.pupil.centre) for r in results], axis=0
    )
    assert gaze_offset(results, [A.id] * 4) == pytest.approx(tuple(expected))
    assert gaze_offset(results, [99] * 4) is None  # that marker is never seen


def test_bad_calibration_file_is_a_one_line_format_error(tmp_path):
    path = tmp_path / "user.json"
    path.write_text(json.dumps({"format": "glintmarkers.calibration", "version": 1, "pitch_scale": "x"}))
    with pytest.raises(FormatError, match="pitch_scale"):
        load_calibration(path)
    assert UserCalibration().gaze_offset() == (0.0, 0.0)


def test_run_on_an_image_folder_writes_jsonl_csv_and_overlay(tmp_path, capsys):
    frames, gazed = clip()
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, frame in enumerate(frames):
        cv2.imwrite(str(folder / f"f{i:03d}.png"), frame)
    (folder / "f100.png").write_bytes(b"not a png")  # a corrupt frame: skipped with a warning
    out = tmp_path / "out.jsonl"
    table = tmp_path / "out.csv"
    overlay = tmp_path / "out.avi"
    camera = drawn_camera(tmp_path)
    code = main(
        ["run", str(folder), "--library", "paper-3x3", "--camera", camera, "--jsonl", str(out), "--csv", str(table)]
        + ["--overlay", str(overlay)]
    )
    assert code == 0
    err = capsys.readouterr().err
    assert "f100.png: cannot decode" in err and "8 frames" in err and "1 skipped" in err
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert [line["gazed_id"] for line in lines] == gazed
    rows = list(csv.DictReader(table.open()))
    assert {r["marker_id"] for r in rows if r["frame"] == "0"} == {str(A.id), str(B.id)}
    capture = cv2.VideoCapture(str(overlay))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 8
    capture.release()
    # existing outputs are refused without --force
    assert main(["run", str(folder), "--library", "paper-3x3", "--jsonl", str(out)]) == 1
    assert "already exists" in capsys.readouterr().err
    assert (
        main(["run", str(folder), "--library", "paper-3x3", "--camera", camera, "--jsonl", str(out), "--force", "--vote", "1"])
        == 0
    )


def test_run_on_a_video_prints_json_lines_on_stdout(tmp_path, capsys):
    frames, gazed = clip(n=4, blink_at=())
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), 15.0, (640, 480), isColor=False)
    for frame in frames:
        writer.write(frame)
    writer.release()
    assert main(["run", str(video), "--library", "paper-3x3", "--camera", drawn_camera(tmp_path)]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [line["gazed_id"] for line in lines] == gazed
    assert lines[1]["t"] == pytest.approx(1 / 15.0, abs=1e-3)


def test_unreadable_input_is_a_one_line_error(tmp_path, capsys):
    assert main(["run", str(tmp_path / "missing.mp4"), "--library", "paper-3x3"]) == 1
    assert "no such file or folder" in capsys.readouterr().err
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00" * 100)
    assert main(["run", str(bad), "--library", "paper-3x3"]) == 1
    assert "cannot open" in capsys.readouterr().err


def write_grey_alpha_png(path, pixels):
    """A grey + alpha PNG (colour type 4, 16-bit), which OpenCV can read but not write."""
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    h, w, _ = pixels.shape
    rows = b"".join(b"\x00" + pixels[y].astype(">u2").tobytes() for y in range(h))
    header = struct.pack(">IIBBBBB", w, h, 16, 4, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))


def test_sixteen_bit_and_alpha_frames_are_read_as_their_8_bit_grey(tmp_path):
    from glintmarkers.pipeline.pupil import PupilDetector, to_grey
    from glintmarkers.pipeline.sources import ImageFolder
    from glintmarkers.sim import RenderSettings, render_frame, study2

    scene, person = study2(participant=0, sweeps=1, fixation_s=1.0)
    rig = person.rig().with_camera(person.rig().camera.scaled(960, 540))
    settings = RenderSettings(noise=False, motion_blur=False, bit_depth=16)
    image16, truth = render_frame(scene, rig, 0.5, np.random.default_rng(0), appearance=person.appearance, settings=settings)
    assert image16.dtype == np.uint16 and image16.max() > 255
    folder = tmp_path / "frames"
    folder.mkdir()
    cv2.imwrite(str(folder / "a-grey16.png"), image16)
    write_grey_alpha_png(folder / "b-grey-alpha.png", np.dstack([image16, np.full_like(image16, 65535)]))
    cv2.imwrite(str(folder / "c-bgra.png"), cv2.cvtColor(image16, cv2.COLOR_GRAY2BGRA))
    expected = (image16 >> 8).astype(np.uint8)
    frames = list(ImageFolder(folder))
    assert [f.image.dtype for f in frames] == [np.uint8] * 3
    for frame in frames:
        assert np.abs(frame.image.astype(int) - expected).max() <= 1  # BGRA→grey may round by one
        pupil = PupilDetector().detect(frame.image)
        assert not pupil.blink and math.dist(pupil.centre, truth.pupil.ellipse.centre) < 1.0
    # to_grey on the arrays themselves: 16-bit is scaled, not clipped to white
    np.testing.assert_array_equal(to_grey(image16), expected)
    np.testing.assert_array_equal(to_grey(np.dstack([image16, image16])), expected)


def test_run_refuses_an_overlay_it_cannot_write_before_processing(tmp_path, capsys):
    frames, _ = clip(n=2, blink_at=())
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, frame in enumerate(frames):
        cv2.imwrite(str(folder / f"f{i:03d}.png"), frame)
    out = tmp_path / "out"
    out.mkdir()
    code = main(["run", str(folder), "--library", "paper-3x3", "--jsonl", str(out / "r.jsonl"), "--overlay", str(out / "o.xyz")])
    assert code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "o.xyz" in err[0] and "suffix" in err[0]
    assert list(out.iterdir()) == []


def test_overlay_writer_failure_on_the_first_frame_leaves_nothing(tmp_path, monkeypatch):
    from glintmarkers.errors import GlintError
    from glintmarkers.pipeline import sinks as io

    sink = io.OverlaySink(tmp_path / "o.avi", 15.0)

    class Closed:
        def __init__(self, *args):
            pass

        def isOpened(self):
            return False

    monkeypatch.setattr(io.cv2, "VideoWriter", Closed)
    frames, _ = clip(n=1, blink_at=())
    result = Detector(PAPER, DRAWN, params=PLANAR).process(frames[0], 0.0)
    with pytest.raises(GlintError, match="cannot write"):
        sink.write(result, frames[0])
    sink.close()  # what run_stream's finally does: no FileNotFoundError, nothing left
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("fps", ["0", "-15"])
def test_run_refuses_a_frame_rate_that_is_not_positive(tmp_path, capsys, fps):
    frames, _ = clip(n=1, blink_at=())
    folder = tmp_path / "frames"
    folder.mkdir()
    cv2.imwrite(str(folder / "f000.png"), frames[0])
    out = tmp_path / "r.jsonl"
    assert main(["run", str(folder), "--library", "paper-3x3", "--fps", fps, "--jsonl", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--fps must be a positive number" in err[0]
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["frames"]


def test_a_discarded_duplicate_reading_does_not_become_the_previous_pose():
    # Marker A twice in one frame: the near-perfect copy is kept, the jittered one is dropped.
    # Only the kept one's pose may be remembered for the next frame's IPPE choice.
    pupil = (320.0, 240.0)
    rng = np.random.default_rng(5)
    good = marker_spots(A, (pupil[0] - 30.0, pupil[1]), 0.13, 8.0)
    bad = [
        ((x + rng.normal(0, 0.35), y + rng.normal(0, 0.35)), a)
        for (x, y), a in marker_spots(A, (pupil[0] + 30.0, pupil[1]), 0.13, -20.0)
    ]
    frame = eye_frame(pupil, good + bad, seed=1)
    detector = Detector(PAPER, DRAWN, params=PLANAR)
    result = detector.process(frame, 0.0)
    assert [m.id for m in result.markers] == [A.id]
    kept = result.markers[0]
    assert kept.centroid[0] < pupil[0]  # the clean, left copy won
    frame_index, tracker = detector._stage._trackers[A.id]
    assert frame_index == 0
    assert any(np.allclose(R, kept.pose.rotation) for R in tracker._rotations)
