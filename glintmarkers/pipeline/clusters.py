"""Group glints into marker candidates: links as long as the local cell spacing allows, bounded by the optics.

A marker's glint spacing scales with 1/distance (3× between 2 and 4 m) and differs between
markers in one frame, so no single radius works, and one radius measured from the whole frame
(a median over every glint) shrinks when stray maxima crowd in until a marker splits. Instead
each glint gets its own *local cell spacing*: the ``spacing_quantile`` of the nearest-neighbour
distances over its ``neighbourhood`` nearest glints (within a marker most glints have a
neighbour one cell away; a quantile above the median keeps a stray spot between them from
shrinking it), clamped to the cell spacings the optics predict for the library over the working range
(:class:`~glintmarkers.glint_model.GlintScales`, widened by ``spacing_margin``), so stray glints
can neither shrink it below a marker's cells nor stretch it across the gap to the next marker.
Two glints are linked when they are closer than ``link_factor`` × the smaller of their local
spacings (a marker's corner-only edges are two cells long); the connected groups of at least
``min_glints`` glints (the four corners) are the candidates.

Markers whose gap is within a link (15 cm markers 30 or 40 cm apart at 2 m: two or 3.3 cells)
may share a group: identification reads such a group marker by marker, and Study 2's 40 cm
gaps (5.3 cells) always separate. Clustering is linear in glints (a k-d tree), never a
pairwise matrix.

Examples
--------
>>> from glintmarkers.pipeline.results import Glint
>>> pts = [(0, 0), (10, 0), (0, 10), (10, 10), (100, 0), (110, 0), (100, 10), (110, 10), (50, 60)]
>>> clusters = cluster_glints([Glint(x, y, 1.0, 1.0, 1.0, 1.0) for x, y in pts])
>>> [c.indices for c in clusters]
[(0, 1, 2, 3), (4, 5, 6, 7)]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.spatial import cKDTree

from glintmarkers.glint_model import GlintScales
from glintmarkers.params import Params, setting
from glintmarkers.pipeline.results import Cluster, Glint, Rejection


@dataclass(frozen=True)
class ClusterParams(Params):
    """Settings of the clustering stage (lengths in local cell spacings)."""

    title: ClassVar[str] = "The clustering stage (`glintmarkers.pipeline.clusters`)."

    link_factor: float = setting(
        2.5,
        "cell spacings",
        "Longest link, in the local cell spacing: joins a marker's glints (corner-only edges two cells apart, foreshortened) without bridging a gap of three cells.",
    )
    neighbourhood: int = setting(
        8,
        "glints",
        "A glint's local cell spacing is measured over the nearest-neighbour distances of this many nearest glints (itself included) ...",
    )
    spacing_quantile: float = setting(
        0.75,
        "",
        "... as this quantile of them: above the median, so a stray spot between a marker's glints (nearer than a cell to two of them) does not shrink it.",
    )
    spacing_margin: float = setting(
        0.25,
        "",
        "The local spacing is clamped to the optics' cell spacings over the working range widened by this fraction (camera and eye differ from the model).",
    )
    min_glints: int = setting(4, "", "Smallest cluster that can be a marker: its four corners.")
    max_streak: float = setting(
        1.5,
        "",
        "A cluster whose glints' median elongation exceeds this is smeared by motion during the exposure (a saccade: 2–3; still glints < 1.15): not read.",
    )


def local_spacing(
    points: np.ndarray, params: ClusterParams, scales: GlintScales | None = None, tree: cKDTree | None = None
) -> np.ndarray:
    """Each point's local cell spacing (px): a quantile of the nearest-neighbour distances around it, clamped to the optics.

    "Around" is its ``neighbourhood`` nearest points within one marker span of it (the optics'
    largest, with the margin): glints elsewhere in the pupil say nothing about this marker.
    ``tree`` is the points' k-d tree, if the caller has one.
    """
    n = len(points)
    tree = tree if tree is not None else cKDTree(points)
    nearest = tree.query(points, k=2)[0][:, 1]
    reach = np.inf if scales is None else scales.span_px[1] * (1.0 + params.spacing_margin)
    distance, around = tree.query(points, k=min(n, params.neighbourhood), distance_upper_bound=reach)
    distance, around = distance.reshape(n, -1), around.reshape(n, -1)
    values = np.sort(np.where(np.isfinite(distance), nearest[np.minimum(around, n - 1)], np.inf), axis=1)
    position = params.spacing_quantile * (np.isfinite(values).sum(axis=1) - 1)  # each point counts itself: ≥ 1 value
    below, rows = np.floor(position).astype(int), np.arange(n)
    above = np.minimum(below + 1, values.shape[1] - 1)
    upper = np.where(np.isfinite(values[rows, above]), values[rows, above], values[rows, below])
    spacing = values[rows, below] + (position - below) * (upper - values[rows, below])
    if scales is not None:
        low, high = scales.cell_px
        spacing = np.clip(spacing, low * (1.0 - params.spacing_margin), high * (1.0 + params.spacing_margin))
    return spacing


def linked_groups(points: np.ndarray, reach: np.ndarray, tree: cKDTree | None = None) -> list[np.ndarray]:
    """Connected groups (index arrays, each sorted; ordered by their first point) of points linked when
    closer than the smaller of their ``reach``. ``tree`` is the points' k-d tree, if the caller has one."""
    n = len(points)
    if n == 0:
        return []
    tree = tree if tree is not None else cKDTree(points)
    pairs = tree.query_pairs(float(reach.max()), output_type="ndarray")
    if len(pairs):
        length = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
        pairs = pairs[length <= np.minimum(reach[pairs[:, 0]], reach[pairs[:, 1]])]
    labels = _component_labels(n, pairs)
    return [np.flatnonzero(labels == root) for root in np.unique(labels)]


