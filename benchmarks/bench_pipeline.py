"""Speed and accuracy of the detection pipeline on rendered 3840×2160 frames (one core).

Three benchmarks, one command each:

- ``speed`` (below);
- ``study2``: the Study 2 replica — six 15 cm 3×3 markers at 2 m, the paper's protocol (18
  trials, frames ≥ 3 s after target onset), per-frame and 5-frame-voted gazed-ID accuracy per
  marker, wrong valid IDs reported apart, pupil centre errors and blink flags on the way;
- ``study1``: the Study 1 replica — the 4×4 board at 2, 3 and 4 m; among frames with all 16
  glints visible over the pupil, the fraction in which the board is detected, per distance.

``speed`` renders a Study 2 stream (six 3×3 markers at 2 m, participant 0) and times, over the same
frames in the same run:

- ``ours (stream)``: one :class:`Detector` over consecutive frames (the pupil region of frame
  n seeds frame n + 1, as live);
- ``ours (cold)``: the detector reset before every frame (every stage from scratch);
- ``plain``: the straightforward pipeline the design improves on — the same pupil stage, then
  DoG candidates over the whole pupil with a fixed threshold (no noise-relative threshold, no
  suppression), DBSCAN on every candidate, and IPPE on every subset reading (all anchors, up to
  two dropped glints, no homography check first, no early exit).

Prints per-stage medians, the per-frame median of each variant and the ratios plain / ours.
Optionally (``--video SECONDS``) writes a rendered 4K video and measures decode + detection fps.

Run::

    python benchmarks/bench_pipeline.py speed --frames 120 [--video 60]
    python benchmarks/bench_pipeline.py study2 --participants 10
    python benchmarks/bench_pipeline.py study1 --participants 10 --seconds 8
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from itertools import combinations

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np

from glintmarkers.bundled import open_library
from glintmarkers.pipeline.clusters import ClusterParams, cluster_glints
from glintmarkers.pipeline.detector import Detector
from glintmarkers.pipeline.glints import GlintParams, ReadableRegion, detect_glints
from glintmarkers.pipeline.identify import IdentifyParams, LayoutIndex, read_subset
from glintmarkers.pipeline.pose import solve_raw_pose
from glintmarkers.pipeline.pupil import PupilDetector, to_grey
from glintmarkers.sim import render_frame, study2

cv2.setNumThreads(1)


def render_stream(frames: int, start_s: float) -> tuple[list[np.ndarray], object]:
    scene, person = study2(participant=0, seed=1)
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
        self.glint_params = GlintParams(k_noise=0.0, min_response=2.0, min_separation=0.0, max_candidates=400)
        self.identify_params = IdentifyParams(anchor_ratio=1e9)  # every corner tried as the anchor

    def process(self, frame: np.ndarray) -> int:
        grey = to_grey(frame)
        pupil = self.pupil.detect(grey)
        if pupil.blink:
            return 0
        glints = detect_glints(grey, pupil.ellipse, self.glint_params)
        readable = ReadableRegion.of_pupil(grey, pupil)
        clusters = cluster_glints(glints, ClusterParams())
        accepted = 0
        for cluster in clusters:
            members = np.asarray(cluster.indices)
            points = np.array([glints[i].xy for i in members])
            brightness = np.array([glints[i].brightness for i in members])
            for k in range(min(2, len(members) - 4) + 1):
                for dropped in combinations(range(len(members)), k):
                    keep = np.setdiff1d(np.arange(len(members)), dropped)
                    for reading in read_subset(
                        points[keep], brightness[keep], keep, self.index, readable, self.identify_params, points[list(dropped)]
                    ):
                        layout = self.index.layout(reading.layout_ids[0])
                        patches = {(p.row, p.col): p for p in layout.patches()}
                        obj = np.array([[patches[c].x / 1000, patches[c].y / 1000, 0.0] for c in reading.cells])
                        pose = solve_raw_pose(obj, points[list(reading.glints)], self.camera)
                        accepted += pose is not None
        return accepted


def median_ms(values: list[float]) -> float:
    return statistics.median(values)


def time_variant(name: str, run, images) -> list[float]:
    times = []
    for image in images:
        start = time.perf_counter()
        run(image)
        times.append((time.perf_counter() - start) * 1000.0)
    print(f"{name:<16} median {median_ms(times):7.2f} ms/frame  (p90 {np.percentile(times, 90):7.2f} ms)")
    return times


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="bench", required=True)
    speed = sub.add_parser("speed", help="per-stage timing and the ratio against the plain pipeline")
    speed.add_argument("--frames", type=int, default=120, help="frames to render and time (≥ 100 for the Done-when figure)")
    speed.add_argument("--start", type=float, default=8.0, help="stream start time in the Study 2 scene, s")
    speed.add_argument("--video", type=float, default=0.0, metavar="SECONDS", help="also time a rendered 4K video of this length")
    s2 = sub.add_parser("study2", help="the Study 2 replica (object identification)")
    s2.add_argument("--participants", type=int, default=10)
    s2.add_argument("--sweeps", type=int, default=3)
    s2.add_argument(
        "--no-calibration",
        dest="calibrate",
        action="store_false",
        help="skip the per-participant gaze-offset calibration (offset 0)",
    )
    s1 = sub.add_parser("study1", help="the Study 1 replica (board detection per distance)")
    s1.add_argument("--participants", type=int, default=10)
    s1.add_argument("--seconds", type=float, default=8.0, help="seconds per session")
    s1.add_argument("--step", type=int, default=2, help="process every N-th frame")
    args = parser.parse_args(argv)
    return {"speed": bench_speed, "study2": bench_study2, "study1": bench_study1}[args.bench](args)


def bench_speed(args) -> int:
    library = open_library("paper-3x3")
    t0 = time.perf_counter()
    images, camera = render_stream(args.frames, args.start)
    print(f"rendered {len(images)} frames of {images[0].shape[1]}×{images[0].shape[0]} in {time.perf_counter() - t0:.1f} s")

    warm = Detector(library, camera)
    warm.process(images[0], 0.0)  # imports and caches outside the timing

    stream = Detector(library, camera)
    stage_times: dict[str, list[float]] = {}
    results = []

    def run_stream(image):
        result = stream.process(image, 0.0)
        results.append(result)
        for stage, ms in result.timings_ms.items():
            stage_times.setdefault(stage, []).append(ms)

    cold = Detector(library, camera)

    def run_cold(image):
        cold.reset()
        cold.process(image, 0.0)

    plain = PlainPipeline(library, camera)
    ours = time_variant("ours (stream)", run_stream, images)
    ours_cold = time_variant("ours (cold)", run_cold, images)
    baseline = time_variant("plain", plain.process, images)
    print("per-stage medians (ours, stream; blink frames stop after the pupil):")
    for stage, values in stage_times.items():
        print(f"  {stage:<10} {median_ms(values):7.2f} ms  over {len(values)} frames")
    identified = sum(len(r.markers) for r in results)
    print(f"markers identified per frame (mean): {identified / len(results):.2f}; blinks: {sum(r.blink for r in results)}")
    print(f"ratio plain / ours (stream): {median_ms(baseline) / median_ms(ours):.2f}×")
    print(f"ratio plain / ours (cold):   {median_ms(baseline) / median_ms(ours_cold):.2f}×")
    if args.video > 0:
        time_video(library, camera, args.video, args.start)
    return 0


def bench_study2(args) -> int:
    from glintmarkers.evaluation.scoring import Study2Score, calibrate_gaze_study2, run_study2
    from glintmarkers.pipeline.calibration import UserCalibration

    library = open_library("paper-3x3")
    total = Study2Score()
    for p in range(args.participants):
        start = time.perf_counter()
        offset = calibrate_gaze_study2(p, library) if args.calibrate else None
        calibration = None if offset is None else UserCalibration(gaze_offset_px=offset)
        score = run_study2(p, lambda camera, calibration=calibration: Detector(library, camera, calibration), sweeps=args.sweeps)
        total.merge(score)
        shown = "none" if offset is None else f"({offset[0]:+.1f}, {offset[1]:+.1f}) px"
        print(
            f"participant {p}: gaze offset {shown}; {score.per_frame.describe('per-frame')}  ({time.perf_counter() - start:.0f} s)",
            flush=True,
        )
    print(total.per_frame.describe("ALL per-frame"))
    print(total.voted.describe("ALL voted (5)"))
    pupil = total.to_dict()["pupil"]
    print(
        f"pupil: {pupil['open_frames']} open-eye frames, centre within 1 px in {100 * pupil['within_1px']:.2f}%, "
        f"median error {pupil['median_error_px']:.3f} px, {pupil['open_frames_flagged_blink']} flagged as blinks; "
        f"{total.blinks_flagged}/{total.blink_frames} frames with the pupil mostly hidden flagged as blinks"
    )
    return 0


def bench_study1(args) -> int:
    from glintmarkers.evaluation.scoring import board_detection_rate, is_open
    from glintmarkers.sim import study1

    library = open_library("paper-board-4x4")
    board_id = library.layouts[0].id
    errors = []
    for distance in (2.0, 3.0, 4.0):
        detected = eligible = 0
        for p in range(args.participants):
            for head_turn in (0.0, 20.0):
                scene, person = study1(participant=p, distance_m=distance, head_turn_deg=head_turn, seconds=args.seconds)
                rig = person.rig(0)
                detector = Detector(library, rig.camera)
                pairs = []
                for i in range(0, scene.frame_count, args.step):
                    image, truth = render_frame(
                        scene, rig, scene.frame_time(i), np.random.default_rng([p, i]), appearance=person.appearance, frame=i
                    )
                    result = detector.process(image, scene.frame_time(i))
                    pairs.append((result, truth))
                    if is_open(truth) and result.pupil.centre is not None and not result.blink:
                        errors.append(float(np.hypot(*np.subtract(result.pupil.centre, truth.pupil.ellipse.centre))))
                d, e = board_detection_rate(pairs, board_id)
                detected += d
                eligible += e
        rate = 100 * detected / eligible if eligible else float("nan")
        print(
            f"{distance:.0f} m: board detected in {detected}/{eligible} frames with all 16 glints over the pupil ({rate:.2f}%)",
            flush=True,
        )
    print(
        f"pupil centre within 1 px in {100 * np.mean(np.array(errors) <= 1.0):.2f}% of {len(errors)} open-eye frames with a pupil"
    )
    return 0


def time_video(library, camera, seconds: float, start_s: float) -> None:
    """Render ``seconds`` of 4K video to a temporary file, then time decode + detection."""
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
        detector = Detector(library, camera)
        capture = cv2.VideoCapture(path)
        count, start = 0, time.perf_counter()
        while True:
            ok, image = capture.read()
            if not ok:
                break
            detector.process(image, count / scene.fps)
            count += 1
        elapsed = time.perf_counter() - start
        capture.release()
    print(f"video: {count} frames ({seconds:g} s at {scene.fps:g} fps, 4K mp4v) decoded + detected at {count / elapsed:.1f} fps")


if __name__ == "__main__":
    sys.exit(main())
