"""Per-user calibration at run time: what a fitted calibration changes, and its files.

The paper's calibration ("User Calibration", equations 1–2) maps the ``planar`` pose's raw
measurements to what is reported:

- gaze: ``pupil centre + gaze_offset_px``;
- orientation: ``R_HM = rotation_correction · R · T``, read as yaw/pitch/roll with
  :func:`glintmarkers.frames.angles_from_rotation`, then pitch ← ``α·pitch + b_u``
  (``pitch_scale`` α shared across users, ``pitch_offset_deg`` b_u the user's). ``T`` is the
  half-turn about the marker's normal that a mirrored pattern's planar pose carries
  (``glintmarkers.pipeline.pose.MIRROR_TURN``; identity for patterns read as printed), fixed for
  everyone, so the user's correction is a plain rotation on the left;
- distance: ``d = f(‖t‖ / s_u) + b_u`` with ``f`` the shared :class:`DistanceCurve` (an isotonic
  regression blended with a weighted linear term), ``s_u`` = ``distance_scale`` and ``b_u`` =
  ``distance_offset_m``.

The ``cornea`` pose needs no such map; its calibration is the wearer's eye model
(:class:`EyeFit`: corneal radius and asphericity, the eye's rotation centre relative to the
camera, the head axes, kappa, and a residual rotation only where it helped).

**Honest output**: a part that was not fitted is ``None``, and what it would produce is not
reported (``null`` in JSON), never an identity map: a calibration holding only a gaze offset
gives no orientation and no distance for ``planar`` poses.

Files (versioned JSON, written atomically, read with one-line errors naming the field):
``shared-model.json`` (format ``glintmarkers.shared-model``, :class:`SharedModel`: the parts
fitted across users) and ``user.json`` (format ``glintmarkers.calibration``, version 2,
:class:`UserCalibration`: one user's parts, with a copy of the shared parts they were fitted
with so the file works alone). Version-1 calibration files (before the fitting tools) load with
their fields' old meaning; see ``docs/calibration.md``.

Examples
--------
>>> curve = DistanceCurve((1.0, 3.0), (1.2, 2.8), slope=0.8, intercept=0.4, weight=0.25)
>>> round(curve(2.0), 6)
2.0
>>> UserCalibration(gaze_offset_px=(3.0, -1.0)).has_orientation
False
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from glintmarkers.errors import FormatError
from glintmarkers.frames import angles_from_rotation, is_rotation
from glintmarkers.optics import Camera, EyeModel
from glintmarkers.pipeline.cornea import EyeRig
from glintmarkers.pipeline.pose import MIRROR_TURN
from glintmarkers.pipeline.results import RawPose

CALIBRATION_FORMAT = "glintmarkers.calibration"
CALIBRATION_VERSION = 2
SHARED_FORMAT = "glintmarkers.shared-model"
SHARED_VERSION = 1

Matrix = tuple[tuple[float, float, float], ...]


# --------------------------------------------------------------------------------------------
# Records
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DistanceCurve:
    """The shared distance correction f of equation 2: ``(1 − w)·iso(x) + w·(slope·x + intercept)``.

    ``iso`` is an isotonic (non-decreasing) regression given by its knots ``x``, ``y``:
    linear between knots and constant beyond the ends (scikit-learn's ``out_of_bounds="clip"``);
    the linear term, weighted by ``weight``, keeps f increasing and lets it extrapolate.
    """

    x: tuple[float, ...]
    y: tuple[float, ...]
    slope: float
    intercept: float
    weight: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", tuple(float(v) for v in self.x))
        object.__setattr__(self, "y", tuple(float(v) for v in self.y))

    def __call__(self, x: float | np.ndarray) -> float | np.ndarray:
        xs = np.asarray(x, dtype=float)
        iso = np.interp(xs, self.x, self.y) if self.x else np.zeros_like(xs)
        out = (1.0 - self.weight) * iso + self.weight * (self.slope * xs + self.intercept)
        return float(out) if out.ndim == 0 else out

    def to_dict(self) -> dict[str, Any]:
        return {
            "isotonic": {"x": [_r(v) for v in self.x], "y": [_r(v) for v in self.y]},
            "linear": {"slope": _r(self.slope), "intercept": _r(self.intercept)},
            "linear_weight": _r(self.weight),
        }

    @classmethod
    def from_dict(cls, doc: Any, path: Any, where: str) -> DistanceCurve:
        reader = _Reader(doc, path, where)
        iso = _Reader(reader.need("isotonic", dict), path, f"{where}.isotonic")
        xs = iso.numbers("x", None)
        ys = iso.numbers("y", None)
        if len(xs) != len(ys) or not xs:
            raise FormatError(path, f"{where}.isotonic", "needs equally many x and y knots, at least one")
        if np.any(np.diff(xs) < 0) or np.any(np.diff(ys) < 0):
            raise FormatError(path, f"{where}.isotonic", "knots must be non-decreasing in x and y")
        linear = _Reader(reader.need("linear", dict), path, f"{where}.linear")
        weight = reader.number("linear_weight")
        if not 0.0 <= weight <= 1.0:
            raise FormatError(path, f"{where}.linear_weight", f"must be between 0 and 1, got {weight}")
        return cls(tuple(xs), tuple(ys), linear.number("slope"), linear.number("intercept"), weight)


@dataclass(frozen=True)
class SharedModel:
    """The calibration parts fitted across users (paper): α of equation 1 and f of equation 2.

    ``fit`` records how it was fitted (users, frames, residuals); ``name`` identifies it in the
    user files fitted with it.
    """

    pitch_scale: float
    distance_curve: DistanceCurve
    name: str = "shared"
    fit: dict[str, Any] = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": SHARED_FORMAT,
            "version": SHARED_VERSION,
            "name": self.name,
            "pose": "planar",
            "pitch_scale": _r(self.pitch_scale),
            "distance_curve": self.distance_curve.to_dict(),
            "fit": self.fit,
        }

    @property
    def digest(self) -> str:
        """A short content hash of the fitted numbers (names the model a user file was fitted with)."""
        body = json.dumps({"pitch_scale": _r(self.pitch_scale), "curve": self.distance_curve.to_dict()}, sort_keys=True)
        return hashlib.sha256(body.encode()).hexdigest()[:12]


@dataclass(frozen=True)
class EyeFit:
    """One wearer's eye and glasses fitted for the ``cornea`` pose (model-based calibration).

    ``eye`` carries the fitted corneal radius, asphericity and kappa (the depths keep the
    population values the fit assumed); the rotation centre and the head axes are in the eye
    camera's frame (mm); ``residual_rotation`` is kept only when it lowered the orientation
    error on held-out calibration frames; ``rotation_centre_sd_mm`` is the fit's uncertainty.
    """

    eye: EyeModel
    rotation_centre_cam_mm: tuple[float, float, float]
    R_head_from_cam: Matrix
    residual_rotation: Matrix | None = None
    rotation_centre_sd_mm: float | None = None

    def rig(self, camera: Camera) -> EyeRig:
        """The :class:`~glintmarkers.pipeline.cornea.EyeRig` of this fit for ``camera``."""
        return EyeRig(
            camera,
            self.eye,
            self.rotation_centre_cam_mm,
            self.R_head_from_cam,
            self.residual_rotation,
            self.rotation_centre_sd_mm,
        )

    @classmethod
    def of(cls, model: EyeRig) -> EyeFit:
        return cls(
            model.eye, model.rotation_centre_cam_mm, model.R_head_from_cam, model.residual_rotation, model.rotation_centre_sd_mm
        )

    def to_dict(self) -> dict[str, Any]:
        e = self.eye
        return {
            "cornea_radius_mm": _r(e.cornea_radius_mm),
            "asphericity": _r(e.asphericity),
            "kappa_deg": [_r(v) for v in e.kappa_deg],
            "rotation_centre_depth_mm": _r(e.rotation_centre_depth_mm),
            "pupil_depth_mm": _r(e.pupil_depth_mm),
            "rotation_centre_cam_mm": [_r(v) for v in self.rotation_centre_cam_mm],
            "R_head_from_cam": _matrix_out(self.R_head_from_cam),
            "residual_rotation": None if self.residual_rotation is None else _matrix_out(self.residual_rotation),
            "rotation_centre_sd_mm": None if self.rotation_centre_sd_mm is None else _r(self.rotation_centre_sd_mm),
        }

    @classmethod
    def from_dict(cls, doc: Any, path: Any, where: str) -> EyeFit:
        r = _Reader(doc, path, where)
        defaults = EyeModel()
        try:
            eye = EyeModel(
                cornea_radius_mm=r.number("cornea_radius_mm", positive=True),
                asphericity=r.number("asphericity", default=defaults.asphericity),
                kappa_deg=tuple(r.numbers("kappa_deg", 2, default=defaults.kappa_deg)),
                rotation_centre_depth_mm=r.number("rotation_centre_depth_mm", default=defaults.rotation_centre_depth_mm),
                pupil_depth_mm=r.number("pupil_depth_mm", default=defaults.pupil_depth_mm),
            )
        except FormatError:
            raise
        except Exception as error:  # EyeModel's own validation (GlintError)
            raise FormatError(path, where, str(error)) from None
        sd = doc.get("rotation_centre_sd_mm")
        return cls(
            eye=eye,
            rotation_centre_cam_mm=tuple(r.numbers("rotation_centre_cam_mm", 3)),
            R_head_from_cam=r.rotation("R_head_from_cam"),
            residual_rotation=None if doc.get("residual_rotation") is None else r.rotation("residual_rotation"),
            rotation_centre_sd_mm=None if sd is None else r.number("rotation_centre_sd_mm", positive=True),
        )


@dataclass(frozen=True)
class UserCalibration:
    """One user's calibration; every part is optional and ``None`` means "not fitted".

    Parameters
    ----------
    gaze_offset_px : (dx, dy) or None
        Added to the pupil centre to give the gaze point (``None``: no offset).
    rotation_correction : 3×3 or None
        The user's rotation correction of ``planar`` poses (a proper rotation).
    pitch_scale, pitch_offset_deg : float or None
        α (shared) and b_u of equation 1; orientation needs both and the rotation correction.
    distance_curve : DistanceCurve or None
        The shared f of equation 2.
    distance_scale, distance_offset_m : float or None
        s_u and b_u of equation 2; distance needs both and the curve.
    mirrored : bool
        Whether the patterns were read mirrored (through a cornea) when the correction was fitted.
    eye : EyeFit or None
        The model-based calibration of the ``cornea`` pose.
    user : str or None
    shared_model : dict or None
        Name and digest of the shared model the user parts were fitted with.
    fit : dict
        The fit's residuals and the frames it used (reporting only).
    legacy : bool
        A version-1 file: its orientation is ``rotation_correction · R`` (no half-turn).
    """

    gaze_offset_px: tuple[float, float] | None = None
    rotation_correction: Matrix | None = None
    pitch_scale: float | None = None
    pitch_offset_deg: float | None = None
    distance_curve: DistanceCurve | None = None
    distance_scale: float | None = None
    distance_offset_m: float | None = None
    mirrored: bool = True
    eye: EyeFit | None = None
    user: str | None = None
    shared_model: dict[str, Any] | None = None
    fit: dict[str, Any] = field(default_factory=dict, compare=False)
    legacy: bool = False

    def __post_init__(self) -> None:
        if self.rotation_correction is not None and not is_rotation(self.rotation_correction, 1e-6):
            raise ValueError("rotation_correction must be a proper rotation (orthonormal, det +1)")

    @property
    def has_orientation(self) -> bool:
        """Whether ``planar`` poses get an orientation (rotation correction, α and b_u all fitted)."""
        return self.rotation_correction is not None and self.pitch_scale is not None and self.pitch_offset_deg is not None

    @property
    def has_distance(self) -> bool:
        """Whether ``planar`` poses get a distance (f, s_u and b_u all fitted)."""
        return self.distance_curve is not None and self.distance_scale is not None and self.distance_offset_m is not None

    def gaze_offset(self) -> tuple[float, float]:
        return (0.0, 0.0) if self.gaze_offset_px is None else self.gaze_offset_px

    def orientation(self, pose: RawPose) -> tuple[float, float, float] | None:
        """Yaw, pitch and roll (degrees, ``docs/frames.md``) of a ``planar`` pose; ``None`` if not calibrated."""
        if not self.has_orientation or pose.method != "planar":
            return None
        R = np.asarray(self.rotation_correction) @ np.asarray(pose.rotation)
        if self.mirrored and not self.legacy:
            R = R @ MIRROR_TURN
        yaw, pitch, roll = angles_from_rotation(R)
        return yaw, self.pitch_scale * pitch + self.pitch_offset_deg, roll

    def distance(self, pose: RawPose) -> float | None:
        """Marker-to-user distance (metres) of a ``planar`` pose from ‖t‖; ``None`` if not calibrated."""
        if not self.has_distance or pose.method != "planar":
            return None
        return float(self.distance_curve(pose.norm_t / self.distance_scale)) + self.distance_offset_m

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": CALIBRATION_FORMAT,
            "version": CALIBRATION_VERSION,
            "user": self.user,
            "gaze_offset_px": None if self.gaze_offset_px is None else [_r(v) for v in self.gaze_offset_px],
            "planar": {
                "mirrored": self.mirrored,
                "rotation_correction": None if self.rotation_correction is None else _matrix_out(self.rotation_correction),
                "pitch_scale": _r(self.pitch_scale),
                "pitch_offset_deg": _r(self.pitch_offset_deg),
                "distance_curve": None if self.distance_curve is None else self.distance_curve.to_dict(),
                "distance_scale": _r(self.distance_scale),
                "distance_offset_m": _r(self.distance_offset_m),
            },
            "cornea": None if self.eye is None else self.eye.to_dict(),
            "shared_model": self.shared_model,
            "fit": self.fit,
        }


def reported(pose: RawPose, calibration: UserCalibration | None) -> tuple[tuple[float, float, float] | None, float | None]:
    """What a marker's pose reports: yaw/pitch/roll (degrees) and distance (metres), each ``None``
    when nothing measured it. A ``cornea`` pose is in the head frame at true scale already; a
    ``planar`` pose needs the calibration's orientation and distance parts."""
    if pose.method == "cornea":
        return angles_from_rotation(pose.rotation), pose.norm_t
    if calibration is None:
        return None, None
    return calibration.orientation(pose), calibration.distance(pose)


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------


def save_calibration(calibration: UserCalibration, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Write ``user.json`` atomically."""
    from glintmarkers.fileio import atomic_write_text

    return atomic_write_text(path, json.dumps(calibration.to_dict(), indent=2) + "\n", overwrite=overwrite)


def save_shared_model(model: SharedModel, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Write ``shared-model.json`` atomically."""
    from glintmarkers.fileio import atomic_write_text

    return atomic_write_text(path, json.dumps(model.to_dict(), indent=2) + "\n", overwrite=overwrite)


def load_calibration(path: str | os.PathLike[str]) -> UserCalibration:
    """Read a user calibration (version 2, or a version-1 file); bad files raise a one-line
    :class:`~glintmarkers.errors.FormatError` naming the field."""
    doc = _read_json(path)
    if not isinstance(doc, dict) or doc.get("format") != CALIBRATION_FORMAT:
        raise FormatError(path, "format", f"must be {CALIBRATION_FORMAT!r}")
    version = doc.get("version")
    if version == 1:
        return _load_v1(doc, path)
    if version != CALIBRATION_VERSION:
        raise FormatError(path, "version", f"must be 1 or {CALIBRATION_VERSION}, got {version!r}")
    r = _Reader(doc, path, "")
    r.only({"format", "version", "user", "gaze_offset_px", "planar", "cornea", "shared_model", "fit"})
    planar = doc.get("planar") or {}
    p = _Reader(planar, path, "planar")
    p.only(
        {
            "mirrored",
            "rotation_correction",
            "pitch_scale",
            "pitch_offset_deg",
            "distance_curve",
            "distance_scale",
            "distance_offset_m",
        }
    )
    curve = planar.get("distance_curve")
    user = doc.get("user")
    if user is not None and not isinstance(user, str):
        raise FormatError(path, "user", f"must be a name or null, got {user!r}")
    mirrored = planar.get("mirrored", True)
    if not isinstance(mirrored, bool):
        raise FormatError(path, "planar.mirrored", f"must be true or false, got {mirrored!r}")
    return UserCalibration(
        gaze_offset_px=None if doc.get("gaze_offset_px") is None else tuple(r.numbers("gaze_offset_px", 2)),
        rotation_correction=None if planar.get("rotation_correction") is None else p.rotation("rotation_correction"),
        pitch_scale=p.optional_number("pitch_scale"),
        pitch_offset_deg=p.optional_number("pitch_offset_deg"),
        distance_curve=None if curve is None else DistanceCurve.from_dict(curve, path, "planar.distance_curve"),
        distance_scale=p.optional_number("distance_scale", positive=True),
        distance_offset_m=p.optional_number("distance_offset_m"),
        mirrored=mirrored,
        eye=None if doc.get("cornea") is None else EyeFit.from_dict(doc["cornea"], path, "cornea"),
        user=user,
        shared_model=doc.get("shared_model") if isinstance(doc.get("shared_model"), dict) else None,
        fit=doc.get("fit") if isinstance(doc.get("fit"), dict) else {},
    )


def _load_v1(doc: dict[str, Any], path: Any) -> UserCalibration:
    """A version-1 file: flat fields, each part present only if its fields are.

    Version 1 applied ``rotation_correction · R`` with no half-turn and defaulted every missing
    field to an identity; here a missing field means a missing part (``null`` output).
    """
    r = _Reader(doc, path, "")
    r.only({
        "format", "version", "gaze_offset_px", "rotation_correction", "pitch_scale", "pitch_offset_deg",
        "distance_scale", "distance_offset_m", "distance_curve",
    })  # fmt: skip
    rotation = None if "rotation_correction" not in doc else r.rotation("rotation_correction")
    knots = None
    if "distance_curve" in doc:
        try:
            array = np.array(doc["distance_curve"], dtype=float).reshape(-1, 2)
        except (TypeError, ValueError):
            raise FormatError(path, "distance_curve", "must be a list of [raw, metres] pairs") from None
        if np.any(np.diff(array[:, 0]) <= 0) or not np.all(np.isfinite(array)):
            raise FormatError(path, "distance_curve", "raw values must increase")
        knots = None if len(array) == 0 else _v1_curve(array)
    # Every field present is checked, even one whose part is incomplete (and so unused).
    pitch_scale, pitch_offset = r.number("pitch_scale", default=1.0), r.number("pitch_offset_deg", default=0.0)
    scale, offset = r.number("distance_scale", default=1.0, positive=True), r.number("distance_offset_m", default=0.0)
    return UserCalibration(
        gaze_offset_px=None if "gaze_offset_px" not in doc else tuple(r.numbers("gaze_offset_px", 2)),
        rotation_correction=rotation,
        pitch_scale=None if rotation is None else pitch_scale,
        pitch_offset_deg=None if rotation is None else pitch_offset,
        distance_curve=knots,
        distance_scale=None if knots is None else scale,
        distance_offset_m=None if knots is None else offset,
        legacy=True,
    )


def _v1_curve(knots: np.ndarray) -> DistanceCurve:
    """Version 1's curve as a :class:`DistanceCurve`: one knot shifts (x − x₀ + y₀); more are linear
    between the knots and extended by the end segments' slopes, which extra knots far out reproduce."""
    xs, ys = knots[:, 0], knots[:, 1]
    if len(xs) == 1:
        return DistanceCurve((), (), 1.0, float(ys[0] - xs[0]), 1.0)
    lo = (ys[1] - ys[0]) / (xs[1] - xs[0])
    hi = (ys[-1] - ys[-2]) / (xs[-1] - xs[-2])
    span = 1e6 * max(1.0, float(xs[-1] - xs[0]))
    x = np.concatenate([[xs[0] - span], xs, [xs[-1] + span]])
    y = np.concatenate([[ys[0] - lo * span], ys, [ys[-1] + hi * span]])
    return DistanceCurve(tuple(x), tuple(y), 0.0, 0.0, 0.0)


def load_shared_model(path: str | os.PathLike[str]) -> SharedModel:
    """Read ``shared-model.json``; bad files raise a one-line :class:`~glintmarkers.errors.FormatError`."""
    doc = _read_json(path)
    if not isinstance(doc, dict) or doc.get("format") != SHARED_FORMAT:
        raise FormatError(path, "format", f"must be {SHARED_FORMAT!r}")
    if doc.get("version") != SHARED_VERSION:
        raise FormatError(path, "version", f"must be {SHARED_VERSION}, got {doc.get('version')!r}")
    r = _Reader(doc, path, "")
    r.only({"format", "version", "name", "pose", "pitch_scale", "distance_curve", "fit"})
    if doc.get("pose", "planar") != "planar":
        raise FormatError(path, "pose", f"must be 'planar' (the paper's method), got {doc.get('pose')!r}")
    name = doc.get("name", "shared")
    if not isinstance(name, str):
        raise FormatError(path, "name", f"must be a string, got {name!r}")
    return SharedModel(
        pitch_scale=r.number("pitch_scale"),
        distance_curve=DistanceCurve.from_dict(r.need("distance_curve", dict), path, "distance_curve"),
        name=name,
        fit=doc.get("fit") if isinstance(doc.get("fit"), dict) else {},
    )


def default_shared_model() -> SharedModel:
    """The bundled shared model (``templates/calibration/shared-model.json``), fitted on simulated
    participants (see ``docs/calibration.md`` for how it was made)."""
    from importlib.resources import as_file, files

    with as_file(files("glintmarkers.templates").joinpath("calibration", "shared-model.json")) as path:
        return load_shared_model(path)


def _read_json(path: str | os.PathLike[str]) -> Any:
    from glintmarkers.formats import read_json_file

    return read_json_file(path)


class _Reader:
    """Typed access to one JSON object's fields with one-line errors naming the dotted field."""

    def __init__(self, doc: Any, path: Any, where: str):
        if not isinstance(doc, dict):
            raise FormatError(path, where or None, "must be an object")
        self.doc, self.path, self.where = doc, path, where

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def only(self, allowed: set[str]) -> None:
        unknown = sorted(set(self.doc) - allowed)
        if unknown:
            raise FormatError(self.path, self._name(unknown[0]), "unknown field")

    def need(self, key: str, kind: type) -> Any:
        if key not in self.doc:
            raise FormatError(self.path, self._name(key), "missing")
        if not isinstance(self.doc[key], kind):
            raise FormatError(self.path, self._name(key), f"must be {'an object' if kind is dict else kind.__name__}")
        return self.doc[key]

    def number(self, key: str, *, default: float | None = None, positive: bool = False) -> float:
        if key not in self.doc and default is not None:
            return float(default)
        value = self.doc.get(key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or (positive and value <= 0):
            raise FormatError(self.path, self._name(key), f"must be a {'positive ' if positive else ''}number, got {value!r}")
        return float(value)

    def optional_number(self, key: str, *, positive: bool = False) -> float | None:
        return None if self.doc.get(key) is None else self.number(key, positive=positive)

    def numbers(self, key: str, count: int | None, *, default: Any = None) -> list[float]:
        if key not in self.doc and default is not None:
            return [float(v) for v in default]
        value = self.doc.get(key)
        ok = isinstance(value, list) and (count is None or len(value) == count)
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)
        if not ok:
            raise FormatError(self.path, self._name(key), f"must be a list of {count or 'some'} numbers")
        return [float(v) for v in value]

    def rotation(self, key: str) -> Matrix:
        value = self.doc.get(key)
        try:
            array = np.array(value, dtype=float)
        except (TypeError, ValueError):
            array = None
        if array is None or array.shape != (3, 3) or not np.all(np.isfinite(array)):
            raise FormatError(self.path, self._name(key), "must be 3×3 numbers")
        if not is_rotation(array, 1e-4):
            raise FormatError(self.path, self._name(key), "must be a rotation (orthonormal with determinant +1)")
        return tuple(tuple(float(v) for v in row) for row in array)


def _r(value: float | None, digits: int = 9) -> float | None:
    return None if value is None else round(float(value), digits)


def _matrix_out(m: Matrix) -> list[list[float]]:
    return [[round(float(v), 12) for v in row] for row in m]
