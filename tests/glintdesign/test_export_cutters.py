"""Cutting machines, measured from the files: the cricut mat, registration of tiles in every profile,
print-then-cut marks, the jig's DXF layers, the kerf test, the assembly page and PNG previews."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pdfplumber
import pytest

from glintdesign.cli import main
from glintdesign.export.kerftest import KERF_CIRCLES_MM, KERF_SQUARES_MM
from glintdesign.export.profiles import CRICUT_MAT_MARGIN_MM, CRICUT_PRINT_THEN_CUT_MM, SILHOUETTE_INSET_MM
from glintmarkers.bundled import open_layouts
from glintmarkers.layout import MarkerLayout

MM_PER_PT = 25.4 / 72.0
SVG = "{http://www.w3.org/2000/svg}"
DRAW_PDF = (0.0, 0.45, 0.0)
RED = (1.0, 0.0, 0.0)
#: The 24 cm 4×4 marker of the issue: 80 mm pitch, 12 mm patches, 20 mm anchor, 256 mm of cut paths.
MARKER_24CM = MarkerLayout(grid=4, pitch=80.0, patch_diameter=12.0, anchor_diameter=20.0, code=0b101101010110, id=5, name="big")


# ---- reading the files -------------------------------------------------------------------------
def svg_page(path: Path) -> dict:
    """One SVG page read back: its label, and the circles of each group id as (x, y, r) in mm, y up."""
    root = ET.fromstring(path.read_text())
    view = [float(v) for v in root.get("viewBox").split()]
    width = root.get("width")
    mm_per_unit = float(width[:-2]) / view[2] if width.endswith("mm") else float(width[:-2]) * 25.4 / view[2]
    height_mm = view[3] * mm_per_unit
    desc = root.find(f"{SVG}desc")
    groups: dict[str, list] = {}
    for group in root.iter(f"{SVG}g"):
        circles = [
            (float(c.get("cx")) * mm_per_unit, height_mm - float(c.get("cy")) * mm_per_unit, float(c.get("r")) * mm_per_unit)
            for c in group.findall(f"{SVG}circle")
        ]
        groups[group.get("id")] = np.array(circles).reshape(-1, 3)
    return {"label": "" if desc is None else desc.text, "groups": groups, "size": (view[2] * mm_per_unit, height_mm)}


def pdf_pages(path: Path) -> list[dict]:
    """Each PDF page's text and its stroked circles by colour, (x, y, r) in mm, y up."""
    out = []
    with pdfplumber.open(str(path)) as pdf:
        for page in pdf.pages:
            by_colour: dict[tuple, list] = {}
            for curve in page.curves:
                colour = tuple(round(float(v), 3) for v in (curve.get("stroking_color") or ()))
                x = (curve["x0"] + curve["x1"]) / 2 * MM_PER_PT
                y = (curve["y0"] + curve["y1"]) / 2 * MM_PER_PT
                by_colour.setdefault(colour, []).append((x, y, (curve["x1"] - curve["x0"]) / 2 * MM_PER_PT))
            out.append({"text": page.extract_text(), "circles": {k: np.array(v) for k, v in by_colour.items()}})
    return out


def dxf_page(path: Path) -> dict:
    import ezdxf

    doc = ezdxf.readfile(str(path))
    layers: dict[str, list] = {}
    for circle in doc.modelspace().query("CIRCLE"):
        layers.setdefault(circle.dxf.layer, []).append((circle.dxf.center.x, circle.dxf.center.y, circle.dxf.radius))
    return {"label": doc.ezdxf_metadata().get("PAGE", ""), "layers": {k: np.array(v) for k, v in layers.items()}, "doc": doc}


def tile_of(label: str) -> tuple[int, int]:
    row, col = re.search(r"tile row (\d+)/\d+, column (\d+)/\d+", label).groups()
    return int(row) - 1, int(col) - 1


