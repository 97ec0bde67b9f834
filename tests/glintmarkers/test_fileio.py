"""The streaming atomic output of ``glintmarkers.fileio``: commit, discard, the overwrite rule."""

from __future__ import annotations

import os

import pytest

from glintmarkers import fileio
from glintmarkers.errors import GlintError
from glintmarkers.fileio import AtomicOutput, StreamingOutput, atomic_write_text


def test_commit_renames_the_temp_file_into_place_with_a_new_files_mode(tmp_path):
    target = tmp_path / "clip.mp4"
    out = AtomicOutput(target)
    assert out.temp.parent == tmp_path and out.temp.suffix == ".mp4" and out.temp.name.startswith(".")
    assert not target.exists()  # nothing at the destination while the writer works
    out.temp.write_bytes(b"frames")
    assert out.commit() == target
    assert target.read_bytes() == b"frames" and sorted(os.listdir(tmp_path)) == ["clip.mp4"]
    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask
    assert out.commit() == target  # a second commit is a no-op


def test_discard_leaves_no_temp_file_and_the_old_file_untouched(tmp_path):
    target = atomic_write_text(tmp_path / "r.jsonl", "old\n")
    out = AtomicOutput(target, overwrite=True)
    out.temp.write_text("half a run")
    out.discard()
    out.discard()
    assert sorted(os.listdir(tmp_path)) == ["r.jsonl"] and target.read_text() == "old\n"


def test_overwrite_is_refused_without_permission_and_keeps_the_mode_with_it(tmp_path):
    target = atomic_write_text(tmp_path / "r.csv", "old\n")
    os.chmod(target, 0o640)
    with pytest.raises(GlintError, match="already exists; use --force"):
        AtomicOutput(target)
    assert sorted(os.listdir(tmp_path)) == ["r.csv"]  # no temp file made
    out = AtomicOutput(target, overwrite=True)
    out.temp.write_text("new\n")
    out.commit()
    assert target.read_text() == "new\n" and target.stat().st_mode & 0o777 == 0o640


def test_a_missing_folder_is_refused_up_front(tmp_path):
    with pytest.raises(GlintError, match="does not exist"):
        AtomicOutput(tmp_path / "nowhere" / "o.mp4")


def test_a_failed_commit_removes_the_temp_file(tmp_path):
    out = AtomicOutput(tmp_path / "o.txt")
    out.temp.unlink()  # e.g. a writer that never produced its file
    with pytest.raises(GlintError, match=r"o.txt: cannot write it \(No such file or directory\)"):
        out.commit()
    assert os.listdir(tmp_path) == []


def test_a_file_that_appears_during_the_write_is_not_replaced(tmp_path):
    target = tmp_path / "lib.json"
    out = AtomicOutput(target, overwrite=False)
    out.temp.write_text("mine")
    target.write_text("someone else's")  # another process won the race
    with pytest.raises(GlintError, match="already exists; use --force"):
        out.commit()
    assert target.read_text() == "someone else's"
    assert sorted(os.listdir(tmp_path)) == ["lib.json"]


def test_atomic_write_refuses_and_keeps_an_existing_file(tmp_path):
    target = atomic_write_text(tmp_path / "a.txt", "first")
    with pytest.raises(GlintError, match="already exists"):
        atomic_write_text(target, "second", overwrite=False)
    assert target.read_text() == "first" and sorted(os.listdir(tmp_path)) == ["a.txt"]


def test_lock_in_a_missing_folder_is_a_one_line_error(tmp_path):
    from glintmarkers.fileio import file_lock

    with (
        pytest.raises(GlintError, match=r"home.json: cannot lock the file for writing \(No such file or directory\)"),
        file_lock(tmp_path / "nodir" / "home.json"),
    ):
        pass


def test_the_package_imports_where_fcntl_does_not_exist():
    """Windows has no fcntl: importing the toolkit (and its file helpers) must not need it."""
    import subprocess
    import sys

    code = "import sys; sys.modules['fcntl'] = None; import glintmarkers, glintmarkers.fileio, glintmarkers.library; print('ok')"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert result.stdout.strip() == "ok", result.stderr


def test_a_streamed_log_appears_with_its_first_record_never_empty(tmp_path, monkeypatch):
    """A kill between creating a live log and writing its first record (a CSV's header) must not
    leave an empty file: the file is put in place with the record already in it."""
    target = tmp_path / "o.csv"
    seen = []
    commit = fileio.AtomicOutput.commit

    def watched(self):
        seen.append((target.exists(), self.temp.read_bytes()))
        return commit(self)

    monkeypatch.setattr(fileio.AtomicOutput, "commit", watched)
    log = StreamingOutput(target)
    log.write("t,frame\n")
    log.write("0.0,0\n")
    log.close()
    assert seen == [(False, b"t,frame\n")]  # before the rename: no file yet, the temp holds the header
    assert target.read_text() == "t,frame\n0.0,0\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.csv"]
