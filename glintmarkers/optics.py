"""Corneal optics: eye, camera and rig models, exact glint projection and back-projection.

The cornea's tear film is a convex mirror. A scene point P reflects off the corneal surface at
the point S where the surface normal bisects the directions to the camera centre O and to P; the
camera images S. This module computes S exactly (a vectorised bisection on the great circle
through O and P for the sphere, refined by Newton steps on the conic when ``asphericity`` is not
zero), projects it with the camera's intrinsics and OpenCV distortion, and inverts the chain
(pixel → reflected world ray). See ``docs/simulator.md`` and the design note ``optics.md``.

Frames (``glintmarkers.frames``): the head frame H has its origin at the corneal-sphere centre
of the tracked eye at the calibration gaze (+z straight ahead, +x wearer's right, +y down);
lengths in H are millimetres here except where a name says ``_m``. The camera frame C follows
OpenCV (+x right, +y down, +z along the optical axis; pixel (0, 0) is the centre of the top-left
pixel).

Eye rotation. A gaze direction g (the visual axis, unit vector in H) rotates the eye from the
calibration gaze +z by the smallest rotation taking +z to g (Listing's law for a primary position
straight ahead). The optical axis (through the corneal apex and the pupil centre) is the visual
axis turned by angle kappa: ``kappa_deg[0]`` toward the wearer's right (+x, temporal for a right
eye), ``kappa_deg[1]`` downward (+y). The eye turns about its rotation centre, which lies
``rotation_centre_depth_mm`` behind the apex on the optical axis, so the corneal centre moves with
gaze (``Rig.cornea_centre_head_mm``) and sits exactly at the head origin for g = +z.

Examples
--------
>>> import numpy as np
>>> rig = Rig.paper_prototype()
>>> proj = rig.project_to_glints(np.array([[0.0, 0.0, 3.0]]))
>>> bool(proj.visible[0])
True
>>> origins, directions = rig.back_project(proj.pixels)
>>> point_mm = np.array([0.0, 0.0, 3000.0])
>>> along = (point_mm - origins[0]) @ directions[0]
>>> bool(np.allclose(origins[0] + along * directions[0], point_mm, atol=1e-6))
True
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np

from glintmarkers.errors import FormatError, GlintError

#: Number of bisection halvings: the bracket (at most π) shrinks below 3e-12 rad, i.e. 2e-14 mm on
#: the cornea, some 1e-11 px.
_BISECTION_STEPS = 40
#: Newton refinements on an aspheric cornea, started from the sphere's exact solution.
_CONIC_NEWTON_STEPS = 8
#: Newton steps from a start near the answer (a back-projected glint): quadratic convergence from
#: ~1e-3 mm (a 0.1 px residual) reaches ~1e-10 mm in two.
_START_NEWTON_STEPS = 2
#: Newton polish of OpenCV's iterative undistortion.
_UNDISTORT_NEWTON_STEPS = 3


# --------------------------------------------------------------------------------------------
# Eye
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EyeModel:
    """Geometry of the tracked eye (millimetres, degrees).

    Parameters
    ----------
    cornea_radius_mm : float
        Apical radius of the anterior corneal surface (7.8 mm; population 7.4–8.2).
    asphericity : float
        Conic constant Q of the anterior cornea (0 = sphere; typical −0.25 ± 0.10).
    rotation_centre_depth_mm : float
        Depth of the eye's rotation centre behind the corneal apex (13.3 mm).
    pupil_depth_mm : float
        Depth of the entrance pupil (the pupil as seen through the cornea) behind the apex (3.0 mm).
    pupil_diameter_mm : float
        Physical pupil diameter (2–8 mm; 3 mm bright light, 5 mm dim).
    pupil_magnification : float
        Magnification of the pupil by the cornea; the entrance pupil diameter is
        ``pupil_diameter_mm * pupil_magnification``.
    iris_radius_mm : float
        Radius of the visible iris (limbus); the corneal cap ends where the corneal surface
        reaches this radius from the optical axis.
    kappa_deg : tuple of float
        Angle kappa (horizontal toward +x, vertical toward +y) from the visual to the optical axis.
    """

    cornea_radius_mm: float = 7.8
    asphericity: float = 0.0
    rotation_centre_depth_mm: float = 13.3
    pupil_depth_mm: float = 3.0
    pupil_diameter_mm: float = 4.0
    pupil_magnification: float = 1.13
    iris_radius_mm: float = 5.9
    kappa_deg: tuple[float, float] = (5.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "kappa_deg", (float(self.kappa_deg[0]), float(self.kappa_deg[1])))
        r = self.cornea_radius_mm
        if not r > 0:
            raise GlintError(f"eye: cornea_radius_mm must be positive, got {r}")
        if not -1.0 < self.asphericity < 1.0:
            raise GlintError(f"eye: asphericity must be in (-1, 1), got {self.asphericity}")
        if not 0 < self.iris_radius_mm < r:
            raise GlintError(f"eye: iris_radius_mm must be in (0, {r}), got {self.iris_radius_mm}")
        if not self.rotation_centre_depth_mm > r:
            raise GlintError("eye: rotation_centre_depth_mm must exceed cornea_radius_mm")
        if not 0 < self.pupil_diameter_mm < 2 * self.iris_radius_mm:
            raise GlintError(f"eye: pupil_diameter_mm must be in (0, iris diameter), got {self.pupil_diameter_mm}")
        if not 0 < self.pupil_depth_mm < r:
            raise GlintError(f"eye: pupil_depth_mm must be in (0, {r}), got {self.pupil_depth_mm}")

    @property
    def entrance_pupil_radius_mm(self) -> float:
        """Radius of the pupil as the camera sees it through the cornea."""
        return 0.5 * self.pupil_diameter_mm * self.pupil_magnification

    @property
    def limbus_depth_mm(self) -> float:
        """Depth behind the apex at which the corneal surface reaches ``iris_radius_mm``."""
        return float(_conic_depth(self.iris_radius_mm**2, self.cornea_radius_mm, self.asphericity))


@dataclass(frozen=True)
class EyePose:
    """The eye turned to one gaze, in the head frame (mm).

    ``cornea_centre_head_mm`` is the centre of curvature of the corneal apex, ``optical_axis_head``
    the outward unit optical axis, ``apex_head_mm`` the corneal apex, ``pupil_centre_head_mm`` the
    entrance-pupil centre and ``rotation`` the eye's rotation from the calibration gaze.
    """

    gaze_dir_head: np.ndarray
    optical_axis_head: np.ndarray
    cornea_centre_head_mm: np.ndarray
    apex_head_mm: np.ndarray
    pupil_centre_head_mm: np.ndarray
    rotation: np.ndarray


# --------------------------------------------------------------------------------------------
# Camera
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Camera:
    """A pinhole camera with OpenCV distortion.

    Parameters
    ----------
    K : tuple of tuple of float
        3×3 intrinsic matrix as OpenCV's ``calibrateCamera`` returns it.
    dist : tuple of float
        OpenCV distortion coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, τx, τy]]]]).
    width, height : int
        Image size in pixels.
    size_known : bool
        False for a calibration file that gives no image size (only ``camera_matrix``): the
        size above is then a guess from the principal point, and the pipeline applies the
        intrinsics to frames of any size as they are instead of scaling them.
    """

    K: tuple[tuple[float, float, float], ...]
    dist: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    width: int = 3840
    height: int = 2160
    size_known: bool = True

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=float)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise GlintError(f"camera: K must be a finite 3×3 matrix with positive focal lengths, got {self.K}")
        dist = tuple(float(d) for d in np.asarray(self.dist, dtype=float).ravel())
        if len(dist) not in (0, 4, 5, 8, 12, 14):
            raise GlintError(f"camera: distortion needs 4, 5, 8, 12 or 14 coefficients, got {len(dist)}")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise GlintError(f"camera: image size must be positive, got {self.width}x{self.height}")
        object.__setattr__(self, "K", tuple(tuple(float(v) for v in row) for row in K))
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @classmethod
    def paper_default(cls, width: int = 3840, height: int = 2160, focal_px: float = 3300.0) -> Camera:
        """The paper prototype's 4K eye camera: f ≈ 3300 px, centred principal point, no distortion."""
        cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
        return cls(K=((focal_px, 0.0, cx), (0.0, focal_px, cy), (0.0, 0.0, 1.0)), width=width, height=height)

    @property
    def matrix(self) -> np.ndarray:
        """K as a float array."""
        return np.array(self.K, dtype=float)

    @property
    def dist_array(self) -> np.ndarray:
        """The distortion coefficients as a float array (five zeros when none were given)."""
        return np.array(self.dist if self.dist else (0.0,) * 5, dtype=float)

    @property
    def has_distortion(self) -> bool:
        return any(d != 0.0 for d in self.dist)

    def scaled(self, width: int, height: int) -> Camera:
        """The same camera at another resolution (intrinsics scaled; distortion unchanged)."""
        sx, sy = width / self.width, height / self.height
        K = self.matrix
        K[0, 0] *= sx
        K[0, 1] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        return Camera(K=tuple(map(tuple, K)), dist=self.dist, width=width, height=height)

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Project camera-frame points (n, 3) to pixels (n, 2), distortion applied."""
        pts = np.asarray(points_cam, dtype=float).reshape(-1, 3)
        if len(pts) == 0:
            return np.zeros((0, 2))
        if not self.has_distortion:
            (fx, skew, cx), (_, fy, cy), _ = self.K
            xy = pts[:, :2] / pts[:, 2:3]
            out = np.empty((len(pts), 2))
            out[:, 0] = fx * xy[:, 0] + skew * xy[:, 1] + cx
            out[:, 1] = fy * xy[:, 1] + cy
            return out
        import cv2

        pixels, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.matrix, self.dist_array)
        return pixels.reshape(-1, 2)

    def undistort_points(self, pixels: np.ndarray) -> np.ndarray:
        """Normalised image coordinates (x/z, y/z) of pixels (n, 2), distortion removed."""
        px = np.asarray(pixels, dtype=float).reshape(-1, 2)
        if len(px) == 0:
            return np.zeros((0, 2))
        if not self.has_distortion:
            (fx, skew, cx), (_, fy, cy), _ = self.K
            out = np.empty((len(px), 2))
            out[:, 1] = (px[:, 1] - cy) / fy
            out[:, 0] = (px[:, 0] - cx - skew * out[:, 1]) / fx
            return out
        K = self.matrix
        import cv2

        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
        xy = cv2.undistortPoints(px.reshape(-1, 1, 2), K, self.dist_array, None, None, None, criteria).reshape(-1, 2)
        # OpenCV's fixed-point iteration stalls near 1e-6 px; Newton steps on the exact forward
        # model (finite-difference Jacobian, vectorised) finish the job.
        h = 1e-7
        for _ in range(_UNDISTORT_NEWTON_STEPS):
            base = self._project_normalised(xy)
            J = np.empty((len(xy), 2, 2))
            for k in range(2):
                step = np.zeros(2)
                step[k] = h
                J[:, :, k] = (self._project_normalised(xy + step) - base) / h
            xy = xy - np.linalg.solve(J, (base - px)[:, :, None])[:, :, 0]
        return xy

    def _project_normalised(self, xy: np.ndarray) -> np.ndarray:
        return self.project(np.column_stack([xy, np.ones(len(xy))]))

    def to_yaml(self, path: str | PathLike[str], *, overwrite: bool = True, extra: dict | None = None) -> Path:
        """Write the calibration as OpenCV FileStorage YAML (``camera_matrix``, ...).

        ``extra`` adds nodes after the camera's (numbers, strings or arrays), e.g. the
        reprojection error of the calibration that produced it.
        """

        def write(fs) -> None:
            self._write_nodes(fs)
            for name, value in (extra or {}).items():
                fs.write(name, np.asarray(value, dtype=float) if isinstance(value, (list, tuple, np.ndarray)) else value)

        return _write_storage(path, write, overwrite=overwrite)

    @classmethod
    def from_yaml(cls, path: str | PathLike[str]) -> Camera:
        """Read an OpenCV FileStorage calibration (YAML or JSON) as ``calibrateCamera`` tools write it."""
        with _open_storage(path) as fs, _storage_errors(path):
            return cls._read_nodes(fs, path)

    def _write_nodes(self, fs) -> None:
        if self.size_known:
            fs.write("image_width", self.width)
            fs.write("image_height", self.height)
        fs.write("camera_matrix", self.matrix)
        fs.write("distortion_coefficients", self.dist_array.reshape(1, -1))

    @classmethod
    def _read_nodes(cls, fs, path) -> Camera:
        K = _read_matrix(fs, "camera_matrix", path)
        dist = _read_matrix(fs, "distortion_coefficients", path, required=False)
        if K.shape != (3, 3):
            raise FormatError(path, "camera_matrix", f"must be 3×3, got shape {K.shape}")
        width = _read_int(fs, "image_width", path, required=False)
        height = _read_int(fs, "image_height", path, required=False)
        size_known = width is not None and height is not None
        if not size_known:  # a bare camera_matrix: guess the size from a centred principal point
            width = width or max(1, round(2 * K[0, 2] + 1))
            height = height or max(1, round(2 * K[1, 2] + 1))
        try:
            return cls(
                K=tuple(map(tuple, K)),
                dist=() if dist is None else tuple(dist.ravel()),
                width=width,
                height=height,
                size_known=size_known,
            )
        except GlintError as error:
            raise FormatError(path, None, str(error)) from None


# --------------------------------------------------------------------------------------------
# Projection result
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GlintProjection:
    """Where scene points appear as glints.

    Attributes
    ----------
    pixels : ndarray (n, 2)
        Glint pixel coordinates (distortion applied). NaN where no reflection point exists.
    visible : ndarray (n,) of bool
        The reflection point lies on the corneal cap (inside the limbus), faces both the camera
        and the scene point, is in front of the camera and projects inside the image.
    reflection_points_head_mm : ndarray (n, 3)
        Reflection points on the cornea in the head frame.
    over_pupil : ndarray (n,) of bool
        The glint is seen over the entrance pupil (dark background), judged by where the camera
        ray through the reflection point meets the entrance-pupil plane.
    """

    pixels: np.ndarray
    visible: np.ndarray
    reflection_points_head_mm: np.ndarray
    over_pupil: np.ndarray


# --------------------------------------------------------------------------------------------
# Rig
# --------------------------------------------------------------------------------------------


def _as_matrix_tuple(m) -> tuple[tuple[float, float, float], ...]:
    return tuple(tuple(float(v) for v in row) for row in np.asarray(m, dtype=float).reshape(3, 3))


def _as_vec_tuple(v) -> tuple[float, float, float]:
    arr = np.asarray(v, dtype=float).reshape(3)
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def look_at_rotation(camera_position: np.ndarray, target: np.ndarray, down_hint=(0.0, 1.0, 0.0)) -> np.ndarray:
    """R_head_from_cam for a camera at ``camera_position`` aimed at ``target`` (head frame).

    The camera's +y is as close as possible to ``down_hint`` (head +y, down), so the eye image is
    upright: the wearer's right appears on the image's left, as in a photo of a face.
    """
    z = np.asarray(target, float) - np.asarray(camera_position, float)
    z /= np.linalg.norm(z)
    x = np.cross(np.asarray(down_hint, float), z)
    if np.linalg.norm(x) < 1e-9:
        raise GlintError("rig: camera aim is parallel to the down hint")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


@dataclass(frozen=True)
class Rig:
    """Eye camera, eye and illuminator on the glasses, all in the head frame (mm).

    Parameters
    ----------
    camera : Camera
    eye : EyeModel
    R_head_from_cam : 3×3
        Columns are the camera axes expressed in the head frame.
    camera_position_head_mm : 3-vector
        The camera's centre of projection in the head frame.
    led_position_head_mm : 3-vector
        The NIR LED that lights the scene (sets the retroreflector's observation angle).
    """

    camera: Camera
    eye: EyeModel
    R_head_from_cam: tuple[tuple[float, float, float], ...]
    camera_position_head_mm: tuple[float, float, float]
    led_position_head_mm: tuple[float, float, float] = (12.0, 18.0, 30.0)

    def __post_init__(self) -> None:
        R = np.asarray(self.R_head_from_cam, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise GlintError("rig: R_head_from_cam must be a proper 3×3 rotation")
        object.__setattr__(self, "R_head_from_cam", _as_matrix_tuple(R))
        object.__setattr__(self, "camera_position_head_mm", _as_vec_tuple(self.camera_position_head_mm))
        object.__setattr__(self, "led_position_head_mm", _as_vec_tuple(self.led_position_head_mm))

    # ---- construction ------------------------------------------------------------------

    @classmethod
    def paper_prototype(
        cls,
        camera: Camera | None = None,
        eye: EyeModel | None = None,
        *,
        distance_from_apex_mm: float = 30.0,
        angle_below_deg: float = 35.0,
        angle_side_deg: float = 0.0,
        led_position_head_mm=(12.0, 18.0, 30.0),
    ) -> Rig:
        """The paper's prototype: camera on the lower rim, ≈ 30 mm from the apex, 35° below the
        visual axis, aimed at the corneal centre; LED on the frame ≈ 2 cm from the eye.

        ``angle_side_deg`` moves the camera toward the wearer's right (+x) around the eye.
        """
        camera = camera or Camera.paper_default()
        eye = eye or EyeModel()
        below, side = math.radians(angle_below_deg), math.radians(angle_side_deg)
        direction = np.array([math.cos(below) * math.sin(side), math.sin(below), math.cos(below) * math.cos(side)])
        apex = np.array([0.0, 0.0, eye.cornea_radius_mm])
        position = apex + distance_from_apex_mm * direction
        R = look_at_rotation(position, np.zeros(3))
        return cls(
            camera=camera,
            eye=eye,
            R_head_from_cam=_as_matrix_tuple(R),
            camera_position_head_mm=_as_vec_tuple(position),
            led_position_head_mm=led_position_head_mm,
        )

    def with_camera(self, camera: Camera) -> Rig:
        return Rig(camera, self.eye, self.R_head_from_cam, self.camera_position_head_mm, self.led_position_head_mm)

    # ---- arrays --------------------------------------------------------------------------

    @property
    def rotation(self) -> np.ndarray:
        """R_head_from_cam as an array."""
        return np.array(self.R_head_from_cam, dtype=float)

    @property
    def camera_position(self) -> np.ndarray:
        return np.array(self.camera_position_head_mm, dtype=float)

    @property
    def led_position(self) -> np.ndarray:
        return np.array(self.led_position_head_mm, dtype=float)

    def head_to_cam(self, points_head_mm: np.ndarray) -> np.ndarray:
        """Head-frame points (mm) in the camera frame (mm)."""
        return (np.asarray(points_head_mm, float) - self.camera_position) @ self.rotation

    def project_head_points(self, points_head_mm: np.ndarray) -> np.ndarray:
        """Pixels of head-frame points (mm) seen directly by the camera (no mirror)."""
        return self.camera.project(self.head_to_cam(points_head_mm))

    # ---- eye -----------------------------------------------------------------------------

    def eye_pose(self, gaze_dir_head=(0.0, 0.0, 1.0)) -> EyePose:
        """The eye turned so its visual axis points along ``gaze_dir_head``."""
        eye = self.eye
        g = _unit(np.asarray(gaze_dir_head, dtype=float).reshape(3))
        rot = _rotation_between(np.array([0.0, 0.0, 1.0]), g)
        o0 = optical_axis_at_calibration(eye)
        o = rot @ o0
        lever = eye.rotation_centre_depth_mm - eye.cornea_radius_mm
        centre = -lever * o0 + lever * o
        apex = centre + eye.cornea_radius_mm * o
        pupil = apex - eye.pupil_depth_mm * o
        return EyePose(g, o, centre, apex, pupil, rot)

    def cornea_centre_head_mm(self, gaze_dir_head=(0.0, 0.0, 1.0)) -> np.ndarray:
        """Corneal-sphere centre (mm, head frame) for the eye turned to ``gaze_dir_head``."""
        return self.eye_pose(gaze_dir_head).cornea_centre_head_mm

    # ---- forward -------------------------------------------------------------------------

    def project_to_glints(self, points_head_m: np.ndarray, gaze_dir_head=(0.0, 0.0, 1.0)) -> GlintProjection:
        """Glint pixels of scene points (head frame, metres) reflected in the cornea.

        Exact: bisection on the great circle of the corneal sphere through the camera centre and
        the point (one sign change, no root picking), Newton-refined on the conic when the eye
        is aspheric. Vectorised over all points.
        """
        pts = np.asarray(points_head_m, dtype=float).reshape(-1, 3) * 1000.0
        pose = self.eye_pose(gaze_dir_head)
        S = reflection_points(self.camera_position, pose, self.eye, pts)
        pixels, visible, over_pupil = self._image_reflection_points(S, pts, pose)
        return GlintProjection(pixels=pixels, visible=visible, reflection_points_head_mm=S, over_pupil=over_pupil)

    def _image_reflection_points(self, S: np.ndarray, pts: np.ndarray, pose: EyePose):
        eye = self.eye
        O = self.camera_position
        normal = surface_normals(S, pose, eye)
        a = _unit_rows(O - S)
        b = _unit_rows(pts - S)
        depth = (pose.apex_head_mm - S) @ pose.optical_axis_head
        cam = self.head_to_cam(S)
        finite = np.all(np.isfinite(S), axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            pixels = np.full((len(S), 2), np.nan)
            if finite.any():
                pixels[finite] = self.camera.project(cam[finite])
            visible = (
                finite
                & (depth <= eye.limbus_depth_mm)
                & (np.einsum("ij,ij->i", a, normal) > 0)
                & (np.einsum("ij,ij->i", b, normal) > 0)
                & (cam[:, 2] > 0)
                & (pixels[:, 0] >= -0.5)
                & (pixels[:, 0] <= self.camera.width - 0.5)
                & (pixels[:, 1] >= -0.5)
                & (pixels[:, 1] <= self.camera.height - 0.5)
            )
            over_pupil = visible & self._behind_is_pupil(S, pose)
        return pixels, visible, over_pupil

    def _behind_is_pupil(self, S: np.ndarray, pose: EyePose) -> np.ndarray:
        """Whether the camera ray through S meets the entrance-pupil plane inside the pupil."""
        O = self.camera_position
        o = pose.optical_axis_head
        d = S - O
        denom = d @ o
        t = ((pose.pupil_centre_head_mm - O) @ o) / denom
        hit = O + t[:, None] * d
        return np.linalg.norm(hit - pose.pupil_centre_head_mm, axis=1) <= self.eye.entrance_pupil_radius_mm

    # ---- backward ------------------------------------------------------------------------

    def back_project(self, pixels: np.ndarray, gaze_dir_head=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
        """Reflected world rays of glint pixels.

        Returns
        -------
        origins_head_mm : ndarray (n, 3)
            The reflection points on the cornea (NaN where the camera ray misses it).
        directions : ndarray (n, 3)
            Unit directions of the reflected rays in the head frame: the scene point that made
            the glint lies on ``origin + λ · direction``, λ > 0.
        """
        v = camera_rays(self.camera, pixels) @ self.rotation.T
        return reflect_camera_rays(self.camera_position, v, self.eye_pose(gaze_dir_head), self.eye)

    # ---- files ---------------------------------------------------------------------------

    def to_yaml(self, path: str | PathLike[str], *, overwrite: bool = True) -> Path:
        """Write the rig as OpenCV FileStorage YAML: the camera's calibration nodes (so OpenCV
        tools read it as a calibration) plus the eye, camera pose and LED position."""

        def write(fs) -> None:
            self.camera._write_nodes(fs)
            fs.write("R_head_from_cam", self.rotation)
            fs.write("camera_position_head_mm", self.camera_position.reshape(3, 1))
            fs.write("led_position_head_mm", self.led_position.reshape(3, 1))
            eye = self.eye
            fs.write("eye_cornea_radius_mm", eye.cornea_radius_mm)
            fs.write("eye_asphericity", eye.asphericity)
            fs.write("eye_rotation_centre_depth_mm", eye.rotation_centre_depth_mm)
            fs.write("eye_pupil_depth_mm", eye.pupil_depth_mm)
            fs.write("eye_pupil_diameter_mm", eye.pupil_diameter_mm)
            fs.write("eye_pupil_magnification", eye.pupil_magnification)
            fs.write("eye_iris_radius_mm", eye.iris_radius_mm)
            fs.write("eye_kappa_deg", np.array(eye.kappa_deg, dtype=float).reshape(2, 1))

        return _write_storage(path, write, overwrite=overwrite)

    @classmethod
    def from_yaml(cls, path: str | PathLike[str]) -> Rig:
        """Read a rig file. A plain camera calibration (no rig nodes) gets the paper prototype's
        placement and the default eye."""
        with _open_storage(path) as fs, _storage_errors(path):
            camera = Camera._read_nodes(fs, path)
            if fs.getNode("R_head_from_cam").empty():
                return cls.paper_prototype(camera=camera)
            R = _read_matrix(fs, "R_head_from_cam", path)
            position = _read_matrix(fs, "camera_position_head_mm", path).ravel()
            led = _read_matrix(fs, "led_position_head_mm", path).ravel()
            defaults = EyeModel()
            values = {}
            for name in (
                "cornea_radius_mm",
                "asphericity",
                "rotation_centre_depth_mm",
                "pupil_depth_mm",
                "pupil_diameter_mm",
                "pupil_magnification",
                "iris_radius_mm",
            ):
                node = fs.getNode(f"eye_{name}")
                values[name] = getattr(defaults, name) if node.empty() else float(node.real())
            kappa = _read_matrix(fs, "eye_kappa_deg", path, required=False)
            values["kappa_deg"] = defaults.kappa_deg if kappa is None else tuple(kappa.ravel()[:2])
        for what, arr, shape in (
            ("R_head_from_cam", R, (3, 3)),
            ("camera_position_head_mm", position, (3,)),
            ("led_position_head_mm", led, (3,)),
        ):
            if arr.shape != shape:
                raise FormatError(path, what, f"must have shape {shape}, got {arr.shape}")
        try:
            return cls(
                camera=camera,
                eye=EyeModel(**values),
                R_head_from_cam=_as_matrix_tuple(R),
                camera_position_head_mm=position,
                led_position_head_mm=led,
            )
        except GlintError as error:
            raise FormatError(path, None, str(error)) from None


# --------------------------------------------------------------------------------------------
# Geometry kernels (vectorised)
# --------------------------------------------------------------------------------------------


def optical_axis_at_calibration(eye: EyeModel) -> np.ndarray:
    """The optical axis in the head frame when the visual axis points along +z."""
    kh, kv = np.radians(eye.kappa_deg)
    v = np.array([math.tan(kh), math.tan(kv), 1.0])
    return v / np.linalg.norm(v)


def reflection_points(
    O: np.ndarray, pose: EyePose, eye: EyeModel, P: np.ndarray, start: np.ndarray | None = None, steps: int | None = None
) -> np.ndarray:
    """Exact mirror reflection points on the anterior cornea (sphere or conic) for a camera at O
    and scene points P (n, 3), in whatever frame ``pose``, O and P share (mm).

    Without ``start``: bisection on the sphere's great circle (:func:`reflection_points_sphere`),
    then Newton steps on the conic when the eye is aspheric. With ``start`` (points on the cornea
    near the answer, e.g. the back-projections of observed glints): Newton steps from there,
    which is what a pose solver scoring hypotheses near the data needs (a few steps instead of
    forty halvings); the result is the same reflection point to ~1e-10 mm (``steps``, default 2:
    one step from within 0.01 mm already lands within ~1e-6 mm, 1e-4 px).
    """
    P = np.asarray(P, dtype=float).reshape(-1, 3)
    if start is None:
        S = reflection_points_sphere(O, pose.cornea_centre_head_mm, eye.cornea_radius_mm, P)
        return S if eye.asphericity == 0.0 else _refine_on_conic(O, P, pose, eye, S)
    start = np.asarray(start, dtype=float).reshape(-1, 3)
    return _refine_on_conic(O, P, pose, eye, start, steps=_START_NEWTON_STEPS if steps is None else steps)


def camera_rays(camera: Camera, pixels: np.ndarray) -> np.ndarray:
    """Unit rays (n, 3) in the camera frame through pixels (n, 2), distortion removed."""
    norm = camera.undistort_points(pixels)
    rays = np.ones((len(norm), 3))
    rays[:, :2] = norm
    return _unit_rows(rays)


def reflect_camera_rays(O: np.ndarray, v: np.ndarray, pose: EyePose, eye: EyeModel) -> tuple[np.ndarray, np.ndarray]:
    """Camera rays from O along unit directions v (n, 3) reflected by the anterior cornea.

    Returns the reflection points S (n, 3; NaN where a ray misses the cornea) and the unit
    reflected directions w: the scene point that made the glint lies on ``S + λ·w``, λ > 0. Any
    frame works as long as O, v and ``pose`` share it (the rig uses the head frame, the
    model-based pose the camera frame with O = 0).
    """
    S = intersect_cornea(np.asarray(O, dtype=float), v, pose, eye)
    n = surface_normals(S, pose, eye)
    w = v - 2.0 * np.einsum("ij,ij->i", v, n)[:, None] * n
    return S, _unit_rows(w)


def virtual_camera(directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A virtual pinhole camera looking along the mean of a bundle of rays, and their bearings in it.

    ``directions`` are unit ray directions, (n, 3) for one bundle or (m, n, 3) for m bundles.
    Returns R (3×3 or (m, 3, 3)) whose columns are the virtual camera's axes in the rays' frame
    (+z along the mean ray, +x perpendicular to it and to the frame's +y), and the rays'
    normalised image coordinates (x/z, y/z) in that camera, (n, 2) or (m, n, 2). At 2–4 m the
    reflected rays of one marker leave the cornea within 0.5 mm of each other, so a central
    camera at their mean origin is exact to far below the glint noise (``optics.md``); IPPE on
    these bearings then sees the marker unmirrored and at its true scale.
    """
    d = np.asarray(directions, dtype=float)
    if d.ndim == 2:  # one bundle: the same steps on plain floats (this runs per marker per frame)
        zx, zy, zz = d.sum(axis=0).tolist()
        norm = math.sqrt(zx * zx + zy * zy + zz * zz)
        zx, zy, zz = zx / norm, zy / norm, zz / norm
        norm = math.sqrt(zz * zz + zx * zx)
        xx, xz = zz / norm, -zx / norm  # x = (0, 1, 0) × z, normalised (its y is 0)
        R = np.array([[xx, zy * xz, zx], [0.0, zz * xx - zx * xz, zy], [xz, -zy * xx, zz]])  # columns x, z × x, z
        local = d @ R
        return R, np.ascontiguousarray(local[:, :2] / local[:, 2:3])
    z = d.mean(axis=1)
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(np.array([0.0, 1.0, 0.0]), z)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=2)
    local = np.einsum("mni,mij->mnj", d, R)
    return R, np.ascontiguousarray(local[:, :, :2] / local[:, :, 2:3])


