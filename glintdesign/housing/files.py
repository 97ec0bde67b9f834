"""Writing housings to files: plan, check, build, verify, encode, then write (the library behind the command).

:func:`write_housings` is what ``glint-design housing`` runs and what scripts call. It plans every
housing first (no CAD kernel: bad options, plans that do not fit and existing outputs are
refused before seconds go into solids), then builds and encodes every part in memory, verifies
each mesh with trimesh before it may be written (closed, consistently wound, its volume within
:data:`VOLUME_TOLERANCE` of the solid's), and only then writes all the files, each atomically: a
refused run leaves the folder as it was.

Files are ``<folder>/marker-<ID>-<name>-<part>.<ext>``: ``plate``, ``tile-r<row>c<col>``,
``pucks-<n>``, ``window-frame``, a shaded ``.png`` of each part with ``preview``, and for pucks the
marker's paper placement template (``…-placement.pdf``).

Examples
--------
>>> from glintmarkers.layout import MarkerLayout
>>> lamp = MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=10, name="lamp", id=3)
>>> [str(p) for p in housing_paths(plan_housing(lamp, HousingOptions()), Path("out"), parse_formats("stl,3mf"))]
['out/marker-03-lamp-plate.stl', 'out/marker-03-lamp-plate.3mf']
>>> write_housings([lamp], "out", formats="stl")  # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from glintdesign.errors import ParameterError
from glintdesign.export.output import PlannedFile, check_targets, write_files
from glintdesign.export.pages import PageFormat, page_format
from glintdesign.housing.export import MeshFormat, parse_formats
from glintdesign.housing.options import HousingOptions, Style
from glintdesign.housing.plan import HousingPlan, plan_housing
from glintdesign.housing.tiling import Bed
from glintdesign.naming import marker_stem
from glintmarkers.errors import CheckFailed, GlintError
from glintmarkers.layout import MarkerLayout

#: Largest relative difference between a mesh's volume and its solid's before it is refused
#: (measured: < 0.001 % for plates and tiles, 0.04 % for pucks).
VOLUME_TOLERANCE = 1e-3
#: A measured pitch more than this fraction off the design is a measuring mistake, not a print error.
AS_PRINTED_MAX_ERROR = 0.05

#: The printer bed assumed unless one is given (a common 220 × 220 mm bed).
DEFAULT_BED = Bed(220.0, 220.0)
#: ``progress(done, total, what)``, called after each part is built.
Progress = Callable[[int, int, str], None]


@dataclass(frozen=True)
class PartSummary:
    """One written part: its name, designed size (mm, ``None`` for the placement template), pockets, files."""

    name: str
    size_mm: tuple[float, float, float] | None
    pockets: int
    files: tuple[Path, ...]

    def to_dict(self) -> dict[str, Any]:
        size = None if self.size_mm is None else list(self.size_mm)
        return {"name": self.name, "size_mm": size, "pockets": self.pockets, "files": [str(f) for f in self.files]}


@dataclass(frozen=True)
class HousingSummary:
    """What was written for one marker, and the notes of its plan (tiles, label left out, window sheet)."""

    layout: MarkerLayout
    style: Style
    parts: tuple[PartSummary, ...]
    notes: tuple[str, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.layout.id,
            "name": self.layout.name,
            "style": self.style.value,
            "parts": [part.to_dict() for part in self.parts],
            "notes": list(self.notes),
        }


def write_housings(
    layouts: Sequence[MarkerLayout],
    folder: str | os.PathLike[str],
    *,
    options: HousingOptions | None = None,
    bed: Bed | None = DEFAULT_BED,
    style: Style = Style.PLATE,
    formats: str | Sequence[MeshFormat] = "stl",
    page: str | PageFormat = "a4",
    preview: bool = False,
    overwrite: bool = False,
    progress: Progress | None = None,
) -> tuple[HousingSummary, ...]:
    """Plan, build, verify and write the housing of every layout into ``folder`` (created when missing).

    ``options`` default to :class:`HousingOptions`; ``bed=None`` means no size limit.

    Raises
    ------
    ParameterError
        For bad options (a measured pitch far off, several pitches to correct at once).
    GlintError
        When a plan does not fit (the message names the parameter), an output exists (without
        ``overwrite``), or two outputs would share a name.
    CheckFailed
        When a mesh fails its verification; nothing is written then.
    """
    from glintdesign.export.frame import content_area

    options = options or HousingOptions()
    mesh_formats = parse_formats(formats) if isinstance(formats, str) else tuple(formats)
    page_spec = page if isinstance(page, PageFormat) else page_format(page)
    content_area(page_spec)  # a page too small for the placement template fails here, not after the build
    if options.as_printed_pitch is not None:
        check_as_printed(layouts, options.as_printed_pitch)
    target = Path(folder)
    if target.exists() and not target.is_dir():
        raise GlintError(f"{target}: exists and is not a folder")
    plans = [plan_housing(layout, options, bed, style) for layout in layouts]
    check_targets([path for plan in plans for path in housing_paths(plan, target, mesh_formats, preview)], overwrite=overwrite)
    from glintdesign.housing.build import build_plan

    total, done = sum(len(plan.parts) for plan in plans), 0
    files: list[PlannedFile] = []
    summaries = []
    for plan in plans:
        housing = build_plan(plan)
        planned, summary = encode_housing(housing, target, mesh_formats, page_spec, preview)
        files += planned
        summaries.append(summary)
        done += len(plan.parts)
        if progress is not None:
            progress(done, total, marker_stem(plan.layout))
    write_files(files, overwrite=overwrite)
    return tuple(summaries)


def housing_paths(plan: HousingPlan, folder: Path, formats: Sequence[MeshFormat], preview: bool = False) -> list[Path]:
    """Every file the housing of ``plan`` is written to, in the order :func:`encode_housing` renders them."""
    stem = marker_stem(plan.layout)
    paths = []
    for part in plan.parts:
        paths += [_part_path(folder, stem, part.name, fmt.value) for fmt in formats]
        paths += [_part_path(folder, stem, part.name, "png")] if preview else []
    if plan.style is Style.PUCKS:
        paths.append(_part_path(folder, stem, "placement", "pdf"))
    return paths


def encode_housing(
    housing, folder: Path, formats: Sequence[MeshFormat], page: PageFormat, preview: bool = False
) -> tuple[list[PlannedFile], HousingSummary]:
    """Every file of a built housing rendered in memory, each mesh verified, and its summary.

    Raises
    ------
    CheckFailed
        When a part's mesh is not closed, not consistently wound, or off its solid's volume.
    """
    from glintdesign.export import RenderOptions, TemplateOptions, placement_template
    from glintdesign.export.output import render_document
    from glintdesign.housing.export import encode_part, indexed_mesh, stl_bytes

    stem = marker_stem(housing.layout)
    files: list[PlannedFile] = []
    parts = []
    for part in housing.parts:
        mesh = indexed_mesh(stl_bytes(part.solid))
        verify_mesh(*mesh, part.solid.volume, f"{stem}-{part.name}")
        data = encode_part(part.solid, formats, f"{stem}-{part.name}")
        planned = [PlannedFile(_part_path(folder, stem, part.name, fmt.value), data[fmt]) for fmt in formats]
        if preview:
            from glintdesign.housing.render import render_png

            floor = housing.plate.thickness - housing.plate.options.pocket_depth
            planned.append(PlannedFile(_part_path(folder, stem, part.name, "png"), render_png(*mesh, highlight_z=floor)))
        files += planned
        (x0, y0, z0), (x1, y1, z1) = part.bounds
        parts.append(
            PartSummary(f"{stem}-{part.name}", (x1 - x0, y1 - y0, z1 - z0), len(part.pockets), tuple(f.path for f in planned))
        )
    if housing.style is Style.PUCKS:
        jig = placement_template(housing.layout, TemplateOptions(page))
        template = render_document(jig, _part_path(folder, stem, "placement", "pdf").with_suffix(""), "pdf", RenderOptions())
        files += template
        parts.append(PartSummary(f"{stem}-placement", None, 0, tuple(f.path for f in template)))
    return files, HousingSummary(housing.layout, housing.style, tuple(parts), housing.notes)


def verify_mesh(vertices, faces, solid_volume: float, name: str) -> None:
    """Refuse a mesh a slicer could misread: not watertight, inconsistently wound, or off the solid's volume.

    Raises
    ------
    CheckFailed
        Naming the part and what failed.
    """
    import trimesh

    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    if not mesh.is_watertight:
        raise CheckFailed(f"{name}: the mesh is not watertight; nothing was written")
    if not mesh.is_winding_consistent:
        raise CheckFailed(f"{name}: the mesh's triangles are not consistently wound; nothing was written")
    error = abs(mesh.volume - solid_volume) / solid_volume
    if error > VOLUME_TOLERANCE:
        raise CheckFailed(
            f"{name}: the mesh's volume is {error * 100:.2g} % off the solid's (allowed {VOLUME_TOLERANCE * 100:g} %); "
            "nothing was written"
        )


def check_as_printed(layouts: Sequence[MarkerLayout], measured: float) -> None:
    """Refuse an as-printed pitch that corrects several pitches at once, or is far off the design.

    Raises
    ------
    ParameterError
        Naming ``as_printed_pitch``.
    """
    pitches = {round(layout.pitch, 6) for layout in layouts}
    if len(pitches) > 1:
        raise ParameterError(
            "as_printed_pitch", "an as-printed pitch corrects one pitch; the layouts have several (select one pitch)"
        )
    pitch = layouts[0].pitch
    if abs(measured / pitch - 1.0) > AS_PRINTED_MAX_ERROR:
        raise ParameterError(
            "as_printed_pitch",
            f"as printed pitch {measured:g} mm is {abs(measured / pitch - 1) * 100:.0f} % off the {pitch:g} mm pitch; "
            f"measure the centre distance of two adjacent pockets on the test print",
        )


def _part_path(folder: Path, stem: str, part: str, suffix: str) -> Path:
    """``<folder>/<stem>-<part>.<suffix>``: where one part (or the pucks' placement template) goes."""
    return folder / f"{stem}-{part}.{suffix}"
