"""Glint candidates and sub-pixel centres on drawn spots with known centres."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from glintmarkers.pipeline.clusters import cluster_glints
from glintmarkers.pipeline.glints import detect_glints
from glintmarkers.pipeline.results import Ellipse, Glint

PUPIL = Ellipse(200.0, 200.0, 300.0, 280.0, 15.0)


def dark_disc_with_spots(centres, amplitudes, sigma=1.2, noise=1.0, seed=0, size=400):
    """A 22 DN pupil disc on a 90 DN iris, Gaussian spots added, noise, clipped at 255."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    inside = PUPIL.normalised_radius(np.column_stack([xx.ravel(), yy.ravel()])).reshape(size, size) < 1.0
    frame = np.where(inside, 22.0, 90.0)
    for (x, y), a in zip(centres, amplitudes):
        frame += a * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma**2))
    frame += rng.normal(0.0, noise, frame.shape)
    return np.clip(np.round(frame), 0, 255).astype(np.uint8)


def _match(found, truth):
    found = np.array([g.xy for g in found])
    d = np.linalg.norm(found[:, None] - np.asarray(truth)[None], axis=-1)
    return d.min(axis=0), d.argmin(axis=0)


def test_centroids_are_sub_pixel_and_nothing_spurious_is_found():
    rng = np.random.default_rng(1)
    truth = rng.uniform(120, 280, (12, 2))
    truth = truth[np.all(np.linalg.norm(truth[:, None] - truth[None], axis=-1) + 99 * np.eye(12) > 12, axis=1)]
    glints = detect_glints(dark_disc_with_spots(truth, [120.0] * len(truth)), PUPIL)
    assert len(glints) == len(truth)
    errors, _ = _match(glints, truth)
    print(f"unsaturated centroid RMS error {np.sqrt(np.mean(errors**2)):.3f} px")
    assert np.sqrt(np.mean(errors**2)) < 0.08


def test_saturated_spots_use_the_masked_gaussian_fit_and_report_their_true_volume():
    truth = np.array([[150.3, 160.7], [230.8, 210.2], [190.5, 250.4]])
    amplitudes = [700.0, 700.0, 150.0]
    glints = detect_glints(dark_disc_with_spots(truth, amplitudes, sigma=1.5), PUPIL)
    errors, which = _match(glints, truth)
    assert np.all(errors < 0.1)
    saturated = [glints[i].saturated for i in which]
    assert saturated == [True, True, False]
    # the clipped spot's brightness is the fitted volume 2π·A·σ², not the clipped sum
    volume = 2 * np.pi * 700.0 * 1.5**2
    assert glints[which[0]].brightness == pytest.approx(volume, rel=0.15)
    assert glints[which[0]].brightness > 3.0 * glints[which[2]].brightness


def test_close_neighbours_are_separated_by_their_voronoi_cells():
    truth = np.array([[200.2, 200.1], [205.4, 200.6], [202.5, 205.3]])
    glints = detect_glints(dark_disc_with_spots(truth, [100.0] * 3, sigma=1.0, noise=0.5), PUPIL)
    errors, _ = _match(glints, truth)
    assert len(glints) == 3
    assert np.all(errors < 0.35)


def test_glints_outside_the_pupil_are_ignored():
    truth = np.array([[200.0, 200.0], [200.0, 55.0]])  # the second lies on the iris
    glints = detect_glints(dark_disc_with_spots(truth, [120.0, 120.0]), PUPIL)
    assert [tuple(np.round(g.xy)) for g in glints] == [(200.0, 200.0)]


def test_thresholds_follow_the_noise():
    truth = np.array([[180.0, 190.0]])
    quiet = detect_glints(dark_disc_with_spots(truth, [25.0], noise=1.0), PUPIL)
    noisy = detect_glints(dark_disc_with_spots(truth, [25.0], noise=8.0, seed=2), PUPIL)
    assert len(quiet) == 1
    assert len(noisy) <= 1  # the threshold rises with the noise: no flood of noise peaks


def _grid(origin, spacing, n):
    return [(origin[0] + c * spacing, origin[1] + r * spacing) for r in range(n) for c in range(n)]


