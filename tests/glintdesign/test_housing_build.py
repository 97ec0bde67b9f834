"""Built and exported housings, measured: watertight meshes, volumes, bounds, pockets from sections.

Every part is built once per module (build123d loads once per process) and exported to STL,
3MF and STEP; the STL is read with trimesh, the 3MF with lib3mf (an independent reader), the
STEP back with build123d.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")
pytest.importorskip("build123d")

from glintdesign.export.glyphs import font_path  # noqa: E402
from glintdesign.housing.build import build_housing  # noqa: E402
from glintdesign.housing.export import MeshFormat, encode_part  # noqa: E402
from glintdesign.housing.geometry import SCREW_HOLE_MM, plate_geometry  # noqa: E402
from glintdesign.housing.label import label_shapes, shapes_area  # noqa: E402
from glintdesign.housing.options import HousingOptions, MagnetSize, Mounting, Style  # noqa: E402
from glintdesign.housing.solids import plate_solid  # noqa: E402
from glintdesign.housing.tiling import PIN_LENGTH_MM, PIN_WIDTH_MM, Bed  # noqa: E402

BED = Bed(220.0, 220.0)
ALL_FORMATS = tuple(MeshFormat)


def _export(housing):
    return {part.name: (part, encode_part(part.solid, ALL_FORMATS, part.name)) for part in housing.parts}


@pytest.fixture(scope="module")
def default_housing(marker):
    housing = build_housing(marker, HousingOptions(), BED)
    return housing, _export(housing)


@pytest.fixture(scope="module")
def screwed_with_window(marker):
    housing = build_housing(marker, HousingOptions(mounting=Mounting.SCREWS, window_thickness=3.0), BED)
    return housing, _export(housing)


@pytest.fixture(scope="module")
def magnet_housing(marker):
    options = HousingOptions(mounting=Mounting.MAGNETS, magnet=MagnetSize(10.0, 2.0), thickness=4.5, as_printed_pitch=75.3)
    housing = build_housing(marker, options, BED)
    return housing, _export(housing)


@pytest.fixture(scope="module")
def board_tiles(board):
    housing = build_housing(board, HousingOptions(), BED)
    return housing, _export(housing)


@pytest.fixture(scope="module")
def board_pucks(board):
    housing = build_housing(board, HousingOptions(), BED, Style.PUCKS)
    return housing, _export(housing)


def stl_mesh(data: bytes):
    return trimesh.load(io.BytesIO(data), file_type="stl")


def threemf_mesh(data: bytes, folder: Path):
    lib3mf = pytest.importorskip("lib3mf")
    path = folder / "part.3mf"
    path.write_bytes(data)
    wrapper = lib3mf.get_wrapper()
    model = wrapper.CreateModel()
    reader = model.QueryReader("3mf")
    reader.ReadFromFile(str(path))
    assert reader.GetWarningCount() == 0
    assert model.GetUnit() == lib3mf.ModelUnit.MilliMeter
    objects = model.GetMeshObjects()
    assert objects.MoveNext()
    mesh = objects.GetCurrentMeshObject()
    vertices = np.array([v.Coordinates[0:3] for v in mesh.GetVertices()], float)
    faces = np.array([t.Indices[0:3] for t in mesh.GetTriangleIndices()], int)
    assert not objects.MoveNext()
    return trimesh.Trimesh(vertices, faces, process=False)


def section(mesh, z: float) -> np.ndarray:
    """Segments (n, 2, 2) of the mesh's cross-section at height z."""
    lines = trimesh.intersections.mesh_plane(mesh, (0.0, 0.0, 1.0), (0.0, 0.0, z))
    return np.asarray(lines)[:, :, :2]


def fit_circle(points: np.ndarray) -> tuple[float, float, float]:
    """Least-squares (Kåsa) circle through points: centre x, y and diameter."""
    x, y = points[:, 0], points[:, 1]
    a = np.column_stack([x, y, np.ones_like(x)])
    (bx, by, c), *_ = np.linalg.lstsq(a, x * x + y * y, rcond=None)
    cx, cy = bx / 2, by / 2
    return cx, cy, 2 * math.sqrt(c + cx * cx + cy * cy)


def rounded_square_distance(points: np.ndarray, half: float, radius: float) -> np.ndarray:
    """Signed distance of points (n, 2) to a centred rounded square's outline (negative inside)."""
    q = np.abs(points) - (half - radius)
    return np.hypot(*np.clip(q, 0, None).T) + np.minimum(q.max(axis=1), 0) - radius


def circle_near(segments: np.ndarray, x: float, y: float, radius: float, band: float = 0.5):
    """The circle fitted to the section segments lying within ``band`` of a designed circle."""
    ends = segments.reshape(-1, 2)
    distance = np.hypot(ends[:, 0] - x, ends[:, 1] - y)
    near = ends[np.abs(distance - radius) < band]
    assert len(near) >= 24, f"no section loop near ({x:.2f}, {y:.2f}) r={radius:.2f}"
    return fit_circle(near)


