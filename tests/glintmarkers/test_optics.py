"""Tests of the corneal optics: exact reflection, round trips, magnification, the default rig, files."""

from __future__ import annotations

import numpy as np
import pytest

from glintmarkers.errors import FormatError, GlintError
from glintmarkers.frames import marker_points_in_head, rotation_from_angles
from glintmarkers.layout import cell_centre
from glintmarkers.optics import Camera, EyeModel, Rig, look_at_rotation, reflection_points_sphere


def scene_points(rng, n=40, distance=(1.5, 4.0), spread=0.6):
    """Points ahead of the wearer (metres, head frame)."""
    d = rng.uniform(*distance, n)
    xy = rng.uniform(-spread, spread, (n, 2))
    return np.column_stack([xy * d[:, None] / 2.0, d])


def distance_to_rays(points_mm, origins, directions):
    rel = points_mm - origins
    along = np.einsum("ij,ij->i", rel, directions)
    return np.linalg.norm(rel - along[:, None] * directions, axis=1), along


RIGS = {
    "sphere": Rig.paper_prototype(),
    "distorted": Rig.paper_prototype(
        camera=Camera(
            K=((3310.0, 0.0, 1905.0), (0.0, 3290.0, 1090.0), (0.0, 0.0, 1.0)),
            dist=(-0.12, 0.05, 0.001, -0.0008, 0.01),
            width=3840,
            height=2160,
        )
    ),
    "aspheric": Rig.paper_prototype(eye=EyeModel(asphericity=-0.25, kappa_deg=(4.0, 1.5))),
}


@pytest.mark.parametrize("name", sorted(RIGS))
@pytest.mark.parametrize("gaze", [(0.0, 0.0, 1.0), (0.25, -0.1, 1.0)])
def test_forward_then_back_projection_returns_the_world_ray(name, gaze):
    rig = RIGS[name]
    pts = scene_points(np.random.default_rng(1))
    proj = rig.project_to_glints(pts, gaze)
    assert proj.visible.sum() > 30
    vis = proj.visible
    origins, directions = rig.back_project(proj.pixels[vis], gaze)
    np.testing.assert_allclose(origins, proj.reflection_points_head_mm[vis], atol=1e-7)
    miss, along = distance_to_rays(pts[vis] * 1000.0, origins, directions)
    assert np.all(along > 0)
    assert np.max(miss / along) < 1e-9  # angular miss, radians
    # Re-project a point far along each reflected ray: the same pixel within 1e-6 px.
    far = (origins + 5000.0 * directions) / 1000.0
    again = rig.project_to_glints(far, gaze)
    assert np.max(np.abs(again.pixels - proj.pixels[vis])) < 1e-6


def quartic_reflection_point(O, C, r, P):
    """Alhazen's problem in closed form: the mirror point on a circle as a root of a quartic.

    In the plane (O, C, P) with C at 0 and the circle scaled to radius 1, the reflection point
    s = e^{iφ} satisfies Im[(o − s)(p − s) s̄²] = 0, i.e.
    −ō p̄ s⁴ + (ō + p̄) s³ − (o + p) s + o p = 0. Of its unit-modulus roots the physical one has
    both O and P on the outer side of the tangent plane and the bisector along the normal.
    """
    u = (O - C) / np.linalg.norm(O - C)
    w = np.cross(u, P - C)
    v = np.cross(w / np.linalg.norm(w), u)
    o = complex((O - C) @ u, (O - C) @ v) / r
    p = complex((P - C) @ u, (P - C) @ v) / r
    roots = np.roots([-np.conj(o) * np.conj(p), np.conj(o) + np.conj(p), 0.0, -(o + p), o * p])
    best = None
    for s in roots:
        if abs(abs(s) - 1.0) > 1e-6:
            continue
        s = s / abs(s)
        a, b = (o - s) / abs(o - s), (p - s) / abs(p - s)
        bis = a + b
        facing = (a * np.conj(s)).real > 0 and (b * np.conj(s)).real > 0 and (bis * np.conj(s)).real > 0
        if facing and abs((bis * np.conj(s)).imag) / abs(bis) < 1e-6:
            best = s
    assert best is not None
    return C + r * (best.real * u + best.imag * v)


def test_production_solver_agrees_with_the_quartic_closed_form():
    rng = np.random.default_rng(7)
    rig = RIGS["sphere"]
    O = rig.camera_position
    C = rig.cornea_centre_head_mm()
    pts = scene_points(rng, n=60, distance=(0.3, 6.0), spread=1.2) * 1000.0
    S = reflection_points_sphere(O, C, 7.8, pts)
    reference = np.array([quartic_reflection_point(O, C, 7.8, P) for P in pts])
    assert np.max(np.linalg.norm(S - reference, axis=1)) < 1e-9  # mm


