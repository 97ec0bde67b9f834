"""Clustering: links as long as the local cell spacing allows, bounded by the optics; rejections of the stage."""

from __future__ import annotations

import numpy as np

from glintmarkers.bundled import open_library
from glintmarkers.glint_model import GlintImaging, expected_glints
from glintmarkers.pipeline.clusters import ClusterParams, cluster_frame, cluster_glints, local_spacing
from glintmarkers.pipeline.results import Glint

SCALES = expected_glints(open_library("paper-3x3"), GlintImaging(), 1.0, 5.0)  # 4K prototype, 15 cm markers


def glints(points):
    return [Glint(float(x), float(y), 1000.0, 4.0, 200.0, 1.0) for x, y in points]


def marker(origin, cell, cells=((0, 0), (0, 2), (2, 0), (2, 2), (0, 1), (1, 1))):
    """A 3×3 marker's glints: corners plus the given bits, ``cell`` px apart."""
    return [(origin[0] + c * cell, origin[1] + r * cell) for r, c in cells]


def test_markers_apart_as_in_study_2_are_separate_clusters_at_any_distance():
    for cell in (7.0, 14.0, 28.0):  # 15 cm markers at 4, 2 and 1 m
        a = marker((100.0, 100.0), cell)
        b = marker((100.0 + 7.33 * cell, 100.0), cell)  # 55 cm centre to centre (40 cm gaps): 5.3 cells of gap
        clusters = cluster_glints(glints(a + b), scales=SCALES)
        assert sorted(sorted(c.indices) for c in clusters) == [list(range(6)), list(range(6, 12))], cell


def test_a_flood_of_stray_maxima_cannot_split_a_marker():
    """The old rule (eps from the frame's median spacing) shrank under 40 tightly packed maxima until a marker split."""
    cell = 14.0
    sparse = marker((300.0, 300.0), cell, cells=((0, 0), (0, 2), (2, 0), (2, 2), (1, 1)))  # corners two cells apart
    rng = np.random.default_rng(1)
    flood = [(60.0 + 2.6 * k, 120.0 + rng.normal(0.0, 0.4)) for k in range(40)]  # a row of edge maxima 2.6 px apart
    clusters = cluster_glints(glints(sparse + flood), scales=SCALES)
    holding = [c for c in clusters if set(range(5)) & set(c.indices)]
    assert len(holding) == 1 and set(range(5)) <= set(holding[0].indices)
    # the flood's spacing is clamped to the optics' smallest cell: it neither shrinks the marker's links ...
    spacing = local_spacing(np.array(sparse + flood), ClusterParams(), SCALES)
    assert spacing[5:].min() >= SCALES.cell_px[0] * 0.75 - 1e-9
    # ... nor reaches the marker from 180 px away
    assert all(not (set(c.indices) & set(range(5)) and set(c.indices) & set(range(5, 45))) for c in clusters)


def test_a_stray_spot_between_a_markers_glints_keeps_its_corners_linked():
    cell = 14.4
    sparse = marker((500.0, 500.0), cell, cells=((0, 0), (0, 2), (2, 0), (2, 2), (0, 1), (1, 0)))
    spot = (500.0 + 0.55 * cell, 500.0 + 0.6 * cell)  # between the top-left glints, nearer than a cell to them
    clusters = cluster_glints(glints(sparse + [spot]), scales=SCALES)
    assert [sorted(c.indices) for c in clusters] == [list(range(7))]


def test_small_groups_and_unresolvable_clusters_are_rejected_with_a_reason():
    pair = [(50.0, 50.0), (60.0, 52.0)]  # two glints of a mostly hidden marker
    blur = [(300.0 + 2.0 * (k % 3), 300.0 + 2.0 * (k // 3)) for k in range(9)]  # glints nearer than the blur resolves
    clusters, rejected = cluster_frame(glints(pair + blur), scales=SCALES)
    assert clusters == ()
    reasons = sorted((r.stage, r.reason, len(r.glint_indices)) for r in rejected)
    assert reasons == [("clusters", "too-few-glints", 2), ("clusters", "unresolvable", 9)]
    unresolvable = next(r for r in rejected if r.reason == "unresolvable")
    assert "px needed to resolve" in unresolvable.detail and unresolvable.to_dict()["centroid"] == [302.0, 302.0]


def test_a_cluster_of_streaks_is_rejected_as_motion_blur():
    """A saccade smears every glint during the exposure: their positions cannot be trusted."""
    streaks = [Glint(x, y, 1000.0, 4.0, 200.0, 1.0, elongation=2.8) for x, y in marker((100.0, 100.0), 14.0)]
    clusters, rejected = cluster_frame(streaks, scales=SCALES)
    assert clusters == () and [r.reason for r in rejected] == ["motion-blur"]
