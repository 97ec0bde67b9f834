"""Speed and accuracy of the detection pipeline on rendered 3840×2160 frames.

Three benchmarks, one command each:

- ``speed`` (below);
- ``study2``: the Study 2 replica — six 15 cm 3×3 markers at 2 m, the paper's protocol (18
  trials, frames ≥ 3 s after target onset), per-frame and 5-frame-voted gazed-ID accuracy per
  marker, wrong valid IDs reported apart, the failure stage of each wrong frame, pupil centre
  errors and blink flags on the way;
- ``study1``: the Study 1 replica — the 4×4 board at 2, 3 and 4 m, head aligned and turned 20°;
  among frames with all 16 glints visible over the pupil, the fraction in which the board is
  detected.

Both run the evaluation's one render → detect loop (``glintmarkers.evaluation.studies``, the
same as ``glint-markers evaluate``) under an imaging condition (``--condition``, default clean).

``speed`` renders a Study 2 stream (six 3×3 markers at 2 m, participant 0) and times, on one
core, in CPU time (``time.thread_time``: the machine is shared, wall time is not a measure),
every variant on each frame in turn, so all of them see the same frames and the same noise:

- ``blur``: one full-frame Gaussian blur (σ = 2 px) of the 4K frame, the yardstick;
- ``tracking (stream)``: the detector as it runs live: identified markers tracked between
  detections (``glintmarkers.pipeline.track``), the pupil region tracked;
- ``detect every frame``: the same detector with tracking off, every frame detected (the
  detector before tracking);
- ``from scratch``: the detector reset before every frame (every stage from scratch, no seed);
- ``plain`` (only with ``--plain``): the straightforward pipeline the design improves on — the
  same pupil stage, then DoG candidates over the whole pupil with a fixed threshold (no
  noise-relative threshold, no suppression, no cap), clustering without the optics, and the
  identification and IPPE of every subset with up to two glints dropped (every corner tried as
  the anchor, no early exit, no frame budget). Each subset now runs the lattice identification,
  so a frame can take minutes: that cost is the point of the budgets, not a figure to wait for.

It prints each one's median, mean, 90th percentile and worst frame, and the ratio of its median
to the blur's; per-stage medians of the tracking stream (tracked and detected frames apart);
how often frames were tracked and why the others were detected. ``--track-from TRACK.py`` also
times the stream with another version's tracker (e.g. main's), the two taking turns right
after the blur, and says whether both report the same IDs. ``--video SECONDS`` also writes
a rendered 4K video and measures decoding alone (to BGR then grey, and to the luma plane only)
and decoding + detection, sequential (one thread) and prefetched (decoding on a second thread,
``glintmarkers.pipeline.prefetch``, to BGR then grey as before and to the luma plane as now): the
rate sustained (wall clock, so it depends on the machine's load) and, from the CPU time of the
detecting thread and of the rest of the process (decoding: FFmpeg's threads may use both cores),
the rate two free cores would sustain, min(1 / detect, 2 / (detect + decode)).

Run::

    python benchmarks/bench_pipeline.py speed --frames 120 [--video 60] [--fps 15] [--track-from OTHER/track.py]
    python benchmarks/bench_pipeline.py study2 --participants 10 [--condition realistic]
    python benchmarks/bench_pipeline.py study1 --participants 10 --seconds 8 [--condition realistic]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from collections import Counter
from itertools import combinations

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np

from glintmarkers.bundled import open_library
from glintmarkers.pipeline.clusters import as_cluster, cluster_glints
from glintmarkers.pipeline.detector import Detector, DetectorParams
from glintmarkers.pipeline.glints import GlintParams, detect_glints
from glintmarkers.pipeline.identify import IdentifyParams, LayoutIndex, ReadableRegion, identify
from glintmarkers.pipeline.pose import solve_raw_pose
from glintmarkers.pipeline.prefetch import PrefetchSource
from glintmarkers.pipeline.pupil import PupilDetector, to_grey
from glintmarkers.pipeline.runner import run_stream
from glintmarkers.pipeline.sources import open_source
from glintmarkers.pipeline.track import TrackParams
from glintmarkers.sim import render_frame, study2

cv2.setNumThreads(1)


def render_stream(frames: int, start_s: float, fps: float = 15.0) -> tuple[list[np.ndarray], object]:
    scene, person = study2(participant=0, seed=1, fps=fps)
    rig = person.rig(0)
    images = []
    for i in range(frames):
        t = start_s + i / scene.fps
        image, _ = render_frame(scene, rig, t, np.random.default_rng([1, i]), appearance=person.appearance, frame=i)
        images.append(image)
    return images, rig.camera


class PlainPipeline:
    """The baseline: every DoG candidate clustered, IPPE on every subset reading."""

    def __init__(self, library, camera):
        self.index = LayoutIndex(library)
        self.camera = camera
        self.pupil = PupilDetector()
        self.glint_params = GlintParams(k_noise=0.0, min_response=2.0, min_separation_blur=0.0, spurious_allowance=400)
        self.identify_params = IdentifyParams(anchor_ratio=1e9)  # every corner tried as the anchor

    def process(self, frame: np.ndarray) -> int:
        grey = to_grey(frame)
        pupil = self.pupil.detect(grey)
        if pupil.blink:
            return 0
        glints = detect_glints(grey, pupil.ellipse, self.glint_params)
        readable = ReadableRegion.of_pupil(grey, pupil)
        clusters = cluster_glints(glints)
        points = np.array([g.xy for g in glints])
        accepted = 0
        for cluster in clusters:
            members = np.asarray(cluster.indices)
            for k in range(min(2, len(members) - 4) + 1):
                for dropped in combinations(range(len(members)), k):
                    subset = as_cluster(points, np.delete(members, list(dropped)))
                    found = identify(glints, subset, self.index, readable, self.identify_params)
                    if found is None:
                        continue
                    layout = self.index.layout(found.layout_id)
                    patches = layout.patches()
                    obj = np.array([[patches[i].x / 1000, patches[i].y / 1000, 0.0] for i in found.patch_indices])
                    pose = solve_raw_pose(obj, points[list(found.glint_indices)], self.camera)
                    accepted += pose is not None
        return accepted


def median_ms(values: list[float]) -> float:
    return statistics.median(values)


def cpu_ms(run, *args) -> float:
    """CPU time (ms) of this thread running ``run(*args)``."""
    start = time.thread_time()
    run(*args)
    return (time.thread_time() - start) * 1000.0


def describe(name: str, times: list[float], yardstick: float) -> None:
    print(
        f"{name:<26} median {median_ms(times):7.2f} ms  mean {np.mean(times):7.2f}  p90 {np.percentile(times, 90):7.2f}  "
        f"worst {max(times):7.2f}   = {median_ms(times) / yardstick:5.2f} × the blur"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="bench", required=True)
    speed = sub.add_parser("speed", help="per-stage timing and the ratio against the plain pipeline")
    speed.add_argument("--plain", action="store_true", help="also time the plain pipeline (slow: minutes per frame)")
    speed.add_argument("--frames", type=int, default=120, help="frames to render and time (≥ 100 for the Done-when figure)")
    speed.add_argument("--start", type=float, default=8.0, help="stream start time in the Study 2 scene, s")
    speed.add_argument("--video", type=float, default=0.0, metavar="SECONDS", help="also time a rendered 4K video of this length")
    speed.add_argument("--fps", type=float, default=15.0, help="frame rate of the rendered stream (the paper's camera: 15)")
    speed.add_argument(
        "--track-from",
        metavar="TRACK.py",
        help="also time the stream with the tracker of another track.py beside this one (e.g. main's: "
        "git show main:glintmarkers/pipeline/track.py > /tmp/track_main.py)",
    )
    s2 = sub.add_parser("study2", help="the Study 2 replica (object identification)")
    s2.add_argument("--participants", type=int, default=10)
    s2.add_argument("--sweeps", type=int, default=3)
    s2.add_argument("--condition", default="clean", choices=("clean", "realistic", "hard"), help="imaging condition")
    s1 = sub.add_parser("study1", help="the Study 1 replica (board detection per distance)")
    s1.add_argument("--participants", type=int, default=10)
    s1.add_argument("--seconds", type=float, default=8.0, help="seconds per session")
    s1.add_argument("--condition", default="clean", choices=("clean", "realistic", "hard"), help="imaging condition")
    args = parser.parse_args(argv)
    return {"speed": bench_speed, "study2": bench_study2, "study1": bench_study1}[args.bench](args)


def bench_speed(args) -> int:
    library = open_library("paper-3x3")
    t0 = time.perf_counter()
    images, camera = render_stream(args.frames, args.start, args.fps)
    print(
        f"rendered {len(images)} frames of {images[0].shape[1]}×{images[0].shape[0]} at {args.fps:g} fps in {time.perf_counter() - t0:.1f} s"
    )

    Detector.clock = staticmethod(time.thread_time)  # per-stage timings in CPU time too
    tracking = Detector(library, camera)
    every = Detector(library, camera, params=DetectorParams(track=TrackParams(enabled=False)))
    scratch = Detector(library, camera)
    for warm in (tracking, every, scratch):  # imports and caches outside the timing
        warm.process(images[0], 0.0)
        warm.reset()

    def from_scratch(image, t):
        scratch.reset()
        scratch.process(image, t)

    streams = {"tracking (stream)": (tracking, [], [])}  # detector, results, outcomes
    if args.track_from:
        streams[f"tracking ({os.path.basename(args.track_from)})"] = (
            other_tracker(library, camera, args.track_from, images[0]),
            [],
            [],
        )

    def follow(name):
        detector, results, outcomes = streams[name]

        def run(image, t):
            results.append(detector.process(image, t))
            outcomes.append(detector.tracker.outcome)

        return run

    variants = {"blur (4K, σ 2 px)": lambda image, t: cv2.GaussianBlur(image, (0, 0), 2.0)}
    variants.update({name: follow(name) for name in streams})
    variants.update({"detect every frame": every.process, "from scratch": from_scratch})
    if args.plain:
        plain = PlainPipeline(library, camera)
        plain.process(images[0])
        plain.pupil.reset()
        variants["plain"] = lambda image, t: plain.process(image)
    times: dict[str, list[float]] = {name: [] for name in variants}
    for i, image in enumerate(images):  # each variant on each frame in turn: the same frames, the same noise
        order = list(variants)
        if len(streams) > 1 and i % 2:  # the two trackers take turns to run right after the blur (a cold cache)
            order[1], order[2] = order[2], order[1]
        for name in order:
            times[name].append(cpu_ms(variants[name], image, i / args.fps))
    yardstick = median_ms(times["blur (4K, σ 2 px)"])
    print("CPU time per frame, one core:")
    for name, values in times.items():
        describe(name, values, yardstick)
    tracking_ms = median_ms(times["tracking (stream)"])
    ratios = [
        f"{name} / tracking: {median_ms(times[name]) / tracking_ms:.2f}×"
        for name in ("detect every frame", "plain")
        if name in times
    ]
    print(";  ".join(ratios))
    for name, (_, results, outcomes) in streams.items():
        print(f"{name}:")
        for kind, keep in (("tracked", lambda o: o == "tracked"), ("detected", lambda o: o != "tracked")):
            chosen = [r for r, o in zip(results, outcomes) if keep(o) and not r.blink]
            stages: dict[str, list[float]] = {}
            for r in chosen:
                for stage, ms in r.timings_ms.items():
                    stages.setdefault(stage, []).append(ms)
            shown = ", ".join(f"{stage} {median_ms(v):.2f} ({median_ms(v) / yardstick:.3f}×)" for stage, v in stages.items())
            print(f"  {kind} frames ({len(chosen)}): per-stage medians (ms, CPU; × the blur): {shown}")
    _, results, outcomes = streams["tracking (stream)"]
    if len(streams) > 1:
        _, theirs, _ = list(streams.values())[1]
        same = all(
            a.gazed_id == b.gazed_id and [m.id for m in a.markers] == [m.id for m in b.markers] for a, b in zip(results, theirs)
        )
        print(f"the two trackers report the same IDs and gazed IDs on every frame: {same}")
    counts = Counter(outcomes)
    reasons = ", ".join(f"{reason}: {n}" for reason, n in counts.most_common() if reason != "tracked")
    print(f"frames tracked: {counts['tracked']}/{len(outcomes)}; detected because: {reasons}")
    identified = sum(len(r.markers) for r in results)
    print(f"markers reported per frame (mean): {identified / len(results):.2f}; blinks: {sum(r.blink for r in results)}")
    print(f"tracked markers posed (pose warm start): {dict(tracking._stage.follow_outcomes)}")
    if args.video > 0:
        time_video(library, camera, args.video, args.start, yardstick)
    return 0


def other_tracker(library, camera, path: str, warm: np.ndarray) -> Detector:
    """A detector whose tracker is the ``Tracker`` of another ``track.py`` (another version, for
    a before/after in one run), warmed up like the others."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("other_track", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    detector = Detector(library, camera)
    blur_sigma = detector.tracker.blur_sigma_px  # set from the optics by the detector
    detector.tracker = module.Tracker(detector.params.track, detector.params.glints, detector.params.identify)
    detector.tracker.blur_sigma_px = blur_sigma
    detector.process(warm, 0.0)
    detector.reset()
    return detector


