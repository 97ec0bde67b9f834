"""Regression tests on rendered frames: the failure mechanisms, crowded markers, resolutions, an unresolvable camera.

Each scenario comes from ``glintmarkers.sim.mechanisms`` (ground truth from the renderer); the
full figures (300+ frames, raw and mp4) are ``benchmarks/bench_identify.py``.
"""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from glintmarkers.cli import main
from glintmarkers.errors import GlintError
from glintmarkers.evaluation.scoring import is_open
from glintmarkers.optics import Camera
from glintmarkers.pipeline.detector import Detector, DetectorParams
from glintmarkers.sim.mechanisms import (
    clipping_anchor,
    fully_visible,
    lid_over_pupil,
    marker_grid,
    spot_over_pupil,
    spurious_near_corner,
    spurious_near_empty_cell,
)

pytestmark = pytest.mark.slow


def through_mp4(pairs, tmp_path, scenario):
    """The frames written with cv2.VideoWriter (mp4v) and read back."""
    camera = scenario.rig.camera
    path = str(tmp_path / f"{scenario.name}.mp4")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), 15.0, (camera.width, camera.height), isColor=False)
    for image, _ in pairs:
        writer.write(image)
    writer.release()
    capture = cv2.VideoCapture(path)
    out = []
    for _, truth in pairs:
        ok, image = capture.read()
        assert ok
        out.append((cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), truth))
    capture.release()
    return out


def run(scenario, pairs):
    detector = Detector(scenario.library, scenario.rig.camera)
    return [(detector.process(image, truth.time_s), truth) for image, truth in pairs]


def near(result, pixel, radius):
    groups = [m.glints for m in result.markers] + [r.glints for r in result.rejected]
    return sum(math.dist(g, pixel) < radius for group in groups for g in group)


@pytest.mark.parametrize("build", [spurious_near_corner, spurious_near_empty_cell], ids=["corner", "empty-cell"])
def test_a_stray_spot_a_quarter_to_one_cell_from_the_marker_is_an_outlier(build, tmp_path):
    scenario = build(seconds=20.0)
    frames = [i for i in range(0, 300, 12)]  # every segment: the spot from ¼ to 1 cell, four quadrants
    pairs = [p for p in scenario.frames(frames) if is_open(p[1]) and spot_over_pupil(p[1])]
    target = scenario.target_ids[0]
    assert len(pairs) >= 20
    for label, batch in (("raw", pairs), ("mp4", through_mp4(pairs[::3], tmp_path, scenario))):
        for result, truth in run(scenario, batch):
            assert [m.id for m in result.markers] == [target], (label, truth.frame)
            marker = result.markers[0]
            spot = truth.spurious[0].pixel
            assert all(math.dist(g, spot) > 1.0 for g in marker.glints), (label, truth.frame)  # never read as a patch


def test_a_clipping_anchor_is_one_glint_and_the_board_is_read(tmp_path):
    scenario = clipping_anchor(seconds=20.0)
    pairs = [p for p in scenario.frames(range(0, 300, 25)) if is_open(p[1]) and fully_visible(p[1].markers[0], p[1])]
    assert len(pairs) >= 8
    target = scenario.target_ids[0]
    anchors = []
    for label, batch in (("raw", pairs), ("mp4", through_mp4(pairs[::3], tmp_path, scenario))):
        for result, truth in run(scenario, batch):
            anchor = next(g for g in truth.markers[0].glints if g.role == "anchor")
            anchors.append(anchor.peak_dn)
            assert near(result, anchor.pixel, 4.0) == 1, (label, truth.frame)
            assert [m.id for m in result.markers] == [target], (label, truth.frame)
    assert min(anchors) > 5 * 255 and np.median(anchors) > 20 * 255  # it clips hard: a plateau many pixels wide


