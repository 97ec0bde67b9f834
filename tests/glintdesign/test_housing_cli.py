"""``glint-design housing`` end to end, and a real slicer (PrusaSlicer's CLI) on its output."""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess

import numpy as np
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


# ---- pins and sockets, sliced ------------------------------------------------------------------------
def gcode_layers(path):
    """Extrusion segments per layer of a PrusaSlicer G-code file: {layer top z: (n, 4) x0, y0, x1, y1}.

    Layers come from PrusaSlicer's ``;Z:`` comments; a G1 move with X/Y whose E grows (absolute
    extrusion, reset by G92) is an extrusion.
    """
    layers, segments = {}, []
    z, x, y, e = None, 0.0, 0.0, 0.0
    for line in open(path):
        if line.startswith(";Z:"):
            if z is not None and segments:
                layers[z] = np.array(segments)
            z, segments = round(float(line[3:]), 4), list(layers.get(round(float(line[3:]), 4), []))
        elif line.startswith("G92") and " E" in line:
            e = float(re.search(r"E([-\d.]+)", line)[1])
        elif line.startswith("G1 "):
            words = dict((m[0], float(m[1:])) for m in line.split(";")[0].split()[1:])
            nx, ny, ne = words.get("X", x), words.get("Y", y), words.get("E", e)
            if ne > e + 1e-9 and ("X" in words or "Y" in words):
                segments.append((x, y, nx, ny))
            x, y, e = nx, ny, ne
    if z is not None and segments:
        layers[z] = np.array(segments)
    return layers


def layers_touching(layers, box, samples=40):
    """The layer tops whose extrusions pass through the rectangle ``box`` = (x0, y0, x1, y1)."""
    t = np.linspace(0.0, 1.0, samples)[:, None]
    found = []
    for z, seg in layers.items():
        xs = seg[:, 0] + t * (seg[:, 2] - seg[:, 0])
        ys = seg[:, 1] + t * (seg[:, 3] - seg[:, 1])
        if np.any((xs > box[0]) & (xs < box[2]) & (ys > box[1]) & (ys < box[3])):
            found.append(z)
    return sorted(found)


