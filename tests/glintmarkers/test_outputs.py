"""Never lost results (issue 14): live outputs on their final names, every kind of stop, outputs
checked against inputs, source frame numbers, mixed frame sizes, sets of files, symlinked libraries."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from glintmarkers.cli import main
from glintmarkers.errors import GlintError, Interrupted, UsageError
from glintmarkers.fileio import StagedFiles, StreamingOutput, check_outputs, held_signals, recover_staging, stop_on_signals


def grey(width=160, height=120, level=120):
    return np.full((height, width), level, np.uint8)


def image_folder(folder: Path, sizes, corrupt=()) -> Path:
    folder.mkdir()
    for i, size in enumerate(sizes):
        path = folder / f"{i:03d}.png"
        if i in corrupt:
            path.write_bytes(b"not a png")
        else:
            cv2.imwrite(str(path), grey(*size))
    return folder


def hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(".*"))


# ---- live streams ------------------------------------------------------------------------------
def test_a_stream_is_on_its_final_name_record_by_record_and_leaves_a_file_alone_until_then(tmp_path):
    target = tmp_path / "r.jsonl"
    target.write_text("previous run\n")
    out = StreamingOutput(target, overwrite=True)
    assert target.read_text() == "previous run\n"  # nothing touched before the first record
    out.write('{"frame": 0}\n')
    assert target.read_text() == '{"frame": 0}\n'  # visible at once, under its own name (tail -f)
    out.write('{"frame": 1}\n')
    out.close()
    assert target.read_text().splitlines() == ['{"frame": 0}', '{"frame": 1}'] and hidden(tmp_path) == []
    with pytest.raises(GlintError, match="already exists; use --force"):
        StreamingOutput(target)
    unused = StreamingOutput(tmp_path / "never.jsonl")
    unused.close(create=False)
    assert not (tmp_path / "never.jsonl").exists()


def test_issue14_frame_numbers_keep_the_sources_numbering_after_a_corrupt_image(tmp_path):
    folder = image_folder(tmp_path / "imgs", [(160, 120)] * 4, corrupt=(1,))
    assert (
        main(
            ["run", str(folder), "--library", "paper-3x3", "--jsonl", str(tmp_path / "o.jsonl"), "--csv", str(tmp_path / "o.csv")]
        )
        == 0
    )
    lines = [json.loads(line) for line in (tmp_path / "o.jsonl").read_text().splitlines()]
    assert [line["frame"] for line in lines] == [0, 2, 3]
    assert [round(line["t"], 4) for line in lines] == [0.0, round(2 / 15, 4), 0.2]
    rows = (tmp_path / "o.csv").read_text().splitlines()
    assert rows[0].split(",")[:11][-1] == "gazed_reason" and [row.split(",")[1] for row in rows[1:]] == ["0", "2", "3"]


def test_issue14_frames_of_mixed_sizes_all_reach_the_overlay(tmp_path):
    folder = image_folder(tmp_path / "imgs", [(320, 240), (160, 120), (200, 300), (320, 240)])
    overlay = tmp_path / "o.avi"
    assert (
        main(["run", str(folder), "--library", "paper-3x3", "--jsonl", str(tmp_path / "o.jsonl"), "--overlay", str(overlay)]) == 0
    )
    video = cv2.VideoCapture(str(overlay))
    sizes = []
    while True:
        ok, frame = video.read()
        if not ok:
            break
        sizes.append(frame.shape[:2])
    assert sizes == [(240, 320)] * 4  # none dropped: scaled into the first frame's size


@pytest.mark.parametrize(
    ("outputs", "message"),
    [
        (["--jsonl", "X.jsonl", "--csv", "X.jsonl"], "--csv X.jsonl: the same file as --jsonl X.jsonl (another output)"),
        (["--jsonl", "clip.avi", "--force"], "--jsonl clip.avi: the same file as INPUT clip.avi (an input)"),
        (["--csv", "lib.json", "--force"], "--csv lib.json: the same file as --library lib.json (an input)"),
        (["--overlay", "link.avi", "--force"], "--overlay link.avi: the same file as INPUT clip.avi (an input)"),
    ],
)
def test_issue14_outputs_are_checked_against_each_other_and_the_inputs_before_the_first_frame(
    tmp_path, capsys, monkeypatch, outputs, message
):
    """``--jsonl X --csv X`` failed after the whole run and lost the CSV; ``--jsonl <the input
    video> --force`` overwrote the input. Both are now refused before anything is read or written."""
    monkeypatch.chdir(tmp_path)
    writer = cv2.VideoWriter("clip.avi", cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (160, 120))
    for _ in range(3):
        writer.write(cv2.cvtColor(grey(), cv2.COLOR_GRAY2BGR))
    writer.release()
    os.symlink("clip.avi", "link.avi")
    from glintmarkers.bundled import bundled_library
    from glintmarkers.library import save_library

    save_library(bundled_library("paper-3x3"), "lib.json")
    before = {p: p.read_bytes() for p in (Path("clip.avi"), Path("lib.json"))}
    assert main(["run", "clip.avi", "--library", "lib.json", *outputs]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert {p: p.read_bytes() for p in before} == before and not Path("X.jsonl").exists()


@pytest.fixture(scope="module")
def many_frames(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("many")
    frame = grey(320, 240)
    for i in range(300):
        cv2.imwrite(str(folder / f"{i:04d}.png"), frame)
    return folder


@pytest.mark.slow
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGINT, 130)])
def test_issue14_a_stop_signal_keeps_every_frame_in_the_final_files(tmp_path, fork_server, many_frames, signum, code):
    """SIGTERM and SIGHUP during ``run --jsonl`` left the results in a hidden temp file; now the
    JSONL and CSV are on their final names all along (``tail -f`` follows them), the overlay is
    finished, and nothing hidden remains."""
    out = tmp_path / "o.jsonl"
    argv = ["run", str(many_frames), "--library", "paper-3x3", "--jsonl", str(out), "--csv", "o.csv", "--overlay", "o.avi"]
    pid = fork_server.start("markers", argv, tmp_path, tmp_path.parent / f"{tmp_path.name}.stderr")
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not out.exists() or out.read_text().count("\n") < 3):
        time.sleep(0.02)
    live = out.read_text().count("\n")  # readable while the run goes on, under its own name
    os.kill(pid, signum)
    assert fork_server.wait(pid) == code
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(lines) >= live >= 3 and [line["frame"] for line in lines] == list(range(len(lines)))
    assert len((tmp_path / "o.csv").read_text().splitlines()) == len(lines) + 1
    assert cv2.VideoCapture(str(tmp_path / "o.avi")).get(cv2.CAP_PROP_FRAME_COUNT) == len(lines)
    assert hidden(tmp_path) == []
    assert f"stopped by {signal.Signals(signum).name}" in (tmp_path.parent / f"{tmp_path.name}.stderr").read_text()


def test_an_error_mid_run_keeps_the_frames_written(tmp_path, monkeypatch, capsys):
    from glintmarkers.pipeline.detector import Detector

    folder = image_folder(tmp_path / "imgs", [(160, 120)] * 5)
    real = Detector.process
    calls = []

    def failing(self, frame, t):
        calls.append(t)
        if len(calls) == 4:
            raise GlintError("the camera fell off")
        return real(self, frame, t)

    monkeypatch.setattr(Detector, "process", failing)
    out = tmp_path / "o.jsonl"
    assert main(["run", str(folder), "--library", "paper-3x3", "--jsonl", str(out), "--csv", str(tmp_path / "o.csv")]) == 1
    assert [json.loads(line)["frame"] for line in out.read_text().splitlines()] == [0, 1, 2]
    assert len((tmp_path / "o.csv").read_text().splitlines()) == 4 and hidden(tmp_path) == []


def test_a_run_that_fails_before_its_first_frame_leaves_old_outputs_untouched(tmp_path, capsys):
    old = tmp_path / "o.jsonl"
    old.write_text("old\n")
    assert main(["run", str(tmp_path / "missing.mp4"), "--library", "paper-3x3", "--jsonl", str(old), "--force"]) == 1
    assert old.read_text() == "old\n"


# ---- signals and commits -----------------------------------------------------------------------
def test_a_signal_during_a_commit_waits_for_its_end():
    with stop_on_signals(), pytest.raises(Interrupted) as stop:
        with held_signals():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)
            done = True  # the section runs to its end
        pytest.fail("the held signal was not raised after the section")
    assert done and stop.value.signum == signal.SIGTERM and stop.value.name == "SIGTERM"


def test_check_outputs_follows_links(tmp_path):
    (tmp_path / "a").write_text("")
    os.symlink(tmp_path / "a", tmp_path / "b")
    with pytest.raises(UsageError, match="the same file as --x"):
        check_outputs([("--x", tmp_path / "a"), ("--y", tmp_path / "b")])
    check_outputs([("--x", tmp_path / "a"), ("--y", tmp_path / "c")], [("IN", tmp_path / "d")])


# ---- sets of files -----------------------------------------------------------------------------
def test_a_new_folder_appears_complete_in_one_rename(tmp_path, monkeypatch):
    out = tmp_path / "new" / "deep"
    staged = StagedFiles([out / "a.pdf", out / "b.pdf"])
    staged.write_bytes(out / "a.pdf", b"A")
    staged.write_bytes(out / "b.pdf", b"B")
    assert not (tmp_path / "new").exists()  # nothing visible before the commit
    renames = []
    real_rename = os.rename
    monkeypatch.setattr(os, "rename", lambda a, b: renames.append(b) or real_rename(a, b))
    staged.commit()
    assert renames == [tmp_path / "new"] and (out / "a.pdf").read_bytes() == b"A" and hidden(tmp_path) == []


def test_a_set_into_an_existing_folder_is_refused_whole_or_written_whole(tmp_path):
    (tmp_path / "b.svg").write_text("mine")
    with pytest.raises(GlintError, match=r"b\.svg: already exists"):
        StagedFiles([tmp_path / "a.svg", tmp_path / "b.svg"])
    with StagedFiles([tmp_path / "a.svg", tmp_path / "b.svg"], overwrite=True) as staged:
        staged.write_bytes(tmp_path / "a.svg", b"a")
        staged.write_bytes(tmp_path / "b.svg", b"b")
        staged.commit()
    assert (tmp_path / "b.svg").read_text() == "b" and hidden(tmp_path) == []
    with pytest.raises(RuntimeError), StagedFiles([tmp_path / "c.svg"]) as staged:
        staged.write_bytes(tmp_path / "c.svg", b"c")
        raise RuntimeError("a failure before the commit")
    assert not (tmp_path / "c.svg").exists() and hidden(tmp_path) == []
    with pytest.raises(UsageError, match="would overwrite the input INPUT"):
        StagedFiles([tmp_path / "a.svg"], overwrite=True, inputs=[("INPUT", tmp_path / "a.svg")])


def test_a_commit_cut_short_by_a_kill_is_finished_by_the_next_write(tmp_path):
    """A hard kill between the renames of a set into an existing folder leaves the staging
    folder with its COMMIT list; the next set written there finishes the move first."""
    code = f"""
