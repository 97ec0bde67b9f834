"""Errors of the designer's library that name the parameter at fault.

A Python caller has no command-line flags, so library messages speak in parameters ("kerf 6 mm is
not smaller than the smallest patch radius"); the error carries the parameter's name, and the
command-line shell turns it into the flag that sets it ("--kerf 6 mm is not smaller …", see
:func:`flag_message`).

Examples
--------
>>> error = ParameterError("pocket_depth", "pocket depth must be a positive length, got -1 mm")
>>> flag_message(error)
'--pocket-depth must be a positive length, got -1 mm'
>>> flag_message(ParameterLimit("margin", "M3 screws at the corners need a margin of 8.2 mm or more"))
'M3 screws at the corners need a margin of 8.2 mm or more (--margin)'
"""

from __future__ import annotations

from glintmarkers.errors import GlintError, UsageError

#: Parameters whose flag is not ``--`` + the name with dashes.
FLAGS = {"window_thickness": "--window", "mounting": "--mount", "bed": "--bed", "page": "--page", "ids": "--ids"}


class ParameterError(UsageError):
    """A parameter value that cannot work (a usage error: exit code 2 on the command line).

    Parameters
    ----------
    parameter : str
        The keyword argument at fault (``kerf``, ``pocket_depth``).
    message : str
        What is wrong; it starts with the parameter's name in words (``pocket depth …``) when
        the sentence allows.
    """

    def __init__(self, parameter: str, message: str):
        super().__init__(message)
        self.parameter = parameter


class ParameterLimit(GlintError):
    """A design that does not fit with these parameters; the message says which to change (exit code 1)."""

    def __init__(self, parameter: str, message: str):
        super().__init__(message)
        self.parameter = parameter


def flag(parameter: str) -> str:
    """The command-line flag that sets ``parameter``: ``pocket_depth`` → ``--pocket-depth``."""
    return FLAGS.get(parameter, "--" + parameter.replace("_", "-"))


def flag_message(error: ParameterError | ParameterLimit) -> str:
    """The message of ``error`` as the command line says it: the flag in place of the parameter's name."""
    text, words = str(error), error.parameter.replace("_", " ")
    if text.startswith(words + " "):
        return flag(error.parameter) + text[len(words) :]
    return f"{text} ({flag(error.parameter)})"
