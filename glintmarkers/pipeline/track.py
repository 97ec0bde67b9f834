"""Tracking identified markers between detections: the paper's Lucas–Kanade step, verified.

Once a marker is identified, its glints are followed instead of detected again:

1. **Predict**: pyramidal Lucas–Kanade optical flow (``cv2.calcOpticalFlowPyrLK``) carries
   every tracked glint from the previous frame to this one, on a crop around the tracked
   glints only (never the whole frame), seeded with the pupil's displacement.
2. **Re-measure**: at each prediction the brightest pixel within ``search_radius`` cell
   spacings is the glint's peak, and the glint stage's own sub-pixel centre refinement
   (:func:`~glintmarkers.pipeline.glints.refine_centres`: Voronoi-clipped, background-subtracted
   centroid, Gaussian fit when clipped) measures it, as detection would.
3. **Re-associate by the grid**: each glint keeps its patch; a least-squares homography from the
   marker's cells to the re-measured glints must fit as well as identification demands
   (``max_error_blur`` / ``max_error_fraction`` of :class:`IdentifyParams`).
4. **Verify the reading**: every cell read as empty at identification and still readable must
   still be dark, no cell that was erased (outside the readable region) may have come into
   view, and the orientation anchor must still be a corner identification would try as the
   anchor (within ``anchor_ratio`` of the brightest). So the code read this frame is the code
   that was verified, on the same cells, in the same orientation.

Tracking gives up, and the detector runs the full detection on that very frame, after a blink
(no pupil), fast motion (the pupil moved more than ``max_pupil_shift`` radii), a lost glint
(no flow, no peak, too dim or too bright, outside the pupil), a glint off the grid, a bright
spot on an empty cell, a cell coming into view, an anchor no longer the brightest, or every
``redetect_frames`` frames (markers that came into view are found then). A glint is never re-acquired by tracking: a marker whose glint
was lost is identified afresh by detection, so identity is re-verified, never assumed.

Examples
--------
>>> tracker = Tracker(TrackParams())
>>> tracker.outcome  # nothing identified yet: the next frame is detected
'no markers'
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import ClassVar

import cv2
import numpy as np

from glintmarkers.glint_model import point_blur_sigma_px
from glintmarkers.layout import MarkerLayout, PatchRole, bit_cells, cell_centre
from glintmarkers.params import Params, setting
from glintmarkers.pipeline.glints import GlintParams, refine_centres, window_radius, windows_around
from glintmarkers.pipeline.identify import IdentifyParams, ReadableRegion
from glintmarkers.pipeline.results import Glint, Identification, Pupil


@dataclass(frozen=True)
class TrackParams(Params):
    """Settings of the tracking stage."""

    title: ClassVar[str] = "The tracking stage (`glintmarkers.pipeline.track`)."

    enabled: bool = setting(True, "", "Follow identified markers between detections; false detects every frame from scratch.")
    redetect_frames: int = setting(
        8,
        "frames",
        "Run the full detection at least this often even when every track holds, so markers that came into view are found.",
    )
    max_pupil_shift: float = setting(
        0.25,
        "pupil radii",
        "Fast motion: when the pupil moved more than this since the previous frame (a saccade), the frame is detected.",
    )
    flow_window: float = setting(
        1.0, "cell spacings", "Side of the Lucas–Kanade window around each glint (a glint and the dark pupil around it)."
    )
    min_flow_window: int = setting(7, "px", "Smallest Lucas–Kanade window, for markers seen very small.")
    flow_levels: int = setting(2, "", "Pyramid levels of the flow: motion up to about 2^levels windows is followed.")
    flow_iterations: int = setting(10, "", "Most Lucas–Kanade iterations per pyramid level.")
    flow_epsilon: float = setting(0.03, "px", "Lucas–Kanade stops iterating when a step moves the glint less than this.")
    search_radius: float = setting(
        0.3,
        "cell spacings",
        "A glint's peak is looked for this far around its predicted position (half a cell would reach the next cell's glint).",
    )
    min_brightness: float = setting(
        0.4, "", "A glint dimmer than this fraction of its brightness at identification is lost (it left the pupil or faded)."
    )
    max_brightness: float = setting(
        2.5, "", "A glint brighter than this many times its brightness at identification has merged with another spot: lost."
    )
    empty_cell: float = setting(
        0.3,
        "",
        "A spot on a cell read as empty, brighter than this fraction of the marker's dimmest glint, is a new glint: the marker is identified again.",
    )


@dataclass(frozen=True, eq=False)
class Track:
    """One identified marker being followed.

    ``glints`` are its glints in the order of ``patch_indices``, on the cells ``cells`` (row,
    col). ``empty_cells`` were read as empty at identification and ``erased_cells`` were outside
    the readable region; neither is followed, both are checked, at ``empty_px`` / ``erased_px``
    (where the last homography put them). ``reference`` is each glint's brightness when the
    marker was identified, in frame ``identified_frame``. ``anchor`` and ``corners`` index the
    orientation anchor's and the four corners' glints in ``glints``. ``homography`` maps
    marker-frame millimetres to pixels, as :class:`Identification`'s; ``pitch_mm`` is the
    layout's pitch, which takes it to and from the cell units of the grid fits. ``cell_units``,
    ``empty_units`` and ``erased_units`` are those cells' centres in cell units (unit pitch),
    computed once per track: every followed frame fits and projects them.
    """

    layout_id: int
    layout_name: str
    grid: int
    patch_indices: tuple[int, ...]
    cells: tuple[tuple[int, int], ...]
    empty_cells: tuple[tuple[int, int], ...]
    erased_cells: tuple[tuple[int, int], ...]
    erasures: tuple[int, ...]
    glints: tuple[Glint, ...]
    reference: tuple[float, ...]
    spacing_px: float
    homography: tuple[tuple[float, ...], ...]
    identified_frame: int
    empty_px: np.ndarray
    erased_px: np.ndarray
    anchor: int
    corners: tuple[int, ...]
    cell_units: np.ndarray
    empty_units: np.ndarray
    erased_units: np.ndarray
    pitch_mm: float = 1.0


@dataclass(frozen=True)
class Tracked:
    """What tracking found in one frame, in the shape identification gives the pose stage.

    ``glints`` are the re-measured glints of every track; each identification's
    ``glint_indices`` point into them. ``unread`` are the centroids of the clusters the last
    detection could not identify, moved with the tracked glints: the gaze stage must still see
    that the wearer may be looking at something unidentified.
    """

    glints: tuple[Glint, ...]
    identifications: tuple[Identification, ...]
    unread: tuple[tuple[float, float], ...] = ()


class Tracker:
    """Follows a stream's identified markers from frame to frame (one per stream, like the detector)."""

    def __init__(
        self, params: TrackParams, glint_params: GlintParams | None = None, identify_params: IdentifyParams | None = None
    ):
        self.params = params
        self.glint_params = glint_params or GlintParams()
        self.identify_params = identify_params or IdentifyParams()
        self._tracks: tuple[Track, ...] = ()
        self._followed: _Followed | None = None
        self._last_follow: _Follow | None = None
        self._previous: tuple[np.ndarray, tuple[int, int, int, int]] | None = None
        self._pupil: Pupil | None = None
        self._shape: tuple[int, ...] = ()
        self._unread = np.empty((0, 2))
        self._detected_frame = 0
        self._refresh = False
        #: The camera's point blur σ (px), the unit of identification's residual limit
        #: (``IdentifyParams.max_error_blur``); the detector sets it from the optics.
        self.blur_sigma_px = point_blur_sigma_px()
        #: Why the last :meth:`follow` tracked or gave up: ``"tracked"`` or the reason detection ran.
        self.outcome = "no markers"

    def reset(self, reason: str = "no markers") -> None:
        """Forget every track (a blink, a new stream): the next frame is detected."""
        self._tracks, self._followed, self._previous, self._pupil = (), None, None, None
        self._last_follow = None
        self.outcome = reason

    @property
    def tracks(self) -> tuple[Track, ...]:
        return self._tracks

    def follow(self, grey: np.ndarray, pupil: Pupil, frame: int) -> Tracked | None:
        """The tracked markers in this frame, or ``None`` when the frame must be detected (see :attr:`outcome`)."""
        self._last_follow = None
        self.outcome = self._why_not(pupil, frame)
        if not self.outcome and grey.shape != self._shape:
            self.outcome = "new frame size"
        if self.outcome:
            return None
        predicted = self._predict(grey, pupil)
        if predicted is None:
            self.outcome = "lost glint (no flow)"
            return None
        measured = self._remeasure(grey, pupil, predicted)
        if isinstance(measured, str):
            self.outcome = measured
            return None
        self.outcome = "tracked"
        self._unread = self._unread + np.mean(predicted - self._followed.points, axis=0)  # moved as the glints moved
        tracked = Tracked(measured.tracked.glints, measured.tracked.identifications, tuple(map(tuple, self._unread.tolist())))
        self._last_follow = _Follow(tracked, measured.pixels, measured.homographies, measured.spacing)
        return tracked

    def _why_not(self, pupil: Pupil, frame: int) -> str:
        if not self._tracks or self._previous is None or self._pupil is None:
            return "no markers"
        if self._refresh:
            return "a track ended"
        if frame - self._detected_frame >= self.params.redetect_frames:
            return "refresh"
        if pupil.ellipse is None or pupil.blink:
            return "blink"
        before = self._pupil.ellipse
        if math.dist(pupil.centre, before.centre) > self.params.max_pupil_shift * before.major / 2.0:
            return "fast motion"
        return ""

    def update(
        self,
        grey: np.ndarray,
        pupil: Pupil,
        frame: int,
        glints: Sequence[Glint],
        kept: Sequence[Identification],
        layouts: dict[int, MarkerLayout],
        *,
        detected: bool,
        lost: bool = False,
        unread: Sequence[tuple[float, float]] = (),
    ) -> None:
        """Start or continue the tracks of the markers the frame reported.

        ``kept`` are the identifications whose markers were reported (their pose passed);
        ``detected`` says whether they came from detection (new tracks, references and
        counter) or from :meth:`follow`; ``lost`` that a followed marker was not reported
        (its pose failed), which sends the next frame to detection; ``unread`` (after a
        detection) the centroids of the clusters it could not identify.
        """
        if pupil.blink or pupil.ellipse is None:
            self.reset("blink")
            return
        follow = self._last_follow
        if not detected and follow is not None and _same_readings(kept, follow.tracked.identifications):
            self._move_tracks(follow)  # every track followed and reported: moved from the follow's own arrays
        else:
            self._start_tracks(frame, glints, kept, layouts, detected)
        self._last_follow = None
        self._previous = self._keep(grey) if self._tracks else None
        self._pupil, self._shape = pupil, grey.shape
        if detected:
            self._detected_frame = frame
            self._unread = np.array(unread, float).reshape(-1, 2)
        self._refresh = lost and not detected

    def _move_tracks(self, follow: _Follow) -> None:
        """Every track moved to where the last :meth:`follow` re-measured it (the same glints in the same order)."""
        f, glints = self._followed, follow.tracked.glints
        cells_px = _apply_owned(follow.homographies * f.cell_scale, f.cell_units, f.cell_owner)  # erased, then empty
        erased, empty = cells_px[: f.erased_count], cells_px[f.erased_count :]
        starts, empty_starts, erased_starts = f.starts.tolist(), f.empty_starts.tolist(), f.erased_starts.tolist()
        self._tracks = tuple(
            _replaced(
                track,
                glints=glints[starts[i] : starts[i + 1]],
                spacing_px=ident.spacing_px,
                homography=ident.homography,
                empty_px=empty[empty_starts[i] : empty_starts[i + 1]],
                erased_px=erased[erased_starts[i] : erased_starts[i + 1]],
            )
            for i, (track, ident) in enumerate(zip(self._tracks, follow.tracked.identifications))
        )
        window = _windows(glints, f.sigma, self.blur_sigma_px)
        self._followed = _replaced(f, points=follow.pixels, spacing=follow.spacing, window=window, cells_px=cells_px)

    def _start_tracks(
        self,
        frame: int,
        glints: Sequence[Glint],
        kept: Sequence[Identification],
        layouts: dict[int, MarkerLayout],
        detected: bool,
    ) -> None:
        """The tracks of ``kept``: new ones from a detection, or the followed ones that were reported."""
        previous = {t.layout_id: t for t in self._tracks}
        tracks = []
        for ident in kept:
            before = None if detected else previous.get(ident.layout_id)
            tracks.append(
                _track(ident, glints, layouts[ident.layout_id], frame) if before is None else _moved(before, ident, glints)
            )
        self._tracks = tuple(tracks)
        self._followed = _Followed.of(self._tracks, self.blur_sigma_px) if tracks else None

    def _window(self) -> int:
        """The Lucas–Kanade window (odd, px) for the tracks' smallest cell spacing."""
        spacing = float(self._followed.spacing.min())
        return max(self.params.min_flow_window, 2 * int(self.params.flow_window * spacing / 2) + 1)

    def _keep(self, grey: np.ndarray) -> tuple[np.ndarray, tuple[int, int, int, int]]:
        """A copy of the frame around the tracked glints, as far as the flow's pyramid reaches
        (the caller may reuse its frame buffer), and where it lies."""
        x0, y0, x1, y1 = box = _box(self._followed.points, self._reach(), grey.shape)
        return grey[y0:y1, x0:x1].copy(), box

    def _reach(self) -> int:
        """How far (px) the Lucas–Kanade pyramid reads around a glint: its window at the coarsest level."""
        return self._window() * 2**self.params.flow_levels

    # ---- 1. predict -------------------------------------------------------------------------
    def _predict(self, grey: np.ndarray, pupil: Pupil) -> np.ndarray | None:
        """Every tracked glint's position in ``grey`` by pyramidal LK from the previous frame, ``(n, 2)``.

        The previous frame's crop around its glints is compared with a crop of this frame of
        the same size moved by the pupil's displacement (kept inside the frame), where the
        flow starts: each crop holds the pyramid's reach around its own points.
        """
        params = self.params
        previous, (x0, y0, x1, y1) = self._previous
        h, w = grey.shape
        shift = np.subtract(pupil.centre, self._pupil.centre)
        nx0 = min(max(x0 + round(float(shift[0])), 0), w - (x1 - x0))
        ny0 = min(max(y0 + round(float(shift[1])), 0), h - (y1 - y0))
        origin, moved = np.array([x0, y0], np.float32), np.array([nx0, ny0], np.float32)
        before = self._followed.points.astype(np.float32)
        guess = np.clip(before + shift.astype(np.float32) - moved, 0, [x1 - x0 - 1, y1 - y0 - 1]).astype(np.float32)
        window = self._window()
        after, status, _ = cv2.calcOpticalFlowPyrLK(
            previous,
            grey[ny0 : ny0 + y1 - y0, nx0 : nx0 + x1 - x0],
            (before - origin).reshape(-1, 1, 2),
            guess.reshape(-1, 1, 2),
            winSize=(window, window),
            maxLevel=params.flow_levels,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, params.flow_iterations, params.flow_epsilon),
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )
        if after is None or not status.all():
            return None
        return after.reshape(-1, 2) + moved

    # ---- 2–4. re-measure, re-associate, verify ----------------------------------------------
    def _remeasure(self, grey: np.ndarray, pupil: Pupil, predicted: np.ndarray) -> _Follow | str:
        """Steps 2–4 for every track at once: one refinement, one check, one batch of grid fits."""
        params, f = self.params, self._followed
        shift = np.add.reduceat(predicted - f.points, f.starts[:-1], axis=0) / f.counts[:, None]  # each marker's mean flow
        cell_owner = f.cell_owner
        cells = f.cells_px + shift[cell_owner]
        if len(cells):  # one look at every followed cell: erased ones must stay out of view, empty ones are checked
            in_view = ReadableRegion.of_pupil(grey, pupil).contains(cells, _READ_RADIUS * f.spacing[cell_owner])
            if in_view[: f.erased_count].any():
                return "a cell came into view"
            in_view[: f.erased_count] = False
            empty, empty_owner = cells[in_view], cell_owner[in_view]
        else:
            empty, empty_owner = cells, cell_owner
        radius = params.search_radius * f.spacing
        reach = radius[f.owner]
        crop = _Crop.around(grey, np.vstack([predicted, empty]), float(radius.max()), float(f.window.max()), float(f.sigma.max()))
        if crop is None:
            return "lost glint (outside the frame)"
        glints, contrast = crop.glints(predicted, reach, f.window, f.sigma, self.glint_params, pupil.pupil_level)
        measured = np.array([(g.x, g.y, g.brightness) for g in glints])
        pixels, brightness = measured[:, :2], measured[:, 2]
        if np.any(np.hypot(*(pixels - predicted).T) > reach):
            return "lost glint (no peak)"
        if np.any(pupil.ellipse.normalised_radius(pixels) >= self.glint_params.inside):
            return "lost glint (left the pupil)"
        ratio = brightness / f.reference
        if np.any(ratio < params.min_brightness) or np.any(ratio > params.max_brightness):
            return "lost glint (brightness)"
        if np.any(
            brightness[f.anchors] * self.identify_params.anchor_ratio
            < np.maximum.reduceat(brightness[f.corners], f.corner_starts)
        ):
            return "anchor no longer the brightest corner"
        if len(empty):
            spots = crop.spot_contrast(empty, radius[empty_owner], pupil.pupil_level)
            dimmest = np.minimum.reduceat(contrast, f.starts[:-1])
            if np.any(spots > params.empty_cell * dimmest[empty_owner]):
                return "new glint on an empty cell"
        fits = self._on_grid(pixels)
        if fits is None:
            return "glint off the grid"
        homographies = np.stack([H for H, _, _ in fits]) * f.mm_scale  # columns scaled: H @ diag(1/pitch, 1/pitch, 1)
        identifications = tuple(
            _identification(t, H, error, spacing, range(f.starts[i], f.starts[i + 1]))
            for i, (t, H, (_, error, spacing)) in enumerate(zip(self._tracks, homographies.tolist(), fits))
        )
        spacing = np.array([spacing for _, _, spacing in fits])
        return _Follow(Tracked(tuple(glints), identifications), np.ascontiguousarray(pixels), homographies, spacing)

    def _on_grid(self, pixels: np.ndarray) -> list[tuple[np.ndarray, float, float]] | None:
        """Each track's least-squares homography, RMS residual and spacing, if every residual is
        within identification's limit; ``None`` when a glint is off its marker's grid."""
        fits = _grid_fits(self._followed, pixels)
        limit = self.identify_params
        for H, error, spacing in fits:
            if H is None or error > max(limit.max_error_blur * self.blur_sigma_px, limit.max_error_fraction * spacing):
                return None
        return fits