def circle_image(centre, normal, radius: float) -> tuple[float, float, float, float]:
    """The image ellipse of a 3-D circle seen by a pinhole at the origin, in normalised coordinates:
    (centre x, centre y, semi-major, semi-minor).

    Exact, from the circle's dual conic ``C* = ρ²(I − n nᵀ) − c cᵀ`` (the image of the dual of the
    circle's plane conic through H = [ρ·e1, ρ·e2, c]): normalised by −C*₃₃ it is
    ``[[S − m mᵀ, −m], [−mᵀ, −1]]`` for the ellipse of centre m and shape S. The centre is where an
    ellipse fitted to the imaged circle lies, not the image of the circle's centre (under
    perspective they differ). Plain floats: this runs for every frame's pupil.
    """
    cx, cy, cz = (float(v) for v in centre)
    nx, ny, nz = (float(v) for v in normal)
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx / norm, ny / norm, nz / norm
    r2 = radius * radius
    k = cz * cz - r2 * (1.0 - nz * nz)
    mx, my = (r2 * nx * nz + cx * cz) / k, (r2 * ny * nz + cy * cz) / k
    s00 = (r2 * (1.0 - nx * nx) - cx * cx) / k + mx * mx
    s01 = (-r2 * nx * ny - cx * cy) / k + mx * my
    s11 = (r2 * (1.0 - ny * ny) - cy * cy) / k + my * my
    half, det = 0.5 * (s00 + s11), s00 * s11 - s01 * s01
    spread = math.sqrt(max(half * half - det, 0.0))
    return mx, my, math.sqrt(half + spread), math.sqrt(max(half - spread, 0.0))