import os, sys
sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
from pathlib import Path
from glintmarkers import fileio
folder = Path({str(tmp_path)!r})
staged = fileio.StagedFiles([folder / "a.txt", folder / "b.txt"])
staged.write_bytes(folder / "a.txt", b"A")
staged.write_bytes(folder / "b.txt", b"B")
real = os.replace
def once(src, dst):
    real(src, dst)
    os._exit(9)  # killed after the first file moved
os.replace = once
staged.commit()
"""
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 9
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == ["a.txt"]
    assert len(hidden(tmp_path)) >= 1
    recover_staging(tmp_path)
    assert (tmp_path / "b.txt").read_bytes() == b"B" and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# ---- libraries through links -------------------------------------------------------------------
def test_issue14_library_add_through_a_symlink_updates_its_target(tmp_path, capsys):
    from glintdesign.cli import main as design
    from glintmarkers.library import load_library

    (tmp_path / "store").mkdir()
    assert design(["new", "--grid", "3", "--span", "15cm", "--code", "10", "-o", str(tmp_path / "a.json")]) == 0
    assert design(["new", "--grid", "3", "--span", "15cm", "--code", "17", "-o", str(tmp_path / "b.json")]) == 0
    assert design(["library", "add", str(tmp_path / "a.json"), "--library", str(tmp_path / "store" / "lib.json")]) == 0
    link = tmp_path / "lib.json"
    link.symlink_to(tmp_path / "store" / "lib.json")
    assert design(["library", "add", str(tmp_path / "b.json"), "--library", str(link)]) == 0
    assert link.is_symlink() and [layout.code for layout in load_library(tmp_path / "store" / "lib.json")] == [10, 17]
    assert sorted(p.name for p in (tmp_path / "store").iterdir()) == ["lib.json", "lib.json.lock"]
    assert not (tmp_path / "lib.json.lock").exists()  # one lock, the target's, for writers by either path


def test_issue14_a_duplicate_entry_reads_as_a_conflict_not_a_corrupt_file(tmp_path, capsys):
    from glintdesign.cli import main as design

    assert design(["new", "--grid", "3", "--span", "15cm", "--code", "10", "--name", "lamp", "-o", str(tmp_path / "a.json")]) == 0
    assert (
        design(["new", "--grid", "3", "--span", "10cm", "--code", "10", "--name", "kettle", "-o", str(tmp_path / "b.json")]) == 0
    )
    lib = str(tmp_path / "lib.json")
    assert design(["library", "add", str(tmp_path / "a.json"), "--library", lib]) == 0
    capsys.readouterr()
    assert design(["library", "add", str(tmp_path / "b.json"), "--library", lib]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"glint-design: error: cannot add {tmp_path / 'b.json'} to {lib}: ")
    assert "'kettle'" in err and "'lamp'" in err and "nothing was added" in err and "field" not in err
    assert design(["library", "add", str(tmp_path / "b.json"), "--library", lib, "--id", "0"]) == 1
    assert "id 0 is taken by ('lamp'" in capsys.readouterr().err