def test_aspheric_reflection_obeys_the_law_of_reflection():
    rig = RIGS["aspheric"]
    eye = rig.eye
    gaze = np.array([0.1, 0.05, 1.0])
    pose = rig.eye_pose(gaze)
    pts = scene_points(np.random.default_rng(3), n=25) * 1000.0
    S = rig.project_to_glints(pts / 1000.0, gaze).reflection_points_head_mm

    def implicit(X):  # x² + y² + (1+Q) z² − 2Rz with z the depth behind the apex
        z = (pose.apex_head_mm - X) @ pose.optical_axis_head
        r2 = np.sum((X - pose.apex_head_mm) ** 2, axis=-1) - z**2
        return r2 + (1 + eye.asphericity) * z**2 - 2 * eye.cornea_radius_mm * z

    assert np.max(np.abs(implicit(S))) < 1e-9
    h = 1e-6
    grad = np.stack([(implicit(S + h * e) - implicit(S - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
    n = grad / np.linalg.norm(grad, axis=1, keepdims=True)
    a = rig.camera_position - S
    b = pts - S
    bis = a / np.linalg.norm(a, axis=1, keepdims=True) + b / np.linalg.norm(b, axis=1, keepdims=True)
    bis /= np.linalg.norm(bis, axis=1, keepdims=True)
    assert np.max(np.linalg.norm(np.cross(bis, n), axis=1)) < 1e-6
    # The sphere solution differs measurably, so the refinement is doing something.
    sphere = reflection_points_sphere(rig.camera_position, pose.cornea_centre_head_mm, 7.8, pts)
    assert np.max(np.linalg.norm(sphere - S, axis=1)) > 1e-3


@pytest.mark.parametrize("distance_m", [2.0, 3.0, 5.0])
def test_magnification_of_a_distant_point_pair_is_r_over_2d(distance_m):
    eye = EyeModel()
    camera = Camera.paper_default()
    # Camera on the optical axis looking straight back at the apex: the paraxial mirror case.
    apex = np.array([0.0, 0.0, eye.cornea_radius_mm])
    position = apex + np.array([0.0, 0.0, 30.0])
    rig = Rig(camera, eye, look_at_rotation(position, np.zeros(3)), position)
    h = 0.02  # m, pair separation
    pts = np.array([[-h / 2, 0.0, distance_m], [h / 2, 0.0, distance_m]])
    px = rig.project_to_glints(pts).pixels
    measured_px = np.linalg.norm(px[1] - px[0])
    R, D = eye.cornea_radius_mm, distance_m * 1000.0
    image_depth = 1.0 / (2.0 / R + 1.0 / D)  # virtual image behind the apex
    image_size = measured_px * (30.0 + image_depth) / camera.matrix[0, 0]
    assert image_size / (h * 1000.0) == pytest.approx(R / (2 * D), rel=0.01)


@pytest.mark.parametrize("distance_m, expected_px", [(2.0, 49.0), (3.0, 33.0), (4.0, 24.0)])
def test_24cm_4x4_marker_span_with_the_default_rig(distance_m, expected_px):
    rig = Rig.paper_prototype()
    pitch = 80.0
    corners = np.array([cell_centre(4, pitch, row, col) for row, col in ((0, 0), (0, 3), (3, 0), (3, 3))])
    pts = marker_points_in_head(corners, rotation_from_angles(0.0, 0.0, 0.0), np.array([0.0, 0.0, distance_m]))
    proj = rig.project_to_glints(pts)
    assert proj.visible.all() and proj.over_pupil.all()
    px = proj.pixels
    # The span is the separation of adjacent corner glints along the marker's horizontal edges;
    # the vertical edges are foreshortened by the camera's 35° view from below.
    top, bottom = np.linalg.norm(px[1] - px[0]), np.linalg.norm(px[3] - px[2])
    assert 0.5 * (top + bottom) == pytest.approx(expected_px, rel=0.05)
    left = np.linalg.norm(px[2] - px[0])
    assert 0.85 < left / top < 1.0


def test_glint_image_is_mirrored_and_upright():
    """The wearer's right appears on the image's left (camera faces the wearer); up is up."""
    rig = Rig.paper_prototype()
    px = rig.project_to_glints(np.array([[0.3, 0.0, 3.0], [0.0, -0.3, 3.0], [0.0, 0.0, 3.0]])).pixels
    right, up, centre = px
    assert right[0] < centre[0] - 5 and abs(right[1] - centre[1]) < 2
    assert up[1] < centre[1] - 5


def test_visibility_is_the_corneal_cap_and_the_camera_side():
    rig = Rig.paper_prototype()
    eye = rig.eye
    pose = rig.eye_pose()
    # A fan of directions around the head, 3 m away, in the horizontal and vertical planes.
    angles = np.radians(np.arange(-170.0, 180.0, 10.0))
    pts = np.concatenate(
        [
            np.column_stack([3 * np.sin(angles), np.zeros_like(angles), 3 * np.cos(angles)]),
            np.column_stack([np.zeros_like(angles), 3 * np.sin(angles), 3 * np.cos(angles)]),
        ]
    )
    proj = rig.project_to_glints(pts)
    S = proj.reflection_points_head_mm
    off_axis = np.degrees(np.arccos(((S - pose.cornea_centre_head_mm) / 7.8) @ pose.optical_axis_head))
    cap = np.degrees(np.arcsin(eye.iris_radius_mm / eye.cornea_radius_mm))
    assert proj.visible[off_axis < cap - 0.5].all()
    assert not proj.visible[off_axis > cap + 0.5].any()
    # Straight behind the head the reflection point would have to face backwards.
    assert not rig.project_to_glints(np.array([[0.0, 0.0, -3.0]])).visible[0]
    assert 10 < proj.visible.sum() < len(pts) - 10


def test_cornea_centre_follows_gaze_about_the_rotation_centre():
    rig = Rig.paper_prototype()
    np.testing.assert_allclose(rig.cornea_centre_head_mm((0, 0, 1)), 0.0, atol=1e-12)
    eye = rig.eye
    lever = eye.rotation_centre_depth_mm - eye.cornea_radius_mm
    pose0 = rig.eye_pose()
    centre_of_rotation = -lever * pose0.optical_axis_head
    for gaze in [(0.3, 0.0, 1.0), (-0.2, 0.3, 1.0)]:
        pose = rig.eye_pose(gaze)
        assert np.linalg.norm(pose.cornea_centre_head_mm - centre_of_rotation) == pytest.approx(lever)
        g = np.asarray(gaze) / np.linalg.norm(gaze)
        angle = np.degrees(np.arccos(pose.optical_axis_head @ g))
        assert angle == pytest.approx(np.hypot(*eye.kappa_deg), abs=0.05)
    with pytest.raises(GlintError):
        rig.eye_pose((0.0, 0.0, -1.0))


def test_camera_yaml_round_trip(tmp_path):
    camera = RIGS["distorted"].camera
    path = camera.to_yaml(tmp_path / "camera.yaml")
    assert "camera_matrix" in path.read_text() and "opencv-matrix" in path.read_text()
    assert Camera.from_yaml(path) == camera
    as_json = camera.to_yaml(tmp_path / "camera.json")  # OpenCV FileStorage JSON reads the same way
    assert as_json.read_text().lstrip().startswith("{") and Camera.from_yaml(as_json) == camera
    with pytest.raises(GlintError, match="already exists"):
        camera.to_yaml(path, overwrite=False)


def test_camera_reads_an_opencv_calibration_file(tmp_path):
    path = tmp_path / "calib.yml"
    path.write_text(
        "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n"
        "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
        "   data: [ 600., 0., 319.5, 0., 601., 239.5, 0., 0., 1. ]\n"
        "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n"
        "   data: [ -0.2, 0.1, 0., 0., 0. ]\n"
    )
    camera = Camera.from_yaml(path)
    assert camera.width == 640 and camera.K[1][1] == 601.0 and camera.dist[0] == -0.2
    pts = np.array([[0.1, -0.05, 1.0], [-0.2, 0.1, 1.0]])
    np.testing.assert_allclose(camera.undistort_points(camera.project(pts)), pts[:, :2], atol=1e-9)


def test_bad_calibration_files_raise_one_line_format_errors(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n")
    with pytest.raises(FormatError, match="camera_matrix"):
        Camera.from_yaml(path)
    with pytest.raises(FormatError, match="no such file"):
        Camera.from_yaml(tmp_path / "missing.yaml")


def test_rig_yaml_round_trip(tmp_path):
    rig = RIGS["aspheric"]
    path = rig.to_yaml(tmp_path / "rig.yaml")
    again = Rig.from_yaml(path)
    assert again.camera == rig.camera and again.eye == rig.eye
    np.testing.assert_allclose(again.rotation, rig.rotation, atol=1e-12)
    np.testing.assert_allclose(again.camera_position, rig.camera_position, atol=1e-12)
    np.testing.assert_allclose(again.led_position, rig.led_position, atol=1e-12)
    # A plain camera calibration loads as a rig with the prototype placement.
    plain = Rig.from_yaml(rig.camera.to_yaml(tmp_path / "camera.yaml"))
    assert plain.camera == rig.camera and plain.eye == EyeModel()


def test_models_validate_their_parameters():
    with pytest.raises(GlintError, match="cornea_radius_mm"):
        EyeModel(cornea_radius_mm=-1.0)
    with pytest.raises(GlintError, match="distortion"):
        Camera(K=((1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)), dist=(0.1, 0.2, 0.3))
    with pytest.raises(GlintError, match="rotation"):
        Rig(Camera.paper_default(), EyeModel(), np.diag([1.0, 1.0, -1.0]), (0, 0, 30))
