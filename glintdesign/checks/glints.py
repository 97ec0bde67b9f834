"""The glint image model the range checks share, from ``glintmarkers.glint_model``, and how they group layouts.

Where each patch's glint falls, how big and bright it is and when two glints resolve is the
core's :class:`~glintmarkers.glint_model.GlintModel` (the runtime detector derives its scales
from the same model); a check builds it from its :class:`~glintdesign.checks.settings.CheckSettings`,
which are a :class:`~glintmarkers.glint_model.GlintImaging`. Blooming of saturated glints would
raise the resolution threshold at short range; it is not modelled (``peak_dn`` shows where it happens).
"""

from __future__ import annotations

from glintmarkers.glint_model import RESOLUTION_FACTOR, GlintModel, full_grid, geometries
from glintmarkers.layout import MarkerLayout

__all__ = ["RESOLUTION_FACTOR", "GlintModel", "describe_geometry", "full_grid", "geometries"]


def describe_geometry(layout: MarkerLayout) -> str:
    """``3×3, 150 mm span, 12/20 mm``."""
    return f"{layout.grid}×{layout.grid}, {layout.span:g} mm span, {layout.patch_diameter:g}/{layout.anchor_diameter:g} mm"
