"""Benchmark: build and export housings, against a plain box measured in the same run.

Usage::

    python benchmarks/bench_housing.py [--repeat 3]

The target (issue 6): a 4×4 plate (the 402 mm paper board, 16 pockets, label, chamfer) builds
and exports to STL, 3MF and STEP in under 3 s once build123d is imported. The baseline is a
plain rounded box of the same outline built and exported the same way, so the ratio says what
the pockets, label and chamfer cost on this machine, whatever its speed.
"""

from __future__ import annotations

import argparse
import statistics
import time


def _timed(action, repeat: int) -> tuple[float, float]:
    """Median wall-clock and CPU seconds of ``action`` (CPU time is robust to a busy machine)."""
    wall, cpu = [], []
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        action()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return statistics.median(wall), statistics.median(cpu)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    start = time.perf_counter()
    import build123d as bd

    import_s = time.perf_counter() - start

    from glintdesign.housing.build import build_housing
    from glintdesign.housing.export import MeshFormat, encode_part, indexed_mesh, stl_bytes
    from glintdesign.housing.files import verify_mesh
    from glintdesign.housing.options import HousingOptions, Mounting
    from glintdesign.housing.tiling import Bed
    from glintmarkers.bundled import open_layouts

    formats = tuple(MeshFormat)
    board = open_layouts("paper-board-4x4").layouts[0]
    marker = open_layouts("paper-3x3").get(10)
    side = 402.4  # the board's plate outline

    def baseline() -> None:
        box = bd.extrude(bd.RectangleRounded(side, side, 21.2), 4.0)
        encode_part(box, formats, "box")

    def housing(layout, options, bed=None):
        def run() -> None:
            for part in build_housing(layout, options, bed).parts:
                encode_part(part.solid, formats, part.name)

        return run

    plate = build_housing(board, HousingOptions()).parts[0].solid
    plate_mesh = indexed_mesh(stl_bytes(plate))

    def verify() -> None:
        verify_mesh(*plate_mesh, plate.volume, "board plate")

    cases = [
        ("plain box 402×402×4 mm (baseline)", baseline),
        ("4×4 board plate, 16 pockets + label", housing(board, HousingOptions())),
        ("4×4 board plate, screws", housing(board, HousingOptions(mounting=Mounting.SCREWS))),
        ("4×4 board, 4 tiles on a 220×220 bed", housing(board, HousingOptions(), Bed(220.0, 220.0))),
        ("3×3 paper marker id 10, default", housing(marker, HousingOptions())),
        ("4×4 board plate mesh, trimesh verification", verify),
    ]
    housing(marker, HousingOptions())()  # warm up: font loading, kernel caches
    print(f"import build123d (once per process): {import_s:.2f} s")
    print(f"median of {args.repeat}, build + export STL, 3MF, STEP (wall / CPU seconds, CPU ratio to the baseline):")
    reference = None
    results = {}
    for label, action in cases:
        wall, cpu = _timed(action, args.repeat)
        reference = reference or cpu
        results[label] = (wall, cpu)
        print(f"  {label:<40} {wall:6.3f} s / {cpu:6.3f} s   ×{cpu / reference:5.1f}")
    wall, cpu = results[cases[1][0]]
    verdict = "meets" if wall < 3.0 else "MISSES"
    print(f"4×4 plate: {wall:.2f} s wall, {cpu:.2f} s CPU: {verdict} the < 3 s target")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
