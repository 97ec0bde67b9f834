"""Safe file writing: atomic files, atomic sets of files, live streams, locks and clean stops.

Three ways to write and a lock, one promise: a reader, or the next command, never finds a torn
file, and a stop (Ctrl-C, SIGTERM, SIGHUP, an error) leaves no temporary file behind.

:class:`AtomicOutput` and :func:`atomic_write_bytes`
    One file: the data goes to a temporary file in the destination folder, is fsynced, then
    renamed over the target, so a reader sees the old file or the new one. Writing through a
    symbolic link updates the file it points to and keeps the link.
:class:`StagedFiles`
    A set of files that must appear together (an export, a housing, a simulated session): they
    are written into a hidden staging folder and moved into place as a set. A destination
    folder that does not exist yet appears complete in one rename, even if the process is
    killed; into an existing folder the files are moved one by one with stop signals held off,
    and a set cut short by a hard kill is finished by the next write into that folder.
:class:`StreamingOutput`
    A live log (``run --jsonl``): written to its final name as it goes, one whole record per
    ``write`` system call, so ``tail -f`` follows it and every stop leaves complete lines only.
:func:`file_lock`
    Serialises read-modify-write cycles (two processes adding layouts to one library) with an
    exclusive lock on a ``.lock`` file beside the target: ``fcntl.flock`` on POSIX,
    ``msvcrt.locking`` on Windows (where ``fcntl`` does not exist, so it is imported only there).

Without ``overwrite`` an existing file is never replaced, not even one that appears during the
write. :func:`stop_on_signals` turns SIGTERM and SIGHUP into the same unwinding as Ctrl-C
(:class:`~glintmarkers.errors.Interrupted`), :func:`held_signals` keeps a stop from landing
in the middle of a commit, and :func:`block_stop_signals` keeps them out of a worker thread.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

from glintmarkers.errors import GlintError, Interrupted, UsageError

PathLike = str | os.PathLike[str]

#: Signals that stop a command cleanly (those the platform has).
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))
#: Name prefix of staging folders inside an existing destination folder.
STAGING_PREFIX = ".glint-staging-"
_COMMIT_MARKER = "COMMIT"

_held = 0  # depth of held_signals() sections
_pending: int | None = None  # a stop signal that arrived while held
_stopping = False  # a stop has been raised; later signals are ignored while it unwinds
_stopped_by: int | None = None  # the signal of the stop raised in the last stop_on_signals() block
#: Temporary files and staging folders made and not yet committed or discarded. Each is added in
#: the same held section that creates it, so a stop can never orphan one: whatever a stop cut
#: short is removed when the stop_on_signals() block ends.
_uncommitted: set[Path] = set()


# ---- signals ----------------------------------------------------------------------------------
def _on_signal(signum: int, frame: object) -> None:
    global _pending, _stopping, _stopped_by
    if _stopping:
        return
    if _held:
        _pending = signum
        return
    _stopping, _stopped_by = True, signum
    raise Interrupted(signum)


def stopped_by() -> int | None:
    """The signal whose stop was raised in the last :func:`stop_on_signals` block, or ``None``.

    A library that catches ``BaseException`` (some do, around optional imports) can swallow the
    stop and fail later with an unrelated error; the shell asks this to report the stop instead.
    """
    return _stopped_by


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within the block, SIGINT, SIGTERM and SIGHUP raise :class:`~glintmarkers.errors.Interrupted`.

    The exception unwinds the stack like Ctrl-C, so every ``finally`` runs: streams are flushed,
    staged files and temporary files are removed. A second signal while the first one unwinds is
    ignored, so it cannot cut the clean-up short. Outside the main thread this does nothing
    (Python handles signals in the main thread only).
    """
    global _pending, _stopping, _stopped_by
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, _on_signal) for signum in STOP_SIGNALS}
    _pending, _stopping, _stopped_by = None, False, None
    try:
        yield
    finally:
        remove_uncommitted()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        _pending, _stopping = None, False


