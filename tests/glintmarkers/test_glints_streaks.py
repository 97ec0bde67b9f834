"""Streaks are no glints: a glint smeared during the exposure (a saccade) is rejected in the glint stage."""

from __future__ import annotations

import numpy as np
import pytest

from glintmarkers.pipeline.glints import detect_glints, on_streak
from glintmarkers.pipeline.results import Ellipse

PUPIL = Ellipse(200.0, 200.0, 300.0, 280.0, 15.0)


def pupil_frame(spots=(), streaks=(), sigma=1.2, noise=1.0, seed=0, size=400):
    """A 22 DN pupil disc on a 90 DN iris with Gaussian spots ``(x, y, amplitude)`` and streaks
    ``(x0, y0, x1, y1, amplitude)`` (a spot of that peak swept along the segment), noise, clipped at 255."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    inside = PUPIL.normalised_radius(np.column_stack([xx.ravel(), yy.ravel()])).reshape(size, size) < 1.0
    frame = np.where(inside, 22.0, 90.0)
    for x, y, amplitude in spots:
        frame += amplitude * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma**2))
    for x0, y0, x1, y1, amplitude in streaks:
        d = np.array([x1 - x0, y1 - y0]) / np.hypot(x1 - x0, y1 - y0)
        t = np.clip((xx - x0) * d[0] + (yy - y0) * d[1], 0.0, np.hypot(x1 - x0, y1 - y0))
        across = np.hypot(xx - (x0 + t * d[0]), yy - (y0 + t * d[1]))
        frame += amplitude * np.exp(-(across**2) / (2 * sigma**2))
    frame += rng.normal(0.0, noise, frame.shape)
    return np.clip(np.round(frame), 0, 255).astype(np.uint8)


def _distance_to_segment(points, x0, y0, x1, y1):
    a, b = np.array([x0, y0]), np.array([x1, y1])
    t = np.clip(((points - a) @ (b - a)) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1)


@pytest.mark.parametrize("angle", [0.0, 17.0, 45.0, 101.0])
def test_a_smeared_glint_leaves_no_candidate_and_the_round_glints_stay(angle):
    c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
    streak = (200.0 - 30 * c, 170.0 - 30 * s, 200.0 + 30 * c, 170.0 + 30 * s, 45.0)  # 60 px long, across the pupil
    spots = [(150.3, 240.6, 90.0), (215.8, 250.2, 70.0), (260.4, 225.1, 110.0)]
    glints = detect_glints(pupil_frame(spots, [streak], noise=2.0, seed=int(angle)), PUPIL)
    found = np.array([g.xy for g in glints])
    assert len(glints) == 3, [tuple(np.round(p, 1)) for p in found]
    errors = np.linalg.norm(found[:, None] - np.array(spots)[None, :, :2], axis=-1).min(axis=0)
    assert np.all(errors < 0.15)
    assert np.all(_distance_to_segment(found, *streak[:4]) > 10.0)


def test_without_the_streak_test_the_streak_is_a_chain_of_candidates():
    """The failure the test removes: noise makes maxima every few pixels along a streak."""
    from glintmarkers.pipeline.glints import GlintParams

    streak = (160.0, 180.0, 240.0, 200.0, 45.0)
    frame = pupil_frame((), [streak], noise=2.0)
    off = detect_glints(frame, PUPIL, GlintParams(streak_floor=2.0))  # a floor no response reaches
    assert len(off) >= 5 and np.all(_distance_to_segment(np.array([g.xy for g in off]), *streak[:4]) < 3.0)
    assert detect_glints(frame, PUPIL) == ()


@pytest.mark.parametrize("angle", [0.0, 30.0, 90.0])
def test_a_row_of_resolved_glints_is_no_streak(angle):
    """A marker's row at the resolution limit: neighbours both sides along the flattest direction, dips between."""
    c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
    spacing = 3.7  # px: 3.3 point-blur σ of the prototype's 4K camera, the spacing two glints need to resolve
    row = [(200.0 + k * spacing * c, 200.0 + k * spacing * s, 80.0) for k in range(-2, 3)]
    glints = detect_glints(pupil_frame(row, sigma=1.1, noise=0.5), PUPIL)
    assert len(glints) == 5


def test_the_streak_test_on_a_response_alone():
    """``on_streak`` on a drawn response: a ridge's maxima are on it (inside and near its end), a spot's not."""
    yy, xx = np.mgrid[0:60, 0:60].astype(np.float32)
    along = np.clip(xx, 10, 50)
    ridge = np.exp(-((yy - 20) ** 2 + (xx - along) ** 2) / 2.0)  # a spot swept from x = 10 to 50
    spot = np.exp(-((xx - 30) ** 2 + (yy - 45) ** 2) / 2.0)
    response = (ridge + spot).astype(np.float32)
    response[20, 47] += 0.05  # a noise maximum 3 px from the streak's end
    peaks = np.array([[30, 20], [47, 20], [30, 45]])
    assert on_streak([response], peaks, reach=4.0, floor=0.6).tolist() == [True, True, False]


@pytest.mark.slow
def test_the_rendered_saccade_frame_leaves_no_chains_and_no_false_id():
    """Frame 114 of the speed benchmark's stream (Study 2, participant 0, 8 s + 114/15 s): a
    saccade smears every glint into a streak. Its ≈ 580 streak maxima were clustered and read
    (one as ID 0, a marker not in the scene); now they never leave the glint stage, and the
    frame before, still, keeps its glints and markers."""
    from glintmarkers.bundled import open_library
    from glintmarkers.pipeline.detector import Detector, DetectorParams
    from glintmarkers.pipeline.track import TrackParams
    from glintmarkers.sim import render_frame, study2

    scene, person = study2(participant=0, seed=1, fps=15.0)
    rig = person.rig(0)
    detector = Detector(open_library("paper-3x3"), rig.camera, params=DetectorParams(track=TrackParams(enabled=False)))
    results, truths = {}, {}
    for i in (113, 114):
        image, truths[i] = render_frame(
            scene, rig, 8.0 + i / scene.fps, np.random.default_rng([1, i]), appearance=person.appearance, frame=i
        )
        detector.reset()
        results[i] = detector.process(image, i / scene.fps)
    in_scene = {m.id for m in truths[114].markers}
    assert results[114].glint_count < 10  # a few stray maxima at most: no cluster of them
    assert {m.id for m in results[114].markers} <= in_scene
    assert results[113].glint_count >= 20 and len(results[113].markers) >= 3
    assert {m.id for m in results[113].markers} <= in_scene
