"""The pose stage: both IPPE solutions of every marker, and the choice between them over time.

Two methods measure a marker's pose (``PoseParams.method``):

- ``planar``, the paper's: IPPE on the glint pixels (:func:`solve_raw_pose`). Seen in the cornea
  the pattern is mirrored, so IPPE returns a turned-over pose with tiny residuals (``optics.md``):
  R and ‖t‖ are raw measurements a per-user calibration maps to orientation and distance.
- ``cornea``, model-based (:mod:`glintmarkers.pipeline.cornea`): the glints back-projected
  through the cornea of the wearer's eye model, the marker posed in the head frame at true scale.

Either way IPPE gives two poses of a planar target whose errors are often nearly equal (ratio
< 4 in ≈ 99 % of frames at 2–4 m), and on the first frames of a session the lower-error one is
often the wrong one: one frame cannot decide. :class:`SolutionTracker` keeps both hypotheses
and runs a sequential test over time, a two-state forward filter (which tracked hypothesis is
the true pose) whose evidence per frame is

- the data: ½ (χ²_other − χ²_this) / σ², χ² the sum of squared glint residuals and σ² the better
  solution's residual variance (floored at the glint noise), so a systematic model error does
  not pass for certainty; capped at ``max_frame_evidence`` so no single frame commits;
- the motion: each hypothesis is predicted with its own angular velocity, the new solutions are
  associated with the predictions (both pairings weighed by their likelihood under a Gaussian
  motion error), so the true track, which moves smoothly, collects the evidence of continuity;
- a small switching probability per frame, so the filter can always change its mind.

The chosen solution is the more probable one; ``RawPose.confidence`` is that probability. For
``planar`` with an eye/rig model known, the data evidence comes from the model instead of the
pinhole fit: each planar solution is mapped through the mirror (a half-turn about the corneal
normal) onto the nearer model-based solution, whose exact reprojection error scores it (capped
at ``max_model_evidence``), when that pairing is ``association_margin_deg`` clearer than the
other. On the 24 cm subset of the Study 1 replica (``benchmarks/bench_pose.py study1``) two
thirds of the remaining misses come where the marker faces the line of sight within 10°: there
the planar view's false tilt moves both planar solutions off the truth and blurs the pairing.

Examples
--------
>>> import numpy as np
>>> from glintmarkers.optics import Camera, camera_rays, reflect_camera_rays
>>> camera = Camera.paper_default()
>>> obj = np.array([[-0.1, 0.1, 0], [0.1, 0.1, 0], [0.1, -0.1, 0], [-0.1, -0.1, 0], [0.0, 0.1, 0]])
>>> pixels = camera.project(obj + [0.05, -0.02, 2.0])
>>> pose = solve_raw_pose(obj, pixels, camera)
>>> [round(v, 3) for v in pose.translation_m], pose.error_px < 1e-6
([0.05, -0.02, 2.0], True)
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import ClassVar

import cv2
import numpy as np

from glintmarkers.ellipse import Ellipse
from glintmarkers.errors import GlintError
from glintmarkers.frames import rot_z, so3_exp_rows, so3_log_rows
from glintmarkers.optics import Camera, camera_rays, reflect_camera_rays
from glintmarkers.params import Params, setting
from glintmarkers.pipeline.cornea import (
    Cornea,
    CorneaParams,
    CorneaSolution,
    EyeRig,
    estimate_cornea,
    follow_cornea_pose,
    follow_cornea_poses,
    solve_cornea_pose,
    solve_cornea_poses,
)
from glintmarkers.pipeline.results import RawPose

#: No warm start was stepped beforehand for this marker (``PoseStage._measure``).
_UNSET = object()
#: The pose methods.
METHODS = ("planar", "cornea")
#: The half-turn about the marker normal that a mirrored planar pose carries (``calibration``).
MIRROR_TURN = rot_z(180.0)


@dataclass(frozen=True)
class PoseParams(Params):
    """Settings of the pose stage."""

    title: ClassVar[str] = (
        "The pose stage: IPPE's two solutions and the sequential test between them (`glintmarkers.pipeline.pose`)."
    )

    method: str = setting(
        "cornea",
        "",
        "'cornea': model-based pose through the cornea, in the head frame at true scale; "
        "'planar': the paper's IPPE on the glint pixels (raw R and ‖t‖ for a per-user calibration).",
    )
    glint_noise_px: float = setting(
        0.02,
        "px",
        "Glint localisation noise: the floor of the residual variance in the sequential test and the pose covariance "
        "(the renderer's glints are found to ≈ 0.02 px; real images 0.05–0.1).",
    )
    max_frame_evidence: float = setting(
        3.0,
        "nats",
        "Largest log-likelihood ratio one frame's residuals may add: no single frame commits to a solution (e^3 ≈ 20 : 1).",
    )
    motion_sd_deg: float = setting(
        3.0,
        "degrees per frame",
        "Rotation change beyond a constant-velocity prediction expected per 1/15 s (a robot arm turning at 20°/s, a head at rest); scales with the time step.",
    )
    switch_probability: float = setting(
        0.02,
        "per frame",
        "Prior probability that the tracked hypotheses exchange between frames, so the test can always change its mind "
        "(bounds the log-odds at ±3.9: two frames of strong contrary evidence turn it).",
    )
    through_cornea: bool = setting(
        True,
        "",
        "For 'planar': when an eye/rig model is known, score the two planar solutions by the model-based pose's "
        "exact reprojection errors (the pinhole fit's residuals carry a systematic bias).",
    )
    association_margin_deg: float = setting(
        5.0,
        "degrees",
        "Through the cornea, a planar solution takes the model's residuals only when pairing it with a model-based "
        "solution is this much clearer than the other pairing (the planar view's false tilt blurs the pairing; "
        "a pairing only 5–20° clear is still better evidence than the planar residuals: bench_pose.py study1).",
    )
    max_model_evidence: float = setting(
        3.5,
        "nats",
        "Through the cornea, the largest log-likelihood ratio one frame's model-based residuals may add to the "
        "planar test (exact where the pinhole fit's are biased, so they may weigh a little more than "
        "max_frame_evidence; at 4 nats a wrong pairing near face-on flips turned-start sessions).",
    )
    cornea: CorneaParams = setting(CorneaParams(), "", "The model-based pose.")

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise GlintError(f"pose: method must be one of {', '.join(METHODS)}, got {self.method!r}")


@dataclass(frozen=True)
class Solution:
    """One candidate pose of one frame.

    ``rotation`` and ``translation_m`` are the method's (``RawPose``); ``cost`` the sum of squared
    glint residuals (px²) and ``dof`` its degrees of freedom, the sequential test's data;
    ``track_rotation`` the rotation the test follows over time; ``model_scored`` whether ``cost``
    is a model-based solution's, taken through the cornea by a planar one (its evidence is capped
    at ``max_model_evidence`` instead of ``max_frame_evidence``).
    """

    rotation: np.ndarray
    translation_m: np.ndarray
    error_px: float
    cost: float
    dof: int
    track_rotation: np.ndarray
    covariance: np.ndarray | None = None
    model_scored: bool = False


@dataclass(frozen=True)
class Measurement:
    """Both solutions of one marker in one frame (IPPE order) and the method that measured them."""

    method: str
    solutions: tuple[Solution, ...]

    @property
    def error_px(self) -> float:
        """The lower of the solutions' errors (what identification acceptance compares)."""
        return min(s.error_px for s in self.solutions)


