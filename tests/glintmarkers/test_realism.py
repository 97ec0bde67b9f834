"""The renderer's realism knobs (``glintmarkers.sim.realism``) against their models and the real fixture."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from glintmarkers.bundled import open_library
from glintmarkers.ellipse import Ellipse
from glintmarkers.sim import GazeTrack, MarkerTrack, RenderSettings, Scene, participant, render_frame, study2
from glintmarkers.sim.realism import CONDITIONS, Realism, apply_conditions, eye_image_statistics
from glintmarkers.sim.render import PUPIL_PLANE_DEPTH_MM, _circle_points, _compress, _trace_into_eye
from glintmarkers.sim.scene import HeadMotion, PupilDynamics, SpuriousSource

FIXTURE = Path(__file__).resolve().parents[2] / ".." / "shared" / "fixtures" / "nir-eyes" / "pure-open-eye.png"
#: The fixture's published PuRe pupil (its README): centre, full axes, angle.
FIXTURE_PUPIL = Ellipse(347.73, 259.92, 92.72, 78.58, 137.46)
QUIET = RenderSettings(noise=False, motion_blur=False)


def board_scene(**changes) -> Scene:
    board = open_library("paper-board-4x4").layouts[0]
    scene = Scene(markers=(MarkerTrack.static(board, (0.0, 0.0, 2.0)),), gaze=GazeTrack.fixed((0.0, 0.0, 1.0)), duration_s=4.0)
    return replace(scene, **changes)


def test_realistic_noise_and_compression_are_fitted_to_the_real_fixture():
    if not FIXTURE.is_file():
        pytest.skip("shared NIR fixtures not available")
    real = eye_image_statistics(cv2.imread(str(FIXTURE), cv2.IMREAD_GRAYSCALE), FIXTURE_PUPIL)
    scene, person = study2(participant=0, sweeps=1)
    scene, appearance, settings = apply_conditions(scene, person, CONDITIONS["realistic"])
    image, truth = render_frame(scene, person.rig(), 3.5, np.random.default_rng(0), appearance=appearance, settings=settings)
    ours = eye_image_statistics(image, truth.pupil.ellipse)
    assert ours["pupil_noise_dn"] == pytest.approx(real["pupil_noise_dn"], rel=0.25)
    assert ours["blockiness"] == pytest.approx(real["blockiness"], abs=0.25)
    assert abs(ours["pupil_level"] - real["pupil_level"]) <= 4 and abs(ours["iris_level"] - real["iris_level"]) <= 10
    assert 0.5 < ours["iris_texture_dn"] / real["iris_texture_dn"] < 2.0
    plain, _ = study2(participant=0, sweeps=1)
    clean, truth = render_frame(plain, person.rig(), 3.5, np.random.default_rng(0), appearance=person.appearance)
    assert eye_image_statistics(clean, truth.pupil.ellipse)["blockiness"] == pytest.approx(1.0, abs=0.05)  # no compression


def test_the_refracted_pupil_traces_back_onto_the_real_pupil():
    person = participant(2)
    rig = person.rig()
    scene = board_scene()
    straight, truth_straight = render_frame(scene, rig, 0.0, np.random.default_rng(0), settings=QUIET)
    _, truth = render_frame(scene, rig, 0.0, np.random.default_rng(0), settings=replace(QUIET, pupil_refraction=True))
    moved = np.subtract(truth.pupil.ellipse.centre, truth_straight.pupil.ellipse.centre)
    assert 1.0 < np.hypot(*moved) < 60.0  # seen from 35° below, refraction shifts the pupil by pixels, not tens of them
    # Rim pixels traced back through the cornea (Snell) land on the physical pupil circle.
    pose = rig.eye_pose(scene.gaze_at(0.0))
    centre = pose.apex_head_mm - PUPIL_PLANE_DEPTH_MM * pose.optical_axis_head
    hits = _trace_into_eye(rig, pose, truth.pupil.ellipse.points(36), centre)
    radii = np.linalg.norm(hits - centre, axis=1)
    assert np.allclose(radii, rig.eye.pupil_diameter_mm / 2.0, rtol=0.03)
    # Without refraction the renderer's pupil is the straight projection of the entrance pupil.
    circle = _circle_points(pose.pupil_centre_head_mm, pose.optical_axis_head, rig.eye.entrance_pupil_radius_mm)
    assert np.allclose(Ellipse.fit(rig.project_head_points(circle)).centre, truth_straight.pupil.ellipse.centre, atol=1e-6)
    assert straight.dtype == np.uint8


def test_lashes_over_the_cornea_hide_the_glints_behind_them():
    person = participant(0)
    scene = board_scene()
    base = render_frame(scene, person.rig(), 0.0, np.random.default_rng(0), settings=QUIET)
    lashy = replace(person.appearance, cornea_lashes=40)
    image, truth = render_frame(scene, person.rig(), 0.0, np.random.default_rng(0), appearance=lashy, settings=QUIET)
    hidden = [(a, b) for a, b in zip(base[1].markers[0].glints, truth.markers[0].glints) if a.visible and not b.visible]
    assert hidden, "40 lashes over the cornea should cover some of 16 glints"
    for before, after in hidden:
        x, y = (int(round(v)) for v in after.pixel)
        assert after.peak_dn < 0.5 * before.peak_dn
        window = (slice(y - 3, y + 4), slice(x - 3, x + 4))
        assert image[window].astype(int).sum() < base[0][window].astype(int).sum()
    assert np.mean(image < 60) > np.mean(base[0] < 60)  # the lashes are dark strokes


def test_room_lights_and_the_leds_own_glint():
    person = participant(0)
    lamp = SpuriousSource("lamp", 0.8, position_m=(0.3, -0.6, 1.5), size_m=0.5)
    scene = board_scene(spurious=(lamp, SpuriousSource("led", 1.0)))
    image, truth = render_frame(scene, person.rig(), 0.0, np.random.default_rng(0), settings=QUIET)
    base, _ = render_frame(board_scene(), person.rig(), 0.0, np.random.default_rng(0), settings=QUIET)
    lamp_truth, led_truth = truth.spurious
    assert lamp_truth.visible and led_truth.visible
    for s in truth.spurious:
        x, y = (int(round(v)) for v in s.pixel)
        assert int(image[y, x]) > int(base[y, x]) + 40
    brighter = (image.astype(int) - base.astype(int)) > 50
    x, y = (int(round(v)) for v in lamp_truth.pixel)
    assert brighter[y - 40 : y + 41, x - 40 : x + 41].sum() > 300  # an extended blob, not a point
    with pytest.raises(Exception, match="size_m"):
        SpuriousSource("lamp", 0.5)


def test_head_motion_moves_the_markers_while_the_gaze_stays_on_target():
    motion = HeadMotion(rotation_sd_deg=1.0, translation_sd_mm=5.0, fixation_distance_m=2.0, seed=3)
    scene = board_scene(head_motion=motion)
    track = scene.markers[0]
    poses = [scene.marker_pose(track, t) for t in np.linspace(0, 4, 41)]
    shifts = [np.linalg.norm(p.position_m - [0.0, 0.0, 2.0]) for p in poses]
    assert 0.005 < max(shifts) < 0.2  # a 1° turn moves a marker 2 m away by 35 mm in the head frame
    for t, pose in zip(np.linspace(0, 4, 41), poses):
        direction = pose.position_m / np.linalg.norm(pose.position_m)
        assert np.degrees(np.arccos(np.clip(direction @ scene.gaze_at(t), -1, 1))) < 0.01
    assert scene.marker_pose(track, 1.0).yaw_pitch_roll_deg != board_scene().marker_pose(track, 1.0).yaw_pitch_roll_deg


def test_pupil_size_follows_light_and_hippus():
    dynamics = PupilDynamics(hippus_mm=0.0, light_steps=((1.0, -1.0), (3.0, 1.0)))
    assert dynamics.diameter_mm(4.0, 0.5) == 4.0
    assert dynamics.diameter_mm(4.0, 1.3) == pytest.approx(4.0 - (1 - np.exp(-1)), abs=1e-6)  # τ 0.3 s constricting
    assert dynamics.diameter_mm(4.0, 2.9) < 3.01
    assert dynamics.diameter_mm(4.0, 4.2) == pytest.approx(3.0 + (1 - np.exp(-1)), abs=0.01)  # τ 1.2 s dilating
    unrest = PupilDynamics(hippus_mm=0.2, seed=1)
    values = [unrest.diameter_mm(4.0, t) for t in np.linspace(0, 60, 600)]
    assert 0.1 < np.std(values) < 0.3
    person = participant(0)
    scene = board_scene(pupil=dynamics)
    axes = [
        render_frame(scene, person.rig(), t, np.random.default_rng(0), settings=QUIET)[1].pupil.ellipse.axes[0]
        for t in (0.5, 2.9)
    ]
    assert axes[1] < 0.8 * axes[0]


def test_conditions_are_seeded_per_participant_and_clean_is_the_plain_renderer():
    realistic = CONDITIONS["realistic"]
    assert realistic.draw(3) == realistic.draw(3)
    assert realistic.draw(3) != realistic.draw(4)
    assert realistic.draw(3).defocus_px == realistic.draw(3, session=2).defocus_px  # a person's optics stay
    for p in range(1, 30):
        drawn = realistic.draw(p)
        assert 0.6 <= drawn.defocus_px <= 2.0 and 90 <= drawn.jpeg_quality <= 94
    scene, person = study2(participant=2, sweeps=1)
    cleaned, appearance, settings = apply_conditions(scene, person, CONDITIONS["clean"])
    assert settings == RenderSettings() and appearance == person.appearance and cleaned.head_motion is None
    a, _ = render_frame(scene, person.rig(), 1.0, np.random.default_rng(5), appearance=person.appearance)
    b, _ = render_frame(cleaned, person.rig(), 1.0, np.random.default_rng(5), appearance=appearance, settings=settings)
    assert np.array_equal(a, b)
    with pytest.raises(Exception, match="range"):
        Realism("bad", defocus_px=(2.0, 1.0))


def test_compressing_the_eye_window_equals_compressing_the_whole_frame():
    scene, person = study2(participant=1, sweeps=1)
    image, truth = render_frame(scene, person.rig(), 3.5, np.random.default_rng(0), appearance=person.appearance)
    _, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 80])
    whole = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    window = image.copy()
    limbus = Ellipse(*truth.pupil.ellipse.centre, 900.0, 700.0, 0.0)
    _compress(window, limbus, 80)
    x0, y0, x1, y1 = limbus.bbox(96, image.shape[1], image.shape[0])
    inner = (slice((y0 // 8) * 8, -(-y1 // 8) * 8), slice((x0 // 8) * 8, -(-x1 // 8) * 8))
    assert np.array_equal(window[inner], whole[inner])
    assert not np.array_equal(window[inner], image[inner])


def test_the_command_lines_condition_names_are_the_realism_presets():
    """``evaluate`` and ``demo`` list the names without importing the renderer (fast ``--help``)."""
    from glintmarkers.commands.evaluate import CONDITION_NAMES

    assert tuple(CONDITIONS) == CONDITION_NAMES
