"""Resolvability at range: are neighbouring glints far enough apart, and bright enough, to be found?"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from glintdesign.checks.glints import GlintModel, describe_geometry, full_grid, geometries
from glintdesign.checks.report import CheckResult, Status
from glintdesign.checks.settings import CheckSettings
from glintmarkers.layout import MarkerLayout
from glintmarkers.library import LayoutLibrary

CHECK = "resolvability"
TITLE = "Resolvability at range"


@dataclass(frozen=True)
class Resolvability:
    """Resolvability of one geometry's layouts at one distance, over the orientation sweep.

    ``margin`` is the worst separation / threshold over every layout, pair and orientation
    (< 1: some neighbouring glints merge); ``detectable_fraction`` the fraction of orientations in
    which every glint of the full grid is visible (on the corneal cap) and reaches the detection SNR.
    """

    distance_m: float
    min_separation_px: float
    threshold_px: float
    margin: float
    worst_orientation: tuple[float, float]
    worst_pair_cells: tuple[tuple[int, int], tuple[int, int]]
    worst_layout_id: int | None
    detectable_fraction: float
    min_snr: float
    median_snr: float
    visible_fraction: float
    over_pupil_fraction: float

    def status(self, settings: CheckSettings) -> Status:
        if self.margin < 1.0 or self.detectable_fraction < settings.detectable_warn:
            return Status.FAIL
        if self.detectable_fraction < settings.detectable_pass:
            return Status.WARN
        return Status.PASS

    def to_dict(self) -> dict:
        return {
            "distance_m": self.distance_m,
            "min_separation_px": round(self.min_separation_px, 3),
            "threshold_px": round(self.threshold_px, 3),
            "margin": round(self.margin, 3),
            "worst_orientation_yaw_pitch_deg": list(self.worst_orientation),
            "worst_pair_cells": [list(cell) for cell in self.worst_pair_cells],
            "worst_layout_id": self.worst_layout_id,
            "detectable_fraction": round(self.detectable_fraction, 3),
            "min_snr": round(self.min_snr, 2),
            "median_snr": round(self.median_snr, 2),
            "visible_fraction": round(self.visible_fraction, 3),
            "over_pupil_fraction": round(self.over_pupil_fraction, 3),
        }


def evaluate(layouts: list[MarkerLayout], distance_m: float, settings: CheckSettings, model: GlintModel) -> Resolvability:
    """Resolvability of layouts that share one geometry, at ``distance_m``."""
    grid_layout = full_grid(layouts[0])
    patches = grid_layout.patches()
    orientations = settings.orientations()
    images = model.images(patches, orientations, distance_m)
    margins = images.separations_px / images.pair_thresholds_px  # (k, n, n)
    margins = np.where(np.isnan(margins), np.inf, margins)  # a glint with no reflection point counts as undetectable below
    pair_margin = margins.min(axis=0)
    pair_pose = margins.argmin(axis=0)
    cell_index = {(p.row, p.col): i for i, p in enumerate(patches)}
    best = (np.inf, None, None)
    for layout in layouts:
        filled = np.zeros(len(patches), dtype=bool)
        filled[[cell_index[(p.row, p.col)] for p in layout.patches()]] = True
        masked = np.where(filled[:, None] & filled[None, :], pair_margin, np.inf)
        flat = int(np.argmin(masked))
        if masked.flat[flat] < best[0]:
            best = (float(masked.flat[flat]), np.unravel_index(flat, masked.shape), layout.id)
    margin, (i, j), layout_id = best
    pose = int(pair_pose[i, j])
    snr = images.snr
    detectable = ((snr >= settings.detection_snr) & images.visible).all(axis=1)
    return Resolvability(
        distance_m=float(distance_m),
        min_separation_px=float(images.separations_px[pose, i, j]),
        threshold_px=float(images.pair_thresholds_px[pose, i, j]),
        margin=margin,
        worst_orientation=(float(orientations[pose, 0]), float(orientations[pose, 1])),
        worst_pair_cells=((patches[i].row, patches[i].col), (patches[j].row, patches[j].col)),
        worst_layout_id=layout_id,
        detectable_fraction=float(detectable.mean()),
        min_snr=float(snr.min()),
        median_snr=float(np.median(snr)),
        visible_fraction=float(images.visible.all(axis=1).mean()),
        over_pupil_fraction=float(images.over_pupil.all(axis=1).mean()),
    )


def check_resolvability(library: LayoutLibrary, settings: CheckSettings, model: GlintModel) -> CheckResult:
    """Smallest glint separation at the far distance and worst orientation vs the threshold; glint SNR."""
    numbers, details, statuses, parts = {}, [], [], []
    for layouts in geometries(library).values():
        result = evaluate(layouts, settings.far_m, settings, model)
        status = result.status(settings)
        statuses.append(status)
        name = describe_geometry(layouts[0])
        numbers[name] = result.to_dict()
        yaw, pitch = result.worst_orientation
        parts.append(
            f"{name}: at {settings.far_m:g} m the closest glints are {result.min_separation_px:.2f} px apart "
            f"(yaw {yaw:+.0f}°, pitch {pitch:+.0f}°) vs {result.threshold_px:.2f} px needed; every glint detectable "
            f"in {result.detectable_fraction:.0%} of orientations"
        )
        if result.margin < 1.0:
            details.append(
                f"{name}: neighbouring glints (cells {result.worst_pair_cells[0]} and {result.worst_pair_cells[1]}"
                f"{'' if result.worst_layout_id is None else f', id {result.worst_layout_id}'}) merge at {settings.far_m:g} m: {result.min_separation_px:.2f} px < "
                f"{result.threshold_px:.2f} px; increase the pitch or shorten the range"
            )
        if result.detectable_fraction < settings.detectable_pass:
            details.append(
                f"{name}: at {settings.far_m:g} m some glint stays below SNR {settings.detection_snr:g} in "
                f"{1 - result.detectable_fraction:.0%} of orientations (min SNR {result.min_snr:.1f}); use larger "
                f"patches or brighter sheeting"
            )
        if result.visible_fraction < 1.0:
            details.append(f"{name}: some glints fall off the corneal cap in {1 - result.visible_fraction:.0%} of orientations")
    numbers["model"] = {
        "psf_sigma_px": settings.psf_sigma_px,
        "threshold_rule": "separation ≥ 3.33·σ, σ² = σ_psf² + footprint²/16 (dip to half the peak)",
        "detection_snr": settings.detection_snr,
        "sheeting": settings.sheeting,
    }
    return CheckResult(CHECK, TITLE, Status.worst(statuses), "; ".join(parts), numbers, tuple(details))
