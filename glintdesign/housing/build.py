"""Build the solids of a planned housing (imports build123d).

:func:`build_plan` builds the solid of every part of a
:class:`~glintdesign.housing.plan.HousingPlan`; ``glint-design housing`` plans every housing first
(:func:`~glintdesign.housing.plan.plan_housing`, which needs no CAD kernel, so bad options and
existing outputs are refused before anything is built) and then calls it. :func:`build_housing`
does both in one call for scripts and benchmarks. Tiles are cut from one solid of the whole
plate, so they match it exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from glintdesign.housing import solids
from glintdesign.housing.geometry import PlateGeometry, Pocket, WindowFrame
from glintdesign.housing.options import HousingOptions, Style
from glintdesign.housing.plan import Bounds, HousingPlan, PartKind, PartPlan, plan_housing
from glintdesign.housing.tiling import Bed, Puck, Tile
from glintmarkers.layout import MarkerLayout


@dataclass(frozen=True)
class HousingPart:
    """A planned part and its solid (a build123d ``Part`` or ``Compound``)."""

    plan: PartPlan
    solid: Any

    @property
    def name(self) -> str:
        return self.plan.name

    @property
    def bounds(self) -> Bounds:
        return self.plan.bounds

    @property
    def pockets(self) -> tuple[Pocket, ...]:
        return self.plan.pockets

    @property
    def footprint(self) -> tuple[float, float]:
        return self.plan.footprint


@dataclass(frozen=True)
class Housing:
    """A housing plan with every part built."""

    plan: HousingPlan
    parts: tuple[HousingPart, ...]

    @property
    def layout(self) -> MarkerLayout:
        return self.plan.layout

    @property
    def plate(self) -> PlateGeometry:
        return self.plan.plate

    @property
    def style(self) -> Style:
        return self.plan.style

    @property
    def tiles(self) -> tuple[Tile, ...]:
        return self.plan.tiles

    @property
    def pucks(self) -> tuple[Puck, ...]:
        return self.plan.pucks

    @property
    def frame(self) -> WindowFrame | None:
        return self.plan.frame

    @property
    def notes(self) -> tuple[str, ...]:
        return self.plan.notes


def build_housing(layout: MarkerLayout, options: HousingOptions, bed: Bed | None = None, style: Style = Style.PLATE) -> Housing:
    """Plan and build the housing of ``layout`` for ``bed`` (see :func:`plan_housing`)."""
    return build_plan(plan_housing(layout, options, bed, style))


def build_plan(plan: HousingPlan) -> Housing:
    """Build the solid of every part of ``plan``."""
    options = plan.plate.options
    whole = None
    built = []
    for part in plan.parts:
        if part.kind is PartKind.TILE:
            whole = whole if whole is not None else solids.plate_solid(plan.plate)
            solid = solids.tile_solid(whole, plan.plate, part.tile)
        elif part.kind is PartKind.PUCKS:
            solid = solids.pucks_solid(part.pucks, options.thickness, options.chamfer)
        elif part.kind is PartKind.WINDOW_FRAME:
            solid = solids.window_frame_solid(plan.frame)
        else:
            solid = solids.plate_solid(plan.plate)
        built.append(HousingPart(part, solid))
    return Housing(plan, tuple(built))
