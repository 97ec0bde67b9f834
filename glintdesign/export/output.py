"""Rendering documents to files: everything is rendered and checked before the first write.

:func:`plan_files` turns documents into ``(path, bytes)`` pairs in memory; :func:`write_files`
refuses the whole set when any target exists (without ``overwrite``) or any folder is missing,
and only then writes each file atomically. A failure therefore leaves no half-written export:
at worst (a full disk mid-way) some complete files and no torn one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from glintdesign.errors import ParameterLimit
from glintdesign.export.pages import Document
from glintdesign.export.writers import RenderOptions, file_names, writer
from glintmarkers.errors import GlintError
from glintmarkers.fileio import atomic_write_bytes


@dataclass(frozen=True)
class PlannedFile:
    """One output file, rendered and ready to write."""

    path: Path
    data: bytes


def render_document(document: Document, stem: Path, fmt: str, options: RenderOptions) -> tuple[PlannedFile, ...]:
    """Render ``document`` in format ``fmt`` as files named after ``stem`` (``stem.pdf``, ``stem-2.svg``)."""
    module = writer(fmt)
    blobs = module.render(document, options)
    return tuple(PlannedFile(path, data) for path, data in zip(file_names(stem, module.SUFFIX, len(blobs)), blobs))


def check_targets(paths: Sequence[Path], *, overwrite: bool = False) -> None:
    """Refuse a set of output paths in which two coincide, or one exists (without ``overwrite``).

    Commands that build expensive outputs (housings) call this before building anything.
    """
    seen: set[Path] = set()
    for path in paths:
        if path in seen:
            raise GlintError(f"{path}: two outputs would have this name (do two markers share an ID and name?)")
        seen.add(path)
        if not overwrite and path.exists():
            raise ParameterLimit("overwrite", f"{path}: already exists; use {{overwrite}} to overwrite it")


def write_files(files: Sequence[PlannedFile], *, overwrite: bool = False) -> tuple[Path, ...]:
    """Write every planned file atomically, after checking that none would be refused."""
    check_targets([planned.path for planned in files], overwrite=overwrite)
    for planned in files:
        folder = planned.path.parent
        if not folder.is_dir():
            raise GlintError(f"{planned.path}: folder {folder} does not exist")
    return tuple(atomic_write_bytes(p.path, p.data, overwrite=overwrite) for p in files)
