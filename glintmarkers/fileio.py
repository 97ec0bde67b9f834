"""Safe file writing: atomic replacement and an advisory lock for concurrent writers.

Every file the toolkit writes goes through :class:`AtomicOutput` (streaming writers: videos,
logs) or :func:`atomic_write_bytes` (whole documents, built on it): the data goes to a temporary
file in the destination folder, is fsynced, then renamed over the target, so a reader sees
either the old file or the new one and a crash mid-write never leaves a torn file. Without
``overwrite`` an existing file is never replaced, not even one that appears during the write.
:func:`file_lock` serialises read-modify-write cycles (two processes adding layouts to one library
at once) with an exclusive lock on a ``.lock`` file beside the target: ``fcntl.flock`` on POSIX,
``msvcrt.locking`` on Windows (where ``fcntl`` does not exist, so it is imported only there).
"""

from __future__ import annotations

import contextlib
import os
import sys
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
    output = AtomicOutput(path, overwrite=overwrite)
    try:
        output.temp.write_bytes(data)
    except BaseException:
        output.discard()
        raise
    return output.commit()


def atomic_write_text(path: str | os.PathLike[str], text: str, *, overwrite: bool = True) -> Path:
    """:func:`atomic_write_bytes` for UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"), overwrite=overwrite)


class AtomicOutput:
    """A file produced by a streaming writer (a video encoder, a line-by-line log), made atomic.

    The writer fills :attr:`temp`, a fresh temporary file in the destination's folder (its name
    keeps the destination's suffix, so encoders that pick a container by suffix still work);
    :meth:`commit` fsyncs it, gives it the mode a new file would get (or the replaced file's),
    renames it over the destination and fsyncs the folder; :meth:`discard` deletes it. Either
    leaves no temporary file behind; a second call of either is a no-op. The checks (folder
    exists, no overwrite without ``overwrite``) run in the constructor, before any work.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> out = AtomicOutput(folder / "log.txt", overwrite=False)
    >>> _ = out.temp.write_text("one line")
    >>> out.commit().read_text(), sorted(p.name for p in folder.iterdir())
    ('one line', ['log.txt'])
    """

    def __init__(self, path: str | os.PathLike[str], *, overwrite: bool = False):
        self.target = Path(path)
        if not overwrite and self.target.exists():
            raise GlintError(f"{self.target}: already exists; use --force to overwrite it")
        folder = self.target.parent if str(self.target.parent) else Path(".")
        if not folder.is_dir():
            raise GlintError(f"{self.target}: folder {folder} does not exist")
        self.folder = folder
        self.overwrite = overwrite
        fd, name = tempfile.mkstemp(prefix=f".{self.target.stem}.", suffix=f".tmp{self.target.suffix}", dir=folder)
        os.close(fd)
        self.temp = Path(name)
        self._done = False

    def commit(self) -> Path:
        """Make the temporary file the destination (durably); returns the destination."""
        if self._done:
            return self.target
        try:
            fd = os.open(self.temp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            mode = self.target.stat().st_mode & 0o777 if self.target.exists() else 0o666 & ~_umask()
            os.chmod(self.temp, mode)
            self._move_into_place()
        except OSError as error:
            self.discard()
            raise GlintError(f"{self.target}: cannot write it ({error.strerror or error})") from None
        except BaseException:
            self.discard()
            raise
        self._done = True
        _fsync_folder(self.folder)
        return self.target

    def _move_into_place(self) -> None:
        """Rename the temp file over the target; without ``overwrite``, never replace a file that
        appeared meanwhile (a hard link fails if the name exists; filesystems without hard links
        fall back to a check just before the rename)."""
        if self.overwrite:
            os.replace(self.temp, self.target)
            return
        try:
            os.link(self.temp, self.target)
        except FileExistsError:
            raise GlintError(f"{self.target}: already exists; use --force to overwrite it") from None
        except OSError:
            if self.target.exists():
                raise GlintError(f"{self.target}: already exists; use --force to overwrite it") from None
            os.replace(self.temp, self.target)
            return
        os.unlink(self.temp)

    def discard(self) -> None:
        """Delete the temporary file; the destination is left as it was."""
        self._done = True
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.temp)


@contextlib.contextmanager
def file_lock(path: str | os.PathLike[str]) -> Iterator[None]:
    """Hold an exclusive advisory lock on ``<path>.lock`` for the duration of the block.

    The lock file is left in place (removing it would race with a waiting process); it is empty
    and harmless.
    """
    lock_path = Path(f"{path}.lock")
    try:
        handle = open(lock_path, "a+b")
    except OSError as error:
        raise GlintError(f"{path}: cannot lock the file for writing ({error.strerror or error})") from None
    with handle:
        _lock(handle.fileno(), exclusive=True)
        try:
            yield
        finally:
            _lock(handle.fileno(), exclusive=False)


def _lock(fd: int, *, exclusive: bool) -> None:
    """Take (``exclusive``) or release the lock on an open file, blocking until it is free."""
    if sys.platform == "win32":
        import msvcrt

        os.lseek(fd, 0, os.SEEK_SET)  # msvcrt locks a byte range from the current position
        msvcrt.locking(fd, msvcrt.LK_LOCK if exclusive else msvcrt.LK_UNLCK, 1)
    else:
        import fcntl

        fcntl.flock(fd, fcntl.LOCK_EX if exclusive else fcntl.LOCK_UN)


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
