"""Human and machine summaries of layouts and libraries, as the CLI prints them."""

from __future__ import annotations

from typing import Any

from glintdesign.design import variant_for_pitch
from glintmarkers.formats import layout_to_dict
from glintmarkers.layout import MarkerLayout
from glintmarkers.library import LayoutLibrary


def describe_layout(layout: MarkerLayout) -> str:
    """A few lines on a layout: sizes, code, dot count, and a text drawing of the dots."""
    variant = variant_for_pitch(layout.pitch)
    defaults = (layout.patch_diameter, layout.anchor_diameter) == (variant.patch_diameter, variant.anchor_diameter)
    sizes = f"{variant.name} defaults, rated {variant.rated_range}" if defaults else "custom sizes"
    title = f"{layout.grid}×{layout.grid} GlintMarker" + (f' "{layout.name}"' if layout.name else "")
    if layout.id is not None:
        title += f" (id {layout.id})"
    lines = [
        title,
        f"  span    {layout.span:g} mm (centre to centre of adjacent corner anchors), pitch {layout.pitch:g} mm",
        f"  patches {layout.patch_diameter:g} mm, orientation anchor {layout.anchor_diameter:g} mm at "
        f"{layout.anchor_corner.value} ({sizes})",
        f"  code    {layout.code} (bits {layout.bits_string or '-'}, cell order, bit 0 first), {layout.dot_count} dots",
        f"  extent  {layout.extent:g} mm square; minimum edge gap {layout.effective_min_gap:g} mm",
        "",
        *("    " + row for row in layout.text_drawing().splitlines()),
        "  (seen from the front: O orientation anchor, o patch, · empty cell)",
    ]
    return "\n".join(lines)


def layout_summary(layout: MarkerLayout) -> dict[str, Any]:
    """The JSON summary of a layout: its fields plus the derived numbers."""
    return {
        **layout_to_dict(layout),
        "span_mm": layout.span,
        "dot_count": layout.dot_count,
        "variant": variant_for_pitch(layout.pitch).name,
    }


def describe_library(library: LayoutLibrary) -> str:
    """A table of a library's entries."""
    header = f"{library.name or '(unnamed library)'}: {len(library)} layouts" + (
        f" — {library.description}" if library.description else ""
    )
    rows = [f"{'id':>4}  {'name':<22} {'grid':<5} {'pitch mm':>8}  {'patch/anchor mm':<15} {'code':>6}  {'dots':>4}  bits"]
    for layout in library:
        sizes = f"{layout.patch_diameter:g}/{layout.anchor_diameter:g}"
        rows.append(
            f"{layout.id:>4}  {layout.name[:22]:<22} {f'{layout.grid}×{layout.grid}':<5} {layout.pitch:>8.4g}  "
            f"{sizes:<15} {layout.code:>6}  {layout.dot_count:>4}  {layout.bits_string or '-'}"
        )
    return "\n".join([header, *rows])
