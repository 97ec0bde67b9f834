"""Benchmark: writing the sticker sheet of the bundled 32-code paper-3x3 library on A4 (dots),
and as whole markers (one 15 cm marker per A4 page).

Times the whole ``glint-design sheet`` path (load the library, pack, build the page model,
render, write atomically) for each format, and, as a baseline measured in the same run on the
same machine, a bare reportlab canvas that draws the same circles and nothing else. Prints
medians, the ratio to the baseline, and whether the whole sheet is written in under 2 s.

Run: ``python benchmarks/bench_sheet.py [--repeat 5]``
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


def write_sheet(folder: Path, fmt: str, mode: str = "patches") -> int:
    """The full command path once; returns the number of sheets."""
    from glintdesign.export import RenderOptions, page_format
    from glintdesign.export.output import render_document, write_files
    from glintdesign.export.sheets import SheetOptions, pack_sheets, sheet_document
    from glintmarkers.bundled import open_layouts

    library = open_layouts("paper-3x3")
    plan = pack_sheets(library.layouts, SheetOptions(page_format("a4"), mode=mode))
    files = render_document(sheet_document(plan, library.name), folder / "sheet", fmt, RenderOptions())
    write_files(files, overwrite=True)
    return plan.sheet_count


def baseline(folder: Path) -> None:
    """A bare reportlab PDF of the same 208 circles (no packing, frame, text or checks)."""
    from reportlab.lib.units import mm
    from reportlab.pdfgen.canvas import Canvas

    canvas = Canvas(str(folder / "baseline.pdf"), pagesize=(210 * mm, 297 * mm), invariant=1)
    for i in range(208):
        canvas.circle((20 + (i % 13) * 14) * mm, (30 + (i // 13) * 14) * mm, 6 * mm)
    canvas.showPage()
    canvas.save()


def median_time(action, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        action()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        cold_start = time.perf_counter()
        sheets = write_sheet(folder, "pdf")  # first call: imports, font loading
        cold = time.perf_counter() - cold_start
        base = median_time(lambda: baseline(folder), args.repeat)
        print(f"paper-3x3 (32 markers, 208 patches) on A4: {sheets} sheets")
        print(f"baseline (bare reportlab, 208 circles): {base * 1000:.1f} ms")
        print(f"pdf first call (imports, fonts):       {cold * 1000:.1f} ms")
        for mode in ("patches", "markers"):
            for fmt in ("pdf", "svg", "dxf"):
                took = median_time(lambda fmt=fmt, mode=mode: write_sheet(folder, fmt, mode), args.repeat)
                verdict = "yes" if took < 2.0 else "NO"
                print(f"{mode:>8} {fmt}: {took * 1000:7.1f} ms  ratio to baseline {took / base:6.1f}x  under 2 s: {verdict}")


if __name__ == "__main__":
    main()