def test_clusters_follow_the_glint_spacing_across_distances():
    near = _grid((0.0, 0.0), 15.0, 4)  # a board at 2 m
    far = _grid((200.0, 0.0), 7.5, 4)  # the same board at 4 m
    sparse = [(0.0, 120.0), (30.0, 120.0), (0.0, 150.0), (30.0, 150.0), (15.0, 135.0)]  # 3×3, two cells apart
    spurious = [(120.0, 60.0)]
    pts = near + far + sparse + spurious
    clusters = cluster_glints([Glint(x, y, 1.0, 1.0, 1.0, 1.0) for x, y in pts])
    groups = sorted(sorted(c.indices) for c in clusters)
    assert groups == [list(range(0, 16)), list(range(16, 32)), list(range(32, 37))]


# ---- one glint per clipped spot, none on edges -----------------------------------------------------
def test_a_wide_clipped_plateau_is_one_glint_and_two_touching_plateaus_two():
    """A clipped anchor's flat top gives a ring of DoG maxima: one glint. Two clipped spots that touch: two."""
    wide = detect_glints(dark_disc_with_spots([(200.3, 180.6)], [6000.0], sigma=2.6), PUPIL)
    assert len(wide) == 1 and wide[0].saturated
    assert math.dist(wide[0].xy, (200.3, 180.6)) < 0.3
    truth = np.array([[200.0, 200.0], [206.0, 200.5]])
    pair = detect_glints(dark_disc_with_spots(truth, [2500.0, 2500.0], sigma=1.3), PUPIL)
    clipped = dark_disc_with_spots(truth, [2500.0, 2500.0], sigma=1.3) >= 250
    count, _ = cv2.connectedComponents(clipped.astype(np.uint8))
    assert count - 1 == 1  # the two plateaus are one connected clipped region ...
    errors, which = _match(pair, truth)
    assert len(pair) == 2 and len(set(which.tolist())) == 2 and np.all(errors < 0.6)  # ... yet two glints


def test_a_compressed_plateau_keeps_its_brightness():
    """mp4 leaves dips just below the clip level inside a plateau; the fit ignores that band."""
    frame = dark_disc_with_spots([(180.4, 190.7)], [900.0], sigma=1.5)
    dented = frame.copy()
    ys, xs = np.nonzero(frame >= 255)
    dented[ys[::3], xs[::3]] = 240
    clean, compressed = detect_glints(frame, PUPIL), detect_glints(dented, PUPIL)
    assert compressed[0].brightness == pytest.approx(clean[0].brightness, rel=0.1)
    assert compressed[0].brightness == pytest.approx(2 * np.pi * 900.0 * 1.5**2, rel=0.2)


def test_lid_edge_maxima_inside_the_pupil_are_no_glints():
    """A lid across the pupil: its edge gives DoG maxima inside the fitted ellipse; the annulus test drops them."""
    truth = np.array([[170.0, 250.0], [230.0, 240.0]])
    frame = dark_disc_with_spots(truth, [150.0, 150.0]).astype(float)
    yy, xx = np.mgrid[0:400, 0:400]
    lid = yy < 150 + 0.08 * (xx - 200) + 3 * np.sin(xx / 9.0)  # a wavy skin edge over the top of the pupil
    frame[lid] = 130.0 + np.random.default_rng(4).normal(0, 2.0, lid.sum())
    frame = np.clip(frame, 0, 255).astype(np.uint8)
    blind = detect_glints(frame, PUPIL)  # without the pupil/iris threshold edges cannot be told apart
    glints = detect_glints(frame, PUPIL, dark_below=56.0)
    assert len(blind) > len(truth)
    errors, _ = _match(glints, truth)
    assert len(glints) == len(truth) and np.all(errors < 0.1)


def test_elongation_marks_two_unresolved_glints():
    single = detect_glints(dark_disc_with_spots([(200.0, 200.0)], [400.0], sigma=1.3), PUPIL)
    blend = detect_glints(dark_disc_with_spots([(200.0, 200.0), (203.2, 200.5)], [400.0, 300.0], sigma=1.3), PUPIL)
    assert len(single) == 1 and single[0].elongation < 1.1
    assert len(blend) == 1 and blend[0].elongation > 1.3


