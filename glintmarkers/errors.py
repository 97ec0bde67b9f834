"""Exceptions shared by the toolkit.

Every error a user can cause derives from :class:`GlintError` and carries a one-line message
that names the file (where there is one), the field and the problem, so a command-line shell
can print it as it is and exit non-zero.
"""

from __future__ import annotations

from os import PathLike


class GlintError(Exception):
    """Base class for errors caused by input: bad files, bad parameters, bad layouts."""


class UsageError(GlintError):
    """A command was called with parameters that cannot work together (exit code 2)."""


class LayoutError(GlintError):
    """A marker layout breaks a geometric or coding rule (overlap, gap, code range...)."""


class CheckFailed(GlintError):
    """A verification or design check failed (exit code 3)."""


class Interrupted(KeyboardInterrupt):
    """A stop asked for by a signal (SIGINT, SIGTERM, SIGHUP): unwinds like Ctrl-C, so every
    ``finally`` closes its outputs (``glintmarkers.fileio.stop_on_signals``).

    ``signum`` is the signal's number; the shells exit with 128 + ``signum`` (130 for Ctrl-C).
    """

    def __init__(self, signum: int):
        import signal

        self.signum = signum
        self.name = signal.Signals(signum).name
        super().__init__(self.name)


class FormatError(GlintError):
    """A file is malformed, of an unknown format or of a newer version than this toolkit reads.

    Parameters
    ----------
    path : str or PathLike or None
        The file the problem was found in (``None`` for in-memory documents).
    field : str or None
        A dotted path to the offending field, e.g. ``layouts[3].pitch_mm``.
    problem : str
        What is wrong, in a few words.
    """

    def __init__(self, path: str | PathLike[str] | None, field: str | None, problem: str):
        self.path = None if path is None else str(path)
        self.field = field
        self.problem = problem
        where = self.path or "<document>"
        super().__init__(f"{where}: {problem}" if field is None else f"{where}: field '{field}': {problem}")