# ---- reassembling tiles from their registration marks -------------------------------------------
def reassemble(tiles: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Place every tile by the registration marks it shares with its neighbours; returns all cut circles.

    ``tiles[(row, col)] = (marks (k, 2), cuts (n, 3))`` in page mm. A neighbour's shared mark is
    the pair that sits on the same page row (right neighbour) or column (neighbour below) and is
    the farthest apart on the page: the cross in the overlap strip, near one tile's edge and the
    other's opposite edge. Tiles reached twice must agree.
    """
    offsets = {(0, 0): np.zeros(2)}
    for row, col in sorted(tiles):
        here = offsets[(row, col)]
        marks = tiles[(row, col)][0]
        for (dr, dc), axis in (((0, 1), 1), ((1, 0), 0)):
            key = (row + dr, col + dc)
            if key not in tiles:
                continue
            other = tiles[key][0]
            pairs = [(a, b) for a in marks for b in other if abs(a[axis] - b[axis]) < 1e-3]
            if axis == 1:
                a, b = max(pairs, key=lambda pair: pair[0][0] - pair[1][0])
            else:
                a, b = max(pairs, key=lambda pair: pair[1][1] - pair[0][1])
            offset = here + a - b
            if key in offsets:
                assert np.allclose(offsets[key], offset, atol=1e-3), "registration marks disagree between neighbours"
            offsets[key] = offset
    assert set(offsets) == set(tiles)
    return np.vstack([cuts + np.array([*offsets[key], 0.0]) for key, (_, cuts) in tiles.items() if len(cuts)])


def assert_is_the_layout(cuts: np.ndarray, layout: MarkerLayout, tol: float = 0.05) -> float:
    """Every patch once, at its designed diameter; centres within ``tol`` after one translation. Returns the worst error."""
    design = np.array([(p.x, p.y, p.radius) for p in layout.patches()])
    assert len(cuts) == len(design)
    offset = cuts[:, :2].mean(axis=0) - design[:, :2].mean(axis=0)
    worst = 0.0
    for x, y, r in design:
        distance = np.hypot(cuts[:, 0] - offset[0] - x, cuts[:, 1] - offset[1] - y)
        nearest = int(np.argmin(distance))
        assert cuts[nearest, 2] == pytest.approx(r, abs=1e-3)
        worst = max(worst, float(distance[nearest]))
    assert worst <= tol
    return worst


# ---- the cricut mat ------------------------------------------------------------------------------
@pytest.fixture
def big_marker(tmp_path) -> Path:
    from glintmarkers.formats import dumps, layout_document

    path = tmp_path / "big.json"
    path.write_text(dumps(layout_document(MARKER_24CM)))
    return path


def test_the_24cm_4x4_marker_is_one_cut_file_on_a_12x12_mat(big_marker, tmp_path):
    out = tmp_path / "out"
    argv = ["export", str(big_marker), "--format", "svg", "--svg-profile", "cricut", "--page", "12x12in", "-o", str(out)]
    assert main(argv) == 0
    (cut,) = sorted(out.glob("*-cut*.svg"))
    assert cut.name == "marker-05-big-cut.svg"
    page = svg_page(cut)
    assert page["size"] == pytest.approx((304.8, 304.8), abs=1e-3)
    circles = page["groups"]["cut"]
    assert_is_the_layout(circles, MARKER_24CM, tol=1e-3)
    usable = (CRICUT_MAT_MARGIN_MM, 304.8 - CRICUT_MAT_MARGIN_MM)
    assert (circles[:, :2] - circles[:, 2:]).min() >= usable[0] and (circles[:, :2] + circles[:, 2:]).max() <= usable[1]
    # The mat page keeps only what Design Space should act on: the cuts and the pen-drawn label.
    root = ET.fromstring(cut.read_text())
    assert [g.get("id") for g in root.findall(f"{SVG}g")] == ["draw", "cut"]
    # A printed page keeps the header and ruler, so the same marker does not fit the same page whole.
    assert main(["export", str(big_marker), "--page", "12x12in", "-o", str(tmp_path / "pdf")]) == 0
    assert len(pdf_pages(tmp_path / "pdf" / "marker-05-big-cut.pdf")) == 2


# ---- registration of tiles ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def board_tiles(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("board-tiles")
    assert main(["export", "paper-board-4x4", "--format", "pdf,svg,dxf", "--page", "a4", "-o", str(out / "a4")]) == 0
    argv = [
        "export",
        "paper-board-4x4",
        "--format",
        "svg",
        "--svg-profile",
        "cricut",
        "--page",
        "12x12in",
        "-o",
        str(out / "mat"),
    ]
    assert main(argv) == 0
    return out


def _tiles_pdf(path: Path):
    pages = pdf_pages(path)
    marks = {tile_of(p["text"]): (p["circles"][DRAW_PDF][:, :2], p["circles"].get(RED, np.empty((0, 3)))) for p in pages}
    return marks


def _tiles_svg(paths: list[Path]):
    tiles = {}
    for path in paths:
        page = svg_page(path)
        tiles[tile_of(page["label"])] = (page["groups"]["draw"][:, :2], page["groups"].get("cut", np.empty((0, 3))))
    return tiles


def _tiles_dxf(paths: list[Path]):
    tiles = {}
    for path in paths:
        page = dxf_page(path)
        tiles[tile_of(page["label"])] = (page["layers"]["DRAW"][:, :2], page["layers"].get("CUT", np.empty((0, 3))))
    return tiles


@pytest.mark.parametrize("profile", ["pdf", "svg-standard", "svg-cricut", "dxf"])
def test_the_36cm_board_reassembles_from_its_registration_marks_in_every_profile(board_tiles, profile):
    board = open_layouts("paper-board-4x4").layouts[0]
    stem = "marker-00-paper-board-4x4-cut"
    if profile == "pdf":
        tiles = _tiles_pdf(board_tiles / "a4" / f"{stem}.pdf")
    elif profile == "dxf":
        tiles = _tiles_dxf(sorted((board_tiles / "a4").glob(f"{stem}-*.dxf")))
    else:
        folder = board_tiles / ("a4" if profile == "svg-standard" else "mat")
        tiles = _tiles_svg(sorted(folder.glob(f"{stem}-*.svg")))
    assert len(tiles) > 1 and all(len(marks) >= 1 for marks, _ in tiles.values())
    assert_is_the_layout(reassemble(tiles), board, tol=0.05)


def test_registration_crosses_keep_clear_of_the_cut_circles(board_tiles):
    """A cross that lands on a patch would be cut or drawn over it: they slide along the strip instead."""
    from glintdesign.export.tiles import CROSS_CLEARANCE_MM, CROSS_MM

    crosses = 0
    for path in sorted((board_tiles / "mat").glob("*-cut-*.svg")):
        groups = svg_page(path)["groups"]
        cuts = groups.get("cut", np.empty((0, 3)))
        for x, y, _ in groups["draw"]:
            # The cross's square (half-width 2.5 mm + clearance) never touches a cut circle.
            dx = np.maximum(np.abs(cuts[:, 0] - x) - (CROSS_MM / 2 + CROSS_CLEARANCE_MM), 0.0)
            dy = np.maximum(np.abs(cuts[:, 1] - y) - (CROSS_MM / 2 + CROSS_CLEARANCE_MM), 0.0)
            assert np.all(np.hypot(dx, dy) >= cuts[:, 2] - 1e-6)
            crosses += 1
    assert crosses >= 4


def test_tiled_cut_subtitle_is_a_sentence(board_tiles):
    text = pdf_pages(board_tiles / "a4" / "marker-00-paper-board-4x4-cut.pdf")[0]["text"]
    assert "front view, true scale. Tiles overlap: align the crosses." in text


# ---- print then cut -------------------------------------------------------------------------------
def test_silhouette_print_then_cut_marks_sit_where_studio_looks(tmp_path):
    out = tmp_path / "out"
    argv = ["export", "paper-3x3", "--ids", "10", "--format", "pdf,dxf", "--print-then-cut", "silhouette", "-o", str(out)]
    assert main(argv) == 0
    with pdfplumber.open(str(out / "marker-10-paper-3x3-10-cut.pdf")) as pdf:
        page = pdf.pages[0]
        height = page.height * MM_PER_PT
        square = [r for r in page.rects + page.curves if abs((r["x1"] - r["x0"]) * MM_PER_PT - 5.0) < 0.01]
        lines = [
            line for line in page.lines if abs(max(line["x1"] - line["x0"], line["y1"] - line["y0"]) * MM_PER_PT - 20.0) < 0.01
        ]
        width = page.width * MM_PER_PT
        ink = page.extract_words() + [o for o in page.lines + page.curves + page.rects if o not in square and o not in lines]
    (mark,) = square
    assert mark["x0"] * MM_PER_PT == pytest.approx(SILHOUETTE_INSET_MM, abs=1e-3)
    assert height - mark["y1"] * MM_PER_PT == pytest.approx(SILHOUETTE_INSET_MM, abs=1e-3)  # from the top edge
    assert len(lines) == 4  # two L-shaped corners, 20 mm arms
    # Nothing else is printed within 2 mm of the square or of the L corners' 20 mm boxes.
    inset, keep = SILHOUETTE_INSET_MM, 2.0
    boxes = [
        (inset - keep, height - inset - 5.0 - keep, inset + 5.0 + keep, height - inset + keep),  # the square, top left
        (width - inset - 20.0 - keep, height - inset - 20.0 - keep, width - inset + keep, height - inset + keep),  # top right
        (inset - keep, inset - keep, inset + 20.0 + keep, inset + 20.0 + keep),  # bottom left
    ]
    for item in ink:
        x0, x1 = item["x0"] * MM_PER_PT, item["x1"] * MM_PER_PT
        y0, y1 = height - item["bottom"] * MM_PER_PT, height - item["top"] * MM_PER_PT
        for bx0, by0, bx1, by1 in boxes:
            assert x1 <= bx0 + 1e-3 or x0 >= bx1 - 1e-3 or y1 <= by0 + 1e-3 or y0 >= by1 - 1e-3, (
                item.get("text"),
                (x0, y0, x1, y1),
            )
    doc = dxf_page(out / "marker-10-paper-3x3-10-cut.dxf")["doc"]
    assert len(doc.modelspace().query("*[layer=='REGMARK']")) == 5


def test_cricut_print_then_cut_fills_design_spaces_area(tmp_path):
    out = tmp_path / "out"
    argv = ["export", "paper-3x3", "--ids", "10", "--format", "svg", "--svg-profile", "cricut", "--print-then-cut", "cricut"]
    assert main([*argv, "-o", str(out)]) == 0
    page = svg_page(out / "marker-10-paper-3x3-10-cut.svg")
    assert page["size"] == pytest.approx(CRICUT_PRINT_THEN_CUT_MM, abs=1e-3)
    assert_is_the_layout(page["groups"]["cut"], open_layouts("paper-3x3").get(10), tol=1e-3)


# ---- the jig's DXF layers ---------------------------------------------------------------------------
def test_dxf_placement_jig_puts_the_anchor_and_the_empty_cells_on_their_own_layers(tmp_path):
    import ezdxf

    layout = open_layouts("paper-3x3").get(10)  # code 10: 6 patches, 3 empty cells
    assert main(["export", "paper-3x3", "--ids", "10", "--format", "dxf", "-o", str(tmp_path)]) == 0
    doc = ezdxf.readfile(str(tmp_path / "marker-10-paper-3x3-10-placement.dxf"))
    assert doc.layers.get("ANCHOR").color == 30 and doc.layers.get("EMPTY").color == 8
    anchor_circles = doc.modelspace().query("CIRCLE[layer=='ANCHOR']")
    assert [round(c.dxf.radius, 6) for c in anchor_circles] == [layout.anchor_diameter / 2]
    assert [t.dxf.text for t in doc.modelspace().query("TEXT[layer=='ANCHOR']")] == ["orientation anchor"]
    empty = doc.modelspace().query("CIRCLE[layer=='EMPTY']")
    assert len(empty) == layout.grid**2 - layout.dot_count
    assert {round(c.dxf.radius, 6) for c in empty} == {layout.patch_diameter / 2}


# ---- the kerf test page -------------------------------------------------------------------------------
@pytest.mark.parametrize("kerf", [0.0, 0.15])
def test_kerf_test_page_cuts_nested_circles_and_squares_at_their_printed_sizes(tmp_path, kerf):
    target = tmp_path / "kerf.pdf"
    assert main(["kerf-test", "-o", str(target), "--kerf", f"{kerf}mm"]) == 0
    with pdfplumber.open(str(target)) as pdf:
        page = pdf.pages[0]
        red = [c for c in page.curves + page.rects if tuple(round(float(v), 3) for v in c["stroking_color"]) == RED]
        words = {w["text"] for w in page.extract_words()}
    sizes = sorted(round((c["x1"] - c["x0"]) * MM_PER_PT, 3) for c in red)
    nominal = sorted([d for group in KERF_CIRCLES_MM for d in group] + list(KERF_SQUARES_MM))
    assert sizes == pytest.approx([n + kerf for n in nominal], abs=2e-3)
    squares = [c for c in red if c in page.rects or len(c.get("pts", ())) <= 5]
    assert len(squares) >= len(KERF_SQUARES_MM)
    assert {f"{n:g}" for n in nominal} <= words  # each nominal size printed beside its shape


def test_kerf_test_for_the_cricut_mat_is_cut_and_draw_only(tmp_path):
    target = tmp_path / "kerf.svg"
    assert main(["kerf-test", "-o", str(target), "--svg-profile", "cricut", "--page", "12x12in"]) == 0
    root = ET.fromstring(target.read_text())
    assert [g.get("id") for g in root.findall(f"{SVG}g")] == ["draw", "cut"]
    assert len(root.find(f"{SVG}g[@id='cut']").findall(f"{SVG}circle")) == sum(len(g) for g in KERF_CIRCLES_MM)


# ---- the assembly page and previews ---------------------------------------------------------------------
def test_assembly_page_gives_the_steps_and_the_distances_to_measure(tmp_path):
    out = tmp_path / "out"
    assert main(["export", "paper-3x3", "--ids", "10", "--assembly", "--material", "3m-983", "-o", str(out)]) == 0
    with pdfplumber.open(str(out / "marker-10-paper-3x3-10-assembly.pdf")) as pdf:
        text = pdf.pages[0].extract_text()
    layout = open_layouts("paper-3x3").get(10)
    assert "span (adjacent corners): 150.0 mm; diagonal (opposite corners): 212.1 mm" in text
    assert "3M Diamond Grade 983" in text and "top-right" in text and "transfer tape" in text
    assert text.count("row ") >= layout.dot_count  # every patch's centre listed


def test_preview_png_is_a_true_scale_raster_of_the_page(tmp_path):
    import cv2
    from test_export import assert_matches_layout, red_rings

    out = tmp_path / "out"
    assert main(["export", "paper-3x3", "--ids", "10", "--preview", "-o", str(out)]) == 0
    image = cv2.cvtColor(cv2.imread(str(out / "marker-10-paper-3x3-10-cut-preview.png")), cv2.COLOR_BGR2RGB)
    assert image.shape[:2] == (round(297 / 25.4 * 100), round(210 / 25.4 * 100))
    assert_matches_layout(red_rings(image, 100), open_layouts("paper-3x3").get(10))


def test_export_json_lists_every_written_file(tmp_path, capsys):
    import json

    assert main(["export", "paper-3x3", "--ids", "1", "--format", "svg", "--assembly", "-o", str(tmp_path), "--json"]) == 0
    files = [Path(f).name for f in json.loads(capsys.readouterr().out)["files"]]
    assert files == [
        "marker-01-paper-3x3-01-cut.svg",
        "marker-01-paper-3x3-01-placement.svg",
        "marker-01-paper-3x3-01-assembly.svg",
    ]


def test_cricut_print_then_cut_prints_the_labels_of_a_sheet_instead_of_drawing_them(tmp_path):
    target = tmp_path / "sheet.svg"
    argv = ["sheet", "paper-3x3", "--ids", "0-3", "--svg-profile", "cricut", "--print-then-cut", "cricut", "-o", str(target)]
    assert main(argv) == 0
    root = ET.fromstring(target.read_text())
    groups = [g for g in root.findall(f"{SVG}g") if g.get("id", "").startswith("marker-")]
    assert len(groups) == 4
    for group in groups:
        key = group.get("id")
        assert [g.get("id") for g in group.findall(f"{SVG}g")] == [f"{key}-print-draw", f"{key}-cut"]
        assert group.find(f"{SVG}g[@id='{key}-print-draw']").findall(f"{SVG}path")  # the label's glyphs
