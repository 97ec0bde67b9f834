"""The model-based calibration of the ``cornea`` pose, and the gaze offset of both methods.

:func:`fit_eye_model` fits, per user, what the cornea pose assumes about the eye and the
glasses, by robust (Huber) least squares on the calibration frames of the paper's protocol:
the corneal radius (the distance scale: a marker's reflection shrinks as R/2D), the corneal
asphericity, the eye's rotation centre relative to the camera (3), and the head axes relative to
the camera (a small rotation, 3). The residuals are pixels: for every calibration glint, the
exact forward projection (``glintmarkers.optics``) of its patch at the *known* pose, through the
cornea placed from that frame's pupil ellipse with the candidate model, minus the observed
glint. Weak Gaussian priors (the population spread) keep the problem well posed. Kappa follows
from the fixation frames (the visual axis through the corneal centre at the looked-at marker);
a residual rotation (a geodesic median) is kept only when it lowers the median orientation error
on the held-out second half of the calibration frames. Frames the nominal model misses by far
(a glint matched to the wrong patch) are left out first.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from glintmarkers.calibrate.recordings import Sample
from glintmarkers.errors import GlintError
from glintmarkers.frames import marker_points_in_head, rotation_angle_deg, rotation_median, so3_exp
from glintmarkers.layout import MarkerLayout
from glintmarkers.optics import camera_rays, reflect_camera_rays, reflection_points
from glintmarkers.pipeline.cornea import CorneaParams, EyeRig, estimate_cornea, solve_cornea_pose

#: Prior standard deviations: corneal radius (mm), asphericity, rotation centre (mm), head axes (degrees).
PRIOR_RADIUS_MM = 0.4
PRIOR_ASPHERICITY = 0.15
PRIOR_CENTRE_MM = 3.0
PRIOR_AXES_DEG = 10.0
#: How far the fit may move each parameter from the nominal model (radius mm, asphericity, centre mm,
#: axes rad): five prior standard deviations, which also keeps the eye model valid (iris < cornea).
BOUNDS = 5.0 * np.array(
    [PRIOR_RADIUS_MM, PRIOR_ASPHERICITY, PRIOR_CENTRE_MM, PRIOR_CENTRE_MM, PRIOR_CENTRE_MM, *[math.radians(PRIOR_AXES_DEG)] * 3]
)
#: A residual rotation is kept only if it lowers the held-out orientation error by this fraction.
RESIDUAL_GAIN = 0.1


@dataclass(frozen=True)
class _Frame:
    """One calibration glint set: observed pixels, patch points in the marker frame, pupil, truth."""

    pixels: np.ndarray
    patches_mm: np.ndarray
    pupil: object
    R_HM: np.ndarray
    position_m: np.ndarray
    time_s: float
    gazed: bool
    gaze_dir_head: np.ndarray | None


def fit_eye_model(
    items: Sequence[Sample],
    layouts: dict[int, MarkerLayout],
    nominal: EyeRig,
    *,
    params: CorneaParams = CorneaParams(),
    noise_px: float = 0.05,
    max_frames: int = 60,
) -> tuple[EyeRig, dict]:
    """The user's :class:`~glintmarkers.pipeline.cornea.EyeRig` from calibration samples with known
    poses (their truth needs the marker's position in H), and the fit's report."""
    frames = _frames(items, layouts, max_frames)
    if len(frames) < 3:
        raise GlintError(
            "model calibration: needs at least 3 calibration frames with a pupil, 4+ glints and the marker's position (x_m, y_m, z_m)"
        )
    from scipy.optimize import least_squares

    x0 = np.array([nominal.eye.cornea_radius_mm, nominal.eye.asphericity, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    prior_sd = np.array([PRIOR_RADIUS_MM, PRIOR_ASPHERICITY, *[PRIOR_CENTRE_MM] * 3, *[math.radians(PRIOR_AXES_DEG)] * 3])
    kept = frames

    def residuals(x: np.ndarray) -> np.ndarray:
        model = _model(nominal, x)
        return np.concatenate([_glint_residuals(model, f, params) for f in kept] + [noise_px * (x - x0) / prior_sd])

    # Plain least squares first (the nominal start can be pixels off, where the Huber loss is as
    # slow as L1), on the frames the nominal model does not miss by far; then, on the frames the
    # rough model does not miss by far, the robust fit from there.
    bounds = (x0 - BOUNDS, x0 + BOUNDS)
    kept = _screen(frames, nominal, params)
    rough = least_squares(residuals, x0, x_scale="jac", diff_step=1e-6, ftol=1e-4, xtol=1e-4, max_nfev=8, bounds=bounds)
    kept = _screen(frames, _model(nominal, rough.x), params)
    dropped = len(frames) - len(kept)
    start = residuals(x0)
    fit = least_squares(
        residuals,
        rough.x,
        bounds=bounds,
        loss="huber",
        f_scale=3.0 * noise_px,
        x_scale="jac",
        diff_step=1e-6,
        ftol=1e-6,
        xtol=1e-6,
        max_nfev=20,
    )
    frames = kept
    model = _model(nominal, fit.x)
    sd = _centre_sd(fit, len(frames), noise_px)
    model = replace(model, eye=replace(model.eye, kappa_deg=_kappa(model, frames, params)), rotation_centre_sd_mm=sd)
    model, residual_report = _residual_rotation(model, frames, params)
    glints = fit.fun[: -len(x0)]
    report = {
        "frames": len(frames),
        "frames_dropped": dropped,
        "glints": int(len(glints) // 2),
        "rms_px_before": round(float(np.sqrt(np.mean(start[: -len(x0)] ** 2))), 4),
        "rms_px_after": round(float(np.sqrt(np.mean(glints**2))), 4),
        "cornea_radius_mm": round(model.eye.cornea_radius_mm, 4),
        "asphericity": round(model.eye.asphericity, 4),
        "kappa_deg": [round(v, 3) for v in model.eye.kappa_deg],
        "rotation_centre_shift_mm": [round(float(v), 4) for v in fit.x[2:5]],
        "head_axes_turn_deg": round(math.degrees(float(np.linalg.norm(fit.x[5:8]))), 4),
        "rotation_centre_sd_mm": round(sd, 4),
        **residual_report,
    }
    return model, report


def _frames(items, layouts, max_frames: int) -> list[_Frame]:
    usable = [
        s
        for s in items
        if s.truth.position_m is not None
        and not s.result.blink
        and s.result.pupil.ellipse is not None
        and len(s.marker.patch_indices) >= 4
        and s.marker.id in layouts
    ]
    if len(usable) > max_frames:
        usable = [usable[i] for i in np.linspace(0, len(usable) - 1, max_frames).round().astype(int)]
    out = []
    for s in usable:
        patches = layouts[s.marker.id].patches()
        out.append(
            _Frame(
                pixels=np.array(s.marker.glints, dtype=float),
                patches_mm=np.array([[patches[i].x, patches[i].y] for i in s.marker.patch_indices]),
                pupil=s.result.pupil.ellipse,
                R_HM=s.truth.R_HM,
                position_m=s.truth.position_m,
                time_s=s.time_s,
                gazed=s.gazed,
                gaze_dir_head=s.gaze_dir_head,
            )
        )
    return out


def _screen(frames: list[_Frame], model: EyeRig, params: CorneaParams) -> list[_Frame]:
    """The frames whose glints ``model`` does not miss by far more than the others' (a glint
    matched to the wrong patch, a pupil misread under a lid): RMS at most 5 × the median and
    1 px. Fewer than three left: all frames."""
    rms = np.array([math.sqrt(float(np.mean(_glint_residuals(model, f, params) ** 2))) for f in frames])
    keep = rms <= max(1.0, 5.0 * float(np.median(rms)))
    return [f for f, k in zip(frames, keep) if k] if keep.sum() >= 3 else frames


def _model(nominal: EyeRig, x: np.ndarray) -> EyeRig:
    eye = replace(nominal.eye, cornea_radius_mm=float(x[0]), asphericity=float(np.clip(x[1], -0.95, 0.95)))
    R = so3_exp(x[5:8]) @ nominal.R_hc
    return replace(
        nominal,
        eye=eye,
        rotation_centre_cam_mm=tuple(float(v) for v in nominal.rotation_centre + x[2:5]),
        R_head_from_cam=tuple(tuple(float(v) for v in row) for row in R),
        residual_rotation=None,
    )


def _glint_residuals(model: EyeRig, frame: _Frame, params: CorneaParams) -> np.ndarray:
    """Predicted minus observed pixels of one frame's glints at the known pose (flattened)."""
    cornea = estimate_cornea(model, frame.pupil, params)
    points_head_mm = marker_points_in_head(frame.patches_mm, frame.R_HM, frame.position_m) * 1000.0
    points_cam = (points_head_mm @ model.R_hc) + model.head_origin_cam_mm  # R_ch · X_H + origin
    start, _ = reflect_camera_rays(np.zeros(3), camera_rays(model.camera, frame.pixels), cornea.pose, model.eye)
    if not np.all(np.isfinite(start)):
        start = None
    predicted = model.camera.project(reflection_points(np.zeros(3), cornea.pose, model.eye, points_cam, start=start))
    residual = (predicted - frame.pixels).ravel()
    return np.where(np.isfinite(residual), residual, 10.0)  # a glint off the model's cornea: a large, finite miss


