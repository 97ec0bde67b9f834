"""What the wearer sees over time: markers with poses, where the eye looks, when it blinks.

Everything is in the head frame H of ``glintmarkers.frames`` (metres for positions, degrees for
angles). Tracks are keyframed and interpolated linearly, so scenario builders can describe a
robot-arm sweep or a sequence of fixations with a handful of numbers, and the renderer can ask for
the state at any time ``t``.

Examples
--------
>>> from glintmarkers.bundled import open_library
>>> board = open_library("paper-board-4x4").layouts[0]
>>> track = MarkerTrack.static(board, position_m=(0.0, 0.0, 3.0))
>>> scene = Scene(markers=(track,), gaze=GazeTrack.fixed((0.0, 0.0, 1.0)), duration_s=1.0)
>>> round(scene.markers[0].pose_at(0.5).distance_m, 3)
3.0
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.frames import angles_from_rotation, distance_m, marker_points_in_head, rot_x, rot_y, rot_z, rotation_from_angles
from glintmarkers.layout import MarkerLayout


def _interp_rows(times: np.ndarray, values: np.ndarray, t: float) -> np.ndarray:
    """Linear interpolation of keyframed rows, held constant outside the keyframes."""
    return np.array([np.interp(t, times, values[:, k]) for k in range(values.shape[1])])


def _check_keys(what: str, times, values, width: int) -> tuple[np.ndarray, np.ndarray]:
    times = np.asarray(times, dtype=float).reshape(-1)
    values = np.asarray(values, dtype=float).reshape(len(times), width)
    if len(times) == 0 or np.any(np.diff(times) < 0) or not np.all(np.isfinite(values)):
        raise GlintError(f"{what}: keyframe times must be non-empty and increasing, values finite")
    return times, values


@dataclass(frozen=True)
class MarkerPose:
    """One marker's pose at one instant (head frame)."""

    R_HM: np.ndarray
    position_m: np.ndarray
    yaw_pitch_roll_deg: tuple[float, float, float]

    @property
    def distance_m(self) -> float:
        return distance_m(self.position_m)


@dataclass(frozen=True, eq=False)
class MarkerTrack:
    """A marker and its pose over time.

    Parameters
    ----------
    layout : MarkerLayout
        The marker (its ``id`` is what ground truth reports; ``None`` reports −1).
    times_s : array (k,)
        Keyframe times, increasing.
    angles_deg : array (k, 3)
        Yaw, pitch, roll at the keyframes (``glintmarkers.frames`` convention, head frame).
    positions_m : array (k, 3)
        Marker centre in the head frame at the keyframes.
    """

    layout: MarkerLayout
    times_s: np.ndarray
    angles_deg: np.ndarray
    positions_m: np.ndarray

    def __post_init__(self) -> None:
        times, angles = _check_keys("marker track angles", self.times_s, self.angles_deg, 3)
        _, positions = _check_keys("marker track positions", times, self.positions_m, 3)
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "angles_deg", angles)
        object.__setattr__(self, "positions_m", positions)

    @classmethod
    def static(cls, layout: MarkerLayout, position_m, angles_deg=(0.0, 0.0, 0.0)) -> MarkerTrack:
        return cls(layout, np.zeros(1), np.asarray(angles_deg, float)[None], np.asarray(position_m, float)[None])

    def pose_at(self, t: float) -> MarkerPose:
        """The pose at time ``t`` (angles interpolated linearly, then turned into R_HM)."""
        yaw, pitch, roll = _interp_rows(self.times_s, self.angles_deg, t)
        position = _interp_rows(self.times_s, self.positions_m, t)
        R = rotation_from_angles(yaw, pitch, roll)
        return MarkerPose(R, position, angles_from_rotation(R))

    def patch_points_head_m(self, pose: MarkerPose) -> np.ndarray:
        """Patch centres in the head frame (metres), in ``layout.patches()`` order."""
        centres = np.array([[p.x, p.y] for p in self.layout.patches()])
        return marker_points_in_head(centres, pose.R_HM, pose.position_m)


@dataclass(frozen=True, eq=False)
class GazeTrack:
    """Where the eye looks: keyframed unit visual-axis directions in the head frame.

    Between keyframes the direction is interpolated linearly and renormalised; a fixation is a
    pair of equal keyframes, a saccade the short interval between two fixations.
    """

    times_s: np.ndarray
    directions: np.ndarray

    def __post_init__(self) -> None:
        times, dirs = _check_keys("gaze track", self.times_s, self.directions, 3)
        norms = np.linalg.norm(dirs, axis=1)
        if np.any(norms == 0) or np.any(dirs[:, 2] / norms <= 0.1):
            raise GlintError("gaze track: directions must point ahead of the wearer (+z)")
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "directions", dirs / norms[:, None])

    @classmethod
    def fixed(cls, direction) -> GazeTrack:
        return cls(np.zeros(1), np.asarray(direction, float)[None])

    def direction_at(self, t: float) -> np.ndarray:
        d = _interp_rows(self.times_s, self.directions, t)
        return d / np.linalg.norm(d)


