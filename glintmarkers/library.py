"""The layout library: the contract between the designer and the runtime.

A library is a JSON file of marker layouts with unique IDs and unique geometry (no two entries
share grid, pitch and code, since the reader could not tell them apart). The designer registers
layouts into it; the detector loads it and looks glint patterns up by code.

Writes are atomic and serialised: :func:`update_library` holds an exclusive lock while it reads,
changes and rewrites the file, so concurrent writers lose nothing, and the rewrite goes through a
temporary file and a rename, so a crash leaves the previous library intact.

Examples
--------
>>> from glintmarkers.layout import MarkerLayout
>>> lib = LayoutLibrary(name="demo").with_layout(
...     MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=10))
>>> [layout.id for layout in lib]
[0]
>>> lib.lookup(10)[0].bits_string
'01010'
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from glintmarkers.errors import FormatError, GlintError, LayoutError
from glintmarkers.fileio import atomic_write_text, file_lock
from glintmarkers.formats import (
    FORMAT_VERSION,
    LAYOUT_FORMAT,
    LIBRARY_FORMAT,
    dumps,
    layout_from_dict,
    layout_to_dict,
    read_document,
    read_layout,
)
from glintmarkers.layout import MarkerLayout

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class LayoutLibrary:
    """An immutable, validated collection of layouts; changes return a new library.

    Raises
    ------
    LayoutError
        When an entry has no ID, or two entries share an ID or a geometry (grid, pitch, code).
    """

    layouts: tuple[MarkerLayout, ...] = ()
    name: str = ""
    description: str = ""
    _by_id: dict[int, MarkerLayout] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "layouts", tuple(self.layouts))
        by_id: dict[int, MarkerLayout] = {}
        by_geometry: dict[tuple[int, float, int], MarkerLayout] = {}
        for index, layout in enumerate(self.layouts):
            if layout.id is None:
                raise LayoutError(f"layouts[{index}] has no id; every library entry needs one")
            if layout.id in by_id:
                raise LayoutError(f"layouts[{index}]: id {layout.id} is used twice")
            twin = by_geometry.get(layout.geometry_key())
            if twin is not None:
                raise LayoutError(
                    f"layouts[{index}] (id {layout.id}) has the same grid, pitch and code as id {twin.id}; "
                    f"the reader could not tell them apart"
                )
            by_id[layout.id] = layout
            by_geometry[layout.geometry_key()] = layout
        object.__setattr__(self, "_by_id", by_id)

    def __len__(self) -> int:
        return len(self.layouts)

    def __iter__(self) -> Iterator[MarkerLayout]:
        return iter(self.layouts)

    @property
    def ids(self) -> tuple[int, ...]:
        """Every entry's ID, in file order."""
        return tuple(layout.id for layout in self.layouts)  # type: ignore[misc]

    def get(self, layout_id: int) -> MarkerLayout:
        """The entry with this ID; :class:`GlintError` naming the known IDs when absent."""
        try:
            return self._by_id[layout_id]
        except KeyError:
            raise GlintError(f"no layout with id {layout_id} in library {self.name or '(unnamed)'}") from None

    def lookup(self, code: int, *, grid: int | None = None, pitch: float | None = None) -> tuple[MarkerLayout, ...]:
        """Entries whose code is ``code``, optionally only those of one grid size and pitch (mm)."""
        return tuple(
            layout
            for layout in self.layouts
            if layout.code == code
            and (grid is None or layout.grid == grid)
            and (pitch is None or round(layout.pitch, 3) == round(pitch, 3))
        )

    def next_id(self) -> int:
        """The smallest ID above every ID in use (0 for an empty library)."""
        return max(self._by_id, default=-1) + 1

    def with_layout(self, layout: MarkerLayout) -> LayoutLibrary:
        """A library with ``layout`` added; a layout without an ID gets :meth:`next_id`."""
        if layout.id is None:
            layout = layout.with_id(self.next_id())
        return replace(self, layouts=self.layouts + (layout,))

    def without(self, layout_id: int) -> LayoutLibrary:
        """A library with the entry of this ID removed."""
        self.get(layout_id)
        return replace(self, layouts=tuple(layout for layout in self.layouts if layout.id != layout_id))

    def to_document(self) -> dict[str, Any]:
        """The library document (``glintmarkers.library``)."""
        return {
            "format": LIBRARY_FORMAT,
            "version": FORMAT_VERSION,
            "name": self.name,
            "description": self.description,
            "layouts": [layout_to_dict(layout) for layout in self.layouts],
        }

    @classmethod
    def from_document(cls, doc: dict[str, Any], *, path: PathLike | None = None) -> LayoutLibrary:
        """Build a library from a parsed document (header already checked), validating every entry."""
        if doc.get("format") != LIBRARY_FORMAT:
            raise FormatError(path, "format", f"expected a library ({LIBRARY_FORMAT!r}), got {doc.get('format')!r}")
        known = {"format", "version", "name", "description", "layouts"}
        unknown = sorted(set(doc) - known)
        if unknown:
            raise FormatError(path, unknown[0], f"unknown field (known: {', '.join(sorted(known))})")
        entries = doc.get("layouts")
        if not isinstance(entries, list):
            raise FormatError(path, "layouts", "missing" if entries is None else "must be an array of layouts")
        for key in ("name", "description"):
            if not isinstance(doc.get(key, ""), str):
                raise FormatError(path, key, "must be a string")
        layouts = []
        for index, entry in enumerate(entries):
            where = f"layouts[{index}]"
            if isinstance(entry, dict) and "id" not in entry:
                raise FormatError(path, f"{where}.id", "missing; every library entry needs an id")
            layouts.append(layout_from_dict(entry, path=path, where=where))
        try:
            return cls(tuple(layouts), name=doc.get("name", ""), description=doc.get("description", ""))
        except LayoutError as error:
            raise FormatError(path, "layouts", str(error)) from None

    @classmethod
    def of_layout(cls, layout: MarkerLayout) -> LayoutLibrary:
        """A one-entry library holding ``layout`` (ID 0 when it has none)."""
        return cls((layout if layout.id is not None else layout.with_id(0),), name=layout.name)