def solve_raw_pose(
    object_points_m: np.ndarray,
    pixels: np.ndarray,
    camera: Camera,
    tracker: SolutionTracker | None = None,
    t: float = 0.0,
) -> RawPose | None:
    """Both IPPE solutions for coplanar ``object_points_m`` (z = 0, metres) seen at ``pixels``.

    Without ``tracker`` the lower-error one is chosen (a single frame's choice); with one, the
    marker's :class:`SolutionTracker` chooses over time (``t``: the frame's time, seconds), as the
    pose stage does. The glints are undistorted as points (``Camera.undistort_points``) and solved
    in normalised coordinates; errors are reported in pixels (× the mean focal length). Returns
    ``None`` with fewer than four points or when IPPE fails.
    """
    solutions = planar_solutions(object_points_m, pixels, camera)
    if not solutions:
        return None
    if tracker is not None:
        choice, confidence = tracker.update(solutions, t)
        return _raw_pose("planar", solutions, choice, confidence)
    order = sorted(range(len(solutions)), key=lambda k: solutions[k].error_px)
    return _raw_pose("planar", solutions, order[0], 1.0)


def planar_solutions(object_points_m: np.ndarray, pixels: np.ndarray, camera: Camera) -> tuple[Solution, ...]:
    """IPPE's solutions on the glint pixels (the paper's pose), in IPPE's order; empty on failure
    (non-finite solutions, as IPPE gives for collinear points, are dropped)."""
    obj = np.asarray(object_points_m, dtype=np.float64).reshape(-1, 3)
    if len(obj) < 4:
        return ()
    normalised = camera.undistort_points(pixels).reshape(-1, 1, 2).astype(np.float64)
    try:
        count, rvecs, tvecs, errors = cv2.solvePnPGeneric(
            obj.reshape(-1, 1, 3), normalised, np.eye(3), None, flags=cv2.SOLVEPNP_IPPE
        )
    except cv2.error:
        return ()
    focal = 0.5 * (camera.K[0][0] + camera.K[1][1])
    out = []
    for k in range(count):
        if not (np.all(np.isfinite(rvecs[k])) and np.all(np.isfinite(tvecs[k]))):
            continue  # IPPE's NaN pose of collinear points (a marker seen by one row of glints)
        R = cv2.Rodrigues(rvecs[k])[0]
        error = float(np.asarray(errors).ravel()[k]) * focal
        out.append(
            Solution(R, np.asarray(tvecs[k], dtype=float).ravel(), error, len(obj) * error**2, max(2 * len(obj) - 6, 1), R)
        )
    return tuple(out)


