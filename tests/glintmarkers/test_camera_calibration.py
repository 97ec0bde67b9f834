"""Eye-camera calibration on boards rendered through the eye-camera model, and camera files.

The oracle: OpenCV's own ChArUco image (``CharucoBoard.generateImage``) placed at known poses
in front of a known :class:`~glintmarkers.optics.Camera` with distortion, rendered by inverse
mapping every output pixel (``Camera.undistort_points``, then the board plane's homography) —
so the calibration must give back that camera's focal length.
"""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from glintmarkers.camera_calibration import CalibrationBoard, calibrate, collect_views
from glintmarkers.cli import main
from glintmarkers.errors import GlintError, UsageError
from glintmarkers.frames import rotation_from_angles
from glintmarkers.optics import Camera
from glintmarkers.pipeline.camera import camera_for_frames, load_camera

TRUE_CAMERA = Camera(
    K=((1100.0, 0.0, 646.0), (0.0, 1100.0, 355.0), (0.0, 0.0, 1.0)),
    dist=(-0.12, 0.05, 0.0004, -0.0003, 0.0),
    width=1280,
    height=720,
)
#: The same lens at a quarter of the pixels, for the tests that need many views but not 1 %.
SMALL_CAMERA = TRUE_CAMERA.scaled(640, 360)
BOARD = CalibrationBoard(squares=(7, 5), square_mm=4.0, marker_mm=3.0, dictionary="4x4_50")
PX_PER_MM = 24
MARGIN_PX = 2 * PX_PER_MM


def _board_image(board: CalibrationBoard) -> np.ndarray:
    w, h = board.size_mm
    if board.kind == "charuco":
        size = (round(w * PX_PER_MM) + 2 * MARGIN_PX, round(h * PX_PER_MM) + 2 * MARGIN_PX)
        return board.opencv_board().generateImage(size, marginSize=MARGIN_PX, borderBits=1)
    cols, rows = board.squares
    image = np.full((round(h * PX_PER_MM) + 2 * MARGIN_PX, round(w * PX_PER_MM) + 2 * MARGIN_PX), 255, np.uint8)
    s = round(board.square_mm * PX_PER_MM)
    for r in range(rows):
        for c in range(cols):
            if (r + c) % 2 == 0:
                image[MARGIN_PX + r * s : MARGIN_PX + (r + 1) * s, MARGIN_PX + c * s : MARGIN_PX + (c + 1) * s] = 0
    return image


def _poses(count: int, rng: np.random.Generator, board: CalibrationBoard):
    """Board poses (R, t mm) spread over the image and tilted up to ±35°, about 45–60 mm away."""
    w, h = board.size_mm
    for _ in range(count):
        yaw, pitch, roll = rng.uniform(-35, 35), rng.uniform(-35, 35), rng.uniform(-25, 25)
        R = rotation_from_angles(yaw, pitch, roll) @ np.diag([1.0, -1.0, -1.0])  # board facing the camera
        z = rng.uniform(45.0, 60.0)
        cx, cy = rng.uniform(-0.35, 0.35) * z * 16 / 14, rng.uniform(-0.3, 0.3) * z * 9 / 14  # over a 16:9 frame, f/w = 1100/1280
        centre = R @ np.array([w / 2, h / 2, 0.0])
        yield R, np.array([cx, cy, z]) - centre


def render_views(camera: Camera, board: CalibrationBoard, count: int, seed: int = 0) -> list[np.ndarray]:
    """Frames of the board at ``count`` poses through ``camera`` (distortion included), blurred and noisy."""
    rng = np.random.default_rng(seed)
    texture = _board_image(board).astype(np.float32)
    rays_h = _pixel_rays(camera)
    shape = (camera.height, camera.width)
    frames = []
    for R, t in _poses(count, rng, board):
        H = np.column_stack([R[:, 0], R[:, 1], t])  # board (X, Y, 1) mm → camera ray
        XY = rays_h @ np.linalg.inv(H).T
        XY = XY[:, :2] / XY[:, 2:3]
        map_x = (XY[:, 0] * PX_PER_MM + MARGIN_PX - 0.5).reshape(shape).astype(np.float32)
        map_y = (XY[:, 1] * PX_PER_MM + MARGIN_PX - 0.5).reshape(shape).astype(np.float32)
        image = cv2.remap(texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=255)
        image = 30 + image * (170 / 255)  # NIR: toner black is not 0, paper not 255
        image = cv2.GaussianBlur(image, (0, 0), 0.8) + rng.normal(0, 2.0, image.shape)
        frames.append(np.clip(image, 0, 255).astype(np.uint8))
    return frames


def _pixel_rays(camera: Camera, step: int = 8) -> np.ndarray:
    """The undistorted ray (x, y, 1) of every pixel, row by row.

    ``Camera.undistort_points`` runs on a grid every ``step`` px and a bicubic spline fills in
    between (the distortion field is smooth: the spline is off by < 1e-3 px).
    """
    from scipy.interpolate import RectBivariateSpline

    xs = np.unique(np.append(np.arange(0, camera.width, step), camera.width - 1)).astype(float)
    ys = np.unique(np.append(np.arange(0, camera.height, step), camera.height - 1)).astype(float)
    gx, gy = np.meshgrid(xs, ys)
    rays = camera.undistort_points(np.column_stack([gx.ravel(), gy.ravel()])).reshape(len(ys), len(xs), 2)
    full_x, full_y = np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float)
    ray_x = RectBivariateSpline(ys, xs, rays[:, :, 0])(full_y, full_x)
    ray_y = RectBivariateSpline(ys, xs, rays[:, :, 1])(full_y, full_x)
    return np.column_stack([ray_x.ravel(), ray_y.ravel(), np.ones(ray_x.size)])


