"""Sticker sheets measured from their output files: gaps between cut circles, margins, labels."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import numpy as np
import pdfplumber
import pytest

from glintdesign.cli import main
from glintdesign.export import page_format
from glintdesign.export.glyphs import text_box
from glintdesign.export.pages import Op, Text
from glintdesign.export.sheets import SheetOptions, make_block, pack_sheets, sheet_document
from glintmarkers.bundled import open_layouts
from glintmarkers.errors import GlintError, UsageError
from glintmarkers.layout import MarkerLayout

MM_PER_PT = 25.4 / 72.0
LIBRARY = open_layouts("paper-3x3")


def dxf_circles(path: Path) -> np.ndarray:
    """(x, y, r) of every CIRCLE on the CUT layer of a DXF file."""
    import ezdxf

    doc = ezdxf.readfile(str(path))
    assert doc.units == ezdxf.units.MM
    return np.array([(c.dxf.center.x, c.dxf.center.y, c.dxf.radius) for c in doc.modelspace().query("CIRCLE[layer=='CUT']")])


def pdf_circles(path: Path) -> list[np.ndarray]:
    """(x, y, r) in mm of the red curves on each PDF page, from the vector content."""
    pages = []
    with pdfplumber.open(str(path)) as pdf:
        for page in pdf.pages:
            rows = [
                ((c["x0"] + c["x1"]) / 2 * MM_PER_PT, (c["y0"] + c["y1"]) / 2 * MM_PER_PT, (c["x1"] - c["x0"]) / 2 * MM_PER_PT)
                for c in page.curves
                if tuple(round(float(v), 3) for v in c["stroking_color"]) == (1.0, 0.0, 0.0)
            ]
            pages.append(np.array(rows))
    return pages


def min_gap(circles: np.ndarray) -> float:
    """The smallest edge-to-edge distance between any two circles."""
    centres, radii = circles[:, :2], circles[:, 2]
    distance = np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
    gaps = distance - radii[:, None] - radii[None, :]
    np.fill_diagonal(gaps, np.inf)
    return float(gaps.min())


def test_cli_packs_the_32_code_library_on_a4_and_reports_the_sheet_count(tmp_path, capsys):
    target = tmp_path / "sheet.pdf"
    assert main(["sheet", "paper-3x3", "--page", "a4", "-o", str(target)]) == 0
    out = capsys.readouterr().out
    reported = int(re.search(r"on (\d+) A4 sheets?", out).group(1))
    pages = pdf_circles(target)
    assert reported == len(pages) == pack_sheets(LIBRARY.layouts, SheetOptions(page_format("a4"))).sheet_count
    circles = np.vstack(pages)
    assert len(circles) == sum(layout.dot_count for layout in LIBRARY) == 208
    expected = sorted([10.0] * 32 + [6.0] * 176)
    assert sorted(np.round(circles[:, 2], 4)) == pytest.approx(expected, abs=1e-4)
    for page in pages:
        assert min_gap(page) >= 2.0 - 1e-4
        assert (page[:, 0] - page[:, 2]).min() >= 10.0 - 1e-4 and (page[:, 0] + page[:, 2]).max() <= 200.0 + 1e-4
        assert (page[:, 1] - page[:, 2]).min() >= 10.0 - 1e-4 and (page[:, 1] + page[:, 2]).max() <= 287.0 + 1e-4


def test_dxf_sheet_gaps_hold_exactly_with_kerf_and_a_custom_gap(tmp_path, capsys):
    target = tmp_path / "sheet.dxf"
    assert main(["sheet", "paper-3x3", "--page", "12x12in", "--gap", "3mm", "--kerf", "0.2mm", "-o", str(target)]) == 0
    files = sorted(tmp_path.glob("sheet*.dxf"))
    assert len(files) == int(re.search(r"on (\d+) ", capsys.readouterr().out).group(1))
    circles = [dxf_circles(path) for path in files]
    assert sum(len(c) for c in circles) == 208
    assert set(np.round(np.concatenate([c[:, 2] for c in circles]), 9)) == {6.1, 10.1}
    assert min(min_gap(c) for c in circles) >= 3.0 - 1e-9


def test_labels_stay_outside_every_cut_circle_and_name_each_group():
    plan = pack_sheets(LIBRARY.layouts, SheetOptions(page_format("letter")))
    document = sheet_document(plan, "paper-3x3")
    for page, blocks in zip(document.pages, plan.sheets):
        circles = page.circles(Op.CUT)
        labels = [e for e in page.elements if isinstance(e, Text) and e.text.startswith("ID ")]
        assert len(labels) == len(blocks)
        for label in labels:
            box = text_box(label)
            for c in circles:
                nearest_x, nearest_y = np.clip(c.x, box.x0, box.x1), np.clip(c.y, box.y0, box.y1)
                assert np.hypot(c.x - nearest_x, c.y - nearest_y) > c.r
    for blocks in plan.sheets:
        for placed in blocks:
            anchors = [r for *_, r, is_anchor in placed.block.circles if is_anchor]
            assert len(placed.block.circles) == placed.block.layout.dot_count
            assert anchors == [placed.block.layout.anchor_diameter / 2]


def test_blocks_never_overlap_each_other():
    plan = pack_sheets(LIBRARY.layouts, SheetOptions(page_format("a4"), copies=2))
    assert plan.marker_count == 64
    for blocks in plan.sheets:
        for a, b in itertools.combinations(blocks, 2):
            apart_x = a.x + a.block.width + 2.0 <= b.x + 1e-9 or b.x + b.block.width + 2.0 <= a.x + 1e-9
            apart_y = a.y + a.block.height + 2.0 <= b.y + 1e-9 or b.y + b.block.height + 2.0 <= a.y + 1e-9
            assert apart_x or apart_y


def test_copies_and_ids_select_what_is_packed(tmp_path, capsys):
    target = tmp_path / "s.svg"
    assert main(["sheet", "paper-3x3", "--ids", "0-5", "--copies", "3", "-o", str(target), "--json"]) == 0
    import json

    summary = json.loads(capsys.readouterr().out)
    assert summary["markers"] == 18
    assert summary["patches"] == 3 * sum(LIBRARY.get(i).dot_count for i in range(6))
    assert [Path(f).name for f in summary["files"]] == ["s.svg"]
    assert "<text" not in target.read_text() and 'width="210mm"' in target.read_text()


def test_a_marker_larger_than_the_sheet_is_a_clear_error():
    huge = MarkerLayout(grid=8, pitch=80.0, patch_diameter=40.0, anchor_diameter=50.0, code=2**60 - 1, id=0)
    with pytest.raises(GlintError, match="do not fit"):
        pack_sheets([huge], SheetOptions(page_format("a4")))


def test_sheet_errors(tmp_path, capsys):
    assert main(["sheet", "paper-3x3", "-o", str(tmp_path / "s.png")]) == 2
    assert "unknown format '.png'" in capsys.readouterr().err
    assert main(["sheet", "paper-3x3", "--copies", "0", "-o", str(tmp_path / "s.pdf")]) == 2
    assert main(["sheet", "paper-3x3", "--kerf", "7mm", "-o", str(tmp_path / "s.pdf")]) == 2
    assert "smallest patch radius" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
    with pytest.raises(UsageError, match="gap must be zero or positive") as error:
        SheetOptions(page_format("a4"), gap=-1.0)
    assert error.value.parameter == "gap"


def test_block_picks_the_most_compact_arrangement():
    layout = LIBRARY.get(31)
    block = make_block(layout, gap=2.0, kerf=0.0, label="ID 31")
    rows = {round(y, 6) for x, y, r, anchor in block.circles if not anchor}
    assert len(rows) == 2 and block.width < 100.0


def test_cli_accepts_zero_kerf_gap_and_margin(tmp_path):
    target = tmp_path / "sheet.dxf"
    argv = ["sheet", "paper-3x3", "--ids", "0-3", "-o", str(target), "--kerf", "0mm", "--gap", "0mm", "--margin", "0mm"]
    assert main(argv) == 0
    circles = dxf_circles(target)
    assert sorted(np.round(2 * circles[:, 2], 9)) == sorted(p.diameter for i in range(4) for p in LIBRARY.get(i).patches())
    assert min_gap(circles) >= -1e-9  # zero gap: the cut circles may touch, never overlap


def test_cli_labels_a_layout_file_without_an_id_by_its_code(tmp_path):
    lamp = tmp_path / "lamp.json"
    assert main(["new", "--grid", "3", "--span", "15cm", "--code", "10", "--name", "lamp", "-o", str(lamp)]) == 0
    assert main(["sheet", str(lamp), "-o", str(tmp_path / "sheet.pdf")]) == 0
    with pdfplumber.open(str(tmp_path / "sheet.pdf")) as pdf:
        text = pdf.pages[0].extract_text()
    assert "code 10 lamp" in text and "ID 0" not in text


# ---- whole markers, labelled and grouped per marker ----------------------------------------------
SVG_NS = "{http://www.w3.org/2000/svg}"
CODE_TO_ID = {layout.code: layout.id for layout in LIBRARY}


def decode_marker(circles: np.ndarray, grid: int) -> int:
    """The code of a marker drawn front view, from its patch circles (x, y, r) in mm, y up."""
    from test_export import decode_dots

    code, _anchor = decode_dots([(x, y, 2 * r) for x, y, r in circles], grid)
    return code


def svg_marker_groups(path: Path) -> list[tuple[dict, np.ndarray, int]]:
    """Each marker group of a sheet SVG: its attributes and title, its cut circles (mm, y up), its draw paths."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(path.read_text())
    height = float(root.get("height").removesuffix("mm"))
    out = []
    for group in root.findall(f"{SVG_NS}g"):
        if not (group.get("id") or "").startswith("marker-"):
            continue
        cut = group.find(f"{SVG_NS}g[@id='{group.get('id')}-cut']")
        draw = group.find(f"{SVG_NS}g[@id='{group.get('id')}-draw']")
        circles = np.array(
            [(float(c.get("cx")), height - float(c.get("cy")), float(c.get("r"))) for c in cut.iter(f"{SVG_NS}circle")]
        )
        attributes = {**group.attrib, "title": group.find(f"{SVG_NS}title").text}
        out.append((attributes, circles, len(draw.findall(f"{SVG_NS}path"))))
    return out


