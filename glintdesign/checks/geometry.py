"""Geometry and symmetry: gaps between patches, and codes whose dots alone do not fix the orientation."""

from __future__ import annotations

import math

from glintdesign import codes
from glintdesign.checks.report import CheckResult, Status
from glintdesign.naming import marker_ref
from glintmarkers.layout import MarkerLayout, corner_cells, default_min_gap
from glintmarkers.library import LayoutLibrary

CHECK = "geometry"
TITLE = "Geometry and symmetry"
_SHOWN = 8


def smallest_gap_mm(layout: MarkerLayout) -> float:
    """The smallest edge-to-edge gap between any two patches of ``layout``, mm (infinite for one patch)."""
    patches = layout.patches()
    return min(
        (
            math.hypot(a.x - b.x, a.y - b.y) - (a.diameter + b.diameter) / 2.0
            for i, a in enumerate(patches)
            for b in patches[i + 1 :]
        ),
        default=math.inf,
    )


def symmetric_turns(layout: MarkerLayout) -> tuple[int, ...]:
    """Quarter-turns (1–3) that map the dot pattern onto itself when the anchor's size is ignored.

    For such a code the four corners and the bits look the same after the turn, so only the
    anchor's brightness tells the orientation.
    """
    return tuple(k for k in (1, 2, 3) if codes.rotate_code(layout.code, layout.grid, k) == layout.code)


def check_geometry(library: LayoutLibrary) -> CheckResult:
    """Overlaps and gaps per layout, and the codes whose dot pattern is symmetric without the anchor."""
    worst_gap, worst_layout = math.inf, None
    symmetric = []
    for layout in library:
        gap = smallest_gap_mm(layout)
        if gap < worst_gap:
            worst_gap, worst_layout = gap, layout
        turns = symmetric_turns(layout)
        if turns:
            symmetric.append((layout, turns))
    details = []
    status = Status.PASS
    recommended = default_min_gap(worst_layout.patch_diameter) if worst_layout is not None else 0.0
    if worst_layout is not None and worst_gap <= 0:
        status = Status.FAIL
        details.append(f"{marker_ref(worst_layout)}: patches overlap by {-worst_gap:.3g} mm")
    elif worst_layout is not None and worst_gap < recommended:
        status = Status.WARN
        details.append(
            f"{marker_ref(worst_layout)}: patches only {worst_gap:.3g} mm apart edge to edge, below the recommended "
            f"{recommended:.3g} mm (cutting and weeding small gaps tears the sheeting)"
        )
    if symmetric:
        status = Status.worst([status, Status.WARN])
        shown = ", ".join(
            f"{marker_ref(layout)} ({'' if layout.id is None else f'code {layout.code}, '}{'/'.join(str(90 * k) for k in turns)}°)"
            for layout, turns in symmetric[:_SHOWN]
        )
        details.append(
            f"{len(symmetric)} of {len(library)} codes look the same after a turn when the anchor's size is ignored, "
            f"so their orientation rests on the anchor's brightness alone: {shown}" + (" …" if len(symmetric) > _SHOWN else "")
        )
    corners = len(corner_cells(library.layouts[0].grid)) if len(library) else 0
    numbers = {
        "layouts": len(library),
        "smallest_gap_mm": None if worst_layout is None else round(worst_gap, 3),
        "recommended_gap_mm": round(recommended, 3),
        "corner_anchors": corners,
        "symmetric_codes": len(symmetric),
        "symmetric_ids": [layout.id for layout, _ in symmetric],
    }
    summary = (
        f"smallest gap {numbers['smallest_gap_mm']} mm (recommended ≥ {recommended:.3g} mm); "
        f"{len(symmetric)} of {len(library)} codes symmetric without the anchor"
    )
    return CheckResult(CHECK, TITLE, status, summary, numbers, tuple(details))