def reflection_points_sphere(O: np.ndarray, C: np.ndarray, r: float, P: np.ndarray) -> np.ndarray:
    """Exact mirror reflection points on a sphere (centre C, radius r) for camera O and points P (n, 3).

    The point lies on the great circle in the plane (O, C, P) at polar angle φ from C→O with
    tangential residual f(φ) = (a + b)·t(φ) positive at φ = 0 and negative at the angle of P;
    bisection finds the single sign change.
    """
    O = np.asarray(O, float)
    C = np.asarray(C, float)
    P = np.asarray(P, float).reshape(-1, 3)
    e1 = _unit(O - C)
    dp = P - C
    along = dp @ e1
    perp = dp - along[:, None] * e1
    perp_len = np.linalg.norm(perp, axis=1)
    fallback = _any_perpendicular(e1)
    e2 = np.where(
        perp_len[:, None] > 1e-12 * np.maximum(1.0, np.linalg.norm(dp, axis=1))[:, None],
        perp / np.maximum(perp_len, 1e-300)[:, None],
        fallback,
    )
    # 2-D coordinates in the plane, with C at the origin.
    o2 = np.array([np.linalg.norm(O - C), 0.0])
    px, py = along, np.einsum("ij,ij->i", dp, e2)
    hi = np.arctan2(py, px)
    lo = np.zeros_like(hi)
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        positive = _tangential_residual(mid, o2, px, py, r) > 0
        lo = np.where(positive, mid, lo)
        hi = np.where(positive, hi, mid)
    phi = 0.5 * (lo + hi)
    return C + r * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)


