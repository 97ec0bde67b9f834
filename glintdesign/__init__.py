"""glintdesign: design, check and fabricate GlintMarkers.

Builds on the shared model in :mod:`glintmarkers` (layouts, libraries, optics). ``import
glintdesign as gd`` gives the designer's library API in one namespace, three lines per task:

>>> import glintdesign as gd
>>> lamp, variant = gd.design_layout(grid=3, span=150.0, code=10, name="lamp")
>>> lamp.pitch, lamp.dot_count, variant.name
(75.0, 6, 'short/mid-range')

=================  ===============================================================================
task               names
=================  ===============================================================================
layouts            ``design_layout``, ``layouts_of`` (a layout or library file, or a bundled name)
families           ``FamilySpec``, ``search_family``, ``family_library``
checks             ``CheckSettings``, ``run_checks``
exports            ``write_templates``, ``write_placement_template``, ``write_sheets``,
                   ``write_kerf_test``, ``SheetOptions``, ``RenderOptions``, ``page_format``
housings           ``write_housings``, ``HousingOptions``, ``Bed``, ``Style``, ``Mounting``,
                   ``MagnetSize``
materials          ``material``, ``MATERIALS``
=================  ===============================================================================

Everything but the layout designer is imported on first use (PEP 562), so ``glint-design --help``
and scripts that only design layouts load no fabrication back-end; the back-ends need the
``design`` extra (``pip install "glintmarkers[design]"``) and import reportlab, build123d and
trimesh only when they run. Library errors name parameters, not command-line flags
(:mod:`glintdesign.errors`).
"""

from __future__ import annotations

import importlib
from typing import Any

from glintdesign.design import PatchVariant, design_layout, variant_for_pitch

#: Public name → the module that defines it (imported on first access).
_LAZY = {
    "layouts_of": "glintdesign.selection",
    "FamilySpec": "glintdesign.codes",
    "search_family": "glintdesign.codes",
    "family_library": "glintdesign.codes",
    "CheckSettings": "glintdesign.checks",
    "run_checks": "glintdesign.checks",
    "write_templates": "glintdesign.export",
    "write_placement_template": "glintdesign.export",
    "RenderOptions": "glintdesign.export",
    "page_format": "glintdesign.export",
    "write_sheets": "glintdesign.export.sheets",
    "SheetOptions": "glintdesign.export.sheets",
    "write_kerf_test": "glintdesign.export.kerftest",
    "write_housings": "glintdesign.housing.files",
    "HousingOptions": "glintdesign.housing.options",
    "Style": "glintdesign.housing.options",
    "Mounting": "glintdesign.housing.options",
    "MagnetSize": "glintdesign.housing.options",
    "Bed": "glintdesign.housing.tiling",
    "material": "glintdesign.materials",
    "MATERIALS": "glintdesign.materials",
    "ParameterError": "glintdesign.errors",
    "ParameterLimit": "glintdesign.errors",
}

__all__ = ["PatchVariant", "design_layout", "variant_for_pitch", *_LAZY]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'glintdesign' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
