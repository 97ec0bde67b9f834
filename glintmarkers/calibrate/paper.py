"""The paper's calibration of ``planar`` poses ("User Calibration", equations 1–2), fitted.

Per user u, on the user's calibration frames (:class:`~glintmarkers.calibrate.recordings.Protocol`):

- **gaze offset** — the median, over frames where the user looks at a known marker, of the
  marker centre projected into the eye image with the estimated pose, minus the pupil centre;
- **rotation correction** — rotation averaging on SO(3) of ``R_true · (R_raw · T)ᵀ`` (``T`` the
  mirror's half-turn, ``pipeline.calibration``): a geodesic L1 median, then the Karcher mean of
  the frames within max(15°, 3 × the median deviation) of it, so frames whose IPPE solution is
  the wrong one (~40° away) do not bend it;
- **pitch offset** b_u — the median of ``θ_true − α·θ̃`` (θ̃ the pitch after the correction);
- **distance scale** s_u — the median of ``‖t‖ / d_true``, and **distance offset** b_u — the
  median of ``d_true − f(‖t‖ / s_u)``.

Across users (:func:`fit_shared_model`): α by least squares of ``θ_true ≈ α·θ̃ + b_u`` with one
intercept per user (the within-user regression), and f = (1 − w)·isotonic + w·linear fitted on
``(‖t‖ / s_u, d_true)`` of every training frame (scikit-learn's ``IsotonicRegression``, a
least-squares line), the weight w chosen from 0, 0.1, …, 1 by the error on held-out distances.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from glintmarkers.calibrate.recordings import Protocol, Recording, Sample, calibration_samples, samples
from glintmarkers.errors import GlintError
from glintmarkers.frames import angles_from_rotation, rotation_angle_deg, rotation_mean, rotation_median, wrap_degrees
from glintmarkers.pipeline.calibration import DistanceCurve, SharedModel, UserCalibration
from glintmarkers.pipeline.pose import MIRROR_TURN

#: Candidate weights of the linear term of f.
LINEAR_WEIGHTS = tuple(np.round(np.linspace(0.0, 1.0, 11), 2))


def turned(sample: Sample, mirrored: bool = True) -> np.ndarray:
    """The sample's raw planar rotation with the mirror's half-turn applied."""
    R = np.asarray(sample.marker.pose.rotation)
    return R @ MIRROR_TURN if mirrored else R


def _planar(items: Sequence[Sample]) -> list[Sample]:
    return [s for s in items if s.marker.pose.method == "planar"]


def fit_rotation_correction(items: Sequence[Sample], mirrored: bool = True) -> tuple[np.ndarray, dict]:
    """The user's rotation correction (see the module docstring) and its fit report."""
    items = _planar(items)
    if not items:
        raise GlintError("rotation correction: no calibration frame with a planar pose and a known orientation")
    offsets = np.stack([s.truth.R_HM @ turned(s, mirrored).T for s in items])
    median = rotation_median(offsets)
    deviation = np.array([rotation_angle_deg(median, R) for R in offsets])
    inliers = deviation <= max(15.0, 3.0 * float(np.median(deviation)))
    correction = rotation_mean(offsets[inliers])
    residual = np.array([rotation_angle_deg(s.truth.R_HM, correction @ turned(s, mirrored)) for s in items])
    report = {
        "frames": len(items),
        "inliers": int(inliers.sum()),
        "residual_deg_median": round(float(np.median(residual)), 3),
        "residual_deg_mean_inliers": round(float(residual[inliers].mean()), 3),
    }
    return correction, report


def aligned_pitch(items: Sequence[Sample], correction: np.ndarray, mirrored: bool = True) -> np.ndarray:
    """θ̃: the pitch (degrees) of each sample after the rotation correction."""
    return np.array([angles_from_rotation(correction @ turned(s, mirrored))[1] for s in items])


def true_pitch(items: Sequence[Sample]) -> np.ndarray:
    return np.array([s.truth.yaw_pitch_roll_deg[1] for s in items])


def fit_pitch_scale(groups: Sequence[tuple[np.ndarray, np.ndarray]]) -> float:
    """α of equation 1 from (θ̃, θ_true) of several users: θ_true ≈ α·θ̃ + b_u, one b_u per user."""
    num = den = 0.0
    for aligned, truth in groups:
        if len(aligned) < 2:
            continue
        a = aligned - aligned.mean()
        num += float(a @ (truth - truth.mean()))
        den += float(a @ a)
    if den <= 0:
        raise GlintError("pitch scale: the training frames do not vary in pitch")
    return num / den


