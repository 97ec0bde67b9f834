"""``glint-design housing`` end to end, and a real slicer (PrusaSlicer's CLI) on its output."""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess

import pytest

from glintmarkers.errors import UsageError
from glintdesign.cli import main
from glintdesign.commands.housing import size_arg
from glintdesign.selection import parse_ids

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
    parse = size_arg("--bed")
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
    assert names == ["paper-3x3-10-id10-plate.3mf", "paper-3x3-10-id10-plate.step", "paper-3x3-10-id10-plate.stl"]
    mesh = trimesh.load(marker_outputs / "paper-3x3-10-id10-plate.stl")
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
    assert main(["housing", "paper-3x3", "--ids", "31", "--style", "pucks", "--mount", "magnets", "-o", str(tmp_path), "--json"]) == 0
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
    assert pdf.endswith("paper-3x3-31-id31-placement.pdf") and open(pdf, "rb").read(5) == b"%PDF-"


def test_preview_png(tmp_path):
    cv2 = pytest.importorskip("cv2")
    assert main(["housing", "paper-3x3", "--ids", "3", "--preview", "-o", str(tmp_path)]) == 0
    image = cv2.imread(str(tmp_path / "paper-3x3-03-id3-plate.png"))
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
        report = slice_ok(marker_outputs / f"paper-3x3-10-id10-plate.{suffix}", tmp_path)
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
