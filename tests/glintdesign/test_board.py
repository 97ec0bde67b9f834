"""``glint-design board``: the printed calibration board is found by OpenCV and is true to scale.

The PDF is rasterised (pdfium) and the SVG rendered (rsvg-convert) at a known resolution; OpenCV's
ChArUco detector must find every corner with the right IDs, and the corner spacing measured on
the raster must be the square size asked for.
"""

from __future__ import annotations

import shutil
import subprocess

import cv2
import numpy as np
import pypdfium2 as pdfium
import pytest

from glintdesign.cli import main
from glintmarkers.camera_calibration import CalibrationBoard

DPI = 600


def _pdf_grey(path, dpi: int = DPI) -> np.ndarray:
    document = pdfium.PdfDocument(str(path))
    image = document[0].render(scale=dpi / 72.0, grayscale=True).to_numpy()
    document.close()
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def _measured_square_mm(grey: np.ndarray, board: CalibrationBoard, dpi: int = DPI) -> tuple[int, float]:
    """(corners found, square size in mm measured from them), all IDs checked."""
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board.opencv_board()).detectBoard(grey)
    assert ids is not None
    ids = ids.ravel()
    obj = board.corner_points_mm()[ids][:, :2]
    # the raster is a flat, square-on view: an affine map board mm → px (a homography would fit noise)
    affine = np.linalg.lstsq(np.column_stack([obj, np.ones(len(obj))]), corners.reshape(-1, 2).astype(float), rcond=None)[0]
    scale = np.sqrt(abs(np.linalg.det(affine[:2])))  # px per board mm
    return len(ids), board.square_mm * scale / (dpi / 25.4)


@pytest.mark.parametrize("squares,square,marker", [((7, 5), "12mm", "9mm"), ((5, 4), "4mm", "3mm")])
def test_printed_charuco_board_is_detected_at_true_scale(tmp_path, squares, square, marker):
    out = tmp_path / "board.pdf"
    args = ["board", "--squares", f"{squares[0]}x{squares[1]}", "--square", square, "--marker", marker, "-o", str(out)]
    assert main(args) == 0
    board = CalibrationBoard(squares=squares, square_mm=float(square[:-2]), marker_mm=float(marker[:-2]))
    found, measured = _measured_square_mm(_pdf_grey(out), board)
    assert found == (squares[0] - 1) * (squares[1] - 1)
    assert measured == pytest.approx(board.square_mm, rel=0.003)


@pytest.mark.skipif(shutil.which("rsvg-convert") is None, reason="rsvg-convert (librsvg2-bin) not installed")
def test_svg_board_matches(tmp_path):
    assert main(["board", "--format", "svg", "--square", "10mm", "--marker", "7mm", "-o", str(tmp_path / "b.svg")]) == 0
    png = tmp_path / "b.png"
    dpi = 300
    subprocess.run(
        ["rsvg-convert", "-d", str(dpi), "-p", str(dpi), "-b", "white", str(tmp_path / "b.svg"), "-o", str(png)], check=True
    )
    grey = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    board = CalibrationBoard(square_mm=10.0, marker_mm=7.0)
    found, measured = _measured_square_mm(grey, board, dpi)
    assert found == 24 and measured == pytest.approx(10.0, rel=0.003)


def test_chessboard_and_errors(tmp_path, capsys):
    out = tmp_path / "chess.pdf"
    assert main(["board", "--board", "chessboard", "--squares", "9x6", "--square", "15mm", "-o", str(out)]) == 0
    dpi = 150
    found, corners = cv2.findChessboardCornersSB(_pdf_grey(out, dpi), (8, 5))
    assert found
    step = np.median(np.linalg.norm(np.diff(corners.reshape(5, 8, 2), axis=1), axis=2))
    assert step / (dpi / 25.4) == pytest.approx(15.0, rel=0.003)
    assert main(["board", "--board", "chessboard", "--square", "15mm", "-o", str(out)]) == 1  # exists
    assert "already exists" in capsys.readouterr().err
    assert main(["board", "--squares", "20x20", "--square", "2cm", "--dictionary", "6x6_250", "-o", str(tmp_path / "x.pdf")]) == 2
    assert "does not fit on page A4" in capsys.readouterr().err
