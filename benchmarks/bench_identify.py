"""Identification under stress, on rendered frames (one core): failure mechanisms, stray glints, crowds, resolutions.

Five benchmarks, one command each (frame counts are per scenario; every figure is measured in
the same run as the baseline it is compared with):

- ``mechanisms``: the scenarios of ``glintmarkers.sim.mechanisms`` (a spot ¼–1 cell from a
  corner and from an empty cell, a clipping anchor, a lid across the pupil), each on the
  uncompressed frames and on the same frames written through ``cv2.VideoWriter`` (mp4v) and
  read back: identification rate of the eligible frames, wrong IDs, glints found per clipped
  anchor, markers split, and the lid frames' cost over the open frames'.
- ``spurious``: Study 1's board at 2 and 4 m and Study 2's six markers with 0, 4, 8 and 16
  stray glints (``random_spurious``): board identified among frames with all 16 glints over the
  pupil, Study 2 gazed ID per frame (the paper's scoring, the participant's gaze calibration),
  wrong valid IDs for the paper's d = 1 families and for d ≥ 3 families of the same geometry
  (``glint-design`` codes), and the identify stage's cost per frame over the clean run's.
- ``crowd``: six and twelve 15 cm markers at 30 and 40 cm centre spacing at 2 m, and thirty in
  view: fully visible markers identified, wrong IDs, worst and median frame time, identify cost
  per marker; the worst frame's stages, and beside the raw worst (which a shared machine's load
  inflates) the slowest frames re-timed, each by its quietest of a few passes.
- ``resolution``: the six-marker scene at 1080p, 4K and 8K (same scene, intrinsics scaled, no
  parameter changed): identification rate at each over the 4K rate.
- ``unresolvable``: 640×480 at 2 m: what ``glint-design check`` says and what the detector does.
- ``gaps``: glint level, no rendering: a 3×3 marker and the image-top row of the next one below
  it, over a sweep of gaps between their centres (3.2–4.5 cells), slight keystones, the row's
  anchor as bright as a corner or not, without and with glint position noise: how often the
  marker is read, how often the group is ambiguous, and how often a wrong ID is read (a lattice
  across the gap).

Every detector here detects every frame (tracking off, :data:`DETECT`): these benchmarks
measure identification, which tracking would skip on most frames (``bench_pipeline.py`` times
and scores the detector with tracking).

Run::

    python benchmarks/bench_identify.py mechanisms --frames 300
    python benchmarks/bench_identify.py spurious --frames 300
    python benchmarks/bench_identify.py crowd --frames 300
    python benchmarks/bench_identify.py resolution --frames 150
    python benchmarks/bench_identify.py unresolvable
    python benchmarks/bench_identify.py gaps
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Iterable
from dataclasses import dataclass, replace

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np

from glintmarkers.bundled import open_library
from glintmarkers.errors import GlintError
from glintmarkers.evaluation.scoring import is_open
from glintmarkers.library import LayoutLibrary
from glintmarkers.pipeline.detector import Detector, DetectorParams
from glintmarkers.pipeline.identify import LayoutIndex, identify_clusters
from glintmarkers.pipeline.results import Cluster, FrameResult, Glint
from glintmarkers.pipeline.track import TrackParams
from glintmarkers.sim import MarkerTrack, RenderSettings, study1, study2
from glintmarkers.sim.mechanisms import MECHANISMS, Scenario, fully_visible, marker_grid, spot_over_pupil

cv2.setNumThreads(1)
#: Stage and frame times are the CPU time of the detecting thread (``time.thread_time``): the
#: machine is shared, and wall time counts other processes' turns on the cores.
CLOCK = time.thread_time
#: Detection on every frame: identification measured, not skipped by tracking.
DETECT = DetectorParams(track=TrackParams(enabled=False))
Detector.clock = staticmethod(CLOCK)  # the stage timings too


# ---- running a scenario -------------------------------------------------------------------------------
@dataclass
class Frame:
    """One processed frame: its truth, the detector's result and the detector's CPU time (ms)."""

    truth: object
    result: FrameResult
    ms: float


def detect_stream(scenario: Scenario, frames: Iterable[int], *, mp4: bool = False, library=None) -> list[Frame]:
    """Render ``frames`` of ``scenario`` and run one detector over them (through an mp4v round trip if ``mp4``)."""
    library = library or scenario.library
    rendered = scenario.frames(frames)
    if mp4:
        rendered = _through_mp4(rendered, scenario.scene.fps, scenario.rig.camera)
    detector = Detector(library, scenario.rig.camera, params=DETECT)
    out = []
    for image, truth in rendered:
        start = CLOCK()
        result = detector.process(image, truth.time_s)
        out.append(Frame(truth, result, (CLOCK() - start) * 1000.0))
    return out


def _through_mp4(rendered, fps: float, camera):
    """The frames written with ``cv2.VideoWriter`` (mp4v) and read back, with their truths."""
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "clip.mp4")
        writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), fps, (camera.width, camera.height), isColor=False)
        truths = []
        for image, truth in rendered:
            writer.write(image)
            truths.append(truth)
        writer.release()
        capture = cv2.VideoCapture(path)
        for truth in truths:
            ok, image = capture.read()
            if not ok:
                raise GlintError(f"{path}: the mp4 round trip lost frame {truth.frame}")
            yield cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), truth
        capture.release()


def _misplaced(reported, truth) -> bool:
    """Whether a reported marker lies away from the true marker of its ID (another marker read as it)."""
    pixels = np.array([g.pixel for g in truth.glints])
    span = np.linalg.norm(pixels.max(axis=0) - pixels.min(axis=0))
    return bool(np.linalg.norm(np.subtract(reported.centroid, pixels.mean(axis=0))) > 0.5 * span)


def wrong_ids(frame: Frame) -> int:
    """Reported markers whose ID is not in the scene, or not where that marker is (a misread one)."""
    ids = {m.id for m in frame.truth.markers}
    return sum(m.id not in ids or _misplaced(m, frame.truth.marker(m.id)) for m in frame.result.markers)


def readable(frame: Frame, marker_id: int) -> bool:
    """An open-eye frame with every glint of the marker visible over the pupil."""
    return is_open(frame.truth) and fully_visible(frame.truth.marker(marker_id), frame.truth)


def identified(frame: Frame, marker_id: int) -> bool:
    """The marker is reported, where it is."""
    truth = frame.truth.marker(marker_id)
    return any(m.id == marker_id and not _misplaced(m, truth) for m in frame.result.markers)


def rate(hits: int, total: int) -> str:
    return f"{hits}/{total} ({100.0 * hits / total:.2f}%)" if total else "0/0 (—)"


def split_markers(frame: Frame) -> tuple[int, int]:
    """(fully visible markers whose glints the detector put in more than one group, fully visible markers)."""
    groups = [m.glints for m in frame.result.markers] + [r.glints for r in frame.result.rejected]
    detected = np.array([g for group in groups for g in group]).reshape(-1, 2)
    owner = np.repeat(np.arange(len(groups)), [len(g) for g in groups])
    split = total = 0
    for marker in frame.truth.markers:
        if not fully_visible(marker, frame.truth):
            continue
        total += 1
        if not len(detected):
            continue
        pixels = np.array([g.pixel for g in marker.glints])
        d = np.linalg.norm(pixels[:, None] - detected[None], axis=-1)
        found = d.min(axis=1) < 1.5
        split += len(set(owner[d.argmin(axis=1)[found]].tolist())) > 1
    return split, total


# ---- mechanisms ---------------------------------------------------------------------------------------
def bench_mechanisms(args) -> int:
    names = args.only or list(MECHANISMS)
    for name in names:
        scenario = MECHANISMS[name](seconds=args.frames / 15.0)
        print(f"== {name}: {scenario.description}", flush=True)
        for mp4 in (False, True):
            frames = detect_stream(scenario, range(scenario.scene.frame_count), mp4=mp4)
            label = "mp4v" if mp4 else "raw "
            print(f"  {label} {MECHANISM_REPORT[name](scenario, frames)}", flush=True)
    return 0


def _report_spot(scenario: Scenario, frames: list[Frame]) -> str:
    target = scenario.target_ids[0]
    eligible = [f for f in frames if readable(f, target) and spot_over_pupil(f.truth)]
    hits = sum(identified(f, target) for f in eligible)
    outliers = sum(len(next((m.outliers for m in f.result.markers if m.id == target), ())) for f in eligible)
    wrong = sum(wrong_ids(f) for f in frames)
    return f"marker identified in {rate(hits, len(eligible))} frames with the spot over the pupil; spot reported as an outlier {outliers}×; wrong valid IDs {wrong}"


def _report_clipping(scenario: Scenario, frames: list[Frame]) -> str:
    target = scenario.target_ids[0]
    eligible = [f for f in frames if readable(f, target)]
    hits = sum(identified(f, target) for f in eligible)
    per_anchor = []
    for f in eligible:
        anchor = next(g for g in f.truth.marker(target).glints if g.role == "anchor")
        near = [g for group in [m.glints for m in f.result.markers] + [r.glints for r in f.result.rejected] for g in group]
        per_anchor.append(sum(math.dist(g, anchor.pixel) < 4.0 for g in near))
    counts = np.bincount(per_anchor, minlength=3) if per_anchor else np.zeros(3, int)
    peak = np.median([max(g.peak_dn for g in f.truth.marker(target).glints) for f in eligible]) if eligible else float("nan")
    return (
        f"board identified in {rate(hits, len(eligible))} open frames with all glints over the pupil (anchor peak "
        f"{peak:.0f} DN unclipped); glints found per anchor: {dict(enumerate(counts.tolist()))}; wrong valid IDs {sum(wrong_ids(f) for f in frames)}"
    )


def _report_lid(scenario: Scenario, frames: list[Frame]) -> str:
    open_frames = [f for f in frames if f.truth.pupil.visible_fraction >= 0.999 and not f.result.blink]
    lid = [f for f in frames if 0.5 <= f.truth.pupil.visible_fraction < 0.999 and not f.result.blink]
    visible = sum(fully_visible(m, f.truth) for f in lid for m in f.truth.markers)
    hits = sum(identified(f, m.id) for f in lid for m in f.truth.markers if fully_visible(m, f.truth))
    split = sum(split_markers(f)[0] for f in lid)

    def stages(f: Frame, names=("glints", "clusters", "identify", "pose")) -> float:
        return sum(f.result.timings_ms.get(s, 0.0) for s in names)

    def ratio(values_lid, values_open) -> str:
        if not values_lid or not values_open:
            return "—"
        return f"{statistics.median(values_lid):.2f}/{statistics.median(values_open):.2f} ms = {statistics.median(values_lid) / statistics.median(values_open):.2f}×"

    glints = statistics.median([f.result.glint_count for f in lid]) if lid else float("nan")
    return (
        f"{len(lid)} lid frames, {len(open_frames)} open; markers fully visible in lid frames identified {rate(hits, visible)}, "
        f"split {split}; median glints per lid frame {glints:.0f}; glints→pose cost lid/open "
        f"{ratio([stages(f) for f in lid], [stages(f) for f in open_frames])}, identify alone "
        f"{ratio([stages(f, ('identify',)) for f in lid], [stages(f, ('identify',)) for f in open_frames])}, whole frame "
        f"{ratio([f.ms for f in lid], [f.ms for f in open_frames])}; wrong valid IDs {sum(wrong_ids(f) for f in frames)}"
    )


MECHANISM_REPORT = {
    "spurious-corner": _report_spot,
    "spurious-empty": _report_spot,
    "clipping-anchor": _report_clipping,
    "lid-over-pupil": _report_lid,
}


# ---- stray glints -------------------------------------------------------------------------------------
def distance3_library(template: LayoutLibrary, name: str) -> LayoutLibrary:
    """A d ≥ 3, rotation-aware family of ``template``'s geometry (``glint-design`` codes), ids 0..n−1."""
    from glintdesign import codes

    layout = template.layouts[0]
    spec = codes.FamilySpec(grid=layout.grid, min_distance=3, rotation_aware=True)
    family = codes.search_family(spec, iterations=50)
    return codes.family_library(
        family,
        pitch=layout.pitch,
        patch_diameter=layout.patch_diameter,
        anchor_diameter=layout.anchor_diameter,
        anchor_corner=layout.anchor_corner,
        library_name=name,
    )


