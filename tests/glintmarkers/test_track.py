"""Tracking identified markers between detections: same IDs and poses as detection, recovery
after a blink and a saccade, identity re-verified when a glint changes (``glintmarkers.pipeline.track``)."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from glintmarkers.bundled import open_library
from glintmarkers.frames import rotation_angle_deg
from glintmarkers.pipeline import track
from glintmarkers.pipeline.detector import Detector, DetectorParams
from glintmarkers.pipeline.track import TrackParams, fit_homography
from glintmarkers.sim import render_frame, study2
from tests.glintmarkers.test_pipeline import DRAWN, PAPER, A, B, eye_frame, marker_spots

DETECT_ONLY = DetectorParams(track=TrackParams(enabled=False))


def _pair(library, camera=DRAWN):
    """A tracking detector and a detect-every-frame one, for the same stream."""
    return Detector(library, camera), Detector(library, camera, params=DETECT_ONLY)


def _same_markers(tracked, detected, *, glint_px=0.25, rotation_deg=2.0, distance=0.01, gazed=True):
    """Tracking reports what detection reports: the same IDs, glints within ``glint_px``, the same pose."""
    assert [m.id for m in tracked.markers] == [m.id for m in detected.markers]
    for t, d in zip(tracked.markers, detected.markers):
        assert len(t.glints) == len(d.glints)
        gaps = np.linalg.norm(np.array(t.glints)[:, None] - np.array(d.glints)[None], axis=-1).min(axis=1)
        assert gaps.max() < glint_px
        assert rotation_angle_deg(np.array(t.pose.rotation), np.array(d.pose.rotation)) < rotation_deg
        assert t.pose.norm_t == pytest.approx(d.pose.norm_t, rel=distance)
    if gazed:
        assert tracked.gazed_id == detected.gazed_id


def _drawn(spots_per_frame, pupil=(320.0, 240.0)):
    return [eye_frame((pupil[0] + 0.4 * i, pupil[1]), spots, seed=i) for i, spots in enumerate(spots_per_frame)]


def _spots(layout=A, centre=(300.0, 244.0), drift=0.0):
    return marker_spots(layout, (centre[0] + drift, centre[1]), 0.13, 8.0)


def test_a_still_marker_is_tracked_between_detections_with_the_detections_answer():
    frames = _drawn([_spots(drift=0.4 * i) for i in range(12)])
    tracking, detecting = _pair(PAPER)
    outcomes = []
    for i, frame in enumerate(frames):
        tracked, detected = tracking.process(frame, i / 90), detecting.process(frame, i / 90)
        outcomes.append(tracking.tracker.outcome)
        assert [m.id for m in tracked.markers] == [A.id]
        _same_markers(tracked, detected, glint_px=0.1)
        assert ("track" in tracked.timings_ms) == (outcomes[-1] == "tracked")
    # detection on frame 0 and every redetect_frames (8) frames; tracking in between
    assert outcomes == ["no markers"] + ["tracked"] * 7 + ["refresh"] + ["tracked"] * 3


def test_a_glint_appearing_on_an_empty_cell_is_identified_again_not_assumed():
    """Code 0b10110 plus a glint on one of its empty cells is another paper-3x3 code (d = 1): the
    tracker must not keep the old ID; detection reads the new pattern."""
    empty_bit = next(i for i, bit in enumerate(A.bits) if not bit)
    other = PAPER.lookup(A.code | 1 << empty_bit)[0]
    frames = _drawn([_spots(A) for _ in range(3)] + [_spots(other) for _ in range(2)])
    tracking, detecting = _pair(PAPER)
    for i, frame in enumerate(frames):
        tracked, detected = tracking.process(frame, i / 90), detecting.process(frame, i / 90)
        if i == 3:
            assert tracking.tracker.outcome == "new glint on an empty cell"
        assert [m.id for m in tracked.markers] == [m.id for m in detected.markers] == [A.id if i < 3 else other.id]


def test_a_lost_glint_ends_the_track_and_the_frame_is_detected():
    spots = _spots(A)
    bit_glint = next(k for k, p in enumerate(A.patches()) if p.bit is not None)
    frames = _drawn([spots] * 3 + [spots[:bit_glint] + spots[bit_glint + 1 :]] * 2)
    tracking, detecting = _pair(PAPER)
    for i, frame in enumerate(frames):
        tracked, detected = tracking.process(frame, i / 90), detecting.process(frame, i / 90)
        if i == 3:
            assert tracking.tracker.outcome.startswith("lost glint")
        assert [m.id for m in tracked.markers] == [m.id for m in detected.markers]
    assert [m.id for m in detected.markers] != [A.id]  # the missing glint reads as another code


def test_tracking_gives_up_on_a_blink_and_on_fast_motion():
    tracking = Detector(PAPER, DRAWN)
    open_frames = _drawn([_spots() for _ in range(2)])
    for i, frame in enumerate(open_frames):
        tracking.process(frame, i / 90)
    assert tracking.tracker.outcome == "tracked"
    closed = eye_frame((320.0, 240.0), [], closed=True)
    assert tracking.process(closed, 2 / 90).blink and tracking.tracker.tracks == ()
    tracking.process(open_frames[0], 3 / 90)
    assert tracking.tracker.outcome == "no markers"  # a fresh detection after the blink
    tracking.process(open_frames[1], 4 / 90)
    assert tracking.tracker.outcome == "tracked"
    moved = eye_frame((380.0, 240.0), _spots(centre=(360.0, 244.0)), seed=9)  # 60 px: half the pupil radius
    result = tracking.process(moved, 5 / 90)
    assert tracking.tracker.outcome == "fast motion" and [m.id for m in result.markers] == [A.id]


def test_a_reused_frame_buffer_and_a_new_frame_size_do_not_fool_the_tracker():
    """Camera SDKs refill one buffer: the tracker keeps its own copy of what the flow needs. A
    frame of another size (another camera) is detected, not tracked."""
    frames = _drawn([_spots(drift=0.4 * i) for i in range(3)])
    tracking, detecting = _pair(PAPER)
    buffer = frames[0].copy()
    for i, frame in enumerate(frames):
        buffer[...] = frame
        tracked, detected = tracking.process(buffer, i / 90), detecting.process(frame, i / 90)
        _same_markers(tracked, detected, glint_px=0.1)
    assert tracking.tracker.outcome == "tracked"
    wider = np.pad(frames[2], ((0, 0), (0, 40)), mode="edge")
    tracking.process(wider, 3 / 90)
    assert tracking.tracker.outcome == "new frame size"


def test_a_followed_frame_moves_the_tracks_as_building_them_afresh_would():
    """After a followed frame the tracker moves its tracks from the follow's own arrays: each
    track's checked cells are where its new homography puts them, and the flat arrays are those
    built from scratch from the moved tracks."""
    frames = _drawn([_spots(A, (280.0, 244.0), 0.4 * i) + _spots(B, (352.0, 236.0), 0.4 * i) for i in range(6)])
    tracking = Detector(PAPER, DRAWN)
    moved = 0
    for i, frame in enumerate(frames):
        result = tracking.process(frame, i / 90)
        assert sorted(m.id for m in result.markers) == sorted([A.id, B.id])
        tracker = tracking.tracker
        if tracker.outcome != "tracked":
            continue
        moved += 1
        for t in tracker.tracks:
            H = track._cell_units(t.homography, t.pitch_mm)
            assert np.allclose(t.empty_px, track._apply(H, t.empty_units), rtol=0, atol=1e-9)
            assert np.allclose(t.erased_px, track._apply(H, t.erased_units), rtol=0, atol=1e-9)
        afresh = track._Followed.of(tracker.tracks, tracker.blur_sigma_px)
        for name in ("points", "spacing", "window", "cells_px", "cell_owner", "reference", "starts"):
            assert np.allclose(getattr(tracker._followed, name), getattr(afresh, name), rtol=0, atol=1e-9), name
    assert moved >= 4


def test_fit_homography_matches_opencv_on_a_marker_grid():
    cv2 = pytest.importorskip("cv2")
    rng = np.random.default_rng(4)
    cells = np.array([[-1, 1], [1, 1], [1, -1], [-1, -1], [0, 1], [0, 0]], float)
    H = np.array([[14.0, 1.5, 2000.0], [-0.8, -13.0, 800.0], [2e-4, -1e-4, 1.0]])
    pixels = cv2.perspectiveTransform(cells.reshape(-1, 1, 2), H).reshape(-1, 2) + rng.normal(0, 0.05, (6, 2))
    ours = fit_homography(cells, pixels)
    theirs, _ = cv2.findHomography(cells, pixels, 0)
    grid = np.mgrid[-1:2, -1:2].reshape(2, -1).T.astype(float)
    a = cv2.perspectiveTransform(grid.reshape(-1, 1, 2), ours).reshape(-1, 2)
    b = cv2.perspectiveTransform(grid.reshape(-1, 1, 2), theirs).reshape(-1, 2)
    assert np.abs(a - b).max() < 0.02  # the same grid, to a fiftieth of a pixel
    assert fit_homography(cells[:3], pixels[:3]) is None
    assert fit_homography(np.array([[0, 0], [1, 1], [2, 2], [3, 3]], float), pixels[:4]) is None  # collinear


def test_the_padded_batch_of_grid_fits_is_each_markers_own_fit():
    """Markers with 6 and 4 glints fitted in one batch, the shorter padded: each fit is its own."""
    rng = np.random.default_rng(7)
    cells = np.array([[-1, 1], [1, 1], [1, -1], [-1, -1], [0, 1], [0, 0]], float)
    H = [
        np.array([[14.0, 1.5, 2000.0], [-0.8, -13.0, 800.0], [2e-4, -1e-4, 1.0]]),
        np.array([[9.0, -2.0, 300.0], [1.0, 10.0, 90.0], [0.0, 3e-4, 1.0]]),
    ]
    pixels = [track._apply(h, cells) + rng.normal(0, 0.05, (6, 2)) for h in H]
    mask = np.array([[True] * 6, [True] * 4 + [False] * 2])
    padded = [pixels[0], np.vstack([pixels[1][:4], [[5e3, -7e3], [0.0, 0.0]]])]  # junk where the mask is off
    src = np.stack([cells, np.vstack([cells[:4], [[9.0, 9.0], [0.0, 0.0]]])])
    batch, ok = track._dlt(src, np.stack(padded), mask)
    assert ok.all()
    for k, n in enumerate((6, 4)):
        alone = fit_homography(cells[:n], pixels[k][:n])
        assert np.allclose(batch[k], alone, rtol=1e-9, atol=1e-9)


def test_the_peak_search_finds_the_first_brightest_pixel_in_each_disc():
    """``_Crop.brightest`` against a scan of every pixel: the brightest within the radius of each
    point, the first in row-major order on a tie (values of few levels make many), near the
    crop's edge too."""
    rng = np.random.default_rng(11)
    image = rng.integers(0, 6, (30, 40)).astype(np.float32)
    crop = track._Crop(image, image, np.array([100.0, 200.0]))
    at = np.array([[110.3, 215.6], [101.2, 201.7], [138.6, 228.9], [125.5, 207.5]])
    radius = np.array([3.2, 2.5, 4.0, 1.5])
    peaks, values = crop.brightest(image, at, radius)
    ys, xs = np.mgrid[0:30, 0:40]
    for (x, y), r, peak, value in zip(at - crop.origin, radius, peaks, values):
        inside = (xs - x) ** 2 + (ys - y) ** 2 <= r * r
        best = np.flatnonzero(np.where(inside, image, -np.inf).ravel() == image[inside].max())[0]
        assert (peak[0], peak[1]) == (xs.flat[best], ys.flat[best])
        assert value == image[inside].max()


