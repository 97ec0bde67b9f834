"""Known marker poses over time: what a calibration is fitted against.

Two sources, one record (:class:`TruthFrame`, head frame H of ``docs/frames.md``):

- the renderer's ``truth.jsonl`` (``glint-markers simulate``; format ``glintmarkers.sim.truth``),
  matched to the detector's frames by frame index;
- a CSV of known marker poses per time, from a real rig (a world camera and ArUco markers, or
  markers at measured positions; ``docs/calibration.md``), matched by time. Columns, one row per
  marker and time (a header row names them; order is free):

  ============  ========  ======================================================================
  column        required  meaning
  ============  ========  ======================================================================
  time_s        yes*      seconds on the eye camera's clock (*or ``frame``: the frame index)
  marker_id     yes       the library ID of the marker
  yaw_deg       yes       orientation, degrees (``docs/frames.md``)
  pitch_deg     yes
  roll_deg      yes
  distance_m    yes**     marker centre to the eye, metres (**or x_m, y_m, z_m)
  x_m y_m z_m   no        marker centre in H, metres (needed by the model-based calibration)
  gazed         no        1 while the wearer looks at this marker (the gaze calibration's frames)
  ============  ========  ======================================================================

Examples
--------
>>> import io
>>> text = "time_s,marker_id,yaw_deg,pitch_deg,roll_deg,distance_m\\n0.0,0,10,0,0,2.0\\n"
>>> truth = read_truth_csv(io.StringIO(text), "poses.csv")
>>> truth.frames[0].markers[0].distance_m, round(truth.frames[0].markers[0].yaw_pitch_roll_deg[0], 6)
(2.0, 10.0)
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from glintmarkers.errors import FormatError
from glintmarkers.frames import angles_from_rotation, rotation_from_angles

CSV_REQUIRED = ("marker_id", "yaw_deg", "pitch_deg", "roll_deg")


@dataclass(frozen=True)
class MarkerPoseTruth:
    """A marker's known pose: R_HM, its centre in H (metres; ``None`` when only the distance is known)."""

    id: int
    R_HM: np.ndarray = field(repr=False)
    distance_m: float
    position_m: np.ndarray | None = field(default=None, repr=False)

    @property
    def yaw_pitch_roll_deg(self) -> tuple[float, float, float]:
        return angles_from_rotation(self.R_HM)


@dataclass(frozen=True)
class TruthFrame:
    """The known poses at one instant; ``frame`` is the frame index when the source has one.

    ``gazed_id`` is the marker the wearer looks at (``None``: none or unknown);
    ``gaze_dir_head`` the visual axis when the source knows it (the renderer does).
    """

    time_s: float
    markers: dict[int, MarkerPoseTruth]
    frame: int | None = None
    gazed_id: int | None = None
    gaze_dir_head: np.ndarray | None = field(default=None, repr=False)


@dataclass(frozen=True)
class Truth:
    """A truth file: its frames in time order, the source's frame rate when known, and the
    participant (renderer files) for grouping recordings by user."""

    frames: tuple[TruthFrame, ...]
    source: str
    fps: float | None = None
    participant: int | None = None
    scenario: str | None = None

    def at(self, frame: int | None, time_s: float, tolerance_s: float) -> TruthFrame | None:
        """The truth of one detector frame: by frame index when the truth has indices, else the
        nearest time within ``tolerance_s`` (``None`` when nothing matches)."""
        by_frame, times = self._index()
        if by_frame:
            return None if frame is None else by_frame.get(frame)
        i = int(np.searchsorted(times, time_s))
        near = [j for j in (i - 1, i) if 0 <= j < len(times) and abs(times[j] - time_s) <= tolerance_s]
        return None if not near else self.frames[min(near, key=lambda j: abs(times[j] - time_s))]

    def _index(self) -> tuple[dict[int, TruthFrame], np.ndarray]:
        cached = self.__dict__.get("_lookup")
        if cached is None:
            by_frame = {f.frame: f for f in self.frames if f.frame is not None}
            cached = (by_frame if len(by_frame) == len(self.frames) else {}, np.array([f.time_s for f in self.frames]))
            object.__setattr__(self, "_lookup", cached)
        return cached


def read_truth_file(path: str | os.PathLike[str]) -> Truth:
    """Read a truth file: the renderer's ``truth.jsonl`` (by its header) or a CSV of marker poses."""
    path = Path(path)
    if not path.is_file():
        raise FormatError(path, None, "no such file" if not path.exists() else "is not a file")
    if path.suffix.lower() == ".csv":
        with path.open(newline="", encoding="utf-8") as handle:
            return read_truth_csv(handle, path)
    return read_renderer_truth(path)