#: Radius (cell spacings) of the ring whose darkness makes a cell readable: identification's.
_READ_RADIUS = 0.4


@dataclass(frozen=True, eq=False)
class _Followed:
    """The tracks of one frame as flat arrays, built once per frame for the next one's follow.

    Glint arrays run over every track's glints in order (``starts`` delimits them, ``owner``
    is each glint's track); ``window`` is each glint's refinement radius; ``anchors`` and
    ``corners`` index the anchor's and the corners' glints (``corner_starts`` delimits each
    track's corners); ``cells_px`` are the checked cells, every track's erased ones
    (``erased_count`` of them) then every track's empty ones, and ``cell_owner`` their tracks.
    The grid fits of all tracks run as one batch padded to the most glints:
    ``fit_cells`` (cell units), ``fit_glints`` (indices) and ``fit_mask`` (which are real) per
    track, with each track's grid corners ``fit_corners`` (cell units) and ``grids``; ``fit_source``
    is the fits' source side, the same every frame. ``cell_units`` are the checked cells in cell
    units, as ``(x, y, 1)`` columns in ``cells_px``' order; ``erased_starts`` and
    ``empty_starts`` delimit each track's erased and empty cells among them; ``mm_scale`` and
    ``cell_scale`` take each track's homography from cell units to millimetres and back
    (``(m, 1, 3)`` column scales). A followed frame moves every track with them in one pass.
    """

    points: np.ndarray
    counts: np.ndarray
    starts: np.ndarray
    owner: np.ndarray
    spacing: np.ndarray
    sigma: np.ndarray
    window: np.ndarray
    reference: np.ndarray
    anchors: np.ndarray
    corners: np.ndarray
    corner_starts: np.ndarray
    cells_px: np.ndarray
    cell_owner: np.ndarray
    erased_count: int
    fit_cells: np.ndarray
    fit_glints: np.ndarray
    fit_mask: np.ndarray
    fit_corners: np.ndarray
    grids: np.ndarray
    fit_source: _DltSource
    cell_units: np.ndarray
    erased_starts: np.ndarray
    empty_starts: np.ndarray
    mm_scale: np.ndarray
    cell_scale: np.ndarray

    @classmethod
    def of(cls, tracks: Sequence[Track], blur_sigma_px: float) -> _Followed:
        glints = [g for t in tracks for g in t.glints]
        counts = np.array([len(t.glints) for t in tracks])
        starts = np.concatenate([[0], np.cumsum(counts)])
        sigma = np.array([g.scale for g in glints], np.float32)
        corners = [starts[i] + np.array(t.corners, int) for i, t in enumerate(tracks)]
        widest = int(counts.max())
        fit_mask = np.arange(widest)[None] < counts[:, None]
        fit_cells = np.zeros((len(tracks), widest, 2))
        fit_cells[fit_mask] = np.vstack([t.cell_units for t in tracks])
        fit_glints = np.where(fit_mask, starts[:-1, None] + np.arange(widest)[None], 0)
        grids = np.array([t.grid for t in tracks])
        cells_px, cell_owner = _cells_of(tracks)
        return cls(
            points=np.array([g.xy for g in glints], float),
            counts=counts,
            starts=starts,
            owner=np.repeat(np.arange(len(tracks)), counts),
            spacing=np.array([t.spacing_px for t in tracks]),
            sigma=sigma,
            window=_windows(glints, sigma, blur_sigma_px),
            reference=np.concatenate([t.reference for t in tracks]),
            anchors=np.array([starts[i] + t.anchor for i, t in enumerate(tracks)]),
            corners=np.concatenate(corners),
            corner_starts=np.concatenate([[0], np.cumsum([len(c) for c in corners])[:-1]]).astype(int),
            cells_px=cells_px,
            cell_owner=cell_owner,
            erased_count=sum(len(t.erased_px) for t in tracks),
            fit_cells=fit_cells,
            fit_glints=fit_glints,
            fit_mask=fit_mask,
            fit_corners=np.stack([_unit_cells(g, [(0, 0), (0, g - 1), (g - 1, g - 1), (g - 1, 0)]) for g in grids]),
            grids=grids,
            fit_source=_DltSource.of(fit_cells, fit_mask.astype(float)),
            cell_units=_homogeneous(np.vstack([t.erased_units for t in tracks] + [t.empty_units for t in tracks])),
            erased_starts=_starts([len(t.erased_units) for t in tracks]),
            empty_starts=_starts([len(t.empty_units) for t in tracks]),
            mm_scale=np.array([[[1.0 / t.pitch_mm, 1.0 / t.pitch_mm, 1.0]] for t in tracks]),
            cell_scale=np.array([[[t.pitch_mm, t.pitch_mm, 1.0]] for t in tracks]),
        )


