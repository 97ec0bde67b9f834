"""``benchmarks/bench_pupil.py reference``: our pupil against a reference CSV such as PuRe's results."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / ".." / "shared" / "fixtures" / "nir-eyes" / "pure-open-eye.png"
#: PuRe's published result on the fixture (fixtures/nir-eyes/README.md), in the CSV's columns.
PURE_ROW = "pure-open-eye.png,347.73,259.92,78.58,92.72,137.46,0.949"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_pupil", ROOT / "benchmarks" / "bench_pupil.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("size", [(640, 480), (400, 400), (320, 240)])
def test_pure_offset_is_what_shrinking_and_scaling_back_by_one_over_f_loses(bench, size):
    """The oracle: a dark disc's centroid found on the frame shrunk as PuRe shrinks it (INTER_AREA by
    ``f``), multiplied by ``1/f`` as PuRe does, lands ``pure_offset`` px up and left on each axis."""
    width, height = size
    centre = (0.41 * width + 0.3, 0.53 * height - 0.2)
    frame = np.full((height, width), 200, np.uint8)
    cv2.circle(frame, (round(centre[0] * 256), round(centre[1] * 256)), round(0.12 * height * 256), 20, -1, cv2.LINE_AA, 8)
    f = math.sqrt(bench.PURE_TARGET_AREA / (width * height))
    small = cv2.resize(frame, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
    moments = cv2.moments(255 - small.astype(np.float32) - 55)  # background 0, disc 180
    found = (moments["m10"] / moments["m00"] / f, moments["m01"] / moments["m00"] / f)
    offset = bench.pure_offset(width, height)
    assert offset > 0.2
    assert found[0] == pytest.approx(centre[0] - offset, abs=0.05)
    assert found[1] == pytest.approx(centre[1] - offset, abs=0.05)
    assert bench.pure_offset(192, 192) == 0.0


def test_reference_on_the_real_fixture_reproduces_both_distances(bench, tmp_path, capsys):
    """PuRe's published centre as the reference: the bench prints our raw distance to it and the one
    with PuRe's pixel convention undone (0.94 px per axis at 640×480), the same as computed here."""
    if not FIXTURE.exists():
        pytest.skip(f"fixture {FIXTURE} not available")
    (tmp_path / "pure-open-eye.png").symlink_to(FIXTURE.resolve())
    (tmp_path / "reference.csv").write_text(f"name,cx,cy,width,height,angle,confidence\n{PURE_ROW}\n")
    assert bench.main(["reference", "--images", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    ours = bench.PupilDetector().detect(cv2.imread(str(FIXTURE))).centre
    raw = math.dist(ours, (347.73, 259.92))
    corrected = math.dist(ours, (347.73 + 0.9434, 259.92 + 0.9434))
    assert 0.8 < raw < 1.1 and corrected < 0.6  # the fixture's known figures: 0.95 and 0.43 px
    assert f"raw {raw:.3f} px, corrected {corrected:.3f} px" in out
    assert "[this tree] all, 1 compared" in out


def test_a_cross_reference_with_offset_zero_is_compared_as_it_stands(bench, tmp_path, capsys):
    """A second CSV whose ``offset`` is 0 (a full-frame detector, or the truth) is not shifted; ``--agree``
    leaves out the rows where the two references disagree."""
    if not FIXTURE.exists():
        pytest.skip(f"fixture {FIXTURE} not available")
    (tmp_path / "pure-open-eye.png").symlink_to(FIXTURE.resolve())
    (tmp_path / "reference.csv").write_text(f"name,cx,cy,width,height,angle,confidence\n{PURE_ROW}\n")
    cross = tmp_path / "cross.csv"
    cross.write_text("name,cx,cy,width,height,angle,offset\npure-open-eye.png,348.0,260.5,79.1,92.2,137.46,0\n")
    args = ["reference", "--images", str(tmp_path), "--cross", str(cross), "--quiet"]
    assert bench.main(args) == 0
    between = math.dist((347.73 + 0.9434, 259.92 + 0.9434), (348.0, 260.5))
    assert f"median {between:.3f}, 90th percentile {between:.3f} px both corrected" in capsys.readouterr().out
    assert bench.main([*args, "--agree", f"{between / 2}"]) == 0
    out = capsys.readouterr().out
    assert "1 where the references are over" in out and "all: nothing compared" in out


@pytest.mark.parametrize(
    ("csv_text", "message"),
    [
        ("name,cx,cy,width\nx.png,1,2,3\n", "header lacks height, angle"),
        ("name,cx,cy,width,height,angle\nx.png,1,two,3,4,5\n", "line 2: cx, cy, width, height, angle"),
        ("name,cx,cy,width,height,angle\nx.png,1,2,3,4,5\n", "1 rows name no image or frame"),
    ],
)
def test_a_bad_reference_csv_is_one_line_naming_the_file(bench, tmp_path, capsys, csv_text, message):
    (tmp_path / "reference.csv").write_text(csv_text)
    assert bench.main(["reference", "--images", str(tmp_path)]) == 2
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and str(tmp_path / "reference.csv") in out and message in out


def test_exported_frames_and_a_video_of_them_are_scored_against_their_truth(bench, tmp_path, capsys):
    """``export`` writes rendered open-eye frames and their true ellipses; ``reference`` scores them as
    images, and as frames ``clip.avi:INDEX`` of a video made from them (from scratch and streamed)."""
    assert bench.main(["export", "--out", str(tmp_path), "--participants", "1", "--frames", "2"]) == 0
    truth = (tmp_path / "truth.csv").read_text().splitlines()
    assert truth[0] == "name,cx,cy,width,height,angle,offset" and len(truth) == 3
    names = [line.split(",")[0] for line in truth[1:]]
    writer = cv2.VideoWriter(str(tmp_path / "clip.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 15, (640, 480))
    for name in names:
        writer.write(cv2.imread(str(tmp_path / name)))
    writer.release()
    video_csv = tmp_path / "video.csv"
    video_csv.write_text("\n".join([truth[0]] + [f"clip.avi:{i}," + line.split(",", 1)[1] for i, line in enumerate(truth[1:])]))
    capsys.readouterr()
    assert bench.main(["reference", "--images", str(tmp_path), "--reference", str(tmp_path / "truth.csv")]) == 0
    assert "[this tree] images, 2 compared" in capsys.readouterr().out
    for stream in ([], ["--stream"]):
        assert bench.main(["reference", "--images", str(tmp_path), "--reference", str(video_csv), *stream]) == 0
        out = capsys.readouterr().out
        assert "[this tree] clip.avi, 2 compared" in out and "[this tree] images" not in out
        median = float(out.split("[this tree] all, 2 compared: ours–reference centre raw median ")[1].split(",")[0])
        assert median < 0.3  # the renderer's truth, through MJPEG
