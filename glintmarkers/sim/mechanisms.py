"""Named scenarios that reproduce the detector's failure mechanisms and crowded scenes, with ground truth.

Each builder returns a :class:`Scenario`: a scene, the participant and rig it is seen through,
the render settings, the library to run with and the markers to score. They reproduce, on our
own renderer, what independently rendered recordings revealed:

- :func:`spurious_near_corner`, :func:`spurious_near_empty_cell` — a stray spot ¼–1 cell from a
  corner of a 15 cm 3×3 marker at 2 m, or from one of its empty cells: the marker drifts past a
  fixed spot so the offset sweeps ¼ → 1 cell in each diagonal quadrant (never within 0.4 cells
  of another cell, where a spot *is* a bit error). Mechanism 1: the spot became a hull corner.
- :func:`clipping_anchor` — the 4×4 board at 2 m on Study 1's robot arm, long-distance sheeting,
  five times the reference exposure and a softer lens (PSF σ 1.6 px): the 30 mm anchor clips to a
  plateau ≈ 13 px wide. Mechanism 2: the plateau gave two or three glints.
- :func:`lid_over_pupil` — Study 2's six markers at 2 m while the upper lid slowly descends across
  the pupil (the first half of the session open, the second half the lid crossing): markers
  below and above the lid edge. Mechanism 3: lid-edge maxima inside the pupil ellipse.
- :func:`marker_grid` — rows × columns of 15 cm markers at a given centre spacing and distance
  (six and twelve at 30 and 40 cm, thirty in view), optionally at another resolution.

Examples
--------
>>> scenario = spurious_near_empty_cell(seconds=1.0)
>>> scenario.name, scenario.target_ids, scenario.scene.frame_count
('spurious-empty', (9,), 15)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace

import numpy as np

from glintmarkers.bundled import open_library
from glintmarkers.errors import GlintError
from glintmarkers.frames import marker_points_in_head, rotation_from_angles
from glintmarkers.layout import cell_centre
from glintmarkers.library import LayoutLibrary
from glintmarkers.optics import Rig
from glintmarkers.sim.participants import Participant
from glintmarkers.sim.participants import participant as make_participant
from glintmarkers.sim.render import RenderSettings, render_frame
from glintmarkers.sim.scenarios import _jittered_gaze, study1, study2
from glintmarkers.sim.scene import BlinkProfile, MarkerTrack, Scene, SpuriousSource
from glintmarkers.sim.truth import FrameTruth, MarkerTruth


@dataclass(frozen=True, eq=False)
class Scenario:
    """A scene to render and score: through ``rig`` with ``settings``, run with ``library``, scoring ``target_ids``."""

    name: str
    description: str
    scene: Scene
    participant: Participant
    rig: Rig
    settings: RenderSettings
    library: LayoutLibrary
    target_ids: tuple[int, ...]
    seed: int = 0

    def frames(self, indices=None) -> Iterator[tuple[np.ndarray, FrameTruth]]:
        """Rendered ``(image, truth)`` of frames ``indices`` (default: all); frame i uses ``default_rng([seed, i])``."""
        for i in range(self.scene.frame_count) if indices is None else indices:
            t = self.scene.frame_time(i)
            yield render_frame(
                self.scene,
                self.rig,
                t,
                np.random.default_rng([self.seed, i]),
                appearance=self.participant.appearance,
                settings=self.settings,
                frame=i,
            )

    def at_resolution(self, width: int, height: int) -> Scenario:
        """The same scenario seen by the rig's camera scaled to ``width`` × ``height`` (intrinsics scaled)."""
        rig = self.rig.with_camera(self.rig.camera.scaled(width, height))
        return replace(self, rig=rig, name=f"{self.name}@{width}x{height}")


def fully_visible(marker: MarkerTruth, truth: FrameTruth | None = None, inside: float = 0.98) -> bool:
    """Every glint of the marker visible and over the pupil (the frames a marker can be read in).

    With the frame's ``truth``, also inside ``inside`` times the pupil ellipse: a glint on the
    pupil's rim straddles the iris, where no glint detector looks (the detector's default
    ``GlintParams.inside`` is 0.98).
    """
    seen = all(g.visible and g.over_pupil for g in marker.glints)
    if not seen or truth is None:
        return seen
    return bool(np.all(truth.pupil.ellipse.normalised_radius([g.pixel for g in marker.glints]) < inside))


def spot_over_pupil(truth: FrameTruth) -> bool:
    """Whether the frame's (first) spurious spot is drawn and lies inside the pupil ellipse."""
    if not truth.spurious or not truth.spurious[0].visible:
        return False
    return bool(truth.pupil.ellipse.normalised_radius([truth.spurious[0].pixel])[0] < 1.0)