PLATE_FIXTURES = ["default_housing", "screwed_with_window", "magnet_housing"]


@pytest.mark.parametrize("fixture", PLATE_FIXTURES + ["board_pucks"])
def test_meshes_are_closed_and_match_the_brep(request, fixture, tmp_path):
    _, exported = request.getfixturevalue(fixture)
    for part, data in exported.values():
        brep_volume = part.solid.volume
        for mesh in (stl_mesh(data[MeshFormat.STL]), threemf_mesh(data[MeshFormat.THREEMF], tmp_path)):
            assert mesh.is_watertight and mesh.is_winding_consistent, part.name
            assert mesh.volume > 0
            assert mesh.volume == pytest.approx(brep_volume, rel=1e-3)
            np.testing.assert_allclose(mesh.bounds, np.array(part.bounds), atol=0.01)


@pytest.mark.parametrize("fixture", PLATE_FIXTURES + ["board_pucks"])
def test_step_reads_back_as_the_same_solid(request, fixture, tmp_path):
    import build123d as bd

    _, exported = request.getfixturevalue(fixture)
    for part, data in exported.values():
        path = tmp_path / f"{part.name}.step"
        path.write_bytes(data[MeshFormat.STEP])
        shape = bd.import_step(str(path))
        assert shape.volume == pytest.approx(part.solid.volume, rel=1e-6)
        box = shape.bounding_box(optimal=True)
        np.testing.assert_allclose([tuple(box.min), tuple(box.max)], part.bounds, atol=0.01)


@pytest.mark.parametrize("fixture", PLATE_FIXTURES + ["board_pucks"])
def test_pocket_centres_and_diameters_from_a_section(request, fixture):
    _, exported = request.getfixturevalue(fixture)
    for part, data in exported.values():
        if not part.pockets:
            continue
        mesh = stl_mesh(data[MeshFormat.STL])
        # Between the label's floor (0.4 mm deep) and the pocket floor (0.6 mm deep).
        z = part.pockets[0].z_top - 0.5
        segments = section(mesh, z)
        for pocket in part.pockets:
            cx, cy, d = circle_near(segments, pocket.x, pocket.y, pocket.radius)
            assert math.hypot(cx - pocket.x, cy - pocket.y) < 0.05
            assert d == pytest.approx(pocket.diameter, abs=0.05)


def floor_faces(mesh, x: float, y: float, radius: float):
    """Heights and total area of the upward faces whose centres lie within a circle."""
    centres = mesh.triangles_center
    up = (mesh.face_normals[:, 2] > 0.999) & (np.hypot(centres[:, 0] - x, centres[:, 1] - y) < radius)
    return centres[up, 2], mesh.area_faces[up].sum()


def test_pocket_floors_are_at_the_pocket_depth(default_housing):
    _housing, exported = default_housing
    part, data = exported["plate"]
    mesh = stl_mesh(data[MeshFormat.STL])
    for pocket in part.pockets:
        heights, area = floor_faces(mesh, pocket.x, pocket.y, pocket.radius)
        np.testing.assert_allclose(heights, 4.0 - 0.6, atol=1e-4)
        assert area == pytest.approx(math.pi * pocket.radius**2, rel=1e-3)


def test_plate_section_has_only_pockets_outline_and_notch(default_housing):
    housing, exported = default_housing
    _part, data = exported["plate"]
    plate = housing.plate
    segments = section(stl_mesh(data[MeshFormat.STL]), 3.5)
    mid = segments.mean(axis=1)
    in_pocket = np.zeros(len(mid), bool)
    for p in plate.pockets:
        in_pocket |= np.abs(np.hypot(mid[:, 0] - p.x, mid[:, 1] - p.y) - p.radius) < 0.05
    h = plate.half_size
    outline_distance = rounded_square_distance(mid, h, plate.corner_radius)
    # The chamfer (0.6 mm at 45°) has moved the outline 0.1 mm in at z = 3.5.
    on_outline = np.abs(outline_distance + 0.1) < 0.05
    n = plate.notch_depth
    in_notch = (np.abs(mid[:, 0]) <= n + 0.2) & (mid[:, 1] > h - n - 0.2)
    assert np.all(in_pocket | on_outline | in_notch)
    assert in_notch.sum() >= 2


def test_label_is_debossed_from_the_bundled_font(default_housing, marker):
    import reportlab

    assert Path(reportlab.__file__).resolve().parent in font_path().parents
    housing, exported = default_housing
    # The deboss removes exactly the glyphs' area times its depth.
    plain = plate_solid(plate_geometry(marker, HousingOptions(label=False)))
    removed = plain.volume - exported["plate"][0].solid.volume
    assert removed == pytest.approx(shapes_area(label_shapes(housing.plate.label)) * 0.4, rel=1e-6)
    assert shapes_area(label_shapes(housing.plate.label)) > 100.0
    label = housing.plate.label
    mesh = stl_mesh(exported["plate"][1][MeshFormat.STL])

    def in_box(segments):
        mid = segments.mean(axis=1)
        return np.sum((np.abs(mid[:, 0] - label.x) < label.max_width / 2) & (np.abs(mid[:, 1] - label.y) < label.max_height / 2))

    assert in_box(section(mesh, 4.0 - 0.2)) > 100  # glyph outlines
    assert in_box(section(mesh, 4.0 - 0.45)) == 0  # below the 0.4 mm deboss


