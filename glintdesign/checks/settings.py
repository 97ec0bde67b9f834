"""What the checks assume: the rig, the range, the sweep, the glint image model and the thresholds."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from glintmarkers.errors import UsageError
from glintmarkers.optics import Rig
from glintmarkers.sim.render import RenderSettings


@dataclass(frozen=True)
class CheckSettings:
    """Settings of :func:`glintdesign.checks.run_checks` (distances in metres, angles in degrees).

    Parameters
    ----------
    rig : Rig
        Eye camera, eye and LED (default: the paper's prototype).
    near_m, far_m : float
        The working range; resolvability is judged at ``far_m``, pose quality at near, middle and far.
    yaw_limit_deg, pitch_limit_deg, sweep_step_deg : float
        The orientation sweep (the paper's robot arm: yaw ±45°, pitch ±30°).
    psf_sigma_px : float
        Standard deviation of the camera's blur on a glint, pixels; by default the renderer's
        (``RenderSettings.blur_sigma_px``: lens PSF 1.0 px, defocus disc of radius 0.8 px and pixel
        integration in quadrature, ≈ 1.115 px), so that checks and renders agree.
    sheeting : str
        Retroreflective material of every patch (``glintmarkers.photometry.SHEETINGS``).
    noise_dn : float
        Image noise on the pupil background (shot noise of ≈ 22 DN plus read noise), DN.
    headroom_dn : float
        Glint headroom above the pupil background before clipping (255 − 22 DN).
    detection_snr : float
        Peak signal-to-noise a glint needs to be detected reliably.
    calibration_patch_mm, calibration_distance_m, calibration_fraction : float
        The photometric calibration: this patch at this distance reaches ``detection_snr`` in this
        fraction of the sweep's orientations (the paper's patch-size study: 16 mm patches were
        detected in 89–91 % of frames at 5 m).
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

    rig: Rig = field(default_factory=Rig.paper_prototype)
    near_m: float = 2.0
    far_m: float = 4.0
    yaw_limit_deg: float = 45.0
    pitch_limit_deg: float = 30.0
    sweep_step_deg: float = 15.0
    psf_sigma_px: float = RenderSettings().blur_sigma_px
    sheeting: str = "diamond-grade"
    noise_dn: float = 5.0
    headroom_dn: float = 233.0
    detection_snr: float = 5.0
    calibration_patch_mm: float = 16.0
    calibration_distance_m: float = 5.0
    calibration_fraction: float = 0.90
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
        for label, value in (
            ("--glint-noise", self.glint_noise_px),
            ("the PSF sigma", self.psf_sigma_px),
            ("the image noise", self.noise_dn),
        ):
            if not 0 < value < np.inf:
                raise UsageError(f"{label} must be a positive number, got {value:g}")
        from glintmarkers.photometry import SHEETINGS

        if self.sheeting not in SHEETINGS:
            raise UsageError(f"unknown sheeting {self.sheeting!r} (known: {', '.join(SHEETINGS)})")

    @property
    def pose_distances_m(self) -> tuple[float, ...]:
        """Near, middle and far of the range (2, 3 and 4 m by default)."""
        return tuple(float(d) for d in np.unique(np.round(np.linspace(self.near_m, self.far_m, 3), 6)))

    def orientations(self) -> np.ndarray:
        """The sweep as (k, 3) yaw, pitch, roll in degrees (roll 0), limits included."""
        yaws = _symmetric_steps(self.yaw_limit_deg, self.sweep_step_deg)
        pitches = _symmetric_steps(self.pitch_limit_deg, self.sweep_step_deg)
        grid = np.array([(yaw, pitch, 0.0) for yaw in yaws for pitch in pitches])
        return grid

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


def _symmetric_steps(limit: float, step: float) -> np.ndarray:
    count = max(1, int(np.ceil(limit / step - 1e-9)))
    return np.linspace(-limit, limit, 2 * count + 1)