def _tangential_residual(phi, o2, px, py, r):
    c, s = np.cos(phi), np.sin(phi)
    sx, sy = r * c, r * s
    ax, ay = o2[0] - sx, o2[1] - sy
    bx, by = px - sx, py - sy
    na = np.hypot(ax, ay)
    nb = np.hypot(bx, by)
    return (-s) * (ax / na + bx / nb) + c * (ay / na + by / nb)


def surface_normals(S: np.ndarray, pose: EyePose, eye: EyeModel) -> np.ndarray:
    """Outward unit normals of the (conic) anterior cornea at surface points S (n, 3)."""
    o = pose.optical_axis_head
    A = pose.apex_head_mm
    z = (A - S) @ o
    grad = (S - A) - (eye.asphericity * z)[:, None] * o + eye.cornea_radius_mm * o
    return _unit_rows(grad)


def intersect_cornea(O: np.ndarray, v: np.ndarray, pose: EyePose, eye: EyeModel) -> np.ndarray:
    """First intersection of rays O + t·v (v unit, (n, 3)) with the anterior cornea; NaN on a miss."""
    o = pose.optical_axis_head
    A = pose.apex_head_mm
    Q, R = eye.asphericity, eye.cornea_radius_mm
    w0 = np.asarray(O, float) - A
    z0 = -(w0 @ o)
    vz = -(v @ o)
    qa = 1.0 + Q * vz**2
    qb = 2.0 * (v @ w0) + 2.0 * Q * z0 * vz - 2.0 * R * vz
    qc = w0 @ w0 + Q * z0**2 - 2.0 * R * z0
    disc = qb**2 - 4.0 * qa * qc
    with np.errstate(invalid="ignore"):
        t = (-qb - np.sqrt(disc)) / (2.0 * qa)
    t = np.where(disc >= 0, t, np.nan)
    return np.asarray(O, float) + t[:, None] * v


