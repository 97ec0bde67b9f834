"""What the fabrication commands share: page and cutter options, materials, and progress on stderr.

``export``, ``sheet``, ``kerf-test`` and ``housing`` read the same options the same way. Long
steps (a library's housings, a big export, a check of many markers) report progress on stderr
once they have run :data:`PROGRESS_DELAY_S` seconds, when stderr is a terminal; ``--progress``
asks for it anyway (one line per step when stderr is not a terminal), ``--no-progress`` silences it.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import TextIO

from glintmarkers.cli_support import length_arg

#: A step reports progress only once it has run this long (unless asked with --progress), and then
#: at most every this often on a terminal (ten times less often in a log).
PROGRESS_DELAY_S = 2.0
PROGRESS_INTERVAL_S = 0.2
DEFAULT_MARGIN_MM = 10.0


def add_page_arguments(parser: argparse.ArgumentParser, *, kerf: bool = True) -> None:
    """``--page``, ``--margin``, ``--svg-profile``, ``--print-then-cut``, ``--printer-scale``, ``--kerf``, ``--material``."""
    parser.add_argument("--page", default="a4", help="a4, a3, letter, legal, 12x12in, 12x24in or WxH<unit> (default a4)")
    parser.add_argument(
        "--margin",
        type=length_arg("--margin", allow_zero=True),
        help="blank margin on every side (default 10mm; a cricut mat: 0.25in, its usable area)",
    )
    parser.add_argument(
        "--svg-profile",
        choices=["standard", "cricut"],
        default="standard",
        help="SVG flavour: standard (mm, every layer) or cricut (inches at 72/in, cut and draw layers on the mat's usable area)",
    )
    parser.add_argument(
        "--print-then-cut",
        choices=["silhouette", "cricut"],
        help="lay pages out for print then cut: Silhouette Type 1 registration marks, or Cricut's Print Then Cut area",
    )
    parser.add_argument(
        "--printer-scale", default="1.0,1.0", metavar="X,Y", help="PDF scale correction for a printer that measured off"
    )
    if kerf:
        parser.add_argument(
            "--kerf",
            type=length_arg("--kerf", allow_zero=True),
            help="cut width to compensate, e.g. 0.1mm (default: the material's, else none)",
        )
    add_material_argument(parser)


def add_material_argument(parser: argparse.ArgumentParser) -> None:
    from glintdesign.materials import MATERIALS

    parser.add_argument("--material", help=f"sheeting preset: {', '.join(MATERIALS)}")


def add_progress_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--progress", action="store_true", help="report progress on stderr even when it is not a terminal")
    group.add_argument("--no-progress", action="store_true", help="no progress on stderr")


def pages(args: argparse.Namespace, *, svg: bool):
    """The ``PageFormat`` of the printed outputs and of the SVG cut files, and the render options."""
    from glintdesign.export import RenderOptions, page_format
    from glintdesign.export.profiles import mat_page, print_then_cut_page
    from glintdesign.export.writers import parse_printer_scale

    page = page_format(args.page, margin=DEFAULT_MARGIN_MM if args.margin is None else args.margin)
    render = RenderOptions(
        svg_profile=args.svg_profile,
        printer_scale=parse_printer_scale(args.printer_scale),
        print_then_cut=args.print_then_cut,
    )
    if args.print_then_cut:
        page = print_then_cut_page(page, args.print_then_cut)
        return page, page, render
    if svg and args.svg_profile == "cricut":
        return page, mat_page(page, args.margin), render
    return page, page, render


def single_file(args: argparse.Namespace):
    """For a command writing one document to ``-o FILE``: the target, its format, its page, the
    render options and the kerf (``--kerf``, else the material's, else 0)."""
    from pathlib import Path

    from glintdesign.export import check_formats
    from glintmarkers.errors import UsageError

    target = Path(args.output)
    if not target.suffix:
        raise UsageError(f"-o {args.output}: give a file name ending in .pdf, .svg or .dxf")
    fmt = check_formats([target.suffix])[0]
    printed, svg_page, render = pages(args, svg=fmt == "svg")
    _, kerf = material_and_kerf(args)
    return target, fmt, svg_page if fmt == "svg" else printed, render, kerf


def material_and_kerf(args: argparse.Namespace):
    """The ``--material`` preset (or ``None``) and the kerf: ``--kerf``, else the material's, else 0."""
    from glintdesign.materials import material

    preset = material(args.material) if args.material else None
    kerf = args.kerf if getattr(args, "kerf", None) is not None else (preset.kerf if preset else 0.0)
    return preset, kerf


class ProgressPrinter:
    """``progress(done, total, what)`` printed on a stream: a rewritten line on a terminal, else one line per step.

    Quiet for the first :data:`PROGRESS_DELAY_S` seconds unless ``eager``, so short runs print nothing;
    after that at most one update per :data:`PROGRESS_INTERVAL_S` (the last step always shows).
    """

    def __init__(self, task: str, stream: TextIO, *, terminal: bool, eager: bool = False):
        self.task, self.stream, self.terminal = task, stream, terminal
        self.delay = 0.0 if eager else PROGRESS_DELAY_S
        self.start = time.monotonic()
        self.last = -float("inf")
        self.shown = 0

    def __call__(self, done: int, total: int, what: str) -> None:
        now = time.monotonic()
        elapsed = now - self.start
        interval = PROGRESS_INTERVAL_S if self.terminal else 10 * PROGRESS_INTERVAL_S
        if elapsed < self.delay or (done < total and now - self.last < interval):
            return
        self.last = now
        line = f"{self.task}: {done}/{total} ({what}), {elapsed:.0f} s"
        if self.terminal:
            self.stream.write("\r" + line.ljust(self.shown))
            self.shown = max(self.shown, len(line))
        else:
            self.stream.write(line + "\n")
            self.shown = 1
        self.stream.flush()

    def close(self) -> None:
        """End the rewritten line (on a terminal) once the task is done."""
        if self.terminal and self.shown:
            self.stream.write("\n")
            self.stream.flush()


def progress_printer(args: argparse.Namespace, task: str) -> ProgressPrinter | None:
    """The progress printer the command's flags and stderr ask for, or ``None``."""
    if getattr(args, "no_progress", False):
        return None
    terminal = sys.stderr.isatty()
    if not (terminal or getattr(args, "progress", False)):
        return None
    return ProgressPrinter(task, sys.stderr, terminal=terminal, eager=getattr(args, "progress", False))