@dataclass(frozen=True, eq=False)
class _Follow:
    """One successful :meth:`Tracker.follow`: what it reported, and the arrays it measured them
    with, which move the tracks if every marker is reported (``pixels``, ``(n, 2)``; each track's
    ``homographies`` from millimetres, ``(m, 3, 3)``, and ``spacing``, ``(m,)``)."""

    tracked: Tracked
    pixels: np.ndarray
    homographies: np.ndarray
    spacing: np.ndarray


def _starts(counts: Sequence[int]) -> np.ndarray:
    """Where each of consecutive runs of ``counts`` items starts, and the end: ``(len(counts) + 1,)``."""
    return np.concatenate([[0], np.cumsum(counts)]).astype(int)


def _same_readings(kept: Sequence[Identification], followed: Sequence[Identification]) -> bool:
    """Whether ``kept`` are ``followed`` themselves, all of them in order (every followed marker reported)."""
    return len(kept) == len(followed) and all(a is b for a, b in zip(kept, followed))


def _replaced(record, **changes):
    """:func:`dataclasses.replace` for the tracker's frozen records, which have no ``__post_init__``:
    a copy of ``record`` with ``changes``, without re-running ``__init__`` over every field."""
    copy = object.__new__(type(record))
    copy.__dict__.update(record.__dict__)
    copy.__dict__.update(changes)
    return copy


