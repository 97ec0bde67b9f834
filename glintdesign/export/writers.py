"""The registry of output formats and the options every writer takes.

A writer is a module ``glintdesign.export.<format>`` with ``SUFFIX`` and
``render(document, options) -> tuple[bytes, ...]``: one entry per file (PDF puts every page in
one file; SVG and DXF write a file per page). Writers are imported only when used, so reportlab loads only for PDF output.

Examples
--------
>>> check_formats(["pdf", "svg"])
('pdf', 'svg')
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from glintdesign.errors import ParameterError
from glintmarkers.errors import UsageError

#: Output formats by name; each is the module of the same name in this package.
FORMATS = ("pdf", "svg", "dxf")
SVG_PROFILES = ("standard", "cricut")


@dataclass(frozen=True)
class RenderOptions:
    """How to render a document.

    Parameters
    ----------
    svg_profile : str
        ``standard`` (mm units, every operation) or ``cricut`` (inches at 72 units per inch,
        cut paths only, as Cricut Design Space imports them).
    printer_scale : tuple of float
        PDF only: X and Y factors that correct a printer measured off (print the ruler, measure
        it: 99.5 mm → 1.005).
    print_then_cut : str or None
        ``cricut``: cricut SVG pages keep their printed artwork in a ``print`` group for Design
        Space's Print Then Cut (the pages themselves come from
        :func:`glintdesign.export.profiles.print_then_cut_page`).
    """

    svg_profile: str = "standard"
    printer_scale: tuple[float, float] = (1.0, 1.0)
    print_then_cut: str | None = None

    def __post_init__(self) -> None:
        from glintdesign.export.profiles import PRINT_THEN_CUT

        if self.svg_profile not in SVG_PROFILES:
            raise ParameterError("svg_profile", f"unknown SVG profile {self.svg_profile!r} (known: {', '.join(SVG_PROFILES)})")
        if len(self.printer_scale) != 2 or not all(0.5 <= s <= 2.0 for s in self.printer_scale):
            raise ParameterError("printer_scale", f"printer scale factors must be between 0.5 and 2, got {self.printer_scale!r}")
        if self.print_then_cut is not None and self.print_then_cut not in PRINT_THEN_CUT:
            raise ParameterError(
                "print_then_cut", f"print then cut is for {' or '.join(PRINT_THEN_CUT)}, got {self.print_then_cut!r}"
            )


def check_formats(names: Iterable[str]) -> tuple[str, ...]:
    """Validate format names (case-insensitive), keeping their order and dropping repeats."""
    out: list[str] = []
    for name in names:
        key = name.strip().lower().lstrip(".")
        if key not in FORMATS:
            raise UsageError(f"unknown format {name!r} (known: {', '.join(FORMATS)})")
        if key not in out:
            out.append(key)
    if not out:
        raise UsageError(f"no output format given (known: {', '.join(FORMATS)})")
    return tuple(out)


def writer(name: str) -> ModuleType:
    """The writer module of format ``name``."""
    return importlib.import_module(f"glintdesign.export.{check_formats([name])[0]}")


def file_names(stem: Path, suffix: str, count: int) -> tuple[Path, ...]:
    """``stem.svg`` for one file, ``stem-1.svg``, ``stem-2.svg``… for several."""
    if count == 1:
        return (stem.with_name(stem.name + suffix),)
    return tuple(stem.with_name(f"{stem.name}-{i}{suffix}") for i in range(1, count + 1))


def parse_printer_scale(text: str) -> tuple[float, float]:
    """Read ``--printer-scale``: ``1.005`` (both axes) or ``1.005,0.998`` (X,Y)."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise ParameterError(
            "printer_scale", f"printer scale {text!r} cannot be read; give X,Y factors such as 1.0,1.005"
        ) from None
    if len(values) == 1:
        values = values * 2
    if len(values) != 2:
        raise ParameterError("printer_scale", f"printer scale takes one factor or two (X,Y), got {text!r}")
    RenderOptions(printer_scale=values)
    return values
