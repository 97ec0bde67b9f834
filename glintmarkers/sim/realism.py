"""Imaging conditions: how hard the rendered eye images are, from a clean lab to a bad day.

A :class:`Realism` holds the knobs of real eye imaging that the base renderer leaves out or
keeps ideal, as *distributions* per participant; :meth:`Realism.draw` turns them into one
participant's concrete values (seeded by the participant and session, so the same person is the
same person in every study), and :func:`apply_conditions` puts them into a scene, its
appearance and the render settings. Three presets, ``CONDITIONS``:

- ``clean``: the renderer as it was (every knob off; sensor noise at its defaults);
- ``realistic``: the defaults below, drawn from real eye imaging;
- ``hard``: each knob at the unfavourable end of real rigs (more lashes, more stray light,
  stronger compression, more head motion and blur).

======================  ===========================================  ===================================================
knob                    realistic (per participant)                  source
======================  ===========================================  ===================================================
sensor noise            read 1.3 DN, 25 e⁻/DN                        fitted to ``shared/fixtures/nir-eyes`` (pupil σ 1.24 DN)
compression             MJPEG quality U(90, 94)                      UVC 4K cameras stream MJPEG; the fixture shows 8×8
                                                                     block edges (boundary/inside gradient 1.36)
pupil refraction        on                                           Snell at the cornea, aqueous 1.3375 (Le Grand)
lashes over the cornea  Poisson(2)                                   eye-camera images from below (lashes cross the cornea)
room lights             Poisson(1) lamps, 0.3–1.2 m, 1.5–4 m away,   halogen/incandescent and windows carry NIR through
                        peak 0.3–1.2 of full scale                   an 850 nm band-pass
LED's own glint         strength U(0.3, 1.0)                         the LED 2–3 cm from the cornea (first Purkinje image)
defocus                 radius U(0.6, 2.0) px                        depth of field of a 4K camera at 30 mm
motion blur             on (exposure 1/30 s)                         15 fps camera, auto-exposure indoors
head motion             N(0, 0.6)° and N(0, 3) mm per axis           seated postural sway (a few mm, < 1°)
pupil dynamics          hippus 0.15 mm; a light change of ±0.6 mm    pupillary unrest 0.1–0.3 mm; light reflex
                        about once a minute (τ 0.3 s / 1.2 s)        (constriction 0.3 s, dilation ≈ 1 s)
======================  ===========================================  ===================================================

Examples
--------
>>> from glintmarkers.sim.scenarios import study2
>>> scene, person = study2(participant=1, sweeps=1)
>>> scene, appearance, settings = apply_conditions(scene, person, CONDITIONS["realistic"])
>>> settings.pupil_refraction, 90 <= settings.jpeg_quality <= 94, scene.head_motion is not None
(True, True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.sim.participants import Appearance, Participant
from glintmarkers.sim.render import RenderSettings
from glintmarkers.sim.scene import HeadMotion, PupilDynamics, Scene, SpuriousSource


@dataclass(frozen=True)
class Realism:
    """Distributions of the imaging knobs (see the module's table for each one's source).

    Ranges are ``(low, high)`` of a uniform draw; counts are Poisson means.

    Parameters
    ----------
    name : str
    read_noise_dn, electrons_per_dn : float
        Sensor read noise (DN) and conversion gain (e⁻/DN).
    jpeg_quality : (int, int)
        MJPEG quality range; ``(0, 0)`` for no compression.
    pupil_refraction : bool
        Trace the pupil through the cornea.
    cornea_lashes : float
        Mean number of lashes hanging in front of the cornea.
    lamps : float
        Mean number of room lights reflected in the cornea.
    lamp_peak : (float, float)
        Peak level of a lamp's reflection, as a fraction of full scale.
    led_glint : (float, float)
        Strength of the LED's own corneal glint (relative to the reference glint); ``(0, 0)`` off.
    defocus_px : (float, float)
        Defocus disc radius, px.
    motion_blur : bool
    head_rotation_sd_deg, head_translation_sd_mm : float
        Head motion within a session.
    hippus_mm : float
        Pupillary unrest (standard deviation of the diameter), mm.
    light_changes_per_min : float
        Mean rate of light changes that move the pupil.
    light_change_mm : float
        Size of one light change's pupil response, mm (sign drawn at random).
    """

    name: str
    read_noise_dn: float = 1.2
    electrons_per_dn: float = 25.0
    jpeg_quality: tuple[int, int] = (0, 0)
    pupil_refraction: bool = False
    cornea_lashes: float = 0.0
    lamps: float = 0.0
    lamp_peak: tuple[float, float] = (0.3, 1.2)
    led_glint: tuple[float, float] = (0.0, 0.0)
    defocus_px: tuple[float, float] = (0.8, 0.8)
    motion_blur: bool = True
    head_rotation_sd_deg: float = 0.0
    head_translation_sd_mm: float = 0.0
    hippus_mm: float = 0.0
    light_changes_per_min: float = 0.0
    light_change_mm: float = 0.6

    def __post_init__(self) -> None:
        ranges = (self.jpeg_quality, self.lamp_peak, self.led_glint, self.defocus_px)
        if any(len(r) != 2 or r[0] > r[1] or r[0] < 0 for r in ranges):
            raise GlintError(f"realism {self.name!r}: every range must be (low, high) with 0 ≤ low ≤ high")
        if self.jpeg_quality[1] > 100:
            raise GlintError(f"realism {self.name!r}: jpeg_quality must be within 0–100")
        counts = (self.cornea_lashes, self.lamps, self.light_changes_per_min, self.hippus_mm)
        if min(counts) < 0 or min(self.head_rotation_sd_deg, self.head_translation_sd_mm) < 0:
            raise GlintError(f"realism {self.name!r}: counts, rates and standard deviations must be ≥ 0")

    def draw(self, participant: int, session: int = 0) -> Drawn:
        """This participant's values (session ``session`` redraws only what changes per
        session: the head motion, the light changes and the stray lights)."""
        person = np.random.default_rng([20269, participant])
        visit = np.random.default_rng([20270, participant, session])
        quality = int(round(person.uniform(*self.jpeg_quality))) if self.jpeg_quality[1] > 0 else 0
        return Drawn(
            realism=self,
            jpeg_quality=max(1, quality) if self.jpeg_quality[1] > 0 else 0,
            cornea_lashes=int(person.poisson(self.cornea_lashes)) if self.cornea_lashes > 0 else 0,
            defocus_px=float(person.uniform(*self.defocus_px)),
            lamps=int(visit.poisson(self.lamps)) if self.lamps > 0 else 0,
            led_glint=float(person.uniform(*self.led_glint)),
            seed=int(visit.integers(0, 2**31 - 1)),
        )


@dataclass(frozen=True)
class Drawn:
    """One participant's (and session's) concrete imaging values, drawn from a :class:`Realism`."""

    realism: Realism
    jpeg_quality: int
    cornea_lashes: int
    defocus_px: float
    lamps: int
    led_glint: float
    seed: int

    def settings(self, base: RenderSettings = RenderSettings()) -> RenderSettings:
        r = self.realism
        return replace(
            base,
            read_noise_dn=r.read_noise_dn,
            electrons_per_dn=r.electrons_per_dn,
            jpeg_quality=self.jpeg_quality,
            pupil_refraction=r.pupil_refraction,
            defocus_radius_px=self.defocus_px,
            motion_blur=r.motion_blur,
        )

    def stray_lights(self) -> tuple[SpuriousSource, ...]:
        """The room lights and the LED's own glint of this session."""
        rng = np.random.default_rng([20271, self.seed])
        r = self.realism
        sources = []
        for _ in range(self.lamps):
            d = rng.uniform(1.5, 4.0)
            az = math.radians(rng.uniform(-50.0, 50.0))
            el = math.radians(rng.uniform(10.0, 60.0))  # above eye level (−y is up in the head frame)
            position = (d * math.cos(el) * math.sin(az), -d * math.sin(el), d * math.cos(el) * math.cos(az))
            peak = float(rng.uniform(*r.lamp_peak))
            sources.append(SpuriousSource("lamp", peak, position_m=position, size_m=float(rng.uniform(0.3, 1.2))))
        if self.led_glint > 0:
            sources.append(SpuriousSource("led", self.led_glint))
        return tuple(sources)

    def head_motion(self, fixation_distance_m: float) -> HeadMotion | None:
        r = self.realism
        if r.head_rotation_sd_deg == 0 and r.head_translation_sd_mm == 0:
            return None
        return HeadMotion(
            r.head_rotation_sd_deg, r.head_translation_sd_mm, fixation_distance_m=fixation_distance_m, seed=self.seed
        )

    def pupil(self, duration_s: float) -> PupilDynamics | None:
        r = self.realism
        if r.hippus_mm == 0 and r.light_changes_per_min == 0:
            return None
        rng = np.random.default_rng([20272, self.seed])
        steps, t = [], 0.0
        rate = r.light_changes_per_min / 60.0
        while rate > 0:
            t += rng.exponential(1.0 / rate)
            if t >= duration_s:
                break
            steps.append((t, float(rng.choice([-1.0, 1.0]) * r.light_change_mm)))
        return PupilDynamics(hippus_mm=r.hippus_mm, light_steps=tuple(steps), seed=self.seed)


