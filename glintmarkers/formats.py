"""Versioned JSON documents for layouts and layout libraries (see ``docs/formats.md``).

Two document kinds, each tagged with ``format`` and ``version``::

    {"format": "glintmarkers.layout",  "version": 1, "layout": {...}}
    {"format": "glintmarkers.library", "version": 1, "name": "...", "layouts": [{...}, ...]}

Readers accept every version up to :data:`FORMAT_VERSION` and reject newer ones, unknown
fields and wrong types with a :class:`~glintmarkers.errors.FormatError` that names the file,
the field and the problem.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from glintmarkers.errors import FormatError, LayoutError
from glintmarkers.layout import MAX_GRID, MIN_GRID, Corner, MarkerLayout, bit_count, bits_to_code

LAYOUT_FORMAT = "glintmarkers.layout"
LIBRARY_FORMAT = "glintmarkers.library"
FORMAT_VERSION = 1

_LAYOUT_FIELDS = {
    "id", "name", "grid", "pitch_mm", "patch_diameter_mm", "anchor_diameter_mm",
    "anchor_corner", "code", "bits", "min_gap_mm",
}  # fmt: skip
_REQUIRED_LAYOUT_FIELDS = ("grid", "pitch_mm", "patch_diameter_mm", "anchor_diameter_mm")

PathLike = str | os.PathLike[str]


def layout_to_dict(layout: MarkerLayout) -> dict[str, Any]:
    """The JSON object of one layout (the ``layout`` member, or one entry of ``layouts``)."""
    out: dict[str, Any] = {}
    if layout.id is not None:
        out["id"] = layout.id
    out.update(
        name=layout.name,
        grid=layout.grid,
        pitch_mm=layout.pitch,
        patch_diameter_mm=layout.patch_diameter,
        anchor_diameter_mm=layout.anchor_diameter,
        anchor_corner=layout.anchor_corner.value,
        code=layout.code,
        bits=layout.bits_string,
    )
    if layout.min_gap is not None:
        out["min_gap_mm"] = layout.min_gap
    return out


def layout_from_dict(obj: Any, *, path: PathLike | None = None, where: str = "layout") -> MarkerLayout:
    """Build a validated :class:`MarkerLayout` from its JSON object.

    ``where`` is the dotted path of ``obj`` inside its document, used in error messages.
    """
    if not isinstance(obj, dict):
        raise FormatError(path, where, f"must be an object, got {_json_type(obj)}")
    unknown = sorted(set(obj) - _LAYOUT_FIELDS)
    if unknown:
        raise FormatError(path, f"{where}.{unknown[0]}", f"unknown field (known: {', '.join(sorted(_LAYOUT_FIELDS))})")
    for key in _REQUIRED_LAYOUT_FIELDS:
        if key not in obj:
            raise FormatError(path, f"{where}.{key}", "missing")
    grid = _integer(obj, "grid", path, where)
    code = _code(obj, grid, path, where)
    corner = obj.get("anchor_corner", Corner.TOP_RIGHT.value)
    if not isinstance(corner, str) or corner not in {c.value for c in Corner}:
        raise FormatError(path, f"{where}.anchor_corner", f"must be one of {', '.join(c.value for c in Corner)}, got {corner!r}")
    name = obj.get("name", "")
    if not isinstance(name, str):
        raise FormatError(path, f"{where}.name", f"must be a string, got {_json_type(name)}")
    try:
        return MarkerLayout(
            grid=grid,
            pitch=_length(obj, "pitch_mm", path, where),
            patch_diameter=_length(obj, "patch_diameter_mm", path, where),
            anchor_diameter=_length(obj, "anchor_diameter_mm", path, where),
            code=code,
            anchor_corner=Corner(corner),
            name=name,
            id=_integer(obj, "id", path, where) if "id" in obj else None,
            min_gap=_length(obj, "min_gap_mm", path, where, allow_zero=True) if "min_gap_mm" in obj else None,
        )
    except LayoutError as error:
        raise FormatError(path, where, str(error)) from None


def layout_document(layout: MarkerLayout) -> dict[str, Any]:
    """The complete layout document."""
    return {"format": LAYOUT_FORMAT, "version": FORMAT_VERSION, "layout": layout_to_dict(layout)}


def dumps(document: dict[str, Any]) -> str:
    """Serialise a document the way every file is written: 2-space indent, UTF-8, final newline."""
    return json.dumps(document, indent=2, ensure_ascii=False) + "\n"


def read_document(path: PathLike) -> dict[str, Any]:
    """Read a JSON file and check its ``format``/``version`` header; returns the parsed object."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FormatError(path, None, "no such file") from None
    except IsADirectoryError:
        raise FormatError(path, None, "is a folder, not a JSON file") from None
    except UnicodeDecodeError:
        raise FormatError(path, None, "is not UTF-8 text (is it a JSON file?)") from None
    except OSError as error:
        raise FormatError(path, None, f"cannot be read: {error.strerror or error}") from None
    return parse_document(text, path=path)