def cornea_solutions(
    object_points_mm: np.ndarray, pixels: np.ndarray, model: EyeRig, cornea: Cornea, params: CorneaParams
) -> tuple[Solution, ...]:
    """The model-based pose's solutions as :class:`Solution` (rotation R_HM, translation in H)."""
    return _as_solutions(solve_cornea_pose(object_points_mm, pixels, model, cornea, params), len(object_points_mm))


def _as_solutions(solved: Sequence[CorneaSolution], n: int) -> tuple[Solution, ...]:
    return tuple(
        Solution(s.rotation, s.position_m, s.error_px, n * s.error_px**2, max(2 * n - 6, 1), s.rotation, s.covariance)
        for s in solved
    )


def _through_cornea(
    planar: tuple[Solution, ...], model_based: tuple[Solution, ...], model: EyeRig, normal: np.ndarray, margin_deg: float
) -> tuple[Solution, ...]:
    """Planar solutions scored by the model: each takes the residual cost of the model-based
    solution nearest its mirror image, when that pairing is clear.

    A planar pose of the mirrored pattern is R_raw ≈ H·R_true·diag(1, 1, −1), H the reflection
    in the corneal tangent plane (unit ``normal``, camera frame); both factors are improper, so
    R_true ≈ T_n·R_raw·T_z with T_n, T_z the half-turns about the normal and the marker's z. The
    pinhole view's false tilt leaves this map 10–20° off, so the pairing is used only when the
    two pairings' total angles differ by ``margin_deg`` or more; otherwise the planar residuals
    stay. The solutions keep their planar rotations for tracking either way.
    """
    if len(planar) != 2 or len(model_based) != 2:
        return planar
    turn = 2.0 * np.outer(normal, normal) - np.eye(3)
    mapped = np.stack([model.R_hc @ turn @ s.rotation @ MIRROR_TURN for s in planar])
    pairs = np.degrees(_angles_between(mapped, np.stack([c.track_rotation for c in model_based])))
    direct, swapped = pairs[0][0] + pairs[1][1], pairs[0][1] + pairs[1][0]
    if abs(direct - swapped) < margin_deg:
        return planar
    order = (0, 1) if direct <= swapped else (1, 0)
    return tuple(replace(p, cost=model_based[j].cost, dof=model_based[j].dof, model_scored=True) for p, j in zip(planar, order))


def _corneal_normal(pixels: np.ndarray, model: EyeRig, cornea: Cornea) -> np.ndarray:
    """The cornea's outward normal (camera frame) where the glints' centroid reflects."""
    ray = camera_rays(model.camera, np.asarray(pixels, dtype=float).mean(axis=0, keepdims=True))
    _, w = reflect_camera_rays(np.zeros(3), ray, cornea.pose, model.eye)
    n = w[0] - ray[0]  # w = v − 2 (v·n) n
    return n / np.linalg.norm(n)


