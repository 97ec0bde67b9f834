"""The model-based pose: glints back-projected through the cornea, the marker posed in true scale.

The paper treats the corneal image as a pinhole view of a flat marker; ``optics.md`` shows why
that bends pitch, loses the sign of yaw and needs a learned distance curve. This module inverts
the reflection instead, with the same optics the renderer uses (:mod:`glintmarkers.optics`):

1. **Cornea per frame** (:func:`estimate_cornea`). The eye turns about a rotation centre fixed
   to the glasses (:class:`EyeRig`, in the eye camera's frame). The entrance pupil lies on the
   optical axis ``rotation_centre_depth − pupil_depth`` in front of that centre, so the pupil
   ellipse's centre fixes the optical axis: the camera ray through it meets the sphere of that
   radius about the rotation centre. The ellipse centre of an imaged circle is not the image of
   the circle's centre, so the ray is corrected by the offset the exact conic projection of the
   pupil circle predicts (:func:`glintmarkers.optics.circle_image`), iterated to a fixed
   point. The corneal centre then lies ``rotation_centre_depth − cornea_radius`` along the axis,
   with a covariance from the pupil-centre noise and the rotation centre's uncertainty. Without
   a pupil (or with ``use_pupil`` off) the eye is taken at the calibration gaze: the fixed-rig
   fallback.
2. **Pose** (:func:`solve_cornea_pose`). Every glint is back-projected through the cornea
   (reflection point S and reflected ray w); IPPE runs on the rays' bearings in a virtual camera
   at their mean reflection point (:func:`glintmarkers.optics.virtual_camera`), which sees the
   marker unmirrored and at its true scale. Both IPPE solutions are refined by Gauss–Newton on
   the exact model (rotation on so(3), translation): the residual of each glint is the angle
   between its observed reflected ray and the ray to the predicted patch, mapped to pixels by
   the local Jacobian of the back-projection, so it equals the pixel error to first order. Each
   refined solution is then scored by the exact forward projection (the reflection point of
   each predicted patch, Newton from the observed one, projected with the camera model), and
   its covariance is s²(JᵀJ)⁻¹ with s² the residual variance (floored at the glint noise).
   A frame's markers posed from scratch are posed together (:func:`solve_cornea_poses`): those
   with the same number of glints share one back-projection, one refinement and one forward
   check (IPPE still per marker), with the same results as one at a time.
3. **Tracked frames** (:func:`follow_cornea_pose`). A marker followed from the last frame, with
   the same patches, keeps both hypotheses: each starts where its constant velocity takes it and
   takes Gauss–Newton steps with the last frame's Jacobian on the exact forward residuals (no
   back-projection of rays for the Jacobian, no IPPE) until it has converged; its error and
   covariance come from that fresh forward check, and when it does not converge the marker is
   posed from scratch. All of a frame's tracked markers are followed at once
   (:func:`follow_cornea_poses`): they share the cornea and the camera, so their glints go through
   one back-projection and one forward check per step.

Poses are reported in the head frame H (``docs/frames.md``): ``R_HM`` and the marker centre in
metres, through the rig's ``R_head_from_cam`` and head origin (the corneal centre at the
calibration gaze), then the model calibration's residual rotation when it has one.

Examples
--------
>>> import numpy as np
>>> from glintmarkers.frames import marker_points_in_head, rotation_from_angles
>>> from glintmarkers.optics import Rig
>>> rig = Rig.paper_prototype()
>>> square = np.array([[-120.0, 120.0], [120.0, 120.0], [120.0, -120.0], [-120.0, -120.0], [40.0, 120.0]])
>>> truth = rotation_from_angles(25.0, -10.0, 5.0)
>>> pixels = rig.project_to_glints(marker_points_in_head(square, truth, (0.1, 0.0, 3.0))).pixels
>>> model = EyeRig.from_rig(rig)
>>> solutions = solve_cornea_pose(square, pixels, model, estimate_cornea(model, None))
>>> best = min(solutions, key=lambda s: s.error_px)
>>> [round(float(v), 4) for v in best.position_m], best.error_px < 1e-3
([0.1, 0.0, 3.0], True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import ClassVar

import cv2
import numpy as np

from glintmarkers.ellipse import Ellipse
from glintmarkers.frames import so3_exp, so3_exp_many, so3_log_many
from glintmarkers.optics import (
    Camera,
    EyeModel,
    EyePose,
    Rig,
    camera_rays,
    circle_image,
    optical_axis_at_calibration,
    virtual_camera,
)
from glintmarkers.params import Params, setting

#: Pixel step of the numerical Jacobian of the back-projection (the residuals' pixel scale).
_PIXEL_STEP = 0.5
#: The glints, then moved by that step along x and along y (broadcast over the glints: (3, 1, 2)).
_PIXEL_OFFSETS = np.array([[[0.0, 0.0]], [[_PIXEL_STEP, 0.0]], [[0.0, _PIXEL_STEP]]])
#: A tiny ridge on JᵀJ: a degenerate glint set stays solvable (1e-12 px² per unit step, far below any real term).
_DAMPING = 1e-12 * np.eye(6)
#: The virtual camera's intrinsic matrix (its image is in normalised coordinates).
_IDENTITY = np.eye(3)


@dataclass(frozen=True)
class CorneaParams(Params):
    """Settings of the model-based (``cornea``) pose."""

    title: ClassVar[str] = "The model-based pose through the cornea (`glintmarkers.pipeline.cornea`)."

    use_pupil: bool = setting(
        True,
        "",
        "Place the cornea from the pupil ellipse each frame (the eye turns about a centre fixed to the glasses); "
        "off: the fixed-rig fallback (eye at the calibration gaze).",
    )
    pupil_iterations: int = setting(
        3,
        "",
        "Fixed-point corrections of the pupil ray for the offset between an imaged circle's ellipse centre and its centre's image.",
    )
    pupil_noise_px: float = setting(0.1, "px", "Standard deviation of the pupil-centre measurement, for the cornea's covariance.")
    rotation_centre_sd_mm: float = setting(
        0.5,
        "mm",
        "Uncertainty of the eye's rotation centre relative to the camera (per axis), added to the cornea's covariance; a model calibration replaces it with its own.",
    )
    refine_steps: int = setting(
        1,
        "",
        "Gauss–Newton steps on the exact model from each IPPE solution (IPPE on the bearings starts within ~0.03 px of "
        "the optimum, so one step reaches the noise floor).",
    )
    glint_noise_px: float = setting(
        0.02,
        "px",
        "Floor of the glint noise used for the pose covariance (the renderer's glints are found to ≈ 0.02 px; real images 0.05–0.1).",
    )
    follow_tolerance: float = setting(
        1.0,
        "residual variances",
        "Tracked frames (follow_cornea_pose): a warm-started hypothesis is taken as converged when one more step would "
        "lower its cost by less than this many residual variances of the better hypothesis (the unit of the sequential "
        "test's evidence); a marker whose glints moved less than that takes no step.",
    )
    follow_steps: int = setting(
        2,
        "",
        "Tracked frames: Gauss–Newton steps with the last frame's Jacobian before a warm start that has not converged "
        "gives way to the pose from scratch (each step costs one exact forward check).",
    )


@dataclass(frozen=True)
class EyeRig:
    """One wearer's eye and glasses as the model-based pose needs them, in the eye camera's frame (mm).

    Parameters
    ----------
    camera : Camera
    eye : EyeModel
        Corneal radius and asphericity, rotation-centre and pupil depths, kappa.
    rotation_centre_cam_mm : 3-vector
        The eye's rotation centre, fixed to the glasses.
    R_head_from_cam : 3×3
        Head axes from camera axes (columns: the camera's axes in the head frame).
    residual_rotation : 3×3 or None
        A model calibration's remaining correction of R_HM, applied in the head frame (``None``:
        none was needed).
    rotation_centre_sd_mm : float or None
        The rotation centre's uncertainty per axis when a calibration measured it (``None``: the
        pose settings' default for an uncalibrated rig).
    """

    camera: Camera
    eye: EyeModel
    rotation_centre_cam_mm: tuple[float, float, float]
    R_head_from_cam: tuple[tuple[float, float, float], ...]
    residual_rotation: tuple[tuple[float, float, float], ...] | None = None
    rotation_centre_sd_mm: float | None = None

    @classmethod
    def from_rig(cls, rig: Rig) -> EyeRig:
        """The model of a :class:`~glintmarkers.optics.Rig` (head frame) in its camera's frame."""
        eye = rig.eye
        lever = eye.rotation_centre_depth_mm - eye.cornea_radius_mm
        centre_head = -lever * optical_axis_at_calibration(eye)  # the head origin is the rest corneal centre
        return cls(
            camera=rig.camera,
            eye=eye,
            rotation_centre_cam_mm=tuple(float(v) for v in rig.head_to_cam(centre_head[None])[0]),
            R_head_from_cam=rig.R_head_from_cam,
        )

    def with_camera(self, camera: Camera) -> EyeRig:
        return replace(self, camera=camera)

    # The arrays below are derived once per model (they are read in every pose step).
    @cached_property
    def R_hc(self) -> np.ndarray:
        return np.array(self.R_head_from_cam, dtype=float)

    @cached_property
    def rotation_centre(self) -> np.ndarray:
        return np.array(self.rotation_centre_cam_mm, dtype=float)

    @cached_property
    def rest_axis_cam(self) -> np.ndarray:
        """The optical axis (camera frame) at the calibration gaze (the visual axis along head +z)."""
        return self.R_hc.T @ optical_axis_at_calibration(self.eye)

    @cached_property
    def head_origin_cam_mm(self) -> np.ndarray:
        """The head frame's origin, the corneal centre at the calibration gaze, in the camera frame."""
        return self.rotation_centre + self.cornea_lever_mm * self.rest_axis_cam

    @cached_property
    def residual(self) -> np.ndarray | None:
        return None if self.residual_rotation is None else np.array(self.residual_rotation, dtype=float)

    @cached_property
    def covariance_to_head(self) -> np.ndarray:
        """The 6×6 map of a camera-frame pose perturbation (δω [rad], δt [mm]) to the head frame's (δω [rad], δposition [m])."""
        R = self.R_hc if self.residual is None else self.residual @ self.R_hc
        T = np.zeros((6, 6))
        T[:3, :3] = R
        T[3:, 3:] = R / 1000.0
        return T

    @property
    def cornea_lever_mm(self) -> float:
        """Distance from the rotation centre to the corneal centre of curvature."""
        return self.eye.rotation_centre_depth_mm - self.eye.cornea_radius_mm

    @property
    def pupil_lever_mm(self) -> float:
        """Distance from the rotation centre to the entrance-pupil centre."""
        return self.eye.rotation_centre_depth_mm - self.eye.pupil_depth_mm

    def eye_pose(self, optical_axis_cam: np.ndarray) -> EyePose:
        """The eye turned so its optical axis points along ``optical_axis_cam`` (camera-frame coordinates)."""
        o = np.asarray(optical_axis_cam, dtype=float)
        E = self.rotation_centre
        centre = E + self.cornea_lever_mm * o
        apex = centre + self.eye.cornea_radius_mm * o
        return EyePose(o, o, centre, apex, apex - self.eye.pupil_depth_mm * o, np.eye(3))

    def to_head(self, R_cm: np.ndarray, t_cm_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """R_HM and the marker centre in H (metres) from a camera-frame pose (t in mm); or from
        several, (m, 3, 3) and (m, 3)."""
        R = self.R_hc if self.residual is None else self.residual @ self.R_hc
        position = (np.asarray(t_cm_mm, dtype=float) - self.head_origin_cam_mm) @ (R.T / 1000.0)
        return R @ R_cm, position


@dataclass(frozen=True)
class Cornea:
    """The cornea in one frame (camera frame, mm).

    ``pose`` holds the corneal centre, apex and optical axis; ``covariance_mm2`` the 3×3
    covariance of the centre; ``source`` is ``"pupil"`` (placed from the pupil ellipse) or
    ``"fixed"`` (the fixed-rig fallback: eye at the calibration gaze).
    """

    pose: EyePose = field(repr=False)
    covariance_mm2: np.ndarray = field(repr=False)
    source: str

    @property
    def centre_mm(self) -> np.ndarray:
        return self.pose.cornea_centre_head_mm

    @property
    def centre_sd_mm(self) -> float:
        """RMS standard deviation of the centre per axis."""
        return float(math.sqrt(max(np.trace(self.covariance_mm2), 0.0) / 3.0))

    @cached_property
    def lateral_frame(self) -> np.ndarray:
        """The surface's lateral frame, rows (e_a, e_b, optical axis): ``reflection_points``' frame,
        derived once per frame and shared by every marker's forward check."""
        ox, oy, oz = self.pose.optical_axis_head.tolist()  # plain floats: np.cross costs ~50× more on 3-vectors
        ax, ay, az = (0.0, oz, -oy) if abs(ox) < 0.9 else (-oz, 0.0, ox)  # o × x̂, or o × ŷ near x̂
        norm = math.sqrt(ax * ax + ay * ay + az * az)
        ax, ay, az = ax / norm, ay / norm, az / norm
        return np.array([[ax, ay, az], [oy * az - oz * ay, oz * ax - ox * az, ox * ay - oy * ax], [ox, oy, oz]])


def estimate_cornea(model: EyeRig, pupil: Ellipse | None, params: CorneaParams = CorneaParams()) -> Cornea:
    """The cornea of one frame from the pupil ellipse (``None``: the fixed-rig fallback)."""
    sd = params.rotation_centre_sd_mm if model.rotation_centre_sd_mm is None else model.rotation_centre_sd_mm
    prior = np.eye(3) * sd**2
    if pupil is None or not params.use_pupil or not pupil.is_finite():
        return Cornea(model.eye_pose(model.rest_axis_cam), prior, "fixed")
    axis, jacobian = _axis_from_pupil(model, pupil, params.pupil_iterations)
    if axis is None:
        return Cornea(model.eye_pose(model.rest_axis_cam), prior, "fixed")
    centre_jacobian = model.cornea_lever_mm * jacobian  # d centre / d pupil pixel
    covariance = params.pupil_noise_px**2 * centre_jacobian @ centre_jacobian.T + prior
    return Cornea(model.eye_pose(axis), covariance, "pupil")


def _axis_from_pupil(model: EyeRig, pupil: Ellipse, iterations: int) -> tuple[np.ndarray | None, np.ndarray]:
    """The optical axis whose entrance-pupil circle images to an ellipse centred on ``pupil``'s,
    and the axis's Jacobian by the observed centre (3×2, per pixel)."""
    camera = model.camera
    E = model.rotation_centre_cam_mm
    lever = model.pupil_lever_mm
    (fx, skew, cx), (_, fy, cy), _ = camera.K
    if camera.has_distortion:
        ox, oy = (float(v) for v in camera.undistort_points(np.array([pupil.centre]))[0])
    else:  # plain floats: this runs every frame
        oy = (pupil.centre[1] - cy) / fy
        ox = (pupil.centre[0] - cx - skew * oy) / fx
    focal = 0.5 * (fx + fy)
    axis = _axis_through(ox, oy, E, lever)
    if axis is None:
        return None, np.zeros((3, 2))
    radius = model.eye.entrance_pupil_radius_mm
    sx = sy = 0.0
    for _ in range(iterations):
        centre = (E[0] + lever * axis[0], E[1] + lever * axis[1], E[2] + lever * axis[2])
        mx, my, major, _ = circle_image(centre, axis, radius)
        sx, sy = mx - centre[0] / centre[2], my - centre[1] / centre[2]
        radius *= 0.5 * pupil.major / (focal * major)  # the pupil's size varies: match the major axis
        axis = _axis_through(ox - sx, oy - sy, E, lever)
        if axis is None:
            return None, np.zeros((3, 2))
    step = 1.0 / focal  # one pixel in normalised coordinates
    columns = []
    for dx, dy in ((step, 0.0), (0.0, step)):
        moved = _axis_through(ox - sx + dx, oy - sy + dy, E, lever)
        columns.append(np.zeros(3) if moved is None else np.subtract(moved, axis))
    return np.array(axis), np.array(columns).T


def _axis_through(x: float, y: float, E: tuple[float, float, float], lever: float) -> tuple[float, float, float] | None:
    """Unit axis from E to where the camera ray through normalised (x, y) first meets the sphere |X − E| = lever."""
    inv = 1.0 / math.sqrt(x * x + y * y + 1.0)
    v = (x * inv, y * inv, inv)
    b = v[0] * E[0] + v[1] * E[1] + v[2] * E[2]
    disc = b * b - (E[0] * E[0] + E[1] * E[1] + E[2] * E[2] - lever * lever)
    if disc < 0:
        return None
    t = b - math.sqrt(disc)
    return ((t * v[0] - E[0]) / lever, (t * v[1] - E[1]) / lever, (t * v[2] - E[2]) / lever)


@dataclass(frozen=True)
class CorneaSolution:
    """One refined IPPE solution of the model-based pose.

    ``rotation`` is R_HM and ``position_m`` the marker centre in H (metres); ``R_cam`` and
    ``t_cam_mm`` the same pose in the camera frame; ``error_px`` the RMS distance between the
    observed glints and their exact forward projections; ``covariance`` the 6×6 covariance of
    (rotation vector in H [rad], position in H [m]), rotation perturbations on the left.
    ``jacobian`` (2n × 6: the glints' pixel residuals, x then y per glint, by the camera-frame
    perturbation δω [rad], δt [mm]) and ``normal_inverse`` ((JᵀJ)⁻¹) are what
    :func:`follow_cornea_pose` steps the pose with on the next frame; ``motion`` (δω, δt in the
    camera frame) is how a followed pose moved since the last frame, its constant-velocity
    prediction for the next (``None`` when posed from scratch).
    """

    rotation: np.ndarray
    position_m: np.ndarray
    R_cam: np.ndarray
    t_cam_mm: np.ndarray
    error_px: float
    covariance: np.ndarray
    jacobian: np.ndarray = field(repr=False, default=None)
    normal_inverse: np.ndarray = field(repr=False, default=None)
    motion: np.ndarray | None = field(repr=False, default=None)


def solve_cornea_pose(
    object_points_mm: np.ndarray,
    pixels: np.ndarray,
    model: EyeRig,
    cornea: Cornea,
    params: CorneaParams = CorneaParams(),
) -> tuple[CorneaSolution, ...]:
    """Both solutions of the model-based pose of a planar marker, refined and scored (see the module docstring).

    ``object_points_mm`` are the matched patches in the marker frame (mm, (n, 2) or (n, 3) with
    z = 0); ``pixels`` their glints (n, 2). Returns one or two :class:`CorneaSolution`, or an
    empty tuple with fewer than four glints, rays that miss the cornea, or an IPPE failure.
    """
    return solve_cornea_poses([(object_points_mm, pixels)], model, cornea, params)[0]


def solve_cornea_poses(
    markers: Sequence[tuple[np.ndarray, np.ndarray]],
    model: EyeRig,
    cornea: Cornea,
    params: CorneaParams = CorneaParams(),
) -> list[tuple[CorneaSolution, ...]]:
    """:func:`solve_cornea_pose` of each of one frame's markers, given as (object points, pixels):
    the markers with the same number of glints back-projected and refined together (IPPE per
    marker), with the same results (numpy's per-call cost, not the arithmetic, is what a few
    markers of 4–9 glints spend)."""
    out: list[tuple[CorneaSolution, ...]] = [()] * len(markers)
    groups: dict[int, list[tuple[int, np.ndarray, np.ndarray]]] = {}
    for i, (obj, pixels) in enumerate(markers):
        obj = np.asarray(obj, dtype=float)[:, :2]
        if len(obj) >= 4:
            groups.setdefault(len(obj), []).append((i, obj, np.asarray(pixels, dtype=float).reshape(-1, 2)))
    for group in groups.values():
        back = _back_project(model.camera, cornea, model.eye, _offset_pixels([px for _, _, px in group]))
        if back is None and len(group) > 1:  # a ray missed: only its own marker gives way
            for i, obj, px in group:
                out[i] = solve_cornea_poses([(obj, px)], model, cornea, params)[0]
        elif back is not None:
            for i, solved in _solve_group(group, back, model, cornea, params):
                out[i] = solved
    return out


def _offset_pixels(pixels: list[np.ndarray]) -> np.ndarray:
    """The glints of K markers of n glints, then moved by ``_PIXEL_STEP`` along x and y: (3 K n, 2)."""
    if len(pixels) == 1:
        return (pixels[0] + _PIXEL_OFFSETS).reshape(-1, 2)
    return (np.array(pixels)[None] + _PIXEL_OFFSETS[:, None]).reshape(-1, 2)


def _solve_group(group, back, model: EyeRig, cornea: Cornea, params: CorneaParams):
    """The poses from scratch of K markers of n glints each (``group``: (index, patches, glints)),
    back-projected together (``back``: :func:`_back_project` of their offset glints); yields
    (index, solutions) of each marker IPPE solved."""
    K, n = len(group), len(group[0][1])
    lateral, S_all, w_all = (a.reshape(3, K, n, 3) for a in back)
    starts = [_ippe_on_bearings(obj, S_all[0, k], w_all[0, k]) for k, (_, obj, _) in enumerate(group)]
    P = _angle_to_pixel_maps(w_all[0].reshape(-1, 3), w_all[1].reshape(-1, 3), w_all[2].reshape(-1, 3)).reshape(K, n, 2, 3)
    by_count: dict[int, list[int]] = {}
    for k, found in enumerate(starts):
        if found:
            by_count.setdefault(len(found), []).append(k)
    for members in by_count.values():  # markers with the same number of IPPE solutions (two, but for a degenerate IPPE)
        if len(members) == 1:  # one marker: its arrays without the markers' axis (no transposes, no gathers)
            k = members[0]
            X, pixels, S, w, P_k, lat = np.zeros((n, 3)), group[k][2], S_all[0, k], w_all[0, k], P[k], lateral[0, k]
            X[:, :2] = group[k][1]
            Rs, ts = np.array([R for R, _ in starts[k]]), np.array([t for _, t in starts[k]])
        else:
            X = np.zeros((len(members), 1, n, 3))
            X[:, 0, :, :2] = np.array([group[k][1] for k in members])
            pixels = np.concatenate([group[k][2] for k in members])
            pick = slice(None) if len(members) == K else members  # a view, not a gather, when every marker is solved
            S, w, P_k, lat = S_all[0, pick][:, None], w_all[0, pick][:, None], P[pick][:, None], lateral[0, pick]
            Rs = np.array([[R for R, _ in starts[k]] for k in members])
            ts = np.array([[t for _, t in starts[k]] for k in members])
        Rs, ts, J = _refine(Rs, ts, X, S, w, P_k, params)
        m = Rs.shape[-3]
        # The exact forward check of the refined poses: the error, the residual variance.
        glints = _Glints(pixels, lat.reshape(-1, 3), cornea, model.eye, model.camera)
        points = Rs @ X.swapaxes(-1, -2) + ts[..., None]  # ((K,) m, 3, n)
        if len(members) == 1:
            d = glints.residuals(points)
            N = _inverse(J.swapaxes(-1, -2) @ J)
        else:
            d = (
                glints.residuals(points.transpose(1, 2, 0, 3).reshape(m, 3, -1))
                .reshape(m, len(members), n, 2)
                .transpose(1, 0, 2, 3)
            )
            normal = J.swapaxes(-1, -2) @ J
            try:
                N = np.linalg.inv(normal)
            except np.linalg.LinAlgError:  # one marker degenerate: each inverted on its own, as when posed alone
                N = np.array([_inverse(M) for M in normal])
        sq = (d * d).reshape(len(members), m, 2 * n).sum(axis=-1)
        solutions = _solutions(
            Rs.reshape(-1, 3, 3), ts.reshape(-1, 3), sq.ravel(), n, J.reshape(-1, 2 * n, 6), N.reshape(-1, 6, 6), model, params
        )
        for r, k in enumerate(members):
            yield group[k][0], solutions[r * m : (r + 1) * m]


def _refine(Rs, ts, X, S, w, P, params: CorneaParams):
    """IPPE's starts ((K,) m, 3, 3) and ((K,) m, 3) of one marker or K refined by ``refine_steps``
    Gauss–Newton steps on the linearised residuals (patches X (n, 3) or (K, 1, n, 3); ray origins
    S and directions w, (n, 3) or (K, 1, n, 3); angle-to-pixel maps P, (n, 2, 3) or (K, 1, n, 2, 3));
    a start whose cost rose is kept. Returns the poses and their Jacobians ((K,) m, 2n, 6)."""
    start_R, start_t = Rs, ts
    RX, depth, res = _linearised(Rs, ts, X, S, w, P)
    start_cost = (res * res).sum(axis=(-2, -1))
    for _ in range(params.refine_steps):
        J = _jacobian(RX, depth, res, w, P)
        Jt = J.swapaxes(-1, -2)
        step = -np.linalg.solve(Jt @ J + _DAMPING, Jt @ res.reshape(J.shape[:-1] + (1,)))[..., 0]
        Rs = so3_exp_many(step[..., :3]) @ Rs
        ts = ts + step[..., 3:]
        RX, depth, res = _linearised(Rs, ts, X, S, w, P)
    worse = (res * res).sum(axis=(-2, -1)) > start_cost
    if worse.any():  # IPPE's starts lie in the basin of convergence; one whose cost rose keeps its start
        Rs, ts = np.where(worse[..., None, None], start_R, Rs), np.where(worse[..., None], start_t, ts)
        RX, depth, res = _linearised(Rs, ts, X, S, w, P)
    return Rs, ts, _jacobian(RX, depth, res, w, P)  # at the refined poses: the covariance's, and the next frame's warm step


def follow_cornea_pose(
    pixels: np.ndarray,
    previous: tuple[CorneaSolution, ...],
    object_points_mm: np.ndarray,
    model: EyeRig,
    cornea: Cornea,
    params: CorneaParams = CorneaParams(),
) -> tuple[CorneaSolution, ...] | None:
    """The model-based pose of a tracked marker, warm-started from its previous frame's solutions.

    ``previous`` are the marker's solutions on the last frame, for the same patches
    (``object_points_mm``) in the same order as ``pixels``. Each hypothesis is checked against the
    new glints and the new cornea with the exact forward projection, then moved by Gauss–Newton
    steps with the previous frame's Jacobian (no back-projection, no IPPE) until the next step
    would lower its cost by less than ``follow_tolerance`` residual variances of the better
    hypothesis (the unit in which the sequential test weighs their costs; for the better one, a
    step that would move it by less than that fraction of its standard deviation). A hypothesis whose glints moved less
    than their noise takes no step at all: the previous pose stands, re-verified by that check.
    When ``follow_steps`` steps do not get there (the marker moved too far for the last frame's
    linearisation), or a ray misses the cornea, this returns ``None`` and the caller poses the
    marker from scratch (:func:`solve_cornea_pose`). Errors, covariances and the residual
    variance come from the fresh forward check: a followed pose is re-verified, never assumed.
    :func:`follow_cornea_poses` follows all of a frame's markers at once, with the same results.
    """
    return follow_cornea_poses([(pixels, previous, object_points_mm)], model, cornea, params)[0]


def follow_cornea_poses(
    markers: Sequence[tuple[np.ndarray, tuple[CorneaSolution, ...], np.ndarray]],
    model: EyeRig,
    cornea: Cornea,
    params: CorneaParams = CorneaParams(),
) -> list[tuple[CorneaSolution, ...] | None]:
    """:func:`follow_cornea_pose` of each of one frame's tracked markers, given as (pixels,
    previous solutions, object points): their glints back-projected, checked and stepped together.

    The markers share the frame's cornea and camera, and every glint's forward residual depends
    only on its own patch: all markers' glints go through one back-projection and one forward check
    per step, each marker's padded to the most glints (numpy's per-call cost, not the arithmetic,
    is what a few markers of 4–9 glints spend). Each marker converges, or gives up, on its own.
    """
    out: list[tuple[CorneaSolution, ...] | None] = [None] * len(markers)
    groups: dict[int, list[tuple[int, np.ndarray, tuple[CorneaSolution, ...], np.ndarray]]] = {}
    for i, (pixels, previous, obj) in enumerate(markers):
        px = np.asarray(pixels, dtype=float).reshape(-1, 2)
        if previous and all(s.jacobian is not None and s.jacobian.shape[0] == 2 * len(px) for s in previous):
            groups.setdefault(len(previous), []).append((i, px, previous, np.asarray(obj, dtype=float)))
    for group in groups.values():  # markers with the same number of hypotheses (two, but for a degenerate IPPE)
        lateral = _reflection_points(model.camera, cornea, model.eye, np.concatenate([px for _, px, _, _ in group]))
        if lateral is None and len(group) > 1:  # a ray missed: only its own marker gives way
            for member in group:
                out[member[0]] = follow_cornea_poses([member[1:]], model, cornea, params)[0]
        elif lateral is not None:
            for i, solved in zip((member[0] for member in group), _follow_group(group, lateral, model, cornea, params)):
                out[i] = solved
    return out


def _follow_group(group, lateral: np.ndarray, model: EyeRig, cornea: Cornea, params: CorneaParams):
    """The warm-started steps of markers with the same number of hypotheses m (K markers, glints
    padded to n: a padded place repeats the marker's first glint and patch, its residual is zeroed)."""
    sizes = [len(px) for _, px, _, _ in group]
    K, n, m = len(group), max(sizes), len(group[0][2])
    hypotheses = [s for _, _, previous, _ in group for s in previous]
    padded = min(sizes) < n
    pixels = np.concatenate([px for _, px, _, _ in group]) if K > 1 else group[0][1]
    patches = np.concatenate([obj[:, :2] for _, _, _, obj in group]) if K > 1 else group[0][3][:, :2]
    if padded:
        valid = np.arange(n) < np.array(sizes)[:, None]  # (K, n)
        index = (np.cumsum([0] + sizes[:-1])[:, None] + np.arange(n) * valid).ravel()  # a padded place repeats the first glint
        pixels, patches, lateral = pixels[index], patches[index], lateral[index]
        J = np.zeros((K, m, 2 * n, 6))
        for k, (_, _, previous, _) in enumerate(group):
            J[k, :, : 2 * sizes[k]] = [s.jacobian for s in previous]
    else:
        J = np.array([s.jacobian for s in hypotheses]).reshape(K, m, 2 * n, 6)
    X = np.zeros((K, n, 3))
    X[..., :2] = patches.reshape(K, n, 2)
    last_R = np.array([s.R_cam for s in hypotheses]).reshape(K, m, 3, 3)
    last_t = np.array([s.t_cam_mm for s in hypotheses]).reshape(K, m, 3)
    N = np.array([s.normal_inverse for s in hypotheses]).reshape(K, m, 6, 6)
    Rs, ts = last_R, last_t
    moves = [all(s.motion is not None for s in previous) for _, _, previous, _ in group]
    if all(moves):  # constant velocity: a hypothesis moves as it did last frame
        motion = np.array([s.motion for s in hypotheses]).reshape(K, m, 6)
        Rs, ts = so3_exp_many(motion[..., :3]) @ last_R, last_t + motion[..., 3:]
    elif any(moves):
        moved = np.array(moves)
        motion = np.array([s.motion for member, go in zip(group, moves) if go for s in member[2]]).reshape(-1, m, 6)
        Rs, ts = last_R.copy(), last_t.copy()
        Rs[moved] = so3_exp_many(motion[..., :3]) @ last_R[moved]
        ts[moved] = last_t[moved] + motion[..., 3:]
    G = N @ J.transpose(0, 1, 3, 2)  # (K, m, 6, 2n): the least-squares step per residual
    glints = _Glints(pixels, lateral, cornea, model.eye, model.camera)
    dof, floor = [max(2 * size - 6, 1) for size in sizes], params.glint_noise_px**2
    XT = X.transpose(0, 2, 1)[:, None]  # (K, 1, 3, n)
    settled = [False] * K
    found: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = [None] * K
    for k in range(params.follow_steps + 1):
        points = (Rs @ XT + ts[..., None]).transpose(1, 2, 0, 3).reshape(m, 3, K * n)
        d = glints.residuals(points).reshape(m, K, n, 2).transpose(1, 0, 2, 3)
        d = (np.where(valid[:, None, :, None], d, 0.0) if padded else d).reshape(K, m, 2 * n, 1)
        step = -(G @ d)[..., 0]  # (K, m, 6)
        gain = ((J @ step[..., None]) ** 2).sum(axis=(2, 3))  # the linear model's cost reduction ‖J δ‖²
        cost = (d * d).sum(axis=(2, 3))
        moving = [[False] * m for _ in range(K)]
        for j, (costs, gains) in enumerate(zip(cost.tolist(), gain.tolist())):  # plain floats: a few markers
            if settled[j]:
                continue
            # The sequential test weighs the hypotheses' costs in units of the better one's residual
            # variance, so each must converge to within a fraction of that unit, the worse one too.
            variance = max(min(c - g for c, g in zip(costs, gains)) / dof[j], floor)
            moving[j] = [g > params.follow_tolerance * variance for g in gains]
            if not any(moving[j]):
                settled[j], found[j] = True, (Rs[j], ts[j], cost[j])  # views: Rs and ts are replaced, not written
        if all(settled) or k == params.follow_steps:
            break  # the rest: the last frame's linearisation no longer reaches the optimum, pose from scratch
        if all(all(row) for row in moving):  # every hypothesis steps (no mask to apply)
            Rs, ts = so3_exp_many(step[..., :3]) @ Rs, ts + step[..., 3:]
        else:
            go = np.array(moving)
            Rs = np.where(go[..., None, None], so3_exp_many(step[..., :3]) @ Rs, Rs)
            ts = ts + np.where(go[..., None], step[..., 3:], 0.0)
    done = [j for j in range(K) if settled[j]]
    if not done:
        return [None] * K
    kept = slice(None) if len(done) == K else done  # a view, not a gather, when every marker converged
    R_done = np.array([found[j][0] for j in done])
    t_done = np.array([found[j][1] for j in done])
    motion = np.concatenate([so3_log_many(R_done @ last_R[kept].transpose(0, 1, 3, 2)), t_done - last_t[kept]], axis=-1)
    solutions = _solutions(
        R_done.reshape(-1, 3, 3),
        t_done.reshape(-1, 3),
        np.concatenate([found[j][2] for j in done]) if len(done) > 1 else found[done[0]][2],
        n if not padded else np.repeat(np.array(sizes)[done], m),
        [s.jacobian for j in done for s in group[j][2]],
        N[kept].reshape(-1, 6, 6),
        model,
        params,
        list(motion.reshape(-1, 6)),
    )
    out = [None] * K
    for r, j in enumerate(done):
        out[j] = solutions[r * m : (r + 1) * m]
    return out


def _back_project(camera: Camera, cornea: Cornea, eye: EyeModel, pixels: np.ndarray):
    """The camera rays through ``pixels`` (k, 2) reflected by the anterior cornea, in one pass on the
    frame's lateral frame (``optics.reflect_camera_rays``, written out for the pose's hot path).

    In the lateral frame (origin the apex, axes e_a, e_b and the optical axis o) the surface is
    x² + y² + (1+Q) z² + 2Rz = 0 (z along o, negative behind the apex) and its outward normal
    (x, y, (1+Q) z + R). Returns the reflection points in the lateral frame and in the camera frame
    and the unit reflected directions (camera frame), each (k, 3); ``None`` when a ray misses.
    """
    v = camera_rays(camera, pixels) @ cornea.lateral_frame.T  # (k, 3) in the lateral frame
    p = _reflection_points(camera, cornea, eye, pixels, v)
    if p is None:
        return None
    apex, basis = cornea.pose.apex_head_mm, cornea.lateral_frame
    normal = p * np.array([1.0, 1.0, 1.0 + eye.asphericity]) + np.array([0.0, 0.0, eye.cornea_radius_mm])
    normal /= np.sqrt((normal * normal).sum(axis=1))[:, None]
    w = v - (2.0 * (v * normal).sum(axis=1))[:, None] * normal
    return p, p @ basis + apex, w @ basis


def _reflection_points(camera: Camera, cornea: Cornea, eye: EyeModel, pixels: np.ndarray, v: np.ndarray | None = None):
    """Where the camera rays through ``pixels`` (k, 2) meet the anterior cornea, in the lateral frame
    (k, 3) (:func:`_back_project`'s first part, all a tracked frame needs; ``v``: the rays in the
    lateral frame when known); ``None`` when a ray misses."""
    if v is None:  # ``camera_rays``' arithmetic (the residuals' Newton start must be bit-identical), without its guards
        v = np.ones((len(pixels), 3))
        v[:, :2] = camera.undistort_points(pixels)
        v = (v / np.sqrt((v * v).sum(axis=-1, keepdims=True))) @ cornea.lateral_frame.T
    R, Q = eye.cornea_radius_mm, eye.asphericity
    ox, oy, oz = (-(cornea.lateral_frame @ cornea.pose.apex_head_mm)).tolist()  # the camera centre
    a = (v * v) @ np.array([1.0, 1.0, 1.0 + Q])
    b = 2.0 * (v @ np.array([ox, oy, (1.0 + Q) * oz + R]))
    c = ox * ox + oy * oy + (1.0 + Q) * oz * oz + 2.0 * R * oz
    disc = b * b - 4.0 * c * a
    if not disc.min() >= 0.0:  # a ray misses the cornea (or a pixel is NaN)
        return None
    return (v * ((-b - np.sqrt(disc)) / (2.0 * a))[:, None]) + np.array([ox, oy, oz])  # the first intersection


class _Glints:
    """One marker's observed glints and the frame's cornea: the exact forward residuals of posed patches.

    The reflection point of each predicted patch is found by one Newton step on the (conic)
    surface from its glint's observed reflection point (``optics.reflection_points`` with a
    start: the refined poses' patches reflect within a few µm of them, where one step is exact
    to ~1e-4 px), written out on the frame's cached lateral frame, then projected by the camera.
    """

    def __init__(self, pixels: np.ndarray, lateral: np.ndarray, cornea: Cornea, eye: EyeModel, camera: Camera):
        self.pixels, self.camera, self.distorted = pixels, camera, camera.has_distortion
        self.apex, self.basis = cornea.pose.apex_head_mm, cornea.lateral_frame
        R, Q = self.R, self.Q = eye.cornea_radius_mm, eye.asphericity
        # What does not depend on the posed patches, once per marker: the observed reflection points'
        # lateral coordinates (``lateral``: (n, 3) in the lateral frame), moved by h along each lateral
        # axis (2, 3, 1, n), the points on the surface (3, 3, 1, n: x, y and the negated depth), their
        # normals' axial parts and the unit directions to the camera.
        self.xy = (lateral[:, :2].T[:, None, :] + _NEWTON_OFFSETS)[:, :, None]
        z = _conic_depth(self.xy[0] * self.xy[0] + self.xy[1] * self.xy[1], R, Q)
        self.surface = np.concatenate([self.xy, -z[None]])
        self.w = R - (1.0 + Q) * z
        to_camera = (-(self.basis @ self.apex))[:, None, None, None] - self.surface
        self.to_camera = to_camera / np.sqrt((to_camera * to_camera).sum(axis=0))

    def residuals(self, points: np.ndarray) -> np.ndarray:
        """Forward projection minus observed glint (m, n, 2) of patches ``points`` (m, 3, n), camera frame (mm)."""
        m, n = points.shape[0], points.shape[2]
        b = (self.basis @ (points - self.apex[:, None])).transpose(1, 0, 2)[:, None]  # (3, 1, m, n) in the lateral frame
        c = b - self.surface  # (3, 3, m, n): from each surface point to the patch
        s = self.to_camera + c / np.sqrt((c * c).sum(axis=0))
        f = s[:2] * self.w - s[2] * self.xy  # (2, 3, m, n): the bisector × the normal = 0
        j = f[:, 1:] - f[:, :1]  # (2, 2, m, n): its Jacobian × h
        (j11, j12), (j21, j22) = j
        (f1, f2), (x, y) = f[:, 0], self.xy[:, 0]
        det = (j11 * j22 - j12 * j21) / _NEWTON_STEP
        sx = x - (j22 * f1 - j12 * f2) / det
        sy = y - (j11 * f2 - j21 * f1) / det
        lateral = np.empty((m, n, 3))  # filled in place: np.stack's dispatch costs more than its arithmetic here
        lateral[..., 0], lateral[..., 1] = sx, sy
        lateral[..., 2] = -_conic_depth(sx * sx + sy * sy, self.R, self.Q)
        reflection = lateral @ self.basis + self.apex
        if self.distorted:
            return self.camera.project(reflection.reshape(-1, 3)).reshape(m, n, 2) - self.pixels
        (fx, skew, cx), (_, fy, cy), _ = self.camera.K
        z = reflection[..., 2]
        u, v = reflection[..., 0] / z, reflection[..., 1] / z
        pixels = np.empty((m, n, 2))
        pixels[..., 0] = fx * u + skew * v + cx
        pixels[..., 1] = fy * v + cy
        pixels -= self.pixels
        return pixels


#: Forward-difference step (mm) of the Newton step on the surface, and the offsets of its three evaluations.
_NEWTON_STEP = 1e-7
_NEWTON_OFFSETS = np.array([[[0.0], [_NEWTON_STEP], [0.0]], [[0.0], [0.0], [_NEWTON_STEP]]])


def _conic_depth(r2, R, Q):
    """Depth behind the apex of the conic x² + y² + (1+Q) z² − 2Rz = 0 at squared radius r2."""
    return r2 / (R + np.sqrt(np.maximum(R * R - (1.0 + Q) * r2, 0.0)))


def _solutions(Rs, ts, sq, n, J, N, model: EyeRig, params: CorneaParams, motion=None) -> tuple[CorneaSolution, ...]:
    """The solutions of poses (R, t in the camera frame, (m, 3, 3) and (m, 3)) from their summed squared
    exact residuals ``sq`` (m,) over ``n`` glints (an int or (m,)), Jacobians ``J`` (m of 2n × 6),
    normal inverses ``N`` (m, 6, 6) and motions since the last frame."""
    m = len(sq)
    errors = np.sqrt(sq / n)
    variance = np.maximum(sq / np.maximum(2 * np.asarray(n) - 6, 1), params.glint_noise_px**2)
    covariance = _covariance_to_head(variance[:, None, None] * N, model)
    R_hm, positions = model.to_head(Rs, ts)  # every solution at once
    motion = [None] * m if motion is None else motion
    return tuple(
        CorneaSolution(R_hm[k], positions[k], Rs[k], ts[k], float(errors[k]), covariance[k], J[k], N[k], motion[k])
        for k in range(m)
    )


def _angle_to_pixel_maps(w: np.ndarray, w_dx: np.ndarray, w_dy: np.ndarray) -> np.ndarray:
    """Per glint, the 2×3 map from a ray's transverse offset to pixels (n, 2, 3).

    ``w`` are the reflected rays of the glints, ``w_dx`` and ``w_dy`` those of the glints moved by
    ``_PIXEL_STEP`` along x and y. Two unit axes perpendicular to each ray and to each other,
    a ⟂ w and +x, b = w × a, measure its angles; the local Jacobian of those angles by the pixel
    (2×2) is inverted in closed form and applied to them. The rays of a marker 2–4 m ahead leave
    the cornea within ~60° of the optical axis, never along the camera's x axis, so a = w × x̂
    never degenerates.
    """
    wx, wy, wz = w.T
    norm = np.sqrt(wz * wz + wy * wy)
    a1, a2 = wz / norm, -wy / norm  # a = w × (1, 0, 0), normalised: (0, a1, a2)
    axes = np.zeros((len(w), 2, 3))
    axes[:, 0, 1], axes[:, 0, 2] = a1, a2
    axes[:, 1, 0], axes[:, 1, 1], axes[:, 1, 2] = wy * a2 - wz * a1, -(wx * a2), wx * a1  # b = w × a
    moved = np.empty((len(w), 3, 2))  # the moved rays as columns (filled in place: np.stack costs more)
    moved[..., 0], moved[..., 1] = w_dx, w_dy
    d = axes @ moved  # (n, 2, 2): d angle_i / d pixel_j × step
    det = (d[:, 0, 0] * d[:, 1, 1] - d[:, 0, 1] * d[:, 1, 0]) / _PIXEL_STEP
    inverse = np.empty_like(d)
    inverse[:, 0, 0], inverse[:, 0, 1] = d[:, 1, 1] / det, -d[:, 0, 1] / det
    inverse[:, 1, 0], inverse[:, 1, 1] = -d[:, 1, 0] / det, d[:, 0, 0] / det
    return inverse @ axes


def _inverse(M: np.ndarray) -> np.ndarray:
    """The inverses of normal matrices (..., 6, 6), or pseudo-inverses when a degenerate marker makes one singular."""
    try:
        return np.linalg.inv(M)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(M)


def _ippe_on_bearings(obj_mm: np.ndarray, S: np.ndarray, w: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """IPPE's finite solutions (R_cam, t_cam in mm) from the rays' bearings in a virtual camera at their mean origin."""
    R_cv, bearings = virtual_camera(w)
    origin = S.sum(axis=0) / len(S)
    objects = np.zeros((len(obj_mm), 1, 3))
    objects[:, 0, :2] = obj_mm / 1000.0
    try:
        count, rvecs, tvecs, _ = cv2.solvePnPGeneric(
            objects, bearings.reshape(-1, 1, 2), _IDENTITY, None, flags=cv2.SOLVEPNP_IPPE
        )
    except cv2.error:
        return []
    return [
        (R_cv @ so3_exp(rvec), origin + 1000.0 * (R_cv @ tvec.ravel()))
        for rvec, tvec in zip(rvecs[:count], tvecs[:count])
        if math.isfinite(rvec.sum() + tvec.sum())  # IPPE gives NaN for collinear points
    ]


def _linearised(Rs, ts, X, S, w, P):
    """The Gauss–Newton model's residuals of every start at once.

    The residual of glint i is its observed ray's angle to the ray S_i → R·X_i + t, mapped to
    pixels: ``P_i u / (w_i·u)`` with u = R·X_i + t − S_i and P_i (2×3) the ray's two transverse
    axes followed by the local angle-to-pixel Jacobian; to first order it is the pixel error of
    the exact forward projection. Returns the patches turned by each pose (m, n, 3), the depths
    w·u (m, n, 1) and the residuals (m, n, 2).
    """
    RX = X @ Rs.swapaxes(-1, -2)  # (..., m, n, 3)
    u = RX + (ts[..., None, :] - S)
    depth = (u * w).sum(axis=-1)[..., None]
    return RX, depth, (P @ u[..., None])[..., 0] / depth


def _jacobian(RX, depth, res, w, P):
    """The residuals' Jacobian (m, 2n, 6) by (δω, δt): rotations perturbed on the left
    (R ← exp([δω]×)·R), translations additively (mm)."""
    d_u = (P - res[..., None] * w[..., None, :]) / depth[..., None]  # (..., m, n, 2, 3)
    p = RX[..., None, :]  # du/dω = −[R X]×, so each row g of d_u gives (R X) × g
    J = np.empty(RX.shape[:-1] + (2, 6))
    J[..., 0] = p[..., 1] * d_u[..., 2] - p[..., 2] * d_u[..., 1]
    J[..., 1] = p[..., 2] * d_u[..., 0] - p[..., 0] * d_u[..., 2]
    J[..., 2] = p[..., 0] * d_u[..., 1] - p[..., 1] * d_u[..., 0]
    J[..., 3:] = d_u
    return J.reshape(RX.shape[:-2] + (2 * RX.shape[-2], 6))


def _covariance_to_head(covariance_cam: np.ndarray, model: EyeRig) -> np.ndarray:
    """(δω_cam [rad], δt_cam [mm]) covariances (..., 6, 6) → (δω_H [rad], δposition_H [m])."""
    T = model.covariance_to_head
    return T @ covariance_cam @ T.T


__all__ = [
    "Cornea",
    "CorneaParams",
    "CorneaSolution",
    "EyeRig",
    "estimate_cornea",
    "follow_cornea_pose",
    "follow_cornea_poses",
    "solve_cornea_pose",
    "solve_cornea_poses",
]
