"""The format-neutral page model: page sizes, clipping, tiling and glyph outlines."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glintdesign.export.frame import content_area
from glintdesign.export.glyphs import ASCENT, outlines, text_box
from glintdesign.export.pages import Circle, Line, Op, Rect, Text, bounds, clip_line, page_format
from glintdesign.export.tiles import tile_drawing
from glintmarkers.errors import UsageError


@pytest.mark.parametrize(
    ("text", "size"),
    [
        ("a4", (210.0, 297.0)),
        ("Letter", (215.9, 279.4)),
        ("12x12in", (304.8, 304.8)),
        ("300x200mm", (300.0, 200.0)),
        ("30x20cm", (300.0, 200.0)),
        ("22cmx20cm", (220.0, 200.0)),
        ("8.5x11in", (215.9, 279.4)),
    ],
)
def test_page_format_reads_names_and_sizes(text, size):
    page = page_format(text)
    assert (page.width, page.height) == pytest.approx(size)


@pytest.mark.parametrize("text", ["b5", "300x200", "0x200mm", "axbmm", "300x200furlong"])
def test_page_format_rejects_unknown_pages(text):
    with pytest.raises(UsageError, match="unknown page"):
        page_format(text)


def test_page_format_asks_for_the_unit_of_a_bare_size():
    with pytest.raises(UsageError, match=r"did you mean 300x200mm\?"):
        page_format("300x200")


def test_content_area_leaves_margins_header_and_footer():
    area = content_area(page_format("a4", margin=10.0))
    assert (area.x0, area.x1) == (10.0, 200.0)
    assert area.y0 > 10.0 and area.y1 < 287.0
    with pytest.raises(UsageError, match="too small for 40 mm margins"):
        content_area(page_format("a4", margin=40.0))


def test_clip_line_keeps_the_inside_part_only():
    window = Rect(0.0, 0.0, 10.0, 10.0)
    clipped = clip_line(Line(-5.0, 5.0, 15.0, 5.0, Op.GUIDE), window)
    assert (clipped.x0, clipped.y0, clipped.x1, clipped.y1) == (0.0, 5.0, 10.0, 5.0)
    diagonal = clip_line(Line(-10.0, -10.0, 20.0, 20.0, Op.GUIDE), window)
    assert (diagonal.x0, diagonal.y0, diagonal.x1, diagonal.y1) == pytest.approx((0.0, 0.0, 10.0, 10.0))
    assert clip_line(Line(11.0, 0.0, 20.0, 10.0, Op.GUIDE), window) is None


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-300, 300), st.floats(-300, 300), st.floats(1.0, 15.0)),
        min_size=1,
        max_size=30,
    )
)
def test_tiling_puts_every_cut_circle_on_exactly_one_tile_and_keeps_it_whole(circles):
    area = Rect(10.0, 40.0, 200.0, 273.0)
    drawing = tuple(Circle(x, y, r, Op.CUT) for x, y, r in circles)
    tiles = tile_drawing(drawing, area, overlap=34.0)
    placed = [e for tile in tiles for e in tile.elements if isinstance(e, Circle) and e.op is Op.CUT]
    assert len(placed) == len(drawing)
    for circle in placed:
        assert area.contains(Rect(circle.x - circle.r, circle.y - circle.r, circle.x + circle.r, circle.y + circle.r))
    # Tiles keep the drawing's geometry: circles on one tile keep their relative positions.
    first = tiles[0]
    if len(tiles) == 1:
        found = [(c.x, c.y) for c in first.elements if isinstance(c, Circle) and c.op is Op.CUT]
        want = [(c.x, c.y) for c in drawing]
        offsets = np.array(found) - np.array(want)
        assert np.allclose(offsets, offsets[0])


def test_tiling_clips_lines_and_marks_the_overlap_with_crosses():
    area = Rect(0.0, 0.0, 100.0, 100.0)
    drawing = (Line(0.0, 50.0, 250.0, 50.0, Op.GUIDE), Circle(240.0, 50.0, 5.0, Op.CUT))
    tiles = tile_drawing(drawing, area, overlap=20.0)
    assert (tiles[0].rows, tiles[0].cols) == (1, 3)
    assert all(tile.label.startswith("tile row 1/1") for tile in tiles)
    for tile in tiles:
        for element in tile.elements:
            if isinstance(element, Line):
                assert bounds([element]).x0 >= -1e-9 and bounds([element]).x1 <= 100.0 + 1e-9
    crosses = [e for tile in tiles for e in tile.elements if isinstance(e, Circle) and e.op is Op.GUIDE]
    assert len(crosses) == 2 * 2  # two overlap strips, each cross printed on both neighbours


def test_glyph_outlines_fill_the_text_box():
    text = Text(10.0, 20.0, "ID 3 lamp", 4.0)
    box = text_box(text)
    points = np.array([p for contour in outlines(text) for _, *pts in contour for p in pts])
    assert points[:, 0].min() >= box.x0 - 0.1 and points[:, 0].max() <= box.x1 + 0.1
    assert points[:, 1].min() >= box.y0 - 0.1 and points[:, 1].max() <= box.y1 + 0.1
    assert points[:, 1].max() - 20.0 == pytest.approx(ASCENT * 4.0, abs=0.02)  # the ascender of "l"
    assert math.isclose(text_box(Text(10.0, 20.0, "ID 3 lamp", 4.0, align="centre")).x0, 10.0 - box.width / 2)
