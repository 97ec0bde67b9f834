"""The glint image model the range checks share: where each patch's glint falls, how big and bright it is.

A marker is placed on the calibration gaze axis at distance D (centre at (0, 0, D) in the head
frame, the wearer fixating it) and turned through the orientation sweep. For every patch:

* its glint pixel is the optics model's exact forward projection of the patch centre
  (``Rig.project_to_glints``), and its footprint diameter g the mean extent of the projected rim;
* its blob is the footprint (a disc: variance g²/16) blurred by the PSF: σ² = σ_psf² + g²/16;
* its integrated signal follows ``glintmarkers.photometry.patch_glint_energy``, the renderer's own (area,
  retroreflection at the observation and entrance angles, 1/D⁴, corneal Fresnel reflectance),
  scaled so that the calibration patch at the calibration distance has a peak of exactly
  ``detection_snr`` noise units; the peak is signal / (2πσ²);
* two glints are *resolved* when their summed profile midway between them falls to half the
  peak: for Gaussian blobs of σ₁ and σ₂ that is a separation ≥ √(8·ln 4)·σ₁₂ ≈ 3.33·σ₁₂ with
  σ₁₂² = (σ₁² + σ₂²)/2 — a threshold from the PSF and the glint size alone. Blooming of saturated
  glints would raise it at short range; it is not modelled (``peak_dn`` shows where it happens).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from glintdesign.checks.settings import CheckSettings
from glintmarkers.frames import marker_points_in_head, rotation_from_angles
from glintmarkers.layout import MarkerLayout, Patch, PatchRole
from glintmarkers.optics import Rig
from glintmarkers.photometry import SHEETINGS, patch_glint_energy

#: Unit offsets of the four rim points used to measure a glint's footprint.
_RIM = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


def marker_pose(orientation_deg: np.ndarray, distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """R_HM and the marker centre (metres) for yaw/pitch/roll on the calibration gaze axis."""
    yaw, pitch, roll = (float(a) for a in orientation_deg)
    return rotation_from_angles(yaw, pitch, roll), np.array([0.0, 0.0, float(distance_m)])


@dataclass(frozen=True)
class GlintImages:
    """Glints of a set of patches over k poses (arrays shaped (k, n) or (k, n, 2)).

    ``signal_dn_px2`` is the integrated glint signal, ``peak_dn`` its unclipped peak above the
    pupil background, ``snr`` the clipped peak over the image noise; ``pair_thresholds_px`` is the
    separation each pair of glints needs to be resolved.
    """

    pixels: np.ndarray
    visible: np.ndarray
    over_pupil: np.ndarray
    footprint_px: np.ndarray
    sigma_px: np.ndarray
    signal_dn_px2: np.ndarray
    peak_dn: np.ndarray
    snr: np.ndarray

    @cached_property
    def separations_px(self) -> np.ndarray:
        """Pairwise glint distances (k, n, n), infinite on the diagonal."""
        diff = self.pixels[:, :, None, :] - self.pixels[:, None, :, :]
        distances = np.linalg.norm(diff, axis=-1)
        n = distances.shape[1]
        distances[:, np.arange(n), np.arange(n)] = np.inf
        return distances

    @cached_property
    def pair_thresholds_px(self) -> np.ndarray:
        variance = self.sigma_px**2
        return RESOLUTION_FACTOR * np.sqrt(0.5 * (variance[:, :, None] + variance[:, None, :]))


#: Separation, in blob standard deviations, at which two equal Gaussian glints dip to half their peak.
RESOLUTION_FACTOR = float(np.sqrt(8.0 * np.log(4.0)))


class GlintModel:
    """Evaluate :class:`GlintImages` of patches for a rig and settings (photometry calibrated once)."""

    def __init__(self, settings: CheckSettings):
        self.settings = settings
        self.rig: Rig = settings.rig
        self.sheeting = SHEETINGS[settings.sheeting]
        reference = Patch(0.0, 0.0, settings.calibration_patch_mm, PatchRole.CORNER, 0, 0)
        energy, sigma = self._energy_and_sigma([reference], settings.orientations(), settings.calibration_distance_m)
        relative_peak = np.quantile(energy / (2.0 * np.pi * sigma**2), 1.0 - settings.calibration_fraction)
        self._peak_per_energy = settings.detection_snr * settings.noise_dn / relative_peak

    def images(self, patches: tuple[Patch, ...] | list[Patch], orientations: np.ndarray, distance_m: float) -> GlintImages:
        """Glints of ``patches`` for every orientation (k, 3) at ``distance_m``."""
        orientations = np.atleast_2d(np.asarray(orientations, dtype=float))
        projection, rim = self._project(patches, orientations, distance_m)
        energy, sigma = self._photometry(patches, orientations, distance_m, projection, rim)
        signal = self._peak_per_energy * energy
        peak = signal / (2.0 * np.pi * sigma**2)
        headroom = self.settings.headroom_dn
        return GlintImages(
            pixels=projection["pixels"],
            visible=projection["visible"],
            over_pupil=projection["over_pupil"],
            footprint_px=rim,
            sigma_px=sigma,
            signal_dn_px2=signal,
            peak_dn=peak,
            snr=np.minimum(peak, headroom) / self.settings.noise_dn,
        )

    # ---- internals -----------------------------------------------------------------------------
    def _energy_and_sigma(self, patches, orientations, distance_m):
        projection, rim = self._project(patches, orientations, distance_m)
        return self._photometry(patches, orientations, distance_m, projection, rim)

    def _project(self, patches, orientations, distance_m):
        """One vectorised projection of every patch centre and rim point for every orientation."""
        centres = np.array([[p.x, p.y] for p in patches])
        radii = np.array([p.diameter / 2.0 for p in patches])
        rims = centres[:, None, :] + radii[:, None, None] * _RIM[None, :, :]
        local = np.concatenate([centres, rims.reshape(-1, 2)])
        head = np.stack([marker_points_in_head(local, *marker_pose(o, distance_m)) for o in orientations])
        k, n = len(orientations), len(patches)
        glints = self.rig.project_to_glints(head.reshape(-1, 3))
        pixels = glints.pixels.reshape(k, -1, 2)
        rim_px = pixels[:, n:].reshape(k, n, 4, 2)
        footprint = 0.5 * (
            np.linalg.norm(rim_px[:, :, 0] - rim_px[:, :, 1], axis=-1)
            + np.linalg.norm(rim_px[:, :, 2] - rim_px[:, :, 3], axis=-1)
        )
        projection = {
            "pixels": pixels[:, :n],
            "visible": glints.visible.reshape(k, -1)[:, :n],
            "over_pupil": glints.over_pupil.reshape(k, -1)[:, :n],
            "reflection_mm": glints.reflection_points_head_mm.reshape(k, -1, 3)[:, :n],
            "points_mm": head[:, :n] * 1000.0,
        }
        return projection, footprint

    def _photometry(self, patches, orientations, distance_m, projection, footprint):
        rig = self.rig
        normals = np.stack([marker_pose(o, distance_m)[0][:, 2] for o in orientations])[:, None, :]
        diameters = np.array([p.diameter for p in patches])[None, :]
        energy, _ = patch_glint_energy(
            projection["points_mm"],
            projection["reflection_mm"],
            normals,
            diameters,
            rig.camera_position,
            rig.led_position,
            self.sheeting,
        )
        sigma = np.sqrt(self.settings.psf_sigma_px**2 + footprint**2 / 16.0)
        return energy, sigma


def full_grid(layout: MarkerLayout) -> MarkerLayout:
    """The same geometry with every cell filled: the superset of every code's patches."""
    return replace(layout, code=(1 << layout.n_bits) - 1, id=None, name="")


def geometries(library) -> dict[tuple, list[MarkerLayout]]:
    """The library's layouts grouped by geometry (grid, pitch, sizes, anchor corner)."""
    groups: dict[tuple, list[MarkerLayout]] = {}
    for layout in library:
        key = (layout.grid, round(layout.pitch, 3), layout.patch_diameter, layout.anchor_diameter, layout.anchor_corner.value)
        groups.setdefault(key, []).append(layout)
    return groups


def describe_geometry(layout: MarkerLayout) -> str:
    """``3×3, 150 mm span, 12/20 mm``."""
    return f"{layout.grid}×{layout.grid}, {layout.span:g} mm span, {layout.patch_diameter:g}/{layout.anchor_diameter:g} mm"
