"""Gaze: the pupil centre plus a per-user offset picks the gazed marker; a vote steadies it.

The paper's gaze point is the pupil centre in the eye image plus a calibrated offset (zero until
calibrated); the identified marker whose glint centroid is nearest that point is the gazed one.
:class:`GazeVote` keeps the last ``window`` per-frame answers and reports their majority, ties
broken by the lowest mean reprojection error (the paper's 5-frame vote).

Examples
--------
>>> vote = GazeVote(window=5)
>>> [vote.push(i, e) for i, e in [(3, 0.2), (3, 0.3), (7, 0.1), (7, 0.1), (None, 0.0)]]
[3, 3, 3, 7, 7]
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from glintmarkers.pipeline.results import Pupil


def gaze_point(pupil: Pupil, offset_px: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float] | None:
    """The 2D gaze coordinate in the eye image, ``None`` during a blink or without a pupil."""
    if pupil.blink or pupil.ellipse is None:
        return None
    return (pupil.ellipse.cx + offset_px[0], pupil.ellipse.cy + offset_px[1])


def nearest(centroids: Sequence[tuple[float, float]], point: tuple[float, float] | None) -> int | None:
    """Index of the centroid nearest ``point`` (``None`` without a point or centroids)."""
    if point is None or not centroids:
        return None
    return min(range(len(centroids)), key=lambda i: math.dist(centroids[i], point))


def majority(ids: Sequence[int | None], errors: Sequence[float]) -> int | None:
    """The most frequent non-``None`` ID; ties go to the lowest mean error. ``None`` if all are ``None``."""
    tally: dict[int, list[float]] = {}
    for marker_id, error in zip(ids, errors):
        if marker_id is not None:
            tally.setdefault(marker_id, []).append(error)
    if not tally:
        return None
    return min(tally, key=lambda k: (-len(tally[k]), sum(tally[k]) / len(tally[k])))


def gaze_offset(results: Sequence, target_ids: Sequence[int]) -> tuple[float, float] | None:
    """The per-user gaze offset: the median of (looked-at marker's centroid − pupil centre).

    The paper's gaze calibration: while the user looks at a known marker, the offset between
    where that marker appears in the eye image and the pupil centre. ``results`` are
    :class:`~glintmarkers.pipeline.results.FrameResult` of calibration frames and
    ``target_ids`` the marker looked at in each; frames without the pupil or that marker are
    skipped. ``None`` when no frame qualifies.
    """
    offsets = []
    for result, target in zip(results, target_ids):
        centre = result.pupil.centre
        marker = next((m for m in result.markers if m.id == target), None)
        if centre is None or result.blink or marker is None:
            continue
        offsets.append((marker.centroid[0] - centre[0], marker.centroid[1] - centre[1]))
    if not offsets:
        return None
    dx, dy = np.median(np.asarray(offsets), axis=0)
    return (float(dx), float(dy))


class GazeVote:
    """A sliding majority vote over the last ``window`` frames' gazed IDs."""

    def __init__(self, window: int = 5):
        if window < 1:
            raise ValueError("vote window must be at least 1 frame")
        self._ids: deque[int | None] = deque(maxlen=window)
        self._errors: deque[float] = deque(maxlen=window)

    def push(self, marker_id: int | None, error_px: float) -> int | None:
        """Add this frame's answer (``None``: nothing gazed) and return the current majority."""
        self._ids.append(marker_id)
        self._errors.append(error_px)
        return majority(self._ids, self._errors)

    def reset(self) -> None:
        self._ids.clear()
        self._errors.clear()
