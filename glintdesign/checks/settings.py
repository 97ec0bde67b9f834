"""What the checks assume: the glint image model (rig, blur, photometry, sweep), the range and the thresholds.

The imaging part is :class:`glintmarkers.glint_model.GlintImaging`, the model the runtime
detector derives its scales from; :class:`CheckSettings` adds the working range and the verdicts.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from glintmarkers.errors import UsageError
from glintmarkers.glint_model import GlintImaging


@dataclass(frozen=True)
class CheckSettings(GlintImaging):
    """Settings of :func:`glintdesign.checks.run_checks` (distances in metres, angles in degrees).

    The imaging model's fields (``rig``, ``psf_sigma_px``, ``sheeting``, ``noise_dn``,
    ``headroom_dn``, ``detection_snr``, the photometric calibration and the orientation sweep
    ``yaw_limit_deg``, ``pitch_limit_deg``, ``sweep_step_deg``) are
    :class:`~glintmarkers.glint_model.GlintImaging`'s; the checks add:

    Parameters
    ----------
    near_m, far_m : float
        The working range; resolvability is judged at ``far_m``, pose quality at near, middle and far.
    detectable_pass, detectable_warn : float
        Fraction of the sweep's orientations in which every glint must reach ``detection_snr``
        for the SNR part of resolvability to pass / to only warn.
    glint_noise_px : float
        Glint localisation noise (standard deviation per coordinate) for pose quality, pixels.
    ippe_trials : int
        Monte Carlo frames per distance and orientation for the IPPE flip fraction.
    seed : int
        Seed of the Monte Carlo noise.
    anchor_ratio_warn : float
        Warn when the anchor is less than this many times brighter than a corner.
    orientation_std_warn_deg, orientation_std_fail_deg : float
        Median Cramér–Rao std of yaw or pitch over the sweep above which pose quality warns / fails.
    distance_std_warn, distance_std_fail : float
        The same for distance, as a fraction of the distance.
    flip_warn_fraction : float
        Warn when IPPE picks the wrong of its two solutions in more than this fraction of frames.
    """

    near_m: float = 2.0
    far_m: float = 4.0
    detectable_pass: float = 0.95
    detectable_warn: float = 0.80
    glint_noise_px: float = 0.2
    ippe_trials: int = 60
    seed: int = 0
    anchor_ratio_warn: float = 2.0
    orientation_std_warn_deg: float = 10.0
    orientation_std_fail_deg: float = 30.0
    distance_std_warn: float = 0.05
    distance_std_fail: float = 0.15
    flip_warn_fraction: float = 0.25

    def __post_init__(self) -> None:
        if not 0 < self.near_m <= self.far_m:
            raise UsageError(f"range must satisfy 0 < near ≤ far, got {self.near_m:g} m..{self.far_m:g} m")
        flag = "--glint-noise"  # the setting as `glint-design check` names it
        if not 0 < self.glint_noise_px < np.inf:
            raise UsageError(f"{flag} must be a positive number, got {self.glint_noise_px:g}")
        super().__post_init__()  # the imaging model's PSF, noise and sheeting

    @property
    def pose_distances_m(self) -> tuple[float, ...]:
        """Near, middle and far of the range (2, 3 and 4 m by default)."""
        return tuple(float(d) for d in np.unique(np.round(np.linspace(self.near_m, self.far_m, 3), 6)))

    def describe(self) -> dict[str, Any]:
        """The settings as JSON-ready numbers (the rig summarised)."""
        values = {key: value for key, value in asdict(self).items() if key != "rig"}
        K = self.rig.camera.matrix
        values["rig"] = {
            "image": [self.rig.camera.width, self.rig.camera.height],
            "focal_px": round(float(K[0, 0]), 2),
            "camera_position_head_mm": [round(v, 2) for v in self.rig.camera_position_head_mm],
            "cornea_radius_mm": self.rig.eye.cornea_radius_mm,
        }
        return values