def parse_document(text: str, *, path: PathLike | None = None) -> dict[str, Any]:
    """Parse JSON text and check the header; see :func:`read_document`."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as error:
        raise FormatError(path, None, f"not valid JSON ({error.msg} at line {error.lineno}, column {error.colno})") from None
    if not isinstance(doc, dict):
        raise FormatError(path, None, f"must hold a JSON object, got {_json_type(doc)}")
    kind = doc.get("format")
    if kind not in (LAYOUT_FORMAT, LIBRARY_FORMAT):
        raise FormatError(path, "format", f"must be {LAYOUT_FORMAT!r} or {LIBRARY_FORMAT!r}, got {kind!r}")
    version = doc.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise FormatError(path, "version", f"must be a whole number ≥ 1, got {version!r}")
    if version > FORMAT_VERSION:
        raise FormatError(
            path,
            "version",
            f"{kind} version {version} is newer than this toolkit reads (≤ {FORMAT_VERSION}); upgrade glintmarkers",
        )
    return doc


def read_layout(path: PathLike) -> MarkerLayout:
    """Read a layout document (``glintmarkers.layout``)."""
    doc = read_document(path)
    if doc["format"] != LAYOUT_FORMAT:
        raise FormatError(path, "format", f"expected a layout ({LAYOUT_FORMAT!r}), got a library; use a library command")
    _no_unknown(doc, {"format", "version", "layout"}, path)
    if "layout" not in doc:
        raise FormatError(path, "layout", "missing")
    return layout_from_dict(doc["layout"], path=path)


def _no_unknown(doc: dict[str, Any], known: set[str], path: PathLike | None) -> None:
    unknown = sorted(set(doc) - known)
    if unknown:
        raise FormatError(path, unknown[0], f"unknown field (known: {', '.join(sorted(known))})")


def _json_type(value: Any) -> str:
    return {dict: "an object", list: "an array", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(value), "a number"
    )


def _integer(obj: dict[str, Any], key: str, path: PathLike | None, where: str) -> int:
    value = obj[key]
    if isinstance(value, bool) or not isinstance(value, int):
        raise FormatError(path, f"{where}.{key}", f"must be a whole number, got {value!r}")
    return value


def _length(obj: dict[str, Any], key: str, path: PathLike | None, where: str, *, allow_zero: bool = False) -> float:
    value = obj[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise FormatError(path, f"{where}.{key}", f"must be a number of millimetres, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        raise FormatError(path, f"{where}.{key}", f"must be positive, got {value!r}")
    return float(value)


def _code(obj: dict[str, Any], grid: int, path: PathLike | None, where: str) -> int:
    code = _integer(obj, "code", path, where) if "code" in obj else None
    bits = obj.get("bits")
    if bits is None:
        return 0 if code is None else code
    if not isinstance(bits, str):
        raise FormatError(path, f"{where}.bits", f"must be a string of 0s and 1s, got {_json_type(bits)}")
    if MIN_GRID <= grid <= MAX_GRID and len(bits) != bit_count(grid):
        raise FormatError(path, f"{where}.bits", f"a {grid}×{grid} grid has {bit_count(grid)} ID bits, got {len(bits)}")
    try:
        from_bits = bits_to_code(bits) if bits else 0
    except LayoutError as error:
        raise FormatError(path, f"{where}.bits", str(error)) from None
    if code is not None and code != from_bits:
        raise FormatError(path, f"{where}.bits", f"{bits!r} is code {from_bits}, but code is {code}")
    return from_bits
