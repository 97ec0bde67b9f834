"""``glint-design``: the designer's command-line shell.

Subcommands each live in a ``glintdesign.commands`` module exposing ``register(subparsers)``;
heavy dependencies (reportlab, build123d, trimesh) are imported inside the handlers, so
``--help`` and the light commands start fast.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Sequence

from glintmarkers import __version__
from glintmarkers.cli_support import run_cli

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS = ("new", "show", "library", "codes", "check", "export", "sheet", "housing", "board")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="glint-design",
        description="Design, check and fabricate GlintMarkers: retroreflective markers read in the cornea.",
        epilog="Lengths take units: 15cm, 150mm, 0.15m, 6in. Exit codes: 0 ok, 1 error, 2 usage, 3 a check failed.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"glintdesign.commands.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``glint-design``; returns the exit code."""
    return run_cli("glint-design", build_parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())
