"""Documented, serialisable settings records: every pipeline parameter is a field with a doc.

A stage's settings are a frozen dataclass deriving from :class:`Params` whose fields are made
with :func:`setting`: default, unit and a sentence saying what the value does and why it has its
default. From the fields alone come :meth:`Params.to_dict` / :meth:`Params.from_dict` (plain
JSON, nested records included, unknown or mistyped fields refused with a one-line
:class:`~glintmarkers.errors.FormatError`), :func:`load_params` / :func:`save_params` for
``glint-markers run --params FILE``, and :func:`parameter_table`, from which
``docs/parameters.md`` is generated (``python -m glintmarkers.params > docs/parameters.md``; a
test keeps the file equal to the fields), so no default is ever restated by hand.

Examples
--------
>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Blur(Params):
...     sigma: float = setting(1.5, "px", "Gaussian blur of the spot.")
...     passes: int = setting(2, "", "How often the blur is applied.")
>>> Blur().to_dict()
{'sigma': 1.5, 'passes': 2}
>>> Blur.from_dict({"sigma": 2})
Blur(sigma=2.0, passes=2)
>>> Blur.from_dict({"sigma": "wide"})
Traceback (most recent call last):
...
glintmarkers.errors.FormatError: <document>: field 'sigma': must be a number, got 'wide'
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import types
import typing
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from glintmarkers.errors import FormatError

PARAMS_FORMAT = "glintmarkers.params"
PARAMS_VERSION = 1

P = TypeVar("P", bound="Params")


def setting(default: Any, unit: str, doc: str) -> Any:
    """A documented dataclass field: ``default``, its ``unit`` (``""`` when dimensionless) and ``doc``.

    Tuples and nested :class:`Params` records are immutable, so they are safe defaults; a nested
    record's default is made fresh per instance.
    """
    metadata = {"unit": unit, "doc": doc}
    if isinstance(default, Params):
        return dataclasses.field(default_factory=lambda: default, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


class Params:
    """Base of the settings records (subclasses are frozen dataclasses of :func:`setting` fields)."""

    #: One line for the generated docs: what the record sets.
    title: ClassVar[str] = ""

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values of every field (nested records as objects, tuples as lists)."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls: type[P], document: Any, *, path: str | os.PathLike[str] | None = None, where: str = "") -> P:
        """A record from :meth:`to_dict`'s shape; missing fields keep their defaults.

        Raises :class:`~glintmarkers.errors.FormatError` naming ``path`` and the dotted field for
        an unknown field or a value of the wrong type (``bool`` is not a number here).
        """
        if not isinstance(document, dict):
            raise FormatError(path, where or None, "must be an object of settings")
        hints = typing.get_type_hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(document) - set(fields))
        if unknown:
            raise FormatError(path, _join(where, unknown[0]), f"unknown setting of {cls.__name__}")
        values = {name: _coerce(hints[name], value, path, _join(where, name)) for name, value in document.items()}
        try:
            return cls(**values)
        except (ValueError, TypeError) as error:
            raise FormatError(path, where or None, str(error)) from None

    @classmethod
    def fields_doc(cls) -> list[tuple[str, str, str, str]]:
        """``(name, default, unit, doc)`` of every field; nested records as one row pointing to their table."""
        rows = []
        defaults = cls()
        for f in dataclasses.fields(cls):
            value = getattr(defaults, f.name)
            shown = f"see {type(value).__name__}" if isinstance(value, Params) else json.dumps(_plain(value), ensure_ascii=False)
            rows.append((f.name, shown, f.metadata.get("unit", ""), f.metadata.get("doc", "")))
        return rows


def _join(where: str, name: str) -> str:
    return f"{where}.{name}" if where else name


def _plain(value: Any) -> Any:
    if isinstance(value, Params):
        return value.to_dict()
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value


def _coerce(hint: Any, value: Any, path: Any, where: str) -> Any:
    """``value`` checked (and converted: int → float, list → tuple) against the field's type hint."""
    origin = typing.get_origin(hint)
    if isinstance(hint, type) and issubclass(hint, Params):
        return hint.from_dict(value, path=path, where=where)
    if origin in (types.UnionType, typing.Union):
        options = [h for h in typing.get_args(hint) if h is not type(None)]
        if value is None and len(options) < len(typing.get_args(hint)):
            return None
        return _coerce(options[0], value, path, where)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, list | tuple):
            raise FormatError(path, where, f"must be a list, got {value!r}")
        inner = args[0] if len(args) == 2 and args[1] is Ellipsis else None
        if inner is None and len(args) != len(value):
            raise FormatError(path, where, f"must be a list of {len(args)} values, got {len(value)}")
        return tuple(_coerce(inner or args[i], v, path, f"{where}[{i}]") for i, v in enumerate(value))
    if hint is bool:
        if not isinstance(value, bool):
            raise FormatError(path, where, f"must be true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise FormatError(path, where, f"must be a whole number, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise FormatError(path, where, f"must be a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise FormatError(path, where, f"must be a string, got {value!r}")
        return value
    raise FormatError(path, where, f"cannot read a setting of type {hint!r}")


def save_params(params: Params, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Write ``params`` as a versioned JSON document (atomically)."""
    from glintmarkers.fileio import atomic_write_text

    document = {"format": PARAMS_FORMAT, "version": PARAMS_VERSION, "type": type(params).__name__, **params.to_dict()}
    return atomic_write_text(path, json.dumps(document, indent=2, ensure_ascii=False) + "\n", overwrite=overwrite)


def load_params(cls: type[P], path: str | os.PathLike[str]) -> P:
    """Read a document written by :func:`save_params` (any subset of the fields) as a ``cls``."""
    from glintmarkers.formats import read_json_file

    document = read_json_file(path)
    if not isinstance(document, dict) or document.get("format") != PARAMS_FORMAT:
        raise FormatError(path, "format", f"must be {PARAMS_FORMAT!r}")
    if document.get("version") != PARAMS_VERSION:
        raise FormatError(path, "version", f"must be {PARAMS_VERSION}, got {document.get('version')!r}")
    if document.get("type", cls.__name__) != cls.__name__:
        raise FormatError(path, "type", f"holds {document.get('type')!r} settings, not {cls.__name__}")
    body = {k: v for k, v in document.items() if k not in ("format", "version", "type")}
    return cls.from_dict(body, path=path)


def parameter_table(root: type[Params]) -> str:
    """Markdown tables of ``root`` and every record nested in it: name, default, unit, what and why."""
    seen: list[type[Params]] = []

    def collect(cls: type[Params]) -> None:
        if cls in seen:
            return
        seen.append(cls)
        defaults = cls()
        for f in dataclasses.fields(cls):
            value = getattr(defaults, f.name)
            if isinstance(value, Params):
                collect(type(value))

    collect(root)
    out = []
    for cls in seen:
        out += [f"## `{cls.__name__}` ({cls.__module__})", ""]
        if cls.title:
            out += [cls.title, ""]
        out += ["| setting | default | unit | what and why |", "| --- | --- | --- | --- |"]
        for name, default, unit, doc in cls.fields_doc():
            out.append(f"| `{name}` | `{default}` | {unit} | {doc} |")
        out.append("")
    return "\n".join(out)


def generated_docs(root: type[Params]) -> str:
    """The text of ``docs/parameters.md`` for ``root`` (the detector's ``DetectorParams``), generated from the fields."""
    return "\n".join(
        [
            "# Detector parameters",
            "",
            "Generated from the settings records by `python -m glintmarkers.params > docs/parameters.md`;",
            "do not edit by hand (a test compares this file with the fields). Save the defaults with",
            "`glint-markers params -o params.json`, edit any subset of them, and run with",
            "`glint-markers run ... --params params.json`; from Python, `DetectorParams.from_dict(...)`.",
            "",
            parameter_table(root),
        ]
    )


def _main(argv: list[str]) -> int:
    """``python -m glintmarkers.params [module:Class]``: print the generated parameter docs."""
    import importlib

    module, _, name = (argv[0] if argv else "glintmarkers.pipeline.detector:DetectorParams").partition(":")
    this = importlib.import_module("glintmarkers.params")  # not __main__: the records derive from that module's Params
    print(this.generated_docs(getattr(importlib.import_module(module), name)), end="")
    return 0


if __name__ == "__main__":
    import sys

    raise SystemExit(_main(sys.argv[1:]))
