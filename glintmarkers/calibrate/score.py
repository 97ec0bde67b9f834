"""Scoring reported orientation and distance against the truth, the way the paper scores them.

Orientation: the mean absolute error of yaw, pitch and roll (angles wrapped to (−180°, 180°])
over each user's scored frames, then the mean across users (and its standard deviation across
users, the paper's error bars). Distance: the same for |d − d_true|, and R² of the estimates
against the truth over all scored frames (pooled across users); the paper also plots 10 cm bins
of true distance averaged within and then across participants, given here as
``binned_r2``. Frames where a reported value is ``null`` (not measured) are counted apart as
not reported; a frame scored for one kind is chosen by the protocol
(:meth:`~glintmarkers.calibrate.recordings.Protocol.scored`).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from glintmarkers.calibrate.recordings import Protocol, Recording, scored_samples
from glintmarkers.frames import wrap_degrees


@dataclass
class PoseScore:
    """Per-user errors of reported orientation and distance; :meth:`add` one user's recordings at a time."""

    orientation: dict[str, list[tuple[float, float, float, float]]] = field(default_factory=lambda: defaultdict(list))
    distance: dict[str, list[tuple[float, float]]] = field(default_factory=lambda: defaultdict(list))
    missing: dict[str, int] = field(default_factory=lambda: defaultdict(int))

    def add(self, user: str, recordings: Sequence[Recording], protocol: Protocol = Protocol()) -> None:
        """Score ``user``'s recordings (their results' reported values) under ``protocol``."""
        for s in scored_samples(recordings, protocol, "orientation"):
            ypr = s.marker.yaw_pitch_roll_deg
            if ypr is None:
                self.missing["orientation"] += 1
                continue
            truth = s.truth.yaw_pitch_roll_deg
            errors = np.abs(wrap_degrees(np.subtract(ypr, truth)))
            self.orientation[user].append((s.truth.distance_m, *map(float, errors)))
        for s in scored_samples(recordings, protocol, "distance"):
            if s.marker.distance_m is None:
                self.missing["distance"] += 1
                continue
            self.distance[user].append((s.truth.distance_m, float(s.marker.distance_m)))

    def orientation_mae(self, at_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(mean over users of each user's yaw/pitch/roll MAE, their std across users); ``at_m``
        restricts to frames whose true distance is within 5 cm of it."""
        per_user = []
        for rows in self.orientation.values():
            arr = np.array([r[1:] for r in rows if at_m is None or abs(r[0] - at_m) < 0.05])
            if len(arr):
                per_user.append(arr.mean(axis=0))
        if not per_user:
            return np.full(3, math.nan), np.full(3, math.nan)
        per_user = np.array(per_user)
        return per_user.mean(axis=0), per_user.std(axis=0, ddof=1) if len(per_user) > 1 else np.zeros(3)

    def distance_mae(self, at_m: float | None = None) -> tuple[float, float]:
        """(mean over users of each user's distance MAE in metres, std across users)."""
        per_user = []
        for rows in self.distance.values():
            arr = np.array([abs(est - true) for true, est in rows if at_m is None or abs(true - at_m) < 0.05])
            if len(arr):
                per_user.append(arr.mean())
        if not per_user:
            return math.nan, math.nan
        return float(np.mean(per_user)), float(np.std(per_user, ddof=1)) if len(per_user) > 1 else 0.0

    def r2(self) -> float:
        """R² of estimated against true distance over every scored frame."""
        rows = np.array([r for rows in self.distance.values() for r in rows])
        if len(rows) < 2:
            return math.nan
        true, est = rows[:, 0], rows[:, 1]
        total = float(np.sum((true - true.mean()) ** 2))
        return math.nan if total == 0 else 1.0 - float(np.sum((est - true) ** 2)) / total

    def binned_r2(self, bin_m: float = 0.1) -> float:
        """R² of the paper's plot: 10 cm bins of true distance, averaged within each participant, then across."""
        cells: dict[int, list[tuple[float, float]]] = defaultdict(list)
        for rows in self.distance.values():
            bins: dict[int, list[tuple[float, float]]] = defaultdict(list)
            for true, est in rows:
                bins[int(math.floor(true / bin_m + 1e-9))].append((true, est))
            for key, values in bins.items():
                cells[key].append(tuple(np.mean(np.array(values), axis=0)))
        points = np.array([np.mean(np.array(v), axis=0) for v in cells.values()])
        if len(points) < 2:
            return math.nan
        total = float(np.sum((points[:, 0] - points[:, 0].mean()) ** 2))
        return math.nan if total == 0 else 1.0 - float(np.sum((points[:, 1] - points[:, 0]) ** 2)) / total

    def frames(self) -> tuple[int, int]:
        return sum(len(v) for v in self.orientation.values()), sum(len(v) for v in self.distance.values())

    def to_dict(self) -> dict:
        mae, sd = self.orientation_mae()
        d, dsd = self.distance_mae()
        return {
            "users": len(set(self.orientation) | set(self.distance)),
            "orientation_frames": self.frames()[0],
            "distance_frames": self.frames()[1],
            "not_reported": dict(self.missing),
            "yaw_mae_deg": _f(mae[0]),
            "pitch_mae_deg": _f(mae[1]),
            "roll_mae_deg": _f(mae[2]),
            "orientation_sd_across_users_deg": [_f(v) for v in sd],
            "distance_mae_m": _f(d),
            "distance_sd_across_users_m": _f(dsd),
            "distance_r2": _f(self.r2()),
            "distance_r2_binned": _f(self.binned_r2()),
        }


def score_recordings(users: dict[str, Sequence[Recording]], protocol: Protocol = Protocol()) -> PoseScore:
    """One :class:`PoseScore` over several users' recordings."""
    score = PoseScore()
    for user, recordings in users.items():
        score.add(user, recordings, protocol)
    return score


def _f(value: float) -> float | None:
    return None if not math.isfinite(value) else round(float(value), 4)