def remove_uncommitted() -> None:
    """Delete every temporary file and staging folder not committed or discarded (a stop cut its writer short)."""
    for path in list(_uncommitted):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)
        _uncommitted.discard(path)


def block_stop_signals() -> None:
    """Block the stop signals in the calling thread (a worker thread's first call).

    Python acts on a signal only in the main thread, but the kernel delivers a signal sent to the
    process to any thread that does not block it; one delivered to a worker interrupts that
    worker's system call instead. A worker that blocks them leaves them all to the main thread.
    Does nothing where the platform has no ``pthread_sigmask`` (Windows).
    """
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)


@contextlib.contextmanager
def held_signals() -> Iterator[None]:
    """Hold stop signals off for the block (a commit); one that arrived is raised right after it."""
    global _held, _pending, _stopping, _stopped_by
    _held += 1
    try:
        yield
    finally:
        _held -= 1
        if not _held and _pending is not None:
            signum, _pending = _pending, None
            _stopping, _stopped_by = True, signum
            raise Interrupted(signum)


# ---- checks -----------------------------------------------------------------------------------
def real_target(path: PathLike) -> Path:
    """The file a write to ``path`` must change: the end of its symbolic links, else ``path`` itself."""
    path = Path(path)
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def check_outputs(outputs: Sequence[tuple[str, PathLike]], inputs: Sequence[tuple[str, PathLike]] = ()) -> None:
    """Refuse outputs that are the same file as each other or as an input, before any work starts.

    ``outputs`` and ``inputs`` pair a label (the option, e.g. ``--csv``) with a path; symbolic
    links and hard links count as the same file.

    Raises
    ------
    UsageError
        Naming both options and the path.
    """
    seen: list[tuple[str, PathLike]] = []
    for label, path in outputs:
        for other_label, other in [*seen, *inputs]:
            if same_file(path, other):
                role = "another output" if (other_label, other) in seen else "an input"
                raise UsageError(
                    f"{label} {path}: the same file as {other_label} {other} ({role}); write it elsewhere"
                    + (" (--force never overwrites an input)" if role == "an input" else "")
                )
        seen.append((label, path))


def check_targets(targets: Iterable[PathLike], *, overwrite: bool = False, inputs: Sequence[tuple[str, PathLike]] = ()) -> None:
    """Refuse a set of output files before any work: two naming one file, one that is an input,
    a folder, one under a file, or (without ``overwrite``) one that exists.

    Commands that build expensive outputs (housings, sessions) call this before building anything;
    :class:`StagedFiles` calls it again when it starts.
    """
    seen: set[str] = set()
    for target in map(Path, targets):
        key = os.path.realpath(target)
        if key in seen:
            raise GlintError(f"{target}: two outputs would have this name (do two markers share an ID and name?)")
        seen.add(key)
        if target.is_dir():
            raise GlintError(f"{target}: is a folder, not a file")
        if not overwrite and (target.exists() or target.is_symlink()):
            raise GlintError(f"{target}: already exists; use --force to overwrite it")
        for label, path in inputs:
            if same_file(target, path):
                raise UsageError(f"{target}: would overwrite the input {label} {path}; write it elsewhere")
        parent = _folder_of(target)
        while not parent.exists() and parent != _folder_of(parent):
            parent = _folder_of(parent)
        if not parent.is_dir():
            raise GlintError(f"{target}: {parent} is a file, not a folder")


