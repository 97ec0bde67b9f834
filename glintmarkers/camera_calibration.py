"""Eye-camera calibration: a printed board filmed by the eye camera → intrinsics and distortion.

The board is either a **ChArUco** board (a chessboard whose white squares hold ArUco markers, so
every corner is identified even when the board is only partly in view — the default, since an
eye camera at 2–4 cm rarely sees a whole board) or a plain **chessboard** (every inner corner
must be visible). :class:`CalibrationBoard` is the one description of the board: the runtime
detects it (``glint-markers camera calibrate``) and the designer prints it at true scale
(``glint-design board``) from :meth:`CalibrationBoard.black_rectangles`, so what is printed is
what is looked for.

:func:`calibrate` runs OpenCV's ``calibrateCamera`` on the views in which the board was found,
reports the RMS reprojection error and each view's, drops the views that fit far worse than the
rest (a blurred or moving frame, a misread corner) and calibrates once more without them. The
result writes as OpenCV FileStorage YAML, the file ``glint-markers run --camera`` reads.

Board frame: origin at the board's top-left corner as printed, +x right, +y down, millimetres
(OpenCV's board convention); square (0, 0) at the top left is black.

Examples
--------
>>> board = CalibrationBoard(squares=(5, 4), square_mm=4.0, marker_mm=3.0)
>>> board.size_mm, len(board.corner_points_mm())
((20.0, 16.0), 12)
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from glintmarkers.errors import GlintError, UsageError
from glintmarkers.optics import Camera

BOARD_KINDS = ("charuco", "chessboard")
#: Distortion models: OpenCV's five coefficients, two radial terms only, or the rational model.
MODELS = ("standard", "radial2", "rational")


@dataclass(frozen=True)
class CalibrationBoard:
    """A calibration target.

    Parameters
    ----------
    kind : str
        ``charuco`` (default) or ``chessboard``.
    squares : tuple of int
        Squares across and down (columns, rows); the inner corners are one fewer each way.
    square_mm : float
        Side of one chessboard square, mm (as printed: measure it).
    marker_mm : float
        ChArUco only: side of the ArUco marker inside each white square, mm.
    dictionary : str
        ChArUco only: the ArUco dictionary, OpenCV's name without ``DICT_`` (``4x4_50``,
        ``5x5_100``, ``apriltag_36h11``...).
    """

    kind: str = "charuco"
    squares: tuple[int, int] = (7, 5)
    square_mm: float = 4.0
    marker_mm: float = 3.0
    dictionary: str = "4x4_50"

    def __post_init__(self) -> None:
        if self.kind not in BOARD_KINDS:
            raise UsageError(f"unknown board {self.kind!r} (known: {', '.join(BOARD_KINDS)})")
        cols, rows = self.squares
        if cols < 3 or rows < 3 or cols > 64 or rows > 64:
            raise UsageError(f"a board needs 3 to 64 squares each way, got {cols}×{rows}")
        if not 0 < self.square_mm < 1000:
            raise UsageError(f"the square size must be positive, got {self.square_mm:g} mm")
        if self.kind == "charuco":
            if not 0 < self.marker_mm < self.square_mm:
                raise UsageError(f"the marker ({self.marker_mm:g} mm) must be smaller than the square ({self.square_mm:g} mm)")
            needed = (cols * rows) // 2
            if self._aruco_dictionary().bytesList.shape[0] < needed:
                raise UsageError(f"dictionary {self.dictionary} has fewer than the {needed} markers a {cols}×{rows} board needs")

    @property
    def size_mm(self) -> tuple[float, float]:
        """Width and height of the board, mm."""
        return (self.squares[0] * self.square_mm, self.squares[1] * self.square_mm)

    def describe(self) -> str:
        """One line naming every parameter a detector needs (printed on the board's page)."""
        cols, rows = self.squares
        text = f"{self.kind} {cols}×{rows} squares of {self.square_mm:g} mm"
        if self.kind == "charuco":
            text += f", {self.marker_mm:g} mm markers from {self.dictionary}"
        return text

    def options(self) -> str:
        """The command-line options that name this board (``--board charuco --squares 7x5 ...``)."""
        text = f"--board {self.kind} --squares {self.squares[0]}x{self.squares[1]} --square {self.square_mm:g}mm"
        if self.kind == "charuco":
            text += f" --marker {self.marker_mm:g}mm --dictionary {self.dictionary}"
        return text

    def corner_points_mm(self) -> np.ndarray:
        """The inner corners in the board frame (n, 3), mm, in the order the detectors number them."""
        cols, rows = self.squares
        if self.kind == "charuco":
            return np.asarray(self.opencv_board().getChessboardCorners(), dtype=float).reshape(-1, 3)
        xs, ys = np.meshgrid(np.arange(1, cols), np.arange(1, rows))
        return np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)]) * self.square_mm

    def black_rectangles(self) -> tuple[tuple[float, float, float, float], ...]:
        """Everything printed black, as rectangles ``(x0, y0, x1, y1)`` in the board frame, mm.

        The black chessboard squares, and for ChArUco each marker's black cells (its one-cell
        border and its 0 bits), merged along rows so a page holds few elements.
        """
        cols, rows = self.squares
        s = self.square_mm
        out: list[tuple[float, float, float, float]] = []
        marked = set()
        if self.kind == "charuco":
            board = self.opencv_board()
            dictionary = board.getDictionary()
            cells = dictionary.markerSize + 2
            for marker_id, corners in zip(board.getIds().ravel(), board.getObjPoints()):
                x0, y0 = float(corners[0][0]), float(corners[0][1])
                marked.add((int(x0 // s), int(y0 // s)))
                bits = dictionary.generateImageMarker(int(marker_id), cells, borderBits=1) < 128
                out.extend(_row_runs(bits, x0, y0, self.marker_mm / cells))
        for row in range(rows):
            for col in range(cols):
                if (col + row) % 2 == 0 and (col, row) not in marked:
                    out.append((col * s, row * s, (col + 1) * s, (row + 1) * s))
        return tuple(out)

    def opencv_board(self):
        """The ``cv2.aruco.CharucoBoard`` (ChArUco only; lengths in mm)."""
        import cv2

        if self.kind != "charuco":
            raise UsageError("a chessboard has no ArUco board")
        return cv2.aruco.CharucoBoard(tuple(self.squares), self.square_mm, self.marker_mm, self._aruco_dictionary())

    def _aruco_dictionary(self):
        import cv2

        name = "DICT_" + self.dictionary.upper().removeprefix("DICT_")
        if not hasattr(cv2.aruco, name):
            raise UsageError(f"unknown ArUco dictionary {self.dictionary!r} (e.g. 4x4_50, 5x5_100, 6x6_250, apriltag_36h11)")
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))

    def detector(self) -> BoardDetector:
        """A detector of this board in grey frames."""
        return BoardDetector(self)


def _row_runs(black: np.ndarray, x0: float, y0: float, cell: float) -> list[tuple[float, float, float, float]]:
    """Horizontal runs of black cells of a marker bitmap as rectangles, mm."""
    out = []
    for r, line in enumerate(black):
        c = 0
        while c < len(line):
            if not line[c]:
                c += 1
                continue
            start = c
            while c < len(line) and line[c]:
                c += 1
            out.append((x0 + start * cell, y0 + r * cell, x0 + c * cell, y0 + (r + 1) * cell))
    return out


@dataclass(frozen=True)
class BoardView:
    """The board found in one frame: matched image points (n, 2) px and board points (n, 3) mm."""

    label: str
    t: float
    image_points: np.ndarray = field(repr=False)
    object_points: np.ndarray = field(repr=False)

    @property
    def count(self) -> int:
        return len(self.image_points)


class BoardDetector:
    """Finds a :class:`CalibrationBoard` in 8-bit grey frames.

    A ChArUco view needs at least ``min_corners`` identified corners that do not all lie on
    one line; a chessboard view needs every inner corner.
    """

    def __init__(self, board: CalibrationBoard, min_corners: int = 6):
        import cv2

        self.board = board
        self.min_corners = min_corners
        self._points = board.corner_points_mm()
        if board.kind == "charuco":
            self._charuco = cv2.aruco.CharucoDetector(board.opencv_board())

    def detect(self, grey: np.ndarray, label: str = "", t: float = 0.0) -> BoardView | None:
        """The board in ``grey``, or ``None`` when it is not (well enough) in view."""
        import cv2

        if self.board.kind == "chessboard":
            cols, rows = self.board.squares
            found, corners = cv2.findChessboardCornersSB(grey, (cols - 1, rows - 1), cv2.CALIB_CB_NORMALIZE_IMAGE)
            if not found:
                return None
            return BoardView(label, t, corners.reshape(-1, 2).astype(float), self._points.copy())
        corners, ids, _, _ = self._charuco.detectBoard(grey)
        if ids is None or len(ids) < self.min_corners:
            return None
        ids = ids.ravel()
        obj = self._points[ids]
        if np.linalg.matrix_rank(obj[:, :2] - obj[:, :2].mean(axis=0), tol=1e-6 * self.board.square_mm) < 2:
            return None  # collinear corners fix no homography
        return BoardView(label, t, corners.reshape(-1, 2).astype(float), obj)


@dataclass(frozen=True)
class CalibrationResult:
    """A calibration: the camera, its RMS reprojection error (px) and what went into it.

    ``view_errors_px`` is each used view's RMS error, in the order of ``views``; ``bad_views``
    lists the views dropped as fitting far worse than the rest, with their error in the first fit;
    ``coverage`` is the fraction of a 6 × 6 grid over the image that board corners fell into
    (low coverage leaves the distortion at the edges extrapolated).
    """

    camera: Camera
    rms_px: float
    views: tuple[BoardView, ...]
    view_errors_px: tuple[float, ...]
    bad_views: tuple[tuple[str, float], ...]
    frames_examined: int
    coverage: float
    board: CalibrationBoard
    model: str

    def to_dict(self) -> dict:
        K = self.camera.matrix
        return {
            "rms_px": round(self.rms_px, 4),
            "fx": round(K[0, 0], 3),
            "fy": round(K[1, 1], 3),
            "cx": round(K[0, 2], 3),
            "cy": round(K[1, 2], 3),
            "distortion": [round(d, 6) for d in self.camera.dist],
            "image_size": [self.camera.width, self.camera.height],
            "views_used": len(self.views),
            "frames_examined": self.frames_examined,
            "coverage": round(self.coverage, 3),
            "worst_views": [
                {"view": v.label, "error_px": round(e, 4)}
                for e, v in sorted(zip(self.view_errors_px, self.views), key=lambda p: -p[0])[:5]
            ],
            "bad_views": [{"view": label, "error_px": round(e, 4)} for label, e in self.bad_views],
            "board": self.board.describe(),
            "model": self.model,
        }

    def describe(self) -> str:
        K = self.camera.matrix
        lines = [
            f"Calibrated from {len(self.views)} views of {self.frames_examined} frames examined "
            f"({self.board.describe()}, {self.model} distortion model)",
            f"  RMS reprojection error {self.rms_px:.3f} px; corners cover {100 * self.coverage:.0f} % of the image",
            f"  fx {K[0, 0]:.2f}  fy {K[1, 1]:.2f}  cx {K[0, 2]:.2f}  cy {K[1, 2]:.2f} px "
            f"({self.camera.width}×{self.camera.height})",
            "  distortion " + " ".join(f"{d:+.5f}" for d in self.camera.dist),
        ]
        if self.bad_views:
            lines.append(
                f"  {len(self.bad_views)} bad view(s) dropped: "
                + ", ".join(f"{label} ({e:.2f} px)" for label, e in self.bad_views)
            )
        if self.coverage < 0.5:
            lines.append("  warning: the board reached little of the image; show it near the edges and corners too")
        return "\n".join(lines)

    def write(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write the camera as OpenCV FileStorage YAML, with the calibration's figures beside it."""
        return self.camera.to_yaml(
            path,
            overwrite=overwrite,
            extra={
                "avg_reprojection_error": self.rms_px,
                "views_used": len(self.views),
                "board": self.board.describe(),
                "distortion_model": self.model,
                "calibration_time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            },
        )


def collect_views(
    frames: Iterable[tuple[str, float, np.ndarray | None]],
    board: CalibrationBoard,
    *,
    step: int = 1,
    min_motion: float = 0.02,
) -> tuple[list[BoardView], int, tuple[int, int] | None]:
    """Detect the board in every ``step``-th frame; keep views that differ from the last one kept.

    ``frames`` yields ``(label, t, grey_or_None)``. A view whose corners moved less than
    ``min_motion`` × the image diagonal (mean over the shared corners) since the last kept view
    adds nothing but weight to one pose and is skipped. Returns the views, the number of frames
    examined and the image size (width, height) of the frames.
    """
    detector = board.detector()
    views: list[BoardView] = []
    examined = 0
    size: tuple[int, int] | None = None
    for i, (label, t, grey) in enumerate(frames):
        if i % step or grey is None:
            continue
        if size is None:
            size = (grey.shape[1], grey.shape[0])
        elif size != (grey.shape[1], grey.shape[0]):
            raise GlintError(
                f"{label}: frame size {grey.shape[1]}×{grey.shape[0]} differs from the first frames' {size[0]}×{size[1]}"
            )
        examined += 1
        view = detector.detect(grey, label, t)
        if view is None:
            continue
        if views and _motion(views[-1], view) < min_motion * math.hypot(*size):
            continue
        views.append(view)
    return views, examined, size


def _motion(a: BoardView, b: BoardView) -> float:
    """Mean displacement (px) of the corners two views share (infinite when they share none)."""
    keys_a = {tuple(p): i for i, p in enumerate(np.round(a.object_points, 6))}
    pairs = [(keys_a[tuple(p)], j) for j, p in enumerate(np.round(b.object_points, 6)) if tuple(p) in keys_a]
    if not pairs:
        return math.inf
    ia, ib = zip(*pairs)
    return float(np.mean(np.linalg.norm(a.image_points[list(ia)] - b.image_points[list(ib)], axis=1)))


def calibrate(
    views: list[BoardView],
    image_size: tuple[int, int],
    board: CalibrationBoard,
    *,
    model: str = "standard",
    max_views: int = 60,
    min_views: int = 5,
    bad_factor: float = 3.0,
    bad_floor_px: float = 0.5,
    frames_examined: int | None = None,
) -> CalibrationResult:
    """Calibrate from board views (at most ``max_views``, spread evenly over the recording).

    While the worst view's RMS error exceeds both ``bad_factor`` × the median view error and
    ``bad_floor_px``, it is dropped as bad and the camera calibrated again without it (at most a
    quarter of the views, never below ``min_views``).

    Raises
    ------
    GlintError
        With fewer than ``min_views`` usable views, or when OpenCV's calibration fails.
    """
    if model not in MODELS:
        raise UsageError(f"unknown distortion model {model!r} (known: {', '.join(MODELS)})")
    if len(views) < min_views:
        raise GlintError(
            f"the board was found in only {len(views)} distinct view(s); at least {min_views} are needed: "
            "move the board (or the glasses) through the image and tilt it between views"
        )
    if len(views) > max_views:
        keep = np.linspace(0, len(views) - 1, max_views).round().astype(int)
        views = [views[i] for i in sorted(set(keep))]
    camera, rms, errors = _fit(views, image_size, model)
    bad_views: list[tuple[str, float]] = []
    while len(views) > min_views and len(bad_views) < len(views) // 4:
        worst = int(np.argmax(errors))  # one at a time: a bad view drags its neighbours' errors up too
        if errors[worst] <= max(bad_factor * float(np.median(errors)), bad_floor_px):
            break
        bad_views.append((views[worst].label, float(errors[worst])))
        views = views[:worst] + views[worst + 1 :]
        camera, rms, errors = _fit(views, image_size, model)
    return CalibrationResult(
        camera=camera,
        rms_px=rms,
        views=tuple(views),
        view_errors_px=tuple(float(e) for e in errors),
        bad_views=tuple(bad_views),
        frames_examined=len(views) if frames_examined is None else frames_examined,
        coverage=_coverage(views, image_size),
        board=board,
        model=model,
    )


def _fit(views: list[BoardView], image_size: tuple[int, int], model: str) -> tuple[Camera, float, np.ndarray]:
    import cv2

    flags = {"standard": 0, "radial2": cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST, "rational": cv2.CALIB_RATIONAL_MODEL}[
        model
    ]
    obj = [v.object_points.astype(np.float32) for v in views]
    img = [v.image_points.astype(np.float32).reshape(-1, 1, 2) for v in views]
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9)
    try:
        rms, K, dist, _, _, _, _, errors = cv2.calibrateCameraExtended(
            obj, img, image_size, None, None, flags=flags, criteria=criteria
        )
    except cv2.error as error:
        raise GlintError(f"OpenCV could not calibrate from these views: {str(error).strip().splitlines()[-1]}") from None
    if not np.all(np.isfinite(K)) or not np.all(np.isfinite(dist)):
        raise GlintError("the calibration did not converge: use more views, tilted more, covering more of the image")
    dist = dist.ravel()
    if model == "standard":
        dist = dist[:5]
    camera = Camera(K=tuple(map(tuple, K)), dist=tuple(dist), width=image_size[0], height=image_size[1])
    return camera, float(rms), np.asarray(errors, dtype=float).ravel()


def _coverage(views: list[BoardView], image_size: tuple[int, int], cells: int = 6) -> float:
    points = np.concatenate([v.image_points for v in views])
    col = np.clip((points[:, 0] / image_size[0] * cells).astype(int), 0, cells - 1)
    row = np.clip((points[:, 1] / image_size[1] * cells).astype(int), 0, cells - 1)
    return len(set(zip(col.tolist(), row.tolist()))) / cells**2
