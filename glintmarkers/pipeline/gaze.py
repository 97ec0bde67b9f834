"""Gaze: the candidate cluster nearest the gaze point is the gazed object; a vote steadies it.

The paper's gaze point is the pupil centre in the eye image plus a calibrated offset (zero until
calibrated), and "the cluster whose centroid is nearest the gaze coordinate supplies the
gazed-object identifier". Every candidate cluster competes, identified or not: when the nearest
one carries no ID the answer is *unknown* (``gazed_id`` ``None``, reason ``"unidentified"``),
never the next identified marker, which is another object. A cluster farther than the gaze
tolerance from the gaze point is not looked at (reason ``"no-candidate"``: the wearer looks
between or beside the markers).

:class:`GazeVote` keeps the last ``window`` answers and reports their majority (the paper's
5-frame vote). An unknown answer is a vote, for "no ID"; only a blink abstains. A tie between
an ID and "no ID" gives no ID, a tie between IDs goes to the lowest mean reprojection error.

Examples
--------
>>> vote = GazeVote(window=5)
>>> [vote.push(i, e) for i, e in [(3, 0.2), (3, 0.3), (7, 0.1), (7, 0.1), (None, 0.0)]]
[3, 3, 3, 7, 7]
>>> [vote.push(i, e) for i, e in [(UNKNOWN, 0.0), (UNKNOWN, 0.0), (UNKNOWN, 0.0)]]
[7, None, None]
>>> choose_gazed((100.0, 100.0), [Candidate((110.0, 100.0), None), Candidate((130.0, 100.0), 3)], 50.0)
GazeChoice(candidate=0, gazed_id=None, reason='unidentified')
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from glintmarkers.params import Params, setting
from glintmarkers.pipeline.results import Pupil

#: Why a frame has no gazed ID (``FrameResult.gazed_reason``).
BLINK = "blink"
NO_CANDIDATE = "no-candidate"
UNIDENTIFIED = "unidentified"


class _Unknown:
    """The vote of a frame whose gazed cluster has no ID (or that looks at no cluster)."""

    def __repr__(self) -> str:
        return "UNKNOWN"


UNKNOWN = _Unknown()


@dataclass(frozen=True)
class GazeParams(Params):
    """Settings of the gaze stage."""

    title: ClassVar[str] = "The gaze stage (`glintmarkers.pipeline.gaze`)."

    tolerance: float = setting(
        0.035,
        "focal lengths",
        "A candidate cluster is gazed only when its centroid lies this close to the gaze point, as a fraction of the "
        "camera's focal length in pixels: 116 px on the paper's 4K camera (f 3300 px), about 8° of gaze. Uncalibrated "
        "Study 2 targets sit 55–77 px from the gaze point; Study 3's board, 10° away, 130 px (simulator).",
    )


def gaze_point(pupil: Pupil, offset_px: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float] | None:
    """The 2D gaze coordinate in the eye image, ``None`` during a blink or without a pupil."""
    if pupil.blink or pupil.ellipse is None:
        return None
    return (pupil.ellipse.cx + offset_px[0], pupil.ellipse.cy + offset_px[1])


@dataclass(frozen=True)
class Candidate:
    """A candidate cluster as the gaze stage sees it: its centroid (px) and its ID, if it got one."""

    centroid: tuple[float, float]
    marker_id: int | None
    error_px: float = 0.0


@dataclass(frozen=True)
class GazeChoice:
    """The gazed candidate (an index, or ``None``), its ID, and why there is no ID when there is none."""

    candidate: int | None
    gazed_id: int | None
    reason: str | None


def choose_gazed(point: tuple[float, float] | None, candidates: Sequence[Candidate], tolerance_px: float) -> GazeChoice:
    """The candidate whose centroid is nearest ``point``, if within ``tolerance_px``.

    Reasons for no ID: :data:`BLINK` (no gaze point), :data:`NO_CANDIDATE` (no cluster within
    the tolerance), :data:`UNIDENTIFIED` (the nearest cluster has no ID).
    """
    if point is None:
        return GazeChoice(None, None, BLINK)
    index = nearest([c.centroid for c in candidates], point)
    if index is None or not math.dist(candidates[index].centroid, point) <= tolerance_px:
        return GazeChoice(None, None, NO_CANDIDATE)
    marker_id = candidates[index].marker_id
    return GazeChoice(index, marker_id, None if marker_id is not None else UNIDENTIFIED)


def nearest(centroids: Sequence[tuple[float, float]], point: tuple[float, float] | None) -> int | None:
    """Index of the centroid nearest ``point`` (``None`` without a point or centroids)."""
    if point is None or not centroids:
        return None
    return min(range(len(centroids)), key=lambda i: math.dist(centroids[i], point))


def vote_of(gazed_id: int | None, reason: str | None) -> int | _Unknown | None:
    """A frame's vote: its gazed ID, :data:`UNKNOWN` when it has none, ``None`` (abstain) in a blink."""
    if gazed_id is not None:
        return gazed_id
    return None if reason == BLINK else UNKNOWN


def majority(ids: Sequence[int | _Unknown | None], errors: Sequence[float]) -> int | None:
    """The winning vote: an ID, or ``None`` when "no ID" wins, ties with an ID, or nobody voted.

    ``ids`` holds IDs, :data:`UNKNOWN` (a vote for no ID) and ``None`` (abstentions: blinks).
    Ties between IDs go to the lowest mean error.
    """
    tally: dict[int, list[float]] = {}
    unknown = 0
    for marker_id, error in zip(ids, errors):
        if marker_id is UNKNOWN:
            unknown += 1
        elif marker_id is not None:
            tally.setdefault(marker_id, []).append(error)  # type: ignore[arg-type]
    if not tally:
        return None
    best = min(tally, key=lambda k: (-len(tally[k]), sum(tally[k]) / len(tally[k])))
    return None if unknown >= len(tally[best]) else best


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
    """A sliding majority vote over the last ``window`` frames' answers (see :func:`majority`)."""

    def __init__(self, window: int = 5):
        if window < 1:
            raise ValueError("vote window must be at least 1 frame")
        self._ids: deque[int | _Unknown | None] = deque(maxlen=window)
        self._errors: deque[float] = deque(maxlen=window)

    def push(self, vote: int | _Unknown | None, error_px: float) -> int | None:
        """Add this frame's vote (an ID, :data:`UNKNOWN`, or ``None`` to abstain) and return the majority."""
        self._ids.append(vote)
        self._errors.append(error_px)
        return majority(self._ids, self._errors)

    def reset(self) -> None:
        self._ids.clear()
        self._errors.clear()