class SolutionTracker:
    """The sequential test between one marker's two pose hypotheses (see the module docstring)."""

    def __init__(self, params: PoseParams = PoseParams()):
        self.params = params
        self.reset()

    def reset(self) -> None:
        #: The last frame's two tracked rotations and the hypotheses' angular velocities (rad/s),
        #: kept as plain floats: this bookkeeping runs for every marker of every frame, where
        #: numpy's per-call overhead on 3×3 matrices would cost more than the arithmetic.
        self._rotations: list[list[list[float]]] | None = None
        self._velocities = [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0)]
        self._time = 0.0
        self._log_odds = 0.0

    @property
    def log_odds(self) -> float:
        """log P(hypothesis 0) / P(hypothesis 1), hypotheses in the last frame's IPPE order."""
        return self._log_odds

    def update(self, solutions: Sequence[Solution], t: float) -> tuple[int, float]:
        """Feed one frame's solutions (IPPE order); returns (index of the chosen one, its probability)."""
        p = self.params
        if len(solutions) == 1:
            self.reset()
            return 0, 1.0
        tracks = [np.asarray(s.track_rotation, dtype=float).tolist() for s in solutions]
        prior = 0.0  # log-odds that solution 0 is the true pose, before this frame's residuals
        if self._rotations is not None:
            dt = max(t - self._time, 1e-3)
            sigma = math.radians(p.motion_sd_deg) * max(1.0, dt * 15.0)
            predicted = [
                _product(so3_exp_rows(x * dt, y * dt, z * dt), R) for (x, y, z), R in zip(self._velocities, self._rotations)
            ]
            d = [[_angle_between(P, T) for T in tracks] for P in predicted]
            log_direct = -0.5 * (d[0][0] ** 2 + d[1][1] ** 2) / sigma**2
            log_swap = -0.5 * (d[0][1] ** 2 + d[1][0] ** 2) / sigma**2
            q = 1.0 / (1.0 + math.exp(min(log_swap - log_direct, 700.0)))  # P(direct pairing)
            eps = p.switch_probability
            q = (1.0 - 2.0 * eps) * q + eps
            p0 = 1.0 / (1.0 + math.exp(-self._log_odds))  # P(old hypothesis 0 is true)
            new0 = p0 * q + (1.0 - p0) * (1.0 - q)  # P(new solution 0 is true)
            new0 = min(max(new0, 1e-12), 1.0 - 1e-12)
            prior = math.log(new0 / (1.0 - new0))
            pairing = (0, 1) if q >= 0.5 else (1, 0)  # old hypothesis feeding each new solution
            self._velocities = [self._velocity(pairing[k], tracks[k], dt) for k in range(2)]
        else:
            self._velocities = [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0)]
        self._log_odds = prior + self._data_evidence(solutions[0], solutions[1])
        self._rotations = tracks
        self._time = t
        probability = 1.0 / (1.0 + math.exp(-self._log_odds))
        return (0, probability) if probability >= 0.5 else (1, 1.0 - probability)

    def _velocity(self, old: int, track: list[list[float]], dt: float) -> tuple[float, float, float]:
        """The angular velocity of the hypothesis fed by old hypothesis ``old``: half its old
        velocity, half the turn from its last rotation to ``track`` over ``dt``."""
        (vx, vy, vz), (tx, ty, tz) = self._velocities[old], so3_log_rows(_product_transposed(track, self._rotations[old]))
        return 0.5 * vx + 0.5 * tx / dt, 0.5 * vy + 0.5 * ty / dt, 0.5 * vz + 0.5 * tz / dt

    def _data_evidence(self, a: Solution, b: Solution) -> float:
        """Capped log-likelihood ratio of a over b from their residuals (the model's cap when both
        carry a model-based solution's residuals)."""
        p = self.params
        dof = min(a.dof, b.dof)
        variance = max(p.glint_noise_px**2, min(a.cost, b.cost) / dof)
        evidence = 0.5 * (b.cost - a.cost) / variance
        cap = p.max_model_evidence if a.model_scored and b.model_scored else p.max_frame_evidence
        return float(min(max(evidence, -cap), cap))