def _conic_depth(r2, R, Q):
    """Depth behind the apex of the conic x² + y² + (1+Q) z² − 2Rz = 0 at squared radius r2."""
    return r2 / (R + np.sqrt(np.maximum(R * R - (1.0 + Q) * r2, 0.0)))


def _refine_on_conic(O, P, pose: EyePose, eye: EyeModel, S0: np.ndarray, steps: int = _CONIC_NEWTON_STEPS) -> np.ndarray:
    """Newton iterations on the (conic) surface's lateral coordinates from points S0 near the answer.

    Works in the eye's lateral frame (ea, eb, optical axis o; origin at the apex), where the
    surface point at lateral (x, y) is (x, y, −z(x² + y²)) and its outward normal (x, y, R − (1+Q)z).
    The law of reflection says the bisector c of the unit directions to the camera and to the
    scene point is parallel to the normal: c × n = 0, two independent components. The Jacobian is
    by forward differences, evaluated in one vectorised pass with the residual.
    """
    o = pose.optical_axis_head
    A = pose.apex_head_mm
    ea = _any_perpendicular(o)
    basis = np.array([ea, _cross3(o, ea), o])  # rows: the lateral frame's axes
    O_local = basis @ (np.asarray(O, float) - A)
    bx0, by0, bz0 = ((np.asarray(P, float).reshape(-1, 3) - A) @ basis.T).T
    R, Q = eye.cornea_radius_mm, eye.asphericity
    q = (S0 - A) @ basis[:2].T
    h = 1e-7
    # Rows: the point itself, moved by h along the first and along the second lateral axis.
    dx, dy = np.array([[0.0], [h], [0.0]]), np.array([[0.0], [0.0], [h]])
    for _ in range(steps):
        x, y = q[:, 0] + dx, q[:, 1] + dy  # (3, n)
        z = _conic_depth(x * x + y * y, R, Q)
        ax, ay, az = O_local[0] - x, O_local[1] - y, O_local[2] + z
        bx, by, bz = bx0 - x, by0 - y, bz0 + z
        na, nb = np.sqrt(ax * ax + ay * ay + az * az), np.sqrt(bx * bx + by * by + bz * bz)
        cx, cy, cz = ax / na + bx / nb, ay / na + by / nb, az / na + bz / nb
        w = R - (1.0 + Q) * z
        f1, f2 = cx * w - cz * x, cy * w - cz * y
        j11, j21 = (f1[1] - f1[0]) / h, (f2[1] - f2[0]) / h
        j12, j22 = (f1[2] - f1[0]) / h, (f2[2] - f2[0]) / h
        det = j11 * j22 - j12 * j21
        q = q - np.stack([(j22 * f1[0] - j12 * f2[0]) / det, (j11 * f2[0] - j21 * f1[0]) / det], axis=1)
    z = _conic_depth(q[:, 0] ** 2 + q[:, 1] ** 2, R, Q)
    return A + q @ basis[:2] - z[:, None] * o


