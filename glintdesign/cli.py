"""``glint-design``: the designer's command-line shell.

Subcommands each live in a ``glintdesign.commands`` module exposing ``register(subparsers)``;
heavy dependencies (reportlab, build123d, trimesh) are imported inside the handlers, so
``--help`` and the light commands start fast. The library's errors name parameters
(:mod:`glintdesign.errors`); every handler is wrapped so they reach the user naming the flag.
"""

from __future__ import annotations

import argparse
import functools
import importlib
from collections.abc import Callable, Sequence

from glintmarkers import __version__
from glintmarkers.cli_support import run_cli

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS = ("new", "show", "library", "codes", "check", "export", "sheet", "kerf_test", "housing", "board")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="glint-design",
        description="Design, check and fabricate GlintMarkers: retroreflective markers read in the cornea.",
        epilog=(
            "Lengths take units: 15cm, 150mm, 0.15m, 6in. Exit codes: 0 ok, 1 error, 2 usage, 3 a check failed, "
            "130/143/129 stopped by SIGINT/SIGTERM/SIGHUP (the README's table)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"glintdesign.commands.{name}").register(subparsers)
    _add_flag_hints(parser)
    return parser


def _add_flag_hints(parser: argparse.ArgumentParser) -> None:
    """Wrap the handler of every (sub)command so parameter errors name their flag."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for command in action.choices.values():
                handler = command.get_default("handler")
                if handler is not None:
                    command.set_defaults(handler=_flag_hints(handler))
                _add_flag_hints(command)


def _flag_hints(handler: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    from glintdesign.errors import ParameterError, ParameterLimit, flag_message

    @functools.wraps(handler)
    def run(args: argparse.Namespace) -> int:
        try:
            return handler(args)
        except (ParameterError, ParameterLimit) as error:
            raise type(error)(error.parameter, flag_message(error)) from None

    return run


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``glint-design``; returns the exit code."""
    return run_cli("glint-design", build_parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())