# ---- mechanism 1: a spurious glint next to a marker ------------------------------------------------
#: The 3×3 marker the spurious-glint scenarios use: paper-3x3 id 9, bits 10010 (top-middle and
#: middle-right filled; the centre, middle-left and bottom-middle empty).
SPOT_MARKER_ID = 9
#: Strength of the spot (integrated, relative to the reference glint): about ⅔ of a corner's.
SPOT_STRENGTH = 2.0


def spurious_near_corner(participant: int = 0, *, seed: int = 0, seconds: float = 20.0) -> Scenario:
    """A stray spot ¼–1 cell from the bottom-left corner of a 3×3 marker at 2 m (inside and outside it)."""
    return _spurious_near("spurious-corner", (2, 0), participant, seed, seconds)


def spurious_near_empty_cell(participant: int = 0, *, seed: int = 0, seconds: float = 20.0) -> Scenario:
    """A stray spot ¼–1 cell from the empty centre cell of a 3×3 marker at 2 m."""
    return _spurious_near("spurious-empty", (1, 1), participant, seed, seconds)


def _spurious_near(name: str, cell: tuple[int, int], number: int, seed: int, seconds: float) -> Scenario:
    """The marker drifts in its plane past a fixed spot: in each of four segments the spot's offset
    from ``cell`` grows from ¼ to 1 cell along a diagonal (±20°), one quadrant per segment."""
    _check(name, seconds, seed)
    person = make_participant(number)
    library = open_library("paper-3x3")
    layout = library.get(SPOT_MARKER_ID)
    angles = (10.0, -5.0, 0.0)
    R = rotation_from_angles(*angles)
    base = np.array([0.0, 0.0, 2.0])
    anchor_mm = np.array(cell_centre(layout.grid, layout.pitch, *cell))
    spot = marker_points_in_head(anchor_mm[None], R, base)[0]
    times = np.linspace(0.0, seconds, int(round(seconds * 4)) + 1)
    segment = np.minimum((times / seconds * 4).astype(int), 3)
    progress = times / seconds * 4 - segment
    radius = 0.25 + 0.75 * np.clip(progress, 0.0, 1.0)
    theta = np.radians(45.0 + 90.0 * segment + 20.0 * np.sin(2.0 * math.pi * progress))
    offset_mm = layout.pitch * radius[:, None] * np.column_stack([np.cos(theta), np.sin(theta)])
    positions = np.array([spot - marker_points_in_head((anchor_mm + o)[None], R, np.zeros(3))[0] for o in offset_mm])
    track = MarkerTrack(layout, times, np.repeat(np.array(angles)[None], len(times), axis=0), positions)
    rng = np.random.default_rng([20267, number, seed])
    scene = Scene(
        markers=(track,),
        gaze=_jittered_gaze(rng, [base / np.linalg.norm(base)], [0.0], seconds),
        duration_s=float(seconds),
        blinks_s=person.blink_times(seconds, seed),
        spurious=(SpuriousSource("object", SPOT_STRENGTH, position_m=tuple(float(v) for v in spot)),),
        name=name,
    )
    where = "corner" if cell == (2, 0) else "empty centre cell"
    description = f"a spot ¼–1 cell from the {where} of paper-3x3 id {SPOT_MARKER_ID} at 2 m"
    return Scenario(name, description, scene, person, person.rig(0), RenderSettings(), library, (SPOT_MARKER_ID,), seed)


# ---- mechanism 2: a clipping anchor ------------------------------------------------------------------
#: Render settings of the clipping-anchor scenario: bright sheeting, long exposure, a softer lens.
CLIPPING = RenderSettings(sheeting="long-distance", glint_energy_ref=30000.0, psf_sigma_px=1.6)


def clipping_anchor(participant: int = 1, *, seed: int = 0, seconds: float = 20.0) -> Scenario:
    """Study 1's board at 2 m whose 30 mm anchor clips to a wide plateau (:data:`CLIPPING`)."""
    _check("clipping-anchor", seconds, seed)
    scene, person = study1(participant=participant, distance_m=2.0, seconds=seconds, seed=seed)
    library = open_library("paper-board-4x4")
    scene = replace(scene, name="clipping-anchor")
    description = "the 4×4 board at 2 m, long-distance sheeting, 5× exposure, PSF σ 1.6 px: its 30 mm anchor clips"
    return Scenario(
        "clipping-anchor", description, scene, person, person.rig(0), CLIPPING, library, (library.layouts[0].id,), seed
    )