def slice_tiles(tmp_path, stls, layer_height):
    """Slice each STL centred on a 220 × 220 bed at ``layer_height``; returns the G-code paths."""
    command = [
        SLICER,
        "--export-gcode",
        f"--layer-height={layer_height}",
        "--center=110,110",
        "--bed-shape=0x0,220x0,220x220,0x220",
    ]
    gcodes = [tmp_path / f"{stl.stem}-{layer_height}.gcode" for stl in stls]
    for stl, gcode in zip(stls, gcodes):
        result = subprocess.run([*command, str(stl), "--output", str(gcode)], capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stdout + result.stderr
    return gcodes


def sliced_pin_clearance(part, gcode, options):
    """(highest pin layer top, lowest socket roof layer top) over a sliced tile's pins and sockets, mm."""
    (x0, y0, _), (x1, y1, _) = part.bounds
    shift = np.array([110.0 - (x0 + x1) / 2, 110.0 - (y0 + y1) / 2])
    layers = gcode_layers(gcode)
    tile, fit = part.tile, options.clearance
    pin_tops, roofs = [], []
    for pin in tile.pins:
        along_x = pin.x_max - pin.x_min > pin.y_max - pin.y_min  # a pin on a right seam sticks out in +x
        if along_x:
            box = (tile.x_max + 0.8, (pin.y_min + pin.y_max) / 2 - 1.5, tile.x_max + 4.2, (pin.y_min + pin.y_max) / 2 + 1.5)
        else:
            box = ((pin.x_min + pin.x_max) / 2 - 1.5, tile.y_max + 0.8, (pin.x_min + pin.x_max) / 2 + 1.5, tile.y_max + 4.2)
        box = (box[0] + shift[0], box[1] + shift[1], box[2] + shift[0], box[3] + shift[1])
        pin_tops.append(max(layers_touching(layers, box)))
    for socket in tile.sockets:
        along_x = socket.x_max - socket.x_min > socket.y_max - socket.y_min
        if along_x:
            box = (
                tile.x_min + 1.0,
                (socket.y_min + socket.y_max) / 2 - 1.5,
                tile.x_min + 4.0 + fit,
                (socket.y_min + socket.y_max) / 2 + 1.5,
            )
        else:
            box = (
                (socket.x_min + socket.x_max) / 2 - 1.5,
                tile.y_min + 1.0,
                (socket.x_min + socket.x_max) / 2 + 1.5,
                tile.y_min + 4.0 + fit,
            )
        box = (box[0] + shift[0], box[1] + shift[1], box[2] + shift[0], box[3] + shift[1])
        roofs.append(min(layers_touching(layers, box)))
    return (max(pin_tops) if pin_tops else None), (min(roofs) if roofs else None)


#: The 3×3 marker's 182 mm plate on a 120 × 200 mm bed: three tiles in a row (pins on the left
#: one, pins and sockets on the middle one, sockets on the right one), quick to slice.
SLICING_BED = (120.0, 200.0)


@needs_slicer
@pytest.mark.slow
@pytest.mark.parametrize("layer_height", [0.1, 0.2, 0.3])
def test_sliced_tiles_keep_a_whole_layer_of_clearance_over_every_pin(tmp_path, marker, layer_height):
    """Every tile of a tiled plate, designed for and sliced at ``layer_height`` (PrusaSlicer's
    0.35 mm first layer, so the layers do not start on the design's grid): between the top of the
    highest pin layer and the bottom of the lowest socket roof layer there is at least one whole layer."""
    from glintdesign.housing.files import write_housings
    from glintdesign.housing.options import HousingOptions
    from glintdesign.housing.plan import plan_housing
    from glintdesign.housing.tiling import Bed

    options = HousingOptions(layer_height=layer_height, label=False)
    (summary,) = write_housings([marker], tmp_path, options=options, bed=Bed(*SLICING_BED))
    plan = plan_housing(marker, options, Bed(*SLICING_BED))
    stls = [next(f for p in summary.parts if p.name.endswith(part.name) for f in p.files) for part in plan.parts]
    pin_tops, roofs = [], []
    for part, gcode in zip(plan.parts, slice_tiles(tmp_path, stls, layer_height)):
        top, roof = sliced_pin_clearance(part, gcode, options)
        pin_tops += [top] if top is not None else []
        roofs += [roof] if roof is not None else []
    assert len(plan.parts) == 3 and len(pin_tops) == 2 and len(roofs) == 2  # two tiles carry pins, two sockets
    pin_height = (options.thickness - options.pocket_depth) / 2
    assert max(pin_tops) >= pin_height - layer_height  # the pins are printed up to their height
    gap = (min(roofs) - layer_height) - max(pin_tops)
    print(
        f"layers {layer_height} mm: pin tops at {max(pin_tops):.2f} mm, socket roofs from {min(roofs) - layer_height:.2f} mm, gap {gap:.2f} mm"
    )
    assert gap >= layer_height - 1e-6, f"{gap:.2f} mm of clearance at {layer_height} mm layers"


@needs_slicer
@pytest.mark.slow
def test_the_slicing_check_catches_a_clearance_of_less_than_two_half_layers(tmp_path, marker):
    """The same measurement on a tile designed for 0.1 mm layers (0.2 mm nominal clearance, the old
    fixed value) sliced at 0.3 mm: less than one layer survives slicing."""
    from glintdesign.housing.files import write_housings
    from glintdesign.housing.options import HousingOptions
    from glintdesign.housing.plan import plan_housing
    from glintdesign.housing.tiling import Bed

    options = HousingOptions(layer_height=0.1, label=False)
    assert options.z_clearance == pytest.approx(0.2)
    (summary,) = write_housings([marker], tmp_path, options=options, bed=Bed(*SLICING_BED))
    part = plan_housing(marker, options, Bed(*SLICING_BED)).parts[1]  # the middle tile: pins and sockets
    stl = next(f for p in summary.parts if p.name.endswith(part.name) for f in p.files)
    top, roof = sliced_pin_clearance(part, slice_tiles(tmp_path, [stl], 0.3)[0], options)
    print(f"designed for 0.1 mm, sliced at 0.3 mm: gap {(roof - 0.3) - top:.2f} mm")
    assert (roof - 0.3) - top < 0.3 - 1e-6


# ---- materials, verification, progress ---------------------------------------------------------------
def test_material_sets_the_pocket_floor_of_the_printed_mesh(tmp_path, capsys):
    """3M 7610 film (0.1 mm) at 0.2 mm layers: the pocket floors of the STL lie 0.2 mm under the top."""
    assert main(["housing", "paper-3x3", "--ids", "3", "--material", "3m-7610", "-o", str(tmp_path), "--progress"]) == 0
    assert capsys.readouterr().err.startswith("housing: 1/1 (marker-03-paper-3x3-03), ")  # progress was asked for
    mesh = trimesh.load(tmp_path / "marker-03-paper-3x3-03-plate.stl")
    up = mesh.face_normals[:, 2] > 0.999
    heights = np.round(mesh.triangles_center[up][:, 2], 6)
    assert set(np.unique(heights)) <= {3.8, 4.0 - 0.4, 4.0}  # pocket floors, the label's floor, the top
    assert np.count_nonzero(heights == 3.8) > 0 and np.count_nonzero(np.isclose(heights, 3.4)) == 0


BROKEN_BOX = (trimesh.creation.box((10.0, 20.0, 4.0)).vertices, trimesh.creation.box((10.0, 20.0, 4.0)).faces[1:])


def test_a_mesh_that_is_not_closed_or_consistent_is_never_written():
    from glintdesign.housing.files import verify_mesh
    from glintmarkers.errors import CheckFailed

    box = trimesh.creation.box((10.0, 20.0, 4.0))
    verify_mesh(box.vertices, box.faces, 800.0, "box")
    with pytest.raises(CheckFailed, match="box: the mesh is not watertight"):
        verify_mesh(box.vertices, box.faces[1:], 800.0, "box")
    flipped = box.faces.copy()
    flipped[0] = flipped[0][::-1]
    with pytest.raises(CheckFailed, match="not consistently wound"):
        verify_mesh(box.vertices, flipped, 800.0, "box")
    with pytest.raises(CheckFailed, match=r"volume is 1\.2 % off"):
        verify_mesh(box.vertices, box.faces, 810.0, "box")


def test_a_failed_verification_leaves_the_folder_as_it_was(tmp_path, monkeypatch, capsys):
    import glintdesign.housing.build as build
    import glintdesign.housing.files as files

    def broken(housing, folder, formats, page, preview):
        files.verify_mesh(*BROKEN_BOX, 800.0, "marker-03-paper-3x3-03-plate")

    monkeypatch.setattr(build, "build_plan", lambda plan: plan)  # no solids: the verification fails first
    monkeypatch.setattr(files, "encode_housing", broken)
    assert main(["housing", "paper-3x3", "--ids", "3", "-o", str(tmp_path / "out")]) == 3
    assert "not watertight" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_progress_goes_to_stderr_only_when_asked_or_on_a_terminal(tmp_path, capsys):
    assert main(["export", "paper-3x3", "--ids", "3,4", "-o", str(tmp_path / "a"), "--progress"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert [line.rsplit(", ", 1)[0] for line in err] == [
        "export: 1/2 (marker-03-paper-3x3-03)",
        "export: 2/2 (marker-04-paper-3x3-04)",
    ]
    assert all(line.endswith(" s") for line in err)
    assert main(["export", "paper-3x3", "--ids", "3,4", "-o", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().err == ""  # stderr is not a terminal here


def test_progress_on_a_terminal_rewrites_one_line_and_waits_two_seconds():
    import io

    from glintdesign.commands.fabrication import ProgressPrinter

    stream = io.StringIO()
    quiet = ProgressPrinter("check", stream, terminal=True)
    quiet(1, 6, "code distance")  # a step that has run < 2 s prints nothing
    quiet.close()
    assert stream.getvalue() == ""
    eager = ProgressPrinter("check", stream, terminal=True, eager=True)
    eager(1, 2, "pose")
    eager(2, 2, "farthest distance")
    eager.close()
    text = stream.getvalue()
    assert text.startswith("\rcheck: 1/2 (pose), 0 s") and "\rcheck: 2/2 (farthest distance), 0 s" in text and text.endswith("\n")