def _write_video(frames: list[np.ndarray], path) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (frames[0].shape[1], frames[0].shape[0]))
    for frame in frames:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    writer.release()


@pytest.fixture(scope="module")
def charuco_video(tmp_path_factory):
    frames = render_views(TRUE_CAMERA, BOARD, 24, seed=1)
    path = tmp_path_factory.mktemp("calib") / "board.avi"
    _write_video(frames, path)
    return path


@pytest.mark.slow
def test_charuco_video_calibrates_to_the_true_focal_length(charuco_video, tmp_path, capsys):
    out = tmp_path / "eye-camera.yaml"
    assert main(["camera", "calibrate", str(charuco_video), "--square", "4mm", "--marker", "3mm", "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["views_used"] >= 18
    assert report["rms_px"] < 0.5
    camera = load_camera(out)  # the file run --camera reads
    K = camera.matrix
    assert abs(K[0, 0] / 1100.0 - 1) < 0.01 and abs(K[1, 1] / 1100.0 - 1) < 0.01
    assert math.dist((K[0, 2], K[1, 2]), (646.0, 355.0)) < 10.0
    assert camera.dist[0] == pytest.approx(-0.12, abs=0.03)
    assert (camera.width, camera.height) == (1280, 720)
    storage = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    assert storage.getNode("avg_reprojection_error").real() == pytest.approx(report["rms_px"], abs=1e-3)


def test_a_view_from_another_camera_is_listed_as_bad_and_dropped():
    board = CalibrationBoard(squares=(7, 5), square_mm=4.0, marker_mm=3.0)
    frames = render_views(SMALL_CAMERA, board, 9, seed=2)
    other = Camera(K=((625.0, 0.0, 300.0), (0.0, 625.0, 190.0), (0.0, 0.0, 1.0)), dist=(0.2, 0, 0, 0, 0), width=640, height=360)
    frames.insert(4, render_views(other, board, 1, seed=3)[0])
    labelled = [(f"frame{i}", i / 10, f) for i, f in enumerate(frames)]
    views, examined, size = collect_views(labelled, board)
    assert examined == 10 and size == (640, 360) and len(views) == 10
    result = calibrate(views, size, board, model="radial2")
    assert [label for label, _ in result.bad_views] == ["frame4"]
    assert "frame4" in result.describe()
    assert abs(result.camera.matrix[0, 0] / 550.0 - 1) < 0.01


def test_chessboard_calibration():
    board = CalibrationBoard(kind="chessboard", squares=(7, 6), square_mm=3.5)
    frames = render_views(SMALL_CAMERA, board, 10, seed=4)
    views, _, size = collect_views([(str(i), 0.0, f) for i, f in enumerate(frames)], board)
    assert len(views) >= 8 and all(v.count == 30 for v in views)
    result = calibrate(views, size, board, model="radial2")
    assert abs(result.camera.matrix[0, 0] / 550.0 - 1) < 0.01


def test_too_few_views_is_one_clear_error():
    board = CalibrationBoard()
    blank = [("blank", 0.0, np.full((240, 320), 128, np.uint8))] * 3
    views, examined, size = collect_views(blank, board)
    assert examined == 3
    with pytest.raises(GlintError, match="found in only 0 distinct view"):
        calibrate(views, size, board)


def test_board_parameters_are_checked():
    with pytest.raises(UsageError, match="smaller than the square"):
        CalibrationBoard(square_mm=4.0, marker_mm=4.0)
    with pytest.raises(UsageError, match="unknown ArUco dictionary"):
        CalibrationBoard(dictionary="9x9_1")
    with pytest.raises(UsageError, match="fewer than"):
        CalibrationBoard(squares=(12, 12), dictionary="4x4_50")


def test_printed_black_area_matches_opencvs_board_image():
    """The rectangles the designer prints are OpenCV's own board image, cell for cell."""
    board = CalibrationBoard(squares=(5, 4), square_mm=5.0, marker_mm=3.5)
    ppm = 20
    w, h = board.size_mm
    reference = board.opencv_board().generateImage((int(w * ppm), int(h * ppm)), marginSize=0, borderBits=1) < 128
    drawn = np.zeros_like(reference)
    for x0, y0, x1, y1 in board.black_rectangles():
        drawn[round(y0 * ppm) : round(y1 * ppm), round(x0 * ppm) : round(x1 * ppm)] = True
    assert np.mean(drawn != reference) < 0.005  # edge pixels only (OpenCV rounds cell edges)


def test_camera_file_with_only_a_camera_matrix_loads(tmp_path):
    path = tmp_path / "cam.yaml"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("camera_matrix", np.array([[800.0, 0, 319.5], [0, 800.0, 239.5], [0, 0, 1]]))
    storage.release()
    camera = load_camera(path)
    assert camera.dist_array.tolist() == [0.0] * 5 and not camera.has_distortion
    assert not camera.size_known
    # applied to frames of any size as it is (not scaled from a guessed size)
    used = camera_for_frames(camera, 1280, 720)
    assert used.matrix[0, 0] == 800.0 and (used.width, used.height) == (1280, 720)
    assert main(["run", str(tmp_path / "none.mp4"), "--library", "paper-3x3", "--camera", str(path)]) == 1
