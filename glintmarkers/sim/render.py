"""The image model: NIR eye frames with marker glints, and their ground truth.

``render_frame(scene, rig, t, rng)`` returns ``(image, FrameTruth)``: an 8-bit (or 16-bit)
grayscale frame of the rig camera's size and everything known about it. ``render_session``
renders a scene frame by frame with per-frame generators derived from one seed, so any frame can
be re-rendered alone and the same seed always gives the same frames, bit for bit.

What is drawn, back to front (levels are 8-bit DN before noise, from ``Appearance``):

1. Low-frequency layers at 1/``base_scale`` resolution, upsampled bilinearly: skin under the
   illuminator's fall-off with a faint texture; the sclera, darker toward the eye corners; the
   iris (a seeded polar texture of radial streaks, crypts and a collarette, a dark limbal ring)
   inside the projected limbus; weak NIR reflections of the surroundings over the cornea; the
   eyelid opening (projected 3-D lid margins that follow vertical gaze and close during blinks);
   a dark lid margin and lashes.
2. At full resolution: the entrance pupil (the exact projection of the 3-D entrance-pupil
   circle, anti-aliased over the PSF width) and the glints. Each visible patch becomes a 2-D
   Gaussian whose covariance is its mapped disc (the rim projected through the corneal mirror)
   plus PSF, defocus, pixel integration and motion blur along its image velocity during the
   exposure; its integrated signal comes from ``photometry``. Glints are splatted into small
   windows only. Spurious glints (the LED in the glasses' lens, shiny objects) are drawn alike.
3. Shot noise (variance signal / ``electrons_per_dn``) and read noise, drawn from a cached bank
   of standard normals at a per-frame offset; rounding and clipping at saturation.

Examples
--------
>>> import numpy as np
>>> from glintmarkers.sim.scenarios import study1
>>> scene, person = study1(distance_m=3.0, seconds=1.0)
>>> image, truth = render_frame(scene, person.rig(), 0.0, np.random.default_rng(0),
...                             appearance=person.appearance)
>>> image.shape, image.dtype.name, truth.markers[0].visible_count
((2160, 3840), 'uint8', 16)
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass, replace

import cv2
import numpy as np

from glintmarkers.ellipse import Ellipse
from glintmarkers.errors import GlintError
from glintmarkers.frames import marker_points_in_head
from glintmarkers.glint_model import DEFOCUS_RADIUS_PX, LENS_PSF_SIGMA_PX, point_blur_sigma_px
from glintmarkers.layout import PatchRole
from glintmarkers.optics import EyePose, Rig, intersect_cornea, surface_normals
from glintmarkers.photometry import SHEETINGS, angle_between_deg, observation_angle_deg, patch_glint_energy
from glintmarkers.sim.participants import Appearance
from glintmarkers.sim.scene import MarkerPose, MarkerTrack, Scene
from glintmarkers.sim.truth import FrameTruth, GlintTruth, MarkerTruth, PupilTruth, SpuriousTruth

#: Rim points per patch used to map its disc through the corneal mirror.
_RIM_POINTS = 8
#: Points on the pupil and limbus circles projected to fit their image ellipses.
_CIRCLE_POINTS = 72
#: Extra length of the noise bank beyond one frame: the range of per-frame offsets.
_NOISE_SLACK = 1 << 20
#: Refractive index of cornea and aqueous at 850 nm (Le Grand's reduced eye, 1.3375).
AQUEOUS_INDEX = 1.3375
#: Depth of the iris plane (the real pupil) behind the corneal apex, mm (``optics.md``: 3.6–3.9).
PUPIL_PLANE_DEPTH_MM = 3.6


@dataclass(frozen=True)
class RenderSettings:
    """Camera and rendering parameters (see ``docs/simulator.md`` for sources).

    Parameters
    ----------
    bit_depth : int
        8 or 16 (16-bit frames are the 8-bit scale × 257, with finer quantisation).
    noise : bool
        Add shot and read noise (off for exact-centroid tests).
    read_noise_dn : float
        Read noise, DN (8-bit scale).
    electrons_per_dn : float
        Conversion gain; shot-noise variance is signal / gain (DN²).
    psf_sigma_px : float
        Gaussian PSF of the lens at the cornea, px.
    defocus_radius_px : float
        Radius of the defocus disc, px (adds radius²/4 to the PSF variance).
    glint_energy_ref : float
        Integrated signal (DN · px) of the reference glint: a 16 mm wide-angle prismatic patch
        at 3 m facing the eye (``photometry``). 6000 saturates a 16 mm patch up to ≈ 4 m.
    sheeting : str
        A key of ``photometry.SHEETINGS``.
    exposure_s : float
        Exposure time for motion blur.
    motion_blur, lashes, corneal_background, spurious : bool
        Switch the optional effects.
    base_scale : int
        Down-scaling of the low-frequency layers.
    pupil_refraction : bool
        Trace the pupil's rim through the cornea (Snell's law at the anterior surface, aqueous
        index ``AQUEOUS_INDEX``, the iris plane ``PUPIL_PLANE_DEPTH_MM`` behind the apex) instead
        of projecting the paraxial entrance pupil straight. Seen from 35° below, the refracted
        pupil is displaced and distorted by up to a few tens of pixels at 4K.
    jpeg_quality : int
        0 for none; otherwise every frame is JPEG-encoded at this quality and decoded again,
        as a UVC eye camera streaming MJPEG delivers it (8-bit only; the eye region is coded,
        see ``_compress``).
    """

    bit_depth: int = 8
    noise: bool = True
    read_noise_dn: float = 1.2
    electrons_per_dn: float = 25.0
    psf_sigma_px: float = LENS_PSF_SIGMA_PX
    defocus_radius_px: float = DEFOCUS_RADIUS_PX
    glint_energy_ref: float = 6000.0
    sheeting: str = "diamond-grade"
    exposure_s: float = 1.0 / 30.0
    motion_blur: bool = True
    lashes: bool = True
    corneal_background: bool = True
    spurious: bool = True
    base_scale: int = 4
    pupil_refraction: bool = False
    jpeg_quality: int = 0

    def __post_init__(self) -> None:
        if self.bit_depth not in (8, 16):
            raise GlintError(f"render settings: bit_depth must be 8 or 16, got {self.bit_depth}")
        if self.sheeting not in SHEETINGS:
            raise GlintError(f"render settings: unknown sheeting {self.sheeting!r}; known: {', '.join(SHEETINGS)}")
        if self.base_scale not in (1, 2, 4, 8):
            raise GlintError(f"render settings: base_scale must be 1, 2, 4 or 8, got {self.base_scale}")
        if min(self.psf_sigma_px, self.read_noise_dn, self.defocus_radius_px, self.exposure_s) < 0 or self.electrons_per_dn <= 0:
            raise GlintError("render settings: noise, blur and exposure parameters must be non-negative")
        if not 0 <= self.jpeg_quality <= 100:
            raise GlintError(f"render settings: jpeg_quality must be 0 (off) to 100, got {self.jpeg_quality}")
        if self.jpeg_quality and self.bit_depth != 8:
            raise GlintError("render settings: JPEG compression needs bit_depth 8")

    @property
    def blur_sigma_px(self) -> float:
        """Total blur of a point glint, px (:func:`glintmarkers.glint_model.point_blur_sigma_px`)."""
        return point_blur_sigma_px(self.psf_sigma_px, self.defocus_radius_px)


def _circle_points(centre: np.ndarray, normal: np.ndarray, radius: float, n: int = _CIRCLE_POINTS) -> np.ndarray:
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    th = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return centre + radius * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * v)


# --------------------------------------------------------------------------------------------
# Per-frame geometry
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Geometry:
    gaze: np.ndarray
    pose: EyePose
    pupil: Ellipse
    limbus: Ellipse
    upper_lid_px: np.ndarray
    lower_lid_px: np.ndarray
    closure: float
    px_per_mm: float


#: Lid margin shape (head frame, mm, relative to the eye's rotation centre): half-width of the
#: palpebral fissure, heights of the upper and lower margin at the centre, height of the canthi,
#: and the radius of the surface the margins rest on (the globe and cornea under the lids).
_LID_HALF_WIDTH = 14.5
_UPPER_LID_Y = -4.8
_LOWER_LID_Y = 5.6
_CANTHUS_Y = 0.8
_LID_SURFACE_RADIUS = 12.6


def _lid_margins(rig: Rig, gaze: np.ndarray, closure: float, n: int = 41) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower lid margins in the image: 3-D curves resting on the globe that follow
    vertical gaze (upper lid 0.8, lower lid 0.3 of the cornea's vertical travel) and meet during
    a blink. Toward the canthi the margins recede along the face (a smooth ``1 − 0.55 (x/w)²``
    fall-off of their height above the rotation centre)."""
    eye = rig.eye
    lever = eye.rotation_centre_depth_mm - eye.cornea_radius_mm
    rest = rig.eye_pose()
    centre = -lever * rest.optical_axis_head  # the rotation centre, fixed in the head
    vertical = rig.eye_pose(gaze).apex_head_mm[1] - rest.apex_head_mm[1]
    x = np.linspace(-_LID_HALF_WIDTH, _LID_HALF_WIDTH, n)
    u = x / _LID_HALF_WIDTH
    upper = _CANTHUS_Y + (_UPPER_LID_Y - _CANTHUS_Y + 0.8 * vertical) * np.clip(1.0 - u**2, 0.0, 1.0) ** 0.6
    lower = _CANTHUS_Y + (_LOWER_LID_Y - _CANTHUS_Y + 0.3 * vertical) * np.clip(1.0 - u**2, 0.0, 1.0) ** 0.9
    upper = upper + closure * (lower - upper)

    def lift(y):
        z = np.sqrt(np.maximum(_LID_SURFACE_RADIUS**2 - y**2, 1.0)) * (1.0 - 0.55 * u**2)
        return np.column_stack([centre[0] + x, centre[1] + y, centre[2] + z])

    return rig.project_head_points(lift(upper)), rig.project_head_points(lift(lower))


