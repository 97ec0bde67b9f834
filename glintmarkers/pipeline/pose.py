"""Raw marker pose, the paper's method: IPPE on the glint pixels, both solutions kept
(the chosen one as R, t; the other as the alternative).

``cv2.solvePnPGeneric(..., SOLVEPNP_IPPE)`` returns the two poses of a planar target and their
reprojection errors. Seen in the cornea the pattern is mirrored, so IPPE returns a turned-over
pose with tiny residuals (``optics.md``): the rotation R and ‖t‖ are *raw* measurements that a
per-user calibration maps to orientation and distance. The two solutions often have nearly equal
errors; a single frame cannot tell them apart, so the one nearer (in rotation) to the previous
frame's choice wins, as long as its error is within ``switch_ratio`` of the better one.

Examples
--------
>>> import numpy as np
>>> from glintmarkers.optics import Camera
>>> camera = Camera.paper_default()
>>> obj = np.array([[-0.1, 0.1, 0], [0.1, 0.1, 0], [0.1, -0.1, 0], [-0.1, -0.1, 0], [0.0, 0.1, 0]])
>>> pixels = camera.project(obj + [0.05, -0.02, 2.0])
>>> pose = solve_raw_pose(obj, pixels, camera)
>>> [round(v, 3) for v in pose.translation_m], pose.error_px < 1e-6
([0.05, -0.02, 2.0], True)
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from glintmarkers.frames import rotation_angle_deg
from glintmarkers.optics import Camera
from glintmarkers.pipeline.results import RawPose


def solve_raw_pose(
    object_points_m: np.ndarray,
    pixels: np.ndarray,
    camera: Camera,
    previous: RawPose | None = None,
    switch_ratio: float = 2.0,
) -> RawPose | None:
    """Both IPPE solutions for coplanar ``object_points_m`` (z = 0, metres) seen at ``pixels``:
    the chosen one (see the module docstring) and the alternative, in one :class:`RawPose`.

    The glints are undistorted as points (``Camera.undistort_points``) and solved in normalised
    coordinates; errors are reported in pixels (× the mean focal length). Returns ``None`` with
    fewer than four points or when IPPE fails.
    """
    obj = np.asarray(object_points_m, dtype=np.float64).reshape(-1, 3)
    if len(obj) < 4:
        return None
    normalised = camera.undistort_points(pixels).reshape(-1, 1, 2).astype(np.float64)
    try:
        count, rvecs, tvecs, errors = cv2.solvePnPGeneric(
            obj.reshape(-1, 1, 3), normalised, np.eye(3), None, flags=cv2.SOLVEPNP_IPPE
        )
    except cv2.error:
        return None
    if count == 0:
        return None
    focal = 0.5 * (camera.K[0][0] + camera.K[1][1])
    errs = [float(e) * focal for e in np.asarray(errors).ravel()[:count]]
    rotations = [cv2.Rodrigues(r)[0] for r in rvecs[:count]]
    choice = _choose(rotations, errs, previous, switch_ratio)
    other = 1 - choice if count > 1 else None
    return RawPose(
        rotation=_matrix(rotations[choice]),
        translation_m=_vector(tvecs[choice]),
        error_px=errs[choice],
        alternative_error_px=math.inf if other is None else errs[other],
        solution=choice,
        alternative_rotation=None if other is None else _matrix(rotations[other]),
        alternative_translation_m=None if other is None else _vector(tvecs[other]),
    )


def _matrix(R: np.ndarray) -> tuple[tuple[float, float, float], ...]:
    return tuple(tuple(float(v) for v in row) for row in R)


def _vector(t: np.ndarray) -> tuple[float, float, float]:
    return tuple(float(v) for v in np.asarray(t).ravel())


def _choose(rotations: list[np.ndarray], errors: list[float], previous: RawPose | None, switch_ratio: float) -> int:
    """Index of the chosen solution: the lower error, or the one consistent with ``previous``."""
    best = int(np.argmin(errors))
    if previous is None or len(rotations) < 2:
        return best
    prev = np.asarray(previous.rotation)
    nearest = int(np.argmin([rotation_angle_deg(prev, r) for r in rotations]))
    if errors[nearest] <= switch_ratio * errors[best] + 1e-3:
        return nearest
    return best