def test_the_similarity_inverse_undoes_the_normalisers():
    rng = np.random.default_rng(2)
    points = rng.normal(50.0, 20.0, (3, 7, 2))
    weight = np.ones((3, 7))
    T = track._normalisers(points, weight, weight.sum(axis=1))
    assert np.allclose(track._similarity_inverse(T) @ T, np.eye(3), atol=1e-12)


# ---- rendered 4K sequences at 90 Hz -----------------------------------------------------------
def _render(scene, person, frames, seed=0):
    rig = person.rig(0)
    for i in frames:
        t = scene.frame_time(i)
        image, truth = render_frame(scene, rig, t, np.random.default_rng([seed, i]), appearance=person.appearance, frame=i)
        yield i, t, image, truth


def _clear(truth, inside=0.9):
    """The markers whose glints are all visible and well inside the pupil: read alike every frame."""
    pupil = truth.pupil.ellipse
    return {
        m.id
        for m in truth.markers
        if all(g.visible for g in m.glints) and np.all(pupil.normalised_radius([g.pixel for g in m.glints]) < inside)
    }


def _compare_stream(scene, person, frames):
    """Tracking beside detection over rendered frames: every clear marker reported by both with the
    same glints and pose, and no ID outside the scene that detection did not read in that frame."""
    tracking, detecting = _pair(open_library("paper-3x3"), person.rig(0).camera)
    outcomes = []
    for i, t, image, truth in _render(scene, person, frames):
        tracked, detected = tracking.process(image, t), detecting.process(image, t)
        outcomes.append((i, tracking.tracker.outcome))
        assert tracked.blink == detected.blink
        clear = _clear(truth) if not truth.pupil.visible_fraction < 0.5 else set()
        ours, theirs = {m.id: m for m in tracked.markers}, {m.id: m for m in detected.markers}
        for marker_id in clear & set(theirs):
            assert marker_id in ours
            _same_markers(_only(tracked, marker_id), _only(detected, marker_id), gazed=False)
        wrong = set(ours) - {m.id for m in truth.markers}
        assert wrong <= set(theirs)
    return outcomes