@pytest.fixture(scope="module")
def whole_sheets(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("whole")
    for suffix in ("svg", "pdf"):
        assert (
            main(["sheet", "paper-3x3", "--mode", "markers", "--page", "610x914mm", "-o", str(folder / f"sheet.{suffix}")]) == 0
        )
    return folder


def test_whole_marker_sheet_decodes_back_to_the_32_ids_from_the_svg_alone(whole_sheets):
    """Each marker is one group whose circles keep its geometry: read back, they give its code, and
    its title and data attributes give the ID that code belongs to."""
    seen = []
    for path in sorted(whole_sheets.glob("sheet-*.svg")):
        for attributes, circles, glyphs in svg_marker_groups(path):
            marker_id = int(attributes["data-marker-id"])
            assert attributes["title"].startswith(f"ID {marker_id} ")  # the label, also drawn in the draw layer
            assert glyphs > 0
            assert (
                decode_marker(circles, int(attributes["data-grid"]))
                == int(attributes["data-code"])
                == LIBRARY.get(marker_id).code
            )
            seen.append(marker_id)
    assert sorted(seen) == list(range(32))


def test_whole_marker_sheet_decodes_back_to_the_32_ids_from_a_600_dpi_raster(whole_sheets):
    """Found in a 50 dpi raster (the red weeding boxes and the patches inside them), each marker
    is rendered at 600 dpi (its box: a whole 610 × 914 mm sheet would be 300 Mpx) and every patch
    measured there: each box decodes to a code of the library, its patches at true size and true
    distances, and the 32 IDs come out once each."""
    import cv2
    import pypdfium2 as pdfium
    from test_export import red_rings

    low_dpi, high_dpi = 50, 600
    zoom, px_per_mm = high_dpi // low_dpi, high_dpi / 25.4
    document = pdfium.PdfDocument(str(whole_sheets / "sheet.pdf"))
    ids = []
    for page in document:
        width_pt, height_pt = page.get_size()
        low = page.render(scale=low_dpi / 72).to_numpy()[..., ::-1]
        redness = cv2.subtract(np.ascontiguousarray(low[..., 0]), np.ascontiguousarray(low[..., 1]))
        _, _, stats, _ = cv2.connectedComponentsWithStats((redness > 40).astype(np.uint8))
        big = 40.0 * low_dpi / 25.4
        boxes = [s for s in stats[1:] if max(s[2], s[3]) > big]
        patches = [s for s in stats[1:] if 3 < max(s[2], s[3]) <= big]
        for bx, by, bw, bh, _ in boxes:
            left, top, right, bottom = ((v * 72 / low_dpi) for v in (bx - 2, by - 2, bx + bw + 2, by + bh + 2))
            image = page.render(scale=high_dpi / 72, crop=(left, height_pt - bottom, width_pt - right, top)).to_numpy()[..., ::-1]
            rings = []
            for x, y, w, h, _ in (
                p for p in patches if bx < p[0] and p[0] + p[2] < bx + bw and by < p[1] and p[1] + p[3] < by + bh
            ):
                # The patch's window in the marker's raster (exact: array slicing), a little wider than its low-res box.
                c0, r0 = (x - 3 - (bx - 2)) * zoom, (y - 3 - (by - 2)) * zoom
                c1, r1 = (x + w + 3 - (bx - 2)) * zoom, (y + h + 3 - (by - 2)) * zoom
                window = image[r0:r1, c0:c1]
                middle = np.array(window.shape[1::-1]) / 2 / px_per_mm
                # The window may clip the weeding box's edge too: the patch is the ring at its middle.
                cx, cy, d = min(
                    red_rings(window, high_dpi, max_mm=40.0), key=lambda ring: np.hypot(*(np.array(ring[:2]) - middle))
                )
                rings.append((c0 / px_per_mm + cx, (image.shape[0] - r1) / px_per_mm + cy, d / 2))
            code = decode_marker(np.array(rings), 3)
            layout = LIBRARY.get(CODE_TO_ID[code])
            assert sorted(2 * r for *_, r in rings) == pytest.approx(sorted(p.diameter for p in layout.patches()), abs=0.01)
            measured = sorted(np.hypot(a[0] - b[0], a[1] - b[1]) for a, b in itertools.combinations(rings, 2))
            designed = sorted(np.hypot(a.x - b.x, a.y - b.y) for a, b in itertools.combinations(layout.patches(), 2))
            assert measured == pytest.approx(designed, abs=0.03)  # every centre distance
            ids.append(layout.id)
    assert sorted(ids) == list(range(32))


def test_whole_marker_blocks_keep_the_gap_and_their_label_inside_the_weeding_box():
    plan = pack_sheets(LIBRARY.layouts, SheetOptions(page_format("a3"), mode="markers"))
    document = sheet_document(plan, "paper-3x3")
    for page in document.pages:
        circles = np.array([(c.x, c.y, c.r) for c in page.circles(Op.CUT)])
        assert min_gap(circles) >= 2.0 - 1e-9
        groups = {g.key for g in page.groups}
        assert groups == {e.group for e in page.elements if e.group is not None}
        for key in groups:
            members = [e for e in page.elements if e.group == key]
            box = next(e for e in members if e.__class__.__name__ == "Polygon")
            (x0, y0), (x1, y1) = box.points[0], box.points[2]
            for circle in (e for e in members if e.__class__.__name__ == "Circle"):
                assert x0 + 2.0 <= circle.x - circle.r and circle.x + circle.r <= x1 - 2.0 + 1e-9
                assert y0 + 2.0 <= circle.y - circle.r + 1e-9 and circle.y + circle.r <= y1 - 2.0 + 1e-9
            label = next(e for e in members if isinstance(e, Text))
            assert label.op is Op.DRAW and x0 <= text_box(label).x0 and text_box(label).x1 <= x1


def test_dot_sheets_have_one_group_per_marker_in_svg_and_dxf(tmp_path):
    import ezdxf

    assert main(["sheet", "paper-3x3", "--ids", "0-9", "-o", str(tmp_path / "s.svg"), "--svg-profile", "cricut"]) == 0
    import xml.etree.ElementTree as ET

    root = ET.fromstring((tmp_path / "s.svg").read_text())
    groups = [g for g in root.findall(f"{SVG_NS}g") if (g.get("id") or "").startswith("marker-")]
    assert sorted(int(g.get("data-marker-id")) for g in groups) == list(range(10))
    for group in groups:  # the cricut mat keeps each marker's cuts and its pen-drawn label
        layout = LIBRARY.get(int(group.get("data-marker-id")))
        assert len(list(group.iter(f"{SVG_NS}circle"))) == layout.dot_count
        assert group.find(f"{SVG_NS}g[@id='{group.get('id')}-draw']") is not None
    assert main(["sheet", "paper-3x3", "--ids", "0-9", "-o", str(tmp_path / "s.dxf")]) == 0
    doc = ezdxf.readfile(str(tmp_path / "s.dxf"))
    names = sorted(name for name, _ in doc.groups)
    assert len(names) == 10 and all(name.startswith("MARKER-") for name in names)
    for name, group in doc.groups:
        layout = LIBRARY.get(int(name.split("-")[1]))
        assert sum(e.dxftype() == "CIRCLE" for e in group) == layout.dot_count
        assert [e.dxf.layer for e in group if e.dxftype() == "TEXT"] == ["DRAW"]