def _centre_sd(fit, frames: int, noise_px: float) -> float:
    """RMS standard deviation (mm) of the rotation centre from the fit's Jacobian."""
    J = fit.jac
    dof = max(len(fit.fun) - len(fit.x), 1)
    variance = max(float(fit.fun @ fit.fun) / dof, noise_px**2)
    try:
        covariance = variance * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return PRIOR_CENTRE_MM
    return float(math.sqrt(max(np.trace(covariance[2:5, 2:5]), 0.0) / 3.0))


def _kappa(model: EyeRig, frames: Sequence[_Frame], params: CorneaParams) -> tuple[float, float]:
    """Kappa from the fixation frames: the optical axis (from the pupil) against the visual axis
    (the truth's gaze direction, or the direction from the corneal centre to the fixated marker)."""
    values = []
    for f in frames:
        if not f.gazed:
            continue
        cornea = estimate_cornea(model, f.pupil, params)
        if cornea.source != "pupil":
            continue
        R = model.R_hc
        axis = R @ cornea.pose.optical_axis_head
        centre = R @ (cornea.centre_mm - model.head_origin_cam_mm)
        gaze = f.gaze_dir_head if f.gaze_dir_head is not None else f.position_m * 1000.0 - centre
        gaze = gaze / np.linalg.norm(gaze)
        local = _rotation_from_z(gaze).T @ axis
        values.append((math.degrees(math.atan2(local[0], local[2])), math.degrees(math.atan2(local[1], local[2]))))
    if not values:
        return model.eye.kappa_deg
    kh, kv = np.median(np.array(values), axis=0)
    return float(kh), float(kv)