def _frame_geometry(scene: Scene, rig: Rig, t: float, refraction: bool) -> _Geometry:
    gaze = scene.gaze_at(t)
    pose = rig.eye_pose(gaze)
    eye = rig.eye
    o = pose.optical_axis_head
    straight = rig.project_head_points(_circle_points(pose.pupil_centre_head_mm, o, eye.entrance_pupil_radius_mm))
    pupil = Ellipse.fit(_refracted_pupil(rig, pose, straight) if refraction else straight)
    limbus_centre = pose.apex_head_mm - eye.limbus_depth_mm * o
    limbus = Ellipse.fit(rig.project_head_points(_circle_points(limbus_centre, o, eye.iris_radius_mm)))
    closure = scene.eyelid_closure(t)
    upper, lower = _lid_margins(rig, gaze, closure)
    ends = rig.project_head_points(np.array([pose.cornea_centre_head_mm, pose.cornea_centre_head_mm + [1.0, 0, 0]]))
    return _Geometry(gaze, pose, pupil, limbus, upper, lower, closure, float(np.linalg.norm(ends[1] - ends[0])))


def _trace_into_eye(rig: Rig, pose: EyePose, pixels: np.ndarray, plane_point: np.ndarray) -> np.ndarray:
    """Where the camera rays through ``pixels`` meet the iris plane after refraction at the
    anterior cornea (head frame, mm; NaN where a ray misses the cornea)."""
    xy = rig.camera.undistort_points(pixels).reshape(-1, 2)
    v = np.column_stack([xy, np.ones(len(xy))]) @ rig.rotation.T
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    S = intersect_cornea(rig.camera_position, v, pose, rig.eye)
    n = surface_normals(S, pose, rig.eye)
    eta = 1.0 / AQUEOUS_INDEX
    cos_i = -np.einsum("ij,ij->i", n, v)
    k = np.sqrt(np.maximum(1.0 - eta**2 * (1.0 - cos_i**2), 0.0))
    refracted = eta * v + (eta * cos_i - k)[:, None] * n
    o = pose.optical_axis_head
    lam = ((plane_point - S) @ o) / (refracted @ o)
    return S + lam[:, None] * refracted


