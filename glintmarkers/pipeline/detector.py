"""The detector: wires the stages and keeps one stream's state.

``Detector(library, camera, calibration).process(frame, t)`` runs pupil → glints → clusters →
identify → pose → gaze on one eye-camera frame and returns a :class:`FrameResult`; between
detections, the markers it identified are tracked instead (pupil → track → pose → gaze,
``glintmarkers.pipeline.track``; ``glint_count`` is then the tracked glints). The state it
keeps between frames is what the stages need from the past: the last pupil, which seeds the
next search, the tracks, each marker's two pose hypotheses and the sequential test between
them (``pipeline.pose``; tracked and detected frames feed the same test), and the gaze vote
window. Use one detector per stream; :meth:`Detector.reset` starts over.

Examples
--------
>>> import numpy as np
>>> from glintmarkers.bundled import open_library
>>> detector = Detector(open_library("paper-3x3"))
>>> result = detector.process(np.full((480, 640), 120, np.uint8), t=0.0)
>>> result.blink, result.markers
(True, ())
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from glintmarkers.errors import GlintError
from glintmarkers.glint_model import GlintImaging, GlintScales, expected_glints
from glintmarkers.layout import MarkerLayout
from glintmarkers.library import LayoutLibrary
from glintmarkers.optics import Camera, Rig
from glintmarkers.params import Params, setting
from glintmarkers.pipeline.calibration import UserCalibration, reported
from glintmarkers.pipeline.camera import camera_for_frames
from glintmarkers.pipeline.clusters import ClusterParams, cluster_frame
from glintmarkers.pipeline.cornea import EyeRig
from glintmarkers.pipeline.gaze import Candidate, GazeParams, GazeVote, choose_gazed, gaze_point, vote_of
from glintmarkers.pipeline.glints import GlintParams, detect_glints
from glintmarkers.pipeline.identify import IdentifyParams, LayoutIndex, ReadableRegion, identify_clusters
from glintmarkers.pipeline.pose import Measurement, PoseParams, PoseStage
from glintmarkers.pipeline.pupil import PupilDetector, PupilParams, to_grey
from glintmarkers.pipeline.results import FrameResult, Glint, Identification, MarkerResult, Pupil, Rejection
from glintmarkers.pipeline.track import Tracker, TrackParams


@dataclass(frozen=True)
class DetectorParams(Params):
    """Every stage's settings plus the detector's own (``docs/parameters.md`` lists them all).

    Save, edit and reload them as JSON (:func:`glintmarkers.params.save_params`,
    ``glint-markers run --params FILE``).
    """

    title: ClassVar[str] = "The detector: one record per stage, and the detector's own settings."

    pupil: PupilParams = setting(PupilParams(), "", "The pupil stage.")
    glints: GlintParams = setting(GlintParams(), "", "The glint stage.")
    clusters: ClusterParams = setting(ClusterParams(), "", "The clustering stage.")
    identify: IdentifyParams = setting(IdentifyParams(), "", "The identification stage.")
    gaze: GazeParams = setting(GazeParams(), "", "The gaze stage.")
    track: TrackParams = setting(TrackParams(), "", "The tracking stage (identified markers followed between detections).")
    max_pose_error_px: float = setting(
        1.5, "px", "A marker whose IPPE reprojection error (RMS) exceeds both this and the fraction below is not reported."
    )
    max_pose_error_fraction: float = setting(
        0.12, "cell spacings", "The same limit relative to the marker's cell spacing in the image."
    )
    pose: PoseParams = setting(PoseParams(), "", "The pose stage.")
    pose_memory_frames: int = setting(
        15,
        "frames",
        "A marker unseen for more than this many frames starts its choice between IPPE's solutions afresh (1 s at 15 fps).",
    )
    range_m: tuple[float, float] = setting(
        (1.0, 5.0),
        "m",
        "Working range, near and far: the glints' sizes, spacings and marker spans are expected from the optics over it (`glintmarkers.glint_model`).",
    )

    def __post_init__(self) -> None:
        near, far = self.range_m
        if not 0 < near <= far:
            raise ValueError(f"range_m must satisfy 0 < near ≤ far, got {near:g}..{far:g} m")


class Detector:
    """Detects, identifies and poses GlintMarkers in one stream of eye-camera frames.

    Parameters
    ----------
    library : LayoutLibrary
        The registered markers (``glintmarkers.bundled.open_library``).
    camera : Camera or None
        Eye-camera intrinsics; ``None`` uses the rig's camera, else the paper prototype's,
        scaled to the frames.
    calibration : UserCalibration or None
        Per-user corrections: the gaze offset, the paper's map of ``planar`` poses to
        orientation and distance, the wearer's eye model for ``cornea`` poses. Without one the
        gaze offset is zero, ``planar`` poses report only the raw pose, and ``cornea`` poses use
        the rig's nominal eye.
    vote : int
        Frames in the gazed-ID majority vote (the paper uses 5).
    rig : Rig or None
        The eye camera's placement and the nominal eye (``Rig.from_yaml``); ``None``: the paper
        prototype's placement with ``camera``.
    """

    #: The clock of the per-stage timings (``FrameResult.timings_ms``): wall time by default;
    #: ``time.thread_time`` gives CPU time, which a benchmark on a shared machine wants.
    clock: ClassVar[Callable[[], float]] = staticmethod(time.perf_counter)

    def __init__(
        self,
        library: LayoutLibrary,
        camera: Camera | None = None,
        calibration: UserCalibration | None = None,
        *,
        vote: int = 5,
        params: DetectorParams | None = None,
        rig: Rig | None = None,
    ):
        self.params = params or DetectorParams()
        self.library = library
        self.index = LayoutIndex(library)
        self._patches: dict[int, np.ndarray] = {}  # per layout ID, its patch centres (:meth:`_patch_centres`)
        self.calibration = calibration
        self._camera_given = camera or (None if rig is None else rig.camera)
        self._camera: Camera | None = None
        self._rig = rig
        self._scales: GlintScales | None = None
        #: Why the current frame size's glints cannot be read ("" when they can; see :meth:`camera_for`).
        self.unresolvable = ""
        self._pupil = PupilDetector(self.params.pupil)
        self.tracker = Tracker(self.params.track, self.params.glints, self.params.identify)
        if self._camera_given is not None:
            self.camera_for(self._camera_given.width, self._camera_given.height)
        self._vote = GazeVote(vote)
        self._stage: PoseStage | None = None
        self._frame = 0

    def reset(self) -> None:
        """Forget the stream's state (pupil seed, pose hypotheses, votes)."""
        self._pupil.reset()
        self.tracker.reset()
        self._vote.reset()
        if self._stage is not None:
            self._stage.reset()
        self._frame = 0

    def eye_model(self, camera: Camera) -> EyeRig:
        """The eye/rig model the pose stage uses: the calibration's eye fit, else the rig's nominal eye."""
        if self.calibration is not None and self.calibration.eye is not None:
            return self.calibration.eye.rig(camera)
        rig = self._rig or Rig.paper_prototype(camera=camera)
        return EyeRig.from_rig(rig).with_camera(camera)

    def _pose_stage(self, camera: Camera) -> PoseStage:
        if self._stage is None:
            self._stage = PoseStage(self.params.pose, self.eye_model(camera), camera, self.params.pose_memory_frames)
        return self._stage

    def camera_for(self, width: int, height: int) -> Camera:
        """The camera model used for frames of this size, and the glint scales the optics predict on it.

        The scales assume the paper prototype's placement of camera and eye
        (``Rig.paper_prototype``) with this camera's intrinsics.

        When the library's neighbouring glints cannot be resolved on this camera even in the most
        favourable case — a marker facing the eye at the near end of the working range (where
        ``glint-design check`` fails whatever the orientation) — every reading would be a guess:
        a camera the caller gave is refused (:class:`GlintError`); on frames of an unknown camera
        (the prototype's scaled to them, e.g. a thumbnail) every frame is answered without
        reading glints, its ``rejected`` saying why (:attr:`unresolvable`).

        Raises
        ------
        GlintError
            When the given camera cannot resolve the library's glints (above).
        """
        if self._camera is None or (self._camera.width, self._camera.height) != (width, height):
            camera = camera_for_frames(self._camera_given, width, height)
            self._scales = self._expected_glints(camera)
            self.unresolvable = "" if self._scales.resolvable_at_all else self._unresolvable_message(camera, self._scales)
            if self.unresolvable and self._camera_given is not None:
                raise GlintError(self.unresolvable)
            self.tracker.blur_sigma_px = self._scales.point_sigma_px  # the residual limit's unit, as identification's
            self._camera = camera
        return self._camera

    @property
    def scales(self) -> GlintScales | None:
        """What the optics predict for the library's glints on the current camera (``None`` before the first frame)."""
        return self._scales

    def _expected_glints(self, camera: Camera) -> GlintScales:
        if next(iter(self.library), None) is None:  # nothing to read (a library of dictionaries only): any scales do
            return GlintScales.prototype()
        imaging = GlintImaging(rig=Rig.paper_prototype(camera))
        return expected_glints(self.library, imaging, *self.params.range_m)

    def _unresolvable_message(self, camera: Camera, scales: GlintScales) -> str:
        return (
            f"library {self.library.name or '(unnamed)'}: glints unresolvable on a {camera.width}×{camera.height} camera "
            f"even facing the eye at the near end of the range ({self.params.range_m[0]:g} m): neighbouring glints reach only "
            f"{scales.facing_margin_near:.2f}× the separation they need; use larger markers, a nearer range "
            f"(DetectorParams.range_m) or a higher-resolution camera"
        )

    def process(self, frame: np.ndarray, t: float) -> FrameResult:
        """Run every stage on one frame (grey or BGR, 8-bit) taken at time ``t`` (seconds)."""
        timings: dict[str, float] = {}
        clock = self.clock()

        def lap(stage: str) -> None:
            nonlocal clock
            now = self.clock()
            timings[stage] = (now - clock) * 1000.0
            clock = now

        grey = to_grey(frame)
        camera = self.camera_for(grey.shape[1], grey.shape[0])
        index = self._frame
        self._frame += 1
        pupil = self._pupil.detect(grey)
        lap("pupil")
        if pupil.blink:
            self.tracker.reset("blink")
            return self._finish(t, index, pupil, (), 0, timings, (), (), camera)
        if self.unresolvable:  # every reading would be a guess: none is made
            refused = Rejection("glints", "unresolvable", self.unresolvable, (), (), pupil.centre)
            return self._finish(t, index, pupil, (), 0, timings, (), (refused,), camera)
        tracked = self.tracker.follow(grey, pupil, index) if self.params.track.enabled else None
        if tracked is not None:
            glints, identified, rejected = tracked.glints, tracked.identifications, ()
            lap("track")
        else:
            glints, identified, rejected = self._detect(grey, pupil, lap)
        stage = self._pose_stage(camera)
        stage.begin_frame(pupil.ellipse, camera)
        measured = self._measure(glints, identified, stage, tracked is not None)
        kept = self._best_per_id(identified, measured)
        posed = [
            self._marker(glints, ident, m, stage, t, index) if i in kept else None
            for i, (ident, m) in enumerate(zip(identified, measured))
        ]
        for ident, m, marker in zip(identified, measured, posed):
            if m is None:
                rejected += (_rejected(glints, ident, "pose-error", "the IPPE reprojection error exceeds the pose limit"),)
            elif marker is None:
                rejected += (_rejected(glints, ident, "duplicate-id", "another cluster reads as the same ID with a lower error"),)
        markers = tuple(sorted((m for m in posed if m is not None), key=lambda m: m.centroid[0]))
        lap("pose")
        candidates = self._candidates(markers, rejected)
        if self.params.track.enabled:
            reported = [ident for ident, m in zip(identified, posed) if m is not None]
            lost = tracked is not None and len(reported) < len(tracked.identifications)
            layouts = {ident.layout_id: self.index.layout(ident.layout_id) for ident in reported}
            unread = tuple(c.centroid for c in candidates if c.marker_id is None) if tracked is None else ()
            self.tracker.update(grey, pupil, index, glints, reported, layouts, detected=tracked is None, lost=lost, unread=unread)
            if tracked is not None:  # the last detection's groups without an ID, moved along: still candidates
                candidates += tuple(Candidate(c, None) for c in tracked.unread)
        return self._finish(t, index, pupil, markers, len(glints), timings, candidates, rejected, camera)

    def _detect(
        self, grey: np.ndarray, pupil: Pupil, lap
    ) -> tuple[tuple[Glint, ...], tuple[Identification, ...], tuple[Rejection, ...]]:
        """Glints, clusters and identification from scratch (no track held): the markers read and the groups not read."""
        scales = self._scales
        glints = detect_glints(grey, pupil.ellipse, self.params.glints, scales, dark_below=pupil.dark_below)
        lap("glints")
        clusters, rejected = cluster_frame(glints, self.params.clusters, scales)
        lap("clusters")
        readable = ReadableRegion.of_pupil(grey, pupil)
        found = identify_clusters(glints, clusters, self.index, readable, scales, self.params.identify, self.params.clusters)
        rejected += found.rejected
        lap("identify")
        return glints, found.identifications, rejected

    def _candidates(self, markers: tuple[MarkerResult, ...], rejected: tuple[Rejection, ...]) -> tuple[Candidate, ...]:
        """The gaze stage's candidates: every reported marker, and every group of at least a marker's
        corners that was not read (unknown, never another marker's ID)."""
        unread = tuple(Candidate(r.centroid, None) for r in rejected if len(r.glints) >= self.params.clusters.min_glints)
        return tuple(Candidate(m.centroid, m.id, m.error_px) for m in markers) + unread

    def _measure(
        self, glints: tuple[Glint, ...], identified: Sequence[Identification], stage: PoseStage, tracked: bool
    ) -> list[Measurement | None]:
        """Both pose solutions of each identified cluster, where its error is within the limit (on a
        tracked frame warm-started from the markers' last poses, all at once, re-verified all the same)."""
        measurements = stage.measure_frame(
            [
                (
                    self._patch_centres(ident.layout_id)[list(ident.patch_indices)],
                    [glints[i].xy for i in ident.glint_indices],
                    (ident.layout_id, ident.patch_indices),
                )
                for ident in identified
            ],
            tracked,
        )
        return [None if m is None or m.error_px > self._pose_limit(ident) else m for ident, m in zip(identified, measurements)]

    def _pose_limit(self, ident: Identification) -> float:
        """The largest pose error (px) a reading of this cluster may have."""
        return max(self.params.max_pose_error_px, self.params.max_pose_error_fraction * ident.spacing_px)

    def _patch_centres(self, layout_id: int) -> np.ndarray:
        """The layout's patch centres (mm, ``layout.patches()`` order) as one ``(n, 2)`` array, built once per layout."""
        centres = self._patches.get(layout_id)
        if centres is None:
            layout: MarkerLayout = self.index.layout(layout_id)
            centres = self._patches[layout_id] = np.array([[patch.x, patch.y] for patch in layout.patches()], dtype=float)
        return centres

    def _marker(
        self, glints: tuple[Glint, ...], ident: Identification, measurement: Measurement, stage: PoseStage, t: float, frame: int
    ) -> MarkerResult:
        pose = stage.choose(ident.layout_id, measurement, t, frame)
        pixels = tuple(glints[i].xy for i in ident.glint_indices)
        ypr, distance = reported(pose, self.calibration)
        return MarkerResult(
            id=ident.layout_id,
            name=ident.layout_name,
            glints=pixels,
            centroid=(float(sum(x for x, _ in pixels) / len(pixels)), float(sum(y for _, y in pixels) / len(pixels))),
            pose=pose,
            error_px=pose.error_px,
            gazed=False,
            yaw_pitch_roll_deg=ypr,
            distance_m=distance,
            erasures=ident.erasures,
            outliers=tuple(glints[i].xy for i in ident.outliers),
            patch_indices=tuple(ident.patch_indices),
        )

    @staticmethod
    def _best_per_id(identified: Sequence[Identification], measured: list[Measurement | None]) -> set[int]:
        """The readings kept: one per ID (two clusters read as one ID: the lower error stays)."""
        best: dict[int, int] = {}
        for i, (ident, measurement) in enumerate(zip(identified, measured)):
            if measurement is None:
                continue
            held = best.get(ident.layout_id)
            if held is None or measurement.error_px < measured[held].error_px:
                best[ident.layout_id] = i
        return set(best.values())

    def _finish(
        self,
        t: float,
        index: int,
        pupil: Pupil,
        markers: tuple[MarkerResult, ...],
        glint_count: int,
        timings: dict[str, float],
        candidates: tuple[Candidate, ...],
        rejected: tuple[Rejection, ...],
        camera: Camera,
    ) -> FrameResult:
        """Gaze: the candidate cluster (identified or not) nearest the gaze point, then the vote."""
        offset = (0.0, 0.0) if self.calibration is None else self.calibration.gaze_offset()
        point = gaze_point(pupil, offset)
        choice = choose_gazed(point, candidates, self.params.gaze.tolerance * camera.K[0][0])
        if choice.gazed_id is not None:
            markers = tuple(replace(m, gazed=True) if m.id == choice.gazed_id else m for m in markers)
        error = 0.0 if choice.candidate is None else candidates[choice.candidate].error_px
        voted = self._vote.push(vote_of(choice.gazed_id, choice.reason), error)
        return FrameResult(t, index, pupil, point, markers, choice.gazed_id, voted, glint_count, timings, choice.reason, rejected)


def _rejected(glints: tuple[Glint, ...], ident: Identification, reason: str, detail: str) -> Rejection:
    """The rejection of an identified marker the pose stage does not report."""
    return Rejection.of("pose", reason, detail, ident.glint_indices, [glints[i].xy for i in ident.glint_indices])
