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
    m = R_FACE.T @ np.asarray(rotation, dtype=float)
    pitch = np.degrees(np.arcsin(np.clip(-m[1, 2], -1.0, 1.0)))
    if abs(m[1, 2]) > 1.0 - 1e-12:
        return 0.0, float(pitch), float(wrap_degrees(np.degrees(np.arctan2(-m[0, 1], m[0, 0]))))
    yaw = np.degrees(np.arctan2(m[0, 2], m[2, 2]))
    roll = np.degrees(np.arctan2(m[1, 0], m[1, 1]))
    return float(wrap_degrees(yaw)), float(pitch), float(wrap_degrees(roll))


def wrap_degrees(angle: float | np.ndarray) -> float | np.ndarray:
    """Wrap angles to (−180°, 180°], the range in which angle errors are compared."""
    wrapped = np.mod(np.asarray(angle, dtype=float) + 180.0, 360.0) - 180.0
    wrapped = np.where(wrapped == -180.0, 180.0, wrapped)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The angle of the rotation taking ``a`` to ``b`` (two rotation matrices), degrees in [0, 180].

    Examples
    --------
    >>> round(rotation_angle_deg(rot_z(10.0), rot_z(-25.0)), 6)
    35.0
    """
    cos = (np.trace(np.asarray(a, dtype=float).T @ np.asarray(b, dtype=float)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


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
