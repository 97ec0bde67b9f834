"""Pose quality: Cramér–Rao bounds of yaw, pitch, roll and distance, and how often IPPE flips.

Both use the four corner anchors (the paper's pose estimator matches them to define the planar
transform) and the optics model's exact forward projection, with the marker centred on the
calibration gaze axis and the eye fixating it.

*Cramér–Rao bound.* The pose has six parameters: yaw, pitch, roll (degrees), distance (m) and
the direction of the marker centre (two angles). With independent Gaussian glint noise σ per
pixel coordinate the Fisher information is JᵀJ/σ², J the Jacobian of the corner glint pixels by
central differences through ``Rig.project_to_glints``; the bound on each parameter's standard
deviation is the square root of the diagonal of its inverse. Values are medians over the
orientation sweep (near face-on the out-of-plane angles are worst: cos θ is flat at 0).

*IPPE flips.* Monte Carlo with a fixed seed: noisy corner glints are back-projected through the
cornea (``Rig.back_project``), turned into normalised bearings of a virtual camera at the mean
reflection point, and solved with ``cv2.solvePnPGeneric(SOLVEPNP_IPPE)``; a flip is a frame whose
best-ranked solution is farther from the true rotation than the other one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from glintdesign.checks.glints import describe_geometry, geometries
from glintdesign.checks.report import CheckResult, Status
from glintdesign.checks.settings import CheckSettings
from glintmarkers.frames import marker_points_in_head, rotation_angle_deg, rotation_from_angles
from glintmarkers.layout import MarkerLayout, PatchRole
from glintmarkers.library import LayoutLibrary

CHECK = "pose"
TITLE = "Pose quality"

#: Central-difference steps: degrees for the angles, metres for distance, radians for the direction.
_STEPS = np.array([1e-3, 1e-3, 1e-3, 1e-5, 1e-6, 1e-6])


def corner_points_mm(layout: MarkerLayout) -> np.ndarray:
    """The four corner anchors' centres (marker frame, mm), as the pose estimator uses them."""
    return np.array([[p.x, p.y] for p in layout.patches() if p.role in (PatchRole.ANCHOR, PatchRole.CORNER)])


def _head_points(points_mm: np.ndarray, params: np.ndarray) -> np.ndarray:
    yaw, pitch, roll, distance, azimuth, elevation = params
    centre = distance * np.array([np.sin(azimuth) * np.cos(elevation), np.sin(elevation), np.cos(azimuth) * np.cos(elevation)])
    return marker_points_in_head(points_mm, rotation_from_angles(yaw, pitch, roll), centre)


def cramer_rao_std(rig, points_mm: np.ndarray, orientations: np.ndarray, distance_m: float, noise_px: float) -> np.ndarray:
    """Cramér–Rao std of (yaw°, pitch°, roll°, distance m) for each orientation: shape (k, 4)."""
    k, n = len(orientations), len(points_mm)
    base = np.column_stack([orientations, np.full(k, distance_m), np.zeros(k), np.zeros(k)])
    offsets = np.concatenate([np.diag(_STEPS), -np.diag(_STEPS)])  # (12, 6)
    params = base[:, None, :] + offsets[None, :, :]
    points = np.stack([_head_points(points_mm, p) for p in params.reshape(-1, 6)])
    pixels = rig.project_to_glints(points.reshape(-1, 3)).pixels.reshape(k, 12, n * 2)
    jacobian = (pixels[:, :6] - pixels[:, 6:]) / (2.0 * _STEPS[None, :, None])  # (k, 6, 2n)
    fisher = np.einsum("kpi,kqi->kpq", jacobian, jacobian) / noise_px**2
    covariance = np.linalg.pinv(fisher)
    return np.sqrt(np.clip(np.diagonal(covariance, axis1=1, axis2=2)[:, :4], 0.0, None))


def ippe_flip_fraction(
    rig,
    points_mm: np.ndarray,
    orientations: np.ndarray,
    distance_m: float,
    noise_px: float,
    trials: int,
    rng: np.random.Generator,
) -> float:
    """Fraction of noisy frames in which IPPE ranks the wrong one of its two solutions first."""
    import cv2

    k, n = len(orientations), len(points_mm)
    rotations = [rotation_from_angles(*o) for o in orientations]
    truth = np.stack([marker_points_in_head(points_mm, R, (0.0, 0.0, distance_m)) for R in rotations])
    clean = rig.project_to_glints(truth.reshape(-1, 3)).pixels.reshape(k, 1, n, 2)
    noisy = clean + rng.normal(0.0, noise_px, size=(k, trials, n, 2))
    _, directions = rig.back_project(noisy.reshape(-1, 2))
    directions = directions.reshape(k * trials, n, 3)
    frames_head, bearings = _virtual_cameras(directions)
    objects = np.column_stack([points_mm / 1000.0, np.zeros(n)]).astype(np.float64)
    truth_rotations = np.repeat(np.stack(rotations), trials, axis=0)
    flips = frames = 0
    for frame in np.flatnonzero(np.all(np.isfinite(bearings), axis=(1, 2))).tolist():
        count, rvecs, _, _ = cv2.solvePnPGeneric(objects, bearings[frame], np.eye(3), np.zeros(5), flags=cv2.SOLVEPNP_IPPE)
        if count < 2:
            continue
        errors = [rotation_angle_deg(frames_head[frame] @ cv2.Rodrigues(rvec)[0], truth_rotations[frame]) for rvec in rvecs[:2]]
        frames += 1
        flips += errors[0] > errors[1]
    return flips / frames if frames else float("nan")