def _rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit vector u to unit vector v."""
    axis = np.cross(u, v)
    s = np.linalg.norm(axis)
    c = float(np.clip(u @ v, -1.0, 1.0))
    if s < 1e-15:
        if c > 0:
            return np.eye(3)
        raise GlintError("gaze direction points backwards (−z); the eye cannot turn there")
    k = axis / s
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * Kx + (1 - c) * (Kx @ Kx)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _unit_rows(v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.sqrt((v * v).sum(axis=-1, keepdims=True))  # np.linalg.norm's sum, without its overhead


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (``np.cross`` costs ~50× more on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _any_perpendicular(v: np.ndarray) -> np.ndarray:
    helper = np.array([1.0, 0.0, 0.0]) if abs(v[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p = _cross3(v, helper)
    return p / np.linalg.norm(p)


# --------------------------------------------------------------------------------------------
# OpenCV FileStorage
# --------------------------------------------------------------------------------------------


class _open_storage:
    """Context manager around ``cv2.FileStorage`` for reading, with one-line errors."""

    def __init__(self, path):
        self.path = path

    def __enter__(self):
        import cv2

        if not Path(self.path).is_file():
            raise FormatError(self.path, None, "no such file")
        if Path(self.path).stat().st_size > _MAX_STORAGE_BYTES:
            raise FormatError(self.path, None, f"is larger than {_MAX_STORAGE_BYTES // 1024**2} MB; a calibration is a few kB")
        with _storage_errors(self.path):
            self.fs = cv2.FileStorage(str(self.path), cv2.FILE_STORAGE_READ)
        if not self.fs.isOpened():
            raise FormatError(self.path, None, "not an OpenCV FileStorage YAML/JSON file")
        return self.fs

    def __exit__(self, *exc):
        self.fs.release()
        return False


#: The largest calibration file read (they are a few kilobytes).
_MAX_STORAGE_BYTES = 1024**2


class _storage_errors:
    """Turn OpenCV's parse errors (``cv2.error``, which its Python binding may wrap in a
    ``SystemError``) into one line naming the file, the line and OpenCV's reason."""

    def __init__(self, path):
        self.path = path

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, error, traceback) -> bool:
        import cv2

        if error is None or not isinstance(error, (cv2.error, SystemError)):
            return False
        cause = error.__cause__ if isinstance(error, SystemError) and error.__cause__ is not None else error
        text = str(cause)
        parse = re.search(r"in function '[^']*?\((\d+)\): (.*?)'?\s*$", text, re.S)
        refusal = re.search(r"error: \(-?\d+:[^)]*\) (.*?) in function", text, re.S)
        if parse:
            detail = f"line {parse[1]}: {parse[2].strip()}"
        elif refusal:
            detail = f"OpenCV refused a node: {refusal[1].strip()[:120]}"
        else:
            detail = text.strip().splitlines()[-1][:120] if text.strip() else "OpenCV could not read it"
        raise FormatError(self.path, None, f"not a valid OpenCV FileStorage YAML/JSON file ({detail})") from None


