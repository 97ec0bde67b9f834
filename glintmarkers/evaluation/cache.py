"""A content-addressed cache of evaluated recordings.

Rendering and detecting a 4K frame takes about 0.1 s of CPU; a full evaluation is ~10⁵ frames.
What a recording yields (the detector's results, the truth, the failure stage of each frame) is
stored under the SHA-256 of everything that determines it: the :class:`Recording`, the frames
asked for, the detector's parameters, library and pose method, the calibration used, and the
source of every module the renderer and the detector run (any code change misses the cache).
Frames themselves are not kept: a lossless 4K frame is ≈ 4.5 MB and takes longer to write than
to render again.

Each entry is a folder ``<root>/<key[:2]>/<key>/`` holding ``results.jsonl`` and
``truth.jsonl`` (the same files ``glint-markers score`` reads) and ``extra.json``; entries are
written to a temporary folder and renamed into place, so a reader never sees a torn entry.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import glintmarkers

#: Packages and modules whose source is part of every key (what renders and what detects).
_SOURCE_SKIP = ("evaluation", "commands", "cli.py", "cli_support.py")


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """SHA-256 over the source of the renderer, the detector, the shared model and bundled libraries."""
    root = Path(glintmarkers.__file__).parent
    digest = hashlib.sha256()
    files = sorted(p for p in root.rglob("*") if p.suffix in (".py", ".json") and "__pycache__" not in p.parts)
    templates = Path(__file__).resolve().parents[2] / "templates"
    if templates.is_dir():
        files += sorted(templates.rglob("*.json"))
    for path in files:
        rel = path.relative_to(root) if path.is_relative_to(root) else path.name
        if str(rel).split(os.sep)[0] in _SOURCE_SKIP:
            continue
        digest.update(str(rel).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def key_of(document: dict[str, Any]) -> str:
    """The cache key of a JSON-able description (the code version is added)."""
    text = json.dumps({"code": code_version(), **document}, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


class Cache:
    """Entries of evaluated recordings under ``root`` (``None``: a cache that never hits)."""

    def __init__(self, root: str | os.PathLike[str] | None):
        self.root = None if root is None else Path(root)

    def folder(self, key: str) -> Path | None:
        return None if self.root is None else self.root / key[:2] / key

    def get(self, key: str) -> tuple[str, str, dict] | None:
        """(results.jsonl text, truth.jsonl text, extra) of an entry, or ``None``."""
        folder = self.folder(key)
        if folder is None or not (folder / "extra.json").is_file():
            return None
        try:
            return (
                (folder / "results.jsonl").read_text(encoding="utf-8"),
                (folder / "truth.jsonl").read_text(encoding="utf-8"),
                json.loads((folder / "extra.json").read_text(encoding="utf-8")),
            )
        except (OSError, json.JSONDecodeError):
            return None  # a damaged entry is a miss; it is rewritten

    def put(self, key: str, results: str, truth: str, extra: dict) -> None:
        folder = self.folder(key)
        if folder is None:
            return
        folder.parent.mkdir(parents=True, exist_ok=True)
        temp = Path(tempfile.mkdtemp(prefix=f".{key[:8]}-", dir=folder.parent))
        try:
            (temp / "results.jsonl").write_text(results, encoding="utf-8")
            (temp / "truth.jsonl").write_text(truth, encoding="utf-8")
            (temp / "extra.json").write_text(json.dumps(extra), encoding="utf-8")
            if folder.exists():
                shutil.rmtree(folder)
            os.replace(temp, folder)
        except BaseException:
            shutil.rmtree(temp, ignore_errors=True)
            raise
