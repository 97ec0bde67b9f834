"""Accuracy and speed of the pupil stage (``glintmarkers.pipeline.pupil``), one core, CPU time.

Two benchmarks, one command each:

- ``accuracy``: the real NIR fixture (``../shared/fixtures/nir-eyes/pure-open-eye.png``): the
  centre's distance to PuRe's published result (as published and with its pixel convention
  undone) and to an independent PuRe build (the fixture's README), and the axes; then rendered Study 2 streams under an imaging condition (default
  ``realistic``: defocus, motion blur, MJPEG, lashes, stray lights, pupil refraction) at
  640×480 and 3840×2160 (the same scene, the camera's intrinsics scaled), the detector run in
  stream mode as live, scored against the renderer's true pupil ellipse on the open-eye frames
  (pupil ≥ 99.9 % uncovered): median and 90th-percentile centre error, the share within
  0.5 px, the median relative error of the axes, open frames wrongly flagged as blinks, and
  blink frames (the pupil mostly hidden) rightly flagged.
  Errors are in the frame's own pixels and, for 4K, also in 640-wide pixels (÷ 6) so the two
  resolutions compare at one scale.
- ``speed``: a rendered 4K Study 2 stream; on each frame in turn, one full-frame Gaussian blur
  (σ = 2 px, the yardstick), the pupil stage in stream mode (the region tracked from the last
  frame) and from scratch (coarse search every frame); each one's median CPU time and ratio to
  the blur's median in the same run.

Run::

    python benchmarks/bench_pupil.py accuracy [--participants 3] [--frames 30] [--condition realistic]
    python benchmarks/bench_pupil.py speed [--frames 60]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np

from glintmarkers.pipeline.pupil import PupilDetector, to_grey
from glintmarkers.sim import render_frame, study2
from glintmarkers.sim.realism import CONDITIONS, apply_conditions

cv2.setNumThreads(1)

FIXTURE = Path(__file__).resolve().parents[1] / ".." / "shared" / "fixtures" / "nir-eyes" / "pure-open-eye.png"
#: PuRe's published centre for the fixture, and an independent PuRe build's (fixtures README).
PURE_PUBLISHED = (347.73, 259.92)
PURE_INDEPENDENT = (348.0, 260.5)
#: PuRe's preprocessing shrinks a 640×480 frame by this factor and scales the centre back by its
#: inverse without the pixel-centre offset: −(1/f − 1)/2 = −0.94 px per axis
#: (``tests/glintmarkers/test_pupil.py::test_published_pure_centre_carries_the_shrunk_frames_pixel_convention``).
PURE_SHRINK = math.sqrt(192 * 192 / (640 * 480))
PURE_PUBLISHED_ALIGNED = tuple(c - 0.5 + 0.5 / PURE_SHRINK for c in PURE_PUBLISHED)
#: Stream start in the Study 2 scene (s): gaze settled on the first target.
START_S = 8.0


def bench_fixture() -> None:
    if not FIXTURE.exists():
        print(f"real fixture: {FIXTURE} not available, skipped")
        return
    pupil = PupilDetector().detect(cv2.imread(str(FIXTURE)))
    e = pupil.ellipse
    published, independent = math.dist(e.centre, PURE_PUBLISHED), math.dist(e.centre, PURE_INDEPENDENT)
    aligned = math.dist(e.centre, PURE_PUBLISHED_ALIGNED)
    print(
        f"real fixture: centre ({e.cx:.2f}, {e.cy:.2f}), axes {e.minor:.2f}×{e.major:.2f}, confidence "
        f"{pupil.confidence:.3f}; {published:.2f} px from PuRe's published centre ({aligned:.2f} px with its pixel "
        f"centres aligned), {independent:.2f} px from the independent PuRe build; the two PuRe runs are "
        f"{math.dist(PURE_PUBLISHED_ALIGNED, PURE_INDEPENDENT):.2f} px apart (aligned)",
        flush=True,
    )


def rendered_stream(participant: int, size: tuple[int, int], frames: int, condition: str):
    """``(image, truth)`` of ``frames`` consecutive frames of participant's Study 2 session at ``size``."""
    scene, person = study2(participant=participant, seed=1, sweeps=1)
    rig = person.rig(0)
    rig = rig.with_camera(rig.camera.scaled(*size))
    scene, appearance, settings = apply_conditions(scene, person, CONDITIONS[condition])
    for i in range(frames):
        t = START_S + i / scene.fps
        yield render_frame(
            scene, rig, t, np.random.default_rng([participant, i]), appearance=appearance, settings=settings, frame=i
        )


