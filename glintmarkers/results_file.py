"""Reading results back for analysis: ``read_results(path)`` → rows, or a pandas DataFrame.

Both files ``glint-markers run`` writes read into one table: the JSONL (``--jsonl``, one record
per frame) and the CSV (``--csv``, one row per identified marker per frame). Each row is one
marker in one frame, with the frame's fields repeated; a frame without an identified marker is
one row whose marker fields are empty. The columns are :data:`COLUMNS`, documented in
``docs/formats.md`` ("Results CSV"); empty fields are ``None`` (``NaN``/``<NA>`` in pandas).

Examples
--------
>>> import json, tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "r.jsonl"
>>> record = {"t": 0.5, "frame": 7, "blink": False, "pupil": {"ellipse": None, "confidence": 0.9}, "gaze_point": None,
...           "gazed_id": None, "gazed_id_voted": None, "markers": []}
>>> _ = path.write_text(json.dumps(record) + "\\n")
>>> rows = read_results(path, as_frame=False)
>>> rows[0]["frame"], rows[0]["marker_id"]
(7, None)
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from glintmarkers.errors import FormatError
from glintmarkers.formats import parse_json
from glintmarkers.pipeline.sinks import CSV_COLUMNS

#: The table's columns, in order: the CSV's header.
COLUMNS = CSV_COLUMNS
_INT = ("frame", "gazed_id", "gazed_id_voted", "marker_id", "glints")
_BOOL = ("blink", "gazed")
_STR = ("marker_name", "gazed_reason")


def read_results(path: str | os.PathLike[str], *, as_frame: bool | None = None):
    """The results in ``path`` (``.jsonl``/``.json`` lines or ``.csv``) as one row per marker and frame.

    Parameters
    ----------
    path : path-like
        A file written by ``glint-markers run --jsonl`` or ``--csv`` (or the JSON lines of a
        ``--socket``/LSL stream, saved).
    as_frame : bool or None
        ``True``: a pandas DataFrame (pandas required); ``False``: a list of dicts; ``None``
        (default): a DataFrame when pandas is installed, else the list.

    Raises
    ------
    FormatError
        Naming the file and line of a record that cannot be read.
    """
    source = Path(path)
    if not source.is_file():
        raise FormatError(source, None, "no such file")
    rows = _csv_rows(source) if source.suffix.lower() == ".csv" else _jsonl_rows(source)
    if as_frame is False:
        return rows
    try:
        import pandas as pd
    except ImportError:
        if as_frame:
            raise FormatError(source, None, 'reading into a DataFrame needs pandas: pip install "glintmarkers[pandas]"') from None
        return rows
    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    for column in _INT:
        frame[column] = frame[column].astype("Int64")
    for column in _BOOL:
        frame[column] = frame[column].astype("boolean")
    for column in COLUMNS:
        if column not in _INT + _BOOL + _STR:
            frame[column] = frame[column].astype(float)
    return frame


def _jsonl_rows(path: Path) -> list[dict[str, Any]]:
    rows = []
    with open(path, encoding="utf-8") as handle:
        for number, line in enumerate(handle, 1):
            if not line.strip():
                continue
            record = parse_json(line, path=path, where=f"line {number}")  # bounded: one line, never a RecursionError
            try:
                rows.extend(rows_of_record(record))
            except (KeyError, TypeError, IndexError, AttributeError) as error:
                raise FormatError(path, f"line {number}", f"not a GlintMarkers result record ({error})") from None
    return rows


def rows_of_record(record: dict[str, Any]) -> list[dict[str, Any]]:
    """The table rows of one per-frame JSON record (``FrameResult.to_dict()``)."""
    ellipse = record["pupil"].get("ellipse")
    gaze = record.get("gaze_point")
    head = {
        "t": record["t"],
        "frame": record["frame"],
        "blink": record["blink"],
        "pupil_x": None if ellipse is None else ellipse["centre"][0],
        "pupil_y": None if ellipse is None else ellipse["centre"][1],
        "pupil_confidence": record["pupil"].get("confidence"),
        "gaze_x": None if gaze is None else gaze[0],
        "gaze_y": None if gaze is None else gaze[1],
        "gazed_id": record.get("gazed_id"),
        "gazed_id_voted": record.get("gazed_id_voted"),
        "gazed_reason": record.get("gazed_reason"),
    }
    markers = record.get("markers") or []
    if not markers:
        return [{**head, **dict.fromkeys(COLUMNS[len(head) :])}]
    rows = []
    for m in markers:
        ypr = m.get("yaw_pitch_roll_deg") or (None, None, None)
        pose = m.get("pose")
        rows.append(
            {
                **head,
                "marker_id": m["id"],
                "marker_name": m.get("name"),
                "gazed": m.get("gazed"),
                "glints": len(m.get("glints") or ()),
                "error_px": m.get("error_px"),
                "norm_t_m": None if pose is None else pose.get("norm_t_m"),
                "yaw_deg": ypr[0],
                "pitch_deg": ypr[1],
                "roll_deg": ypr[2],
                "distance_m": m.get("distance_m"),
            }
        )
    return rows


def _csv_rows(path: Path) -> list[dict[str, Any]]:
    with open(path, encoding="utf-8", newline="") as handle:
        reader = csv.DictReader(handle)
        missing = [c for c in COLUMNS if c not in (reader.fieldnames or ())]
        if missing:
            raise FormatError(path, "header", f"not a GlintMarkers results CSV (no column {missing[0]!r})")
        rows = []
        for number, raw in enumerate(reader, 2):
            try:
                rows.append({column: _PARSE.get(column, _float)(raw[column]) for column in COLUMNS})
            except ValueError as error:
                raise FormatError(path, f"line {number}", str(error)) from None
    return rows


def _float(text: str) -> float | None:
    return None if text == "" else float(text)


def _int(text: str) -> int | None:
    return None if text == "" else int(text)


def _bool(text: str) -> bool | None:
    return None if text == "" else bool(int(text))


def _str(text: str) -> str | None:
    return None if text == "" else text


_PARSE: dict[str, Callable[[str], Any]] = {
    **dict.fromkeys(_INT, _int),
    **dict.fromkeys(_BOOL, _bool),
    **dict.fromkeys(_STR, _str),
}
