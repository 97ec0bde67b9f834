"""The frozen records that flow between the pipeline's stages, and the per-frame result.

Each stage is a function of the previous stage's record(s): ``pupil`` → :class:`Pupil`,
``glints`` → tuple of :class:`Glint`, ``clusters`` → tuple of :class:`Cluster`, ``identify`` →
:class:`Identification`, ``pose`` → :class:`RawPose`. The detector assembles them into one
:class:`FrameResult` per frame, whose :meth:`FrameResult.to_dict` is plain JSON (lists, floats,
ints, strings, ``None``) so a sink can write it as it is.

Conventions: pixel coordinates follow the eye camera (``docs/frames.md``): (0, 0) is the centre
of the top-left pixel, +x right, +y down. Ellipses are :class:`glintmarkers.ellipse.Ellipse`
(full axes in pixels, OpenCV's angle in degrees), the renderer's and the truth's convention too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from glintmarkers.ellipse import Ellipse


def _round(value: float | None, digits: int = 3) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return round(float(value), digits)


def _point(point: tuple[float, float] | None, digits: int = 3) -> list[float] | None:
    return None if point is None else [_round(point[0], digits), _round(point[1], digits)]


@dataclass(frozen=True)
class Pupil:
    """The pupil stage's output for one frame.

    ``ellipse`` is ``None`` when nothing pupil-like was found. ``blink`` is true when the
    confidence is below the detector's threshold (closed or half-closed eye, or a miss);
    ``roi`` is the full-resolution region ``(x0, y0, x1, y1)`` that was searched (a diagnostic:
    the next frame's search is seeded from the ellipse and grey levels, not from ``roi``).
    """

    ellipse: Ellipse | None
    confidence: float
    blink: bool
    roi: tuple[int, int, int, int] | None = None
    pupil_level: float | None = None
    iris_level: float | None = None

    @property
    def centre(self) -> tuple[float, float] | None:
        return None if self.ellipse is None else self.ellipse.centre

    @property
    def dark_below(self) -> float:
        """The level midway between pupil and iris: below it a pixel is pupil background (``inf`` when unknown)."""
        if self.pupil_level is None or self.iris_level is None:
            return math.inf
        return 0.5 * (self.pupil_level + self.iris_level)

    def to_dict(self) -> dict[str, Any]:
        return {
            "ellipse": None if self.ellipse is None else self.ellipse.to_dict(),
            "confidence": _round(self.confidence),
            "blink": self.blink,
        }


@dataclass(frozen=True)
class Glint:
    """One glint: sub-pixel centre, background-subtracted brightness and area, peak level.

    ``brightness`` is the summed background-subtracted intensity (DN·px) inside the glint's
    Voronoi-clipped window (for a clipped spot the fitted Gaussian's volume, if larger);
    ``area`` counts its pixels above half the peak; ``scale`` is the DoG σ it responds to most;
    ``saturated`` says whether the centre came from the Gaussian fit with clipped pixels masked;
    ``elongation`` is √(λ_max/λ_min) of its second moments (≈ 1 for one round glint; two
    unresolved glints, such as a stray spot on a corner, give more).
    """

    x: float
    y: float
    brightness: float
    area: float
    peak: float
    scale: float
    saturated: bool = False
    elongation: float = 1.0

    @property
    def xy(self) -> tuple[float, float]:
        return (self.x, self.y)

    def to_dict(self) -> dict[str, Any]:
        return {
            "xy": _point(self.xy),
            "brightness": _round(self.brightness, 1),
            "area": _round(self.area, 1),
            "saturated": self.saturated,
        }


@dataclass(frozen=True)
class Cluster:
    """A group of glints that may hold markers; ``indices`` point into the frame's glint tuple."""

    indices: tuple[int, ...]
    centroid: tuple[float, float]

    def __len__(self) -> int:
        return len(self.indices)


@dataclass(frozen=True)
class Identification:
    """A marker read in a cluster.

    ``glint_indices[i]`` is the frame glint matched to ``layout.patches()[patch_indices[i]]``;
    ``outliers`` lists the frame glints inside the marker's grid that are not its patches
    (spurious spots, or a glint on an empty cell that the code's distance absorbed:
    ``bit_errors`` counts those and missed bits); ``erasures`` the ID bits whose cells fell
    outside the readable region; ``homography`` (3×3) maps marker-frame millimetres
    ``(x, y, 1)`` (``docs/frames.md``: +x right, +y up, seen from the front) to pixels;
    ``error_px`` is the RMS distance between the matched glints and the cells it predicts;
    ``spacing_px`` the mean image distance of adjacent cells.
    """

    layout_id: int
    layout_name: str
    glint_indices: tuple[int, ...]
    patch_indices: tuple[int, ...]
    outliers: tuple[int, ...]
    erasures: tuple[int, ...]
    homography: tuple[tuple[float, ...], ...]
    error_px: float
    spacing_px: float
    bit_errors: int = 0


@dataclass(frozen=True)
class Rejection:
    """A group of glints that could have been a marker and is not reported, with the reason.

    ``stage`` is the stage that gave up (``glints``: the camera cannot resolve the library's
    glints, the frame is not read; ``clusters``, ``identify`` or ``pose``); ``reason`` a
    short code (``too-few-glints``, ``unresolvable``, ``motion-blur``, ``budget``, ``no-corners``,
    ``undecodable``, ``residual``, ``ambiguous``, ``pose-error``, ``duplicate-id``; see
    ``docs/pipeline.md``) and ``detail`` a sentence; ``glint_indices`` point into the frame's
    glint tuple and ``glints`` are their positions.
    """

    stage: str
    reason: str
    detail: str
    glint_indices: tuple[int, ...]
    glints: tuple[tuple[float, float], ...]
    centroid: tuple[float, float]

    @classmethod
    def of(cls, stage: str, reason: str, detail: str, indices, positions) -> Rejection:
        """The rejection of the frame glints ``indices`` lying at ``positions`` (``(n, 2)`` pixels)."""
        glints = tuple((float(x), float(y)) for x, y in positions)
        n = max(len(glints), 1)
        centroid = (sum(x for x, _ in glints) / n, sum(y for _, y in glints) / n)
        return cls(stage, reason, detail, tuple(int(i) for i in indices), glints, centroid)

    def to_dict(self) -> dict[str, Any]:
        return {
            "stage": self.stage,
            "reason": self.reason,
            "detail": self.detail,
            "centroid": _point(self.centroid),
            "glints": [_point(g) for g in self.glints],
        }


@dataclass(frozen=True)
class RawPose:
    """A marker's pose as the pose stage measured it, both of IPPE's solutions kept.

    ``method`` says what the numbers are:

    - ``"planar"`` (the paper's): IPPE on the glint pixels as if the cornea were a pinhole view.
      ``rotation`` is the chosen R (camera ← marker) of a *turned-over* marker some 8× farther
      than the real one; ``translation_m`` its t. Both are raw measurements a per-user
      calibration maps to orientation and distance.
    - ``"cornea"`` (model-based): the glints back-projected through the cornea and the marker
      posed in the head frame H at true scale: ``rotation`` is R_HM and ``translation_m`` the
      marker centre in H (metres), so ``norm_t`` is the distance; ``covariance`` is the 6×6
      covariance of (rotation vector [rad], position [m]) in H from JᵀJ.

    ``error_px`` is the chosen solution's RMS reprojection error (for ``cornea`` through the
    exact forward model), ``alternative_*`` the other solution's (``None``, ``None`` and infinity
    when there was only one). ``solution`` is IPPE's index of the chosen one. ``confidence`` is
    the probability, from the sequential test over time, that the chosen solution is the right
    one (0.5: undecided; the other is kept until the evidence decides).
    """

    rotation: tuple[tuple[float, float, float], ...]
    translation_m: tuple[float, float, float]
    error_px: float
    alternative_error_px: float
    solution: int
    alternative_rotation: tuple[tuple[float, float, float], ...] | None = None
    alternative_translation_m: tuple[float, float, float] | None = None
    method: str = "planar"
    confidence: float = 1.0
    covariance: tuple[tuple[float, ...], ...] | None = None

    @property
    def norm_t(self) -> float:
        return math.sqrt(sum(c * c for c in self.translation_m))

    def std(self) -> dict[str, float] | None:
        """Standard deviations of yaw, pitch, roll (degrees) and distance (metres) from ``covariance``
        (``None`` without one), by first-order propagation through ``glintmarkers.frames``."""
        if self.covariance is None:
            return None
        from glintmarkers.frames import pose_std

        return pose_std(self.rotation, self.translation_m, self.covariance)

    def to_dict(self) -> dict[str, Any]:
        std = self.std()
        return {
            "method": self.method,
            "rotation": [[_round(v, 6) for v in row] for row in self.rotation],
            "translation_m": [_round(v, 6) for v in self.translation_m],
            "norm_t_m": _round(self.norm_t, 6),
            "error_px": _round(self.error_px, 4),
            "alternative_error_px": _round(self.alternative_error_px, 4),
            "confidence": _round(self.confidence, 4),
            "alternative": None
            if self.alternative_rotation is None
            else {
                "rotation": [[_round(v, 6) for v in row] for row in self.alternative_rotation],
                "translation_m": [_round(v, 6) for v in self.alternative_translation_m],
            },
            "covariance": None if self.covariance is None else [[float(f"{v:.4g}") for v in row] for row in self.covariance],
            "std": None if std is None else {k: _round(v, 5) for k, v in std.items()},
        }


@dataclass(frozen=True)
class MarkerResult:
    """Everything reported for one identified marker in one frame.

    ``patch_indices[i]`` is the layout patch (``layout.patches()`` order) whose glint is
    ``glints[i]``: the correspondences the pose used, kept so a calibration can re-solve it.
    ``yaw_pitch_roll_deg`` and ``distance_m`` are ``None`` unless something measured them: a
    ``cornea`` pose, or a ``planar`` pose with the calibration part that maps it.
    """

    id: int
    name: str
    glints: tuple[tuple[float, float], ...]
    centroid: tuple[float, float]
    pose: RawPose | None
    error_px: float
    gazed: bool
    yaw_pitch_roll_deg: tuple[float, float, float] | None = None
    distance_m: float | None = None
    erasures: tuple[int, ...] = ()
    outliers: tuple[tuple[float, float], ...] = ()
    patch_indices: tuple[int, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "name": self.name,
            "gazed": self.gazed,
            "centroid": _point(self.centroid),
            "glints": [_point(g) for g in self.glints],
            "patches": list(self.patch_indices),
            "error_px": _round(self.error_px, 4),
            "pose": None if self.pose is None else self.pose.to_dict(),
            "yaw_pitch_roll_deg": None if self.yaw_pitch_roll_deg is None else [_round(a, 3) for a in self.yaw_pitch_roll_deg],
            "distance_m": _round(self.distance_m, 4),
            "erasures": list(self.erasures),
            "outlier_count": len(self.outliers),
            "outliers": [_point(g) for g in self.outliers],
        }


@dataclass(frozen=True)
class FrameResult:
    """The detector's answer for one frame (see :meth:`to_dict` for the JSON shape).

    ``gazed_id`` is the ID of this frame's gazed cluster, the candidate cluster nearest the gaze
    point; ``gazed_reason`` says why it is ``None``: ``"blink"`` (no gaze point),
    ``"no-candidate"`` (no cluster within the gaze tolerance) or ``"unidentified"`` (the nearest
    cluster has no ID: unknown, never another marker). ``gazed_id_voted`` is the majority over
    the last ``vote`` frames, in which an unknown answer counts as a vote for no ID
    (``glintmarkers.pipeline.gaze``). ``rejected`` holds one :class:`Rejection` per group of
    glints that could have been a marker and is not among ``markers`` (unidentified candidates
    for the gaze rule, and why each was not read).
    """

    t: float
    index: int
    pupil: Pupil
    gaze_point: tuple[float, float] | None
    markers: tuple[MarkerResult, ...]
    gazed_id: int | None
    gazed_id_voted: int | None
    glint_count: int = 0
    timings_ms: dict[str, float] = field(default_factory=dict, compare=False)
    gazed_reason: str | None = None
    rejected: tuple[Rejection, ...] = ()

    @property
    def blink(self) -> bool:
        return self.pupil.blink

    def to_dict(self) -> dict[str, Any]:
        return {
            "t": _round(self.t, 6),
            "frame": self.index,
            "blink": self.blink,
            "pupil": self.pupil.to_dict(),
            "gaze_point": _point(self.gaze_point),
            "glint_count": self.glint_count,
            "gazed_id": self.gazed_id,
            "gazed_id_voted": self.gazed_id_voted,
            "gazed_reason": self.gazed_reason,
            "markers": [m.to_dict() for m in self.markers],
            "rejected": [r.to_dict() for r in self.rejected],
        }
