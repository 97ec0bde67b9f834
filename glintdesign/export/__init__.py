"""True-scale fabrication outputs: cutting templates, placement jigs and sticker sheets.

The package is a format-neutral page model (:mod:`~glintdesign.export.pages`) built once per
template or sheet (:mod:`~glintdesign.export.templates`, :mod:`~glintdesign.export.sheets`), and
one writer module per format (:mod:`~glintdesign.export.pdf`, :mod:`~glintdesign.export.svg`,
:mod:`~glintdesign.export.dxf`) registered in :mod:`~glintdesign.export.writers`.

Examples
--------
>>> from glintmarkers.layout import MarkerLayout
>>> layout = MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=10, id=3)
>>> doc = placement_template(layout, TemplateOptions(page_format("a4")))
>>> len(doc.pages), len(doc.pages[0].circles())  # 6 patches filled and outlined, 3 empty cells
(1, 15)
"""

from __future__ import annotations

import os
from pathlib import Path

from glintdesign.export.output import PlannedFile, render_document, write_files
from glintdesign.export.pages import Document, Op, Page, PageFormat, page_format
from glintdesign.export.templates import TemplateOptions, cutting_template, placement_template
from glintdesign.export.writers import FORMATS, RenderOptions, check_formats
from glintdesign.naming import marker_stem
from glintmarkers.layout import MarkerLayout

__all__ = [
    "FORMATS",
    "Document",
    "Op",
    "Page",
    "PageFormat",
    "PlannedFile",
    "RenderOptions",
    "TemplateOptions",
    "check_formats",
    "cutting_template",
    "export_files",
    "marker_stem",
    "page_format",
    "placement_template",
    "write_placement_template",
]


def export_files(
    layouts: tuple[MarkerLayout, ...] | list[MarkerLayout],
    folder: str | os.PathLike[str],
    formats: tuple[str, ...],
    template: TemplateOptions,
    render: RenderOptions = RenderOptions(),
) -> tuple[PlannedFile, ...]:
    """Render the cutting and placement templates of every layout, in every format, in memory.

    Files are named ``<folder>/marker-<id>-<name>-cut.<ext>`` and ``...-placement.<ext>``
    (``-1``, ``-2``… per page for the one-page-per-file formats when a template is tiled).
    Write them with :func:`glintdesign.export.output.write_files`.
    """
    formats = check_formats(formats)
    out: list[PlannedFile] = []
    for layout in layouts:
        stem = Path(folder) / marker_stem(layout)
        documents = (
            (cutting_template(layout, template), stem.with_name(stem.name + "-cut")),
            (placement_template(layout, template), stem.with_name(stem.name + "-placement")),
        )
        for document, name in documents:
            for fmt in formats:
                out.extend(render_document(document, name, fmt, render))
    return tuple(out)


def write_placement_template(
    layout: MarkerLayout,
    path: str | os.PathLike[str],
    *,
    page: str | PageFormat = "a4",
    render: RenderOptions = RenderOptions(),
    overwrite: bool = False,
) -> tuple[Path, ...]:
    """Write the placement jig of ``layout`` to ``path``; the format follows its suffix.

    This is the entry point for other tools (per-patch pucks of a housing need the same paper
    jig). PDF writes every page (tiles) into ``path``; SVG and DXF write ``path`` for one page,
    else ``<stem>-1.svg``, ``<stem>-2.svg``…

    Examples
    --------
    >>> write_placement_template(layout, "jig.pdf", page="letter")  # doctest: +SKIP
    (PosixPath('jig.pdf'),)
    """
    target = Path(path)
    fmt = check_formats([target.suffix or ".pdf"])[0]
    page_spec = page if isinstance(page, PageFormat) else page_format(page)
    document = placement_template(layout, TemplateOptions(page_spec))
    files = render_document(document, target.with_suffix(""), fmt, render)
    return write_files(files, overwrite=overwrite)
