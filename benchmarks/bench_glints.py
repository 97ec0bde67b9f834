"""Cost of the glint stage on rendered 3840×2160 frames, and the frames where it makes junk.

Two benchmarks, one command each:

- ``speed``: the ``bench_pipeline.py speed`` stream (Study 2, six 3×3 markers at 2 m,
  participant 0, from 8 s at 15 fps). On every frame in turn, in CPU time on one core
  (``time.thread_time``), with the pupil the detector found: one full-frame Gaussian blur
  (σ = 2 px, the yardstick), the glint stage (``detect_glints``) and the detector from
  scratch (reset before the frame, tracking off). With ``--against FILE`` another version of
  ``glintmarkers/pipeline/glints.py`` (e.g. main's) is loaded beside this one and timed on the
  same frames in the same turn, so the ratio between them is measured under the same load.
  Prints medians, the ratios to the blur and the glints found by each.
- ``frame``: one frame of that stream (``--frame 114``: the saccade frame whose streaks made
  ≈ 580 candidates) through the detector from scratch with tracking off, the best of
  ``--repeats`` runs: its stage times, glint count, markers and rejections, beside its
  neighbours'.

Run::

    git show main:glintmarkers/pipeline/glints.py > /tmp/glints_main.py  # another version to time beside
    python benchmarks/bench_glints.py speed --frames 30 [--against /tmp/glints_main.py]
    python benchmarks/bench_glints.py frame --frame 114
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2
import numpy as np

from glintmarkers.bundled import open_library
from glintmarkers.pipeline.detector import Detector, DetectorParams
from glintmarkers.pipeline.glints import detect_glints
from glintmarkers.pipeline.pupil import to_grey
from glintmarkers.pipeline.track import TrackParams
from glintmarkers.sim import render_frame, study2

cv2.setNumThreads(1)


def render(indices: list[int], start_s: float, fps: float) -> tuple[list[np.ndarray], object]:
    """Frames ``indices`` of the ``bench_pipeline.py speed`` stream (the same scene, times and noise seeds)."""
    scene, person = study2(participant=0, seed=1, fps=fps)
    rig = person.rig(0)
    images = []
    for i in indices:
        image, _ = render_frame(
            scene, rig, start_s + i / scene.fps, np.random.default_rng([1, i]), appearance=person.appearance, frame=i
        )
        images.append(image)
    return images, rig.camera


def cpu_ms(run, *args, **kwargs) -> tuple[float, object]:
    """CPU time (ms) of this thread running ``run(*args, **kwargs)``, and its result."""
    start = time.thread_time()
    out = run(*args, **kwargs)
    return (time.thread_time() - start) * 1000.0, out


def load_glints(path: str):
    """Another version of the glint module, loaded under its own name beside this one."""
    spec = importlib.util.spec_from_file_location("glints_against", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"{path}: not a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def bench_speed(args) -> int:
    library = open_library("paper-3x3")
    images, camera = render(list(range(args.frames)), args.start, args.fps)
    Detector.clock = staticmethod(time.thread_time)
    detector = Detector(library, camera, params=DetectorParams(track=TrackParams(enabled=False)))
    scales = detector.scales
    variants = {"glints": detect_glints}
    if args.against:
        variants[f"glints ({Path(args.against).parent.parent.parent.name or args.against})"] = load_glints(
            args.against
        ).detect_glints
    times: dict[str, list[float]] = {"blur (4K, σ 2 px)": [], **{name: [] for name in variants}, "from scratch": []}
    counts: dict[str, list[int]] = {name: [] for name in variants}
    for image in images:
        detector.reset()
        detector.process(image, 0.0)  # warm caches; the pupil the stages see
        detector.reset()
        result = detector.process(image, 0.0)
        grey = to_grey(image)
        times["blur (4K, σ 2 px)"].append(cpu_ms(cv2.GaussianBlur, image, (0, 0), 2.0)[0])
        for name, run in variants.items():
            if result.blink:
                continue
            ms, glints = cpu_ms(run, grey, result.pupil.ellipse, None, scales, dark_below=result.pupil.dark_below)
            times[name].append(ms)
            counts[name].append(len(glints))
        detector.reset()
        times["from scratch"].append(cpu_ms(detector.process, image, 0.0)[0])
    blur = statistics.median(times["blur (4K, σ 2 px)"])
    print(
        f"{len(images)} frames of {images[0].shape[1]}×{images[0].shape[0]} from {args.start:g} s at {args.fps:g} fps; CPU time, one core"
    )
    for name, values in times.items():
        found = f"  glints per frame (median) {statistics.median(counts[name]):.0f}" if name in counts else ""
        print(
            f"{name:<28} median {statistics.median(values):7.2f} ms  p90 {np.percentile(values, 90):7.2f}  worst {max(values):7.2f}"
            f"   = {statistics.median(values) / blur:5.2f} × the blur{found}"
        )
    names = list(variants)
    if len(names) == 2:
        ratio = statistics.median(a / b for a, b in zip(times[names[0]], times[names[1]]))
        print(f"{names[0]} / {names[1]}: median per-frame ratio {ratio:.2f}")
    return 0


def bench_frame(args) -> int:
    library = open_library("paper-3x3")
    indices = [args.frame - 1, args.frame, args.frame + 1]
    images, camera = render(indices, args.start, args.fps)
    Detector.clock = staticmethod(time.thread_time)
    detector = Detector(library, camera, params=DetectorParams(track=TrackParams(enabled=False)))
    for index, image in zip(indices, images):
        runs = []
        for _ in range(args.repeats):
            detector.reset()
            runs.append(cpu_ms(detector.process, image, index / args.fps))
        total, result = min(runs, key=lambda run: run[0])
        blur = min(cpu_ms(cv2.GaussianBlur, image, (0, 0), 2.0)[0] for _ in range(3))
        stages = ", ".join(f"{stage} {ms:.1f}" for stage, ms in result.timings_ms.items())
        reasons = sorted({f"{r.stage}/{r.reason}" for r in result.rejected})
        print(
            f"frame {index}: {total:.1f} ms ({total / blur:.2f} × the blur, {blur:.1f} ms); stages (ms, CPU): {stages}; "
            f"glints {result.glint_count}; markers {[m.id for m in result.markers]}; rejected {len(result.rejected)} {reasons}"
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="bench", required=True)
    speed = sub.add_parser("speed", help="the glint stage's CPU time per 4K frame beside the blur and the detector")
    speed.add_argument("--frames", type=int, default=30, help="frames of the stream to time")
    speed.add_argument("--against", default="", metavar="FILE", help="another glints.py timed beside this one (e.g. main's)")
    frame = sub.add_parser("frame", help="one frame's stage times, beside its neighbours")
    frame.add_argument("--frame", type=int, default=114, help="index in the stream (114: the saccade frame)")
    frame.add_argument("--repeats", type=int, default=3, help="runs per frame; the quickest is shown")
    for p in (speed, frame):
        p.add_argument("--start", type=float, default=8.0, help="stream start time in the Study 2 scene, s")
        p.add_argument("--fps", type=float, default=15.0, help="frame rate of the stream")
    args = parser.parse_args(argv)
    return {"speed": bench_speed, "frame": bench_frame}[args.bench](args)


if __name__ == "__main__":
    sys.exit(main())
