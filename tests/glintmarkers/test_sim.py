"""Tests of the eye-image renderer against its own ground truth and the optics model."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from glintmarkers.bundled import open_library
from glintmarkers.errors import FormatError, GlintError
from glintmarkers.photometry import SHEETINGS, fresnel_reflectance, relative_glint_energy
from glintmarkers.sim import (
    FrameTruth,
    GazeTrack,
    MarkerTrack,
    RenderSettings,
    Scene,
    SpuriousSource,
    participant,
    read_truth,
    render_frame,
    render_session,
    scene_from_dict,
    study1,
    study2,
    study3,
)
from glintmarkers.sim.scenarios import random_spurious
from glintmarkers.sim.truth import truth_header, truth_line

FIXTURES = Path(__file__).resolve().parents[2] / ".." / "shared" / "fixtures" / "nir-eyes"
QUIET = RenderSettings(noise=False, motion_blur=False, spurious=False)


def static_scene(layout, position_m, angles_deg=(0.0, 0.0, 0.0), gaze=None, blinks=(), spurious=()):
    track = MarkerTrack.static(layout, position_m, angles_deg)
    direction = np.asarray(position_m, float) if gaze is None else np.asarray(gaze, float)
    return Scene(markers=(track,), gaze=GazeTrack.fixed(direction), duration_s=2.0, blinks_s=blinks, spurious=spurious)


def sparse_marker():
    """The 3×3 layout with no ID bits: four corner glints, far apart."""
    return open_library("paper-3x3").get(0)


def centroid(image: np.ndarray, pixel, half: int = 6) -> np.ndarray:
    """Background-subtracted, intensity-weighted centroid (background: annulus median)."""
    x, y = int(round(pixel[0])), int(round(pixel[1]))
    outer = image[y - half - 3 : y + half + 4, x - half - 3 : x + half + 4].astype(float)
    win = image[y - half : y + half + 1, x - half : x + half + 1].astype(float)
    ring = np.ones(outer.shape, bool)
    ring[3:-3, 3:-3] = False
    w = np.clip(win - np.median(outer[ring]), 0.0, None)
    ys, xs = np.mgrid[y - half : y + half + 1, x - half : x + half + 1]
    return np.array([(w * xs).sum() / w.sum(), (w * ys).sum() / w.sum()])


@pytest.mark.parametrize(
    "number, distance_m, angles",
    [
        (0, 2.0, (0, 0, 0)),
        (0, 3.0, (25, -15, 30)),
        (0, 4.0, (-30, 10, -20)),
        (3, 3.0, (10, 20, -40)),  # an aspheric cornea, kappa and fit drawn for participant 3
    ],
)
def test_isolated_unsaturated_glint_centroids_match_the_forward_projection(number, distance_m, angles):
    person = participant(number)
    rig = person.rig()
    scene = static_scene(sparse_marker(), (0.05, -0.03, distance_m), angles)
    # Scale the exposure so the brightest (anchor) glint peaks well below saturation.
    settings = RenderSettings(noise=False, motion_blur=False, spurious=False, glint_energy_ref=12.0 * distance_m**4)
    image, truth = render_frame(scene, rig, 0.0, np.random.default_rng(0), appearance=person.appearance, settings=settings)
    glints = [g for g in truth.markers[0].glints if g.visible]
    assert len(glints) == 4
    errors = []
    for g in glints:
        assert 20.0 < g.peak_dn < 230.0
        errors.append(np.linalg.norm(centroid(image, g.pixel) - np.array(g.pixel)))
    assert max(errors) < 0.15, errors


def test_motion_blur_streaks_glints_during_a_saccade():
    layout = sparse_marker()
    track = MarkerTrack.static(layout, (0.0, 0.0, 2.0))
    saccade = GazeTrack(np.array([0.0, 0.1]), np.array([[-0.15, 0.0, 1.0], [0.15, 0.0, 1.0]]))  # ≈ 170°/s
    scene = Scene(markers=(track,), gaze=saccade, duration_s=1.0)
    peaks = {}
    for blur in (False, True):
        _, truth = render_frame(
            scene,
            participant(0).rig(),
            0.05,
            np.random.default_rng(0),
            settings=RenderSettings(noise=False, spurious=False, motion_blur=blur),
        )
        peaks[blur] = np.array([g.peak_dn for g in truth.markers[0].glints])
    assert np.all(peaks[True] < 0.7 * peaks[False])
    still = static_scene(layout, (0.0, 0.0, 2.0))
    _, a = render_frame(still, participant(0).rig(), 0.0, np.random.default_rng(0), settings=QUIET)
    _, b = render_frame(
        still, participant(0).rig(), 0.0, np.random.default_rng(0), settings=RenderSettings(noise=False, spurious=False)
    )
    assert [g.peak_dn for g in a.markers[0].glints] == pytest.approx([g.peak_dn for g in b.markers[0].glints])


def test_markers_leaving_the_cornea_during_the_exposure_render_cleanly():
    layout = open_library("paper-board-4x4").layouts[0]
    # Swings from straight ahead to far beside the wearer (past the corneal cap) in one second.
    track = MarkerTrack(layout, [0.0, 1.0], [[0, 0, 0], [0, 0, 0]], [[0.0, 0.0, 2.0], [-1.5, 0.0, -1.5]])
    scene = Scene(markers=(track,), gaze=GazeTrack.fixed((0.0, 0.0, 1.0)), duration_s=1.0, fps=20.0)
    rig = participant(0).rig()
    rig = rig.with_camera(rig.camera.scaled(1920, 1080))
    counts = [
        truth.markers[0].visible_count for _, truth in render_session(scene, rig, 0, settings=RenderSettings(spurious=False))
    ]
    assert counts[0] == 16 and counts[-1] == 0
    assert any(0 < c < 16 for c in counts)


def test_same_seed_same_frame_bit_for_bit_and_different_seeds_differ():
    scene, person = study1(participant=4, distance_m=2.0, seconds=2.0, seed=3)
    rig = person.rig(session=1)
    a = [img for img, _ in render_session(scene, rig, 11, appearance=person.appearance, frames=range(0, 30, 10))]
    b = [img for img, _ in render_session(scene, rig, 11, appearance=person.appearance, frames=range(0, 30, 10))]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    c, _ = render_frame(scene, rig, 0.0, np.random.default_rng([12, 0]), appearance=person.appearance)
    assert not np.array_equal(a[0], c)
    # The noise is sensor noise only: small against the scene.
    assert np.abs(a[0].astype(int) - c.astype(int)).mean() < 6


def test_image_levels_are_like_real_nir_eye_images():
    scene, person = study1(participant=0, distance_m=3.0, seconds=1.0)
    image, truth = render_frame(scene, person.rig(), 0.0, np.random.default_rng(0), appearance=person.appearance)
    ys, xs = np.mgrid[0 : image.shape[0], 0 : image.shape[1]]
    r = truth.pupil.ellipse.normalised_radius(np.column_stack([xs.ravel(), ys.ravel()])).reshape(xs.shape)
    glint_free = np.ones(image.shape, bool)
    for g in truth.markers[0].glints:
        x, y = map(int, g.pixel)
        glint_free[y - 15 : y + 16, x - 15 : x + 16] = False
    assert 20 <= np.median(image[(r < 0.8) & glint_free]) <= 25
    assert 82 <= np.median(image[(r > 1.4) & (r < 1.9)]) <= 100
    corners = np.concatenate([image[:150, :300].ravel(), image[-150:, -300:].ravel()])
    assert 100 <= np.median(corners) <= 160
    # Glints saturate with the default exposure at 3 m.
    peaks = [image[int(round(g.pixel[1])), int(round(g.pixel[0]))] for g in truth.markers[0].glints if g.visible]
    assert len(peaks) == 16 and min(peaks) == 255


def test_pupil_truth_matches_the_rendered_pupil():
    scene, person = study1(participant=5, distance_m=2.0, seconds=1.0)
    image, truth = render_frame(scene, person.rig(), 0.3, np.random.default_rng(0), appearance=person.appearance, settings=QUIET)
    dark = (image < (person.appearance.pupil_level + person.appearance.iris_level) / 2).astype(np.uint8)
    contours, _ = cv2.findContours(dark, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    (cx, cy), axes, _ = cv2.fitEllipse(max(contours, key=cv2.contourArea))
    assert np.hypot(cx - truth.pupil.ellipse.centre[0], cy - truth.pupil.ellipse.centre[1]) < 0.5
    assert sorted(axes) == pytest.approx(sorted(truth.pupil.ellipse.axes), rel=0.01)


def test_blinks_close_the_lid_over_pupil_and_glints_and_reopen():
    layout = sparse_marker()
    scene = static_scene(layout, (0.0, 0.0, 2.0), blinks=(1.0,))
    person = participant(0)
    rig = person.rig()
    profile = scene.blink_profile
    shut = 1.0 + profile.close_s + profile.hold_s / 2
    states = {}
    for name, t in (("open", 0.5), ("closing", 1.0 + 0.6 * profile.close_s), ("shut", shut), ("reopened", 2.0)):
        image, truth = render_frame(scene, rig, t, np.random.default_rng(0), appearance=person.appearance, settings=QUIET)
        states[name] = (image, truth)
    assert states["open"][1].pupil.visible_fraction == 1.0 and states["open"][1].markers[0].visible_count == 4
    shut_image, shut_truth = states["shut"]
    assert shut_truth.blinking and shut_truth.pupil.visible_fraction == 0.0
    assert shut_truth.markers[0].visible_count == 0
    assert (shut_image < 40).mean() < (states["open"][0] < 40).mean() / 10
    assert 0.0 < states["closing"][1].eyelid_closure < 1.0
    assert np.array_equal(states["open"][0], states["reopened"][0])


def test_truth_round_trips_through_jsonl(tmp_path):
    scene, person = study2(participant=1, seed=2)
    _, truth = render_frame(scene, person.rig(), 7.0, np.random.default_rng(1), appearance=person.appearance, settings=QUIET)
    path = tmp_path / "truth.jsonl"
    path.write_text("\n".join([__import__("json").dumps(truth_header("study2", 1, 15.0, 1)), truth_line(truth)]) + "\n")
    header, frames = read_truth(path)
    assert header["scenario"] == "study2" and frames == [truth]
    assert isinstance(frames[0], FrameTruth) and len(frames[0].markers) == 6
    path.write_text('{"format": "something-else"}\n')
    with pytest.raises(FormatError, match="format"):
        read_truth(path)


def test_ground_truth_angles_and_distance_follow_the_scene():
    layout = open_library("paper-board-4x4").layouts[0]
    scene = static_scene(layout, (0.2, -0.1, 3.0), (20.0, -10.0, 35.0))
    _, truth = render_frame(scene, participant(0).rig(), 0.0, np.random.default_rng(0), settings=QUIET)
    m = truth.markers[0]
    assert (m.yaw_deg, m.pitch_deg, m.roll_deg) == pytest.approx((20.0, -10.0, 35.0))
    assert m.distance_m == pytest.approx(np.linalg.norm([0.2, -0.1, 3.0]))
    assert m.id == layout.id and m.code == layout.code and len(m.glints) == 16
    assert sum(g.role == "anchor" for g in m.glints) == 1
    assert truth.gazed_marker_id == layout.id


def test_study1_sweeps_within_the_robot_limits_at_about_20_deg_per_second():
    scene, _person = study1(participant=2, distance_m=4.0, head_turn_deg=20.0)
    assert scene.frame_count == 900 and scene.fps == 15.0
    track = scene.markers[0]
    turned = np.array([track.pose_at(t).yaw_pitch_roll_deg for t in np.arange(0.0, 60.0, 0.1)])
    yaw, pitch, roll = turned.T
    assert np.ptp(yaw) > 60 and np.abs(pitch).max() <= 30.0 + 1e-6 and np.abs(roll).max() <= 45.0 + 1e-6
    # The head is turned, so the board sits 20° to the side and yaw is offset by the turn.
    position = track.pose_at(0.0).position_m
    assert np.degrees(np.arctan2(abs(position[0]), position[2])) == pytest.approx(20.0)
    assert np.abs(yaw).max() <= 45.0 + 20.0 + 1e-6
    speed = np.linalg.norm(np.diff(track.angles_deg, axis=0), axis=1) / np.diff(track.times_s)
    assert np.median(speed) == pytest.approx(20.0, rel=0.05)
    assert len(scene.blinks_s) >= 5


def test_study2_six_markers_ids_and_gaze_on_the_announced_target():
    scene, _person = study2(participant=3, seed=4)
    ids = sorted(t.layout.id for t in scene.markers)
    assert ids == [1, 2, 3, 4, 5, 6]
    assert sorted(t.layout.dot_count for t in scene.markers) == [5, 5, 5, 6, 6, 6]
    assert len(scene.trials) == 18 and scene.duration_s == 90.0
    positions = np.array([t.pose_at(0).position_m for t in scene.markers])
    assert np.allclose(positions[:, 2], 2.0)
    assert np.isclose(np.diff(np.unique(positions[:, 0])), 0.55).all()
    for onset, target in scene.trials:
        direction = scene.gaze.direction_at(onset + 3.0)
        nearest = max(scene.markers, key=lambda t: direction @ t.pose_at(0).position_m / np.linalg.norm(t.pose_at(0).position_m))
        assert nearest.layout.id == target


def test_study3_gaze_is_held_away_from_the_board():
    scene, person = study3(participant=1, distance_m=2.0, gaze_offset_deg=20.0, seconds=2.0)
    _, truth = render_frame(scene, person.rig(), 1.0, np.random.default_rng(0), appearance=person.appearance, settings=QUIET)
    board = truth.markers[0]
    angle = np.degrees(np.arccos(np.dot(truth.gaze_dir_head, board.position_m) / board.distance_m))
    assert angle == pytest.approx(20.0, abs=1.5)
    assert truth.gazed_marker_id is None
    assert board.visible_count >= 10


def test_participants_are_reproducible_and_follow_their_distributions():
    assert participant(7) == participant(7) and participant(7) != participant(8)
    people = [participant(n) for n in range(1, 301)]
    radius = np.array([p.eye.cornea_radius_mm for p in people])
    kappa = np.array([p.eye.kappa_deg[0] for p in people])
    q = np.array([p.eye.asphericity for p in people])
    assert abs(radius.mean() - 7.8) < 0.05 and 0.18 < radius.std() < 0.32
    assert abs(kappa.mean() - 5.0) < 0.3 and abs(q.mean() + 0.25) < 0.03
    p = people[0]
    assert p.rig(0).camera_position_head_mm != p.rig(1).camera_position_head_mm
    slip = np.linalg.norm(p.rig(1).camera_position - p.rig(0).camera_position)
    assert 0.0 < slip < 3.0
    with pytest.raises(GlintError):
        participant(-1)


def test_glint_photometry_laws():
    sheeting = SHEETINGS["diamond-grade"]
    assert fresnel_reflectance(0.0) == pytest.approx(0.0207, abs=5e-4)
    assert fresnel_reflectance(70.0) > 3 * fresnel_reflectance(0.0)
    near = relative_glint_energy(16.0, 2.0, 0.4, 0.0, 0.0, sheeting)
    far = relative_glint_energy(16.0, 4.0, 0.4, 0.0, 0.0, sheeting)
    assert near / far == pytest.approx(16.0)
    assert relative_glint_energy(30.0, 3.0, 0.4, 0.0, 0.0, sheeting) == pytest.approx((30 / 16) ** 2)
    assert relative_glint_energy(16.0, 3.0, 0.4, 0.0, 0.0, sheeting) == pytest.approx(1.0)
    assert sheeting.coefficient(0.2) == pytest.approx(800.0) and sheeting.coefficient(0.5) == pytest.approx(460.0)
    assert sheeting.coefficient(0.2, 30.0) == pytest.approx(800.0 * 0.72)


def test_the_orientation_anchor_is_the_brightest_glint():
    layout = open_library("paper-board-4x4").layouts[0]
    scene = static_scene(layout, (0.0, 0.0, 3.0), (15.0, -10.0, 0.0))
    _, truth = render_frame(scene, participant(0).rig(), 0.0, np.random.default_rng(0), settings=QUIET)
    glints = truth.markers[0].glints
    anchor = next(g for g in glints if g.role == "anchor")
    others = [g.peak_dn for g in glints if g.role != "anchor"]
    # 30 mm vs 16 mm: 3.5× the signal, spread over a somewhat larger footprint.
    assert anchor.peak_dn > 1.7 * max(others)
    assert (anchor.row, anchor.col) == (0, 3)


def test_spurious_glints_and_sixteen_bit_frames():
    layout = sparse_marker()
    lens = SpuriousSource("lens", 3.0, image_xy=(0.16, 0.19))
    shiny = SpuriousSource("object", 0.5, position_m=(-0.4, 0.1, 2.5))
    scene = static_scene(layout, (0.0, 0.0, 2.0), spurious=(lens, shiny))
    person = participant(0)
    settings = RenderSettings(noise=False, motion_blur=False)
    image8, truth = render_frame(scene, person.rig(), 0.0, np.random.default_rng(0), settings=settings)
    assert [s.visible for s in truth.spurious] == [True, True]
    assert truth.spurious[0].pixel == pytest.approx((0.16 * 3840 - 0.5, 0.19 * 2160 - 0.5))
    for s in truth.spurious:
        assert image8[int(round(s.pixel[1])), int(round(s.pixel[0]))] == 255
    image16, _ = render_frame(
        scene, person.rig(), 0.0, np.random.default_rng(0), settings=RenderSettings(noise=False, motion_blur=False, bit_depth=16)
    )
    assert image16.dtype == np.uint16
    assert np.abs(image16.astype(float) / 257.0 - image8).max() <= 0.51


def test_random_spurious_sources_are_seeded_and_mixed():
    sources = random_spurious(6, seed=3)
    assert sources == random_spurious(6, seed=3) and sources != random_spurious(6, seed=4)
    assert [s.kind for s in sources].count("lens") == 2
    scene, person = study1(distance_m=2.0, seconds=1.0, spurious=6)
    _, truth = render_frame(scene, person.rig(), 0.0, np.random.default_rng(0), settings=RenderSettings(noise=False))
    assert len(truth.spurious) == 6 and all(s.visible for s in truth.spurious if s.kind == "lens")


def test_custom_scene_documents_and_their_errors():
    doc = {
        "format": "glintmarkers.sim.scene",
        "seconds": 2,
        "markers": [
            {"library": "paper-3x3", "id": 5, "position_m": [0.0, 0.0, 2.0], "angles_deg": [10, 0, 0]},
            {
                "library": "paper-3x3",
                "id": 6,
                "times_s": [0, 2],
                "positions_m": [[0.5, 0, 2], [0.6, 0, 2]],
                "angles_deg": [[0, 0, 0], [0, 0, 30]],
            },
        ],
        "gaze": {"marker": 1},
        "blinks_s": [],
    }
    scene, _ = scene_from_dict(doc)
    assert [t.layout.id for t in scene.markers] == [5, 6] and scene.blinks_s == ()
    assert scene.markers[1].pose_at(1.0).yaw_pitch_roll_deg[2] == pytest.approx(15.0)
    with pytest.raises(FormatError, match="markers\\[0\\]"):
        scene_from_dict({**doc, "markers": [{"library": "paper-3x3", "id": 99, "position_m": [0, 0, 2]}]})
    with pytest.raises(FormatError, match="format"):
        scene_from_dict({"markers": []})


def test_rendered_eye_resembles_the_real_fixture_histogram():
    path = FIXTURES / "pure-open-eye.png"
    if not path.is_file():
        pytest.skip("shared NIR fixtures not available")
    real = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    scene, person = study1(participant=0, distance_m=3.0, seconds=1.0)
    image, _ = render_frame(scene, person.rig(), 0.0, np.random.default_rng(0), appearance=person.appearance)
    # Both: a dark pupil mode near 20–25 DN, nothing else that dark, most pixels 80–170 DN.
    for img in (real, image):
        assert 18 <= np.percentile(img, 0.5) <= 30
        assert np.mean((img >= 80) & (img <= 170)) > 0.75


SCENE = {
    "format": "glintmarkers.sim.scene",
    "seconds": 1,
    "markers": [{"library": "paper-3x3", "id": 5, "position_m": [0.0, 0.0, 2.0]}],
}


@pytest.mark.parametrize(
    "change, field, problem",
    [
        ({"gaze": [0, 0, 1]}, "gaze", "must be"),
        ({"gaze": {"direction": [0, "x", 1]}}, "gaze", "expected 3 numbers"),
        ({"gaze": {"marker": 3}}, "gaze", "index"),
        ({"blinks_s": ["a"]}, "blinks_s", "blink times"),
        ({"blinks_s": 2}, "blinks_s", "blink times"),
        ({"spurious": [{"strength": 1}]}, "spurious[0].kind", "missing"),
        ({"spurious": [{"kind": "lens", "image_xy": "top"}]}, "spurious[0]", "expected 2 numbers"),
        ({"markers": [{"layout": {"grid": 3}, "position_m": [0, 0, 2]}]}, "markers[0].layout.", "missing"),
        ({"markers": [{"library": "paper-3x3", "position_m": [0, 0, 2]}]}, "markers[0].id", "missing"),
        ({"markers": [7]}, "markers[0]", "must be an object"),
        ({"name": 3}, "name", "string"),
        ({"fps": True}, "fps", "positive number"),
    ],
)
def test_every_bad_scene_field_is_a_format_error_naming_the_file(tmp_path, change, field, problem):
    from glintmarkers.sim import read_scene

    path = tmp_path / "bad-scene.json"
    path.write_text(__import__("json").dumps({**SCENE, **change}))
    with pytest.raises(FormatError) as caught:
        read_scene(path)
    assert caught.value.path == str(path) and caught.value.field.startswith(field) and problem in caught.value.problem


def test_a_scene_marker_file_is_read_beside_the_scene(tmp_path, monkeypatch):
    import json

    from glintmarkers.formats import dumps, layout_document
    from glintmarkers.sim import read_scene

    folder = tmp_path / "scenes"
    folder.mkdir()
    layout = open_library("paper-3x3").get(9)
    (folder / "lamp.json").write_text(dumps(layout_document(layout)))
    (folder / "scene.json").write_text(json.dumps({**SCENE, "markers": [{"file": "lamp.json", "position_m": [0, 0, 2]}]}))
    monkeypatch.chdir(tmp_path)  # not the scene's folder
    scene, _ = read_scene(folder / "scene.json")
    assert scene.markers[0].layout.code == layout.code


def test_negative_head_turns_are_left_turns_and_positive_ones_are_unchanged():
    left, _ = study1(head_turn_deg=-15.0, seconds=2.0)
    right, _ = study1(head_turn_deg=15.0, seconds=2.0)
    assert left.markers[0].positions_m[0][0] == pytest.approx(-right.markers[0].positions_m[0][0])
    # the right turn's random draws are those of the seed entry it always had (bit-identical scenes)
    rng = np.random.default_rng([20264, 0, 0, 3000, 150])
    from glintmarkers.sim.scenarios import _sweep

    times, _ = _sweep(rng, 2.0)
    np.testing.assert_array_equal(right.markers[0].times_s, times)
    with pytest.raises(GlintError, match="seed must be ≥ 0"):
        study1(seed=-1)
    with pytest.raises(GlintError, match="session must be ≥ 0"):
        participant(1).rig(-1)
