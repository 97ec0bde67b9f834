"""``glint-design housing`` end to end, and a real slicer (PrusaSlicer's CLI) on its output."""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess

import pytest

from glintdesign.cli import main
from glintdesign.selection import parse_ids
from glintmarkers.cli_support import size_arg
from glintmarkers.errors import UsageError

pytest.importorskip("build123d")
trimesh = pytest.importorskip("trimesh")

SLICER = shutil.which("prusa-slicer")
needs_slicer = pytest.mark.skipif(
    SLICER is None, reason="prusa-slicer is not installed (CI installs it: apt-get install -y prusa-slicer)"
)


def test_parse_ids():
    assert parse_ids("0-3,9,2") == [0, 1, 2, 3, 9]
    with pytest.raises(UsageError):
        parse_ids("3-1")
    with pytest.raises(UsageError):
        parse_ids("a")


def test_size_arg_reads_mm_pairs_and_units():
    parse = size_arg("--bed", bare_unit="mm")  # as the command reads --bed and --magnet
    assert parse("220x220") == (220.0, 220.0)
    assert parse("25cmx21cm") == (250.0, 210.0)
    assert parse("10x2mm") == (10.0, 2.0)
    with pytest.raises(argparse.ArgumentTypeError):
        parse("220")


@pytest.fixture(scope="module")
def marker_outputs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("housing-3x3")
    code = main(["housing", "paper-3x3", "--ids", "10", "--format", "stl,3mf,step", "-o", str(folder), "--json"])
    assert code == 0
    return folder


@pytest.fixture(scope="module")
def board_outputs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("housing-4x4")
    assert main(["housing", "paper-board-4x4", "--bed", "220x220", "-o", str(folder)]) == 0
    return folder


def test_writes_every_format_for_the_selected_id(marker_outputs):
    names = sorted(p.name for p in marker_outputs.iterdir())
    assert names == ["marker-10-paper-3x3-10-plate.3mf", "marker-10-paper-3x3-10-plate.step", "marker-10-paper-3x3-10-plate.stl"]
    mesh = trimesh.load(marker_outputs / "marker-10-paper-3x3-10-plate.stl")
    assert mesh.is_watertight
    assert mesh.extents == pytest.approx([182.4, 182.4, 4.0], abs=0.01)


def test_refuses_to_overwrite_without_force(marker_outputs, capsys):
    args = ["housing", "paper-3x3", "--ids", "10", "--format", "stl", "-o", str(marker_outputs)]
    assert main(args) == 1
    assert "already exists" in capsys.readouterr().err
    assert main(args + ["--force"]) == 0


def test_unknown_ids_and_formats_are_errors(tmp_path, capsys):
    assert main(["housing", "paper-3x3", "--ids", "40", "-o", str(tmp_path)]) == 1
    assert "no layout with ID 40" in capsys.readouterr().err
    assert main(["housing", "paper-3x3", "--ids", "1", "--format", "obj", "-o", str(tmp_path)]) == 2
    assert main(["housing", "paper-3x3", "--ids", "1", "--as-printed-pitch", "150mm", "-o", str(tmp_path)]) == 2
    assert list(tmp_path.iterdir()) == []