# ---- mechanism 3: a lid across the pupil -------------------------------------------------------------
def lid_over_pupil(participant: int = 0, *, seed: int = 0, seconds: float = 20.0) -> Scenario:
    """Study 2's six markers while the upper lid descends across the pupil in the session's second half.

    One slow "blink" starting at 0 s whose closing takes 1.5 × the session: the lid reaches the
    pupil's top near the middle of the session and covers about half of it at the end.
    """
    _check("lid-over-pupil", seconds, seed)
    scene, person = study2(participant=participant, seed=seed, sweeps=1, fixation_s=seconds / 6.0)
    library = open_library("paper-3x3")
    centre = np.mean([track.pose_at(0.0).position_m for track in scene.markers], axis=0)
    rng = np.random.default_rng([20268, participant, seed])
    scene = replace(
        scene,
        gaze=_jittered_gaze(rng, [centre / np.linalg.norm(centre)], [0.0], seconds),
        blinks_s=(0.0,),
        blink_profile=BlinkProfile(close_s=1.5 * seconds, hold_s=0.0, open_s=1.0),
        trials=(),
        name="lid-over-pupil",
    )
    ids = tuple(track.layout.id for track in scene.markers)
    description = "six 3×3 markers at 2 m, the upper lid descending across the pupil"
    return Scenario("lid-over-pupil", description, scene, person, person.rig(0), RenderSettings(), library, ids, seed)


# ---- crowded scenes ----------------------------------------------------------------------------------
def marker_grid(
    rows: int,
    cols: int,
    spacing_m: float,
    *,
    distance_m: float = 2.0,
    participant: int = 0,
    seed: int = 0,
    seconds: float = 20.0,
    library: LayoutLibrary | None = None,
) -> Scenario:
    """``rows`` × ``cols`` markers of ``library`` (default ``paper-3x3``, ids 1, 2, ...) at ``spacing_m``
    centre to centre, ``distance_m`` ahead, facing the eye; gaze wanders over the grid with
    fixational jitter (a new fixation every 2 s)."""
    _check("marker-grid", seconds, seed)
    library = library or open_library("paper-3x3")
    layouts = [layout for layout in library if layout.id != 0][: rows * cols] if library.name == "paper-3x3" else list(library)
    if len(layouts) < rows * cols:
        raise GlintError(f"marker grid: {rows}×{cols} markers need {rows * cols} layouts, the library has {len(layouts)}")
    if not spacing_m > 0 or not distance_m > 0:
        raise GlintError("marker grid: spacing_m and distance_m must be positive")
    person = make_participant(participant)
    tracks, centres = [], []
    for k, layout in enumerate(layouts[: rows * cols]):
        r, c = divmod(k, cols)
        position = np.array([(c - (cols - 1) / 2.0) * spacing_m, (r - (rows - 1) / 2.0) * spacing_m, distance_m])
        tracks.append(MarkerTrack.static(layout, position))
        centres.append(position)
    rng = np.random.default_rng([20269, participant, seed, rows, cols])
    starts = np.arange(0.0, seconds, 2.0)
    targets = [centres[int(i)] for i in rng.integers(0, len(centres), len(starts))]
    scene = Scene(
        markers=tuple(tracks),
        gaze=_jittered_gaze(rng, [t / np.linalg.norm(t) for t in targets], starts, seconds),
        duration_s=float(seconds),
        blinks_s=person.blink_times(seconds, seed),
        name=f"grid-{rows}x{cols}-{round(spacing_m * 100)}cm",
    )
    ids = tuple(layout.id for layout in layouts[: rows * cols])
    description = f"{rows}×{cols} markers of {library.name or 'a library'} at {spacing_m * 100:g} cm spacing, {distance_m:g} m"
    return Scenario(scene.name, description, scene, person, person.rig(0), RenderSettings(), library, ids, seed)


def _check(name: str, seconds: float, seed: int) -> None:
    if not seconds > 0:
        raise GlintError(f"{name}: seconds must be positive, got {seconds}")
    if seed < 0:
        raise GlintError(f"{name}: seed must be ≥ 0, got {seed}")


#: The mechanism scenarios by name (``benchmarks/bench_identify.py mechanisms``).
MECHANISMS: dict[str, Callable[..., Scenario]] = {
    "spurious-corner": spurious_near_corner,
    "spurious-empty": spurious_near_empty_cell,
    "clipping-anchor": clipping_anchor,
    "lid-over-pupil": lid_over_pupil,
}
