"""The sub-pixel refinement's helpers (``glintmarkers.pipeline.glints``), each against a direct
computation: the neighbours a window is clipped by, the windows read, the spots' moments, the
frame the centres are reported in, and which spots are fitted."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from glintmarkers.pipeline import glints
from glintmarkers.pipeline.glints import GlintParams, refine_centres, windows_around


def _kd_tree_pairs(peaks, reach, neighbours):
    """The pairs the k-d tree chooses: each candidate's ``neighbours`` nearest others within ``reach``."""
    distance, others = cKDTree(peaks).query(peaks, k=min(len(peaks), neighbours + 1), distance_upper_bound=reach)
    rows, rank = np.nonzero(np.isfinite(distance[:, 1:]))
    return set(zip(rows.tolist(), others[rows, rank + 1].tolist()))


@pytest.mark.parametrize("count, spread", [(2, 30), (9, 40), (30, 120), (48, 60), (200, 300)])
def test_neighbour_pairs_are_the_k_d_trees_choice(count, spread):
    """Sparse sets come from all pairwise distances, crowded ones (more than ``neighbours``
    within reach) and large ones from the tree: the same pairs either way, sorted by candidate;
    a pair exactly ``reach`` apart is out, as for the tree."""
    rng = np.random.default_rng(count)
    peaks = rng.integers(0, spread, (count, 2))
    rows, other = glints._neighbour_pairs(peaks, 24.0, 8)
    assert np.all(np.diff(rows) >= 0)
    assert set(zip(rows.tolist(), other.tolist())) == _kd_tree_pairs(peaks, 24.0, 8)
    on_the_bound = np.array([[0, 0], [24, 0], [0, 23]])
    rows, other = glints._neighbour_pairs(on_the_bound, 24.0, 8)
    assert set(zip(rows.tolist(), other.tolist())) == {(0, 2), (2, 0)}


def test_nearest_others_measure_every_chosen_neighbour():
    """The squared distance from each window pixel to the nearest other candidate, and whether
    it lies in another's window, against a direct loop over the k-d tree's pairs."""
    rng = np.random.default_rng(3)
    peaks = rng.integers(0, 60, (25, 2))
    radius = rng.choice([6.0, 7.0, 8.0], len(peaks))
    offsets = np.arange(-12, 13)
    nearest, inside = glints._nearest_others(peaks, offsets, radius, 24.0)
    oy, ox = np.meshgrid(offsets, offsets, indexing="ij")
    expected = np.full(nearest.shape, np.inf)
    within = np.zeros(inside.shape, bool)
    for i, j in _kd_tree_pairs(peaks, 24.0, 8):
        d2 = (peaks[i, 0] + ox - peaks[j, 0]) ** 2 + (peaks[i, 1] + oy - peaks[j, 1]) ** 2
        expected[i] = np.minimum(expected[i], d2)
        within[i] |= d2 <= (radius[j] + 0.5) ** 2
    assert np.array_equal(nearest, expected.astype(np.float32))
    assert np.array_equal(inside, within)


def test_windows_are_the_same_pixels_inside_the_patch_and_masked_beyond_it():
    rng = np.random.default_rng(5)
    patch = rng.integers(0, 255, (40, 50)).astype(np.float32)
    inner = np.array([[10, 12], [39, 27], [5, 5]])
    values, valid = windows_around(patch, inner, 5)
    assert valid is np.True_  # no pixel outside: nothing masked
    for (x, y), window in zip(inner, values):
        assert np.array_equal(window, patch[y - 5 : y + 6, x - 5 : x + 6])
    edge = np.array([[2, 3], [47, 38]])
    values, valid = windows_around(patch, edge, 5)
    for (x, y), window, ok in zip(edge, values, valid):
        ys, xs = np.mgrid[y - 5 : y + 6, x - 5 : x + 6]
        inside = (xs >= 0) & (xs < 50) & (ys >= 0) & (ys < 40)
        assert np.array_equal(ok, inside)
        assert np.array_equal(window[inside], patch[ys[inside], xs[inside]])


def test_elongation_from_raw_moments_is_the_central_second_moments_ratio():
    rng = np.random.default_rng(8)
    signal = rng.random((6, 9, 9))
    oy, ox = np.mgrid[-4:5, -4:5].astype(float)
    total = signal.sum(axis=(1, 2))
    mx, my = (signal * ox).sum(axis=(1, 2)) / total, (signal * oy).sum(axis=(1, 2)) / total
    dx, dy = ox - mx[:, None, None], oy - my[:, None, None]
    cov = np.stack([(signal * a * b).sum(axis=(1, 2)) / total for a, b in ((dx, dx), (dx, dy), (dy, dy))], axis=1)
    eigen = np.linalg.eigvalsh(np.stack([[cov[:, 0], cov[:, 1]], [cov[:, 1], cov[:, 2]]]).transpose(2, 0, 1))
    raw = np.stack([(signal * m).sum(axis=(1, 2)) / total for m in (ox, oy, ox * ox, oy * oy, ox * oy)], axis=1)
    assert np.allclose(glints._elongation(raw), np.sqrt(eigen[:, 1] / eigen[:, 0]), rtol=1e-9)


def _spots(centres, amplitudes, size=80, sigma=1.3):
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    frame = np.full((size, size), 20.0)
    for (x, y), a in zip(centres, amplitudes):
        frame += a * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma**2))
    return np.clip(np.round(frame), 0, 255).astype(np.float32)


def test_only_clipped_spots_are_fitted_and_centres_are_in_the_frame_of_the_origin():
    """A dim spot's centre is its centroid (not fitted), a clipped one's the masked Gaussian fit's;
    with an ``origin`` every centre moves by it and nothing else changes."""
    centres = [(20.3, 30.6), (52.7, 41.2)]
    patch = _spots(centres, [120.0, 900.0])
    peaks = np.array([[20, 31], [53, 41]])
    radius, sigma = np.array([6.0, 7.0]), np.array([1.4, 1.4], np.float32)
    found, _ = refine_centres(patch, peaks, radius, sigma, GlintParams())
    assert [g.saturated for g in found] == [False, True]
    for g, (x, y) in zip(found, centres):
        assert abs(g.x - x) < 0.05 and abs(g.y - y) < 0.05
    moved, _ = refine_centres(patch, peaks, radius, sigma, GlintParams(), origin=(1000.0, 2000.0))
    for g, m in zip(found, moved):
        assert (m.x, m.y) == (g.x + 1000.0, g.y + 2000.0)
        assert (m.brightness, m.area, m.peak, m.scale, m.saturated, m.elongation) == (
            g.brightness,
            g.area,
            g.peak,
            g.scale,
            g.saturated,
            g.elongation,
        )
