"""Errors of the designer's library that name the parameter at fault.

A Python caller has no command-line flags, so library messages speak in parameters ("kerf 6 mm is
not smaller than the smallest patch radius"); the error carries the parameter's name, and the
command-line shell turns it into the flag that sets it ("--kerf 6 mm is not smaller …", see
:func:`flag_message`): a message that starts with the parameter's name gets the flag in its
place, one that names parameters as ``{name}`` gets each flag there, any other gets the flag
appended.

Examples
--------
>>> error = ParameterError("pocket_depth", "pocket depth must be a positive length, got -1 mm")
>>> flag_message(error)
'--pocket-depth must be a positive length, got -1 mm'
>>> both = ParameterError("code", "give either {code} or {bits}, not both", also=("bits",))
>>> str(both), flag_message(both)
('give either code or bits, not both', 'give either --code or --bits, not both')
>>> flag_message(ParameterLimit("margin", "M3 screws at the corners need a margin of 8.2 mm or more"))
'M3 screws at the corners need a margin of 8.2 mm or more (--margin)'
"""

from __future__ import annotations

from glintmarkers.errors import GlintError, UsageError

#: Parameters whose flag is not ``--`` + the name with dashes.
FLAGS = {"window_thickness": "--window", "mounting": "--mount", "overwrite": "--force"}
#: Parameters spelled otherwise than their name with spaces in a library message.
WORDS = {"overwrite": "overwrite=True"}


class _NamesParameters:
    """Mixin: the parameter at fault, and the message with the parameters it names as ``{name}``."""

    parameter: str
    template: str
    names: tuple[str, ...]

    def _name(self, parameter: str, template: str, also: tuple[str, ...]) -> str:
        self.parameter, self.template, self.names = parameter, template, (parameter, *also)
        return self.render(lambda name: WORDS.get(name, name.replace("_", " ")))

    def render(self, spell) -> str:
        """The message with each ``{name}`` spelled by ``spell(name)``."""
        text = self.template
        for name in self.names:
            text = text.replace("{" + name + "}", spell(name))
        return text


class ParameterError(_NamesParameters, UsageError):
    """A parameter value that cannot work (a usage error: exit code 2 on the command line).

    Parameters
    ----------
    parameter : str
        The keyword argument at fault (``kerf``, ``pocket_depth``).
    message : str
        What is wrong; it starts with the parameter's name in words (``pocket depth …``) when
        the sentence allows, or names parameters as ``{name}``.
    also : tuple of str
        Other parameters the message names as ``{name}``.
    """

    def __init__(self, parameter: str, message: str, *, also: tuple[str, ...] = ()):
        super().__init__(self._name(parameter, message, also))


class ParameterLimit(_NamesParameters, GlintError):
    """A design that does not fit with these parameters; the message says which to change (exit code 1)."""

    def __init__(self, parameter: str, message: str, *, also: tuple[str, ...] = ()):
        super().__init__(self._name(parameter, message, also))


def flag(parameter: str) -> str:
    """The command-line flag that sets ``parameter``: ``pocket_depth`` → ``--pocket-depth``."""
    return FLAGS.get(parameter, "--" + parameter.replace("_", "-"))


def flag_message(error: ParameterError | ParameterLimit) -> str:
    """The message of ``error`` as the command line says it: the flags in place of the parameters' names."""
    if any("{" + name + "}" in error.template for name in error.names):
        return error.render(flag)
    text, words = str(error), error.parameter.replace("_", " ")
    if text.startswith(words + " "):
        return flag(error.parameter) + text[len(words) :]
    return f"{text} ({flag(error.parameter)})"
