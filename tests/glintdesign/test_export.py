"""Fabrication templates measured from the files themselves: PDF vectors and rasters, SVG rendered
by rsvg-convert, DXF read back with ezdxf, and a placement-template round trip through OpenCV."""

from __future__ import annotations

import itertools
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import pdfplumber
import pypdfium2 as pdfium
import pytest

from glintdesign.cli import main
from glintdesign.export import (
    RenderOptions,
    TemplateOptions,
    cutting_template,
    export_files,
    page_format,
    placement_template,
    write_placement_template,
)
from glintdesign.export.frame import RULER_MM
from glintdesign.export.output import write_files
from glintdesign.export.templates import ANCHOR_FILL, OUTLINE_WIDTH_MM
from glintmarkers.bundled import open_layouts
from glintmarkers.layout import Corner, MarkerLayout, bit_cells, bits_to_code

MM_PER_PT = 25.4 / 72.0
DPI = 600
LAYOUT = MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=10, name="lamp", id=3)
SMALL_4X4 = MarkerLayout(grid=4, pitch=40.0, patch_diameter=12.0, anchor_diameter=20.0, code=0b101101010110, id=7)
A4 = TemplateOptions(page_format("a4"))
SVG = "http://www.w3.org/2000/svg"


# ---- measuring helpers ------------------------------------------------------------------------
def rasterise_pdf(path: Path, page: int = 0, dpi: int = DPI) -> np.ndarray:
    """An RGB raster of one PDF page at ``dpi``."""
    document = pdfium.PdfDocument(str(path))
    image = document[page].render(scale=dpi / 72.0).to_numpy()[..., ::-1]  # BGR → RGB
    document.close()
    return image


