"""The one place the frame and angle conventions live (see ``docs/frames.md``).

Marker frame M: millimetres, origin at the centre of the four corners, +x right, +y up, +z out of
the front face. Head frame H: origin at the corneal-sphere centre, +x to the wearer's right, +y
down, +z forward. Orientation is reported as yaw, pitch and roll in degrees with

    R_HM = R_face · R_y(yaw) · R_x(pitch) · R_z(roll),   R_face = diag(1, −1, −1),

so all angles are zero when the marker squarely faces the wearer, upright. Positive yaw turns
the marker's right edge away from the wearer, positive pitch tips its top edge toward the
wearer, positive roll turns it counter-clockwise as the wearer sees it.

Examples
--------
>>> import numpy as np
>>> R = rotation_from_angles(20.0, -10.0, 5.0)
>>> np.round(angles_from_rotation(R), 6).tolist()
[20.0, -10.0, 5.0]
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: Rotation of the reference pose: marker +x → wearer's right, +y → up (−y of H), +z → toward the eye.
R_FACE = np.diag([1.0, -1.0, -1.0])


def rot_x(degrees: float) -> np.ndarray:
    """Rotation about +x by ``degrees`` (right-handed)."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(degrees: float) -> np.ndarray:
    """Rotation about +y by ``degrees`` (right-handed)."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(degrees: float) -> np.ndarray:
    """Rotation about +z by ``degrees`` (right-handed)."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_from_angles(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """R_HM from yaw, pitch and roll in degrees."""
    return R_FACE @ rot_y(yaw) @ rot_x(pitch) @ rot_z(roll)


def angles_from_rotation(rotation: np.ndarray) -> tuple[float, float, float]:
    """(yaw, pitch, roll) in degrees from R_HM, each wrapped to (−180°, 180°].

    Pitch is in [−90°, 90°]; at exactly ±90° yaw and roll are not separable and roll takes it all.
    """
    # m = R_FACEᵀ · R_HM with R_FACE = diag(1, −1, −1): R's last two rows negated. Plain floats:
    # this runs for every reported marker of every frame.
    (r00, r01, r02), (r10, r11, r12), (_, _, r22) = np.asarray(rotation, dtype=float).tolist()
    m12 = -r12
    pitch = math.degrees(math.asin(min(max(-m12, -1.0), 1.0)))
    if abs(m12) > 1.0 - 1e-12:
        return 0.0, pitch, _wrap_degree(math.degrees(math.atan2(-r01, r00)))
    yaw = math.degrees(math.atan2(r02, -r22))
    roll = math.degrees(math.atan2(-r10, -r11))
    return _wrap_degree(yaw), pitch, _wrap_degree(roll)


def wrap_degrees(angle: float | np.ndarray) -> float | np.ndarray:
    """Wrap angles to (−180°, 180°], the range in which angle errors are compared."""
    if isinstance(angle, float):
        return _wrap_degree(angle)
    wrapped = np.mod(np.asarray(angle, dtype=float) + 180.0, 360.0) - 180.0
    wrapped = np.where(wrapped == -180.0, 180.0, wrapped)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def _wrap_degree(angle: float) -> float:
    """:func:`wrap_degrees` of one float, without numpy (the same floor modulo as ``np.mod``)."""
    wrapped = (float(angle) + 180.0) % 360.0 - 180.0
    return 180.0 if wrapped == -180.0 else wrapped


def rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The angle of the rotation taking ``a`` to ``b`` (two rotation matrices), degrees in [0, 180].

    Examples
    --------
    >>> round(rotation_angle_deg(rot_z(10.0), rot_z(-25.0)), 6)
    35.0
    """
    cos = (np.trace(np.asarray(a, dtype=float).T @ np.asarray(b, dtype=float)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix [v]× of a 3-vector: ``skew(v) @ w == np.cross(v, w)``."""
    x, y, z = np.asarray(v, dtype=float).reshape(3)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def so3_exp(omega: np.ndarray) -> np.ndarray:
    """The rotation exp([ω]×) of a rotation vector ω (radians; Rodrigues' formula).

    Examples
    --------
    >>> bool(np.allclose(so3_exp([0.0, 0.0, np.pi / 2]), rot_z(90.0)))
    True
    """
    return np.array(so3_exp_rows(*np.asarray(omega, dtype=float).reshape(3).tolist()))


def so3_exp_rows(x: float, y: float, z: float) -> list[list[float]]:
    """:func:`so3_exp` of ω = (x, y, z) as three rows of plain floats, the same arithmetic without
    numpy (per-frame bookkeeping on 3×3 matrices, where numpy's per-call overhead dominates)."""
    theta2 = x * x + y * y + z * z
    if theta2 < 1e-16:
        a, b = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    else:
        theta = math.sqrt(theta2)
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta2
    # R = I + a [ω]× + b [ω]×², written out (this runs in every pose step: no small-array overhead)
    return [
        [1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
        [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
        [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)],
    ]


def so3_exp_many(omegas: np.ndarray) -> np.ndarray:
    """:func:`so3_exp` of every rotation vector of ``omegas`` (..., 3) at once: (..., 3, 3), the same
    arithmetic (a frame's few markers stepped together: plain floats beat numpy's per-call cost)."""
    w = np.asarray(omegas, dtype=float)
    return np.array([so3_exp_rows(x, y, z) for x, y, z in w.reshape(-1, 3).tolist()]).reshape(w.shape[:-1] + (3, 3))


def so3_log(rotation: np.ndarray) -> np.ndarray:
    """The rotation vector ω (radians, |ω| ≤ π) with ``so3_exp(ω) == rotation``.

    Examples
    --------
    >>> np.round(so3_log(rot_x(30.0)), 6).tolist()
    [0.523599, 0.0, 0.0]
    """
    return np.array(so3_log_rows(np.asarray(rotation, dtype=float).tolist()))


def so3_log_rows(rows: Sequence[Sequence[float]]) -> tuple[float, float, float]:
    """:func:`so3_log` of a rotation given as three rows of floats, as plain floats (the same
    arithmetic; numpy only near a half-turn)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rows
    cos = min(max((r00 + r11 + r22 - 1.0) / 2.0, -1.0), 1.0)
    theta = math.acos(cos)
    vx, vy, vz = r21 - r12, r02 - r20, r10 - r01
    if theta < 1e-6:
        return 0.5 * vx, 0.5 * vy, 0.5 * vz
    if math.pi - theta > 1e-4:
        scale = theta / (2.0 * math.sin(theta))
        return scale * vx, scale * vy, scale * vz
    # Near π: the axis is the dominant column of (R + I) / 2 = k kᵀ (for θ = π), signed by vee.
    B = 0.5 * (np.array(rows, dtype=float) + np.eye(3))
    k = B[:, int(np.argmax(np.diag(B)))]
    k = k / np.linalg.norm(k)
    if k @ np.array([vx, vy, vz]) < 0:
        k = -k
    x, y, z = (theta * k).tolist()
    return x, y, z


def so3_log_many(rotations: np.ndarray) -> np.ndarray:
    """:func:`so3_log` of every rotation of ``rotations`` (..., 3, 3) at once: (..., 3), the same arithmetic."""
    R = np.asarray(rotations, dtype=float)
    return np.array([so3_log_rows(rows) for rows in R.reshape(-1, 3, 3).tolist()]).reshape(R.shape[:-2] + (3,))


def nearest_rotation(matrix: np.ndarray) -> np.ndarray:
    """The proper rotation nearest a 3×3 matrix in the Frobenius norm (SVD projection onto SO(3)).

    Examples
    --------
    >>> bool(np.allclose(nearest_rotation(2.0 * rot_y(10.0)), rot_y(10.0)))
    True
    """
    U, _, Vt = np.linalg.svd(np.asarray(matrix, dtype=float))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def is_rotation(matrix: np.ndarray, tolerance: float = 1e-6) -> bool:
    """Whether a matrix is a proper 3×3 rotation (orthonormal within ``tolerance``, det +1)."""
    M = np.asarray(matrix, dtype=float)
    return (
        M.shape == (3, 3)
        and bool(np.all(np.isfinite(M)))
        and bool(np.allclose(M @ M.T, np.eye(3), atol=tolerance))
        and np.linalg.det(M) > 0
    )


def rotation_mean(rotations: np.ndarray, weights: np.ndarray | None = None, *, iterations: int = 50) -> np.ndarray:
    """The geodesic (Karcher) mean of rotations on SO(3), not a mean of Euler angles.

    Starts from the chordal mean (the weighted mean matrix projected onto SO(3)) and takes
    Gauss–Newton steps along the mean of the rotations' logarithms about the current estimate
    until the step is below 1e-12 rad (Hartley et al., "Rotation averaging", IJCV 2013).

    Examples
    --------
    >>> R = rotation_mean(np.stack([rot_z(10.0), rot_z(30.0)]))
    >>> round(float(np.degrees(so3_log(R)[2])), 6)
    20.0
    """
    Rs = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
    if len(Rs) == 0:
        raise ValueError("rotation_mean needs at least one rotation")
    w = np.ones(len(Rs)) if weights is None else np.asarray(weights, dtype=float).reshape(len(Rs))
    if np.any(w < 0) or not w.sum() > 0:
        raise ValueError("rotation_mean weights must be non-negative and not all zero")
    w = w / w.sum()
    mean = nearest_rotation(np.einsum("k,kij->ij", w, Rs))
    for _ in range(iterations):
        step = np.einsum("k,ki->i", w, np.stack([so3_log(mean.T @ R) for R in Rs]))
        mean = mean @ so3_exp(step)
        if np.linalg.norm(step) < 1e-12:
            break
    return mean


def rotation_median(rotations: np.ndarray, *, iterations: int = 100) -> np.ndarray:
    """The geodesic L1 median of rotations on SO(3) (Weiszfeld's algorithm, Hartley et al. 2011):
    robust rotation averaging, unmoved by a minority of outliers (a wrong IPPE solution ~40° off).

    Examples
    --------
    >>> Rs = np.stack([rot_z(10.0), rot_z(12.0), rot_z(14.0), rot_x(90.0)])
    >>> round(float(np.degrees(so3_log(rotation_median(Rs))[2])), 2)
    12.0
    """
    Rs = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
    if len(Rs) == 0:
        raise ValueError("rotation_median needs at least one rotation")
    median = rotation_mean(Rs)
    for _ in range(iterations):
        logs = np.stack([so3_log(median.T @ R) for R in Rs])
        norms = np.linalg.norm(logs, axis=1)
        keep = norms > 1e-12
        if not keep.any():
            break
        weights = 1.0 / norms[keep]
        step = (weights[:, None] * logs[keep]).sum(axis=0) / weights.sum()
        median = median @ so3_exp(step)
        if np.linalg.norm(step) < 1e-12:
            break
    return median


def marker_points_in_head(points_mm: np.ndarray, rotation: np.ndarray, translation_m: np.ndarray) -> np.ndarray:
    """Map marker-frame points (mm, shape (n, 2) or (n, 3)) into the head frame (metres).

    ``translation_m`` is the marker centre in H, metres.
    """
    pts = np.asarray(points_mm, dtype=float)
    if pts.shape[-1] == 2:
        pts = np.concatenate([pts, np.zeros(pts.shape[:-1] + (1,))], axis=-1)
    return pts / 1000.0 @ np.asarray(rotation, dtype=float).T + np.asarray(translation_m, dtype=float)


def distance_m(translation_m: np.ndarray) -> float:
    """The reported distance: |marker centre − head origin|, metres."""
    return float(np.linalg.norm(translation_m))


def pose_std(rotation: np.ndarray, position_m: np.ndarray, covariance: np.ndarray) -> dict[str, float]:
    """Standard deviations of yaw, pitch, roll (degrees) and distance (metres) of a pose in H.

    ``covariance`` is the 6×6 covariance of (δω, δp): a rotation vector applied on the left
    (R ← exp([δω]×)·R, radians) and the position (metres). First-order propagation with a
    central-difference Jacobian of :func:`angles_from_rotation` and :func:`distance_m`.
    """
    R = np.asarray(rotation, dtype=float)
    p = np.asarray(position_m, dtype=float)
    h = 1e-6
    J = np.zeros((4, 6))
    for k in range(6):
        step = np.zeros(6)
        step[k] = h
        values = []
        for sign in (1.0, -1.0):
            Rk = so3_exp(sign * step[:3]) @ R
            values.append(np.array([*angles_from_rotation(Rk), distance_m(p + sign * step[3:])]))
        diff = values[0] - values[1]
        diff[:3] = wrap_degrees(diff[:3])
        J[:, k] = diff / (2.0 * h)
    var = np.einsum("ij,jk,ik->i", J, np.asarray(covariance, dtype=float), J)
    sd = np.sqrt(np.clip(var, 0.0, None))
    return {"yaw_deg": float(sd[0]), "pitch_deg": float(sd[1]), "roll_deg": float(sd[2]), "distance_m": float(sd[3])}