CONDITIONS: dict[str, Realism] = {
    "clean": Realism("clean"),
    "realistic": Realism(
        "realistic",
        read_noise_dn=1.3,
        electrons_per_dn=25.0,
        jpeg_quality=(90, 94),
        pupil_refraction=True,
        cornea_lashes=2.0,
        lamps=1.0,
        led_glint=(0.3, 1.0),
        defocus_px=(0.6, 2.0),
        head_rotation_sd_deg=0.6,
        head_translation_sd_mm=3.0,
        hippus_mm=0.15,
        light_changes_per_min=1.0,
    ),
    "hard": Realism(
        "hard",
        read_noise_dn=2.0,
        electrons_per_dn=15.0,
        jpeg_quality=(60, 75),
        pupil_refraction=True,
        cornea_lashes=5.0,
        lamps=2.5,
        lamp_peak=(0.6, 1.5),
        led_glint=(0.6, 2.0),
        defocus_px=(1.5, 3.5),
        head_rotation_sd_deg=1.5,
        head_translation_sd_mm=6.0,
        hippus_mm=0.3,
        light_changes_per_min=3.0,
        light_change_mm=1.0,
    ),
}


def apply_conditions(
    scene: Scene,
    person: Participant,
    realism: Realism,
    *,
    session: int = 0,
    fixation_distance_m: float | None = None,
    base: RenderSettings = RenderSettings(),
) -> tuple[Scene, Appearance, RenderSettings]:
    """The scene, appearance and render settings of ``person``'s ``session`` under ``realism``.

    ``fixation_distance_m`` (for the head motion's gaze compensation) defaults to the distance of
    the scene's first marker at t = 0.
    """
    drawn = realism.draw(person.number, session)
    if fixation_distance_m is None:
        fixation_distance_m = scene.markers[0].pose_at(0.0).distance_m if scene.markers else 2.0
    scene = replace(
        scene,
        spurious=scene.spurious + drawn.stray_lights(),
        head_motion=drawn.head_motion(fixation_distance_m),
        pupil=drawn.pupil(scene.duration_s),
    )
    appearance = replace(person.appearance, cornea_lashes=drawn.cornea_lashes)
    return scene, appearance, drawn.settings(base)