def render_svg(path: Path, dpi: int = DPI) -> np.ndarray:
    """An RGB raster of an SVG rendered by rsvg-convert at ``dpi``, on white."""
    out = path.with_suffix(".png")
    subprocess.run(["rsvg-convert", "-d", str(dpi), "-p", str(dpi), "-b", "white", str(path), "-o", str(out)], check=True)
    return cv2.cvtColor(cv2.imread(str(out), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def red_rings(image: np.ndarray, dpi: int, max_mm: float | None = None) -> list[tuple[float, float, float]]:
    """Circles drawn as red strokes: (x, y, diameter) in page mm, y up from the page bottom.

    Each ring's centre is the ink-weighted centroid of its pixels and its radius the ink-weighted
    mean distance from it, both unbiased by the stroke width (pixel centres at +0.5). Red shapes
    wider than ``max_mm`` (a weeding box) are skipped.
    """
    redness = cv2.subtract(np.ascontiguousarray(image[..., 0]), np.ascontiguousarray(image[..., 1]))
    mask = (redness > 5).astype(np.uint8)
    _count, _, stats, _ = cv2.connectedComponentsWithStats(cv2.dilate(mask, np.ones((3, 3), np.uint8)), connectivity=8)
    px_per_mm = dpi / 25.4
    height_mm = image.shape[0] / px_per_mm
    out = []
    for x0, y0, w, h, area in stats[1:]:
        if area < 50 or (max_mm is not None and max(w, h) > max_mm * px_per_mm):
            continue
        weight = redness[y0 : y0 + h, x0 : x0 + w].astype(np.float64) / 255.0
        rows, cols = np.mgrid[y0 : y0 + h, x0 : x0 + w] + 0.5
        cy, cx = np.average(rows, weights=weight), np.average(cols, weights=weight)
        radius = np.average(np.hypot(rows - cy, cols - cx), weights=weight)
        out.append((cx / px_per_mm, height_mm - cy / px_per_mm, 2 * radius / px_per_mm))
    return out


def pdf_cut_circles(path: Path, page: int = 0, *, round_only: bool = True) -> list[tuple[float, float, float]]:
    """Red stroked curves of a PDF page from its vector content: (x, y, diameter) in mm.

    ``round_only`` asserts that every curve's bounding box is square (a circle, not an ellipse).
    """
    with pdfplumber.open(str(path)) as pdf:
        curves = pdf.pages[page].curves
    out = []
    for curve in curves:
        colour = tuple(round(float(v), 3) for v in (curve.get("stroking_color") or ()))
        if colour != (1.0, 0.0, 0.0):
            continue
        width, height = (curve["x1"] - curve["x0"]) * MM_PER_PT, (curve["y1"] - curve["y0"]) * MM_PER_PT
        assert not round_only or width == pytest.approx(height, abs=1e-3)
        out.append(((curve["x0"] + curve["x1"]) / 2 * MM_PER_PT, (curve["y0"] + curve["y1"]) / 2 * MM_PER_PT, width))
    return out


def assert_matches_layout(found: list[tuple[float, float, float]], layout: MarkerLayout, kerf: float = 0.0) -> None:
    """Every patch found once, diameters (+ ``kerf``) within 0.05 mm, every centre distance within 0.1 mm."""
    patches = layout.patches()
    assert len(found) == len(patches)
    design = np.array([(p.x, p.y) for p in patches])
    measured = np.array([(x, y) for x, y, _ in found])
    offset = measured.mean(axis=0) - design.mean(axis=0)
    order = [int(np.argmin(np.hypot(*(measured - offset - xy).T))) for xy in design]
    assert sorted(order) == list(range(len(patches)))
    for patch, index in zip(patches, order):
        assert found[index][2] == pytest.approx(patch.diameter + kerf, abs=0.05)
    for (i, a), (j, b) in itertools.combinations(enumerate(order), 2):
        want = np.hypot(*(design[i] - design[j]))
        assert np.hypot(*(measured[a] - measured[b])) == pytest.approx(want, abs=0.1)


def ruler_ends_raster(image: np.ndarray, dpi: int, margin_mm: float = 10.0) -> float:
    """Distance between the ruler's two end ticks, from the raster (mm).

    Only the end ticks reach 4–5.5 mm above the base line (page y = margin + 8 mm).
    """
    px_per_mm = dpi / 25.4
    base_row = image.shape[0] - (margin_mm + 8.0) * px_per_mm
    band = image[int(base_row - 5.5 * px_per_mm) : int(base_row - 4.0 * px_per_mm), : int(150 * px_per_mm)]
    ink = (255.0 - band.mean(axis=2)).sum(axis=0)
    columns = np.nonzero(ink > 0.05 * ink.max())[0]
    runs = np.split(columns, np.nonzero(np.diff(columns) > 1)[0] + 1)
    assert len(runs) == 2
    centres = [np.average(run + 0.5, weights=ink[run]) for run in runs]
    return (centres[1] - centres[0]) / px_per_mm


def test_red_rings_measures_a_synthetic_ring_exactly():
    """The ring helper against ground truth: an anti-aliased 16 mm circle drawn by OpenCV."""
    px_per_mm = DPI / 25.4
    image = np.full((800, 800, 3), 255, np.uint8)
    shift = 8
    centre = (round(400.3 * 2**shift), round(390.7 * 2**shift))
    cv2.circle(image, centre, round(8.0 * px_per_mm * 2**shift), (255, 0, 0), 2, cv2.LINE_AA, shift)
    ((x, y, d),) = red_rings(image, DPI)
    assert d == pytest.approx(16.0, abs=0.01)
    # OpenCV puts pixel centres at integer coordinates, the helper at +0.5 (pixel areas).
    assert x == pytest.approx((400.3 + 0.5) / px_per_mm, abs=0.005)
    assert 800 / px_per_mm - y == pytest.approx((390.7 + 0.5) / px_per_mm, abs=0.005)


# ---- PDF ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("export")
    write_files(export_files([LAYOUT], folder, ("pdf", "svg", "dxf"), A4))
    return folder


@pytest.fixture(scope="module")
def kerfed(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("kerf")
    write_files(export_files([LAYOUT], folder, ("pdf", "dxf"), TemplateOptions(page_format("letter"), kerf=0.15)))
    return folder


def test_pdf_vector_cut_circles_match_the_design(exported):
    assert_matches_layout(pdf_cut_circles(exported / "marker-03-lamp-cut.pdf"), LAYOUT)


def test_pdf_raster_cut_circles_match_the_design(exported):
    image = rasterise_pdf(exported / "marker-03-lamp-cut.pdf")
    assert_matches_layout(red_rings(image, DPI), LAYOUT)


def test_pdf_kerf_moves_cut_paths_out_by_half_the_kerf(kerfed):
    path = kerfed / "marker-03-lamp-cut.pdf"
    assert_matches_layout(pdf_cut_circles(path), LAYOUT, kerf=0.15)
    assert_matches_layout(red_rings(rasterise_pdf(path), DPI), LAYOUT, kerf=0.15)


def test_pdf_ruler_measures_100_mm_in_vectors_and_raster(exported):
    path = exported / "marker-03-lamp-cut.pdf"
    with pdfplumber.open(str(path)) as pdf:
        lines = pdf.pages[0].lines
    tall = sorted(
        (line for line in lines if abs((line["y1"] - line["y0"]) * MM_PER_PT - 6.0) < 1e-3 and line["x0"] == line["x1"]),
        key=lambda line: line["x0"],
    )
    assert len(tall) == 2
    assert (tall[1]["x0"] - tall[0]["x0"]) * MM_PER_PT == pytest.approx(RULER_MM, abs=1e-3)
    assert ruler_ends_raster(rasterise_pdf(path), DPI) == pytest.approx(RULER_MM, abs=0.1)


def test_pdf_inch_square_is_one_inch(exported):
    with pdfplumber.open(str(exported / "marker-03-lamp-placement.pdf")) as pdf:
        squares = [r for r in pdf.pages[0].rects + pdf.pages[0].curves if abs((r["x1"] - r["x0"]) - 72) < 0.5]
    assert squares and all(abs((s["y1"] - s["y0"]) * MM_PER_PT - 25.4) < 1e-3 for s in squares)


def test_pdf_printer_scale_corrects_each_axis(tmp_path):
    files = export_files([LAYOUT], tmp_path, ("pdf",), A4, RenderOptions(printer_scale=(1.01, 0.99)))
    write_files(files)
    circles = pdf_cut_circles(tmp_path / "marker-03-lamp-cut.pdf", round_only=False)
    xs, ys = sorted({round(x, 3) for x, _, _ in circles}), sorted({round(y, 3) for _, y, _ in circles})
    assert xs[-1] - xs[0] == pytest.approx(150.0 * 1.01, abs=1e-3)
    assert ys[-1] - ys[0] == pytest.approx(150.0 * 0.99, abs=1e-3)


def test_pdf_is_byte_identical_and_carries_print_settings_and_metadata(exported, tmp_path):
    write_files(export_files([LAYOUT], tmp_path, ("pdf",), A4))
    for name in ("marker-03-lamp-cut.pdf", "marker-03-lamp-placement.pdf"):
        data = (tmp_path / name).read_bytes()
        assert data == (exported / name).read_bytes()
        assert re.search(rb"/PrintScaling\s*/None", data)
    with pdfplumber.open(str(exported / "marker-03-lamp-placement.pdf")) as pdf:
        meta = pdf.metadata
        text = pdf.pages[0].extract_text()
    assert "placement template" in meta["Title"] and "ID 3 lamp" in meta["Subject"]
    assert "Print at 100 % / actual size" in text and "span" in text and "UP" in text


def test_pdf_bytes_do_not_depend_on_the_process(tmp_path):
    """A fresh interpreter with another hash seed writes the bytes this process writes."""
    layout = open_layouts("paper-3x3").get(10)
    here = tmp_path / "here"
    here.mkdir()
    write_files(export_files([layout], here, ("pdf",), A4))
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    command = [sys.executable, "-m", "glintdesign.cli", "export", "paper-3x3", "--ids", "10", "-o", str(tmp_path / "there")]
    subprocess.run(command, check=True, env=env, capture_output=True)
    for name in ("marker-10-paper-3x3-10-cut.pdf", "marker-10-paper-3x3-10-placement.pdf"):
        assert (here / name).read_bytes() == (tmp_path / "there" / name).read_bytes()


def test_large_marker_is_tiled_with_every_cut_circle_on_exactly_one_tile(tmp_path):
    board = MarkerLayout(grid=4, pitch=120.0, patch_diameter=16.0, anchor_diameter=30.0, code=4095, id=0)
    write_files(export_files([board], tmp_path, ("pdf",), A4))
    cut = tmp_path / "marker-00-cut.pdf"
    with pdfplumber.open(str(cut)) as pdf:
        pages = len(pdf.pages)
        sizes = {(round(p.width * MM_PER_PT, 1), round(p.height * MM_PER_PT, 1)) for p in pdf.pages}
    assert pages > 1 and sizes <= {(210.0, 297.0), (297.0, 210.0)}
    circles = [c for page in range(pages) for c in pdf_cut_circles(cut, page)]
    assert sorted(round(d, 3) for _, _, d in circles) == sorted(p.diameter for p in board.patches())
    with pdfplumber.open(str(tmp_path / "marker-00-placement.pdf")) as pdf:
        assert all("tile" in page.extract_text() for page in pdf.pages)


@pytest.mark.parametrize("template", [placement_template, cutting_template])
def test_tiled_template_draws_each_text_once_whole_inside_the_printable_area(template):
    from collections import Counter

    from glintdesign.export.frame import content_area, frame_elements
    from glintdesign.export.pages import Text, element_bounds

    frame = len(frame_elements(A4.page, "", "", ""))  # every page starts with its header and footer
    board = open_layouts("paper-board-4x4").layouts[0]
    tiled = template(board, A4)
    whole = template(board, TemplateOptions(page_format("1000x1000mm")))
    assert len(tiled.pages) > 1 and len(whole.pages) == 1
    drawn = []
    for page in tiled.pages:
        area = content_area(A4.page.landscape() if page.width > page.height else A4.page)
        texts = [e for e in page.elements[frame:] if isinstance(e, Text)]
        assert all(area.contains(element_bounds(e)) for e in texts), [
            e.text for e in texts if not area.contains(element_bounds(e))
        ]
        drawn += [e.text for e in texts]
    assert Counter(drawn) == Counter(e.text for e in whole.pages[0].elements[frame:] if isinstance(e, Text))


# ---- SVG ----------------------------------------------------------------------------------------
needs_rsvg = pytest.mark.skipif(shutil.which("rsvg-convert") is None, reason="rsvg-convert (librsvg2-bin) not installed")


@needs_rsvg
@pytest.mark.parametrize("profile", ["standard", "cricut"])
def test_svg_rendered_by_rsvg_matches_the_design(tmp_path, profile):
    write_files(export_files([LAYOUT], tmp_path, ("svg",), A4, RenderOptions(svg_profile=profile)))
    image = render_svg(tmp_path / "marker-03-lamp-cut.svg")
    assert image.shape[:2] == (round(297 / 25.4 * DPI), round(210 / 25.4 * DPI))
    assert_matches_layout(red_rings(image, DPI), LAYOUT)


@needs_rsvg
def test_svg_draws_the_same_artwork_and_text_as_the_pdf(exported):
    """SVG text is glyph outlines of the PDF's embedded font: the two rasters coincide to a pixel."""
    pdf = cv2.cvtColor(
        np.ascontiguousarray(rasterise_pdf(exported / "marker-03-lamp-placement.pdf", dpi=150)), cv2.COLOR_RGB2GRAY
    )
    svg = cv2.cvtColor(render_svg(exported / "marker-03-lamp-placement.svg", dpi=150), cv2.COLOR_RGB2GRAY)
    dark_pdf, dark_svg = (pdf < 160).astype(np.uint8), (svg < 160).astype(np.uint8)
    near = np.ones((3, 3), np.uint8)
    for a, b in ((dark_pdf, dark_svg), (dark_svg, dark_pdf)):
        stray = (a & (1 - cv2.dilate(b, near))).sum() / a.sum()
        assert stray < 0.01


def test_svg_follows_the_cutter_conventions(exported):
    text = (exported / "marker-03-lamp-placement.svg").read_text()
    root = ET.fromstring(text)
    assert (root.get("width"), root.get("height"), root.get("viewBox")) == ("210mm", "297mm", "0 0 210 297")
    assert "transform" not in text and "<text" not in text
    assert [g.get("id") for g in root.findall(f"{{{SVG}}}g")] == ["ink", "guide"]  # a jig has nothing to cut
    cut_root = ET.fromstring((exported / "marker-03-lamp-cut.svg").read_text())
    assert [g.get("id") for g in cut_root.findall(f"{{{SVG}}}g")] == ["ink", "guide", "cut"]
    cut = cut_root.find(f"{{{SVG}}}g[@id='cut']")
    assert (cut.get("stroke"), cut.get("stroke-width"), cut.get("fill")) == ("#FF0000", "0.01", "none")
    circles = cut.findall(f"{{{SVG}}}circle")
    assert sorted(float(c.get("r")) for c in circles) == sorted(p.radius for p in LAYOUT.patches())


def test_svg_cricut_profile_is_in_inches_at_72_units_and_cut_only(tmp_path):
    write_files(export_files([LAYOUT], tmp_path, ("svg",), A4, RenderOptions(svg_profile="cricut")))
    root = ET.fromstring((tmp_path / "marker-03-lamp-cut.svg").read_text())
    assert root.get("width") == f"{210 / 25.4:.4f}in" and root.get("height") == f"{297 / 25.4:.4f}in"
    view = [float(v) for v in root.get("viewBox").split()]
    assert view[2:] == pytest.approx([210 / 25.4 * 72, 297 / 25.4 * 72], abs=1e-3)
    assert [g.get("id") for g in root.findall(f"{{{SVG}}}g")] == ["cut"]
    radii = sorted(float(c.get("r")) * 25.4 / 72 for c in root.iter(f"{{{SVG}}}circle"))
    assert radii == pytest.approx(sorted(p.radius for p in LAYOUT.patches()), abs=1e-4)
    jig = ET.fromstring((tmp_path / "marker-03-lamp-placement.svg").read_text())
    assert [g.get("id") for g in jig.findall(f"{{{SVG}}}g")] == ["ink", "guide"]  # nothing to cut: printed whole


# ---- DXF ----------------------------------------------------------------------------------------
def test_dxf_is_r2000_in_millimetres_with_exact_cut_circles(kerfed):
    import ezdxf

    doc = ezdxf.readfile(str(kerfed / "marker-03-lamp-cut.dxf"))
    assert doc.dxfversion == "AC1015" and doc.header["$INSUNITS"] == 4 and doc.units == ezdxf.units.MM
    assert doc.layers.get("CUT").color == 1
    circles = doc.modelspace().query("CIRCLE[layer=='CUT']")
    found = [(c.dxf.center.x, c.dxf.center.y, 2 * c.dxf.radius) for c in circles]
    assert sorted(r for *_, r in found) == pytest.approx(sorted(p.diameter + 0.15 for p in LAYOUT.patches()), abs=1e-9)
    design = np.array([(p.x, p.y) for p in LAYOUT.patches()])
    measured = np.array([(x, y) for x, y, _ in found])
    offset = measured.mean(axis=0) - design.mean(axis=0)
    assert sorted(map(tuple, np.round(measured - offset, 9))) == sorted(map(tuple, np.round(design, 9)))
    assert {e.dxftype() for e in doc.modelspace().query("*[layer=='CUT']")} == {"CIRCLE"}


def test_dxf_text_with_non_ascii_characters_reads_back_unchanged(tmp_path):
    import ezdxf

    from glintdesign.export.pages import Text

    layout = MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=10, name="lamp×2−b", id=3)
    document = cutting_template(layout, A4)
    expected = sorted(e.text for e in document.pages[0].elements if isinstance(e, Text))
    assert any("×" in text and "−" in text for text in expected)
    write_files(export_files([layout], tmp_path, ("dxf",), A4))
    doc = ezdxf.readfile(str(tmp_path / "marker-03-lamp-2-b-cut.dxf"))
    assert doc.header["$DWGCODEPAGE"] == "ANSI_1252"
    # × is a cp1252 byte; − is not, so it is stored as the DXF escape \\U+2212, which CAD programs
    # (and ezdxf.decode_dxf_unicode) read as the character.
    texts = [ezdxf.decode_dxf_unicode(t.dxf.text) for t in doc.modelspace().query("TEXT")]
    assert sorted(texts) == expected


# ---- placement template round trip ------------------------------------------------------------
def find_dots(image: np.ndarray, dpi: int) -> list[tuple[float, float, float]]:
    """Filled patches of a placement raster: (x, y, diameter) in mm, y up; lines and text removed."""
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    ink = (gray < 235).astype(np.uint8)
    kernel_px = int(round(1.5 * dpi / 25.4)) | 1
    solid = cv2.morphologyEx(ink, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kernel_px, kernel_px)))
    contours, _ = cv2.findContours(solid, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    px_per_mm = dpi / 25.4
    out = []
    for contour in contours:
        area, perimeter = cv2.contourArea(contour), cv2.arcLength(contour, True)
        if area < (3 * px_per_mm) ** 2 or 4 * np.pi * area / perimeter**2 < 0.85:
            continue
        m = cv2.moments(contour)
        cx, cy = m["m10"] / m["m00"], m["m01"] / m["m00"]
        out.append((cx / px_per_mm, (image.shape[0] - cy) / px_per_mm, 2 * np.sqrt(area / np.pi) / px_per_mm))
    return out


def decode_dots(dots: list[tuple[float, float, float]], grid: int) -> tuple[int, tuple[int, int]]:
    """The code and anchor cell read from dot centres with the layout model's cell conventions."""
    xy = np.array([(x, y) for x, y, _ in dots])
    left, right, top = xy[:, 0].min(), xy[:, 0].max(), xy[:, 1].max()
    pitch = (right - left) / (grid - 1)
    cells = {(int(round((top - y) / pitch)), int(round((x - left) / pitch))) for x, y in xy}
    bits = "".join("1" if cell in cells else "0" for cell in bit_cells(grid))
    anchor = max(dots, key=lambda dot: dot[2])
    return bits_to_code(bits), (int(round((top - anchor[1]) / pitch)), int(round((anchor[0] - left) / pitch)))


@pytest.mark.parametrize(
    "layout",
    [
        LAYOUT,
        MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=0, id=0),
        MarkerLayout(
            grid=3, pitch=60.0, patch_diameter=12.0, anchor_diameter=20.0, code=31, id=31, anchor_corner=Corner.BOTTOM_LEFT
        ),
        SMALL_4X4,
    ],
    ids=["code10", "code0", "code31-bottom-left", "4x4"],
)
def test_placement_template_round_trip_decodes_the_design(tmp_path, layout):
    (path,) = write_placement_template(layout, tmp_path / "jig.pdf", page="letter")
    dots = find_dots(rasterise_pdf(path, dpi=200), 200)
    assert len(dots) == layout.dot_count
    code, anchor = decode_dots(dots, layout.grid)
    assert code == layout.code
    assert anchor == layout.anchor_corner.cell(layout.grid)
    # The printed outline is centred on the patch edge, so the dot's ink reaches half its width beyond.
    assert_matches_layout(dots, layout, kerf=OUTLINE_WIDTH_MM)