def _component_labels(n: int, pairs: np.ndarray) -> np.ndarray:
    """Each point's component, labelled by its lowest point: minimum labels spread over the links, with
    pointer jumping (rounds grow with the log of a group's diameter; a frame's few hundred links
    cost less than building a sparse graph)."""
    labels = np.arange(n)
    if not len(pairs):
        return labels
    i, j = pairs[:, 0], pairs[:, 1]
    while True:
        low = np.minimum(labels[i], labels[j])
        spread = labels.copy()
        np.minimum.at(spread, i, low)
        np.minimum.at(spread, j, low)
        spread = spread[spread]
        if np.array_equal(spread, labels):
            return labels
        labels = spread


def glint_groups(points: np.ndarray, params: ClusterParams | None = None, scales: GlintScales | None = None) -> list[np.ndarray]:
    """Every linked group of the points (``(n, 2)`` pixels), isolated points included."""
    params = params or ClusterParams()
    if len(points) < 2:
        return [np.arange(len(points))] if len(points) else []
    tree = cKDTree(points)
    return linked_groups(points, params.link_factor * local_spacing(points, params, scales, tree), tree)


def cluster_glints(
    glints: Sequence[Glint], params: ClusterParams | None = None, scales: GlintScales | None = None
) -> tuple[Cluster, ...]:
    """Clusters of ≥ ``min_glints`` glints, largest first (ties: leftmost first).

    ``scales`` (the optics' expectation for the library on this camera) bound each glint's
    local spacing; without them it is measured from the glints alone.
    """
    return cluster_frame(glints, params, scales)[0]


def cluster_frame(
    glints: Sequence[Glint], params: ClusterParams | None = None, scales: GlintScales | None = None
) -> tuple[tuple[Cluster, ...], tuple[Rejection, ...]]:
    """The clusters to identify (as :func:`cluster_glints`) and the groups this stage rejects.

    A group of two or three glints is too small for a marker (``too-few-glints``: a marker
    mostly hidden, or stray spots together); a cluster whose glints lie closer than the
    optics' resolution threshold (``GlintScales.threshold_px``) cannot hold resolved glints
    (``unresolvable``); a cluster of streaks, smeared by a saccade or a fast marker during the
    exposure, has glints whose positions and sizes cannot be trusted (``motion-blur``). Single
    glints are stray spots, not candidates.
    """
    params = params or ClusterParams()
    points = np.array([g.xy for g in glints], dtype=float).reshape(-1, 2)
    clusters, rejected = [], []
    for group in glint_groups(points, params, scales):
        if len(group) < 2:
            continue
        if len(group) < params.min_glints:
            rejected.append(
                _rejection(points, group, "too-few-glints", f"{len(group)} glints, a marker shows at least {params.min_glints}")
            )
            continue
        streak = float(np.median([glints[i].elongation for i in group]))
        if streak > params.max_streak:
            rejected.append(
                _rejection(points, group, "motion-blur", f"glints smeared {streak:.1f}× longer than wide during the exposure")
            )
            continue
        spacing = float(np.median(cKDTree(points[group]).query(points[group], k=2)[0][:, 1]))
        if scales is not None and spacing < scales.threshold_px:
            detail = f"neighbouring glints {spacing:.2f} px apart, {scales.threshold_px:.2f} px needed to resolve them"
            rejected.append(_rejection(points, group, "unresolvable", detail))
            continue
        clusters.append(as_cluster(points, group))
    return tuple(sorted(clusters, key=lambda c: (-len(c), c.centroid[0]))), tuple(rejected)


def _rejection(points: np.ndarray, members: np.ndarray, reason: str, detail: str) -> Rejection:
    return Rejection.of("clusters", reason, detail, members, points[members])


def as_cluster(points: np.ndarray, members: np.ndarray) -> Cluster:
    """The :class:`Cluster` of ``points[members]`` (``members`` index the frame's glints)."""
    centroid = points[members].mean(axis=0)
    return Cluster(tuple(int(i) for i in members), (float(centroid[0]), float(centroid[1])))
