"""Versioned JSON documents for layouts and layout libraries (see ``docs/formats.md``).

Two document kinds, each tagged with ``format`` and ``version``::

    {"format": "glintmarkers.layout",  "version": 1, "layout": {...}}
    {"format": "glintmarkers.library", "version": 2, "name": "...", "dictionaries": [{...}], "layouts": [{...}, ...]}

Readers accept every version up to the one they know (:data:`VERSIONS`) and reject newer ones,
unknown fields and wrong types with a :class:`~glintmarkers.errors.FormatError` that names the
file, the field and the problem. Library version 2 adds declared marker dictionaries
(:mod:`glintmarkers.dictionary`); a library without one is still written as version 1.

Every JSON file the toolkit reads goes through :func:`parse_json` or :func:`read_json_file`,
which bound what a file may ask of the reader: at most :data:`MAX_DOCUMENT_BYTES` and
:data:`MAX_JSON_DEPTH` levels of nesting, so a hostile or broken file is a one-line error, never
a recursion error or an exhausted memory.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

import numpy as np

from glintmarkers.dictionary import MAX_CODES, MarkerDictionary
from glintmarkers.errors import FormatError, LayoutError
from glintmarkers.layout import MAX_GRID, MIN_GRID, Corner, MarkerLayout, bit_count, bits_to_code

LAYOUT_FORMAT = "glintmarkers.layout"
LIBRARY_FORMAT = "glintmarkers.library"
LAYOUT_VERSION = 1
#: Library version 2 adds ``dictionaries``; a library without them is written as version 1.
LIBRARY_VERSION = 2
#: The newest version of each document kind this toolkit reads.
VERSIONS = {LAYOUT_FORMAT: LAYOUT_VERSION, LIBRARY_FORMAT: LIBRARY_VERSION}
#: The largest JSON file any reader accepts (a library of the most layouts is about 20 MB).
MAX_DOCUMENT_BYTES = 64 * 1024 * 1024
#: The deepest nesting of arrays and objects any reader accepts (the toolkit's files use ≤ 6).
MAX_JSON_DEPTH = 64

_DICTIONARY_FIELDS = {
    "name", "grid", "anchor_corner", "codes", "min_distance", "rotation_aware", "constant_weight", "provenance",
}  # fmt: skip
_REQUIRED_DICTIONARY_FIELDS = ("grid", "codes", "min_distance", "rotation_aware", "constant_weight")

_LAYOUT_FIELDS = {
    "id", "name", "grid", "pitch_mm", "patch_diameter_mm", "anchor_diameter_mm",
    "anchor_corner", "code", "bits", "min_gap_mm",
}  # fmt: skip
_REQUIRED_LAYOUT_FIELDS = ("grid", "pitch_mm", "patch_diameter_mm", "anchor_diameter_mm")
_CORNERS = {corner.value: corner for corner in Corner}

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
    _check_fields(obj, _LAYOUT_FIELDS, _REQUIRED_LAYOUT_FIELDS, path, where)
    grid = _integer(obj, "grid", path, where)
    code = _code(obj, grid, path, where)
    corner = _corner(obj, path, where)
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
            anchor_corner=corner,
            name=name,
            id=_integer(obj, "id", path, where) if "id" in obj else None,
            min_gap=_length(obj, "min_gap_mm", path, where, allow_zero=True) if "min_gap_mm" in obj else None,
        )
    except LayoutError as error:
        raise FormatError(path, where, str(error)) from None


def layout_document(layout: MarkerLayout) -> dict[str, Any]:
    """The complete layout document."""
    return {"format": LAYOUT_FORMAT, "version": LAYOUT_VERSION, "layout": layout_to_dict(layout)}


def dictionary_to_dict(dictionary: MarkerDictionary) -> dict[str, Any]:
    """The JSON object of one marker dictionary (an entry of a library's ``dictionaries``)."""
    return {
        "name": dictionary.name,
        "grid": dictionary.grid,
        "anchor_corner": dictionary.anchor_corner.value,
        "codes": list(dictionary.codes),
        "min_distance": dictionary.min_distance,
        "rotation_aware": dictionary.rotation_aware,
        "constant_weight": dictionary.constant_weight,
        "provenance": dictionary.provenance,
    }


def dictionary_from_dict(obj: Any, *, path: PathLike | None = None, where: str = "dictionary") -> MarkerDictionary:
    """Build a validated :class:`MarkerDictionary` from its JSON object; its declared numbers are recomputed."""
    _check_fields(obj, _DICTIONARY_FIELDS, _REQUIRED_DICTIONARY_FIELDS, path, where)
    grid = _integer(obj, "grid", path, where)
    codes = obj["codes"]
    if not isinstance(codes, list) or not codes:
        raise FormatError(path, f"{where}.codes", "must be a non-empty array of codes")
    if len(codes) > MAX_CODES:
        raise FormatError(path, f"{where}.codes", f"holds {len(codes)} codes; at most {MAX_CODES} are supported")
    for index, code in enumerate(codes):
        if isinstance(code, bool) or not isinstance(code, int):
            raise FormatError(path, f"{where}.codes[{index}]", f"must be a whole number, got {_json_type(code)}")
    for key, kinds in (("min_distance", (int, type(None))), ("constant_weight", (int, type(None))), ("rotation_aware", (bool,))):
        value = obj[key]
        if not isinstance(value, kinds) or (bool not in kinds and isinstance(value, bool)):
            wanted = "true or false" if bool in kinds else "a whole number or null"
            raise FormatError(path, f"{where}.{key}", f"must be {wanted}, got {_json_type(value)}")
    corner = _corner(obj, path, where)
    for key in ("name", "provenance"):
        if not isinstance(obj.get(key, ""), str):
            raise FormatError(path, f"{where}.{key}", f"must be a string, got {_json_type(obj[key])}")
    try:
        return MarkerDictionary(
            grid=grid,
            codes=tuple(codes),
            min_distance=obj["min_distance"],
            rotation_aware=obj["rotation_aware"],
            constant_weight=obj["constant_weight"],
            anchor_corner=corner,
            name=obj.get("name", ""),
            provenance=obj.get("provenance", ""),
        )
    except LayoutError as error:
        raise FormatError(path, where, str(error)) from None


def dumps(document: dict[str, Any]) -> str:
    """Serialise a document the way every file is written: 2-space indent, UTF-8, final newline."""
    return json.dumps(document, indent=2, ensure_ascii=False) + "\n"


def read_document(path: PathLike) -> dict[str, Any]:
    """Read a JSON file and check its ``format``/``version`` header; returns the parsed object."""
    return check_header(read_json_file(path), path=path)


def parse_document(text: str, *, path: PathLike | None = None) -> dict[str, Any]:
    """Parse JSON text and check the header; see :func:`read_document`."""
    return check_header(parse_json(text, path=path), path=path)


def check_header(doc: Any, *, path: PathLike | None = None) -> dict[str, Any]:
    """Check that ``doc`` is a layout or library document of a version this toolkit reads."""
    if not isinstance(doc, dict):
        raise FormatError(path, None, f"must hold a JSON object, got {_json_type(doc)}")
    kind = doc.get("format")
    if kind not in VERSIONS:
        raise FormatError(path, "format", f"must be {LAYOUT_FORMAT!r} or {LIBRARY_FORMAT!r}, got {_short(kind)}")
    version = doc.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise FormatError(path, "version", f"must be a whole number ≥ 1, got {_short(version)}")
    if version > VERSIONS[kind]:
        raise FormatError(
            path,
            "version",
            f"{kind} version {version} is newer than this toolkit reads (≤ {VERSIONS[kind]}); upgrade glintmarkers",
        )
    return doc


def read_json_file(path: PathLike, *, max_bytes: int = MAX_DOCUMENT_BYTES) -> Any:
    """Read and parse a UTF-8 JSON file within the limits; every problem is a one-line :class:`FormatError`."""
    return parse_json(read_text_file(path, max_bytes=max_bytes), path=path)


def read_text_file(path: PathLike, *, max_bytes: int = MAX_DOCUMENT_BYTES) -> str:
    """A UTF-8 text file of at most ``max_bytes``; a missing, unreadable, binary or too large file is a :class:`FormatError`."""
    try:
        with open(path, "rb") as handle:
            data = handle.read(max_bytes + 1)
    except FileNotFoundError:
        raise FormatError(path, None, "no such file") from None
    except IsADirectoryError:
        raise FormatError(path, None, "is a folder, not a file") from None
    except OSError as error:
        raise FormatError(path, None, f"cannot be read: {error.strerror or error}") from None
    if len(data) > max_bytes:
        raise FormatError(path, None, f"is larger than {max_bytes // (1024 * 1024)} MB, the most this toolkit reads")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise FormatError(path, None, "is not UTF-8 text (is it a JSON file?)") from None


def parse_json(text: str, *, path: PathLike | None = None, where: str | None = None) -> Any:
    """Parse JSON text, refusing nesting deeper than :data:`MAX_JSON_DEPTH` before the parser sees it.

    ``where`` names the part of the file (``"line 3"`` of a JSON Lines file) in messages.
    """
    depth = json_depth(text)
    if depth > MAX_JSON_DEPTH:
        raise FormatError(path, where, f"nests arrays or objects {depth} deep; at most {MAX_JSON_DEPTH} levels are read")
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise FormatError(path, where, f"not valid JSON ({error.msg} at line {error.lineno}, column {error.colno})") from None
    except (ValueError, RecursionError) as error:  # a number of more than 4300 digits, say
        raise FormatError(path, where, f"not valid JSON ({str(error).split(';')[0]})") from None


_KIND = np.zeros(256, np.int8)  # 1 opens, -1 closes, 2 is a quote
_KIND[[ord("["), ord("{")]], _KIND[[ord("]"), ord("}")]], _KIND[ord('"')] = 1, -1, 2


def json_depth(text: str) -> int:
    """How deeply the arrays and objects of JSON ``text`` nest (brackets inside strings ignored).

    Escaped backslashes and quotes are removed first (pairs of backslashes left to right, as a
    JSON reader takes them), so the quotes left delimit strings; the brackets between an odd and
    an even quote are inside one. Vectorised over the few significant characters: a 14 MB
    library is measured in about a tenth of a second.

    >>> json_depth('{"a": [1, {"b": "[[[\\\\"}]}')
    3
    """
    plain = text.replace("\\\\", "").replace('\\"', "")
    kinds = _KIND[np.frombuffer(plain.encode("utf-8", "replace"), np.uint8)]
    kinds = kinds[kinds != 0]
    outside = np.cumsum(kinds == 2) % 2 == 0
    steps = np.where(outside & (kinds != 2), kinds, 0).astype(np.int32)
    return int(np.cumsum(steps).max(initial=0))


def _short(value: Any) -> str:
    """A value for a message: its repr, cut to 40 characters."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def read_layout(path: PathLike) -> MarkerLayout:
    """Read a layout document (``glintmarkers.layout``)."""
    doc = read_document(path)
    if doc["format"] != LAYOUT_FORMAT:
        raise FormatError(path, "format", f"expected a layout ({LAYOUT_FORMAT!r}), got a library; use a library command")
    _no_unknown(doc, {"format", "version", "layout"}, path)
    if "layout" not in doc:
        raise FormatError(path, "layout", "missing")
    return layout_from_dict(doc["layout"], path=path)


def _check_fields(obj: Any, known: set[str], required: tuple[str, ...], path: PathLike | None, where: str) -> None:
    """``obj`` is an object with no unknown field and every required one."""
    if not isinstance(obj, dict):
        raise FormatError(path, where, f"must be an object, got {_json_type(obj)}")
    unknown = sorted(set(obj) - known)
    if unknown:
        raise FormatError(path, f"{where}.{unknown[0]}", f"unknown field (known: {', '.join(sorted(known))})")
    for key in required:
        if key not in obj:
            raise FormatError(path, f"{where}.{key}", "missing")


def _corner(obj: dict[str, Any], path: PathLike | None, where: str) -> Corner:
    corner = obj.get("anchor_corner", Corner.TOP_RIGHT.value)
    if not isinstance(corner, str) or corner not in _CORNERS:
        raise FormatError(path, f"{where}.anchor_corner", f"must be one of {', '.join(_CORNERS)}, got {_short(corner)}")
    return _CORNERS[corner]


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