def eye_image_statistics(image: np.ndarray, pupil) -> dict[str, float]:
    """Statistics of a NIR eye image that the realism defaults are fitted to.

    ``pupil`` is the image's pupil ellipse (:class:`~glintmarkers.ellipse.Ellipse`). Returns
    ``pupil_level`` (median DN inside 0.6 of the pupil), ``pupil_noise_dn`` (robust σ of the
    high-pass residual there: 1.4826 · MAD of the image minus its σ = 2 px Gaussian blur),
    ``iris_level`` (median DN in the ring 1.4–2.2 pupil radii), ``iris_texture_dn`` (robust σ
    there of a band-pass between 0.05 and 0.25 pupil radii: the iris texture at a scale that
    does not depend on the resolution) and ``blockiness`` (mean
    horizontal gradient across 8-pixel column boundaries over that inside the blocks, around the
    eye: 1 for an uncompressed image, above 1 for JPEG/MPEG block artefacts).
    """
    import cv2

    img = np.asarray(image, dtype=np.float32)
    if img.ndim == 3:
        img = img.mean(axis=2)
    x0, y0, x1, y1 = pupil.bbox(1.2 * max(pupil.axes), img.shape[1], img.shape[0])
    x0, y0 = (x0 // 8) * 8, (y0 // 8) * 8  # keep the JPEG block grid
    img = img[y0:y1, x0:x1]
    ys, xs = np.mgrid[y0:y1, x0:x1]
    radius = pupil.normalised_radius(np.column_stack([xs.ravel(), ys.ravel()])).reshape(img.shape)
    inner = radius < 0.6
    ring = (radius > 1.4) & (radius < 2.2)
    residual = img - cv2.GaussianBlur(img, (0, 0), 2.0)
    dark = inner & (img < np.median(img[inner]) + 30.0)  # leave glints out
    noise = 1.4826 * float(np.median(np.abs(residual[dark] - np.median(residual[dark]))))
    radius_px = 0.25 * (pupil.axes[0] + pupil.axes[1])
    band = cv2.GaussianBlur(img, (0, 0), 0.05 * radius_px) - cv2.GaussianBlur(img, (0, 0), 0.25 * radius_px)
    texture = 1.4826 * float(np.median(np.abs(band[ring] - np.median(band[ring]))))
    gradient = np.abs(np.diff(img, axis=1))
    boundary = float(gradient[:, 7::8].mean())
    inside = float(np.mean([gradient[:, k::8].mean() for k in range(7)]))
    return {
        "pupil_level": float(np.median(img[inner])),
        "pupil_noise_dn": noise,
        "iris_level": float(np.median(img[ring])),
        "iris_texture_dn": texture,
        "blockiness": boundary / inside,
    }
