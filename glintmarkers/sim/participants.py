"""Simulated participants: eye parameters, glasses fit and appearance drawn by seed.

Participant 0 is the nominal eye of ``optics.md`` on the paper prototype rig with mid-range
appearance; participant N ≥ 1 is drawn from the distributions below with
``numpy.random.default_rng([20260, N])``, so the same N always gives the same person.

=========================  ==============================  ==========================================
parameter                  distribution                    source
=========================  ==============================  ==========================================
cornea radius              N(7.8, 0.25) mm, clip 7.2–8.4   Gullstrand/Le Grand; population 7.4–8.2
asphericity Q              N(−0.25, 0.10), clip −0.6–0.1   Kiely et al. 1982; Navarro eye
kappa horizontal           N(5.0, 1.5)°                    Artal; gkaModelEye (≈ 5° per user)
kappa vertical             N(0.0, 1.0)°                    idem
pupil diameter             U(3.0, 5.0) mm                  3 mm bright, 5 mm dim indoor light
iris (limbus) radius       N(5.9, 0.25) mm, clip 5.3–6.5   visible iris 11.8 mm (10.2–13.0)
camera distance from apex  N(30, 2) mm                     paper prototype, lower rim
camera angle below axis    N(35, 3)°                       paper prototype
camera angle to the side   N(0, 3)°                        frame fit
session slip               N(0, 0.5) mm per axis,          glasses re-seating between sessions
                           N(0, 0.7)° about each axis
skin level                 U(115, 145) DN                  real NIR images (fixtures/nir-eyes)
sclera level               skin + U(5, 20) DN              idem
iris level                 U(85, 95) DN                    idem
pupil level                U(20, 25) DN                    idem
blink interval             exponential, mean 4 s (≥ 1 s)   spontaneous blink rate 15/min
=========================  ==============================  ==========================================
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.frames import rot_x, rot_y, rot_z
from glintmarkers.optics import Camera, EyeModel, Rig


@dataclass(frozen=True)
class Appearance:
    """Grey levels (8-bit DN before noise) and texture of one face, eye and lashes.

    ``lash_count`` lashes are drawn along the lids (outward, in the low-resolution layer);
    ``cornea_lashes`` more hang in front of the cornea, drawn at full resolution, where they
    can hide glints (``glintmarkers.sim.realism`` sets them per participant; 0 by default).
    """

    skin_level: float = 130.0
    sclera_level: float = 145.0
    iris_level: float = 90.0
    pupil_level: float = 22.0
    lash_level: float = 35.0
    lash_count: int = 60
    texture_seed: int = 0
    cornea_lashes: int = 0


@dataclass(frozen=True)
class Fit:
    """How the glasses sit: where the eye camera is relative to the eye."""

    distance_from_apex_mm: float = 30.0
    angle_below_deg: float = 35.0
    angle_side_deg: float = 0.0


@dataclass(frozen=True)
class Participant:
    """A simulated wearer.

    ``rig(session)`` gives the rig for one session: the nominal fit plus that session's slip
    (session 0 has none), so calibration-then-test protocols can see the glasses move.
    """

    number: int
    eye: EyeModel = field(default_factory=EyeModel)
    fit: Fit = field(default_factory=Fit)
    appearance: Appearance = field(default_factory=Appearance)
    blink_interval_s: float = 4.0
    slip_mm_sd: float = 0.5
    slip_deg_sd: float = 0.7

    def rig(self, session: int = 0, camera: Camera | None = None) -> Rig:
        base = Rig.paper_prototype(
            camera=camera,
            eye=self.eye,
            distance_from_apex_mm=self.fit.distance_from_apex_mm,
            angle_below_deg=self.fit.angle_below_deg,
            angle_side_deg=self.fit.angle_side_deg,
        )
        if session < 0:
            raise GlintError(f"participant {self.number}: session must be ≥ 0, got {session}")
        if session == 0:
            return base
        rng = np.random.default_rng([20261, self.number, session])
        shift = rng.normal(0.0, self.slip_mm_sd, 3)
        a = rng.normal(0.0, self.slip_deg_sd, 3)
        turn = rot_x(a[0]) @ rot_y(a[1]) @ rot_z(a[2])
        # The glasses turn as a whole about the head origin, then shift.
        return Rig(
            camera=base.camera,
            eye=self.eye,
            R_head_from_cam=turn @ base.rotation,
            camera_position_head_mm=turn @ base.camera_position + shift,
            led_position_head_mm=turn @ base.led_position + shift,
        )

    def blink_times(self, duration_s: float, seed: int = 0) -> tuple[float, ...]:
        """Spontaneous blink onsets over a session (exponential intervals, at least 1 s apart)."""
        if seed < 0:
            raise GlintError(f"participant {self.number}: blink seed must be ≥ 0, got {seed}")
        rng = np.random.default_rng([20262, self.number, seed])
        times, t = [], rng.uniform(0.5, self.blink_interval_s)
        while t < duration_s:
            times.append(float(t))
            t += max(1.0, rng.exponential(self.blink_interval_s))
        return tuple(times)


def participant(number: int) -> Participant:
    """Participant ``number`` (0 = nominal; N ≥ 1 drawn from the documented distributions)."""
    if number < 0:
        raise GlintError(f"participant: number must be ≥ 0, got {number}")
    if number == 0:
        return Participant(0)
    rng = np.random.default_rng([20260, number])
    eye = EyeModel(
        cornea_radius_mm=float(np.clip(rng.normal(7.8, 0.25), 7.2, 8.4)),
        asphericity=float(np.clip(rng.normal(-0.25, 0.10), -0.6, 0.1)),
        kappa_deg=(float(rng.normal(5.0, 1.5)), float(rng.normal(0.0, 1.0))),
        pupil_diameter_mm=float(rng.uniform(3.0, 5.0)),
        iris_radius_mm=float(np.clip(rng.normal(5.9, 0.25), 5.3, 6.5)),
    )
    fit = Fit(
        distance_from_apex_mm=float(rng.normal(30.0, 2.0)),
        angle_below_deg=float(rng.normal(35.0, 3.0)),
        angle_side_deg=float(rng.normal(0.0, 3.0)),
    )
    skin = float(rng.uniform(115.0, 145.0))
    appearance = Appearance(
        skin_level=skin,
        sclera_level=skin + float(rng.uniform(5.0, 20.0)),
        iris_level=float(rng.uniform(85.0, 95.0)),
        pupil_level=float(rng.uniform(20.0, 25.0)),
        lash_count=int(rng.integers(30, 90)),
        texture_seed=int(number),
    )
    return Participant(number, eye=eye, fit=fit, appearance=appearance)
