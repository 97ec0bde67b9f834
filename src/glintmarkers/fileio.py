"""Safe file writing: atomic replacement and an advisory lock for concurrent writers.

Every file the toolkit writes goes through :func:`atomic_write_bytes`: the data goes to a
temporary file in the destination folder, is flushed and fsynced, then renamed over the target,
so a reader sees either the old file or the new one and a crash mid-write never leaves a torn
file. :func:`file_lock` serialises read-modify-write cycles (two processes adding layouts to one
library at once) with ``fcntl.flock`` on a ``.lock`` file beside the target.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from glintmarkers.errors import GlintError


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *, overwrite: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, rename).

    Parameters
    ----------
    path : path-like
        The destination. Its folder must exist.
    data : bytes
        The complete new content.
    overwrite : bool
        When ``False``, refuse to replace an existing file (the CLI's no-``--force`` rule).

    Returns
    -------
    Path
        The destination path.
    """
    target = Path(path)
    if not overwrite and target.exists():
        raise GlintError(f"{target}: already exists; use --force to overwrite it")
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise GlintError(f"{target}: folder {folder} does not exist")
    fd, temp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        if target.exists():
            os.chmod(temp_name, target.stat().st_mode & 0o777)
        else:
            os.chmod(temp_name, 0o666 & ~_umask())
        os.replace(temp_name, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temp_name)
        raise
    _fsync_folder(folder)
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str, *, overwrite: bool = True) -> Path:
    """:func:`atomic_write_bytes` for UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"), overwrite=overwrite)


@contextlib.contextmanager
def file_lock(path: str | os.PathLike[str]) -> Iterator[None]:
    """Hold an exclusive advisory lock on ``<path>.lock`` for the duration of the block.

    The lock file is left in place (removing it would race with a waiting process); it is empty
    and harmless.
    """
    lock_path = Path(f"{path}.lock")
    with open(lock_path, "a+b") as handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def _fsync_folder(folder: Path) -> None:
    """Make the rename durable; folders cannot be fsynced on every platform, which is harmless."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
