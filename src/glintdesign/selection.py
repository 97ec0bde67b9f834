"""Choosing which layouts of a library a command works on: ``--ids 0-5,9``.

Shared by every fabrication command (export, sheet, housing).

Examples
--------
>>> parse_ids("0-3,9,2")
[0, 1, 2, 3, 9]
>>> from glintmarkers.bundled import open_layouts
>>> [layout.id for layout in select_layouts(open_layouts("paper-3x3"), "0-2,9", "paper-3x3")]
[0, 1, 2, 9]
"""

from __future__ import annotations

import itertools
import re

from glintmarkers.errors import GlintError, UsageError
from glintmarkers.layout import MarkerLayout
from glintmarkers.library import LayoutLibrary


def parse_ids(text: str) -> list[int]:
    """``0-5,9`` → [0, 1, 2, 3, 4, 5, 9]: IDs and inclusive ranges, order kept, repeats dropped.

    Raises
    ------
    UsageError
        For anything but IDs and ranges, or a range that runs backwards.
    """
    ids: list[int] = []
    for item in text.split(","):
        match = re.fullmatch(r"\s*(\d+)(?:\s*-\s*(\d+))?\s*", item)
        if not match:
            raise UsageError(f"--ids: cannot read {item.strip()!r}; give IDs and ranges such as 0-5,9")
        low, high = int(match[1]), int(match[2] or match[1])
        if high < low:
            raise UsageError(f"--ids: range {item.strip()!r} runs backwards")
        ids.extend(range(low, high + 1))
    return list(dict.fromkeys(ids))


def select_layouts(library: LayoutLibrary, ids: str | None, source: str) -> tuple[MarkerLayout, ...]:
    """The layouts of ``library`` named by ``--ids`` (``0-5,9``), or all of them.

    Raises
    ------
    GlintError
        When the library has no layouts, or lacks a requested ID.
    UsageError
        For an unreadable ``--ids``.
    """
    if not len(library):
        raise GlintError(f"{source}: the library has no layouts")
    if ids is None:
        return tuple(library)
    wanted = parse_ids(ids)
    missing = [i for i in wanted if i not in library.ids]
    if missing:
        raise GlintError(f"{source}: no layout with ID {', '.join(map(str, missing))} (IDs: {id_ranges(library.ids)})")
    return tuple(library.get(i) for i in wanted)


def id_ranges(ids: tuple[int, ...]) -> str:
    """Write IDs compactly: (0, 1, 2, 5) → ``'0-2,5'``."""
    ordered = sorted(set(ids))
    consecutive = itertools.groupby(enumerate(ordered), key=lambda pair: pair[1] - pair[0])
    runs = [[value for _, value in run] for _, run in consecutive]
    return ",".join(str(run[0]) if len(run) == 1 else f"{run[0]}-{run[-1]}" for run in runs)
