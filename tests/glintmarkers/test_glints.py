"""Glint candidates and sub-pixel centres on drawn spots with known centres."""

from __future__ import annotations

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
