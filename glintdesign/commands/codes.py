"""``glint-design codes``: search an ID code family and write it as a layout library."""

from __future__ import annotations

import argparse

from glintdesign.commands.fabrication import add_progress_arguments
from glintdesign.commands.options import add_geometry_options, geometry_arguments
from glintmarkers.cli_support import json_output_path, print_json


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "codes",
        help="search an ID code family with a guaranteed Hamming distance and write it as a library",
        description=(
            "Search a family of ID codes for an N×N grid (N = 2–4) whose codes differ in at least d cells, "
            "optionally also from every quarter-turn of every code (--rotation-aware: a misread anchor gives no "
            "valid wrong ID) and with a fixed dot count (--constant-weight: any single missed or extra glint is "
            "detected). Writes one layout per code, IDs 0..n-1, and prints the family size and its distance "
            "histogram recomputed from the file written."
        ),
    )
    parser.add_argument("--grid", type=int, required=True, metavar="N", help="cells per side, 2–4")
    parser.add_argument(
        "--min-distance", type=int, default=1, metavar="D", help="minimum Hamming distance (default 1: every code)"
    )
    parser.add_argument("--rotation-aware", action="store_true", help="keep codes ≥ D from every quarter-turn of every code")
    parser.add_argument("--constant-weight", type=int, metavar="W", help="every code has exactly W bit dots")
    add_geometry_options(parser, span_example="24cm")
    parser.add_argument("--name", default="", help="layout name prefix (layout i is named NAME<i>) and library name")
    parser.add_argument("--iterations", type=int, default=None, metavar="N", help="local-search rounds (default 2000)")
    parser.add_argument("--time-budget", type=float, default=None, metavar="SECONDS", help="cap on the search time (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the local search (default 0)")
    parser.add_argument("-o", "--output", help="library file to write (default codes-NxN-dD.json)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output file")
    parser.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
    add_progress_arguments(parser)
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from glintdesign import codes
    from glintdesign.commands.fabrication import progress_printer
    from glintdesign.design import design_layout
    from glintmarkers.errors import GlintError
    from glintmarkers.library import load_library, save_library

    _check_search_options(args)
    spec = codes.FamilySpec(
        grid=args.grid,
        min_distance=args.min_distance,
        rotation_aware=args.rotation_aware,
        constant_weight=args.constant_weight,
    )
    # Everything that can be refused is refused before the search (which may take its whole budget):
    # the geometry (a layout is validated with every cell filled, so code 0 stands for every code)
    # and an existing output file.
    design_layout(grid=args.grid, code=0, **geometry_arguments(args))
    path = json_output_path(args.output, _default_stem(spec))
    if path.exists() and not args.force:
        raise GlintError(f"{path}: already exists; use --force to overwrite it")
    progress = progress_printer(args, "codes")
    try:
        family = codes.search_family(
            spec,
            iterations=codes.DEFAULT_ITERATIONS if args.iterations is None else args.iterations,
            time_budget_s=codes.DEFAULT_TIME_BUDGET_S if args.time_budget is None else args.time_budget,
            seed=args.seed,
            progress=progress,
        )
    finally:
        if progress is not None:
            progress.close()
    if not family.codes:
        raise GlintError(f"no code satisfies {spec.describe()}; lower --min-distance or drop a constraint")
    library = codes.family_library(
        family, name_prefix=args.name, library_name=args.name or _default_stem(spec), **geometry_arguments(args)
    )
    violations = codes.verify_family([layout.code for layout in library], spec)
    if violations:
        raise GlintError(f"the family found breaks its specification: {'; '.join(violations)}")
    save_library(library, path, overwrite=args.force)
    written = [layout.code for layout in load_library(path)]
    summary = _summary(family, written, str(path))
    print_json(summary) if args.json else print(_describe(summary))
    return 0


def _check_search_options(args: argparse.Namespace) -> None:
    import math

    from glintmarkers.errors import UsageError

    if args.iterations is not None and args.iterations < 0:
        raise UsageError(f"--iterations must be a whole number ≥ 0, got {args.iterations}")
    if args.time_budget is not None and not (math.isfinite(args.time_budget) and args.time_budget > 0):
        raise UsageError(f"--time-budget must be a positive number of seconds, got {args.time_budget:g}")
    if args.seed < 0:
        raise UsageError(f"--seed must be a whole number ≥ 0, got {args.seed}")


def _default_stem(spec) -> str:
    """``codes-4x4-d4``, ``codes-3x3-d2-rot-w3``: the default file stem and library name of a family."""
    rotation = "-rot" if spec.rotation_aware else ""
    weight = f"-w{spec.constant_weight}" if spec.constant_weight is not None else ""
    return f"codes-{spec.grid}x{spec.grid}-d{spec.min_distance}{rotation}{weight}"


def _summary(family, written: list[int], path: str) -> dict:
    from glintdesign import codes

    spec = family.spec
    return {
        "path": path,
        "spec": {
            "grid": spec.grid,
            "bits": spec.n_bits,
            "min_distance": spec.min_distance,
            "rotation_aware": spec.rotation_aware,
            "constant_weight": spec.constant_weight,
        },
        "size": len(written),
        "best_known": family.best_known,
        "method": family.method,
        "search_rounds": family.iterations,
        "stopped_by_time_budget": family.stopped_by_time,
        "seconds": round(family.seconds, 3),
        "min_distance": codes.min_distance(written),
        "rotation_distance": codes.rotation_distance(written, spec.grid),
        "histogram": {str(distance): pairs for distance, pairs in codes.distance_histogram(written).items()},
    }


def _describe(summary: dict) -> str:
    spec = summary["spec"]
    best = summary["best_known"]
    optimum = ""
    if best is not None:
        optimum = f"; the known optimum is {best}" + (" (reached)" if summary["size"] >= best else "")
    lines = [
        f"Wrote {summary['path']}: {summary['size']} codes, {spec['grid']}×{spec['grid']} grid ({spec['bits']} ID bits), "
        f"d ≥ {spec['min_distance']}"
        + (", rotation-aware" if spec["rotation_aware"] else "")
        + (f", {spec['constant_weight']} bit dots each" if spec["constant_weight"] is not None else "")
        + optimum,
        f"  found by {summary['method']} in {summary['seconds']:.2f} s"
        + (" (stopped by the time budget)" if summary["stopped_by_time_budget"] else ""),
        f"  minimum distance {summary['min_distance']}"
        + (f", to quarter-turns {summary['rotation_distance']}" if summary["rotation_distance"] is not None else ""),
        "  distance histogram (recomputed from the file):",
        *(f"    {distance:>3}: {pairs} pairs" for distance, pairs in summary["histogram"].items()),
    ]
    return "\n".join(lines)