def pitch_offset(aligned: np.ndarray, truth: np.ndarray, alpha: float) -> float:
    """b_u of equation 1: the median of θ_true − α·θ̃ over the user's calibration frames."""
    return float(np.median(truth - alpha * aligned))


def distance_inputs(items: Sequence[Sample]) -> tuple[np.ndarray, np.ndarray]:
    """(‖t‖, d_true) of planar samples."""
    items = _planar(items)
    return np.array([s.marker.pose.norm_t for s in items]), np.array([s.truth.distance_m for s in items])


def distance_scale(norm_t: np.ndarray, distance: np.ndarray) -> float:
    """s_u of equation 2: the median of ‖t‖ / d_true over the user's calibration frames."""
    if len(norm_t) == 0:
        raise GlintError("distance scale: no calibration frame with a planar pose and a known distance")
    return float(np.median(norm_t / distance))


def distance_offset(curve: DistanceCurve, x: np.ndarray, distance: np.ndarray) -> float:
    """b_u of equation 2: the median of d_true − f(‖t‖ / s_u)."""
    return float(np.median(distance - curve(x)))


@dataclass(frozen=True)
class _UserDistance:
    """One training user's scaled estimates: all frames, and the calibration frames for b_u."""

    x: np.ndarray
    d: np.ndarray
    calib_x: np.ndarray
    calib_d: np.ndarray


def fit_distance_curve(users: Sequence[_UserDistance], weight: float | None = None) -> DistanceCurve:
    """f of equation 2 on the users' pooled (x, d); ``weight`` None chooses it by cross-validation
    over held-out distances (:func:`_choose_weight`)."""
    x = np.concatenate([u.x for u in users])
    d = np.concatenate([u.d for u in users])
    if len(x) < 2 or np.ptp(x) <= 0:
        raise GlintError("distance curve: the training frames do not vary in distance")
    if weight is None:
        weight = _choose_weight(x, d)
    from sklearn.isotonic import IsotonicRegression

    iso = IsotonicRegression(increasing=True, out_of_bounds="clip").fit(x, d)
    slope, intercept = np.polyfit(x, d, 1)
    return DistanceCurve(tuple(iso.X_thresholds_), tuple(iso.y_thresholds_), float(slope), float(intercept), float(weight))


def _choose_weight(x: np.ndarray, d: np.ndarray, bin_m: float = 0.5) -> float:
    """The linear term's weight that predicts held-out distances best.

    Each 0.5 m bin of true distance is held out in turn and predicted by f fitted on the others;
    the weight with the lowest mean absolute error wins (ties: the smaller weight). A calibration
    at a few fixed distances (the paper's 2, 3 and 4 m) makes the isotonic part a staircase that
    fits every training frame exactly; only distances it has not seen show that it does not
    interpolate, so the weight is chosen on those. One distance bin alone: 0.5.
    """
    bins = np.floor(d / bin_m).astype(int)
    if len(np.unique(bins)) < 2:
        return 0.5
    from sklearn.isotonic import IsotonicRegression

    errors = dict.fromkeys(LINEAR_WEIGHTS, 0.0)
    for held in np.unique(bins):
        train, test = bins != held, bins == held
        if np.ptp(x[train]) <= 0:
            continue
        iso = IsotonicRegression(increasing=True, out_of_bounds="clip").fit(x[train], d[train])
        slope, intercept = np.polyfit(x[train], d[train], 1)
        iso_pred, lin_pred = iso.predict(x[test]), slope * x[test] + intercept
        for w in LINEAR_WEIGHTS:
            errors[w] += float(np.mean(np.abs((1.0 - w) * iso_pred + w * lin_pred - d[test])))
    return float(min(errors, key=lambda w: (errors[w], w)))


def fit_shared_model(
    users: Mapping[str, Sequence[Recording]], protocol: Protocol = Protocol(), *, name: str = "shared", mirrored: bool = True
) -> SharedModel:
    """α and f from several users' recordings (planar poses with known truth).

    Each user's own parts (rotation correction, s_u) come from their calibration frames under
    ``protocol``; α and f are then fitted on all of their frames.
    """
    groups = {}
    for user, recordings in users.items():
        every = _planar(list(samples(recordings)))
        orientation = calibration_samples(recordings, protocol, "orientation")
        groups[user] = (every, orientation, calibration_samples(recordings, protocol, "distance"))
    return shared_model_from_samples(groups, protocol, name=name, mirrored=mirrored)