#: Kinds of spurious source (see :class:`SpuriousSource`).
SPURIOUS_KINDS = ("lens", "object", "led", "lamp")


@dataclass(frozen=True)
class SpuriousSource:
    """A bright source that is not a marker patch.

    ``kind`` is one of

    - ``"lens"``: the LED reflected in the glasses' lens, fixed in the image at ``image_xy``
      (fractions of the width and height, so it stays put at any resolution);
    - ``"object"``: a shiny object at ``position_m`` in the head frame, reflected in the cornea
      like a patch;
    - ``"led"``: the illuminator's own corneal reflection (the LED sits 2–3 cm from the eye and
      lights the cornea with the edge of its beam); its position is the rig's LED, so it moves
      with the glasses;
    - ``"lamp"``: a room light (a ceiling panel, a halogen spot, a window) at ``position_m``, a
      disc ``size_m`` across facing the wearer, reflected in the cornea as an extended blob.

    ``strength`` is the integrated brightness relative to the reference glint (a 16 mm patch at
    3 m) for ``lens``, ``object`` and ``led``; for a ``lamp`` it is the peak level of its
    reflection as a fraction of full scale (1.0 = 255 DN before clipping), because a lamp's
    radiance, not its size, sets how bright its corneal image is.
    """

    kind: str
    strength: float
    image_xy: tuple[float, float] = (0.5, 0.5)
    position_m: tuple[float, float, float] = (0.0, 0.0, 3.0)
    size_m: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in SPURIOUS_KINDS:
            raise GlintError(f"spurious source: kind must be one of {', '.join(map(repr, SPURIOUS_KINDS))}, got {self.kind!r}")
        if not self.strength >= 0 or not self.size_m >= 0:
            raise GlintError("spurious source: strength and size_m must be ≥ 0")
        if self.kind == "lamp" and not self.size_m > 0:
            raise GlintError("spurious source: a lamp needs size_m > 0")


def _smooth_signal(rng: np.random.Generator, period_s: float, count: int, components: int = 3):
    """``count`` smooth zero-mean, unit-variance random signals of time: sums of sinusoids with
    seeded frequencies (around 1/``period_s``) and phases. Returns f(t) → array (count,)."""
    freqs = rng.uniform(0.3, 1.5, (count, components)) / period_s
    phases = rng.uniform(0.0, 2 * np.pi, (count, components))
    weights = rng.uniform(0.5, 1.0, (count, components))
    weights /= np.sqrt((weights**2).sum(axis=1, keepdims=True) / 2.0)  # each sinusoid has variance w²/2

    def signal(t: float) -> np.ndarray:
        return (weights * np.sin(2 * np.pi * freqs * t + phases)).sum(axis=1)

    return signal


