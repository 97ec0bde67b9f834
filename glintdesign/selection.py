"""What a fabrication or check command works on: its input's layouts, and ``--ids 0-5,9``.

Shared by export, sheet, housing and check. A single layout file is taken as read, with its
own ID or none (a library would give it one; :meth:`LayoutLibrary.of_layout` gives it 0, which
would then be printed and debossed as if it were a library ID).

Examples
--------
>>> parse_ids("0-3,9,2")
[0, 1, 2, 3, 9]
>>> markers = layouts_of("paper-3x3")
>>> markers.name, len(markers)
('paper-3x3', 32)
>>> [layout.id for layout in select_layouts(markers, "0-2,9", "paper-3x3")]
[0, 1, 2, 9]
"""

from __future__ import annotations

import itertools
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass

from glintdesign.errors import ParameterError
from glintmarkers.errors import GlintError
from glintmarkers.layout import MAX_ID, MarkerLayout
from glintmarkers.library import MAX_LAYOUTS, LayoutLibrary


@dataclass(frozen=True)
class Markers:
    """The layouts of a command's input, in file order, and the input's name.

    Iterates and measures like a :class:`~glintmarkers.library.LayoutLibrary` (``name``,
    ``layouts``, ``len``, iteration), but its one layout may have no ID.
    """

    name: str
    layouts: tuple[MarkerLayout, ...]

    def __len__(self) -> int:
        return len(self.layouts)

    def __iter__(self) -> Iterator[MarkerLayout]:
        return iter(self.layouts)


def layouts_of(source: str | os.PathLike[str]) -> Markers:
    """Read a layout file (its layout as read), a library file or a bundled library (its layouts).

    Raises
    ------
    GlintError
        When ``source`` is neither a file nor a bundled name (:class:`~glintmarkers.errors.FormatError`
        naming the file and field when the file is malformed).
    """
    from glintmarkers.bundled import is_bundled, open_layouts
    from glintmarkers.formats import LAYOUT_FORMAT, read_document, read_layout

    if not is_bundled(source) and os.path.isfile(source) and read_document(source)["format"] == LAYOUT_FORMAT:
        layout = read_layout(source)
        return Markers(layout.name, (layout,))
    library = open_layouts(source)
    return Markers(library.name, library.layouts)


def parse_ids(text: str) -> list[int]:
    """``0-5,9`` → [0, 1, 2, 3, 4, 5, 9]: IDs and inclusive ranges, order kept, repeats dropped.

    IDs run from 0 to :data:`~glintmarkers.layout.MAX_ID`, and one ``--ids`` names at most
    :data:`~glintmarkers.library.MAX_LAYOUTS` of them (no library holds more), so a range is
    measured before it is expanded.

    Raises
    ------
    UsageError
        For anything but IDs and ranges, a range that runs backwards, an ID out of range, or
        more IDs than a library can hold.
    """
    ranges: list[tuple[int, int]] = []
    for item in text.split(","):
        match = re.fullmatch(r"\s*(\d{1,12})(?:\s*-\s*(\d{1,12}))?\s*", item)
        if not match:
            raise ParameterError(
                "ids", f"ids {item.strip()[:40]!r} cannot be read; give IDs from 0 to {MAX_ID} and ranges such as 0-5,9"
            )
        low, high = int(match[1]), int(match[2] or match[1])
        if high < low:
            raise ParameterError("ids", f"ids range {item.strip()!r} runs backwards")
        if high > MAX_ID:
            raise ParameterError("ids", f"ids {high} is beyond the largest ID, {MAX_ID}")
        ranges.append((low, high))
    count = sum(high - low + 1 for low, high in ranges)
    if count > MAX_LAYOUTS:
        raise ParameterError("ids", f"ids {text.strip()[:40]} names {count} IDs; a library holds at most {MAX_LAYOUTS}")
    return list(dict.fromkeys(i for low, high in ranges for i in range(low, high + 1)))


def select_layouts(markers: Markers | LayoutLibrary, ids: str | None, source: str) -> tuple[MarkerLayout, ...]:
    """The layouts of ``markers`` (or of a library) named by ``--ids`` (``0-5,9``), or all of them.

    Raises
    ------
    GlintError
        When there are no layouts, or a requested ID is missing.
    ParameterError
        For unreadable ``ids``.
    """
    if not len(markers):
        raise GlintError(f"{source}: the library has no layouts")
    if ids is None:
        return tuple(markers)
    by_id = {layout.id: layout for layout in markers if layout.id is not None}
    wanted = parse_ids(ids)
    missing = [i for i in wanted if i not in by_id]
    if missing:
        known = f"IDs: {id_ranges(tuple(by_id))}" if by_id else "its layout has no ID"
        shown = ", ".join(map(str, missing)) if len(missing) <= 20 else id_ranges(tuple(missing))
        raise GlintError(f"{source}: no layout with ID {shown} ({known})")
    return tuple(by_id[i] for i in wanted)


def id_ranges(ids: tuple[int, ...]) -> str:
    """Write IDs compactly: (0, 1, 2, 5) → ``'0-2,5'``."""
    ordered = sorted(set(ids))
    consecutive = itertools.groupby(enumerate(ordered), key=lambda pair: pair[1] - pair[0])
    runs = [[value for _, value in run] for _, run in consecutive]
    return ",".join(str(run[0]) if len(run) == 1 else f"{run[0]}-{run[-1]}" for run in runs)