def test_countersunk_screw_holes(screwed_with_window):
    housing, exported = screwed_with_window
    mesh = stl_mesh(exported["plate"][1][MeshFormat.STL])
    low, high = section(mesh, 1.0), section(mesh, 4.0 - 0.3)
    for x, y in housing.plate.screws:
        cx, cy, d = circle_near(low, x, y, SCREW_HOLE_MM / 2)
        assert math.hypot(cx - x, cy - y) < 0.05 and d == pytest.approx(3.4, abs=0.05)
        # 90° countersink: 0.3 mm below the top the cone is 6.8 − 2 × 0.3 mm across.
        _, _, d_top = circle_near(high, x, y, 3.1)
        assert d_top == pytest.approx(6.2, abs=0.05)


def test_window_frame_opening_and_rebate(screwed_with_window):
    housing, exported = screwed_with_window
    frame = housing.frame
    _part, data = exported["window-frame"]
    mesh = stl_mesh(data[MeshFormat.STL])
    for z, half in ((frame.lip / 2, frame.opening_half), (frame.lip + 1.0, frame.rebate_half)):
        ends = section(mesh, z).reshape(-1, 2)
        notch = (np.abs(ends[:, 0]) <= frame.notch_depth + 0.5) & (ends[:, 1] > frame.half_size - frame.notch_depth - 0.5)
        inner = ends[(rounded_square_distance(ends, frame.half_size, frame.corner_radius) < -0.5) & ~notch]
        assert np.abs(inner).max(axis=0) == pytest.approx([half, half], abs=0.01)


def test_magnet_pockets_and_as_printed_pitch(magnet_housing):
    housing, exported = magnet_housing
    mesh = stl_mesh(exported["plate"][1][MeshFormat.STL])
    magnets = housing.plate.magnet_pockets
    segments = section(mesh, (magnets[0].z_bottom + magnets[0].z_top) / 2)
    for m in magnets:
        cx, cy, d = circle_near(segments, m.x, m.y, m.radius)
        assert math.hypot(cx - m.x, cy - m.y) < 0.05 and d == pytest.approx(10.4, abs=0.05)
    # Printed 0.4 % long, so the model's anchor sits at 75 × 75 / 75.3 mm.
    assert max(m.x for m in magnets) == pytest.approx(75.0 * 75.0 / 75.3)
    for m in magnets:
        heights, area = floor_faces(mesh, m.x, m.y, m.radius)
        np.testing.assert_allclose(heights, 4.5 - 0.6 - 2.2, atol=1e-4)
        assert area == pytest.approx(math.pi * m.radius**2, rel=1e-3)


@pytest.mark.slow
def test_board_tiles_fit_the_bed_and_are_sound(board_tiles, tmp_path):
    _housing, exported = board_tiles
    assert len(exported) == 4
    for part, data in exported.values():
        width, depth = part.footprint
        assert width <= BED.width and depth <= BED.depth
        for mesh in (stl_mesh(data[MeshFormat.STL]), threemf_mesh(data[MeshFormat.THREEMF], tmp_path)):
            assert mesh.is_watertight and mesh.is_winding_consistent
            assert mesh.volume == pytest.approx(part.solid.volume, rel=1e-3)
            np.testing.assert_allclose(mesh.bounds, np.array(part.bounds), atol=0.01)
            assert mesh.extents[0] <= BED.width and mesh.extents[1] <= BED.depth
        segments = section(stl_mesh(data[MeshFormat.STL]), 3.5)
        for pocket in part.pockets:
            cx, cy, d = circle_near(segments, pocket.x, pocket.y, pocket.radius)
            assert math.hypot(cx - pocket.x, cy - pocket.y) < 0.05
            assert d == pytest.approx(pocket.diameter, abs=0.05)
    assert sum(len(part.pockets) for part, _ in exported.values()) == 16


@pytest.mark.slow
def test_tiles_add_up_to_the_plate_plus_pins_minus_sockets(board_tiles):
    from glintdesign.housing.solids import plate_solid

    housing, exported = board_tiles
    plate_volume = plate_solid(housing.plate).volume
    options = housing.plate.options
    pin_h = (options.thickness - options.pocket_depth) / 2
    fit = options.clearance
    pins = sum(len(t.pins) for t in housing.tiles)
    pin = PIN_LENGTH_MM * PIN_WIDTH_MM * pin_h
    socket = (PIN_LENGTH_MM + fit) * (PIN_WIDTH_MM + fit) * (pin_h + 1.5 * options.layer_height)
    total = sum(part.solid.volume for part, _ in exported.values())
    assert total == pytest.approx(plate_volume + pins * (pin - socket), rel=1e-7)