def with_layouts(scenario: Scenario, layouts: dict[int, object], library: LayoutLibrary) -> Scenario:
    """The scenario with each marker's layout replaced by ``layouts[old id]`` (same geometry, another code)."""
    tracks = tuple(MarkerTrack(layouts[t.layout.id], t.times_s, t.angles_deg, t.positions_m) for t in scenario.scene.markers)
    ids = tuple(layouts[i].id for i in scenario.target_ids)
    return replace(scenario, scene=replace(scenario.scene, markers=tracks), library=library, target_ids=ids)


def board_scenario(distance: float, spurious: int, frames: int, participant: int) -> Scenario:
    scene, person = study1(participant=participant, distance_m=distance, seconds=frames / 15.0, spurious=spurious)
    library = open_library("paper-board-4x4")
    return Scenario(
        scene.name,
        f"board at {distance:g} m",
        scene,
        person,
        person.rig(0),
        RenderSettings(),
        library,
        (library.layouts[0].id,),
        participant,
    )


def study2_scenario(spurious: int, participant: int) -> Scenario:
    scene, person = study2(participant=participant, seed=0, spurious=spurious)
    library = open_library("paper-3x3")
    ids = tuple(t.layout.id for t in scene.markers)
    return Scenario("study2", "Study 2", scene, person, person.rig(0), RenderSettings(), library, ids, participant)