def test_a_lid_across_the_pupil_gives_no_edge_glints_and_no_wrong_id():
    scenario = lid_over_pupil(seconds=20.0)
    detector = Detector(scenario.library, scenario.rig.camera)
    lid_frames = 0
    for image, truth in scenario.frames(range(150, 260, 8)):
        result = detector.process(image, truth.time_s)
        if result.blink or truth.pupil.visible_fraction >= 0.999:
            continue
        lid_frames += 1
        patches = np.array([g.pixel for m in truth.markers for g in m.glints])  # visible or half under the lid
        groups = [m.glints for m in result.markers] + [r.glints for r in result.rejected]
        found = [g for group in groups for g in group]
        assert all(np.linalg.norm(patches - g, axis=1).min() < 2.0 for g in found)  # no lid-edge maximum among them
        ids = {m.id for m in truth.markers}
        assert all(m.id in ids for m in result.markers)
        for marker in result.markers:  # each reported where that marker is
            pixels = np.array([g.pixel for g in truth.marker(marker.id).glints])
            assert math.dist(marker.centroid, pixels.mean(axis=0)) < 5.0
        lower = [
            m for m in truth.markers if fully_visible(m, truth) and min(g.pixel[1] for g in m.glints) > truth.pupil.ellipse.cy
        ]
        assert all(any(r.id == m.id for r in result.markers) for m in lower)  # markers clear of the lid are read
    assert lid_frames >= 4


def test_six_markers_two_cells_apart_are_each_identified():
    scenario = marker_grid(2, 3, 0.30, seconds=2.0)
    for result, truth in run(scenario, list(scenario.frames([0, 20]))):
        visible = {m.id for m in truth.markers if fully_visible(m, truth)}
        assert len(visible) >= 5
        assert visible <= {m.id for m in result.markers}
        assert {m.id for m in result.markers} <= {m.id for m in truth.markers}
        candidates = [m.centroid for m in result.markers] + [r.centroid for r in result.rejected]
        assert len(candidates) >= len(visible)  # one candidate per marker, with a centroid for the gaze rule


def test_thirty_markers_a_lattice_across_the_gap_between_two_is_no_rival():
    """Frame 14 of the thirty-marker crowd: marker 16's bottom row and two glints of the half-hidden
    marker 22 fit a 3×3 lattice across the gap, which reads as three IDs (its corners alike). It
    names no ID, so marker 16 is read, not dropped as ambiguous."""
    scenario = marker_grid(5, 6, 0.30, seconds=2.0)
    ((result, truth),) = run(scenario, list(scenario.frames([14])))
    visible = {m.id for m in truth.markers if fully_visible(m, truth)}
    assert 16 in visible and visible <= {m.id for m in result.markers}
    assert {m.id for m in result.markers} <= {m.id for m in truth.markers}


def test_the_same_scene_at_1080p_4k_and_8k_with_no_parameter_changed():
    scenario = marker_grid(2, 3, 0.40, seconds=2.0)
    read = {}
    for width, height in ((1920, 1080), (3840, 2160), (7680, 4320)):
        sized = scenario.at_resolution(width, height)
        ((result, truth),) = run(sized, list(sized.frames([10])))
        visible = {m.id for m in truth.markers if fully_visible(m, truth)}
        read[width] = ({m.id for m in result.markers} & visible, visible)
    assert read[3840][0] == read[3840][1] and len(read[3840][1]) >= 5
    for width in (1920, 7680):
        assert read[width][0] == read[width][1]


def test_an_unresolvable_camera_is_refused_by_check_and_run(tmp_path, capsys):
    from glintdesign.checks import CheckSettings, run_checks
    from glintmarkers.bundled import open_library
    from glintmarkers.optics import Rig

    small = Camera.paper_default().scaled(640, 480)
    report = run_checks(
        open_library("paper-3x3"), CheckSettings(rig=Rig.paper_prototype(small), near_m=2.0, far_m=2.0, ippe_trials=5)
    )
    assert report.result("resolvability").status.value == "fail"
    with pytest.raises(GlintError, match="unresolvable on a 640×480 camera"):
        Detector(open_library("paper-3x3"), small, params=DetectorParams(range_m=(2.0, 2.0)))
    frames = tmp_path / "frames"
    frames.mkdir()
    cv2.imwrite(str(frames / "0.png"), np.full((480, 640), 120, np.uint8))
    camera = tmp_path / "cam.yaml"
    small.to_yaml(camera)
    params = tmp_path / "p.json"
    params.write_text(json.dumps({"format": "glintmarkers.params", "version": 1, "range_m": [2.0, 2.0]}))
    out = tmp_path / "r.jsonl"
    code = main(
        ["run", str(frames), "--library", "paper-3x3", "--camera", str(camera), "--params", str(params), "--jsonl", str(out)]
    )
    assert code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unresolvable" in err[0] and "range_m" in err[0]
    assert not out.exists()