def _angles_between(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Angles (radians) of the rotations taking each of ``A`` (a, 3, 3) to each of ``B`` (b, 3, 3): (a, b).

    trace(AᵀB) = Σ A∘B, one product for all pairs (what ``rotation_angle_deg`` gives one pair at a time).
    """
    cos = (np.einsum("aij,bij->ab", A, B) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def _product(A: list[list[float]], B: list[list[float]]) -> list[list[float]]:
    """A·B of two 3×3 matrices given as rows of floats."""
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    return [[a0 * b00 + a1 * b10 + a2 * b20, a0 * b01 + a1 * b11 + a2 * b21, a0 * b02 + a1 * b12 + a2 * b22] for a0, a1, a2 in A]


def _product_transposed(A: list[list[float]], B: list[list[float]]) -> list[list[float]]:
    """A·Bᵀ of two 3×3 matrices given as rows of floats."""
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    return [[a0 * b00 + a1 * b01 + a2 * b02, a0 * b10 + a1 * b11 + a2 * b12, a0 * b20 + a1 * b21 + a2 * b22] for a0, a1, a2 in A]


def _angle_between(A: list[list[float]], B: list[list[float]]) -> float:
    """The angle (radians) of the rotation taking ``A`` to ``B`` (rows of floats): :func:`_angles_between` of one pair."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    trace = a00 * b00 + a01 * b01 + a02 * b02 + a10 * b10 + a11 * b11 + a12 * b12 + a20 * b20 + a21 * b21 + a22 * b22
    return math.acos(min(max((trace - 1.0) / 2.0, -1.0), 1.0))


def _raw_pose(method: str, solutions: Sequence[Solution], choice: int, confidence: float) -> RawPose:
    chosen = solutions[choice]
    other = solutions[1 - choice] if len(solutions) > 1 else None
    return RawPose(
        rotation=_matrix(chosen.rotation),
        translation_m=_vector(chosen.translation_m),
        error_px=chosen.error_px,
        alternative_error_px=math.inf if other is None else other.error_px,
        solution=choice,
        alternative_rotation=None if other is None else _matrix(other.rotation),
        alternative_translation_m=None if other is None else _vector(other.translation_m),
        method=method,
        confidence=float(confidence),
        covariance=None if chosen.covariance is None else _matrix(chosen.covariance),
    )


class PoseStage:
    """The pose stage of one stream: measures markers and keeps one :class:`SolutionTracker` per marker.

    Parameters
    ----------
    params : PoseParams
    model : EyeRig or None
        The wearer's eye and glasses (nominal or calibrated); needed by ``cornea`` and by the
        through-the-cornea scoring of ``planar``.
    camera : Camera or None
        The eye camera (default: the model's); :meth:`begin_frame` replaces it for each frame.
    memory_frames : int
        A marker unseen for more than this many frames starts its test afresh.
    """

    def __init__(self, params: PoseParams, model: EyeRig | None, camera: Camera | None = None, memory_frames: int = 15):
        if params.method == "cornea" and model is None:
            raise GlintError("pose: method 'cornea' needs an eye/rig model")
        self.params = params
        self.model = model
        self.camera = camera or (None if model is None else model.camera)
        self.memory_frames = memory_frames
        self._trackers: dict[int, tuple[int, SolutionTracker]] = {}
        self._cornea: Cornea | None = None
        #: Per marker, its last model-based solutions: (frame count, patch indices, solutions), the warm start of a tracked frame.
        self._last: dict[int, tuple[int, tuple[int, ...], tuple[CorneaSolution, ...]]] = {}
        self._frames = 0
        #: How tracked markers were posed: ``followed`` (warm steps from the last frame), ``still`` (the
        #: glints moved less than their noise: the last pose, re-verified), ``close call`` (followed, but
        #: the two hypotheses' residuals still decide the choice: posed from scratch too) or
        #: ``from scratch`` (no usable warm start, or it did not converge).
        self.follow_outcomes: Counter[str] = Counter()

    def reset(self) -> None:
        self._trackers.clear()
        self._cornea = None
        self._last.clear()

    @property
    def uses_model(self) -> bool:
        return self.model is not None and (self.params.method == "cornea" or self.params.through_cornea)

    @property
    def cornea(self) -> Cornea | None:
        """The cornea placed for the current frame (``None`` when the method needs none)."""
        return self._cornea

    def begin_frame(self, pupil: Ellipse | None, camera: Camera | None = None) -> Cornea | None:
        """Start a frame: its camera, and the cornea placed from the pupil ellipse when the method needs it."""
        if camera is not None:
            self.camera = camera
        self._frames += 1
        if not self.uses_model:
            self._cornea = None
            return None
        if self.model.camera is not self.camera and self.model.camera != self.camera:
            self.model = self.model.with_camera(self.camera)
        self._cornea = estimate_cornea(self.model, pupil, self.params.cornea)
        return self._cornea

    def measure(
        self,
        object_points_mm: np.ndarray,
        pixels: np.ndarray,
        marker: tuple[int, Sequence[int]] | None = None,
        tracked: bool = False,
    ) -> Measurement | None:
        """Both solutions of one marker (matched patches in mm, their glints); ``None`` if none.

        ``marker`` is (ID, patch indices of the glints): given, the model-based solutions are kept
        for the next frame, and on a ``tracked`` frame (the marker followed from the last frame,
        the same patches) they warm-start the pose (:func:`~glintmarkers.pipeline.cornea.follow_cornea_pose`:
        both hypotheses stepped from the last poses with the last Jacobian, re-verified by the exact
        forward projection) instead of IPPE and the refinement of both solutions from scratch; a
        warm start that does not converge falls back to that. :attr:`follow_outcomes` counts how.
        """
        return self.measure_frame([(object_points_mm, pixels, marker)], tracked)[0]

    def measure_frame(
        self, markers: Sequence[tuple[np.ndarray, np.ndarray, tuple[int, Sequence[int]] | None]], tracked: bool = False
    ) -> list[Measurement | None]:
        """:meth:`measure` of each of one frame's markers, given as (patches in mm, glints, marker),
        in order; with the same results. On a tracked frame the warm starts of all markers whose ID
        is read once are stepped together (:func:`~glintmarkers.pipeline.cornea.follow_cornea_poses`)."""
        objects = [np.asarray(obj, dtype=float)[:, :2] for obj, _, _ in markers]
        pixels = [np.asarray(px, dtype=float) for _, px, _ in markers]
        keys = [None if marker is None else (int(marker[0]), tuple(int(i) for i in marker[1])) for _, _, marker in markers]
        followed = self._follow(objects, pixels, keys) if tracked and self._cornea is not None else {}
        solved = self._from_scratch(objects, pixels, keys, followed) if self._cornea is not None else {}
        return [
            self._measure(obj, px, key, tracked, followed.get(i, _UNSET), solved.get(i, _UNSET))
            for i, (obj, px, key) in enumerate(zip(objects, pixels, keys))
        ]

    def _from_scratch(
        self, objects: list[np.ndarray], pixels: list[np.ndarray], keys: list, followed: dict
    ) -> dict[int, tuple[CorneaSolution, ...]]:
        """The model-based poses from scratch of the markers that certainly need one, all at once
        (:func:`~glintmarkers.pipeline.cornea.solve_cornea_poses`): those not followed from the last
        frame, or whose warm start did not converge. A repeated ID's readings are left to
        :meth:`_model_based` (each changes the other's warm start)."""
        ids = Counter(key[0] for key in keys if key is not None)
        chosen = [i for i, key in enumerate(keys) if (key is None or ids[key[0]] == 1) and followed.get(i) is None]
        solved = solve_cornea_poses([(objects[i], pixels[i]) for i in chosen], self.model, self._cornea, self.params.cornea)
        return dict(zip(chosen, solved))

    def _follow(
        self, objects: list[np.ndarray], pixels: list[np.ndarray], keys: list
    ) -> dict[int, tuple[CorneaSolution, ...] | None]:
        """The warm starts of the markers a tracked frame follows, all at once: those whose ID is read
        once this frame (a repeated ID's readings change each other's warm start) and whose last
        solutions, of the last frame and the same patches, are kept."""
        ids = Counter(key[0] for key in keys if key is not None)
        chosen = []
        for i, key in enumerate(keys):
            last = None if key is None or ids[key[0]] > 1 else self._last.get(key[0])
            if last is not None and last[0] == self._frames - 1 and last[1] == key[1]:
                chosen.append((i, (pixels[i], last[2], objects[i])))
        solved = follow_cornea_poses([item for _, item in chosen], self.model, self._cornea, self.params.cornea)
        return {i: s for (i, _), s in zip(chosen, solved)}

    def _measure(self, obj: np.ndarray, pixels: np.ndarray, key, tracked: bool, followed, scratch) -> Measurement | None:
        """One marker's measurement (:meth:`measure`); ``followed``: its warm start if already stepped,
        ``scratch``: its pose from scratch if already solved (else ``_UNSET``)."""
        method = self.params.method
        model_based: tuple[Solution, ...] = ()
        if self._cornea is not None:
            model_based = self._model_based(obj, pixels, key, tracked, followed, scratch)
        if method == "cornea":
            return Measurement(method, model_based) if model_based else None
        planar = planar_solutions(np.column_stack([obj / 1000.0, np.zeros(len(obj))]), pixels, self.camera)
        if not planar:
            return None
        if model_based:
            normal = _corneal_normal(pixels, self.model, self._cornea)
            planar = _through_cornea(planar, model_based, self.model, normal, self.params.association_margin_deg)
        return Measurement(method, planar)

    def _model_based(self, obj: np.ndarray, pixels: np.ndarray, key, tracked: bool, followed, scratch) -> tuple[Solution, ...]:
        """The model-based solutions, warm-started on a tracked frame when the marker's last ones allow
        (``followed``: that warm start already stepped, ``scratch``: the pose from scratch already
        solved; each else ``_UNSET``)."""
        params, solved, solutions = self.params.cornea, None, None
        if tracked and key is not None:
            last = self._last.get(key[0])
            if last is not None and last[0] == self._frames - 1 and last[1] == key[1]:
                if followed is _UNSET:
                    followed = follow_cornea_pose(pixels, last[2], obj, self.model, self._cornea, params)
                solved = followed
                solutions = None if solved is None else _as_solutions(solved, len(obj))
                if solved is not None and not self._decisive(key[0], solutions):
                    solved = solutions = None
                    self.follow_outcomes["close call"] += 1
                elif solved is not None:
                    still = not any(a.motion.any() for a in solved)
                    self.follow_outcomes["still" if still else "followed"] += 1
                else:
                    self.follow_outcomes["from scratch"] += 1
            else:
                self.follow_outcomes["from scratch"] += 1
        if solved is None:
            solved = solve_cornea_pose(obj, pixels, self.model, self._cornea, params) if scratch is _UNSET else scratch
            solutions = _as_solutions(solved, len(obj))
        if key is not None:
            last = self._last.get(key[0])
            if last is not None and last[0] == self._frames:  # read twice in one frame: neither warm-starts the next
                self._last[key[0]] = (self._frames, (), ())
            elif solved:
                self._last[key[0]] = (self._frames, key[1], solved)
        return solutions

    def _decisive(self, marker_id: int, solutions: tuple[Solution, ...]) -> bool:
        """Whether followed solutions give the marker's sequential test its full evidence of one
        frame (``max_frame_evidence``). A followed hypothesis is converged, one posed from scratch
        only refined once from IPPE, so the wrong one's residuals differ; where they still decide
        the test (a close call), the frame is posed from scratch, exactly as a detected one."""
        entry = self._trackers.get(marker_id)
        if entry is None or len(solutions) != 2:
            return False
        return abs(entry[1]._data_evidence(*solutions)) >= self.params.max_frame_evidence

    def choose(self, marker_id: int, measurement: Measurement, t: float, frame: int) -> RawPose:
        """Update the marker's sequential test with this frame's measurement; the pose it keeps."""
        entry = self._trackers.get(marker_id)
        if entry is None or frame - entry[0] > self.memory_frames:
            tracker = SolutionTracker(self.params)
        else:
            tracker = entry[1]
        self._trackers[marker_id] = (frame, tracker)
        choice, confidence = tracker.update(measurement.solutions, t)
        return _raw_pose(measurement.method, measurement.solutions, choice, confidence)


def _matrix(R: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(map(tuple, np.asarray(R, dtype=float).tolist()))


def _vector(t: np.ndarray) -> tuple[float, float, float]:
    return tuple(np.asarray(t, dtype=float).ravel().tolist())