def test_placement_template_marks_every_patch_and_the_anchor():
    doc = placement_template(LAYOUT, A4)
    (page,) = doc.pages
    fills = [c for c in page.circles() if c.fill]
    assert len(fills) == LAYOUT.dot_count
    assert [c.fill for c in fills].count(ANCHOR_FILL) == 1
    anchor = next(c for c in fills if c.fill == ANCHOR_FILL)
    assert anchor.r == LAYOUT.anchor_diameter / 2


# ---- CLI and errors -----------------------------------------------------------------------------
def test_cli_exports_a_library_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["export", "paper-3x3", "--ids", "0-1", "--format", "pdf,svg,dxf", "-o", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert len(names) == 2 * 2 * 3 and "marker-00-paper-3x3-00-cut.dxf" in names
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert main(["export", "paper-3x3", "--ids", "0-1", "-o", str(out)]) == 1
    assert "already exists" in capsys.readouterr().err
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


@pytest.mark.parametrize(
    ("argv", "code", "message"),
    [
        (["--format", "png"], 2, "unknown format 'png'"),
        (["--page", "b5"], 2, "unknown page 'b5'"),
        (["--page", "120x120mm"], 2, "too small for 10 mm margins"),
        (["--page", "a4", "--margin", "100mm"], 2, "too small for 100 mm margins"),
        (["--kerf", "6mm"], 2, "not smaller than the smallest patch radius"),
        (["--printer-scale", "1.0,x"], 2, "--printer-scale"),
        (["--svg-profile", "inkscape"], 2, ""),
        (["--ids", "40"], 1, "no layout with ID 40"),
    ],
)
def test_cli_errors_are_one_line_and_write_nothing(tmp_path, capsys, argv, code, message):
    out = tmp_path / "out"
    if argv[0] == "--svg-profile":
        with pytest.raises(SystemExit) as exc:
            main(["export", "paper-3x3", "-o", str(out), *argv])
        assert exc.value.code == code
    else:
        assert main(["export", "paper-3x3", "-o", str(out), *argv]) == code
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_cli_rejects_a_library_with_no_layouts(tmp_path, capsys):
    empty = tmp_path / "empty.json"
    empty.write_text('{"format": "glintmarkers.library", "version": 1, "name": "e", "layouts": []}')
    assert main(["export", str(empty), "-o", str(tmp_path / "out")]) == 1
    assert "has no layouts" in capsys.readouterr().err


def test_cutting_template_rejects_a_kerf_as_large_as_a_patch_radius():
    from glintmarkers.errors import UsageError

    with pytest.raises(UsageError, match="smallest patch radius"):
        cutting_template(LAYOUT, TemplateOptions(page_format("a4"), kerf=6.0))


def test_cli_names_a_layout_file_without_an_id_by_its_code(tmp_path, capsys):
    lamp = tmp_path / "lamp.json"
    assert main(["new", "--grid", "3", "--span", "15cm", "--code", "10", "--name", "lamp", "-o", str(lamp)]) == 0
    out = tmp_path / "out"
    assert main(["export", str(lamp), "-o", str(out), "--kerf", "0mm", "--margin", "0mm"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["marker-code10-lamp-cut.pdf", "marker-code10-lamp-placement.pdf"]
    with pdfplumber.open(str(out / "marker-code10-lamp-placement.pdf")) as pdf:
        text = pdf.pages[0].extract_text()
    assert "code 10 lamp" in text and "ID 0" not in text
    capsys.readouterr()
    assert main(["export", str(lamp), "--ids", "0", "-o", str(tmp_path / "none")]) == 1
    assert "no layout with ID 0 (its layout has no ID)" in capsys.readouterr().err
