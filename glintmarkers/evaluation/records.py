"""The detector's per-frame output as scoring reads it: from ``results.jsonl`` or from a live result.

Scoring never sees a :class:`~glintmarkers.pipeline.results.FrameResult` directly: it reads the
same JSON document that ``glint-markers run --jsonl`` writes (``FrameResult.to_dict()``), so
``glint-markers score`` on files and the evaluation's own scoring run the same code on the same
numbers. :func:`read_frame_records` reads a file; :meth:`FrameRecord.from_dict` one line.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from glintmarkers.errors import FormatError


@dataclass(frozen=True)
class MarkerRecord:
    """One reported marker: identity, where it is, its raw pose and (when calibrated) orientation and distance."""

    id: int
    gazed: bool
    centroid: tuple[float, float]
    glints: tuple[tuple[float, float], ...]
    error_px: float
    rotation: tuple[tuple[float, float, float], ...] | None
    translation_m: tuple[float, float, float] | None
    yaw_pitch_roll_deg: tuple[float, float, float] | None
    distance_m: float | None

    @property
    def norm_t(self) -> float | None:
        return None if self.translation_m is None else math.sqrt(sum(v * v for v in self.translation_m))


@dataclass(frozen=True)
class FrameRecord:
    """One frame of detector output (see ``FrameResult.to_dict``)."""

    frame: int
    t: float
    blink: bool
    pupil_centre: tuple[float, float] | None
    gazed_id: int | None
    gazed_id_voted: int | None
    markers: tuple[MarkerRecord, ...]
    glint_count: int = 0

    @property
    def gazed_error_px(self) -> float:
        """The gazed marker's reprojection error (0 when none is gazed): the vote's tie-breaker."""
        return next((m.error_px for m in self.markers if m.gazed), 0.0)

    def marker(self, marker_id: int) -> MarkerRecord | None:
        return next((m for m in self.markers if m.id == marker_id), None)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FrameRecord:
        """Parse one ``FrameResult.to_dict()`` document (KeyError/TypeError/ValueError when malformed)."""
        ellipse = (d.get("pupil") or {}).get("ellipse")
        centre = None if not ellipse else _pair(ellipse["centre"])
        return cls(
            frame=int(d["frame"]),
            t=float(d["t"]),
            blink=bool(d["blink"]),
            pupil_centre=centre,
            gazed_id=_optional_int(d.get("gazed_id")),
            gazed_id_voted=_optional_int(d.get("gazed_id_voted")),
            markers=tuple(_marker(m) for m in d.get("markers", [])),
            glint_count=int(d.get("glint_count", 0)),
        )


def _marker(m: dict[str, Any]) -> MarkerRecord:
    pose = m.get("pose")
    ypr = m.get("yaw_pitch_roll_deg")
    distance = m.get("distance_m")
    return MarkerRecord(
        id=int(m["id"]),
        gazed=bool(m.get("gazed", False)),
        centroid=_pair(m["centroid"]),
        glints=tuple(_pair(g) for g in m.get("glints", [])),
        error_px=float(m["error_px"]) if m.get("error_px") is not None else math.inf,
        rotation=None if not pose else tuple(tuple(float(v) for v in row) for row in pose["rotation"]),
        translation_m=None if not pose else tuple(float(v) for v in pose["translation_m"]),
        yaw_pitch_roll_deg=None if ypr is None else tuple(float(v) for v in ypr),
        distance_m=None if distance is None else float(distance),
    )


def _pair(value) -> tuple[float, float]:
    x, y = value
    return (float(x), float(y))


def _optional_int(value) -> int | None:
    return None if value is None else int(value)


def read_frame_records(path: str | os.PathLike[str]) -> list[FrameRecord]:
    """Read a ``results.jsonl`` (one ``FrameResult.to_dict()`` per line) as :class:`FrameRecord` s."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise FormatError(path, None, "no such file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise FormatError(path, None, f"cannot read as text ({error.__class__.__name__})") from None
    records = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            records.append(FrameRecord.from_dict(json.loads(line)))
        except json.JSONDecodeError:
            raise FormatError(path, f"line {number}", "not JSON") from None
        except (KeyError, TypeError, ValueError) as error:
            raise FormatError(
                path, f"line {number}", f"not a glint-markers result ({error.__class__.__name__}: {error})"
            ) from None
    if not records:
        raise FormatError(path, None, "no results in the file")
    return records
