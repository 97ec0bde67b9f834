"""What both command-line shells share: length arguments, error reporting and exit codes.

The shells are thin: they parse arguments, call the library API and print a summary. Errors
caused by input become one line on stderr and one exit code, the same in every subcommand of
both shells (:data:`EXIT_CODES`, the README's table):

====  =====================================================================================
0     success (``check``: every check passed or warned)
1     the work cannot be done: an input file is missing, unreadable or malformed, an output
      exists (without ``--force``) or cannot be written, an input cannot be decoded, a
      library and a change to it conflict
2     the command line is wrong: an unknown or missing option, a value outside its range or
      not a number, options that conflict or describe an impossible marker, an output that
      is an input or another output
3     a check or verification failed (``check``)
130   stopped by Ctrl-C (SIGINT); 143 by SIGTERM, 129 by SIGHUP (128 + the signal's number):
      live outputs keep every frame written, sets of files are not written, nothing is torn
====  =====================================================================================

Library errors speak in parameters (:class:`~glintmarkers.errors.LayoutError` from building a
marker out of the options is a usage error); third-party libraries are kept quiet (OpenCV's and
FFmpeg's own log lines would otherwise come before, and contradict, our one-line message).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from glintmarkers.errors import CheckFailed, GlintError, LayoutError, UsageError
from glintmarkers.units import parse_length, parse_size

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_CHECK_FAILED = 3
#: 128 + the signal's number, the shell convention: 130 for Ctrl-C.
EXIT_INTERRUPTED = 130
#: Every exit code and what it means (the README's table is this one).
EXIT_CODES = {
    EXIT_OK: "success (check: every check passed or warned)",
    EXIT_ERROR: (
        "the work cannot be done: a missing, unreadable or malformed input file, an output that exists "
        "(without --force) or cannot be written, an undecodable input, a library conflict"
    ),
    EXIT_USAGE: (
        "the command line is wrong: an unknown or missing option, a value out of range, options that "
        "conflict or describe an impossible marker, an output that is an input"
    ),
    EXIT_CHECK_FAILED: "a check failed (check)",
    EXIT_INTERRUPTED: "stopped by Ctrl-C (SIGINT); 143 for SIGTERM, 129 for SIGHUP",
}
#: Environment that keeps OpenCV and its FFmpeg backend from printing their own log lines.
QUIET_THIRD_PARTY = {"OPENCV_LOG_LEVEL": "OFF", "OPENCV_FFMPEG_LOGLEVEL": "-8"}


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
    """Parse ``argv``, run the chosen subcommand's ``handler`` and map errors to exit codes.

    Stop signals unwind the handler like Ctrl-C (:func:`glintmarkers.fileio.stop_on_signals`),
    so every output is finished or removed; argparse's own errors exit 2 like ours.
    """
    from glintmarkers.fileio import stop_on_signals

    quiet_third_party()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        with stop_on_signals():
            return int(handler(args) or EXIT_OK)
    except BaseException as error:
        return exit_code_for(prog, error)


def exit_code_for(prog: str, error: BaseException) -> int:
    """Print ``error`` as one line and return its exit code (the table above); other errors are raised again.

    A stop that a library swallowed (some catch ``BaseException`` around optional imports) and
    that then surfaced as another error is reported as the stop it was.
    """
    from glintmarkers.fileio import stopped_by

    signum = stopped_by()
    if isinstance(error, KeyboardInterrupt) or (signum is not None and isinstance(error, Exception)):
        signum = getattr(error, "signum", signum) or 2  # a bare KeyboardInterrupt is Ctrl-C
        import signal

        print(f"{prog}: stopped by {signal.Signals(signum).name}", file=sys.stderr)
        return 128 + signum
    if isinstance(error, UsageError):
        return _fail(prog, "error", error, EXIT_USAGE)
    if isinstance(error, LayoutError):  # a marker the options describe breaks a rule (file errors are FormatErrors)
        return _fail(prog, "error", error, EXIT_USAGE)
    if isinstance(error, CheckFailed):
        return _fail(prog, "check failed", error, EXIT_CHECK_FAILED)
    if isinstance(error, GlintError):
        return _fail(prog, "error", error, EXIT_ERROR)
    if isinstance(error, BrokenPipeError):
        return EXIT_OK
    if isinstance(error, MemoryError):
        print(f"{prog}: error: out of memory (the input is larger than this machine can hold)", file=sys.stderr)
        return EXIT_ERROR
    if isinstance(error, OSError):  # disk full, permission denied, a folder where a file should be...
        where = f"{error.filename}: " if error.filename else ""
        print(f"{prog}: error: {where}{plain_numbers(error.strerror or str(error))}", file=sys.stderr)
        return EXIT_ERROR
    raise error


def _fail(prog: str, kind: str, error: Exception, code: int) -> int:
    print(f"{prog}: {kind}: {plain_numbers(str(error))}", file=sys.stderr)
    return code


_NUMPY_SCALAR = re.compile(r"\bnp\.(?:float|int|uint|bool_?)\d*\(([^()]*)\)")


def plain_numbers(message: str) -> str:
    """A message with numpy scalar reprs written as plain numbers (the last line of defence).

    >>> plain_numbers("pitch must be positive, got np.float64(-2.5)")
    'pitch must be positive, got -2.5'
    """
    return _NUMPY_SCALAR.sub(r"\1", message)


def quiet_third_party() -> None:
    """Keep OpenCV and FFmpeg from printing their own log lines (a user's setting wins).

    The variables are read when OpenCV starts its logger and its FFmpeg backend, so this runs
    before any command imports cv2; an OpenCV already imported is quietened through its API.
    """
    for name, value in QUIET_THIRD_PARTY.items():
        os.environ.setdefault(name, value)
    cv2 = sys.modules.get("cv2")
    if cv2 is not None and os.environ["OPENCV_LOG_LEVEL"] == "OFF":
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