@dataclass(frozen=True)
class HeadMotion:
    """Small head movements within a session, the eyes held on the fixated point.

    Seated participants sway and turn their heads by a few degrees and millimetres while they
    fixate (postural sway; the vestibulo-ocular reflex keeps the gaze on target). The rest-head
    frame of the scene's tracks turns by R(t) and shifts by T(t): every marker's pose becomes
    ``R(t)·pose + T(t)`` in the moving head frame, and the gaze turns to keep the point
    ``fixation_distance_m`` along the scripted gaze direction fixated. R(t) and T(t) are smooth
    seeded random signals (sums of sinusoids around ``period_s``) with standard deviations
    ``rotation_sd_deg`` per axis and ``translation_sd_mm`` per axis.
    """

    rotation_sd_deg: float = 0.0
    translation_sd_mm: float = 0.0
    period_s: float = 3.0
    fixation_distance_m: float = 2.0
    seed: int = 0

    def __post_init__(self) -> None:
        if min(self.rotation_sd_deg, self.translation_sd_mm) < 0 or not self.period_s > 0 or not self.fixation_distance_m > 0:
            raise GlintError("head motion: standard deviations must be ≥ 0, period and fixation distance positive")

    @functools.cached_property
    def _signal(self):
        return _smooth_signal(np.random.default_rng([20267, self.seed]), self.period_s, 6)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(R, T): the rotation and the translation (metres) of the head frame at ``t``."""
        s = self._signal(t)
        yaw, pitch, roll = self.rotation_sd_deg * s[:3]
        return rot_y(yaw) @ rot_x(pitch) @ rot_z(roll), 0.001 * self.translation_sd_mm * s[3:]


@dataclass(frozen=True)
class PupilDynamics:
    """The pupil's size over a session: unrest and responses to light.

    The diameter is the participant's base diameter plus hippus (pupillary unrest, a smooth
    random fluctuation with standard deviation ``hippus_mm`` and periods of a few seconds) plus
    the response to light changes: at each ``(time_s, delta_mm)`` of ``light_steps`` the target
    diameter steps by ``delta_mm`` (negative: brighter, the pupil constricts), reached
    exponentially with time constant ``constrict_tau_s`` when constricting and the slower
    ``dilate_tau_s`` when dilating. The result is clipped to 2–8 mm.
    """

    hippus_mm: float = 0.0
    hippus_period_s: float = 4.0
    light_steps: tuple[tuple[float, float], ...] = ()
    constrict_tau_s: float = 0.3
    dilate_tau_s: float = 1.2
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "light_steps", tuple((float(t), float(d)) for t, d in self.light_steps))
        if self.hippus_mm < 0 or min(self.constrict_tau_s, self.dilate_tau_s, self.hippus_period_s) <= 0:
            raise GlintError("pupil dynamics: hippus must be ≥ 0 and time constants positive")

    @functools.cached_property
    def _signal(self):
        return _smooth_signal(np.random.default_rng([20268, self.seed]), self.hippus_period_s, 1)

    def diameter_mm(self, base_mm: float, t: float) -> float:
        """The pupil diameter (mm) at ``t`` for a participant whose base diameter is ``base_mm``."""
        d = base_mm + self.hippus_mm * float(self._signal(t)[0])
        for start, delta in self.light_steps:
            if t > start:
                tau = self.constrict_tau_s if delta < 0 else self.dilate_tau_s
                d += delta * (1.0 - np.exp(-(t - start) / tau))
        return float(np.clip(d, 2.0, 8.0))


@dataclass(frozen=True)
class BlinkProfile:
    """Closure of a blink over time: fast close, brief hold, slower reopen (≈ 100/50/200 ms,
    after Kwon et al. 2013 and VanderWerf et al. 2003)."""

    close_s: float = 0.10
    hold_s: float = 0.05
    open_s: float = 0.20

    def closure(self, dt: float) -> float:
        if dt < 0 or dt > self.close_s + self.hold_s + self.open_s:
            return 0.0
        if dt < self.close_s:
            x = dt / self.close_s
        elif dt < self.close_s + self.hold_s:
            x = 1.0
        else:
            x = 1.0 - (dt - self.close_s - self.hold_s) / self.open_s
        return float(0.5 - 0.5 * np.cos(np.pi * x))


@dataclass(frozen=True, eq=False)
class Scene:
    """Markers, gaze, blinks and spurious glints over a session.

    Parameters
    ----------
    markers : tuple of MarkerTrack
    gaze : GazeTrack
    duration_s : float
    fps : float
        Frame rate (the paper's camera: 15 fps). Frame i is at ``t = i / fps``.
    blinks_s : tuple of float
        Blink start times; each blink follows ``blink_profile``.
    spurious : tuple of SpuriousSource
    gaze_tolerance_deg : float
        A marker is the gazed marker when its centre lies within this angle of the visual axis
        (the nearest one wins).
    name : str
    trials : tuple of (float, int)
        Announced targets (onset time, marker id), for protocols that have them (Study 2).
    blink_profile : BlinkProfile
    head_motion : HeadMotion or None
        Head movement within the session (``None``: the head is still; all motion is in the tracks).
    pupil : PupilDynamics or None
        The pupil's size over time (``None``: constant, the participant's diameter).
    """

    markers: tuple[MarkerTrack, ...]
    gaze: GazeTrack
    duration_s: float
    fps: float = 15.0
    blinks_s: tuple[float, ...] = ()
    spurious: tuple[SpuriousSource, ...] = ()
    gaze_tolerance_deg: float = 5.0
    name: str = "custom"
    trials: tuple[tuple[float, int], ...] = ()
    blink_profile: BlinkProfile = field(default_factory=BlinkProfile)
    head_motion: HeadMotion | None = None
    pupil: PupilDynamics | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "markers", tuple(self.markers))
        object.__setattr__(self, "blinks_s", tuple(float(b) for b in self.blinks_s))
        object.__setattr__(self, "spurious", tuple(self.spurious))
        object.__setattr__(self, "trials", tuple((float(t), int(m)) for t, m in self.trials))
        if not self.duration_s > 0 or not self.fps > 0:
            raise GlintError("scene: duration_s and fps must be positive")

    @property
    def frame_count(self) -> int:
        return int(round(self.duration_s * self.fps))

    def frame_time(self, index: int) -> float:
        return index / self.fps

    def eyelid_closure(self, t: float) -> float:
        """How far the upper lid is closed at ``t``: 0 open, 1 fully shut."""
        return max((self.blink_profile.closure(t - b) for b in self.blinks_s), default=0.0)

    def marker_pose(self, track: MarkerTrack, t: float) -> MarkerPose:
        """``track``'s pose at ``t`` in the (possibly moving) head frame."""
        pose = track.pose_at(t)
        if self.head_motion is None:
            return pose
        R, T = self.head_motion.at(t)
        R_HM = R @ pose.R_HM
        return MarkerPose(R_HM, R @ pose.position_m + T, angles_from_rotation(R_HM))

    def gaze_at(self, t: float) -> np.ndarray:
        """The unit visual axis at ``t`` (head frame), following the fixated point as the head moves."""
        direction = self.gaze.direction_at(t)
        if self.head_motion is None:
            return direction
        R, T = self.head_motion.at(t)
        target = R @ (self.head_motion.fixation_distance_m * direction) + T
        return target / np.linalg.norm(target)