def _homogeneous(points: np.ndarray) -> np.ndarray:
    """``(n, 2)`` points as ``(n, 3, 1)`` columns ``(x, y, 1)``."""
    points = np.asarray(points, float).reshape(-1, 2)
    return np.concatenate([points, np.ones((len(points), 1))], axis=1)[:, :, None]


def _apply_owned(H: np.ndarray, points: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """``points`` (``(n, 3, 1)`` columns, :func:`_homogeneous`) each through its owner's homography among ``H`` (m, 3, 3)."""
    p = (H[owner] @ points)[:, :, 0]
    return p[:, :2] / p[:, 2:]


def _cells_of(tracks: Sequence[Track]) -> tuple[np.ndarray, np.ndarray]:
    """Every track's erased cells, then every track's empty cells, in the image, and the track of each."""
    parts = [t.erased_px for t in tracks] + [t.empty_px for t in tracks]
    owner = np.repeat(np.tile(np.arange(len(tracks)), 2), [len(p) for p in parts]).astype(int)
    return np.vstack(parts).reshape(-1, 2), owner


def _identification(track: Track, H: list[list[float]], error: float, spacing: float, indices: range) -> Identification:
    """The reading of a followed marker: the track's cells and code, ``H`` its homography from millimetres."""
    return Identification(
        layout_id=track.layout_id,
        layout_name=track.layout_name,
        glint_indices=tuple(indices),
        patch_indices=track.patch_indices,
        outliers=(),
        erasures=track.erasures,
        homography=tuple(map(tuple, H)),
        error_px=error,
        spacing_px=spacing,
    )


def _grid_fits(followed: _Followed, pixels: np.ndarray) -> list[tuple[np.ndarray | None, float, float]]:
    """For each track: the homography from its cells to its glints (``pixels``), the RMS residual
    and the cell spacing it implies (``None``, ∞, 0 with fewer than four glints); one batch."""
    f = followed
    src, dst, mask = f.fit_cells, pixels[f.fit_glints], f.fit_mask
    H, ok = _dlt_to(f.fit_source, dst)
    count = f.fit_source.count
    residual = np.sqrt(np.sum(np.where(mask, np.sum((_apply_many(H, src) - dst) ** 2, axis=2), 0.0), axis=1) / count)
    px = _apply_many(H, f.fit_corners)
    sides = px[:, [1, 2, 3, 0]] - px  # the grid's four sides
    spacing = np.mean(np.sqrt(np.sum(sides * sides, axis=2)), axis=1) / (f.grids - 1)
    return [
        (H[i] if ok[i] else None, float(residual[i]), float(spacing[i])) if count[i] >= 4 else (None, math.inf, 0.0)
        for i in range(len(count))
    ]


def fit_homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray | None:
    """The least-squares homography taking ``src`` to ``dst`` (``(n, 2)``, n ≥ 4): normalised DLT.

    Both point sets are centred and scaled to unit RMS radius (Hartley), the 2n × 9 system solved
    by SVD: a tenth of ``cv2.findHomography``'s cost for a marker's handful of glints, and the same
    fit to within its refinement for the small residuals of a marker on its grid. ``None`` for a
    degenerate set (fewer than four points, collinear points).

    Examples
    --------
    >>> src = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], float)
    >>> H = np.array([[20.0, 1.0, 100.0], [0.5, 18.0, 50.0], [1e-3, 2e-3, 1.0]])
    >>> bool(np.allclose(fit_homography(src, _apply(H, src)), H))
    True
    """
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    if len(src) < 4:
        return None
    H, ok = _dlt(src[None], dst[None])
    return H[0] if ok[0] else None


def _dlt(src: np.ndarray, dst: np.ndarray, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Normalised DLT for ``m`` sets of ``n`` points, ``(m, n, 2)``: ``(m, 3, 3)`` homographies
    (scaled to ``H[2, 2] = 1``) and which of them are well defined (not from collinear points).

    ``mask`` ``(m, n)`` marks the real points of sets padded to one length: the others are
    left out of the normalisation and give zero rows, which leave the solution unchanged.
    """
    weight = np.ones(src.shape[:2]) if mask is None else mask.astype(float)
    return _dlt_to(_DltSource.of(src, weight), dst)


@dataclass(frozen=True, eq=False)
class _DltSource:
    """The source side of a batch of DLT systems, which a tracked marker's cells fix: the
    similarities ``T`` that normalise each set, its normalised points as ``(x, y, 1)`` rows
    (zero where padded), the real points' ``weight`` (1 or 0), ``(m, n)``, and their ``count``;
    ``rows`` are the systems' ``(m, 2n, 9)`` rows with the source's columns filled (the last three,
    which the destination sets, are zero)."""

    T: np.ndarray
    xy1: np.ndarray
    weight: np.ndarray
    count: np.ndarray
    rows: np.ndarray

    @classmethod
    def of(cls, src: np.ndarray, weight: np.ndarray) -> _DltSource:
        count = weight.sum(axis=1)
        T = _normalisers(src, weight, count)
        a = _apply_many(T, src)
        m, n, _ = a.shape
        xy1 = np.concatenate([a, np.ones((m, n, 1))], axis=2) * weight[..., None]
        rows = np.zeros((m, 2 * n, 9))
        rows[:, :n, :3] = rows[:, n:, 3:6] = xy1
        return cls(T, xy1, weight, count, rows)


def _dlt_to(source: _DltSource, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_dlt` from a prepared source side to the points ``dst`` ``(m, n, 2)``."""
    xy1, weight = source.xy1, source.weight
    Td = _normalisers(dst, weight, source.count)
    b = _apply_many(Td, dst)
    n = xy1.shape[1]
    rows = source.rows.copy()
    np.multiply(-b[..., :1], xy1, out=rows[:, :n, 6:])
    np.multiply(-b[..., 1:], xy1, out=rows[:, n:, 6:])
    _, singular, vt = np.linalg.svd(rows)
    H = _similarity_inverse(Td) @ vt[:, -1].reshape(len(xy1), 3, 3) @ source.T
    scale = H[:, 2, 2]
    ok = (singular[:, -2] > 1e-9 * singular[:, 0]) & (np.abs(scale) > 1e-12)  # collinear points: many solutions
    return H / np.where(ok, scale, 1.0)[:, None, None], ok


def _normalisers(points: np.ndarray, weight: np.ndarray, count: np.ndarray) -> np.ndarray:
    """For ``(m, n, 2)`` point sets, the ``(m, 3, 3)`` similarities that centre each and scale it
    to RMS radius √2, over the points of weight 1 (``(m, n)``, 1 or 0; ``count`` per set)."""
    mean = np.sum(points * weight[..., None], axis=1) / count[:, None]
    rms = np.sqrt(np.sum(np.sum((points - mean[:, None]) ** 2, axis=2) * weight, axis=1) / count)
    scale = math.sqrt(2.0) / np.maximum(rms, 1e-12)
    T = np.zeros((len(points), 3, 3))
    T[:, 0, 0] = T[:, 1, 1] = scale
    T[:, :2, 2] = -scale[:, None] * mean
    T[:, 2, 2] = 1.0
    return T


def _similarity_inverse(T: np.ndarray) -> np.ndarray:
    """The inverses of ``(m, 3, 3)`` similarities ``[[s, 0, tx], [0, s, ty], [0, 0, 1]]`` (:func:`_normalisers`')."""
    inverse = np.zeros_like(T)
    scale = 1.0 / T[:, 0, 0]
    inverse[:, 0, 0] = inverse[:, 1, 1] = scale
    inverse[:, :2, 2] = -T[:, :2, 2] * scale[:, None]
    inverse[:, 2, 2] = 1.0
    return inverse


def _apply_many(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``(m, n, 2)`` points through ``(m, 3, 3)`` homographies."""
    p = points @ np.swapaxes(H[:, :, :2], 1, 2) + H[:, None, :, 2]
    return p[..., :2] / p[..., 2:]


def _apply(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``points`` (n, 2) through the homography ``H``."""
    p = points @ H[:, :2].T + H[:, 2]
    return p[:, :2] / p[:, 2:]


def _track(ident: Identification, glints: Sequence[Glint], layout: MarkerLayout, frame: int) -> Track:
    """A new track from a detection's identification."""
    patches = layout.patches()
    cells = tuple((patches[i].row, patches[i].col) for i in ident.patch_indices)
    bits = bit_cells(layout.grid)
    erased = tuple(bits[b] for b in ident.erasures)
    every = {(r, c) for r in range(layout.grid) for c in range(layout.grid)}
    empty = tuple(sorted(every - set(cells) - set(erased)))
    own = tuple(glints[i] for i in ident.glint_indices)
    H = _cell_units(ident.homography, layout.pitch)
    units = {name: _unit_cells(layout.grid, c) for name, c in (("cells", cells), ("empty", empty), ("erased", erased))}
    return Track(
        layout_id=ident.layout_id,
        layout_name=ident.layout_name,
        grid=layout.grid,
        patch_indices=ident.patch_indices,
        cells=cells,
        empty_cells=empty,
        erased_cells=erased,
        erasures=ident.erasures,
        glints=own,
        reference=tuple(g.brightness for g in own),
        spacing_px=ident.spacing_px,
        homography=ident.homography,
        identified_frame=frame,
        empty_px=_apply(H, units["empty"]),
        erased_px=_apply(H, units["erased"]),
        anchor=next(k for k, i in enumerate(ident.patch_indices) if patches[i].role is PatchRole.ANCHOR),
        corners=tuple(k for k, i in enumerate(ident.patch_indices) if patches[i].role is not PatchRole.BIT),
        cell_units=units["cells"],
        empty_units=units["empty"],
        erased_units=units["erased"],
        pitch_mm=layout.pitch,
    )


def _moved(track: Track, ident: Identification, glints: Sequence[Glint]) -> Track:
    """The track after a followed frame: its glints, homography and cells where they are now."""
    H = _cell_units(ident.homography, track.pitch_mm)
    return replace(
        track,
        glints=tuple(glints[i] for i in ident.glint_indices),
        spacing_px=ident.spacing_px,
        homography=ident.homography,
        empty_px=_apply(H, track.empty_units),
        erased_px=_apply(H, track.erased_units),
    )


def _windows(glints: Sequence[Glint], sigma: np.ndarray, blur_sigma_px: float) -> np.ndarray:
    """Each tracked glint's refinement window, as detection sized it (a clipped glint's plateau
    taken as the disc of its half-maximum area)."""
    plateau = np.array([math.sqrt(g.area / math.pi) if g.saturated else 0.0 for g in glints])
    return window_radius(sigma, plateau, blur_sigma_px)


def _cell_units(homography_mm: Sequence[Sequence[float]], pitch_mm: float) -> np.ndarray:
    """A marker-frame-millimetre homography as the cell-unit one (unit pitch) the grid fits use."""
    return np.asarray(homography_mm, float) @ np.diag([pitch_mm, pitch_mm, 1.0])


def _unit_cells(grid: int, cells: Sequence[tuple[int, int]]) -> np.ndarray:
    """Cell centres in cell units (unit pitch), the frame identification's homographies use."""
    rows = np.array([r for r, _ in cells], float)
    cols = np.array([c for _, c in cells], float)
    return np.column_stack(cell_centre(grid, 1.0, rows, cols)).astype(np.float64)


def _box(points: np.ndarray, margin: float, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    h, w = shape
    x0, y0 = np.floor(points.min(axis=0) - margin).astype(int)
    x1, y1 = np.ceil(points.max(axis=0) + margin).astype(int) + 1
    return max(0, x0), max(0, y0), min(w, x1), min(h, y1)


@dataclass(frozen=True, eq=False)
class _Crop:
    """The part of the frame around the tracked glints, as floats, with its box-smoothed copy."""

    patch: np.ndarray
    smooth: np.ndarray
    origin: np.ndarray

    @classmethod
    def around(cls, grey: np.ndarray, points: np.ndarray, radius: float, window: float, sigma: float) -> _Crop | None:
        """The crop holding every search window (``radius``) and its refinement window and annulus
        (radius ``window``; ``None`` off the frame); ``sigma`` is the largest glint's DoG scale."""
        half = int(math.ceil(math.sqrt(2.0) * window))  # the refinement's half-width (glints.refine_centres)
        x0, y0, x1, y1 = _box(points, math.ceil(radius) + 2 * half + 1, grey.shape)
        if x1 - x0 < 2 * half + 1 or y1 - y0 < 2 * half + 1:
            return None
        patch = grey[y0:y1, x0:x1].astype(np.float32)
        size = 2 * int(math.ceil(sigma)) + 1  # a glint's core: noise averaged, the spot kept
        return cls(patch, cv2.blur(patch, (size, size)), np.array([x0, y0], float))

    def brightest(self, image: np.ndarray, at: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The brightest pixel of ``image`` within ``radius`` of each point (crop coordinates) and its value
        (the first in row-major order on a tie)."""
        local = at - self.origin
        half = int(math.ceil(radius.max()))
        centre = np.round(local).astype(int)
        values, valid = windows_around(image, centre, half)
        offsets = np.arange(-half, half + 1)
        frac = local - centre  # exact: the pixel distances below are those from ``local``
        dx2, dy2 = (offsets - frac[:, :1]) ** 2, (offsets - frac[:, 1:]) ** 2  # (n, k) each
        near = dy2[:, :, None] + dx2[:, None, :] <= radius[:, None, None] ** 2
        if valid is not np.True_:  # a window reaching past the image
            near &= valid
        values = np.where(near, values, -np.inf).reshape(len(at), -1)
        best = values.argmax(axis=1)
        k = len(offsets)
        peaks = centre + np.column_stack([offsets[best % k], offsets[best // k]])
        return peaks, values[np.arange(len(at)), best]

    def glints(
        self,
        at: np.ndarray,
        radius: np.ndarray,
        window: np.ndarray,
        sigma: np.ndarray,
        params: GlintParams,
        background: float,
    ) -> tuple[list[Glint], np.ndarray]:
        """The glint nearest each prediction, refined by the glint stage in its ``window`` (frame
        coordinates), and each one's smoothed peak above ``background`` (what an empty cell's
        spot is compared with)."""
        peaks, _ = self.brightest(self.patch, at, radius)
        glints, _ = refine_centres(self.patch, peaks, window, sigma, params, origin=self.origin)
        return glints, self.smooth[peaks[:, 1], peaks[:, 0]] - background

    def spot_contrast(self, at: np.ndarray, radius: np.ndarray, background: float) -> np.ndarray:
        """The smoothed brightest value within each point's ``radius``, above ``background``."""
        _, values = self.brightest(self.smooth, at, radius)
        return values - background
