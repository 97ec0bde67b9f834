import json
import subprocess
import sys
import textwrap

import pytest

from glintmarkers.bundled import bundled_library, bundled_names, open_layouts, open_library
from glintmarkers.errors import FormatError, GlintError, LayoutError
from glintmarkers.formats import dumps, layout_document
from glintmarkers.layout import MarkerLayout, PatchRole
from glintmarkers.library import LayoutLibrary, load_library, read_layouts, save_library, update_library


def marker(code, **changes):
    fields = dict(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=code)
    fields.update(changes)
    return MarkerLayout(**fields)


def test_round_trip(tmp_path):
    lib = LayoutLibrary(name="kitchen", description="d")
    for code in (3, 10, 17):
        lib = lib.with_layout(marker(code, name=f"m{code}"))
    path = save_library(lib, tmp_path / "lib.json")
    again = load_library(path)
    assert again == lib
    assert again.ids == (0, 1, 2)
    assert again.get(1).code == 10
    assert json.loads(path.read_text())["format"] == "glintmarkers.library"


def test_lookup_by_code_grid_and_pitch():
    lib = LayoutLibrary((marker(10, id=0), marker(10, pitch=50.0, id=1, anchor_corner="top-left"), marker(3, id=2)))
    assert [m.id for m in lib.lookup(10)] == [0, 1]
    assert [m.id for m in lib.lookup(10, pitch=50.0)] == [1]
    assert lib.lookup(10, grid=4) == ()
    assert lib.lookup(5) == ()


def test_unique_ids_and_geometry():
    with pytest.raises(LayoutError, match=r"layouts\[1\]: id 4 is used twice \(also by id 4 \(code 1"):
        LayoutLibrary((marker(1, id=4), marker(2, id=4)))
    with pytest.raises(LayoutError, match="same grid, pitch and code as id 0"):
        LayoutLibrary((marker(1, id=0), marker(1, id=1, name="other", patch_diameter=10.0)))
    with pytest.raises(LayoutError, match=r"has the code of id 0 .*distance 0 in the 3×3 family"):
        LayoutLibrary((marker(1, id=0), marker(1, id=1, pitch=50.0)))
    with pytest.raises(LayoutError, match="has no id"):
        LayoutLibrary((marker(1),))


def test_with_layout_assigns_next_id_and_without_removes():
    lib = LayoutLibrary((marker(1, id=7),)).with_layout(marker(2))
    assert lib.ids == (7, 8)
    assert lib.without(7).ids == (8,)
    with pytest.raises(GlintError, match="no layout with id 3"):
        lib.without(3)


def test_malformed_library_names_the_entry(tmp_path):
    lib = LayoutLibrary((marker(1, id=0), marker(2, id=1)))
    doc = lib.to_document()
    doc["layouts"][1]["pitch_mm"] = 0
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=r"bad.json: field 'layouts\[1\].pitch_mm': must be positive"):
        load_library(path)
    del doc["layouts"][1]["id"]
    doc["layouts"][1]["pitch_mm"] = 75
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=r"field 'layouts\[1\].id': missing"):
        load_library(path)
    doc["layouts"][1]["id"] = 0
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=r"bad.json: layouts\[1\]: id 0 is used twice \(also by id 0"):
        load_library(path)


def test_newer_library_version_is_refused(tmp_path):
    path = tmp_path / "new.json"
    path.write_text(json.dumps({"format": "glintmarkers.library", "version": 99, "layouts": []}))
    with pytest.raises(FormatError, match="version 99 is newer than this toolkit reads"):
        load_library(path)


def test_read_layouts_accepts_either_kind(tmp_path):
    single = tmp_path / "one.json"
    single.write_text(dumps(layout_document(marker(10, name="lamp"))))
    lib = read_layouts(single)
    assert len(lib) == 1 and lib.get(0).name == "lamp"
    with pytest.raises(FormatError, match="got a single layout"):
        load_library(single)