def _only(result, marker_id):
    return replace(result, markers=tuple(m for m in result.markers if m.id == marker_id))


@pytest.mark.slow
def test_rendered_saccade_at_90_hz_same_ids_and_poses_as_detection():
    """Participant 2 at 90 Hz from a fixation through the saccade to the next target: tracked
    frames report what detection reports, the frames of the saccade are detected, tracking resumes."""
    scene, person = study2(participant=2, seed=0, sweeps=1, fps=90.0)
    onset = scene.trials[1][0]
    start = next(
        i
        for i in range(int(onset * 90), int((onset + 1.0) * 90))
        if math.degrees(
            math.acos(
                np.clip(scene.gaze.direction_at(scene.frame_time(i)) @ scene.gaze.direction_at(scene.frame_time(i + 1)), -1, 1)
            )
        )
        > 1.0
    )  # the first frame of the saccade
    flight = range(start, start + 3)  # the eye in flight (the frames after it, until it settles, are skipped)
    outcomes = dict(_compare_stream(scene, person, [*range(start - 5, start), *flight, *range(start + 8, start + 13)]))
    assert all(outcomes[i] == "tracked" for i in range(start - 4, start - 1))  # the fixation before
    assert all(outcomes[i] != "tracked" for i in flight)  # detected
    assert Counter(outcomes[i] for i in range(start + 9, start + 13))["tracked"] >= 3  # the new fixation: tracked


@pytest.mark.slow
def test_rendered_blink_at_90_hz_tracking_recovers_after_it():
    scene, person = study2(participant=2, seed=0, sweeps=1, fps=90.0)
    blink = int(scene.blinks_s[0] * 90)
    during = range(blink, blink + 32, 8)  # the 0.35 s blink, every 8th frame
    after = range(blink + 32, blink + 40)
    outcomes = dict(_compare_stream(scene, person, [*range(blink - 3, blink), *during, *after]))
    assert outcomes[blink - 1] == "tracked" and "blink" in outcomes.values()
    assert Counter(outcomes[i] for i in after)["tracked"] >= 5  # tracked again once the eye is open
