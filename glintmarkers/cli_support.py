"""What both command-line shells share: length arguments, error reporting and exit codes.

The shells are thin: they parse arguments, call the library API and print a summary. Errors
caused by input become one line on stderr and an exit code: 0 ok, 1 runtime error (bad file,
impossible layout), 2 usage (bad or missing arguments), 3 a check or verification failed.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from glintmarkers.errors import CheckFailed, GlintError, UsageError
from glintmarkers.units import parse_length, parse_size

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_CHECK_FAILED = 3


def length_arg(what: str, *, allow_zero: bool = False) -> Callable[[str], float]:
    """An argparse ``type`` that reads a length with a unit and returns millimetres.

    ``allow_zero`` accepts a zero length (kerfs, gaps, margins, clearances).
    """
    return _argparse_type(lambda text: parse_length(text, what=what, allow_zero=allow_zero), what, "length")


def size_arg(what: str, *, bare_unit: str | None = None) -> Callable[[str], tuple[float, float]]:
    """An argparse ``type`` that reads ``WxH`` with units (see :func:`glintmarkers.units.parse_size`)."""
    return _argparse_type(lambda text: parse_size(text, what=what, bare_unit=bare_unit), what, "size")


def _argparse_type(parse: Callable[[str], Any], what: str, name: str) -> Callable[[str], Any]:
    """Wrap a parser raising :class:`UsageError` as an argparse ``type`` (argparse names the option itself)."""

    def parse_argument(text: str) -> Any:
        try:
            return parse(text)
        except UsageError as error:
            raise argparse.ArgumentTypeError(str(error).removeprefix(f"{what}: ")) from None

    parse_argument.__name__ = name  # argparse says "invalid length value" for other errors
    return parse_argument


def json_output_path(path: str | None, default_stem: str) -> Path:
    """The file a command writes: ``path`` (``.json`` added when it has no suffix) or ``<default_stem>.json``."""
    target = Path(path) if path else Path(f"{default_stem}.json")
    return target if target.suffix else target.with_suffix(".json")


def print_json(document: Any) -> None:
    """Print a machine-readable result on stdout."""
    print(json.dumps(document, indent=2, ensure_ascii=False))


def run_cli(prog: str, parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse ``argv``, run the chosen subcommand's ``handler`` and map errors to exit codes."""
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        return int(handler(args) or EXIT_OK)
    except UsageError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except CheckFailed as error:
        print(f"{prog}: check failed: {error}", file=sys.stderr)
        return EXIT_CHECK_FAILED
    except GlintError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return EXIT_OK
    except OSError as error:  # disk full, permission denied, a folder where a file should be...
        where = f"{error.filename}: " if error.filename else ""
        print(f"{prog}: error: {where}{error.strerror or error}", file=sys.stderr)
        return EXIT_ERROR
