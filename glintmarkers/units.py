"""Lengths with units.

Layouts and fabrication work in millimetres; reported distances are metres. On the command
line every length carries its unit (``15cm``, ``150mm``, ``0.15m``, ``6in``, ``6"``), because a
bare ``15`` could mean 15 mm or 15 cm and a wrong guess cuts a marker ten times too small.

Examples
--------
>>> parse_length("15cm")
150.0
>>> parse_length('2"')
50.8
>>> format_length(150.0)
'150 mm'
"""

from __future__ import annotations

import math
import re

from glintmarkers.errors import UsageError

#: Millimetres per unit, by every spelling accepted.
MM_PER_UNIT: dict[str, float] = {
    "um": 1e-3,
    "µm": 1e-3,
    "mm": 1.0,
    "cm": 10.0,
    "m": 1000.0,
    "in": 25.4,
    "inch": 25.4,
    "inches": 25.4,
    '"': 25.4,
}

_LENGTH_RE = re.compile(r"^\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*([^\d\s.+-][^\s]*)?\s*$")


def parse_length(text: str, *, what: str = "length", allow_zero: bool = False) -> float:
    """Parse a length with a unit and return it in millimetres.

    Parameters
    ----------
    text : str
        A number followed by a unit: ``mm``, ``cm``, ``m``, ``in`` / ``inch`` / ``"`` or ``um``.
    what : str
        The name of the quantity, used in error messages (e.g. ``"--span"``).
    allow_zero : bool
        Accept a zero length (a kerf, a gap or a margin may be zero; a size may not).

    Returns
    -------
    float
        The length in millimetres; always finite, and positive unless ``allow_zero``.

    Raises
    ------
    UsageError
        For a bare number (with a hint; a bare ``0`` is fine when zero is allowed), an unknown
        unit, or a negative, non-finite or (unless allowed) zero length.
    """
    match = _LENGTH_RE.match(text)
    if match is None:
        raise UsageError(f"{what}: cannot read {text!r} as a length; write it with a unit, e.g. 15cm or 150mm")
    number, unit = match.group(1), match.group(2)
    value = float(number)
    if unit is None and allow_zero and value == 0:
        return 0.0
    if unit is None:
        raise UsageError(
            f"{what}: a bare number {text.strip()!r} is ambiguous; give a unit (did you mean {number}mm or {number}cm?)"
        )
    factor = MM_PER_UNIT.get(unit.lower() if unit != "µm" else unit)
    if factor is None:
        known = ", ".join(u for u in MM_PER_UNIT if u not in ("µm", "inches"))
        raise UsageError(f"{what}: unknown unit {unit!r} in {text!r} (known units: {known})")
    millimetres = value * factor
    if not math.isfinite(millimetres) or millimetres < 0 or (millimetres == 0 and not allow_zero):
        rule = "zero or positive" if allow_zero else "positive"
        raise UsageError(f"{what}: a length must be {rule}, got {text.strip()!r}")
    return millimetres + 0.0  # -0.0 → 0.0


_SIZE_RE = re.compile(r"^\s*([0-9.eE+-]+)\s*([^\d\s.x×]*)\s*[x×]\s*([0-9.eE+-]+)\s*([^\d\s.]*)\s*$", re.IGNORECASE)


def parse_size(text: str, *, what: str = "size", bare_unit: str | None = None) -> tuple[float, float]:
    """Parse ``WxH`` with units (``300x200mm``, ``12x12in``, ``22cmx20cm``) into millimetres.

    A unit after the second number alone applies to both. ``bare_unit`` is the unit of a size
    written with no unit at all, for quantities quoted that way by convention (printer beds:
    ``220x220`` is millimetres); without it a bare size is refused, like a bare length.

    Examples
    --------
    >>> parse_size("30x20cm")
    (300.0, 200.0)
    >>> parse_size("220x220", bare_unit="mm")
    (220.0, 220.0)
    """
    match = _SIZE_RE.match(text)
    if match is None:
        raise UsageError(f"{what}: cannot read {text!r} as a size; write WxH with a unit, e.g. 300x200mm")
    first, first_unit, second, second_unit = match.groups()
    second_unit = second_unit or (first_unit if first_unit else bare_unit)
    first_unit = first_unit or second_unit
    if second_unit is None:
        raise UsageError(f"{what}: a bare size {text.strip()!r} is ambiguous; give a unit (did you mean {text.strip()}mm?)")
    return (parse_length(first + first_unit, what=what), parse_length(second + second_unit, what=what))


def format_length(millimetres: float) -> str:
    """Format a length in millimetres for people: ``'150 mm'``, ``'12.5 mm'``."""
    return f"{millimetres:.6g} mm"


def parse_length_range(text: str, *, what: str = "range") -> tuple[float, float]:
    """Parse ``NEAR..FAR`` (each a length with a unit) into millimetres, near ≤ far.

    >>> parse_length_range("2m..4m")
    (2000.0, 4000.0)
    """
    near, sep, far = text.partition("..")
    if not sep:
        raise UsageError(f"{what}: write a range as NEAR..FAR with units, e.g. 2m..4m, got {text!r}")
    low, high = parse_length(near, what=what), parse_length(far, what=what)
    if low > high:
        raise UsageError(f"{what}: the near end {near.strip()} is beyond the far end {far.strip()}")
    return low, high
