"""Bundled layout libraries, usable by name wherever a library file is accepted.

``glint-4x4-d3-rot`` (:data:`RECOMMENDED` for new designs)
    49 rotation-aware 4×4 codes at minimum distance 3, the way AprilTag ships tag36h11: one
    missed or extra glint is corrected, and a misread orientation anchor cannot give a valid
    ID. 30 cm span (10 cm pitch), 16 mm patches, 30 mm anchor: ``glint-design check`` passes it
    to 4.5 m. Made by ``glint-design codes --grid 4 --min-distance 3 --rotation-aware --span 30cm
    --name glint-4x4-d3-rot -o glint-4x4-d3-rot.json``; the library declares the family as its
    marker dictionary. Print markers from it by ID (``glint-design export glint-4x4-d3-rot --ids 0-5``).
``paper-3x3``
    The paper's Study 2 family: all 32 codes of the 3×3 grid, 15 cm span, 12 mm patches, 20 mm
    anchor. Minimum Hamming distance 1: one missed glint is a silent wrong ID.
``paper-board-4x4``
    The paper's 16-dot evaluation board: 4×4, 12 cm pitch (36 cm span), 16 mm patches, 30 mm
    anchor, every cell filled.

Examples
--------
>>> len(open_library("paper-3x3"))
32
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from glintmarkers.errors import GlintError
from glintmarkers.formats import parse_document
from glintmarkers.library import LayoutLibrary, load_library, read_layouts

_LIBRARIES = resources.files("glintmarkers.templates") / "libraries"
#: The bundled family recommended for new designs.
RECOMMENDED = "glint-4x4-d3-rot"


def bundled_names() -> tuple[str, ...]:
    """Names of the bundled libraries."""
    return tuple(sorted(entry.name.removesuffix(".json") for entry in _LIBRARIES.iterdir() if entry.name.endswith(".json")))


def is_bundled(name: str | os.PathLike[str]) -> bool:
    """Whether ``name`` names a bundled library rather than a file."""
    return isinstance(name, str) and not Path(name).exists() and name in bundled_names()


def bundled_library(name: str) -> LayoutLibrary:
    """Load a bundled library by name."""
    if name not in bundled_names():
        raise GlintError(f"no bundled library {name!r} (bundled: {', '.join(bundled_names())})")
    resource = _LIBRARIES / f"{name}.json"
    return LayoutLibrary.from_document(parse_document(resource.read_text(encoding="utf-8"), path=name), path=name)


def open_library(name_or_path: str | os.PathLike[str]) -> LayoutLibrary:
    """A library from a file path, or from a bundled name (``paper-3x3``) when no such file exists."""
    if is_bundled(name_or_path):
        return bundled_library(str(name_or_path))
    _require_file(name_or_path)
    return load_library(name_or_path)


def open_layouts(name_or_path: str | os.PathLike[str]) -> LayoutLibrary:
    """Like :func:`open_library`, but a single-layout file is accepted too (as a one-entry library)."""
    if is_bundled(name_or_path):
        return bundled_library(str(name_or_path))
    _require_file(name_or_path)
    return read_layouts(name_or_path)


def _require_file(path: str | os.PathLike[str]) -> None:
    if not Path(path).exists():
        raise GlintError(f"{path}: no such file, nor a bundled library (bundled: {', '.join(bundled_names())})")