def same_file(a: PathLike, b: PathLike) -> bool:
    """Whether two paths name one file (links followed), existing or not."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _folder_of(target: Path) -> Path:
    return target.parent if str(target.parent) else Path(".")


# ---- one file ---------------------------------------------------------------------------------
def atomic_write_bytes(path: PathLike, data: bytes, *, overwrite: bool = True) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, rename).

    Parameters
    ----------
    path : path-like
        The destination. Its folder must exist. A symbolic link is followed: its target is
        replaced and the link stays.
    data : bytes
        The complete new content.
    overwrite : bool
        When ``False``, refuse to replace an existing file (the CLI's no-``--force`` rule).

    Returns
    -------
    Path
        The destination path, as given.
    """
    output = AtomicOutput(path, overwrite=overwrite)
    try:
        output.temp.write_bytes(data)
    except OSError as error:  # a full disk: name the destination, not the temporary file
        output.discard()
        raise GlintError(f"{output.target}: cannot write it ({error.strerror or error})") from None
    except BaseException:
        output.discard()
        raise
    return output.commit()


def atomic_write_text(path: PathLike, text: str, *, overwrite: bool = True) -> Path:
    """:func:`atomic_write_bytes` for UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"), overwrite=overwrite)


class AtomicOutput:
    """A file produced by a streaming writer (a video encoder), made atomic.

    The writer fills :attr:`temp`, a fresh temporary file in the destination's folder (its name
    keeps the destination's suffix, so encoders that pick a container by suffix still work);
    :meth:`commit` fsyncs it, gives it the mode a new file would get (or the replaced file's),
    renames it over the destination and fsyncs the folder; :meth:`discard` deletes it. Either
    leaves no temporary file behind; a second call of either is a no-op. The checks (folder
    exists, no overwrite without ``overwrite``) run in the constructor, before any work. A
    destination that is a symbolic link is written through: the file it points to is replaced.
    Errors name the destination as given, never the temporary file.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> out = AtomicOutput(folder / "log.txt", overwrite=False)
    >>> _ = out.temp.write_text("one line")
    >>> out.commit().read_text(), sorted(p.name for p in folder.iterdir())
    ('one line', ['log.txt'])
    """

    def __init__(self, path: PathLike, *, overwrite: bool = False):
        self.target = Path(path)
        self._real = real_target(self.target)
        if self._real.is_dir():
            raise GlintError(f"{self.target}: is a folder, not a file")
        if not overwrite and (self._real.exists() or self.target.is_symlink()):
            raise GlintError(f"{self.target}: already exists; use --force to overwrite it")
        folder = _folder_of(self._real)
        if not folder.is_dir():
            raise GlintError(f"{self.target}: folder {_folder_of(self.target)} does not exist")
        self.folder = folder
        self.overwrite = overwrite
        self._done = False
        with held_signals():
            try:
                fd, name = tempfile.mkstemp(prefix=f".{self._real.stem}.", suffix=f".tmp{self._real.suffix}", dir=folder)
            except OSError as error:
                raise GlintError(
                    f"{self.target}: cannot write in {_folder_of(self.target)} ({error.strerror or error})"
                ) from None
            self.temp = Path(name)
            _uncommitted.add(self.temp)
            os.close(fd)

    def commit(self) -> Path:
        """Make the temporary file the destination (durably); returns the destination."""
        if self._done:
            return self.target
        with held_signals():
            try:
                _fsync_file(self.temp)
                mode = self._real.stat().st_mode & 0o777 if self._real.exists() else 0o666 & ~_umask()
                os.chmod(self.temp, mode)
                self._move_into_place()
            except OSError as error:
                self.discard()
                raise GlintError(f"{self.target}: cannot write it ({error.strerror or error})") from None
            except BaseException:
                self.discard()
                raise
            self._done = True
            _uncommitted.discard(self.temp)
            _fsync_folder(self.folder)
        return self.target

    def _move_into_place(self) -> None:
        """Rename the temp file over the target; without ``overwrite``, never replace a file that
        appeared meanwhile (a hard link fails if the name exists; filesystems without hard links
        fall back to a check just before the rename)."""
        if self.overwrite:
            os.replace(self.temp, self._real)
            return
        try:
            os.link(self.temp, self._real)
        except FileExistsError:
            raise GlintError(f"{self.target}: already exists; use --force to overwrite it") from None
        except OSError:
            if self._real.exists():
                raise GlintError(f"{self.target}: already exists; use --force to overwrite it") from None
            os.replace(self.temp, self._real)
            return
        os.unlink(self.temp)

    def discard(self) -> None:
        """Delete the temporary file; the destination is left as it was."""
        self._done = True
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.temp)
        _uncommitted.discard(self.temp)


# ---- a live stream ----------------------------------------------------------------------------
class StreamingOutput:
    """A log written to its final name record by record (JSON Lines, CSV rows), for live readers.

    Each :meth:`write` is one whole record handed to the operating system in one ``write`` call
    (flushed: ``tail -f`` sees it at once), so however the process stops, even killed, the file
    ends with a complete record. The file appears (or, with ``overwrite``, replaces the old one)
    with its first record already in it, by an atomic rename (:func:`atomic_write_bytes`): a kill
    between creating the file and writing to it cannot leave it empty (a CSV without its header).
    A run that fails before its first frame leaves an existing file as it was; the checks
    (folder exists, no overwrite without ``overwrite``, not a folder) run up front. A symbolic
    link is written through.
    """

    def __init__(self, path: PathLike, *, overwrite: bool = False):
        self.target = Path(path)
        real = real_target(self.target)
        if real.is_dir():
            raise GlintError(f"{self.target}: is a folder, not a file")
        if not overwrite and (real.exists() or self.target.is_symlink()):
            raise GlintError(f"{self.target}: already exists; use --force to overwrite it")
        if not _folder_of(real).is_dir():
            raise GlintError(f"{self.target}: folder {_folder_of(self.target)} does not exist")
        self.overwrite = overwrite
        self._fd: int | None = None
        self._closed = False

    @property
    def started(self) -> bool:
        """Whether the file has been created (the first record was written)."""
        return self._fd is not None

    def write(self, text: str) -> None:
        """Append one complete record (it should end with a newline)."""
        if self._fd is None:
            self._create(text.encode("utf-8"))
            return
        data = memoryview(text.encode("utf-8"))
        try:
            while data:
                data = data[os.write(self._fd, data) :]  # type: ignore[arg-type]
        except OSError as error:
            raise GlintError(f"{self.target}: cannot write it ({error.strerror or error})") from None

    def _create(self, first: bytes) -> None:
        """Put the file in place holding ``first`` (atomically), then keep it open for appending."""
        atomic_write_bytes(self.target, first, overwrite=self.overwrite)
        try:
            self._fd = os.open(real_target(self.target), os.O_WRONLY | os.O_APPEND | getattr(os, "O_BINARY", 0))
        except OSError as error:
            raise GlintError(f"{self.target}: cannot write it ({error.strerror or error})") from None

    def close(self, *, create: bool = True) -> None:
        """Finish the file durably; ``create`` makes an empty one when nothing was written."""
        if self._closed:
            return
        self._closed = True
        if self._fd is None:
            if create:
                self._create(b"")
            if self._fd is None:
                return
        fd, self._fd = self._fd, None
        try:
            os.fsync(fd)  # type: ignore[arg-type]
        except OSError:
            pass  # a pipe or a device: nothing to make durable
        finally:
            os.close(fd)  # type: ignore[arg-type]


# ---- a set of files ---------------------------------------------------------------------------
class StagedFiles:
    """Files that appear together or not at all: staged in a hidden folder, then moved as a set.

    Parameters
    ----------
    targets : sequence of path-like
        Every file of the set. Folders that do not exist yet are created by the commit.
    overwrite : bool
        Allow replacing existing files (the CLI's ``--force``).
    inputs : sequence of (label, path)
        Files the command reads; none may be a target.

    Write each file to :meth:`path` (``staged.path(target)``), then :meth:`commit`. Leaving the
    ``with`` block without a commit (an error, Ctrl-C, SIGTERM) removes everything staged. The
    checks run in the constructor, before any work: two targets naming one file, a target that
    is an input, a folder, or (without ``overwrite``) an existing file.

    Where the set goes:

    - into a folder that does not exist: the staging folder is a hidden sibling of the highest
      missing folder, renamed into place by the commit, so the set appears in one step even if
      the process is killed at any moment;
    - into an existing folder: a hidden ``.glint-staging-*`` folder inside it; the commit writes
      a ``COMMIT`` list, then moves the files one by one with stop signals held off. A hard kill
      (SIGKILL, power loss) during those renames leaves the list behind, and the next
      :class:`StagedFiles` into that folder finishes the move (staging folders without a list
      are removed).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> out = pathlib.Path(tempfile.mkdtemp()) / "export"
    >>> with StagedFiles([out / "a.txt", out / "b.txt"]) as staged:
    ...     for name in ("a.txt", "b.txt"):
    ...         _ = staged.path(out / name).write_text(name)
    ...     _ = staged.commit()
    >>> sorted(p.name for p in out.iterdir()), sorted(p.name for p in out.parent.iterdir())
    (['a.txt', 'b.txt'], ['export'])
    """

    def __init__(self, targets: Iterable[PathLike], *, overwrite: bool = False, inputs: Sequence[tuple[str, PathLike]] = ()):
        self.targets = tuple(Path(t) for t in targets)
        self.overwrite = overwrite
        check_targets(self.targets, overwrite=overwrite, inputs=inputs)
        self._real = {t: Path(os.path.abspath(real_target(t))) for t in self.targets}
        self._inside: dict[Path, Path] = {}  # existing folder → its staging folder
        self._new: dict[Path, Path] = {}  # highest missing folder → the staging folder renamed to it
        self._staged = {target: self._stage_path(self._real[target]) for target in self.targets}
        self._done = False

    def _stage_path(self, real: Path) -> Path:
        folder = real.parent
        if folder.is_dir():
            staging = self._inside.get(folder)
            if staging is None:
                recover_staging(folder)
                staging = self._inside[folder] = self._make_staging(folder, STAGING_PREFIX)
            return staging / real.name
        top = folder
        while not top.parent.exists():
            top = top.parent
        staging = self._new.get(top)
        if staging is None:
            recover_staging(top.parent)
            staging = self._new[top] = self._make_staging(top.parent, f".{top.name}.glint-staging-")
        path = staging / real.relative_to(top)
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    @staticmethod
    def _make_staging(folder: Path, prefix: str) -> Path:
        with held_signals():
            try:
                staging = Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}-", dir=folder))
            except OSError as error:
                raise GlintError(f"{folder}: cannot write in this folder ({error.strerror or error})") from None
            _uncommitted.add(staging)
        return staging

    def path(self, target: PathLike) -> Path:
        """Where to write ``target`` before the commit (a file in a hidden staging folder)."""
        return self._staged[Path(target)]

    def write_bytes(self, target: PathLike, data: bytes) -> None:
        """Stage the complete content of ``target``."""
        try:
            self.path(target).write_bytes(data)
        except OSError as error:
            raise GlintError(f"{target}: cannot write it ({error.strerror or error})") from None

    def commit(self) -> tuple[Path, ...]:
        """Move every staged file into place; returns the targets as given."""
        if self._done:
            return self.targets
        missing = [t for t, staged in self._staged.items() if not staged.exists()]
        if missing:
            self.discard()
            raise GlintError(f"{missing[0]}: was never written; nothing was")
        with held_signals():
            try:
                for staged in self._staged.values():
                    _fsync_file(staged)
                self._check_again()
                for folder, staging in self._inside.items():
                    moves = {self._staged[t].name: self._real[t] for t in self.targets if self._real[t].parent == folder}
                    _commit_into(staging, moves)
                for top, staging in self._new.items():  # a new folder appears in one rename
                    _fsync_tree(staging)
                    os.rename(staging, top)
                    _fsync_folder(top.parent)
            except OSError as error:
                self.discard()
                raise GlintError(f"{self.targets[0].parent}: cannot write the files ({error.strerror or error})") from None
            except BaseException:
                self.discard()
                raise
            self._done = True
            for staging in [*self._inside.values(), *self._new.values()]:
                _uncommitted.discard(staging)
        return self.targets

    def _check_again(self) -> None:
        """Just before the move: refuse files that appeared meanwhile (without ``overwrite``)."""
        if self.overwrite:
            return
        for target in self.targets:
            if self._real[target].exists():
                raise GlintError(f"{target}: already exists; use --force to overwrite it")
        for top in self._new:
            if top.exists():
                raise GlintError(f"{top}: appeared while the files were written; nothing was written")

    def discard(self) -> None:
        """Remove everything staged; the destinations stay as they were."""
        self._done = True
        for staging in [*self._inside.values(), *self._new.values()]:
            shutil.rmtree(staging, ignore_errors=True)
            _uncommitted.discard(staging)

    def __enter__(self) -> StagedFiles:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._done:
            with held_signals():
                self.discard()


def _commit_into(staging: Path, moves: dict[str, Path]) -> None:
    """Move staged files (name in ``staging`` → destination) with a ``COMMIT`` list for recovery."""
    marker = staging / _COMMIT_MARKER
    marker.write_text(json.dumps({name: str(path) for name, path in moves.items()}), encoding="utf-8")
    _fsync_file(marker)
    _fsync_folder(staging)
    _finish_commit(staging, moves)


def _finish_commit(staging: Path, moves: dict[str, Path]) -> None:
    for name, destination in moves.items():
        source = staging / name
        if source.exists():
            os.replace(source, destination)
    _fsync_folder(_folder_of(next(iter(moves.values()))) if moves else staging.parent)
    shutil.rmtree(staging, ignore_errors=True)


def recover_staging(folder: PathLike) -> None:
    """Finish or remove what a killed writer left in ``folder``: staging folders of dead processes.

    A staging folder holding a ``COMMIT`` list was being moved into place: the move is finished.
    Any other one never reached its commit: it is removed. Folders of live processes are left alone.
    """
    folder = Path(folder)
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for entry in entries:
        name = entry.name
        if not entry.is_dir(follow_symlinks=False):
            continue
        if name.startswith(STAGING_PREFIX):
            owner = name[len(STAGING_PREFIX) :].split("-", 1)[0]
        elif name.startswith(".") and ".glint-staging-" in name:
            owner = name.rsplit(".glint-staging-", 1)[1].split("-", 1)[0]
        else:
            continue
        if not owner.isdigit() or _alive(int(owner)):
            continue
        staging = Path(entry.path)
        marker = staging / _COMMIT_MARKER
        if name.startswith(STAGING_PREFIX) and marker.exists():
            try:
                moves = {n: Path(p) for n, p in json.loads(marker.read_text(encoding="utf-8")).items()}
            except (OSError, ValueError, AttributeError):
                moves = {}
            with contextlib.suppress(OSError):
                _finish_commit(staging, moves)
        shutil.rmtree(staging, ignore_errors=True)


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # another user's process, or a platform that cannot tell
    return True


# ---- locks ------------------------------------------------------------------------------------
@contextlib.contextmanager
def file_lock(path: PathLike) -> Iterator[None]:
    """Hold an exclusive advisory lock on ``<path>.lock`` for the duration of the block.

    A symbolic link is followed first, so writers through the link and through the file it
    points to share one lock. The lock file is left in place (removing it would race with a
    waiting process); it is empty and harmless.
    """
    lock_path = Path(f"{real_target(path)}.lock")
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


# ---- durability -------------------------------------------------------------------------------
def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(folder: Path) -> None:
    for root, _dirs, files in os.walk(folder):
        for name in files:
            _fsync_file(Path(root) / name)
        _fsync_folder(Path(root))


def _fsync_folder(folder: Path) -> None:
    """Make a rename durable; folders cannot be fsynced on every platform, which is harmless."""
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