def _evaluate(study: str, args):
    """One study through the evaluation's render → detect loop (``glintmarkers.evaluation``)."""
    from dataclasses import replace

    from glintmarkers.evaluation.studies import Protocol, plan, run_unit

    protocol = replace(Protocol(), participants=args.participants, study3_participants=args.participants)
    if study == "2":
        protocol = replace(protocol, sweeps=args.sweeps)
    else:
        protocol = replace(protocol, session_s=args.seconds)
    done = []
    for unit in plan([study], [args.condition], protocol):
        start = time.perf_counter()
        done.append(run_unit(unit))
        print(f"{unit.recording.label}: {done[-1].extra['frames']} frames in {time.perf_counter() - start:.0f} s", flush=True)
    return done, protocol


def bench_study2(args) -> int:
    from glintmarkers.evaluation.studies import score_study2

    done, protocol = _evaluate("2", args)
    scores = score_study2(done, protocol)
    for p, entry in scores["participants"].items():
        offset = entry["gaze_offset_px"]
        shown = "none" if offset is None else f"({offset[0]:+.1f}, {offset[1]:+.1f}) px"
        per = "  ".join(f"{t}: {100 * (v['accuracy'] or 0):5.1f}%" for t, v in entry["per_frame"]["per_target"].items())
        print(f"participant {p}: gaze offset {shown}; per-frame {per}")
    for key, label in (("per_frame", "ALL per-frame"), ("voted_5", "ALL voted (5)")):
        t = scores["pooled"][key]
        per = "  ".join(f"{k}: {100 * (v['accuracy'] or 0):5.1f}%" for k, v in t["per_target"].items())
        print(f"{label}: {per}  | wrong valid ID {100 * (t['wrong_valid_id_rate'] or 0):.2f}% of answers, "
              f"no ID {100 * (t['no_id_rate'] or 0):.2f}% of scored; not correct by stage: {t['failure_stages']}")  # fmt: skip
    pupil = scores["pooled"]["pupil"]
    print(
        f"pupil: {pupil['open_frames']} open-eye frames, centre within 1 px in {100 * (pupil['within_1px'] or 0):.2f}%, "
        f"median error {pupil['median_error_px']} px, {pupil['open_frames_flagged_blink']} flagged as blinks; "
        f"{pupil['hidden_frames_flagged_blink']}/{pupil['hidden_frames']} frames with the pupil mostly hidden flagged as blinks"
    )
    return 0


