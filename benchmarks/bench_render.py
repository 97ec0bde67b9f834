"""Benchmark: rendering a 3840×2160 eye frame with one marker, on one core.

Prints the median wall-clock and CPU time of 20 renders (Study 1's 16-patch board at 3 m, all
effects on) and, as a machine-independent figure, its ratio to a baseline measured in the same
run: one full-frame ``cv2.GaussianBlur`` (σ = 2 px) of a 4K 8-bit frame. With ``--session`` it also renders and
writes a whole 900-frame Study 1 session (60 s at 15 fps, MP4) and prints the wall time.

Run: ``python benchmarks/bench_render.py [--session]``
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from glintmarkers.sim import render_frame, study1  # noqa: E402
from glintmarkers.sim.output import write_session  # noqa: E402

REPEATS = 20


def median_ms(fn, repeats: int = REPEATS) -> tuple[float, float]:
    """Median wall-clock and median CPU time of ``fn(i)`` in ms (CPU time is less sensitive to
    other processes sharing the machine)."""
    wall, cpu = [], []
    for i in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn(i)
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return 1000.0 * statistics.median(wall), 1000.0 * statistics.median(cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--session", action="store_true", help="also time a full 900-frame session written as MP4")
    args = parser.parse_args()
    cv2.setNumThreads(1)

    scene, person = study1(participant=0, distance_m=3.0, seconds=60.0)
    rig = person.rig()
    render_frame(scene, rig, 0.0, np.random.default_rng(0), appearance=person.appearance)  # warm caches

    frame = np.random.default_rng(1).integers(0, 256, (2160, 3840), dtype=np.uint8)
    baseline = median_ms(lambda i: cv2.GaussianBlur(frame, (0, 0), 2.0))
    render = median_ms(lambda i: render_frame(scene, rig, i / 15.0, np.random.default_rng(i), appearance=person.appearance))
    print(f"baseline  cv2.GaussianBlur 3840x2160 uint8 sigma=2: median {baseline[0]:6.1f} ms wall, {baseline[1]:6.1f} ms CPU")
    print(
        f"render    3840x2160, one 16-patch marker:          median {render[0]:6.1f} ms wall, {render[1]:6.1f} ms CPU"
        f"  ({render[0] / baseline[0]:.2f}x baseline; target <= 80 ms)"
    )

    if args.session:
        with tempfile.TemporaryDirectory() as folder:
            start, start_cpu = time.perf_counter(), time.process_time()
            out = write_session(scene, rig, person, folder)
            seconds, cpu = time.perf_counter() - start, time.process_time() - start_cpu
            size = os.path.getsize(out.video) / 1e6
        print(
            f"session   {out.frames} frames rendered and written as MP4 ({size:.0f} MB): {seconds:.1f} s wall "
            f"({seconds / out.frames * 1000:.1f} ms/frame), {cpu:.1f} s CPU over render + encoder threads; "
            "target < 120 s"
        )


if __name__ == "__main__":
    main()
