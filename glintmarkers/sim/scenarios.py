"""Scenario builders for the paper's protocols, and custom scenes from JSON.

Each builder returns ``(Scene, Participant)``; render with ``participant.rig(session)`` and
``participant.appearance``. Randomness (sweep waypoints, fixation jitter, blink times, trial
order) comes from ``seed`` and the participant number only.

- :func:`study1` — the 4×4 board (``paper-board-4x4``) on a robot arm sweeping pitch ±30°, yaw and
  roll ±45° at ≈ 20°/s, at 2, 3 or 4 m, head aligned or turned, gaze on the board; 60 s at 15 fps.
- :func:`study2` — six 15 cm 3×3 markers (``paper-3x3`` ids 1–6: three with 5 patches, three with
  6) in a 2×3 grid 2 m away with 40 cm gaps; 3 sweeps × 6 randomised 5 s fixations = 18 trials.
- :func:`study3` — Study 1's board and motion with gaze held 10° or 20° to the side of it.
- :func:`turned_start` — Study 1's board starting at yaw ±30° (a pose that must not commit on
  its first frames).
- :func:`scene_from_dict` — a custom scene (format ``glintmarkers.sim.scene``, see
  ``docs/simulator.md``).

Examples
--------
>>> scene, person = study2(participant=3, seed=1)
>>> len(scene.trials), scene.duration_s
(18, 90.0)
"""

from __future__ import annotations

from dataclasses import replace
from os import PathLike
from pathlib import Path

import numpy as np

from glintmarkers.bundled import is_bundled, open_layouts, open_library
from glintmarkers.errors import FormatError, GlintError
from glintmarkers.formats import layout_from_dict, read_json_file
from glintmarkers.frames import angles_from_rotation, rot_x, rot_y, rotation_from_angles
from glintmarkers.sim.participants import Participant
from glintmarkers.sim.participants import participant as make_participant
from glintmarkers.sim.scene import GazeTrack, MarkerTrack, Scene, SpuriousSource

SCENE_FORMAT = "glintmarkers.sim.scene"
#: Robot-arm sweep limits (degrees) and speed (degrees per second), Study 1.
SWEEP_LIMITS_DEG = (45.0, 30.0, 45.0)  # yaw, pitch, roll
SWEEP_SPEED_DEG_S = 20.0
#: Fixational jitter of the visual axis (degrees, per axis) and its update interval (s).
FIXATION_JITTER_DEG = 0.25
FIXATION_STEP_S = 0.4