def test_update_library_creates_and_refuses_missing(tmp_path):
    path = tmp_path / "lib.json"
    with pytest.raises(FormatError, match="no such file"):
        update_library(path, lambda lib: lib)
    update_library(path, lambda lib: lib.with_layout(marker(1)), create=True, name="new")
    assert load_library(path).name == "new"
    with pytest.raises(GlintError, match="same grid, pitch and code"):
        update_library(path, lambda lib: lib.with_layout(marker(1)))
    assert len(load_library(path)) == 1


def test_failed_save_leaves_no_temp_file(tmp_path, monkeypatch):
    path = save_library(LayoutLibrary((marker(1, id=0),)), tmp_path / "lib.json")
    before = path.read_bytes()
    import glintmarkers.fileio as fileio

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fileio.os, "replace", broken_replace)
    with pytest.raises(GlintError, match=r"lib.json: cannot write it \(No space left on device\)"):
        save_library(LayoutLibrary((marker(2, id=0),)), path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib.json"]


@pytest.mark.parametrize("crash_in", ["fsync", "replace"])
def test_crash_mid_save_leaves_previous_library_intact(tmp_path, crash_in):
    path = save_library(LayoutLibrary((marker(1, id=0), marker(2, id=1))), tmp_path / "lib.json")
    before = path.read_bytes()
    script = textwrap.dedent(
        f"""
        import os, glintmarkers.fileio as fileio
        from glintmarkers.library import update_library
        from glintmarkers.layout import MarkerLayout
        def crash(*args, **kwargs):
            os._exit(17)  # the process dies here: no cleanup, no exception handlers
        setattr(fileio.os, {crash_in!r}, crash)
        update_library({str(path)!r}, lambda lib: lib.with_layout(
            MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=5)))
        """
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 17, result.stderr
    assert path.read_bytes() == before
    assert load_library(path).ids == (0, 1)


def test_two_processes_adding_50_layouts_each_lose_nothing(tmp_path):
    path = tmp_path / "shared.json"
    script = textwrap.dedent(
        """
        import sys
        from glintmarkers.library import update_library
        from glintmarkers.layout import MarkerLayout
        first = int(sys.argv[1])
        for code in range(first, first + 50):
            layout = MarkerLayout(grid=4, pitch=120.0, patch_diameter=16.0, anchor_diameter=30.0, code=code)
            update_library(sys.argv[2], lambda lib: lib.with_layout(layout), create=True)
        """
    )
    workers = [subprocess.Popen([sys.executable, "-c", script, str(first), str(path)]) for first in (0, 50)]
    assert [w.wait(timeout=300) for w in workers] == [0, 0]
    lib = load_library(path)
    assert len(lib) == 100
    assert sorted(m.code for m in lib) == list(range(100))
    assert sorted(lib.ids) == list(range(100))


def test_bundled_paper_3x3():
    lib = bundled_library("paper-3x3")
    assert len(lib) == 32 and sorted(m.code for m in lib) == list(range(32))
    for m in lib:
        assert (m.grid, m.span, m.patch_diameter, m.anchor_diameter, m.id) == (3, 150.0, 12.0, 20.0, m.code)


def test_bundled_board():
    (board,) = bundled_library("paper-board-4x4")
    assert (board.grid, board.pitch, board.span, board.patch_diameter, board.anchor_diameter) == (4, 120.0, 360.0, 16.0, 30.0)
    assert board.dot_count == 16
    assert [p.role for p in board.patches()].count(PatchRole.ANCHOR) == 1


def test_open_by_name_or_path(tmp_path):
    assert set(bundled_names()) >= {"paper-3x3", "paper-board-4x4"}
    assert open_library("paper-3x3") == bundled_library("paper-3x3")
    assert len(open_layouts("paper-board-4x4")) == 1
    with pytest.raises(GlintError, match="no such file, nor a bundled library"):
        open_library("paper-5x5")
    path = save_library(bundled_library("paper-3x3"), tmp_path / "copy.json")
    assert open_library(path) == bundled_library("paper-3x3")
