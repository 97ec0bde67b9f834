"""Rendering documents to files: everything is rendered and checked before the first write.

:func:`render_document` turns documents into :class:`PlannedFile` (path, bytes) in memory;
:func:`write_files` refuses the whole set when any target exists (without ``overwrite``), two
coincide or one is an input, then writes them as one set through
:class:`~glintmarkers.fileio.StagedFiles`: into a hidden staging folder, moved into place
together. Nothing is written unless every file can be: a failure, Ctrl-C or SIGTERM leaves the
previous state and no temporary file, and a new output folder appears complete or not at all,
even if the process is killed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from glintdesign.errors import ParameterLimit
from glintdesign.export.pages import Document
from glintdesign.export.writers import RenderOptions, file_names, writer
from glintmarkers.fileio import PathLike, StagedFiles
from glintmarkers.fileio import check_targets as _check_targets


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


def check_targets(paths: Sequence[Path], *, overwrite: bool = False, inputs: Sequence[tuple[str, PathLike]] = ()) -> None:
    """Refuse a set of output paths in which two coincide, one is an input, or one exists (without ``overwrite``).

    Commands that build expensive outputs (housings) call this before building anything.
    """
    if not overwrite:
        for path in paths:
            if Path(path).exists():
                raise ParameterLimit("overwrite", f"{path}: already exists; use {{overwrite}} to overwrite it")
    _check_targets(paths, overwrite=overwrite, inputs=inputs)


def write_files(
    files: Sequence[PlannedFile], *, overwrite: bool = False, inputs: Sequence[tuple[str, PathLike]] = ()
) -> tuple[Path, ...]:
    """Write every planned file, all or nothing (folders are created as needed); returns their paths."""
    check_targets([planned.path for planned in files], overwrite=overwrite, inputs=inputs)
    with StagedFiles([planned.path for planned in files], overwrite=overwrite, inputs=inputs) as staged:
        for planned in files:
            staged.write_bytes(planned.path, planned.data)
        return staged.commit()