def bench_spurious(args) -> int:
    from glintdesign.design import design_layout

    board = open_library("paper-board-4x4")
    board3 = distance3_library(board, "board-d3")
    small = design_layout(grid=4, span=150.0)[0]
    small3 = distance3_library(LayoutLibrary((small.with_id(0),), name="t"), "study2-4x4-d3")
    print(f"d ≥ 3 families: {board3.name} {len(board3)} codes, {small3.name} {len(small3)} codes (rotation-aware)")
    for distance in (2.0, 4.0) if "board" in args.parts else ():
        clean_ms = None
        for spurious in args.levels:
            scenario = board_scenario(distance, spurious, args.frames, args.participant)
            layouts = {board.layouts[0].id: board3.layouts[len(board3) // 2]}
            for family, sc in (("paper", scenario), ("d≥3", with_layouts(scenario, layouts, board3))):
                frames = detect_stream(sc, range(sc.scene.frame_count))
                target = sc.target_ids[0]
                eligible = [f for f in frames if readable(f, target)]
                hits = sum(identified(f, target) for f in eligible)
                identify_ms = statistics.median([f.result.timings_ms.get("identify", 0.0) for f in frames if not f.result.blink])
                if family == "paper" and spurious == 0:
                    clean_ms = identify_ms
                cost = f"{identify_ms:.2f} ms = {identify_ms / clean_ms:.2f}× clean" if clean_ms else f"{identify_ms:.2f} ms"
                print(
                    f"board {distance:g} m, {spurious:2d} spurious, {family:5s}: identified {rate(hits, len(eligible))}; "
                    f"wrong valid IDs {sum(wrong_ids(f) for f in frames)}; identify median {cost}",
                    flush=True,
                )
    if "study2" in args.parts:
        _study2_spurious(args, small3)
    return 0


def scored_trial_frames(trials, fps: float, duration_s: float, settle_s: float = 3.0) -> list[tuple[list[int], int]]:
    """For each Study 2 trial, the frame indices at least ``settle_s`` after onset (until the next onset) and its target."""
    ends = [t for t, _ in trials[1:]] + [duration_s]
    out = []
    for (onset, target), end in zip(trials, ends):
        first, last = math.ceil((onset + settle_s) * fps - 1e-9), math.ceil(end * fps - 1e-9)
        out.append((list(range(first, last)), target))
    return out


def calibration_offset(participant: int, library, *, seconds: float = 2.0) -> tuple[float, float] | None:
    """The participant's gaze offset from a separate calibration recording: the first marker of a
    fresh Study 2 session (another seed: no scored frame reused) fixated for ``seconds`` after settling."""
    from glintmarkers.pipeline.gaze import gaze_offset
    from glintmarkers.sim import render_frame

    scene, person = study2(participant=participant, seed=1000, sweeps=1, fixation_s=1.0 + seconds)
    rig = person.rig(0)
    detector = Detector(library, rig.camera, params=DETECT)
    onset, target = scene.trials[0]
    results = []
    for i in range(math.ceil((onset + 1.0) * scene.fps), math.ceil((onset + 1.0 + seconds) * scene.fps)):
        t = scene.frame_time(i)
        image, _ = render_frame(scene, rig, t, np.random.default_rng([0, participant, i, 1]), appearance=person.appearance)
        results.append(detector.process(image, t))
    return gaze_offset(results, [target] * len(results))


def _study2_spurious(args, family3: LayoutLibrary) -> None:
    from glintmarkers.pipeline.calibration import UserCalibration

    library = open_library("paper-3x3")
    offset = calibration_offset(args.participant, library)
    calibration = UserCalibration(gaze_offset_px=offset) if offset is not None else None
    clean = None
    for spurious in args.levels:
        base = study2_scenario(spurious, args.participant)
        layouts = {t.layout.id: family3.layouts[k] for k, t in enumerate(base.scene.markers)}
        for family, sc in (("paper", base), ("d≥3", with_layouts(base, layouts, family3))):
            scored = scored_trial_frames(sc.scene.trials, sc.scene.fps, sc.scene.duration_s)[: max(1, args.frames // 30)]
            correct = answered = total = wrong = 0
            id_of = {old: layouts[old].id for old in layouts} if family == "d≥3" else {i: i for i in sc.target_ids}
            for frames, target in scored:
                detector = Detector(sc.library, sc.rig.camera, calibration, params=DETECT)
                for image, truth in sc.frames(frames):
                    result = detector.process(image, truth.time_s)
                    total += 1
                    answered += result.gazed_id is not None
                    correct += result.gazed_id == id_of[target]
                    wrong += wrong_ids(Frame(truth, result, 0.0))
            share = 100.0 * correct / answered if answered else float("nan")
            if family == "paper" and spurious == 0:
                clean = share
            delta = "" if clean is None else f" ({share - clean:+.2f} points vs clean)"
            print(
                f"study2, {spurious:2d} spurious, {family:5s}: gazed ID correct in {correct}/{answered} answered frames "
                f"({share:.2f}%){delta}, no answer in {total - answered}/{total} scored (blinks); reported markers with a "
                f"wrong valid ID {wrong}",
                flush=True,
            )


# ---- crowds and resolutions ---------------------------------------------------------------------------
def _grid_report(scenario: Scenario, frames: list[Frame]) -> tuple[float, str]:
    visible = hits = 0
    for f in frames:
        if not is_open(f.truth):
            continue
        for marker in f.truth.markers:
            if fully_visible(marker, f.truth):
                visible += 1
                hits += identified(f, marker.id)
    times = [f.ms for f in frames if not f.result.blink]
    identify = [f.result.timings_ms.get("identify", 0.0) for f in frames if not f.result.blink]
    per_marker = sum(identify) / max(1, sum(len(f.result.markers) for f in frames if not f.result.blink))
    share = hits / visible if visible else float("nan")
    return share, (
        f"fully visible markers identified {rate(hits, visible)} ({visible / max(1, len(times)):.1f} per open frame); "
        f"wrong valid IDs {sum(wrong_ids(f) for f in frames)}; frame median {statistics.median(times):.1f} ms, worst "
        f"{max(times):.1f} ms; identify {statistics.median(identify):.2f} ms median, {per_marker:.2f} ms per identified marker"
    )


STAGES = ("pupil", "glints", "clusters", "identify", "pose")


def _stages(timings: dict[str, float]) -> str:
    return " ".join(f"{stage} {timings.get(stage, 0.0):.1f}" for stage in STAGES)


def retime(scenario: Scenario, frames: list[Frame], *, worst: int, passes: int) -> list[tuple[int, float, dict[str, float]]]:
    """The ``worst`` slowest open frames re-rendered and re-timed: each by its quietest of ``passes``
    passes through a detector warmed on it (the load of a shared machine only ever adds time),
    slowest first: ``(frame, ms, stage timings of that pass)``."""
    slowest = sorted((f for f in frames if not f.result.blink), key=lambda f: -f.ms)[:worst]
    out = []
    for image, truth in scenario.frames([f.truth.frame for f in slowest]):
        detector = Detector(scenario.library, scenario.rig.camera, params=DETECT)
        detector.process(image, truth.time_s)  # caches outside the timing
        best = (math.inf, {})
        for _ in range(passes):
            start = CLOCK()
            result = detector.process(image, truth.time_s)
            best = min(best, ((CLOCK() - start) * 1000.0, result.timings_ms), key=lambda b: b[0])
        out.append((truth.frame, *best))
    return sorted(out, key=lambda r: -r[1])


def bench_crowd(args) -> int:
    seconds = args.frames / 15.0
    layouts = [(2, 3, 0.30), (2, 3, 0.40), (3, 4, 0.30), (3, 4, 0.40), (5, 6, 0.30)]
    for rows, cols, spacing in layouts:
        scenario = marker_grid(rows, cols, spacing, seconds=seconds, participant=args.participant)
        frames = detect_stream(scenario, range(scenario.scene.frame_count))
        label = f"{rows * cols:2d} markers at {spacing * 100:.0f} cm"
        print(f"{label}, 2 m: {_grid_report(scenario, frames)[1]}", flush=True)
        worst = max((f for f in frames if not f.result.blink), key=lambda f: f.ms)
        print(f"{label}: worst frame {worst.truth.frame}, {worst.ms:.1f} ms: {_stages(worst.result.timings_ms)} ms", flush=True)
        if args.retime:
            frame, ms, timings = retime(scenario, frames, worst=args.retime, passes=args.passes)[0]
            print(
                f"{label}: worst of the {args.retime} slowest frames re-timed (quietest of {args.passes} passes): "
                f"frame {frame}, {ms:.1f} ms: {_stages(timings)} ms",
                flush=True,
            )
    return 0


def bench_resolution(args) -> int:
    scenario = marker_grid(2, 3, 0.40, seconds=args.frames / 15.0, participant=args.participant)
    shares = {}
    for width, height in ((3840, 2160), (1920, 1080), (7680, 4320)):
        sized = scenario.at_resolution(width, height)
        frames = detect_stream(sized, range(sized.scene.frame_count))
        share, text = _grid_report(sized, frames)
        shares[width] = share
        print(f"{width}×{height}: {text}; {100 * share / shares[3840]:.1f}% of the 4K rate", flush=True)
    return 0


def bench_unresolvable(args) -> int:
    from glintdesign.checks import CheckSettings, run_checks
    from glintmarkers.optics import Rig

    library = open_library("paper-3x3")
    for width, height in ((640, 480), (1920, 1080)):
        rig = Rig.paper_prototype().with_camera(Rig.paper_prototype().camera.scaled(width, height))
        report = run_checks(library, CheckSettings(rig=rig, near_m=2.0, far_m=2.0, ippe_trials=5))
        check = report.result("resolvability")
        print(f"{width}×{height} at 2 m: glint-design check resolvability {check.status.value}: {check.summary}")
        try:
            Detector(library, rig.camera, params=DetectorParams(range_m=(2.0, 2.0)))
            print(f"{width}×{height} at 2 m: the detector accepts the camera")
        except GlintError as error:
            print(f"{width}×{height} at 2 m: the detector refuses: {error}")
    return 0


def _gap_glints(upper, lower, gap_px: float, keystone: float, alike: bool, noise_px: float, rng) -> list[Glint]:
    """``upper``'s glints at 0.1 px/mm, mirrored as the cornea shows them, and ``gap_px`` below its
    centre the image-top row of ``lower`` (its anchor a corner's brightness when ``alike``)."""

    def glints_of(layout, dy: float) -> list[Glint]:
        out = []
        for p in layout.patches():
            w = 1.0 + keystone * p.y
            x, y = 200.0 - 0.1 * p.x / w, 200.0 + dy - 0.1 * p.y / w
            out.append(Glint(x, y, 10.0 * p.diameter**2, 4.0, 200.0, 1.0))
        return out

    row = glints_of(lower, gap_px)
    top = min(g.y for g in row)
    row = [replace(g, brightness=10.0 * lower.patch_diameter**2) if alike else g for g in row if g.y < top + 1.0]
    glints = glints_of(upper, 0.0) + row
    if noise_px:
        glints = [replace(g, x=g.x + dx, y=g.y + dy) for g, (dx, dy) in zip(glints, rng.normal(0.0, noise_px, (len(glints), 2)))]
    return glints


def bench_gaps(args) -> int:
    library = open_library("paper-3x3")
    index = LayoutIndex(library)
    rng = np.random.default_rng(args.seed)
    pairs = [(library.get(a), library.get(b)) for a, b in ((16, 22), (9, 30), (3, 12), (31, 31))]
    pitch_px = 0.1 * pairs[0][0].pitch
    bins = (
        (3.2, 3.5, "3.2–3.5 cells (the next row on the quiet zone's ring)"),
        (3.5, 4.0, "3.5–4 cells"),
        (4.0, 4.55, "4–4.5 cells"),
    )
    for noise in (0.0, args.noise):
        for low, high, label in bins:
            counts = {"read": 0, "ambiguous": 0, "wrong": 0, "other": 0}
            cases = 0
            for upper, lower in pairs:
                for gap in np.arange(low, high - 1e-9, 0.05) * pitch_px:
                    for keystone in (-0.0004, 0.0, 0.0004):
                        for alike in (False, True):
                            for _ in range(args.trials if noise else 1):
                                glints = _gap_glints(upper, lower, float(gap), keystone, alike, noise, rng)
                                cluster = Cluster(tuple(range(len(glints))), (200.0, 210.0))
                                result = identify_clusters(glints, [cluster], index)
                                upper_glints = set(range(len(upper.patches())))
                                ids = [(f.layout_id, set(f.glint_indices)) for f in result.identifications]
                                cases += 1
                                if any(i != upper.id or not g <= upper_glints for i, g in ids):
                                    counts["wrong"] += 1
                                elif ids:
                                    counts["read"] += 1
                                elif any(r.reason == "ambiguous" for r in result.rejected):
                                    counts["ambiguous"] += 1
                                else:
                                    counts["other"] += 1
            shares = ", ".join(f"{name} {rate(count, cases)}" for name, count in counts.items())
            print(f"glint noise {noise:.2f} px, centres {label}: {cases} cases: upper marker {shares}", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="bench", required=True)
    mechanisms = sub.add_parser("mechanisms", help="the failure-mechanism scenarios, raw and through mp4v")
    mechanisms.add_argument("--only", nargs="+", choices=sorted(MECHANISMS), help="run only these scenarios")
    spurious = sub.add_parser("spurious", help="board and Study 2 with stray glints, paper and d ≥ 3 families")
    spurious.add_argument("--levels", type=int, nargs="+", default=[0, 4, 8, 16], help="stray glints per scene")
    spurious.add_argument("--parts", nargs="+", choices=("board", "study2"), default=["board", "study2"], help="which scenes")
    crowd = sub.add_parser("crowd", help="six, twelve and thirty markers close together")
    crowd.add_argument("--retime", type=int, default=3, help="re-time this many slowest frames (0: none)")
    crowd.add_argument("--passes", type=int, default=5, help="passes per re-timed frame (the quietest counts)")
    sub.add_parser("resolution", help="the six-marker scene at 1080p, 4K and 8K")
    sub.add_parser("unresolvable", help="640×480 at 2 m: check and detector")
    gaps = sub.add_parser("gaps", help="glint level: a marker and the next one's first row across a gap")
    gaps.add_argument("--noise", type=float, default=0.05, help="glint position noise, px σ (default 0.05)")
    gaps.add_argument("--trials", type=int, default=3, help="noisy trials per case (default 3)")
    gaps.add_argument("--seed", type=int, default=0)
    for name, p in sub.choices.items():
        if name not in ("unresolvable", "gaps"):
            p.add_argument("--frames", type=int, default=300, help="frames per scenario (15 fps)")
            p.add_argument("--participant", type=int, default=0, help="simulated participant")
    args = parser.parse_args(argv)
    return {
        "mechanisms": bench_mechanisms,
        "spurious": bench_spurious,
        "crowd": bench_crowd,
        "resolution": bench_resolution,
        "unresolvable": bench_unresolvable,
        "gaps": bench_gaps,
    }[args.bench](args)


if __name__ == "__main__":
    sys.exit(main())