# ---- scales from the optics -------------------------------------------------------------------------
def test_the_glint_model_predicts_spacings_that_scale_with_the_camera():
    from glintmarkers.bundled import open_library
    from glintmarkers.glint_model import GlintImaging, expected_glints
    from glintmarkers.optics import Camera, Rig

    library = open_library("paper-3x3")
    by_width = {}
    for width, height in ((1920, 1080), (3840, 2160), (7680, 4320)):
        imaging = GlintImaging(rig=Rig.paper_prototype(Camera.paper_default().scaled(width, height)))
        by_width[width] = expected_glints(library, imaging, 2.0, 2.0)
    assert 13.0 < by_width[3840].cell_px[1] < 16.0  # optics.md: 15 cm 3×3 neighbours ≈ 14 px at 2 m
    assert by_width[7680].cell_px[1] == pytest.approx(2 * by_width[3840].cell_px[1], rel=1e-3)
    assert by_width[1920].span_px[0] == pytest.approx(by_width[3840].span_px[0] / 2, rel=1e-3)
    assert by_width[1920].point_sigma_px == by_width[7680].point_sigma_px  # the blur is the camera's, in pixels
    assert by_width[7680].blob_sigma_px[1] > by_width[3840].blob_sigma_px[1]  # footprints grow with the focal length
    small = GlintImaging(rig=Rig.paper_prototype(Camera.paper_default().scaled(640, 480)))
    assert not expected_glints(library, small, 2.0, 2.0).resolvable_at_all


def test_scales_and_cap_follow_the_resolution():
    from glintmarkers.bundled import open_library
    from glintmarkers.glint_model import GlintImaging, expected_glints
    from glintmarkers.optics import Camera, Rig
    from glintmarkers.pipeline.glints import GlintParams, candidate_cap, dog_sigmas

    library = open_library("paper-3x3")
    scales = {
        w: expected_glints(library, GlintImaging(rig=Rig.paper_prototype(Camera.paper_default().scaled(w, h))), 1.0, 5.0)
        for w, h in ((1920, 1080), (3840, 2160), (7680, 4320))
    }
    sigmas = {w: dog_sigmas(s, GlintParams().max_scales) for w, s in scales.items()}
    assert len(sigmas[1920]) <= len(sigmas[3840]) <= len(sigmas[7680])
    assert max(sigmas[7680]) > max(sigmas[3840]) > max(sigmas[1920])
    pupil = {w: Ellipse(w / 2, w / 4, 0.09 * w, 0.12 * w, 0.0) for w in scales}  # the same pupil, in each camera's pixels
    caps = {w: candidate_cap(pupil[w], s, GlintParams()) for w, s in scales.items()}
    assert caps[1920] == caps[3840] == caps[7680]  # as many markers fit the pupil at any resolution
    assert caps[3840] > 20 * 9  # and more than the 80 glints the old fixed cap allowed


def test_the_same_spots_are_found_at_twice_the_resolution_with_the_scales_of_that_camera():
    from glintmarkers.bundled import open_library
    from glintmarkers.glint_model import GlintImaging, expected_glints
    from glintmarkers.optics import Camera, Rig

    library = open_library("paper-3x3")
    truth = np.array([[150.0, 160.0], [163.0, 161.0], [176.0, 162.0], [150.0, 175.0], [176.0, 176.0]])
    found = {}
    for factor, (w, h) in ((1, (3840, 2160)), (2, (7680, 4320))):
        scales = expected_glints(library, GlintImaging(rig=Rig.paper_prototype(Camera.paper_default().scaled(w, h))), 1.0, 5.0)
        size = 400 * factor
        pupil = Ellipse(200.0 * factor, 200.0 * factor, 300.0 * factor, 280.0 * factor, 15.0)
        yy, xx = np.mgrid[0:size, 0:size].astype(float)
        inside = pupil.normalised_radius(np.column_stack([xx.ravel(), yy.ravel()])).reshape(size, size) < 1.0
        frame = np.where(inside, 22.0, 90.0)
        for x, y in truth * factor:
            frame += 150.0 * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * (1.2 * factor) ** 2))
        frame = np.clip(frame + np.random.default_rng(factor).normal(0, 1.0, frame.shape), 0, 255).astype(np.uint8)
        found[factor] = detect_glints(frame, pupil, scales=scales, dark_below=56.0)
    assert len(found[1]) == len(found[2]) == len(truth)
    errors, _ = _match(found[2], truth * 2)
    assert np.all(errors < 0.15)