def shared_model_from_samples(
    users: Mapping[str, tuple[Sequence[Sample], Sequence[Sample], Sequence[Sample]]],
    protocol: Protocol | None = None,
    *,
    name: str = "shared",
    mirrored: bool = True,
) -> SharedModel:
    """α and f from each user's (every frame, orientation-calibration frames, distance-calibration frames).

    A sample needs ``marker.pose`` (a :class:`~glintmarkers.pipeline.results.RawPose`) and
    ``truth.R_HM``, ``truth.yaw_pitch_roll_deg``, ``truth.distance_m``; only ``planar`` poses count.
    """
    pitch_groups, distance_users, frames = [], [], 0
    for every, orientation, distance in users.values():
        every = _planar(list(every))
        frames += len(every)
        if not every:
            continue
        correction, _ = fit_rotation_correction(orientation, mirrored)
        pitch_groups.append((aligned_pitch(every, correction, mirrored), true_pitch(every)))
        calib_t, calib_d = distance_inputs(distance)
        scale = distance_scale(calib_t, calib_d)
        all_t, all_d = distance_inputs(every)
        distance_users.append(_UserDistance(all_t / scale, all_d, calib_t / scale, calib_d))
    if len(pitch_groups) < 1:
        raise GlintError("shared model: no user has planar poses with known truth")
    alpha = fit_pitch_scale(pitch_groups)
    curve = fit_distance_curve(distance_users)
    fit = {
        "users": sorted(users),
        "frames": frames,
        "pitch_scale_residual_deg": round(_pitch_residual(pitch_groups, alpha), 3),
        "distance_residual_m": round(_distance_residual(distance_users, curve), 4),
        "linear_weight": curve.weight,
    }
    if protocol is not None:
        fit["protocol"] = {"orientation_s": list(protocol.orientation), "distance_s": list(protocol.distance)}
    return SharedModel(alpha, curve, name=name, fit=fit)


def _pitch_residual(groups, alpha: float) -> float:
    errors = [np.abs(t - alpha * a - np.median(t - alpha * a)) for a, t in groups]
    return float(np.mean(np.concatenate(errors)))


def _distance_residual(users: Sequence[_UserDistance], curve: DistanceCurve) -> float:
    errors = [np.abs(curve(u.x) + distance_offset(curve, u.calib_x, u.calib_d) - u.d) for u in users]
    return float(np.mean(np.concatenate(errors)))


def fit_user_planar(
    recordings: Sequence[Recording], shared: SharedModel, protocol: Protocol = Protocol(), *, mirrored: bool = True
) -> tuple[UserCalibration, dict]:
    """The user's parts of the paper's calibration (rotation correction, b_u of pitch, s_u and b_u of
    distance) with ``shared``'s α and f; parts without calibration frames stay ``None``."""
    orientation = calibration_samples(recordings, protocol, "orientation")
    return user_planar_from_samples(orientation, calibration_samples(recordings, protocol, "distance"), shared, mirrored=mirrored)


def user_planar_from_samples(
    orientation: Sequence[Sample], distance: Sequence[Sample], shared: SharedModel, *, mirrored: bool = True
) -> tuple[UserCalibration, dict]:
    """:func:`fit_user_planar` on the user's orientation- and distance-calibration samples
    (shaped as for :func:`shared_model_from_samples`)."""
    report: dict = {}
    parts: dict = {"mirrored": mirrored}
    orientation = _planar(orientation)
    if orientation:
        correction, report["rotation_correction"] = fit_rotation_correction(orientation, mirrored)
        aligned = aligned_pitch(orientation, correction, mirrored)
        offset = pitch_offset(aligned, true_pitch(orientation), shared.pitch_scale)
        residual = np.abs(wrap_degrees(shared.pitch_scale * aligned + offset - true_pitch(orientation)))
        report["pitch_residual_deg"] = round(float(np.mean(residual)), 3)
        parts.update(rotation_correction=tuple(map(tuple, correction)), pitch_scale=shared.pitch_scale, pitch_offset_deg=offset)
    distance = _planar(distance)
    if distance:
        norm_t, truth = distance_inputs(distance)
        scale = distance_scale(norm_t, truth)
        offset = distance_offset(shared.distance_curve, norm_t / scale, truth)
        residual = np.abs(shared.distance_curve(norm_t / scale) + offset - truth)
        report["distance"] = {"frames": len(distance), "residual_m": round(float(np.mean(residual)), 4)}
        parts.update(distance_curve=shared.distance_curve, distance_scale=scale, distance_offset_m=offset)
    calibration = UserCalibration(**parts, shared_model={"name": shared.name, "digest": shared.digest})
    return calibration, report
