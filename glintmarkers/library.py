"""The layout library: the contract between the designer and the runtime.

A library is a JSON file of marker layouts with unique IDs, and the marker dictionaries they are
read against (:mod:`glintmarkers.dictionary`). The reader sees cells, not millimetres, so codes
are unique per grid size and anchor corner whatever the pitch: the same code at two pitches is
one marker to the reader (distance 0), and the library refuses it. A library may *declare* the
dictionary of a grid (``glint-design codes`` writes the family it searched, with its distance
and how it was made); every code of that grid must then come from it. Grids without a declared
dictionary get one derived from their layouts' codes. Either way the numbers are recomputed
whenever a library is made, loaded or saved, so the distance the reader decodes with is the
true one. The designer registers layouts into the library; the detector loads it.

A library holds at most :data:`MAX_LAYOUTS` layouts, with IDs up to
:data:`~glintmarkers.layout.MAX_ID`.

Writes are atomic and serialised: :func:`update_library` holds an exclusive lock while it reads,
changes and rewrites the file, so concurrent writers lose nothing, and the rewrite goes through a
temporary file and a rename, so a crash leaves the previous library intact. A library reached
through a symbolic link is updated where the link points; the link stays.

Examples
--------
>>> from glintmarkers.layout import MarkerLayout
>>> lib = LayoutLibrary(name="demo").with_layout(
...     MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=10))
>>> [layout.id for layout in lib]
[0]
>>> lib.lookup(10)[0].bits_string
'01010'
>>> lib = lib.with_layout(MarkerLayout(grid=3, pitch=50.0, patch_diameter=12.0, anchor_diameter=20.0, code=17))
>>> lib.dictionary_for(lib.get(1)).summary()
'3×3, 2 codes, d = 4, 2 bit dots each'
>>> lib.with_layout(MarkerLayout(grid=3, pitch=60.0, patch_diameter=12.0, anchor_diameter=20.0, code=10))
... # doctest: +ELLIPSIS
Traceback (most recent call last):
...
glintmarkers.errors.LayoutError: id 2 (code 10, 3×3 at 60 mm pitch) has the code of id 0 (code 10, ...
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

from glintmarkers.dictionary import MAX_CODES, MarkerDictionary
from glintmarkers.errors import FormatError, GlintError, LayoutError
from glintmarkers.fileio import atomic_write_text, file_lock
from glintmarkers.formats import (
    LAYOUT_FORMAT,
    LIBRARY_FORMAT,
    MAX_DOCUMENT_BYTES,
    dictionary_from_dict,
    dictionary_to_dict,
    dumps,
    layout_from_dict,
    layout_to_dict,
    read_document,
    read_layout,
)
from glintmarkers.layout import Corner, MarkerLayout

#: The most layouts a library holds (the bound of every index built on it).
MAX_LAYOUTS = MAX_CODES

PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class LayoutLibrary:
    """An immutable, validated collection of layouts; changes return a new library.

    Parameters
    ----------
    layouts : tuple of MarkerLayout
        The entries, each with a unique ID.
    name, description : str
        Labels.
    dictionaries : tuple of MarkerDictionary
        Declared dictionaries, at most one per grid and anchor corner; the layouts of such a
        grid must use its codes. Grids without one read against :meth:`dictionary_for`'s
        derived dictionary.

    Raises
    ------
    LayoutError
        When an entry has no ID, two entries share an ID, two entries of one grid and anchor
        corner share a code (at any pitch), a code is outside its grid's declared dictionary,
        two dictionaries are declared for one grid, or there are more than :data:`MAX_LAYOUTS`.
    """

    layouts: tuple[MarkerLayout, ...] = ()
    name: str = ""
    description: str = ""
    dictionaries: tuple[MarkerDictionary, ...] = ()
    _by_id: dict[int, MarkerLayout] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "layouts", tuple(self.layouts))
        object.__setattr__(self, "dictionaries", tuple(self.dictionaries))
        if len(self.layouts) > MAX_LAYOUTS:
            raise LayoutError(f"a library holds at most {MAX_LAYOUTS} layouts, got {len(self.layouts)}")
        declared = self._declared
        if len(declared) != len(self.dictionaries):
            twin = next(d for i, d in enumerate(self.dictionaries) if d.key in {e.key for e in self.dictionaries[:i]})
            raise LayoutError(f"dictionaries: two are declared for the {twin.label} grid; a grid reads against one")
        by_id: dict[int, MarkerLayout] = {}
        by_code: dict[tuple[int, Corner, int], MarkerLayout] = {}
        for index, layout in enumerate(self.layouts):
            where = f"layouts[{index}]"
            if layout.id is None:
                raise LayoutError(f"{where} has no id; every library entry needs one")
            if layout.id in by_id:
                raise LayoutError(f"{where}: id {layout.id} is used twice (also by {_describe(by_id[layout.id])})")
            clash = _code_clash(layout, by_code, declared)
            if clash:
                raise LayoutError(f"{where} (id {layout.id}) {clash}")
            by_id[layout.id] = layout
            by_code[_code_key(layout)] = layout
        object.__setattr__(self, "_by_id", by_id)

    @cached_property
    def _declared(self) -> dict[tuple[int, Corner], MarkerDictionary]:
        return {dictionary.key: dictionary for dictionary in self.dictionaries}

    @cached_property
    def _derived(self) -> dict[tuple[int, Corner], MarkerDictionary]:
        groups: dict[tuple[int, Corner], list[int]] = {}
        for layout in self.layouts:
            groups.setdefault((layout.grid, layout.anchor_corner), []).append(layout.code)
        return {
            key: MarkerDictionary(grid=key[0], codes=tuple(sorted(codes)), anchor_corner=key[1])
            for key, codes in groups.items()
            if key not in self._declared
        }

    def dictionary_for(self, layout: MarkerLayout | tuple[int, Corner]) -> MarkerDictionary:
        """The dictionary a layout (or a ``(grid, anchor corner)``) of this library is read against:
        the declared one, or the one derived from the codes of its grid in this library."""
        key = (layout.grid, layout.anchor_corner) if isinstance(layout, MarkerLayout) else layout
        found = self._declared.get(key) or self._derived.get(key)
        if found is None:
            raise GlintError(f"library {self.name or '(unnamed)'} has no {key[0]}×{key[0]} layouts or dictionary")
        return found

    @property
    def dictionaries_in_use(self) -> tuple[MarkerDictionary, ...]:
        """Every dictionary the reader uses, declared or derived, by grid and anchor corner."""
        every = {**self._derived, **self._declared}
        return tuple(every[key] for key in sorted(every, key=lambda k: (k[0], k[1].value)))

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
        """A library with ``layout`` added; a layout without an ID gets :meth:`next_id`.

        Raises
        ------
        LayoutError
            Saying what the new layout conflicts with: an ID in use, a code of its grid already
            used (at any pitch), a code outside the grid's declared dictionary, a full library.
        """
        if layout.id is None:
            layout = layout.with_id(self.next_id())
        if layout.id in self._by_id:
            raise LayoutError(
                f"id {layout.id} is taken by {_describe(self._by_id[layout.id], with_id=False)}; give another id, "
                f"or none to get the next free one ({self.next_id()})"
            )
        by_code = {_code_key(entry): entry for entry in self.layouts}
        clash = _code_clash(layout, by_code, self._declared)
        if clash:
            raise LayoutError(f"{_describe(layout)} {clash}")
        if len(self.layouts) >= MAX_LAYOUTS:
            raise LayoutError(f"the library is full: it holds {MAX_LAYOUTS} layouts, the most a library can")
        return replace(self, layouts=self.layouts + (layout,))

    def with_dictionary(self, dictionary: MarkerDictionary) -> LayoutLibrary:
        """A library that declares ``dictionary`` for its grid and anchor corner (replacing a declared one)."""
        kept = tuple(d for d in self.dictionaries if d.key != dictionary.key)
        return replace(self, dictionaries=(*kept, dictionary))

    def without(self, layout_id: int) -> LayoutLibrary:
        """A library with the entry of this ID removed."""
        self.get(layout_id)
        return replace(self, layouts=tuple(layout for layout in self.layouts if layout.id != layout_id))

    def to_document(self) -> dict[str, Any]:
        """The library document (``glintmarkers.library``): version 2 with declared dictionaries,
        else version 1, which older toolkits read too."""
        doc: dict[str, Any] = {
            "format": LIBRARY_FORMAT,
            "version": 2 if self.dictionaries else 1,
            "name": self.name,
            "description": self.description,
        }
        if self.dictionaries:
            doc["dictionaries"] = [dictionary_to_dict(d) for d in self.dictionaries]
        doc["layouts"] = [layout_to_dict(layout) for layout in self.layouts]
        return doc

    @classmethod
    def from_document(cls, doc: dict[str, Any], *, path: PathLike | None = None) -> LayoutLibrary:
        """Build a library from a parsed document (header already checked), validating every entry."""
        if doc.get("format") != LIBRARY_FORMAT:
            raise FormatError(path, "format", f"expected a library ({LIBRARY_FORMAT!r}), got {doc.get('format')!r}")
        known = {"format", "version", "name", "description", "layouts", "dictionaries"}
        unknown = sorted(set(doc) - known)
        if unknown:
            raise FormatError(path, unknown[0], f"unknown field (known: {', '.join(sorted(known))})")
        if "dictionaries" in doc and doc.get("version", 1) < 2:
            raise FormatError(path, "dictionaries", "needs version 2 of glintmarkers.library (this file says version 1)")
        entries = doc.get("layouts")
        if not isinstance(entries, list):
            raise FormatError(path, "layouts", "missing" if entries is None else "must be an array of layouts")
        if len(entries) > MAX_LAYOUTS:
            raise FormatError(path, "layouts", f"holds {len(entries)} layouts; a library holds at most {MAX_LAYOUTS}")
        for key in ("name", "description"):
            if not isinstance(doc.get(key, ""), str):
                raise FormatError(path, key, "must be a string")
        declared = doc.get("dictionaries", [])
        if not isinstance(declared, list):
            raise FormatError(path, "dictionaries", "must be an array of dictionaries")
        dictionaries = tuple(dictionary_from_dict(d, path=path, where=f"dictionaries[{i}]") for i, d in enumerate(declared))
        layouts = []
        for index, entry in enumerate(entries):
            where = f"layouts[{index}]"
            if isinstance(entry, dict) and "id" not in entry:
                raise FormatError(path, f"{where}.id", "missing; every library entry needs an id")
            layouts.append(layout_from_dict(entry, path=path, where=where))
        try:
            return cls(
                tuple(layouts), name=doc.get("name", ""), description=doc.get("description", ""), dictionaries=dictionaries
            )
        except LayoutError as error:
            raise FormatError(path, None, str(error)) from None

    @classmethod
    def of_layout(cls, layout: MarkerLayout) -> LayoutLibrary:
        """A one-entry library holding ``layout`` (ID 0 when it has none)."""
        return cls((layout if layout.id is not None else layout.with_id(0),), name=layout.name)


def _code_key(layout: MarkerLayout) -> tuple[int, Corner, int]:
    return (layout.grid, layout.anchor_corner, layout.code)


def _describe(layout: MarkerLayout, *, with_id: bool = True) -> str:
    """``id 3 ('lamp', code 10, 3×3 at 75 mm pitch)``: a layout, as messages name it."""
    name = f"{layout.name!r}, " if layout.name else ""
    ident = f"id {layout.id} " if layout.id is not None and with_id else ""
    return f"{ident}({name}code {layout.code}, {layout.grid}×{layout.grid} at {layout.pitch:g} mm pitch)"


def _code_clash(
    layout: MarkerLayout,
    by_code: dict[tuple[int, Corner, int], MarkerLayout],
    declared: dict[tuple[int, Corner], MarkerDictionary],
) -> str | None:
    """Why ``layout`` cannot join layouts indexed by code (a phrase), or ``None``."""
    twin = by_code.get(_code_key(layout))
    grid = f"{layout.grid}×{layout.grid}"
    if twin is not None:
        same = "the same grid, pitch and code as" if round(twin.pitch, 3) == round(layout.pitch, 3) else "the code of"
        return (
            f"has {same} {_describe(twin)}: the reader reads cells, not millimetres, so the two are one code to it "
            f"(distance 0 in the {grid} family); give one of them another code"
        )
    dictionary = declared.get((layout.grid, layout.anchor_corner))
    if dictionary is not None and layout.code not in dictionary:
        return (
            f"has code {layout.code}, which is not in the library's {dictionary.label} dictionary "
            f"(d = {dictionary.decoding_distance}); a code outside it breaks the distance the reader relies on"
        )
    return None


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
    """Write ``library`` to ``path`` atomically (temp file in the same folder, fsync, rename).

    The library was validated when it was made (its dictionaries' numbers recomputed), so what
    is written is always readable; a document past :data:`~glintmarkers.formats.MAX_DOCUMENT_BYTES`
    is refused, since no reader would take it back. A symbolic link is written through.
    """
    text = dumps(library.to_document())
    if len(text) > MAX_DOCUMENT_BYTES:
        raise GlintError(f"{path}: the library would be {len(text) // (1024 * 1024)} MB, more than readers take")
    return atomic_write_text(path, text, overwrite=overwrite)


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