def _write_storage(path, write, *, overwrite: bool) -> Path:
    import os
    import tempfile

    import cv2

    from glintmarkers.fileio import atomic_write_text

    target = Path(path)
    suffix = target.suffix if target.suffix in (".yaml", ".yml", ".json", ".xml") else ".yaml"
    fd, temp = tempfile.mkstemp(suffix=suffix)
    os.close(fd)
    try:
        fs = cv2.FileStorage(temp, cv2.FILE_STORAGE_WRITE)
        write(fs)
        fs.release()
        text = Path(temp).read_text()
    finally:
        os.unlink(temp)
    return atomic_write_text(target, text, overwrite=overwrite)


def _read_matrix(fs, name: str, path, *, required: bool = True):
    node = fs.getNode(name)
    if node.empty():
        if required:
            raise FormatError(path, name, "missing")
        return None
    mat = node.mat()
    if mat is None:
        if node.isSeq():
            return np.array([node.at(i).real() for i in range(node.size())], dtype=float)
        raise FormatError(path, name, "not a matrix")
    return np.asarray(mat, dtype=float)


def _read_int(fs, name: str, path, *, required: bool = True) -> int | None:
    node = fs.getNode(name)
    if node.empty():
        if not required:
            return None
        raise FormatError(path, name, "missing")
    value = node.real()
    if value != int(value) or value <= 0:
        raise FormatError(path, name, f"must be a positive integer, got {value}")
    return int(value)
