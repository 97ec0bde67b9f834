"""Group glints into marker candidates with DBSCAN, using a radius measured from the glints.

A marker's glint spacing scales with 1/distance (3× between 2 and 4 m), so no fixed radius
works. Within a marker nearly every glint has a neighbour one cell away, while markers are
several cells apart; the median nearest-neighbour distance of the frame's glints is therefore
the cell spacing of the markers in view, and ``eps = eps_factor ×`` that spacing joins a
marker's glints (corner-only rows two cells apart included) without bridging to the next
marker. Clusters of at least ``min_glints`` (4: the corners) become candidates.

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
from sklearn.cluster import DBSCAN

from glintmarkers.params import Params, setting
from glintmarkers.pipeline.results import Cluster, Glint


@dataclass(frozen=True)
class ClusterParams(Params):
    """Settings of the clustering stage (pixels)."""

    title: ClassVar[str] = "The clustering stage (`glintmarkers.pipeline.clusters`)."

    eps_factor: float = setting(
        2.5,
        "cell spacings",
        "DBSCAN radius over the median nearest-neighbour distance: joins a marker's glints (corner-only rows "
        "two cells apart included) without bridging to the next marker.",
    )
    min_eps: float = setting(4.0, "px", "Smallest radius, for glints that nearly touch.")
    max_eps: float = setting(80.0, "px", "Largest radius, for a few sparse glints whose median spacing says little.")
    min_glints: int = setting(4, "", "Smallest cluster that can be a marker: its four corners.")


def cluster_radius(points: np.ndarray, params: ClusterParams) -> float:
    """DBSCAN's ``eps`` for these points: ``eps_factor`` × the median nearest-neighbour distance."""
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    np.fill_diagonal(d, np.inf)
    spacing = float(np.median(d.min(axis=1)))
    return float(np.clip(params.eps_factor * spacing, params.min_eps, params.max_eps))


def cluster_glints(glints: Sequence[Glint], params: ClusterParams | None = None) -> tuple[Cluster, ...]:
    """Clusters of ≥ ``min_glints`` glints, largest first (ties: leftmost first)."""
    params = params or ClusterParams()
    if len(glints) < params.min_glints:
        return ()
    points = np.array([g.xy for g in glints], dtype=float)
    eps = cluster_radius(points, params)
    labels = DBSCAN(eps=eps, min_samples=1).fit_predict(points)
    clusters = []
    for label in np.unique(labels):
        members = np.flatnonzero(labels == label)
        if len(members) < params.min_glints:
            continue
        centroid = points[members].mean(axis=0)
        radius = float(np.linalg.norm(points[members] - centroid, axis=1).max())
        clusters.append(Cluster(tuple(int(i) for i in members), (float(centroid[0]), float(centroid[1])), radius))
    return tuple(sorted(clusters, key=lambda c: (-len(c), c.centroid[0])))