def _virtual_cameras(directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame (m, n, 3 reflected ray directions): a virtual camera R_hv looking along the mean ray,
    and the rays' normalised image coordinates (m, n, 2) in it."""
    z = directions.mean(axis=1)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(np.array([0.0, 1.0, 0.0]), z)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    R_hv = np.stack([x, y, z], axis=2)  # columns: the virtual camera's axes in the head frame
    local = np.einsum("mni,mij->mnj", directions, R_hv)
    return R_hv, np.ascontiguousarray(local[:, :, :2] / local[:, :, 2:3])


@dataclass(frozen=True)
class PoseQuality:
    """Median Cramér–Rao std over the sweep at one distance, and the IPPE flip fraction (NaN if not run)."""

    distance_m: float
    yaw_std_deg: float
    pitch_std_deg: float
    roll_std_deg: float
    distance_std_m: float
    flip_fraction: float

    def status(self, settings: CheckSettings) -> Status:
        orientation = max(self.yaw_std_deg, self.pitch_std_deg)
        relative = self.distance_std_m / self.distance_m
        if orientation > settings.orientation_std_fail_deg or relative > settings.distance_std_fail:
            return Status.FAIL
        if (
            orientation > settings.orientation_std_warn_deg
            or relative > settings.distance_std_warn
            or (np.isfinite(self.flip_fraction) and self.flip_fraction > settings.flip_warn_fraction)
        ):
            return Status.WARN
        return Status.PASS

    def to_dict(self) -> dict:
        return {
            "distance_m": self.distance_m,
            "yaw_std_deg": round(self.yaw_std_deg, 3),
            "pitch_std_deg": round(self.pitch_std_deg, 3),
            "roll_std_deg": round(self.roll_std_deg, 3),
            "distance_std_m": round(self.distance_std_m, 4),
            "ippe_flip_fraction": None if not np.isfinite(self.flip_fraction) else round(self.flip_fraction, 3),
        }


def evaluate(layout: MarkerLayout, distance_m: float, settings: CheckSettings, *, flips: bool = True) -> PoseQuality:
    """Pose quality of ``layout``'s corner anchors at ``distance_m`` (IPPE Monte Carlo when ``flips``)."""
    points = corner_points_mm(layout)
    orientations = settings.orientations()
    bounds = cramer_rao_std(settings.rig, points, orientations, distance_m, settings.glint_noise_px)
    std = np.median(bounds, axis=0) if np.all(np.isfinite(bounds)) else np.full(4, np.inf)  # a corner without a glint
    flip = float("nan")
    if flips:
        rng = np.random.default_rng([settings.seed, int(round(distance_m * 1000))])
        flip = ippe_flip_fraction(
            settings.rig, points, orientations, distance_m, settings.glint_noise_px, settings.ippe_trials, rng
        )
    return PoseQuality(float(distance_m), *map(float, std), flip)


def check_pose(library: LayoutLibrary, settings: CheckSettings) -> CheckResult:
    """Cramér–Rao bounds and IPPE flip fraction at near, middle and far distance, per geometry."""
    numbers, details, statuses, parts = {}, [], [], []
    for layouts in geometries(library).values():
        layout = layouts[0]
        name = describe_geometry(layout)
        results = [evaluate(layout, distance, settings) for distance in settings.pose_distances_m]
        numbers[name] = [result.to_dict() for result in results]
        status = Status.worst(result.status(settings) for result in results)
        statuses.append(status)
        far = results[-1]
        parts.append(
            f"{name}: at {far.distance_m:g} m σ yaw {far.yaw_std_deg:.1f}°, pitch {far.pitch_std_deg:.1f}°, "
            f"roll {far.roll_std_deg:.2f}°, distance {100 * far.distance_std_m:.1f} cm; IPPE flips {far.flip_fraction:.0%}"
        )
        for result in results:
            if result.status(settings) is not Status.PASS:
                details.append(
                    f"{name} at {result.distance_m:g} m: σ yaw {result.yaw_std_deg:.1f}°, pitch {result.pitch_std_deg:.1f}°, "
                    f"distance {100 * result.distance_std_m:.1f} cm, IPPE flips in {result.flip_fraction:.0%} of frames "
                    f"(limits: warn above {settings.orientation_std_warn_deg:g}°, {100 * settings.distance_std_warn:g} % of the "
                    f"distance, {100 * settings.flip_warn_fraction:g} % flips); a larger span or averaging frames helps"
                )
    numbers["model"] = {
        "glint_noise_px": settings.glint_noise_px,
        "points": "four corner anchors",
        "statistic": "median over the sweep",
    }
    return CheckResult(CHECK, TITLE, Status.worst(statuses), "; ".join(parts), numbers, tuple(details))
