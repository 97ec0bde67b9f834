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
from collections.abc import Callable, Sequence
from pathlib import Path

from glintdesign.export.output import PlannedFile, render_document, write_files
from glintdesign.export.pages import Document, Op, Page, PageFormat, page_format
from glintdesign.export.templates import TemplateOptions, cutting_template, placement_template
from glintdesign.export.writers import FORMATS, RenderOptions, check_formats
from glintdesign.naming import marker_stem
from glintmarkers.layout import MarkerLayout

__all__ = [
    "FORMATS",
    "TEMPLATE_KINDS",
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
    "write_templates",
]

#: The documents :func:`export_files` can write per marker, by the suffix of their file names.
TEMPLATE_KINDS = ("cut", "placement", "assembly")

#: ``progress(done, total, what)``: called after each step of a long export.
Progress = Callable[[int, int, str], None]


def export_files(
    layouts: Sequence[MarkerLayout],
    folder: str | os.PathLike[str],
    formats: Sequence[str],
    template: TemplateOptions,
    render: RenderOptions = RenderOptions(),
    *,
    svg_page: PageFormat | None = None,
    kinds: Sequence[str] = ("cut", "placement"),
    material: str = "",
    preview: bool = False,
    progress: Progress | None = None,
) -> tuple[PlannedFile, ...]:
    """Render the templates of every layout, in every format, in memory.

    Files are named ``<folder>/marker-<id>-<name>-cut.<ext>``, ``...-placement.<ext>`` and
    ``...-assembly.<ext>`` (``-1``, ``-2``… per page for the one-page-per-file formats when a
    template is tiled). Write them with :func:`glintdesign.export.output.write_files`, or call
    :func:`write_templates`.

    Parameters
    ----------
    svg_page : PageFormat, optional
        The page of the SVG cutting templates when it differs from ``template.page``: a cutter
        mat for the ``cricut`` profile (:func:`glintdesign.export.profiles.mat_page`).
    kinds : sequence of str
        Which of :data:`TEMPLATE_KINDS` to write.
    material : str
        The sheeting named on the assembly page.
    preview : bool
        Also a PNG of every page (``…-cut-preview.png``; :mod:`glintdesign.export.preview`).
    progress : callable, optional
        ``progress(done, total, what)`` after each marker.
    """
    from glintdesign.errors import ParameterError

    formats = check_formats(formats)
    unknown = [kind for kind in kinds if kind not in TEMPLATE_KINDS]
    if unknown or not kinds:
        raise ParameterError("kinds", f"template kinds are {', '.join(TEMPLATE_KINDS)}; got {', '.join(kinds) or 'none'}")
    out: list[PlannedFile] = []
    for done, layout in enumerate(layouts, start=1):
        stem = Path(folder) / marker_stem(layout)
        for kind in dict.fromkeys(kinds):
            name = stem.with_name(f"{stem.name}-{kind}")
            document = _template(kind, layout, template, material)
            for fmt in formats:
                if kind == "cut" and fmt == "svg" and svg_page is not None and svg_page != template.page:
                    mat = cutting_template(layout, TemplateOptions(svg_page, kerf=template.kerf))
                    out.extend(render_document(mat, name, fmt, render))
                else:
                    out.extend(render_document(document, name, fmt, render))
            if preview:
                from glintdesign.export.preview import preview_files

                out.extend(preview_files(document, name))
        if progress is not None:
            progress(done, len(layouts), marker_stem(layout))
    return tuple(out)


def _template(kind: str, layout: MarkerLayout, template: TemplateOptions, material: str) -> Document:
    if kind == "cut":
        return cutting_template(layout, template)
    if kind == "placement":
        return placement_template(layout, template)
    from glintdesign.export.assembly import AssemblyOptions, assembly_page

    return assembly_page(layout, AssemblyOptions(template.page, material=material, kerf=template.kerf))


def write_templates(
    layouts: Sequence[MarkerLayout],
    folder: str | os.PathLike[str],
    *,
    formats: Sequence[str] = ("pdf",),
    page: str | PageFormat = "a4",
    kerf: float = 0.0,
    render: RenderOptions = RenderOptions(),
    kinds: Sequence[str] = ("cut", "placement"),
    overwrite: bool = False,
) -> tuple[Path, ...]:
    """Write the templates of ``layouts`` into ``folder`` (created when missing); returns the paths.

    Everything is rendered before the first file is written, and nothing is written when any
    target exists (unless ``overwrite``).

    Examples
    --------
    >>> write_templates([layout], "templates", formats=("pdf", "svg"))  # doctest: +SKIP
    (PosixPath('templates/marker-03-lamp-cut.pdf'), ...)
    """
    page_spec = page if isinstance(page, PageFormat) else page_format(page)
    files = export_files(layouts, folder, formats, TemplateOptions(page_spec, kerf=kerf), render, kinds=kinds)
    Path(folder).mkdir(parents=True, exist_ok=True)
    return write_files(files, overwrite=overwrite)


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