def _refracted_pupil(rig: Rig, pose: EyePose, straight_px: np.ndarray, iterations: int = 5) -> np.ndarray:
    """Image of the real pupil's rim seen through the cornea (Snell's law), by Gauss–Newton on
    each rim point's pixel, starting from the straight projection of the entrance pupil."""
    o = pose.optical_axis_head
    centre = pose.apex_head_mm - PUPIL_PLANE_DEPTH_MM * o
    rim = _circle_points(centre, o, 0.5 * rig.eye.pupil_diameter_mm, len(straight_px))
    helper = np.array([1.0, 0.0, 0.0]) if abs(o[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(o, helper)
    e1 /= np.linalg.norm(e1)
    basis = np.stack([e1, np.cross(o, e1)], axis=1)  # (3, 2): in-plane coordinates

    def residual(px):
        return (_trace_into_eye(rig, pose, px, centre) - rim) @ basis

    px = straight_px.astype(float).copy()
    step = 0.5
    for _ in range(iterations):
        r = residual(px)
        jx = (residual(px + [step, 0.0]) - r) / step
        jy = (residual(px + [0.0, step]) - r) / step
        J = np.stack([jx, jy], axis=2)  # (n, 2 residual, 2 pixel)
        ok = np.all(np.isfinite(J), axis=(1, 2)) & np.all(np.isfinite(r), axis=1)
        if not ok.any():
            break
        delta = np.zeros_like(px)
        delta[ok] = np.linalg.solve(J[ok], -r[ok][:, :, None])[:, :, 0]
        px += np.clip(delta, -200.0, 200.0)
    return np.where(np.all(np.isfinite(px), axis=1, keepdims=True), px, straight_px)


# --------------------------------------------------------------------------------------------
# Static (per rig and appearance) fields, cached
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _StaticFields:
    skin: np.ndarray
    sclera: np.ndarray
    iris_polar: np.ndarray
    cornea_polar: np.ndarray
    lash_params: np.ndarray
    lower_lash_params: np.ndarray
    cornea_lash_params: np.ndarray


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], cells: tuple[int, int]) -> np.ndarray:
    """Zero-mean, unit-std low-frequency noise: a coarse random grid upsampled bicubically."""
    coarse = rng.standard_normal((cells[1], cells[0])).astype(np.float32)
    field_ = cv2.resize(coarse, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
    return (field_ - field_.mean()) / (field_.std() + 1e-9)


@functools.lru_cache(maxsize=8)
def _static_fields(rig: Rig, appearance: Appearance, scale: int) -> _StaticFields:
    cam = rig.camera
    w, h = cam.width // scale, cam.height // scale
    rng = np.random.default_rng([20263, appearance.texture_seed])
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    # Illuminator fall-off about the eye, faint skin texture.
    centre = rig.project_head_points(np.zeros((1, 3)))[0] / scale
    r2 = ((xs - centre[0]) / (0.75 * w)) ** 2 + ((ys - centre[1]) / (0.75 * h)) ** 2
    falloff = 1.0 - 0.2 * np.minimum(r2, 1.5)
    skin = appearance.skin_level * falloff * (1.0 + 0.025 * _smooth_noise(rng, (h, w), (12, 7)))
    skin += 1.5 * _smooth_noise(rng, (h, w), (240, 135))
    # Sclera: darker toward the canthi (less light, conjunctival folds).
    half_px = _LID_HALF_WIDTH * cam.matrix[0, 0] / (scale * np.linalg.norm(rig.camera_position))
    sclera = appearance.sclera_level * falloff * (1.0 - 0.22 * np.clip(((xs - centre[0]) / half_px) ** 2, 0.0, 1.5))
    sclera += 1.5 * _smooth_noise(rng, (h, w), (40, 22))
    # Iris in polar coordinates (rows: radius 0..1.05, columns: angle): radial streaks, crypts,
    # a brighter collarette, darker near the limbus.
    n_r, n_t = 96, 720
    rr = np.linspace(0.0, 1.05, n_r, dtype=np.float32)[:, None]
    tt = np.linspace(0.0, 2 * np.pi, n_t, endpoint=False, dtype=np.float32)[None, :]
    streaks = np.zeros((n_r, n_t), np.float32)
    for k in rng.integers(12, 90, 14):
        streaks += np.cos(k * tt + rng.uniform(0, 2 * np.pi)) * (0.5 + 0.5 * np.cos(rng.uniform(2, 7) * rr + rng.uniform(0, 6)))
    streaks /= np.abs(streaks).max() + 1e-9
    crypts = np.zeros((n_r, n_t), np.float32)
    for _ in range(18):
        r0, t0 = rng.uniform(0.5, 0.9), rng.uniform(0, 2 * np.pi)
        dt = np.angle(np.exp(1j * (tt - t0)))
        crypts -= np.exp(-(((rr - r0) / 0.05) ** 2) - (dt / 0.08) ** 2)
    collarette = np.exp(-(((rr - 0.55) / 0.05) ** 2))
    limbal = -np.exp(-(((1.0 - rr) / 0.07) ** 2))
    iris = appearance.iris_level + 5.0 * streaks + 8.0 * crypts + 6.0 * collarette + 18.0 * limbal
    # Weak corneal reflections of the surroundings: a few soft blobs.
    cornea = np.zeros((n_r, n_t), np.float32)
    for _ in range(5):
        r0, t0 = rng.uniform(0.1, 0.9), rng.uniform(0, 2 * np.pi)
        dt = np.angle(np.exp(1j * (tt - t0)))
        cornea += rng.uniform(2.0, 6.0) * np.exp(-(((rr - r0) / 0.15) ** 2) - (dt * np.maximum(rr, 0.2) / 0.15) ** 2)
    # Lashes: position along the lid, length (mm), tilt (rad), curl.
    n = appearance.lash_count
    lashes = np.column_stack(
        [rng.beta(1.6, 1.3, n) * 0.85 + 0.1, rng.uniform(2.5, 6.0, n), rng.normal(0.0, 0.3, n), rng.uniform(-0.5, -0.1, n)]
    )
    m = max(1, n // 3)
    lower = np.column_stack(
        [rng.uniform(0.25, 0.9, m), rng.uniform(1.2, 3.0, m), rng.normal(0.0, 0.4, m), rng.uniform(0.0, 0.3, m)]
    )
    # Lashes in front of the cornea (upper ones hanging down, lower ones standing up, as a camera
    # below the eye sees them): lid (0 upper, 1 lower), position, length mm, tilt, curl, width mm.
    k = appearance.cornea_lashes
    cornea_lashes = np.column_stack(
        [
            (rng.uniform(0, 1, k) < 0.4).astype(float),
            rng.uniform(0.3, 0.7, k),
            rng.uniform(3.0, 7.0, k),
            rng.normal(0.0, 0.35, k),
            rng.uniform(-0.3, 0.3, k),
            rng.uniform(0.06, 0.12, k),
        ]
    )
    return _StaticFields(
        skin.astype(np.float32),
        sclera.astype(np.float32),
        iris.astype(np.float32),
        cornea.astype(np.float32),
        lashes,
        lower,
        cornea_lashes,
    )


# --------------------------------------------------------------------------------------------
# Canvas
# --------------------------------------------------------------------------------------------


@dataclass(eq=False)
class _Canvas:
    """The full-resolution frame being drawn and, when noise is on, its per-pixel noise σ (DN).

    σ starts as the upsampled low-resolution σ map and is updated locally wherever the pupil or a
    glint changes the signal, so the noise pass is a single multiply-accumulate over the frame.
    """

    img: np.ndarray
    sigma: np.ndarray | None
    settings: RenderSettings

    def level_sigma(self, level: float) -> float:
        return math.sqrt(self.settings.read_noise_dn**2 + max(level, 0.0) / self.settings.electrons_per_dn)

    def blend(self, y0: int, x0: int, alpha: np.ndarray, level: float) -> None:
        h, w = alpha.shape
        region = self.img[y0 : y0 + h, x0 : x0 + w]
        region += alpha * (np.float32(level) - region)
        if self.sigma is not None:
            sig = self.sigma[y0 : y0 + h, x0 : x0 + w]
            sig += alpha * (np.float32(self.level_sigma(level)) - sig)

    def add(self, y0: int, x0: int, values: np.ndarray) -> None:
        h, w = values.shape
        self.img[y0 : y0 + h, x0 : x0 + w] += values
        if self.sigma is not None:
            sig = self.sigma[y0 : y0 + h, x0 : x0 + w]
            sig[...] = np.sqrt(sig * sig + values * np.float32(1.0 / self.settings.electrons_per_dn))


# --------------------------------------------------------------------------------------------
# Layers
# --------------------------------------------------------------------------------------------


def _opening_mask(geo: _Geometry, shape: tuple[int, int], scale: int) -> np.ndarray:
    """Anti-aliased eyelid opening at low resolution, 0..1, softened by a small blur."""
    mask = np.zeros(shape, np.uint8)
    polygon = np.concatenate([geo.upper_lid_px, geo.lower_lid_px[::-1]])
    low = ((polygon + 0.5) / scale - 0.5) * 16.0
    cv2.fillPoly(mask, [np.round(low).astype(np.int32)], 255, lineType=cv2.LINE_AA, shift=4)
    out = mask.astype(np.float32) * (1.0 / 255.0)
    return cv2.GaussianBlur(out, (0, 0), 0.8)


def _paint_iris(eye_layer: np.ndarray, limbus: Ellipse, static: _StaticFields, with_cornea: bool) -> None:
    h, w = eye_layer.shape
    x0, y0, x1, y1 = limbus.bbox(3.0, w, h)
    if x1 <= x0 or y1 <= y0:
        return
    ys, xs = np.mgrid[y0:y1, x0:x1].astype(np.float32)
    u, v = limbus.normalise(xs, ys)
    rho = np.sqrt(u * u + v * v)
    theta = np.mod(np.arctan2(v, u), 2 * np.pi)
    n_r, n_t = static.iris_polar.shape
    map_x = (theta * (n_t / (2 * np.pi))).astype(np.float32)
    map_y = (np.minimum(rho, 1.05) * ((n_r - 1) / 1.05)).astype(np.float32)
    texture = static.iris_polar + static.cornea_polar if with_cornea else static.iris_polar
    iris = cv2.remap(texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    alpha = np.clip((1.0 - rho) * 0.5 * limbus.minor / 1.2 + 0.5, 0.0, 1.0)
    region = eye_layer[y0:y1, x0:x1]
    region += alpha * (iris - region)


def _lash_curves(margin: np.ndarray, params: np.ndarray, outward_sign: float, px_per_low: float, steps: int = 5) -> np.ndarray:
    """Lash polylines (n, steps, 2) rooted along a lid margin polyline, all at once.

    ``params`` rows are (position along the lid 0..1, length mm, tilt rad, curl); lashes leave
    the lid along its outward normal (``outward_sign`` −1 for the upper lid, up in the image),
    fanning out toward the corners.
    """
    seg = np.cumsum(np.r_[0.0, np.linalg.norm(np.diff(margin, axis=0), axis=1)])
    s = params[:, 0] * seg[-1]
    base = np.column_stack([np.interp(s, seg, margin[:, 0]), np.interp(s, seg, margin[:, 1])])
    i = np.clip(np.searchsorted(seg, s) - 1, 0, len(margin) - 2)
    tangent = margin[i + 1] - margin[i]
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-9)
    tangent *= np.where(tangent[:, :1] < 0, -1.0, 1.0)
    out = outward_sign * np.column_stack([-tangent[:, 1], tangent[:, 0]])
    angle = params[:, 2] + 0.6 * (params[:, 0] - 0.5)
    c, si = np.cos(angle)[:, None], np.sin(angle)[:, None]
    direction = np.column_stack([c[:, 0] * out[:, 0] - si[:, 0] * out[:, 1], si[:, 0] * out[:, 0] + c[:, 0] * out[:, 1]])
    normal = np.column_stack([-direction[:, 1], direction[:, 0]])
    length = (params[:, 1] * px_per_low)[:, None, None]
    t = np.linspace(0.0, 1.0, steps)[None, :, None]
    curl = params[:, 3][:, None, None]
    return base[:, None, :] + length * (t * direction[:, None, :] + curl * t * t * normal[:, None, :])


def _paint_lids_and_lashes(
    low: np.ndarray, geo: _Geometry, static: _StaticFields, appearance: Appearance, scale: int, lashes: bool
) -> None:
    mask = np.zeros(low.shape, np.uint8)
    upper = (geo.upper_lid_px + 0.5) / scale - 0.5
    lower = (geo.lower_lid_px + 0.5) / scale - 0.5
    shift = 16.0
    margin_px = max(1, int(round(0.35 * geo.px_per_mm / scale)))
    cv2.polylines(mask, [np.round(upper * shift).astype(np.int32)], False, 150, margin_px, cv2.LINE_AA, 4)
    cv2.polylines(mask, [np.round(lower * shift).astype(np.int32)], False, 90, max(1, margin_px // 2), cv2.LINE_AA, 4)
    if lashes:
        px_per_low = geo.px_per_mm / scale
        curves = np.concatenate(
            [
                _lash_curves(upper, static.lash_params, -1.0, px_per_low),
                _lash_curves(lower, static.lower_lash_params, 1.0, px_per_low),
            ]
        )
        cv2.polylines(mask, list(np.round(curves * shift).astype(np.int32)), False, 255, 1, cv2.LINE_AA, 4)
    m = mask.astype(np.float32) * (0.95 / 255.0)
    low += m * (appearance.lash_level - low)


def _pupil_alpha(pupil: Ellipse, x0: int, y0: int, shape: tuple[int, int], edge_px: float) -> np.ndarray:
    """Coverage of the pupil ellipse over a window: an anti-aliased 1/256-px polygon, blurred by
    the optics' edge spread."""
    pts = pupil.points(360) - (x0, y0)
    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, [np.round(pts * 256.0).astype(np.int32)], 255, cv2.LINE_AA, 8)
    alpha = mask.astype(np.float32) * (1.0 / 255.0)
    return cv2.GaussianBlur(alpha, (0, 0), edge_px) if edge_px > 0 else alpha


def _paint_pupil(canvas: _Canvas, pupil: Ellipse, level: float, opening_low: np.ndarray, scale: int, edge_px: float) -> float:
    """Draw the entrance pupil at full resolution; returns the fraction the lids leave visible."""
    h, w = canvas.img.shape
    x0, y0, x1, y1 = pupil.bbox(3.0 * edge_px + 2.0, w, h)
    if x1 <= x0 or y1 <= y0:
        return 0.0
    alpha = _pupil_alpha(pupil, x0, y0, (y1 - y0, x1 - x0), edge_px)
    ys, xs = np.mgrid[y0:y1, x0:x1].astype(np.float32)
    open_here = _sample_low(opening_low, xs, ys, scale)
    inside = alpha > 0.5
    alpha *= open_here
    canvas.blend(y0, x0, alpha, level)
    return float(np.mean(open_here[inside] > 0.5)) if inside.any() else 0.0


def _sample_low(low: np.ndarray, xs: np.ndarray, ys: np.ndarray, scale: int) -> np.ndarray:
    """Bilinear lookup of a low-resolution layer at full-resolution pixel coordinates."""
    mx = ((xs + 0.5) / scale - 0.5).astype(np.float32)
    my = ((ys + 0.5) / scale - 0.5).astype(np.float32)
    return cv2.remap(low, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


# --------------------------------------------------------------------------------------------
# Glints
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Glints:
    pixels: np.ndarray
    visible: np.ndarray
    over_pupil: np.ndarray
    energy: np.ndarray
    cov: np.ndarray  # (n, 2, 2) without PSF


def _marker_glints(
    track: MarkerTrack, scene: Scene, rig: Rig, t: float, gaze: np.ndarray, settings: RenderSettings
) -> tuple[MarkerPose, _Glints, float]:
    layout = track.layout
    pose = scene.marker_pose(track, t)
    patches = layout.patches()
    n = len(patches)
    centres = np.array([[p.x, p.y] for p in patches])
    radii = np.array([p.diameter / 2.0 for p in patches])
    th = np.linspace(0.0, 2 * np.pi, _RIM_POINTS, endpoint=False)
    rim = (centres[:, None, :] + radii[:, None, None] * np.stack([np.cos(th), np.sin(th)], axis=1)[None]).reshape(-1, 2)
    pts = np.concatenate([track.patch_points_head_m(pose), marker_points_in_head(rim, pose.R_HM, pose.position_m)])
    proj = rig.project_to_glints(pts, gaze)
    px = proj.pixels[:n]
    rim_px = proj.pixels[n:].reshape(n, _RIM_POINTS, 2)
    delta = rim_px - px[:, None, :]
    cov = np.einsum("nki,nkj->nij", np.nan_to_num(delta), np.nan_to_num(delta)) / (2.0 * _RIM_POINTS)
    if settings.motion_blur and settings.exposure_s > 0:
        half = settings.exposure_s / 2.0
        ends = []
        for dt in (-half, half):
            p = scene.marker_pose(track, t + dt)
            ends.append(rig.project_to_glints(track.patch_points_head_m(p), scene.gaze_at(t + dt)).pixels)
        streak = ends[1] - ends[0]
        streak = np.where(np.isfinite(streak), streak, 0.0)  # a glint appearing or vanishing mid-exposure
        cov = cov + np.einsum("ni,nj->nij", streak, streak) / 12.0
    P = pts[:n] * 1000.0
    S = proj.reflection_points_head_mm[:n]
    energy, faces_eye = patch_glint_energy(
        P, S, pose.R_HM[:, 2], 2.0 * radii, rig.camera_position, rig.led_position, SHEETINGS[settings.sheeting]
    )
    glints = _Glints(px, proj.visible[:n] & faces_eye, proj.over_pupil[:n], settings.glint_energy_ref * energy, cov)
    return pose, glints, float(np.median(observation_angle_deg(P, S, rig.led_position)))


def _splat(canvas: _Canvas, centre: np.ndarray, cov: np.ndarray, energy: float) -> float:
    """Add a 2-D Gaussian of integrated ``energy`` into a local window; returns its peak."""
    det = float(np.linalg.det(cov))
    inv = np.linalg.inv(cov)
    half = int(math.ceil(4.0 * math.sqrt(float(np.linalg.eigvalsh(cov)[-1])))) + 1
    h, w = canvas.img.shape
    cx, cy = int(round(centre[0])), int(round(centre[1]))
    x0, x1 = max(0, cx - half), min(w, cx + half + 1)
    y0, y1 = max(0, cy - half), min(h, cy + half + 1)
    peak = energy / (2.0 * math.pi * math.sqrt(det))
    if x1 <= x0 or y1 <= y0:
        return peak
    dx = (np.arange(x0, x1) - centre[0])[None, :]
    dy = (np.arange(y0, y1) - centre[1])[:, None]
    q = inv[0, 0] * dx * dx + 2.0 * inv[0, 1] * dx * dy + inv[1, 1] * dy * dy
    canvas.add(y0, x0, (peak * np.exp(-0.5 * q)).astype(np.float32))
    return peak


# --------------------------------------------------------------------------------------------
# Noise
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=2)
def _noise_bank(size: int) -> np.ndarray:
    """Standard normals, float32, one frame plus slack; frames read it at random offsets."""
    return np.random.default_rng(0x6C1E7).standard_normal(size + _NOISE_SLACK, dtype=np.float32)


@functools.lru_cache(maxsize=2)
def _noise_bank_min(size: int) -> float:
    return float(_noise_bank(size).min())


def _finish(canvas: _Canvas, floor: float, rng: np.random.Generator) -> np.ndarray:
    """Noise, rounding and clipping to the output bit depth.

    ``floor`` is the darkest noise-free level in the frame. Clipping at 0 costs a full pass, so
    it is skipped when even the bank's most negative sample at that level cannot go below −0.5 DN
    (true for any realistic appearance; the result is the same either way).
    """
    img = canvas.img
    h, w = img.shape
    lowest = floor
    if canvas.sigma is not None:
        offset = int(rng.integers(0, _NOISE_SLACK))
        noise = _noise_bank(h * w)[offset : offset + h * w].reshape(h, w)
        cv2.accumulateProduct(canvas.sigma, noise, img)
        lowest = floor + canvas.level_sigma(floor) * _noise_bank_min(h * w)
    if lowest < -0.49:
        img = cv2.max(img, 0.0)
    if canvas.settings.bit_depth == 8:
        return cv2.convertScaleAbs(img)
    return np.clip(np.rint(img * 257.0), 0, 65535).astype(np.uint16)


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def render_frame(
    scene: Scene,
    rig: Rig,
    t: float,
    rng: np.random.Generator,
    *,
    appearance: Appearance = Appearance(),
    settings: RenderSettings = RenderSettings(),
    frame: int = 0,
) -> tuple[np.ndarray, FrameTruth]:
    """Render the eye camera's frame at time ``t`` (seconds) and its ground truth.

    Parameters
    ----------
    scene : Scene
        Markers, gaze, blinks and spurious sources over time.
    rig : Rig
        Camera, eye and LED (``Participant.rig(session)`` for a simulated person).
    t : float
        Time in seconds.
    rng : numpy.random.Generator
        The only source of randomness (sensor noise); the same generator state gives the same
        frame bit for bit.
    appearance : Appearance
        Grey levels and texture seed of the face and eye.
    settings : RenderSettings
    frame : int
        Frame index written into the truth.

    Returns
    -------
    image : ndarray (height, width), uint8 or uint16
    truth : FrameTruth
    """
    cam = rig.camera
    scale = settings.base_scale
    static = _static_fields(rig, appearance, scale)
    if scene.pupil is not None:  # the pupil's size at t (the static fields stay the base rig's)
        eye_t = replace(rig.eye, pupil_diameter_mm=scene.pupil.diameter_mm(rig.eye.pupil_diameter_mm, t))
        rig = replace(rig, eye=eye_t)
    geo = _frame_geometry(scene, rig, t, settings.pupil_refraction)
    low_shape = static.skin.shape
    opening = _opening_mask(geo, low_shape, scale)
    eye_layer = static.sclera.copy()
    _paint_iris(eye_layer, geo.limbus.scaled(scale), static, settings.corneal_background)
    low = static.skin + opening * (eye_layer - static.skin)
    _paint_lids_and_lashes(low, geo, static, appearance, scale, settings.lashes)
    canvas = _Canvas(_upsample(low, cam.width, cam.height), None, settings)
    if settings.noise:
        sigma_low = np.sqrt(
            np.float32(settings.read_noise_dn**2) + np.maximum(low, 0.0) * np.float32(1.0 / settings.electrons_per_dn)
        )
        canvas.sigma = _upsample(sigma_low, cam.width, cam.height)
    edge = settings.blur_sigma_px
    pupil_visible = _paint_pupil(canvas, geo.pupil, appearance.pupil_level, opening, scale, edge)
    lashes = _paint_cornea_lashes(canvas, geo, static, appearance, edge) if settings.lashes else None

    def clear(pixels: np.ndarray) -> np.ndarray:
        """The fraction of light from ``pixels`` that neither the lids nor the lashes block."""
        out = _lid_openness(opening, pixels, scale)
        return out if lashes is None else out * (1.0 - lashes.coverage(pixels))

    psf = np.eye(2) * edge**2
    markers = []
    for track in scene.markers:
        pose, glints, observation = _marker_glints(track, scene, rig, t, geo.gaze, settings)
        open_at = clear(glints.pixels)
        visible = glints.visible & (open_at > 0.5)
        over_pupil = glints.over_pupil
        if settings.pupil_refraction:  # over the pupil as the camera sees it through the cornea
            over_pupil = np.all(np.isfinite(glints.pixels), axis=1) & (
                geo.pupil.normalised_radius(np.nan_to_num(glints.pixels)) < 1.0
            )
        peaks = np.zeros(len(glints.energy))
        for i in np.flatnonzero(glints.visible & (open_at > 0.02)):
            peaks[i] = _splat(canvas, glints.pixels[i], glints.cov[i] + psf, glints.energy[i] * open_at[i])
        markers.append(_marker_truth(track, pose, replace(glints, over_pupil=over_pupil), visible, peaks, observation))

    spurious = _draw_spurious(canvas, scene, rig, geo, clear, settings, psf) if settings.spurious else ()
    floor = min(float(low.min()), appearance.pupil_level)
    image = _finish(canvas, floor, rng)
    if settings.jpeg_quality:
        _compress(image, geo.limbus, settings.jpeg_quality)
    truth = FrameTruth(
        frame=frame,
        time_s=float(t),
        gaze_dir_head=tuple(float(v) for v in geo.gaze),
        gazed_marker_id=_gazed_marker(scene, t, geo.gaze),
        eyelid_closure=float(geo.closure),
        blinking=bool(geo.closure > 0.5),
        pupil=PupilTruth(geo.pupil, float(pupil_visible)),
        cornea_centre_head_mm=tuple(float(v) for v in geo.pose.cornea_centre_head_mm),
        markers=tuple(markers),
        spurious=spurious,
    )
    return image, truth


def render_session(
    scene: Scene,
    rig: Rig,
    seed: int,
    *,
    appearance: Appearance = Appearance(),
    settings: RenderSettings = RenderSettings(),
    frames: range | None = None,
) -> Iterator[tuple[np.ndarray, FrameTruth]]:
    """Render ``scene`` frame by frame at its frame rate; frame i uses
    ``numpy.random.default_rng([seed, i])`` so frames are reproducible on their own."""
    for i in frames if frames is not None else range(scene.frame_count):
        yield render_frame(
            scene, rig, scene.frame_time(i), np.random.default_rng([seed, i]), appearance=appearance, settings=settings, frame=i
        )


#: Margin around the limbus that JPEG compression covers, px.
_JPEG_MARGIN_PX = 96


def _compress(image: np.ndarray, limbus: Ellipse, quality: int) -> None:
    """JPEG-encode and decode, in place, the 8×8-block-aligned window around the eye.

    Baseline JPEG codes every 8×8 block of a grey image on its own (the DC prediction between
    blocks is lossless), so the window's pixels are exactly those that compressing the whole
    frame would give; the skin far from the eye, which no detector stage reads, is left as
    rendered (a 4K frame costs ≈ 60 ms to code, the window ≈ 8 ms).
    """
    h, w = image.shape
    x0, y0, x1, y1 = limbus.bbox(_JPEG_MARGIN_PX, w, h)
    x0, y0 = (x0 // 8) * 8, (y0 // 8) * 8
    x1, y1 = min(w, -(-x1 // 8) * 8), min(h, -(-y1 // 8) * 8)
    if x1 <= x0 or y1 <= y0:
        return
    ok, data = cv2.imencode(".jpg", image[y0:y1, x0:x1], [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise GlintError("render: OpenCV could not JPEG-encode the frame")
    image[y0:y1, x0:x1] = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)


def _upsample(low: np.ndarray, width: int, height: int) -> np.ndarray:
    """Bilinear, pixel-centre aligned upsampling of a low-resolution layer to the frame size."""
    if low.shape == (height, width):
        return low.copy()
    return cv2.resize(low, (width, height), interpolation=cv2.INTER_LINEAR)


def _lid_openness(opening: np.ndarray, pixels: np.ndarray, scale: int) -> np.ndarray:
    finite = np.all(np.isfinite(pixels), axis=1)
    out = np.zeros(len(pixels))
    if finite.any():
        p = pixels[finite].astype(np.float32)
        out[finite] = _sample_low(opening, p[:, 0:1], p[:, 1:2], scale)[:, 0]
    return out


def _marker_truth(
    track: MarkerTrack, pose: MarkerPose, glints: _Glints, visible: np.ndarray, peaks: np.ndarray, observation: float
) -> MarkerTruth:
    layout = track.layout
    records = []
    for i, p in enumerate(layout.patches()):
        pixel = glints.pixels[i]
        records.append(
            GlintTruth(
                row=p.row,
                col=p.col,
                role=p.role.name.lower(),
                bit=-1 if p.role is not PatchRole.BIT else int(p.bit),
                pixel=(float(pixel[0]), float(pixel[1])),
                visible=bool(visible[i]),
                over_pupil=bool(glints.over_pupil[i] and visible[i]),
                peak_dn=float(peaks[i]),
            )
        )
    yaw, pitch, roll = pose.yaw_pitch_roll_deg
    return MarkerTruth(
        id=-1 if layout.id is None else int(layout.id),
        code=int(layout.code),
        grid=int(layout.grid),
        name=layout.name,
        R_HM=tuple(tuple(float(v) for v in row) for row in pose.R_HM),
        yaw_deg=float(yaw),
        pitch_deg=float(pitch),
        roll_deg=float(roll),
        distance_m=float(pose.distance_m),
        position_m=tuple(float(v) for v in pose.position_m),
        observation_angle_deg=observation,
        glints=tuple(records),
    )


def _gazed_marker(scene: Scene, t: float, gaze: np.ndarray) -> int | None:
    best, best_angle = None, scene.gaze_tolerance_deg
    for track in scene.markers:
        position = scene.marker_pose(track, t).position_m
        angle = float(angle_between_deg(position, gaze))
        if angle <= best_angle:
            best, best_angle = (-1 if track.layout.id is None else int(track.layout.id)), angle
    return best


def _draw_spurious(canvas: _Canvas, scene: Scene, rig: Rig, geo: _Geometry, clear, settings: RenderSettings, psf):
    """Draw the scene's spurious sources; ``clear(pixels)`` is the unoccluded fraction there."""
    records = []
    h, w = canvas.img.shape
    for source in scene.spurious:
        energy = source.strength * settings.glint_energy_ref
        if source.kind == "lens":
            pixel = np.array([source.image_xy[0] * w - 0.5, source.image_xy[1] * h - 0.5])
            cov = psf * 4.0
            visible = 0 <= pixel[0] < w and 0 <= pixel[1] < h
            open_at = 1.0
        else:
            where = rig.led_position / 1000.0 if source.kind == "led" else np.asarray(source.position_m, float)
            points = [where]
            if source.kind == "lamp":
                points += list(_disc_rim(where, 0.5 * source.size_m))
            proj = rig.project_to_glints(np.array(points), geo.gaze)
            pixel = proj.pixels[0]
            cov = psf
            if source.kind == "lamp":
                delta = np.nan_to_num(proj.pixels[1:] - pixel)
                cov = psf + delta.T @ delta / (2.0 * len(delta))
                energy = source.strength * 255.0 * 2.0 * math.pi * math.sqrt(float(np.linalg.det(cov)))
            open_at = float(clear(proj.pixels[:1])[0])
            visible = bool(proj.visible[0]) and open_at > 0.5
        if visible:
            _splat(canvas, pixel, cov, energy * open_at)
        records.append(SpuriousTruth(source.kind, (float(pixel[0]), float(pixel[1])), bool(visible)))
    return tuple(records)


def _disc_rim(centre_m: np.ndarray, radius_m: float, n: int = _RIM_POINTS) -> np.ndarray:
    """Rim points of a disc of ``radius_m`` at ``centre_m`` facing the head origin."""
    normal = -centre_m / np.linalg.norm(centre_m)
    return _circle_points(centre_m, normal, radius_m, n)


@dataclass(frozen=True, eq=False)
class _LashCover:
    """Full-resolution coverage (0..1) of the lashes in front of the cornea, over one window."""

    x0: int
    y0: int
    alpha: np.ndarray

    def coverage(self, pixels: np.ndarray) -> np.ndarray:
        out = np.zeros(len(pixels))
        h, w = self.alpha.shape
        for i, (x, y) in enumerate(np.asarray(pixels, float)):
            if np.isfinite(x) and np.isfinite(y):
                c, r = int(round(x)) - self.x0, int(round(y)) - self.y0
                if 0 <= r < h and 0 <= c < w:
                    out[i] = self.alpha[r, c]
        return out


def _paint_cornea_lashes(canvas: _Canvas, geo: _Geometry, static: _StaticFields, appearance: Appearance, edge_px: float):
    """Lashes that hang in front of the cornea, drawn at full resolution (so they can hide glints,
    which lie behind them); returns their coverage, or ``None`` without such lashes."""
    params = static.cornea_lash_params
    if len(params) == 0:
        return None
    curves, widths = [], []
    for lid, margin, sign in ((0.0, geo.upper_lid_px, 1.0), (1.0, geo.lower_lid_px, -1.0)):
        mine = params[params[:, 0] == lid]
        if len(mine):
            curves.append(_lash_curves(margin, mine[:, 1:5], sign, geo.px_per_mm, steps=9))
            widths.append(mine[:, 5] * geo.px_per_mm)
    curves, widths = np.concatenate(curves), np.concatenate(widths)
    h, w = canvas.img.shape
    pad = int(math.ceil(widths.max() + 3.0 * edge_px)) + 2
    x0, y0 = (int(max(0, math.floor(np.nanmin(curves[..., k])) - pad)) for k in (0, 1))
    x1 = int(min(w, math.ceil(np.nanmax(curves[..., 0])) + pad))
    y1 = int(min(h, math.ceil(np.nanmax(curves[..., 1])) + pad))
    if x1 <= x0 or y1 <= y0:
        return None
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    for curve, width in zip(curves, widths):
        pts = np.round((curve - (x0, y0)) * 16.0).astype(np.int32)
        cv2.polylines(mask, [pts], False, 255, max(1, int(round(width))), cv2.LINE_AA, 4)
    alpha = mask.astype(np.float32) * (0.97 / 255.0)  # dark lashes are nearly opaque at 850 nm
    if edge_px > 0:
        alpha = cv2.GaussianBlur(alpha, (0, 0), edge_px)
    canvas.blend(y0, x0, alpha, appearance.lash_level)
    return _LashCover(x0, y0, alpha)
