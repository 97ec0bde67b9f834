"""How bright a patch's glint is: retroreflection, distance, corneal Fresnel reflectance.

The LED lights a patch with irradiance ∝ 1/D²; the sheeting sends back a luminous intensity
R_A(α, β) · E · A toward the source, which reaches the eye with irradiance ∝ R_A · A / D⁴; the
tear film reflects the fraction ρ(θᵢ) of it into the camera, where the glint's *integrated*
signal (DN · px) is proportional to that irradiance. So relative to a reference patch,

    energy = energy_ref · (A / A_ref) · R_A(α, β) / R_A(α_ref, 0) · (D_ref / D)⁴ · ρ(θᵢ) / ρ(0).

``energy_ref`` (a render setting) is the integrated signal of the reference: a 16 mm patch of
wide-angle prismatic sheeting at 3 m, observation angle 0.4°, facing the eye, at normal
incidence on the cornea. α is the observation angle (LED–patch–eye), β the entrance angle (patch
normal to the eye), θᵢ the angle of incidence on the cornea.

R_A values (cd·lx⁻¹·m⁻², white, entrance −4°) at 0.2° and 0.5° observation are ASTM D4956 type
minima and 3M bulletins 983/3970 (see ``optics.md``); between and beyond they follow a power law in
α; the entrance-angle falloff is cos(β)^k fitted to the sheeting's 30° entrance value.

One geometry for every consumer: :func:`patch_glint_energy` takes the patch centres and their
reflection points on the cornea (``Rig.project_to_glints``) and derives α, β, θᵢ and D from
them, so the renderer (:mod:`glintmarkers.sim.render`) and the designer's range checks
(``glintdesign.checks.glints``) cannot disagree about how bright a glint is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Refractive index of the tear film at 850 nm.
TEAR_FILM_INDEX = 1.336
REFERENCE_DIAMETER_MM = 16.0
REFERENCE_DISTANCE_M = 3.0
REFERENCE_OBSERVATION_DEG = 0.4


@dataclass(frozen=True)
class Sheeting:
    """A retroreflective material: R_A at 0.2° and 0.5° observation, and at 30° entrance
    relative to −4° entrance."""

    name: str
    ra_02: float
    ra_05: float
    entrance_30_ratio: float

    def coefficient(self, observation_deg, entrance_deg=0.0) -> np.ndarray:
        """R_A (cd·lx⁻¹·m⁻²) at the given observation and entrance angles (degrees)."""
        alpha = np.maximum(np.asarray(observation_deg, float), 0.1)
        slope = math.log(self.ra_05 / self.ra_02) / math.log(0.5 / 0.2)
        ra = self.ra_02 * (alpha / 0.2) ** slope
        k = math.log(self.entrance_30_ratio) / math.log(math.cos(math.radians(30.0)))
        cos_b = np.clip(np.cos(np.radians(np.asarray(entrance_deg, float))), 0.0, 1.0)
        return ra * cos_b**k


SHEETINGS = {
    "engineer": Sheeting("engineer", 70.0, 30.0, 0.43),
    "high-intensity": Sheeting("high-intensity", 250.0, 95.0, 0.70),
    "diamond-grade": Sheeting("diamond-grade", 800.0, 460.0, 0.72),
    "long-distance": Sheeting("long-distance", 800.0, 200.0, 0.60),
}

#: Sheeting products (the designer's ``--material`` presets, ``glintdesign.materials``) → the
#: photometry class above that models them. Product photometry is not in this table: each maps
#: to the ASTM D4956 class of its construction (glass-bead films to the engineer-grade class, a
#: conservative floor).
MATERIAL_SHEETINGS = {
    "3m-983": "diamond-grade",
    "3m-7610": "engineer",
    "oralite-5900": "high-intensity",
    "glass-bead": "engineer",
}


def fresnel_reflectance(incidence_deg, index: float = TEAR_FILM_INDEX) -> np.ndarray:
    """Unpolarised Fresnel reflectance of the tear film (≈ 2.1 % at normal incidence)."""
    ti = np.radians(np.clip(np.asarray(incidence_deg, float), 0.0, 89.9))
    tt = np.arcsin(np.sin(ti) / index)
    ci, ct = np.cos(ti), np.cos(tt)
    rs = ((ci - index * ct) / (ci + index * ct)) ** 2
    rp = ((ct - index * ci) / (ct + index * ci)) ** 2
    return 0.5 * (rs + rp)


def relative_glint_energy(
    diameter_mm, distance_m, observation_deg, entrance_deg, incidence_deg, sheeting: Sheeting
) -> np.ndarray:
    """Integrated glint signal relative to the reference patch (see the module docstring)."""
    area = (np.asarray(diameter_mm, float) / REFERENCE_DIAMETER_MM) ** 2
    ra = sheeting.coefficient(observation_deg, entrance_deg) / sheeting.coefficient(REFERENCE_OBSERVATION_DEG)
    falloff = (REFERENCE_DISTANCE_M / np.asarray(distance_m, float)) ** 4
    fresnel = fresnel_reflectance(incidence_deg) / fresnel_reflectance(0.0)
    return area * ra * falloff * fresnel


def patch_glint_energy(
    patch_points_mm: np.ndarray,
    reflection_points_mm: np.ndarray,
    normals: np.ndarray,
    diameters_mm: np.ndarray,
    camera_position_mm: np.ndarray,
    led_position_mm: np.ndarray,
    sheeting: Sheeting,
) -> tuple[np.ndarray, np.ndarray]:
    """Relative glint energy of patches seen through their corneal reflection points, and whether each faces the eye.

    All positions in one frame (millimetres, e.g. the head frame); arrays broadcast over leading
    axes with the last axis of size 3. ``normals`` are the patches' front normals. The light
    reaches the eye at the reflection point S, so the patch-to-eye direction is S − P; the
    observation angle α is between the LED and S as seen from P; the entrance angle β between
    the normal and S − P; the angle of incidence on the cornea is half the angle between the
    camera and the patch seen from S (the law of reflection). A patch that turns its back on the
    eye returns nothing (energy 0, ``faces`` false).
    """
    P = np.asarray(patch_points_mm, float)
    S = np.asarray(reflection_points_mm, float)
    to_eye = S - P
    normals = np.broadcast_to(np.asarray(normals, float), to_eye.shape)
    observation = angle_between_deg(np.asarray(led_position_mm, float) - P, to_eye)
    entrance = angle_between_deg(normals, to_eye)
    incidence = 0.5 * angle_between_deg(np.asarray(camera_position_mm, float) - S, P - S)
    distance_m = np.linalg.norm(to_eye, axis=-1) / 1000.0
    energy = relative_glint_energy(diameters_mm, distance_m, observation, entrance, incidence, sheeting)
    faces = np.sum(to_eye * normals, axis=-1) > 0
    return np.where(faces, energy, 0.0), faces


def observation_angle_deg(
    patch_points_mm: np.ndarray, reflection_points_mm: np.ndarray, led_position_mm: np.ndarray
) -> np.ndarray:
    """The observation angle α (LED–patch–eye) of each patch, degrees."""
    P = np.asarray(patch_points_mm, float)
    return angle_between_deg(np.asarray(led_position_mm, float) - P, np.asarray(reflection_points_mm, float) - P)


def angle_between_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Row-wise angle between vectors (degrees)."""
    u = np.asarray(u, float)
    v = np.asarray(v, float)
    c = np.sum(u * v, axis=-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