def _rotation_from_z(g: np.ndarray) -> np.ndarray:
    """The smallest rotation taking +z to the unit vector g (the eye model's Listing rotation)."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, g)
    s, c = float(np.linalg.norm(axis)), float(g @ z)
    if s < 1e-12:
        return np.eye(3)
    return so3_exp(axis / s * math.atan2(s, c))


def _residual_rotation(model: EyeRig, frames: Sequence[_Frame], params: CorneaParams) -> tuple[EyeRig, dict]:
    """Fit R_res (R_true ≈ R_res · R_est) on the first half of the frames, test it on the second."""
    pairs = []
    for f in frames:
        solutions = solve_cornea_pose(f.patches_mm, f.pixels, model, estimate_cornea(model, f.pupil, params), params)
        if solutions:
            best = min(solutions, key=lambda s: rotation_angle_deg(s.rotation, f.R_HM))
            pairs.append((f.R_HM, best.rotation))
    if len(pairs) < 4:
        return model, {"residual_rotation": None}
    half = len(pairs) // 2
    fitted = rotation_median(np.stack([t @ e.T for t, e in pairs[:half]]))
    before = float(np.median([rotation_angle_deg(t, e) for t, e in pairs[half:]]))
    after = float(np.median([rotation_angle_deg(t, fitted @ e) for t, e in pairs[half:]]))
    report = {"held_out_error_deg": round(before, 4), "held_out_error_with_residual_deg": round(after, 4)}
    if after < (1.0 - RESIDUAL_GAIN) * before:
        full = rotation_median(np.stack([t @ e.T for t, e in pairs]))
        report["residual_rotation_deg"] = round(rotation_angle_deg(np.eye(3), full), 4)
        return replace(model, residual_rotation=tuple(tuple(float(v) for v in row) for row in full)), report
    report["residual_rotation_deg"] = None
    return model, report


def marker_centre_pixel(sample: Sample, model: EyeRig | None, params: CorneaParams = CorneaParams()) -> np.ndarray | None:
    """Where the marker centre appears in the eye image under the sample's estimated pose: the
    pinhole projection of t for ``planar``, the exact reflection through the frame's cornea for
    ``cornea`` (``None`` without the model or a pupil)."""
    pose = sample.marker.pose
    if pose.method == "planar":
        camera = None if model is None else model.camera
        if camera is None:
            return None
        return camera.project(np.array([pose.translation_m]))[0]
    if model is None or sample.result.pupil.ellipse is None:
        return None
    cornea = estimate_cornea(model, sample.result.pupil.ellipse, params)
    position_mm = np.array(pose.translation_m) * 1000.0
    if model.residual_rotation is not None:
        position_mm = np.array(model.residual_rotation).T @ position_mm
    centre_cam = model.R_hc.T @ position_mm + model.head_origin_cam_mm
    S = reflection_points(np.zeros(3), cornea.pose, model.eye, centre_cam[None])
    return model.camera.project(S)[0]


def fit_gaze_offset(
    items: Sequence[Sample], model: EyeRig | None, params: CorneaParams = CorneaParams()
) -> tuple[tuple[float, float] | None, dict]:
    """The paper's gaze offset: the median, over frames where the user looks at the marker, of its
    projected centre minus the pupil centre (``None`` when no frame has a known fixation)."""
    offsets = []
    for s in items:
        if not s.gazed or s.result.blink or s.result.pupil.centre is None:
            continue
        pixel = marker_centre_pixel(s, model, params)
        if pixel is not None and np.all(np.isfinite(pixel)):
            offsets.append(pixel - np.asarray(s.result.pupil.centre))
    if not offsets:
        return None, {"frames": 0}
    dx, dy = np.median(np.array(offsets), axis=0)
    spread = float(np.median(np.linalg.norm(np.array(offsets) - [dx, dy], axis=1)))
    return (float(dx), float(dy)), {"frames": len(offsets), "median_spread_px": round(spread, 3)}