def bench_accuracy(args) -> int:
    bench_fixture()
    for size in ((640, 480), (3840, 2160)):
        errors, axis_errors, flagged, open_frames, closed, caught = [], [], 0, 0, 0, 0
        for participant in range(args.participants):
            detector = PupilDetector()
            for image, truth in rendered_stream(participant, size, args.frames, args.condition):
                pupil = detector.detect(image)
                if truth.blinking:
                    closed += 1
                    caught += pupil.blink
                if truth.blinking or truth.pupil.visible_fraction < 0.999:
                    continue
                open_frames += 1
                if pupil.blink:
                    flagged += 1
                    continue
                true = truth.pupil.ellipse
                errors.append(math.dist(pupil.centre, true.centre))
                axis_errors.extend(abs(a / b - 1.0) for a, b in zip(sorted(pupil.ellipse.axes), sorted(true.axes)))
        scale = size[0] / 640
        median, p90 = statistics.median(errors), float(np.percentile(errors, 90))
        within = np.mean(np.asarray(errors) <= 0.5 * scale)
        print(
            f"{size[0]}×{size[1]} {args.condition}, {args.participants} participants × {args.frames} frames, "
            f"{open_frames} open: centre error median {median:.3f} px ({median / scale:.3f} px at 640 wide), 90th "
            f"percentile {p90:.3f} px, worst {max(errors):.3f} px; within 0.5 px at 640 wide: {100 * within:.1f}%; axes median "
            f"{100 * statistics.median(axis_errors):.2f}% off; open frames flagged as blinks {flagged}; blink frames "
            f"(pupil mostly hidden) flagged as blinks {caught}/{closed}",
            flush=True,
        )
    return 0


def cpu_ms(run, *args) -> float:
    start = time.thread_time()
    run(*args)
    return 1000.0 * (time.thread_time() - start)


def bench_speed(args) -> int:
    frames = [to_grey(image) for image, _ in rendered_stream(0, (3840, 2160), args.frames, "clean")]
    stream, scratch = PupilDetector(), PupilDetector()

    def from_scratch(grey):
        scratch.reset()
        return scratch.detect(grey)

    times = {"blur": [], "pupil (stream)": [], "pupil (from scratch)": []}
    for grey in frames:
        times["blur"].append(cpu_ms(cv2.GaussianBlur, grey, (0, 0), 2.0))
        times["pupil (stream)"].append(cpu_ms(stream.detect, grey))
        times["pupil (from scratch)"].append(cpu_ms(from_scratch, grey))
    yardstick = statistics.median(times["blur"])
    for name, values in times.items():
        median = statistics.median(values)
        print(
            f"{name}: median {median:.2f} ms, 90th percentile {np.percentile(values, 90):.2f} ms, worst "
            f"{max(values):.2f} ms; {median / yardstick:.3f}× the blur ({len(values)} 4K frames, CPU time, one core)"
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="bench", required=True)
    accuracy = sub.add_parser("accuracy", help="real fixture against PuRe; rendered frames against the true ellipse")
    accuracy.add_argument("--participants", type=int, default=3)
    accuracy.add_argument("--frames", type=int, default=30, help="consecutive frames per participant and resolution")
    accuracy.add_argument("--condition", default="realistic", choices=sorted(CONDITIONS), help="imaging condition")
    speed = sub.add_parser("speed", help="the pupil stage on a 4K stream beside a full-frame blur")
    speed.add_argument("--frames", type=int, default=60)
    args = parser.parse_args(argv)
    return {"accuracy": bench_accuracy, "speed": bench_speed}[args.bench](args)


if __name__ == "__main__":
    raise SystemExit(main())