def _sweep(rng: np.random.Generator, seconds: float, start_deg=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Waypoints in (yaw, pitch, roll) from ``start_deg``, joined by straight moves at ``SWEEP_SPEED_DEG_S``."""
    limits = np.array(SWEEP_LIMITS_DEG)
    times, angles = [0.0], [np.asarray(start_deg, dtype=float)]
    while times[-1] < seconds:
        target = rng.uniform(-limits, limits)
        step = np.linalg.norm(target - angles[-1]) / SWEEP_SPEED_DEG_S
        times.append(times[-1] + max(step, 0.5))
        angles.append(target)
    return np.array(times), np.array(angles)


def _turned(angles_deg: np.ndarray, head_turn_deg: float) -> np.ndarray:
    """The board's angles in a head turned ``head_turn_deg`` to the wearer's right."""
    turn = rot_y(-head_turn_deg)
    return np.array([angles_from_rotation(turn @ rotation_from_angles(*a)) for a in angles_deg])


def _jittered_gaze(rng: np.random.Generator, base_dirs, starts, seconds: float, saccade_s: float = 0.05) -> GazeTrack:
    """Fixations on ``base_dirs`` beginning at ``starts`` (each reached by a ``saccade_s`` move),
    with small fixational drift every ``FIXATION_STEP_S``."""
    base_dirs = np.asarray(base_dirs, float).reshape(-1, 3)
    starts = [float(s) for s in starts]
    ends = starts[1:] + [float(seconds)]
    keys_t, keys_d = [], []
    for d0, start, end in zip(base_dirs, starts, ends):
        for t in np.arange(start + (saccade_s if keys_t else 0.0), end, FIXATION_STEP_S):
            jitter = rng.normal(0.0, FIXATION_JITTER_DEG, 2)
            keys_t.append(float(t))
            keys_d.append(rot_y(jitter[0]) @ rot_x(jitter[1]) @ d0)
        keys_t.append(end)
        keys_d.append(keys_d[-1])
    return GazeTrack(np.array(keys_t), np.array(keys_d))


def random_spurious(count: int, seed: int) -> tuple[SpuriousSource, ...]:
    """``count`` spurious bright spots: about a third reflections of the LED in the glasses' lens
    (fixed in the image, anywhere in its central 80 %), the rest shiny objects 1–4 m away within
    ±30° of straight ahead (reflected in the cornea like patches)."""
    if count < 0:
        raise GlintError(f"spurious: count must be ≥ 0, got {count}")
    _check_seed("spurious", seed)
    rng = np.random.default_rng([20266, seed])
    sources = []
    for k in range(count):
        if k % 3 == 0:
            where = (float(rng.uniform(0.1, 0.9)), float(rng.uniform(0.1, 0.9)))
            sources.append(SpuriousSource("lens", float(rng.uniform(0.5, 3.0)), image_xy=where))
        else:
            d = rng.uniform(1.0, 4.0)
            az, el = np.radians(rng.uniform(-30.0, 30.0, 2))
            position = (float(d * np.sin(az)), float(d * np.sin(el)), float(d * np.cos(az) * np.cos(el)))
            sources.append(SpuriousSource("object", float(rng.uniform(0.2, 1.0)), position_m=position))
    return tuple(sources)


def _check_seed(name: str, seed: int) -> None:
    if seed < 0:
        raise GlintError(f"{name}: seed must be ≥ 0, got {seed}")


def _board():
    return open_library("paper-board-4x4").layouts[0]


def _board_scene(
    name: str,
    person: Participant,
    distance_m: float,
    head_turn_deg: float,
    gaze_offset_deg: float,
    seconds: float,
    fps: float,
    seed: int,
    spurious: int,
    start_deg=(0.0, 0.0, 0.0),
) -> Scene:
    if not 0.3 <= distance_m <= 20.0:
        raise GlintError(f"{name}: distance must be between 0.3 m and 20 m, got {distance_m} m")
    if not seconds > 0:
        raise GlintError(f"{name}: seconds must be positive, got {seconds}")
    _check_seed(name, seed)
    # A seed entry must be ≥ 0: a left turn (negative) wraps to 32 bits; right turns are unchanged.
    turn_key = int(round(head_turn_deg * 10)) & 0xFFFFFFFF
    rng = np.random.default_rng([20264, person.number, seed, int(round(distance_m * 1000)), turn_key])
    times, angles = _sweep(rng, seconds, start_deg)
    position = rot_y(-head_turn_deg) @ np.array([0.0, 0.0, distance_m])
    track = MarkerTrack(_board(), times, _turned(angles, head_turn_deg), np.repeat(position[None], len(times), axis=0))
    gaze_dir = rot_y(gaze_offset_deg) @ (position / np.linalg.norm(position))
    gaze = _jittered_gaze(rng, [gaze_dir], [0.0], seconds)
    return Scene(
        markers=(track,),
        gaze=gaze,
        duration_s=float(seconds),
        fps=fps,
        blinks_s=person.blink_times(seconds, seed),
        spurious=random_spurious(spurious, seed),
        name=name,
    )


def study1(
    participant: int = 0,
    *,
    distance_m: float = 3.0,
    head_turn_deg: float = 0.0,
    seconds: float = 60.0,
    fps: float = 15.0,
    seed: int = 0,
    spurious: int = 0,
) -> tuple[Scene, Participant]:
    """Study 1: the 4×4 board sweeping in front of the wearer, gaze on the board
    (``spurious`` adds that many spurious glints, see :func:`random_spurious`)."""
    person = make_participant(participant)
    return _board_scene("study1", person, distance_m, head_turn_deg, 0.0, seconds, fps, seed, spurious), person


def study3(
    participant: int = 0,
    *,
    distance_m: float = 3.0,
    gaze_offset_deg: float = 10.0,
    seconds: float = 60.0,
    fps: float = 15.0,
    seed: int = 0,
    spurious: int = 0,
) -> tuple[Scene, Participant]:
    """Study 3: Study 1's board and motion, gaze held ``gaze_offset_deg`` to the wearer's right of it."""
    person = make_participant(participant)
    scene = _board_scene("study3", person, distance_m, 0.0, gaze_offset_deg, seconds, fps, seed, spurious)
    return replace(scene, gaze_tolerance_deg=min(scene.gaze_tolerance_deg, abs(gaze_offset_deg) / 2.0)), person


def turned_start(
    participant: int = 0,
    *,
    distance_m: float = 3.0,
    yaw_deg: float = 30.0,
    seconds: float = 4.0,
    fps: float = 15.0,
    seed: int = 0,
) -> tuple[Scene, Participant]:
    """Study 1's board and motion, but the session starts with the board at ``yaw_deg`` (issue 18,
    mechanism 4: the pose's first frames decide nothing, so the choice between IPPE's two
    solutions must wait for evidence). Named ``turned-start``."""
    if not 0.0 <= abs(yaw_deg) <= SWEEP_LIMITS_DEG[0]:
        raise GlintError(f"turned-start: |yaw| must be at most {SWEEP_LIMITS_DEG[0]:g}°, got {yaw_deg:g}°")
    person = make_participant(participant)
    scene = _board_scene("turned-start", person, distance_m, 0.0, 0.0, seconds, fps, seed, 0, (yaw_deg, 0.0, 0.0))
    return scene, person


#: Study 2's markers: ``paper-3x3`` ids by grid cell (top row then bottom row, wearer's left first).
STUDY2_IDS = ((1, 2, 3), (4, 5, 6))
STUDY2_DISTANCE_M = 2.0
STUDY2_GAP_M = 0.40


def study2(
    participant: int = 0, *, sweeps: int = 3, fixation_s: float = 5.0, fps: float = 15.0, seed: int = 0, spurious: int = 0
) -> tuple[Scene, Participant]:
    """Study 2: six 3×3 markers in a 2×3 grid at 2 m; fixate the announced one for 5 s per trial.

    ``scene.trials`` lists ``(onset_s, marker_id)``; gaze reaches the target 0.25–0.6 s after
    the onset (announcement, reaction, saccade).
    """
    if sweeps < 1 or not fixation_s > 0:
        raise GlintError("study2: sweeps must be ≥ 1 and fixation_s positive")
    _check_seed("study2", seed)
    person = make_participant(participant)
    library = open_library("paper-3x3")
    rng = np.random.default_rng([20265, participant, seed])
    tracks, centres = [], {}
    pitch = library.get(STUDY2_IDS[0][0]).span / 1000.0 + STUDY2_GAP_M
    for r, row in enumerate(STUDY2_IDS):
        for c, marker_id in enumerate(row):
            position = np.array([(c - 1) * pitch, (r - 0.5) * pitch, STUDY2_DISTANCE_M])
            centres[marker_id] = position
            tracks.append(MarkerTrack.static(library.get(marker_id), position))
    order = [int(i) for _ in range(sweeps) for i in rng.permutation([m for row in STUDY2_IDS for m in row])]
    onsets = np.arange(len(order)) * fixation_s
    arrivals = onsets + rng.uniform(0.25, 0.6, len(order))
    arrivals[0] = 0.0
    seconds = len(order) * fixation_s
    dirs = [centres[m] / np.linalg.norm(centres[m]) for m in order]
    gaze = _jittered_gaze(rng, dirs, arrivals, seconds)
    scene = Scene(
        markers=tuple(tracks),
        gaze=gaze,
        duration_s=float(seconds),
        fps=fps,
        blinks_s=person.blink_times(seconds, seed),
        spurious=random_spurious(spurious, seed),
        name="study2",
        trials=tuple((float(t), m) for t, m in zip(onsets, order)),
    )
    return scene, person


# --------------------------------------------------------------------------------------------
# Custom scenes
# --------------------------------------------------------------------------------------------


def read_scene(path: str | PathLike[str], participant: int = 0) -> tuple[Scene, Participant]:
    """Read a custom scene file (JSON, format ``glintmarkers.sim.scene``)."""
    path = Path(path)
    return scene_from_dict(read_json_file(path), participant, path=path)


#: The fields of a scene file, and of its parts (anything else is refused: a typo must not pass).
SCENE_FIELDS = frozenset({"format", "name", "seconds", "fps", "markers", "gaze", "blinks_s", "spurious"})
MARKER_FIELDS = frozenset({"layout", "library", "id", "file", "index", "position_m", "angles_deg", "times_s", "positions_m"})
SPURIOUS_FIELDS = frozenset({"kind", "strength", "image_xy", "position_m"})


def _no_unknown(obj: dict, known: frozenset[str], path, where: str | None) -> None:
    unknown = sorted(set(obj) - known)
    if unknown:
        field = unknown[0] if where is None else f"{where}.{unknown[0]}"
        raise FormatError(path, field, f"unknown field (known: {', '.join(sorted(known))})")


def scene_from_dict(document: dict, participant: int = 0, *, path=None) -> tuple[Scene, Participant]:
    """Build a custom scene.

    ``{"format": "glintmarkers.sim.scene", "seconds": 5, "fps": 15,
    "markers": [{"library": "paper-3x3", "id": 5, "position_m": [0, 0, 2], "angles_deg": [10, 0, 0]},
    {"layout": {...layout document...}, "times_s": [0, 5], "positions_m": [[...], [...]],
    "angles_deg": [[...], [...]]}, {"file": "lamp.json", "index": 0, "position_m": [...]}],
    "gaze": {"marker": 0} | {"direction": [x, y, z]},
    "blinks_s": [1.5], "spurious": [{"kind": "lens", "image_xy": [0.55, 0.42], "strength": 2.0},
    {"kind": "object", "position_m": [-0.4, 0.1, 2.5], "strength": 0.5}]}``.
    ``gaze.marker`` is an index into ``markers``; without ``blinks_s`` the participant blinks
    spontaneously. A marker's ``file`` is read relative to the scene file's folder. Every
    problem raises :class:`~glintmarkers.errors.FormatError` naming the file and the field.
    """
    if not isinstance(document, dict) or document.get("format") != SCENE_FORMAT:
        raise FormatError(path, "format", f"expected {SCENE_FORMAT!r}")
    _no_unknown(document, SCENE_FIELDS, path, None)
    person = make_participant(participant)
    seconds = _number(document, "seconds", path, 10.0)
    fps = _number(document, "fps", path, 15.0)
    markers = document.get("markers")
    if not isinstance(markers, list) or not markers:
        raise FormatError(path, "markers", "must be a non-empty list")
    tracks = [_track_from_dict(m, f"markers[{i}]", path) for i, m in enumerate(markers)]
    gaze = _gaze_from_dict(document.get("gaze", {"marker": 0}), tracks, path)
    blinks = _blinks_from_dict(document.get("blinks_s"), path)
    spurious_docs = document.get("spurious", [])
    if not isinstance(spurious_docs, list):
        raise FormatError(path, "spurious", "must be a list of spurious sources")
    spurious = tuple(_spurious_from_dict(s, f"spurious[{i}]", path) for i, s in enumerate(spurious_docs))
    name = document.get("name", "custom")
    if not isinstance(name, str):
        raise FormatError(path, "name", f"must be a string, got {name!r}")
    scene = Scene(
        markers=tuple(tracks),
        gaze=gaze,
        duration_s=seconds,
        fps=fps,
        blinks_s=person.blink_times(seconds) if blinks is None else blinks,
        spurious=spurious,
        name=name,
    )
    return scene, person


def _gaze_from_dict(gaze_doc, tracks: list[MarkerTrack], path) -> GazeTrack:
    if not isinstance(gaze_doc, dict) or set(gaze_doc) not in ({"marker"}, {"direction"}):
        raise FormatError(path, "gaze", f'must be {{"marker": INDEX}} or {{"direction": [x, y, z]}}, got {gaze_doc!r}')
    try:
        if "direction" in gaze_doc:
            return GazeTrack.fixed(_vector(gaze_doc["direction"], 3))
        index = gaze_doc["marker"]
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(tracks):
            raise ValueError(f"marker must be an index 0–{len(tracks) - 1} into markers, got {index!r}")
        target = tracks[index].pose_at(0.0).position_m
        return GazeTrack.fixed(target / np.linalg.norm(target))
    except (TypeError, ValueError, GlintError) as error:
        raise FormatError(path, "gaze", f"bad gaze ({error})") from None


def _blinks_from_dict(blinks, path) -> tuple[float, ...] | None:
    if blinks is None:
        return None
    if not isinstance(blinks, list) or not all(_is_number(b) and b >= 0 for b in blinks):
        raise FormatError(path, "blinks_s", f"must be a list of blink times ≥ 0 in seconds, got {blinks!r}")
    return tuple(float(b) for b in blinks)


def _spurious_from_dict(s, where: str, path) -> SpuriousSource:
    if not isinstance(s, dict):
        raise FormatError(path, where, f"must be an object, got {s!r}")
    _no_unknown(s, SPURIOUS_FIELDS, path, where)
    try:
        strength = s.get("strength", 0.5)
        if not _is_number(strength):
            raise ValueError(f"strength must be a number, got {strength!r}")
        return SpuriousSource(
            s["kind"],
            float(strength),
            tuple(_vector(s.get("image_xy", (0.5, 0.5)), 2)),
            tuple(_vector(s.get("position_m", (0.0, 0.0, 3.0)), 3)),
            float(s.get("size_m", 0.0)),
        )
    except KeyError as error:
        raise FormatError(path, f"{where}.{error.args[0]}", "missing") from None
    except (TypeError, ValueError, GlintError) as error:
        raise FormatError(path, where, f"bad spurious source ({error})") from None


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and bool(np.isfinite(value))


def _vector(value, size: int) -> np.ndarray:
    """``value`` as a finite float vector of ``size`` numbers (ValueError otherwise)."""
    if not isinstance(value, (list, tuple)) or len(value) != size or not all(_is_number(v) for v in value):
        raise ValueError(f"expected {size} numbers, got {value!r}")
    return np.asarray(value, float)


def _number(document: dict, key: str, path, default: float) -> float:
    value = document.get(key, default)
    if not _is_number(value) or not value > 0:
        raise FormatError(path, key, f"must be a positive number, got {value!r}")
    return float(value)


def _track_from_dict(d, where: str, path) -> MarkerTrack:
    if not isinstance(d, dict):
        raise FormatError(path, where, f"must be an object, got {d!r}")
    _no_unknown(d, MARKER_FIELDS, path, where)
    try:
        if "layout" in d:
            layout = layout_from_dict(d["layout"], path=path, where=f"{where}.layout")
        elif "library" in d:
            layout = open_library(d["library"]).get(int(d["id"]))
        elif "file" in d:
            layouts = open_layouts(_beside(d["file"], path)).layouts
            layout = layouts[int(d.get("index", 0))]
        else:
            raise FormatError(path, where, "needs 'layout', 'library' + 'id' or 'file'")
        if "times_s" in d:
            return MarkerTrack(layout, d["times_s"], d["angles_deg"], d["positions_m"])
        return MarkerTrack.static(layout, d["position_m"], d.get("angles_deg", (0.0, 0.0, 0.0)))
    except FormatError:
        raise
    except KeyError as error:
        raise FormatError(path, f"{where}.{error.args[0]}", "missing") from None
    except (TypeError, ValueError, IndexError, GlintError) as error:
        raise FormatError(path, where, f"bad marker ({error.__class__.__name__}: {error})") from None


def _beside(file: str, scene_path) -> str | Path:
    """A marker ``file`` named in a scene: a bundled name as it is, a relative path read from the
    scene file's folder."""
    if not isinstance(file, str):
        raise TypeError(f"file must be a path string, got {file!r}")
    if is_bundled(file) or scene_path is None or Path(file).is_absolute():
        return file
    return Path(scene_path).parent / file
