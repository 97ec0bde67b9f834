"""Command-line options shared by the subcommands that make layouts (``new``, ``codes``)."""

from __future__ import annotations

import argparse
from typing import Any

from glintmarkers.cli_support import length_arg
from glintmarkers.layout import Corner


def add_geometry_options(parser: argparse.ArgumentParser, *, span_example: str) -> None:
    """Add --span/--pitch/--patch/--anchor/--anchor-corner/--min-gap (lengths with units)."""
    parser.add_argument(
        "--span", type=length_arg("--span"), help=f"centre-to-centre distance of adjacent corners, e.g. {span_example}"
    )
    parser.add_argument("--pitch", type=length_arg("--pitch"), help="centre-to-centre distance of adjacent cells, e.g. 75mm")
    parser.add_argument("--patch", type=length_arg("--patch"), help="corner and bit patch diameter (default by pitch)")
    parser.add_argument("--anchor", type=length_arg("--anchor"), help="orientation anchor diameter (default by pitch)")
    parser.add_argument(
        "--anchor-corner", choices=[c.value for c in Corner], default=Corner.TOP_RIGHT.value, help="default: top-right"
    )
    parser.add_argument(
        "--min-gap",
        type=length_arg("--min-gap", allow_zero=True),
        help="smallest edge gap between patches (default max(2mm, 25%% of the patch))",
    )


def geometry_arguments(args: argparse.Namespace) -> dict[str, Any]:
    """The parsed geometry options as keyword arguments of :func:`glintdesign.design.design_layout`."""
    return {
        "span": args.span,
        "pitch": args.pitch,
        "patch_diameter": args.patch,
        "anchor_diameter": args.anchor,
        "anchor_corner": Corner(args.anchor_corner),
        "min_gap": args.min_gap,
    }
