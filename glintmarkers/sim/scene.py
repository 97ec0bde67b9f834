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

from dataclasses import dataclass, field

import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.frames import angles_from_rotation, distance_m, marker_points_in_head, rotation_from_angles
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


@dataclass(frozen=True)
class SpuriousSource:
    """A bright point that is not a marker patch.

    ``kind`` is ``"lens"`` (the LED reflected in the glasses' lens: fixed in the image at
    ``image_xy``, fractions of the width and height, so it stays put at any resolution) or
    ``"object"`` (a shiny object at ``position_m`` in the head frame, reflected in the cornea
    like a patch). ``strength`` is its integrated brightness relative to the reference glint (a
    16 mm patch at 3 m).
    """

    kind: str
    strength: float
    image_xy: tuple[float, float] = (0.5, 0.5)
    position_m: tuple[float, float, float] = (0.0, 0.0, 3.0)

    def __post_init__(self) -> None:
        if self.kind not in ("lens", "object"):
            raise GlintError(f"spurious source: kind must be 'lens' or 'object', got {self.kind!r}")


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
