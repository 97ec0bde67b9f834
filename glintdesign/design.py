"""Making a layout from what a user asks for: grid, span or pitch, optional sizes and code.

The default patch sizes follow the paper's two variants (its "Marker Layout Design" section):
12 mm patches with a 20 mm anchor for the short- to mid-range marker (5 cm spacing, 2–3 m), and
16 mm patches with a 30 mm anchor for the long-range marker (10 cm spacing, up to 4 m). The
variant is chosen by pitch: below :data:`LONG_RANGE_MIN_PITCH_MM` the short/mid one.

Examples
--------
>>> layout, variant = design_layout(grid=3, span=150.0, code=10)
>>> layout.pitch, layout.patch_diameter, layout.anchor_diameter, variant.name
(75.0, 12.0, 20.0, 'short/mid-range')
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from glintdesign.errors import ParameterError
from glintmarkers.errors import LayoutError
from glintmarkers.layout import MAX_GRID, MIN_GRID, Corner, MarkerLayout, bits_to_code

#: Pitches at or above this use the long-range variant (the paper's 10 cm spacing passes at 4 m).
LONG_RANGE_MIN_PITCH_MM = 100.0


@dataclass(frozen=True)
class PatchVariant:
    """Default patch sizes for a range of pitches, with the reading range the paper measured."""

    name: str
    patch_diameter: float
    anchor_diameter: float
    rated_range: str


SHORT_MID_RANGE = PatchVariant("short/mid-range", 12.0, 20.0, "2–3 m")
LONG_RANGE = PatchVariant("long-range", 16.0, 30.0, "up to 4 m")


def variant_for_pitch(pitch: float) -> PatchVariant:
    """The paper's variant for this pitch (mm)."""
    return LONG_RANGE if pitch >= LONG_RANGE_MIN_PITCH_MM else SHORT_MID_RANGE


def design_layout(
    *,
    grid: int,
    span: float | None = None,
    pitch: float | None = None,
    patch_diameter: float | None = None,
    anchor_diameter: float | None = None,
    code: int | None = None,
    bits: str | None = None,
    anchor_corner: Corner = Corner.TOP_RIGHT,
    name: str = "",
    layout_id: int | None = None,
    min_gap: float | None = None,
) -> tuple[MarkerLayout, PatchVariant]:
    """Build a validated layout, filling unset sizes from the paper's variant for its pitch.

    Give ``span`` or ``pitch`` (mm) or both when they agree, and at most one of ``code`` and
    ``bits`` (cell order, bit 0 first). Returns the layout and the variant whose defaults it used.

    Raises
    ------
    UsageError
        When the parameters contradict each other.
    LayoutError
        When the resulting layout breaks a rule (overlap, gap, anchor size, code range).
    """
    if not MIN_GRID <= grid <= MAX_GRID:
        raise LayoutError(f"grid must be between {MIN_GRID} and {MAX_GRID}, got {grid}")
    pitch = _resolve_pitch(grid, span, pitch)
    variant = variant_for_pitch(pitch)
    if code is not None and bits is not None:
        raise ParameterError("code", "give either {code} or {bits}, not both", also=("bits",))
    if bits is not None:
        if len(bits) != grid * grid - 4:
            raise LayoutError(f"bits needs {grid * grid - 4} digits for a {grid}×{grid} grid, got {len(bits)} ({bits!r})")
        code = bits_to_code(bits) if bits else 0
    layout = MarkerLayout(
        grid=grid,
        pitch=pitch,
        patch_diameter=variant.patch_diameter if patch_diameter is None else patch_diameter,
        anchor_diameter=variant.anchor_diameter if anchor_diameter is None else anchor_diameter,
        code=0 if code is None else code,
        anchor_corner=anchor_corner,
        name=name,
        id=layout_id,
        min_gap=min_gap,
    )
    return layout, variant


def _resolve_pitch(grid: int, span: float | None, pitch: float | None) -> float:
    if span is None and pitch is None:
        raise ParameterError("span", "give {span} (centre to centre of adjacent corners) or {pitch}", also=("pitch",))
    if span is None:
        return pitch  # type: ignore[return-value]
    from_span = span / (grid - 1)
    if pitch is not None and not math.isclose(pitch, from_span, rel_tol=1e-6, abs_tol=1e-6):
        raise ParameterError(
            "span",
            f"{{span}} {span:g} mm and {{pitch}} {pitch:g} mm disagree: a {grid}×{grid} grid with that span has "
            f"a {from_span:g} mm pitch; give one of them",
            also=("pitch",),
        )
    return from_span
