"""The farthest distance at which every range check (resolvability, glint SNR, pose bounds) passes."""

from __future__ import annotations

from glintdesign.checks import pose, resolvability
from glintdesign.checks.glints import GlintModel, geometries
from glintdesign.checks.report import Status
from glintdesign.checks.settings import CheckSettings
from glintmarkers.library import LayoutLibrary

#: Distance step of the scan, metres, and where it gives up.
STEP_M = 0.25
MAX_DISTANCE_M = 12.0


def passes_at(library: LayoutLibrary, distance_m: float, settings: CheckSettings, model: GlintModel) -> bool:
    """Whether every geometry of ``library`` passes resolvability, SNR and the Cramér–Rao limits at ``distance_m``."""
    for layouts in geometries(library).values():
        if resolvability.evaluate(layouts, distance_m, settings, model).status(settings) is not Status.PASS:
            return False
        if pose.evaluate(layouts[0], distance_m, settings, flips=False).status(settings) is not Status.PASS:
            return False
    return True


def farthest_passing_distance(library: LayoutLibrary, settings: CheckSettings, model: GlintModel) -> float | None:
    """Scan outward from the near end of the range in 0.25 m steps; the last distance before the first failure.

    ``None`` when the range checks already fail at the near distance.
    """
    distance, last = settings.near_m, None
    while distance <= MAX_DISTANCE_M + 1e-9:
        if not passes_at(library, distance, settings, model):
            break
        last = distance
        distance = round(distance + STEP_M, 6)
    return last