def load_library(path: PathLike) -> LayoutLibrary:
    """Read and validate a library file."""
    doc = read_document(path)
    if doc["format"] == LAYOUT_FORMAT:
        raise FormatError(path, "format", f"expected a library ({LIBRARY_FORMAT!r}), got a single layout")
    return LayoutLibrary.from_document(doc, path=path)


def read_layouts(path: PathLike) -> LayoutLibrary:
    """Read either a layout or a library file as a library (commands that take ``marker.json|library.json``)."""
    doc = read_document(path)
    if doc["format"] == LAYOUT_FORMAT:
        return LayoutLibrary.of_layout(read_layout(path))
    return LayoutLibrary.from_document(doc, path=path)


def save_library(library: LayoutLibrary, path: PathLike, *, overwrite: bool = True) -> Path:
    """Write ``library`` to ``path`` atomically (temp file in the same folder, fsync, rename)."""
    return atomic_write_text(path, dumps(library.to_document()), overwrite=overwrite)


def update_library(
    path: PathLike,
    change: Callable[[LayoutLibrary], LayoutLibrary],
    *,
    create: bool = False,
    name: str = "",
) -> LayoutLibrary:
    """Read, change and rewrite a library file under an exclusive lock.

    Parameters
    ----------
    path : path-like
        The library file.
    change : callable
        Takes the current library and returns the new one; it runs while the lock is held, so
        it sees every change made by writers before it.
    create : bool
        Start from an empty library (named ``name``) when the file does not exist.

    Returns
    -------
    LayoutLibrary
        The library as written.
    """
    with file_lock(path):
        if Path(path).exists():
            current = load_library(path)
        elif create:
            current = LayoutLibrary(name=name)
        else:
            raise FormatError(path, None, "no such file")
        try:
            updated = change(current)
        except LayoutError as error:
            raise GlintError(f"{path}: {error}") from None
        save_library(updated, path)
        return updated
