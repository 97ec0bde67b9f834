"""``glint-markers``: the runtime's command-line shell.

Subcommands each live in a ``glintmarkers.commands`` module exposing ``register(subparsers)``;
heavy work is imported inside the handlers so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Sequence

from glintmarkers import __version__
from glintmarkers.cli_support import run_cli

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS = ("templates", "run", "calibrate", "fit_shared", "view", "params", "camera", "demo", "simulate", "evaluate", "score")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="glint-markers",
        description="Recognise GlintMarkers in eye-camera images: identity, gaze target, orientation, distance.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"glintmarkers.commands.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``glint-markers``; returns the exit code."""
    return run_cli("glint-markers", build_parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())