def read_renderer_truth(path: str | os.PathLike[str]) -> Truth:
    """The renderer's ``truth.jsonl`` as :class:`Truth` (frames matched by index)."""
    from glintmarkers.sim.truth import read_truth

    header, frames = read_truth(path)
    return Truth(
        tuple(_from_frame_truth(f) for f in frames),
        str(path),
        fps=float(header["fps"]) if "fps" in header else None,
        participant=header.get("participant"),
        scenario=header.get("scenario"),
    )


def truth_from_frames(frames: Iterable, source: str = "renderer", fps: float | None = None) -> Truth:
    """:class:`Truth` from in-memory ``glintmarkers.sim.truth.FrameTruth`` records."""
    return Truth(tuple(_from_frame_truth(f) for f in frames), source, fps=fps)


def _from_frame_truth(f) -> TruthFrame:
    markers = {
        m.id: MarkerPoseTruth(m.id, np.array(m.R_HM, dtype=float), float(m.distance_m), np.array(m.position_m, dtype=float))
        for m in f.markers
    }
    return TruthFrame(float(f.time_s), markers, int(f.frame), f.gazed_marker_id, np.array(f.gaze_dir_head, dtype=float))


def read_truth_csv(handle: IO[str], path: str | os.PathLike[str]) -> Truth:
    """A CSV of known marker poses (columns in the module docstring) as :class:`Truth`."""
    reader = csv.DictReader(handle)
    columns = set(reader.fieldnames or ())
    missing = [c for c in CSV_REQUIRED if c not in columns]
    if "time_s" not in columns and "frame" not in columns:
        missing.insert(0, "time_s")
    has_position = {"x_m", "y_m", "z_m"} <= columns
    if "distance_m" not in columns and not has_position:
        missing.append("distance_m")
    if missing:
        raise FormatError(path, missing[0], "missing column (see docs/calibration.md for the columns)")
    by_key: dict[tuple[float, int | None], dict] = {}
    for line, row in enumerate(reader, start=2):
        frame = _cell_int(row, "frame", path, line) if "frame" in columns and row.get("frame") not in ("", None) else None
        time_s = _cell(row, "time_s", path, line) if "time_s" in columns and row.get("time_s") not in ("", None) else None
        if time_s is None and frame is None:
            raise FormatError(path, f"line {line}", "needs time_s or frame")
        marker_id = _cell_int(row, "marker_id", path, line)
        R = rotation_from_angles(*(_cell(row, c, path, line) for c in ("yaw_deg", "pitch_deg", "roll_deg")))
        position = np.array([_cell(row, c, path, line) for c in ("x_m", "y_m", "z_m")]) if has_position else None
        distance = _cell(row, "distance_m", path, line) if "distance_m" in columns else float(np.linalg.norm(position))
        if not distance > 0:
            raise FormatError(path, f"line {line}", f"distance_m must be positive, got {distance}")
        gazed = "gazed" in columns and row.get("gazed", "").strip() in ("1", "true", "True", "yes")
        key = (time_s if time_s is not None else float(frame), frame)
        entry = by_key.setdefault(key, {"markers": {}, "gazed": None})
        if marker_id in entry["markers"]:
            raise FormatError(path, f"line {line}", f"marker {marker_id} appears twice at the same time")
        entry["markers"][marker_id] = MarkerPoseTruth(marker_id, R, distance, position)
        if gazed:
            entry["gazed"] = marker_id
    if not by_key:
        raise FormatError(path, None, "no pose rows")
    frames = [
        TruthFrame(key[0] if key[1] is None else float(key[1]), v["markers"], key[1], v["gazed"]) for key, v in by_key.items()
    ]
    frames.sort(key=lambda f: f.time_s)
    return Truth(tuple(frames), str(path))


def _cell(row: dict, column: str, path, line: int) -> float:
    text = (row.get(column) or "").strip()
    try:
        value = float(text)
    except ValueError:
        raise FormatError(path, f"line {line}", f"{column} must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise FormatError(path, f"line {line}", f"{column} must be finite, got {text!r}")
    return value


def _cell_int(row: dict, column: str, path, line: int) -> int:
    value = _cell(row, column, path, line)
    if value != int(value):
        raise FormatError(path, f"line {line}", f"{column} must be a whole number, got {value:g}")
    return int(value)