def test_bare_number_lengths_are_rejected(tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        main(["housing", "paper-3x3", "--thickness", "4", "-o", str(tmp_path)])
    assert exit_info.value.code == 2


def test_pucks_with_json_summary(tmp_path, capsys):
    assert (
        main(["housing", "paper-3x3", "--ids", "31", "--style", "pucks", "--mount", "magnets", "-o", str(tmp_path), "--json"])
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    (housing,) = summary["housings"]
    assert housing["style"] == "pucks"
    assert sum(part["pockets"] for part in housing["parts"]) == 9
    *pucks, placement = housing["parts"]
    for part in pucks:
        mesh = trimesh.load(part["files"][0])
        assert mesh.is_watertight and len(mesh.split(only_watertight=True)) == part["pockets"]
    # The paper placement template from the templates' exporter comes with the pucks.
    (pdf,) = placement["files"]
    assert pdf.endswith("marker-31-paper-3x3-31-placement.pdf") and open(pdf, "rb").read(5) == b"%PDF-"


def test_preview_png(tmp_path):
    cv2 = pytest.importorskip("cv2")
    assert main(["housing", "paper-3x3", "--ids", "3", "--preview", "-o", str(tmp_path)]) == 0
    image = cv2.imread(str(tmp_path / "marker-03-paper-3x3-03-plate.png"))
    assert image.shape == (800, 1200, 3)
    # Mostly white background, with the plate's blue and the pocket floors' grey both present.
    assert 0.2 < (image.min(axis=2) < 200).mean() < 0.8


@pytest.mark.slow
def test_board_becomes_tiles_that_fit_the_bed(board_outputs):
    tiles = sorted(board_outputs.glob("*-tile-*.stl"))
    assert len(tiles) == 4
    for path in tiles:
        mesh = trimesh.load(path)
        assert mesh.is_watertight and mesh.is_winding_consistent
        assert mesh.extents[0] <= 220.0 and mesh.extents[1] <= 220.0


def slice_ok(path, tmp_path, bed=(220, 220)):
    """Slice ``path`` on a bed of ``bed`` mm; returns PrusaSlicer's --info report of the model.

    No ``--center``: PrusaSlicer then arranges the part on the bed and aborts with "Objects could
    not fit on the bed" when it is too large, so slicing also checks the fit.
    """
    w, d = bed
    gcode = tmp_path / f"{path.stem}.gcode"
    result = subprocess.run(
        [SLICER, "--export-gcode", f"--bed-shape=0x0,{w}x0,{w}x{d},0x{d}", str(path), "--output", str(gcode)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert gcode.stat().st_size > 10_000
    assert re.search(r"^G1 ", gcode.read_text(), re.MULTILINE)
    info = subprocess.run([SLICER, "--info", str(path)], capture_output=True, text=True, timeout=120)
    assert info.returncode == 0
    return info.stdout


@needs_slicer
@pytest.mark.slow
def test_prusaslicer_slices_the_default_marker_housing(marker_outputs, tmp_path):
    for suffix in ("stl", "3mf"):
        report = slice_ok(marker_outputs / f"marker-10-paper-3x3-10-plate.{suffix}", tmp_path)
        assert "manifold = yes" in report


@needs_slicer
@pytest.mark.slow
def test_prusaslicer_slices_the_board_tiles(board_outputs, tmp_path):
    for path in sorted(board_outputs.glob("*-tile-*.stl")):
        report = slice_ok(path, tmp_path)
        assert "manifold = yes" in report


@needs_slicer
@pytest.mark.slow
def test_prusaslicer_rejects_a_plate_too_big_for_its_bed(tmp_path):
    """The slicer check is real: the untiled board does not fit a 220 mm bed."""
    assert main(["housing", "paper-board-4x4", "--bed", "500x500", "-o", str(tmp_path)]) == 0
    (plate,) = tmp_path.glob("*-plate.stl")
    result = subprocess.run(
        [SLICER, "--export-gcode", "--bed-shape=0x0,220x0,220x220,0x220", str(plate), "--output", str(tmp_path / "x.gcode")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode != 0
    assert "could not fit" in (result.stdout + result.stderr)


@pytest.fixture()
def lamp(tmp_path):
    path = tmp_path / "lamp.json"
    assert main(["new", "--grid", "3", "--span", "15cm", "--code", "10", "--name", "lamp", "-o", str(path)]) == 0
    return path


@pytest.mark.parametrize(("page", "message"), [("a5", "unknown page 'a5'"), ("120x120mm", "too small")])
def test_a_bad_page_is_refused_before_any_part_is_built(lamp, tmp_path, capsys, monkeypatch, page, message):
    import glintdesign.housing.build as build

    def no_build(plan):
        raise AssertionError("a part was built before the arguments were checked")

    monkeypatch.setattr(build, "build_plan", no_build)
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["housing", str(lamp), "--style", "pucks", "--page", page, "-o", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists() or list(out.iterdir()) == []


def test_an_existing_placement_template_stops_the_pucks_before_anything_is_written(lamp, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "marker-code10-lamp-placement.pdf").write_bytes(b"keep")
    assert main(["housing", str(lamp), "--style", "pucks", "-o", str(out)]) == 1
    assert "marker-code10-lamp-placement.pdf: already exists" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["marker-code10-lamp-placement.pdf"]


def test_a_layout_file_without_an_id_is_named_and_labelled_by_its_code(lamp, tmp_path, capsys):
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["housing", str(lamp), "--clearance", "0mm", "-o", str(out), "--json"]) == 0
    (housing,) = json.loads(capsys.readouterr().out)["housings"]
    assert housing["id"] is None
    assert [p.name for p in out.iterdir()] == ["marker-code10-lamp-plate.stl"]
    # Zero clearance: the plate is span + anchor + 2 × margin = 150 + 20 + 12 mm (182.4 with the default 0.4 mm).
    assert trimesh.load(out / "marker-code10-lamp-plate.stl").extents == pytest.approx([182.0, 182.0, 4.0], abs=0.01)
    from glintdesign.housing.geometry import plate_geometry
    from glintdesign.housing.options import HousingOptions
    from glintdesign.selection import layouts_of

    (layout,) = layouts_of(str(lamp))
    assert layout.id is None and plate_geometry(layout, HousingOptions()).label.text == "code 10 lamp"
