import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from glintmarkers.errors import LayoutError
from glintmarkers.layout import (
    Corner,
    MarkerLayout,
    PatchRole,
    bit_cells,
    bits_to_code,
    cell_centre,
    code_to_bits,
    corner_cells,
)


def paper_marker(code=10, **changes):
    fields = dict(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=code)
    fields.update(changes)
    return MarkerLayout(**fields)


def test_paper_marker_geometry_in_the_marker_frame():
    layout = paper_marker(code=10)
    assert layout.span == 150.0
    assert layout.n_bits == 5
    assert layout.bits_string == "01010"
    assert layout.dot_count == 6
    by_cell = {(p.row, p.col): p for p in layout.patches()}
    anchor = by_cell[(0, 2)]
    assert (anchor.x, anchor.y, anchor.diameter, anchor.role) == (75.0, 75.0, 20.0, PatchRole.ANCHOR)
    assert (by_cell[(0, 0)].x, by_cell[(0, 0)].y, by_cell[(0, 0)].role) == (-75.0, 75.0, PatchRole.CORNER)
    assert (by_cell[(2, 0)].x, by_cell[(2, 0)].y) == (-75.0, -75.0)
    # bit 1 is cell (1, 0) (row-major, corners skipped), bit 3 is cell (1, 2)
    assert by_cell[(1, 0)].bit == 1 and by_cell[(1, 2)].bit == 3
    assert set(by_cell) == {(0, 0), (0, 2), (1, 0), (1, 2), (2, 0), (2, 2)}


def test_corners_centred_on_origin():
    layout = paper_marker()
    corners = [p for p in layout.patches() if p.role is not PatchRole.BIT]
    assert len(corners) == 4
    assert sum(p.x for p in corners) == 0 and sum(p.y for p in corners) == 0


def test_bit_order_is_row_major_skipping_corners():
    assert bit_cells(3) == ((0, 1), (1, 0), (1, 1), (1, 2), (2, 1))
    assert corner_cells(4) == ((0, 0), (0, 3), (3, 3), (3, 0))
    assert len(bit_cells(8)) == 60
    assert cell_centre(4, 120.0, 0, 0) == (-180.0, 180.0)


def test_board_with_every_cell_filled_is_a_layout():
    board = MarkerLayout(grid=4, pitch=120.0, patch_diameter=16.0, anchor_diameter=30.0, code=4095)
    assert board.dot_count == 16 and board.span == 360.0
    assert sum(p.role is PatchRole.ANCHOR for p in board.patches()) == 1


@pytest.mark.parametrize("corner", list(Corner))
def test_anchor_corner(corner):
    layout = paper_marker(anchor_corner=corner)
    (anchor,) = [p for p in layout.patches() if p.role is PatchRole.ANCHOR]
    assert (anchor.row, anchor.col) == corner.cell(3)


def test_anchor_corner_from_text_and_unknown_corner():
    assert paper_marker(anchor_corner="bottom-left").anchor_corner is Corner.BOTTOM_LEFT
    with pytest.raises(LayoutError, match="anchor corner must be one of"):
        paper_marker(anchor_corner="middle")


@given(st.integers(2, 8), st.data())
def test_code_bits_round_trip(grid, data):
    code = data.draw(st.integers(0, 2 ** (grid * grid - 4) - 1))
    bits = code_to_bits(code, grid)
    assert len(bits) == grid * grid - 4
    assert (bits_to_code(bits) if bits else 0) == code
    layout = MarkerLayout(grid=grid, pitch=100.0, patch_diameter=12.0, anchor_diameter=20.0, code=code)
    assert layout.dot_count == 4 + bits.count("1")
    assert [p.bit for p in layout.patches() if p.role is PatchRole.BIT] == [i for i, b in enumerate(bits) if b == "1"]


@pytest.mark.parametrize("grid", [1, 9, 0, -3])
def test_grid_out_of_range(grid):
    with pytest.raises(LayoutError, match="grid must be between 2 and 8"):
        paper_marker(grid=grid, code=0)


@pytest.mark.parametrize("code", [-1, 32, 1000])
def test_code_out_of_range(code):
    with pytest.raises(LayoutError, match=r"code must be a whole number from 0 to 31 for a 3×3 grid"):
        paper_marker(code=code)


def test_anchor_must_be_25_percent_larger():
    paper_marker(anchor_diameter=15.0)  # exactly 1.25× is allowed
    with pytest.raises(LayoutError, match=r"at least 1.25× the corner patches \(12 mm\), i.e. ≥ 15 mm"):
        paper_marker(anchor_diameter=14.9)


def test_overlap_is_reported():
    with pytest.raises(LayoutError, match="would overlap by 1 mm"):
        paper_marker(pitch=15.0, code=0)


def test_gap_below_default_minimum():
    # anchor edge to neighbour edge: pitch − (20 + 12)/2; default minimum gap max(2, 0.25·12) = 3 mm
    paper_marker(pitch=19.0)
    with pytest.raises(LayoutError, match=r"2.9 mm apart edge to edge, below the minimum gap of 3 mm"):
        paper_marker(pitch=18.9)


def test_gap_rule_applies_to_the_full_grid_even_for_sparse_codes():
    with pytest.raises(LayoutError, match="overlap"):
        MarkerLayout(grid=8, pitch=100 / 7, patch_diameter=12.0, anchor_diameter=20.0, code=0)


def test_custom_minimum_gap():
    assert paper_marker(pitch=18.0, min_gap=1.0).effective_min_gap == 1.0
    with pytest.raises(LayoutError, match="minimum gap of 5 mm"):
        paper_marker(pitch=20.0, min_gap=5.0)


@pytest.mark.parametrize("field", ["pitch", "patch_diameter", "anchor_diameter"])
@pytest.mark.parametrize("value", [0.0, -5.0, math.inf, math.nan])
def test_non_positive_sizes(field, value):
    with pytest.raises(LayoutError, match="must be a positive length"):
        paper_marker(**{field: value})


def test_layout_is_frozen_and_text_drawing():
    layout = paper_marker(code=10)
    with pytest.raises(AttributeError):
        layout.code = 3  # type: ignore[misc]
    assert layout.text_drawing() == "o · O\no · o\no · o"
    assert layout.with_id(7).id == 7 and layout.id is None


def test_geometry_key_ignores_names_and_ids():
    assert paper_marker(name="a", id=1).geometry_key() == paper_marker(name="b", id=2).geometry_key()