def bench_study1(args) -> int:
    from glintmarkers.evaluation.studies import score_board_study

    done, protocol = _evaluate("1", args)
    scores = score_board_study(done, protocol, "1")
    for name, d in scores["detection"].items():
        rate = 100 * d["rate"] if d["rate"] is not None else float("nan")
        print(f"{name}: board detected in {d['reported']}/{d['readable_frames']} frames with all 16 glints over the pupil "
              f"({rate:.2f}%); open-eye frames without it, by stage: {d['failure_stages']}")  # fmt: skip
    return 0


def time_video(library, camera, seconds: float, start_s: float, yardstick: float) -> None:
    """Render ``seconds`` of 4K video to a temporary file, then time decoding and decode + detection."""
    scene, person = study2(participant=0, seed=1)
    rig = person.rig(0)
    frames = int(seconds * scene.fps)
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "clip.mp4")
        writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), scene.fps, (camera.width, camera.height), isColor=False)
        for i in range(frames):
            image, _ = render_frame(
                scene, rig, start_s + i / scene.fps, np.random.default_rng([2, i]), appearance=person.appearance
            )
            writer.write(image)
        writer.release()
        print(f"video: {frames} frames ({seconds:g} s at {scene.fps:g} fps, 4K mp4v)")
        for name, luma in (("decode only (BGR, then grey)", False), ("decode only (luma plane)", True)):
            source = PrefetchSource(open_source(path), luma=luma)  # the reading thread's work, alone
            start, count = time.process_time(), 0
            for _ in source:
                count += 1
            source.close()
            per = (time.process_time() - start) * 1000.0 / count
            print(f"  {name:<34} {per:6.2f} ms CPU per frame (all threads)  = {per / yardstick:5.2f} × the blur")
        variants = (
            ("decode + detect, one thread", None),
            ("decode + detect, prefetched BGR", False),
            ("decode + detect, prefetched luma", True),
        )
        for name, luma in variants:
            detector = Detector(library, camera)
            detect_cpu = [0.0]
            process = detector.process

            def timed(image, t, process=process, detect_cpu=detect_cpu):
                start = time.thread_time()
                result = process(image, t)
                detect_cpu[0] += time.thread_time() - start
                return result

            detector.process = timed
            source = open_source(path) if luma is None else PrefetchSource(open_source(path), luma=luma)
            cpu0 = time.process_time()
            summary = run_stream(source, detector, [], prefetch=luma is not None)
            source.close()
            total = (time.process_time() - cpu0) * 1000.0 / summary.frames
            detect = detect_cpu[0] * 1000.0 / summary.frames
            other = total - detect
            # detection is one thread; the decoder's (FFmpeg's frame threads) can use both cores
            bound = min(1000.0 / detect, 2000.0 / total) if luma is not None else 1000.0 / total
            print(
                f"  {name:<34} {summary.fps:6.1f} fps sustained (wall clock, this machine now); CPU per frame: detect {detect:.2f} ms, "
                f"decode and the rest {other:.2f} ms -> {bound:.0f} fps on {'two free cores' if luma is not None else 'one free core'}"
            )


if __name__ == "__main__":
    sys.exit(main())
