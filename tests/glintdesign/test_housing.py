"""Housing design without a CAD kernel: options, plate geometry, tiling and pucks (fast)."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys

import pytest

from glintdesign.housing.geometry import (
    SCREW_EDGE_MM,
    SCREW_HEAD_MM,
    plate_geometry,
    window_frame,
)
from glintdesign.housing.options import HousingOptions, MagnetSize, Mounting, Style
from glintdesign.housing.plan import plan_housing
from glintdesign.housing.tiling import PIN_LENGTH_MM, Bed, fits_bed, plan_pucks, plan_tiles
from glintdesign.naming import marker_label
from glintmarkers.errors import GlintError, UsageError
from glintmarkers.layout import MarkerLayout, PatchRole

BED = Bed(220.0, 220.0)


def test_plate_outline_and_pockets_follow_the_layout(marker):
    plate = plate_geometry(marker, HousingOptions())
    # 150 mm span + the 20.4 mm anchor pocket + 2 × 6 mm margin.
    assert plate.side == pytest.approx(150.0 + 20.4 + 12.0)
    assert plate.bounds == ((-91.2, -91.2, 0.0), (91.2, 91.2, 4.0))
    assert len(plate.pockets) == marker.dot_count == 6
    for pocket, patch in zip(plate.pockets, marker.patches()):
        assert (pocket.x, pocket.y) == (patch.x, patch.y)
        assert pocket.diameter == pytest.approx(patch.diameter + 0.4)
        assert (pocket.z_bottom, pocket.z_top) == pytest.approx((3.4, 4.0))
    anchor = next(p for p in plate.pockets if p.role is PatchRole.ANCHOR)
    assert (anchor.x, anchor.y, anchor.diameter) == pytest.approx((75.0, 75.0, 20.4))
    # Corners concentric with the corner pockets: the wall at the anchor equals the margin.
    assert plate.corner_radius == pytest.approx(10.2 + 6.0)
    assert plate.notch_depth == 3.0


def test_every_pocket_keeps_the_margin_to_the_outline(marker, board):
    for layout in (marker, board):
        plate = plate_geometry(layout, HousingOptions(margin=4.0))
        h, r = plate.half_size, plate.corner_radius
        for p in plate.pockets:
            qx, qy = abs(p.x) - (h - r), abs(p.y) - (h - r)
            to_edge = -(math.hypot(max(qx, 0), max(qy, 0)) + min(max(qx, qy), 0) - r)
            assert to_edge - p.radius >= 4.0 - 1e-9


def test_label_sits_in_a_clear_band_between_rows(marker):
    plate = plate_geometry(marker, HousingOptions())
    label = plate.label
    assert label.text == "ID 10 paper-3x3-10"
    for p in plate.pockets:
        assert abs(p.y - label.y) >= p.radius + label.max_height / 2
    assert plate_geometry(marker, HousingOptions(label=False)).label is None


def test_label_is_the_templates_label_and_falls_back_to_the_code():
    layout = MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=5)
    assert marker_label(layout) == "code 5"
    assert marker_label(layout.with_id(3)) == "ID 3"
    named = MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=10, name="lamp")
    assert plate_geometry(named, HousingOptions()).label.text == "code 10 lamp"
    assert plate_geometry(named.with_id(3), HousingOptions()).label.text == "ID 3 lamp"


def test_tight_layout_has_no_label_band():
    tight = MarkerLayout(grid=3, pitch=17.0, patch_diameter=12.0, anchor_diameter=15.0, code=31, min_gap=0.0)
    assert plate_geometry(tight, HousingOptions()).label is None


def test_as_printed_pitch_prescales_pocket_centres(marker):
    plate = plate_geometry(marker, HousingOptions(as_printed_pitch=75.3))
    assert plate.model_pitch == pytest.approx(75.0 * 75.0 / 75.3)
    anchor = next(p for p in plate.pockets if p.role is PatchRole.ANCHOR)
    # Printed 0.4 % long, so the model is 0.4 % short and the print lands on 75 mm.
    assert anchor.x * 75.3 / 75.0 == pytest.approx(75.0)
    assert anchor.diameter == pytest.approx(20.4)


def test_screws_sit_at_the_corners_clear_of_the_corner_pockets(marker):
    plate = plate_geometry(marker, HousingOptions(mounting=Mounting.SCREWS))
    assert len(plate.screws) == 4
    h = plate.half_size
    assert {(abs(x), abs(y)) for x, y in plate.screws} == {(h - SCREW_EDGE_MM, h - SCREW_EDGE_MM)}
    assert plate.corner_radius == SCREW_EDGE_MM
    for x, y in plate.screws:
        nearest = min(plate.pockets, key=lambda p: math.hypot(p.x - x, p.y - y))
        assert math.hypot(nearest.x - x, nearest.y - y) - nearest.radius - SCREW_HEAD_MM / 2 >= 1.2


def test_screws_need_margin():
    small = MarkerLayout(grid=3, pitch=30.0, patch_diameter=8.0, anchor_diameter=10.0, code=0, id=1)
    with pytest.raises(GlintError, match="need a margin of") as error:
        plate_geometry(small, HousingOptions(mounting=Mounting.SCREWS, margin=3.0))
    assert error.value.parameter == "margin"


def test_magnets_go_under_the_four_corner_pockets(marker):
    plate = plate_geometry(marker, HousingOptions(mounting=Mounting.MAGNETS, magnet=MagnetSize(10.0, 2.0)))
    corners = [p for p in plate.pockets if p.role is not PatchRole.BIT]
    assert [(m.x, m.y) for m in plate.magnet_pockets] == [(p.x, p.y) for p in corners]
    for magnet in plate.magnet_pockets:
        assert magnet.diameter == pytest.approx(10.4)
        assert (magnet.z_bottom, magnet.z_top) == pytest.approx((3.4 - 2.2, 3.4))
    with pytest.raises(GlintError, match="use magnets of diameter") as error:
        plate_geometry(marker, HousingOptions(mounting=Mounting.MAGNETS, magnet=MagnetSize(13.0, 2.0)))
    assert error.value.parameter == "magnet"
    with pytest.raises(GlintError, match="need a plate thickness of") as error:
        plate_geometry(marker, HousingOptions(mounting=Mounting.MAGNETS, magnet=MagnetSize(8.0, 3.0)))
    assert error.value.parameter == "thickness"


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"thickness": 0.9}, "floor"),
        ({"pocket_depth": 0.0}, "pocket depth must be"),
        ({"clearance": -0.1}, "clearance must be"),
        ({"margin": 1.0}, "margin 1 mm is too small"),
        ({"as_printed_pitch": float("nan")}, "as printed pitch must be"),
        ({"layer_height": 0.6}, "layer height 0.6 mm is outside"),
    ],
)
def test_options_are_validated(kwargs, message):
    """Library errors speak in parameters (a Python caller has no flags) and name the one at fault."""
    with pytest.raises(UsageError, match=message) as error:
        HousingOptions(**kwargs)
    assert error.value.parameter == next(iter(kwargs))
    assert "--" not in str(error.value)


def test_paper_board_on_a_220_bed_becomes_tiles_that_each_fit(board):
    plate = plate_geometry(board, HousingOptions())
    assert plate.side == pytest.approx(360.0 + 30.4 + 12.0)
    assert not fits_bed(plate, BED)
    tiles = plan_tiles(plate, BED)
    assert len(tiles) == 4
    for tile in tiles:
        width, depth = tile.size
        assert width <= 220.0 and depth <= 220.0
    # Seams run between cell columns/rows, so every pocket lies on exactly one tile.
    for pocket in plate.pockets:
        assert sum(tile.holds(pocket) for tile in tiles) == 1
        owner = next(t for t in tiles if t.holds(pocket))
        assert owner.x_min + pocket.radius < pocket.x < owner.x_max - pocket.radius
        assert owner.y_min + pocket.radius < pocket.y < owner.y_max - pocket.radius


def test_every_pin_has_a_matching_socket_with_clearance(board):
    plate = plate_geometry(board, HousingOptions())
    tiles = plan_tiles(plate, BED)
    pins = [b for t in tiles for b in t.pins]
    sockets = [b for t in tiles for b in t.sockets]
    assert len(pins) == len(sockets) == 8  # two per seam segment, four segments
    fit = plate.options.clearance
    for pin in pins:
        socket = next(s for s in sockets if s.distance_to((pin.x_min + pin.x_max) / 2, (pin.y_min + pin.y_max) / 2) == 0)
        assert socket.x_max - socket.x_min == pytest.approx(pin.x_max - pin.x_min + fit)
        assert socket.y_max - socket.y_min == pytest.approx(pin.y_max - pin.y_min + fit)
        assert socket.x_min <= pin.x_min and pin.x_max <= socket.x_max
        assert socket.y_min <= pin.y_min and pin.y_max <= socket.y_max
        # One and a half layers of vertical clearance: at least one whole layer once sliced.
        assert socket.z_min < 0 and pin.z_max + 1.5 * plate.options.layer_height == pytest.approx(socket.z_max)
        # Pins stay in the floor, below the pockets.
        assert socket.z_max < plate.thickness - plate.options.pocket_depth


def test_plate_that_fits_is_not_tiled(marker):
    plate = plate_geometry(marker, HousingOptions())
    assert fits_bed(plate, BED)
    assert not fits_bed(plate, Bed(150.0, 300.0))
    assert fits_bed(plate, Bed(300.0, 190.0))


def test_a_cell_wider_than_the_bed_cannot_be_tiled(board):
    with pytest.raises(GlintError, match="pucks"):
        plan_tiles(plate_geometry(board, HousingOptions()), Bed(100.0, 100.0))


def test_pucks_pack_on_the_bed(board):
    plate = plate_geometry(board, HousingOptions())
    pucks = plan_pucks(plate, Bed(120.0, 120.0))
    assert len(pucks) == 16
    assert sorted(p.diameter for p in pucks)[-1] == pytest.approx(30.4 + 12.0)
    for sheet in {p.sheet for p in pucks}:
        load = [p for p in pucks if p.sheet == sheet]
        xs = [v for p in load for v in (p.x - p.diameter / 2, p.x + p.diameter / 2)]
        ys = [v for p in load for v in (p.y - p.diameter / 2, p.y + p.diameter / 2)]
        assert max(xs) - min(xs) <= 120.0 and max(ys) - min(ys) <= 120.0
        assert max(xs) + min(xs) == pytest.approx(0.0) and max(ys) + min(ys) == pytest.approx(0.0)
        for i, a in enumerate(load):
            for b in load[i + 1 :]:
                assert math.hypot(a.x - b.x, a.y - b.y) >= (a.diameter + b.diameter) / 2 + 5.0 - 1e-9
    assert len({p.sheet for p in pucks}) > 1


def test_pucks_without_a_bed_limit_fit_one_load(board):
    plan = plan_housing(board, HousingOptions(), None, Style.PUCKS)
    assert [part.name for part in plan.parts] == ["pucks-1"]
    assert len(plan.parts[0].pockets) == 16
    with pytest.raises(UsageError):
        Bed(float("nan"), 220.0)


def test_plan_names_the_parts(marker, board):
    assert [p.name for p in plan_housing(marker, HousingOptions(window_thickness=2.0), BED).parts] == ["plate", "window-frame"]
    assert [p.name for p in plan_housing(board, HousingOptions(), None).parts] == ["plate"]
    with pytest.raises(GlintError, match="window frame"):
        plan_housing(board, HousingOptions(window_thickness=2.0), BED)
    with pytest.raises(UsageError, match="window"):
        plan_housing(marker, HousingOptions(window_thickness=2.0), BED, Style.PUCKS)


def test_pucks_refuse_screws(marker):
    with pytest.raises(UsageError, match="screws"):
        plan_pucks(plate_geometry(marker, HousingOptions(mounting=Mounting.SCREWS)), BED)


def test_window_frame_covers_the_pattern_and_keeps_a_wall(marker):
    plate = plate_geometry(marker, HousingOptions(window_thickness=3.0))
    frame = window_frame(plate)
    assert frame.opening_half == pytest.approx(75.0 + 10.2 + 1.0)
    assert frame.rebate_half - frame.opening_half == pytest.approx(2.5)
    assert frame.half_size - frame.rebate_half >= 1.2
    assert frame.thickness == pytest.approx(1.2 + 3.0 + 0.1)
    assert frame.sheet_side == pytest.approx(2 * frame.rebate_half - 0.4)
    with pytest.raises(GlintError, match="needs a margin of") as error:
        window_frame(plate_geometry(marker, HousingOptions(window_thickness=3.0, margin=4.0)))
    assert error.value.parameter == "margin"


def test_pin_protrusion_counts_against_the_bed(board):
    plate = plate_geometry(board, HousingOptions())
    # The left half is exactly 201.2 mm wide: it fits 206.2 mm (with its pins) but not 206.1 mm.
    assert len(plan_tiles(plate, Bed(plate.half_size + PIN_LENGTH_MM, 500.0))) == 2
    assert len(plan_tiles(plate, Bed(plate.half_size + PIN_LENGTH_MM - 0.1, 500.0))) == 3


def test_design_cli_help_does_not_load_build123d():
    code = (
        "import sys, glintdesign.cli as cli; cli.build_parser(); "
        "print(sorted(m for m in ('build123d', 'OCP', 'trimesh') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_cell_boundaries_lie_halfway_between_pocket_columns_and_rows(board):
    plate = plate_geometry(board, HousingOptions(as_printed_pitch=board.pitch * 1.002))
    columns = sorted({round(p.x, 9) for p in plate.pockets})
    rows = sorted({round(p.y, 9) for p in plate.pockets})
    halfway = [(a + b) / 2 for a, b in itertools.pairwise(columns)]
    assert plate.cell_boundaries() == pytest.approx(halfway, abs=1e-9)
    assert plate.cell_boundaries() == pytest.approx([(a + b) / 2 for a, b in itertools.pairwise(rows)], abs=1e-9)


# ---- materials and layer heights -------------------------------------------------------------------
@pytest.mark.parametrize("layer_height", [0.1, 0.2, 0.3])
@pytest.mark.parametrize("key", ["3m-983", "3m-7610", "oralite-5900", "glass-bead"])
def test_material_pockets_are_the_sheeting_thickness_in_whole_layers(key, layer_height):
    from glintdesign.materials import FLUSH_ALLOWANCE_MM, material

    sheeting = material(key)
    options = HousingOptions.for_material(key, layer_height=layer_height)
    layers = options.pocket_depth / layer_height
    assert layers == pytest.approx(round(layers), abs=1e-9) and round(layers) >= 1
    # Flush: at most the allowance proud, and less than one layer below the rim.
    assert sheeting.thickness + FLUSH_ALLOWANCE_MM <= options.pocket_depth + 1e-9
    assert options.pocket_depth < sheeting.thickness + FLUSH_ALLOWANCE_MM + layer_height
    assert options.clearance == pytest.approx(0.2 + sheeting.edge_allowance)
    assert options.z_clearance >= 1.5 * layer_height - 1e-12


def test_diamond_grade_keeps_the_default_pocket_and_thin_film_gets_a_shallow_one():
    from glintdesign.materials import material, shadowed_fraction

    assert HousingOptions.for_material("3m-983").pocket_depth == HousingOptions().pocket_depth == 0.6
    assert HousingOptions.for_material("3m-983").clearance == pytest.approx(HousingOptions().clearance)
    film = material("3m-7610")
    shallow = HousingOptions.for_material(film, layer_height=0.2)
    # The default 0.6 mm pocket leaves the 0.1 mm film 0.5 mm deep: its rim hides part of a 12 mm
    # patch seen 45° off axis; the material's pocket hides none of it.
    deep = shadowed_fraction(12.0, 12.0 + HousingOptions().clearance, 0.6 - film.thickness, 45.0)
    assert deep > 0.02
    assert shadowed_fraction(12.0, 12.0 + shallow.clearance, shallow.pocket_depth - film.thickness, 45.0) == 0.0
    # Explicit values win over the preset.
    assert HousingOptions.for_material(film, pocket_depth=0.4).pocket_depth == 0.4


def test_shadowed_fraction_against_a_closed_form_case():
    from glintdesign.materials import shadowed_fraction

    # Equal circles shifted by d: overlap 2r² acos(d/2r) − (d/2)√(4r² − d²).
    r, d = 6.0, 1.0
    overlap = 2 * r * r * math.acos(d / (2 * r)) - d / 2 * math.sqrt(4 * r * r - d * d)
    assert shadowed_fraction(12.0, 12.0, 1.0, 45.0) == pytest.approx(1 - overlap / (math.pi * r * r), rel=1e-12)
    assert shadowed_fraction(12.0, 12.4, 0.0, 60.0) == 0.0


def test_an_unknown_material_lists_the_known_ones():
    with pytest.raises(UsageError, match="unknown material 'vinyl' \\(known: 3m-983, 3m-7610, oralite-5900, glass-bead\\)"):
        HousingOptions.for_material("vinyl")


def test_every_material_maps_to_a_photometry_class():
    from glintdesign.materials import MATERIALS
    from glintmarkers.photometry import MATERIAL_SHEETINGS, SHEETINGS

    assert set(MATERIAL_SHEETINGS) == set(MATERIALS)
    assert all(m.sheeting in SHEETINGS for m in MATERIALS.values())


def test_a_plate_too_thin_for_a_roof_over_the_sockets_at_thick_layers_is_refused(board):
    plate = plate_geometry(board, HousingOptions(thickness=2.0, pocket_depth=0.6, layer_height=0.4, label=False))
    with pytest.raises(GlintError, match="no roof over the alignment sockets") as error:
        plan_tiles(plate, BED)
    assert error.value.parameter == "thickness"
