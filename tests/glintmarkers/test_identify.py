"""Identification and raw pose on glint patterns built from known layouts."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from glintmarkers.bundled import open_library
from glintmarkers.frames import rotation_angle_deg
from glintmarkers.glint_model import GlintScales, point_blur_sigma_px
from glintmarkers.layout import MarkerLayout
from glintmarkers.library import LayoutLibrary
from glintmarkers.optics import Camera
from glintmarkers.pipeline.clusters import cluster_glints
from glintmarkers.pipeline.glints import detect_glints
from glintmarkers.pipeline.identify import (
    Budget,
    IdentifyParams,
    LayoutIndex,
    ReadableRegion,
    _corner_hypotheses,
    identify,
    identify_clusters,
)
from glintmarkers.pipeline.pose import solve_raw_pose
from glintmarkers.pipeline.results import Cluster, Ellipse, Glint

PAPER = open_library("paper-3x3")
BOARD = open_library("paper-board-4x4")


def pattern(layout, *, centre=(200.0, 200.0), px_per_mm=0.1, angle=20.0, mirrored=True, keystone=0.0004, drop=(), extra=()):
    """Glints of ``layout`` as the eye camera would see them.

    Marker mm → pixels by a rotation, a scale and a slight perspective; ``mirrored`` flips the
    handedness like the cornea does (marker +x → image left, +y → image up). Brightness ∝ patch
    area, so the anchor is the brightest. ``drop`` removes patches (by index), ``extra`` adds
    spurious glints (pixel positions).
    """
    pts, bright = [], []
    c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    for i, p in enumerate(layout.patches()):
        if i in drop:
            continue
        u, v = (-p.x if mirrored else p.x), -p.y
        w = 1.0 + keystone * p.y
        u, v = u / w, v / w
        pts.append((centre[0] + px_per_mm * (c * u - s * v), centre[1] + px_per_mm * (s * u + c * v)))
        bright.append(10.0 * p.diameter**2)
    pts += list(extra)
    bright += [10.0 * 12.0**2] * len(extra)
    glints = [Glint(x, y, b, 4.0, 200.0, 1.0) for (x, y), b in zip(pts, bright)]
    return glints, Cluster(tuple(range(len(glints))), tuple(np.mean(pts, axis=0)))


@pytest.mark.parametrize("layout", list(PAPER), ids=lambda l: f"code{l.code}")
def test_every_paper_code_is_identified_in_the_mirrored_view(layout):
    glints, cluster = pattern(layout, angle=17.0 * layout.code)
    found = identify(glints, cluster, LayoutIndex(PAPER))
    assert found is not None and found.layout_id == layout.id
    assert found.outliers == () and found.error_px < 0.5


def test_handedness_the_printed_view_reads_as_printed_only_when_not_mirrored():
    layout = next(l for l in PAPER if l.bits_string == "11000")  # not symmetric about the anchor diagonal
    glints, cluster = pattern(layout, mirrored=False)
    index = LayoutIndex(PAPER)
    assert identify(glints, cluster, index, params=IdentifyParams(mirrored=False)).layout_id == layout.id
    # read as a corneal reflection, the printed view is the pattern reflected about the anchor diagonal
    reflected = identify(glints, cluster, index)
    assert reflected is not None and reflected.layout_id != layout.id
    assert PAPER.get(reflected.layout_id).bits_string == "00011"  # top-mid → right-mid, left-mid → bottom-mid


def test_spurious_glints_inside_the_marker_are_its_outliers_and_outside_it_left_over():
    layout = next(l for l in PAPER if l.dot_count == 6)
    spurious = [(197.8, 195.2), (183.3, 210.9)]  # one between cells inside the marker, one just outside it
    glints, cluster = pattern(layout, extra=spurious)
    found = identify(glints, cluster, LayoutIndex(PAPER))
    assert found is not None and found.layout_id == layout.id
    assert found.outliers == (len(glints) - 2,)
    assert len(glints) - 1 not in found.glint_indices


def test_three_spurious_glints_are_not_too_many():
    """The paper's subset search gave up past two stray glints; the lattice consensus reads through them."""
    layout = next(l for l in PAPER if l.dot_count == 6)
    glints, cluster = pattern(layout, extra=[(197.8, 195.2), (183.3, 210.9), (198.0, 205.0)])
    found = identify(glints, cluster, LayoutIndex(PAPER))
    assert found is not None and found.layout_id == layout.id
    assert sorted(found.outliers) == [6, 8] and sorted(found.glint_indices) == list(range(6))


def test_missing_bit_in_the_paper_family_is_a_silent_other_code():
    """d = 1: a missed glint is another valid code; the toolkit cannot do better with this family."""
    layout = PAPER.lookup(0b11111)[0]
    bit_patch = next(i for i, p in enumerate(layout.patches()) if p.bit == 2)
    glints, cluster = pattern(layout, drop=(bit_patch,))
    found = identify(glints, cluster, LayoutIndex(PAPER))
    assert PAPER.get(found.layout_id).code == 0b11011


def test_missing_bit_outside_the_pupil_is_an_erasure_and_never_a_guess():
    layout = PAPER.lookup(0b11111)[0]
    bit_patch = next(i for i, p in enumerate(layout.patches()) if p.bit == 2)
    glints, cluster = pattern(layout, drop=(bit_patch,))
    missing = pattern(layout)[0][bit_patch].xy
    # a pupil whose edge passes just inside the missing cell: that cell is unreadable
    pupil = Ellipse(missing[0] - 40.0, missing[1], 78.0, 200.0, 0.0)
    assert identify(glints, cluster, LayoutIndex(PAPER), readable=ReadableRegion(pupil)) is None  # d = 1 cannot absorb it


def test_a_cell_hidden_by_a_lid_inside_the_pupil_is_an_erasure():
    layout = PAPER.lookup(0b11111)[0]
    hidden = next(i for i, p in enumerate(layout.patches()) if p.bit == 4)
    glints, cluster = pattern(layout, drop=(hidden,))
    where = pattern(layout)[0][hidden].xy
    frame = np.full((400, 400), 22, np.uint8)  # all pupil ...
    cv2.circle(frame, (round(where[0]), round(where[1])), 6, 140, -1)  # ... but a lid edge over that cell
    pupil = Ellipse(200.0, 200.0, 300.0, 300.0, 0.0)
    # read on the ellipse alone, the hidden bit is a 0: another valid code of this d = 1 family
    assert PAPER.get(identify(glints, cluster, LayoutIndex(PAPER), readable=ReadableRegion(pupil)).layout_id).code == 0b01111
    # with the frame, the cell is unreadable; d = 1 cannot absorb an erasure, so no ID
    assert identify(glints, cluster, LayoutIndex(PAPER), readable=ReadableRegion(pupil, frame, 56.0)) is None


def _distance3_library():
    """A 3×3 family with minimum distance 3 (codes 00000, 11100, 00111, 11011)."""
    codes = [0b00000, 0b00111, 0b11100, 0b11011]
    layouts = [MarkerLayout(3, 75.0, 12.0, 20.0, code=c, id=i, name=f"d3-{i}") for i, c in enumerate(codes)]
    return LayoutLibrary(tuple(layouts), name="d3")


def test_missing_bit_is_corrected_by_a_distance_3_family():
    library = _distance3_library()
    layout = library.get(3)  # 11011
    bit_patch = next(i for i, p in enumerate(layout.patches()) if p.bit == 0)
    glints, cluster = pattern(layout, drop=(bit_patch,))
    found = identify(glints, cluster, LayoutIndex(library))
    assert found is not None and found.layout_id == 3


def test_erasure_is_absorbed_by_a_distance_3_family():
    library = _distance3_library()
    layout = library.get(2)  # 00111: bits 0, 1 empty
    full = pattern(layout)[0]
    glints, cluster = pattern(layout)
    empty_cell_px = np.array(full[0].xy) + (np.array(full[1].xy) - np.array(full[0].xy)) / 2  # cell of bit 0
    pupil = Ellipse(empty_cell_px[0] + 60.0, empty_cell_px[1], 121.0, 300.0, 0.0)
    found = identify(glints, cluster, LayoutIndex(library), readable=ReadableRegion(pupil))
    assert found is not None and found.layout_id == 2 and found.erasures == (0,)


def test_a_missed_corner_does_not_read_as_the_corners_only_code():
    """Three corners and an edge glint fit a homography exactly; the parallelogram check stops them."""
    layout = PAPER.lookup(0b00001)[0]  # corners + the top-middle bit
    corner = next(i for i, p in enumerate(layout.patches()) if (p.row, p.col) == (0, 0))
    glints, cluster = pattern(layout, drop=(corner,))
    assert PAPER.lookup(0)  # the corners-only code is in the library
    assert identify(glints, cluster, LayoutIndex(PAPER)) is None


def test_same_code_at_two_pitches_cannot_reach_the_reader():
    """The glints fix the pattern, not its physical size: one code at two pitches cannot be told
    apart (distance 0), so a library refuses it rather than hand the reader a family it rejects."""
    from glintmarkers.errors import LayoutError

    small = MarkerLayout(3, 50.0, 12.0, 20.0, code=5, id=0)
    large = MarkerLayout(3, 75.0, 12.0, 20.0, code=5, id=1)
    with pytest.raises(LayoutError, match="distance 0"):
        LayoutLibrary((small, large))
    glints, cluster = pattern(large)
    assert identify(glints, cluster, LayoutIndex(LayoutLibrary((large,)))).layout_id == 1


def test_unclear_anchor_gives_no_id():
    layout = PAPER.lookup(0b01010)[0]
    glints, cluster = pattern(layout)
    same = [Glint(g.x, g.y, 10.0 * 12.0**2, g.area, g.peak, g.scale) for g in glints]
    assert identify(same, cluster, LayoutIndex(PAPER)) is None


def test_board_in_a_mixed_library_and_not_mistaken_for_a_3x3():
    board = BOARD.layouts[0]
    mixed = PAPER.with_layout(board.with_id(None))
    glints, cluster = pattern(board, px_per_mm=0.15, angle=-35.0)
    found = identify(glints, cluster, LayoutIndex(mixed))
    assert found is not None and mixed.get(found.layout_id).grid == 4
    assert len(found.glint_indices) == 16


@pytest.mark.parametrize("angle", [-160.0, -95.0, -20.0, 0.0, 35.0, 90.0, 145.0])
def test_a_board_is_read_from_its_brightest_corner_when_every_turn_fits(angle):
    """A full board decodes to the same ID in every turn and fits its lattice equally well in
    each: an anchor only 5 % brighter than the other corners (within ``anchor_ratio``, so all
    four are tried) still decides the turn, never the fit's noise."""
    board = BOARD.layouts[0]
    glints, cluster = pattern(board, px_per_mm=0.15, angle=angle)
    patches = board.patches()
    anchor = max(range(len(patches)), key=lambda i: patches[i].diameter)
    base = min(g.brightness for g in glints)
    glints = [Glint(g.x, g.y, base * (1.05 if i == anchor else 1.0), g.area, g.peak, g.scale) for i, g in enumerate(glints)]
    found = identify(glints, cluster, LayoutIndex(BOARD))
    assert found is not None
    assert list(found.glint_indices) == list(found.patch_indices)  # pattern() makes glint i from patch i


@pytest.mark.parametrize("angle", [-160.0, -20.0, 35.0, 145.0])
def test_a_clipped_board_is_read_from_its_largest_corner(angle):
    """Clipped glints (2 m in the renderer) sum to about the same brightness, the anchor's no
    more than a corner's; the anchor's clipped area is still the largest, and decides the turn."""
    board = BOARD.layouts[0]
    glints, cluster = pattern(board, px_per_mm=0.15, angle=angle)
    patches = board.patches()
    anchor = max(range(len(patches)), key=lambda i: patches[i].diameter)
    glints = [
        Glint(g.x, g.y, 24000.0 if i != 1 else 25000.0, 52.0 if i == anchor else 34.0, 255.0, g.scale, saturated=True)
        for i, g in enumerate(glints)
    ]
    found = identify(glints, cluster, LayoutIndex(BOARD))
    assert found is not None
    assert list(found.glint_indices) == list(found.patch_indices)


def test_glints_from_an_image_are_clustered_and_identified():
    """Gaussian spots on a dark disc → glints → clusters → two IDs, a spurious glint ignored."""
    a, b = PAPER.lookup(0b10110)[0], PAPER.lookup(0b01101)[0]
    ga, _ = pattern(a, centre=(150.0, 190.0), px_per_mm=0.12, angle=10.0)
    gb, _ = pattern(b, centre=(260.0, 210.0), px_per_mm=0.12, angle=-5.0)
    spots = [g.xy for g in ga + gb] + [(205.0, 120.0)]
    amplitudes = [g.brightness / 10.0 for g in ga + gb] + [150.0]
    yy, xx = np.mgrid[0:400, 0:400].astype(float)
    pupil = Ellipse(200.0, 200.0, 300.0, 280.0, 0.0)
    frame = np.where(pupil.normalised_radius(np.column_stack([xx.ravel(), yy.ravel()])).reshape(400, 400) < 1, 22.0, 90.0)
    for (x, y), amp in zip(spots, amplitudes):
        frame = frame + amp * 0.2 * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * 1.2**2))
    frame = np.clip(frame + np.random.default_rng(0).normal(0, 1.0, frame.shape), 0, 255).astype(np.uint8)
    glints = detect_glints(frame, pupil)
    clusters = cluster_glints(glints)
    index = LayoutIndex(PAPER)
    ids = sorted(identify(glints, c, index, readable=ReadableRegion(pupil, frame, 56.0)).layout_id for c in clusters)
    assert ids == sorted([a.id, b.id])


def test_ippe_recovers_a_direct_pose():
    # (the choice between IPPE's two poses over time is tested in test_pose.py)
    camera = Camera.paper_default(640, 480, 400.0)
    layout = BOARD.layouts[0]
    obj = np.array([[p.x / 1000.0, p.y / 1000.0, 0.0] for p in layout.patches()])
    R_true = cv2.Rodrigues(np.array([0.1, 0.05, 0.1]))[0]
    t_true = np.array([0.05, -0.03, 3.0])
    pixels = camera.project(obj @ R_true.T + t_true)
    pose = solve_raw_pose(obj, pixels, camera)
    assert rotation_angle_deg(np.array(pose.rotation), R_true) < 0.01
    assert pose.norm_t == pytest.approx(np.linalg.norm(t_true), rel=1e-6)


def test_pose_on_the_mirrored_reflection_has_tiny_residuals():
    layout = PAPER.lookup(0b10110)[0]
    glints, cluster = pattern(layout, px_per_mm=0.12, keystone=0.0)
    found = identify(glints, cluster, LayoutIndex(PAPER))
    obj = np.array([[layout.patches()[i].x / 1000.0, layout.patches()[i].y / 1000.0, 0.0] for i in found.patch_indices])
    pixels = np.array([glints[i].xy for i in found.glint_indices])
    pose = solve_raw_pose(obj, pixels, Camera.paper_default(400, 400, 350.0))
    rotation = np.array(pose.rotation)
    # a proper rotation that fits the mirrored pattern exactly: the marker turned over, its front
    # facing away from the camera (+z of the marker along +z of the camera)
    assert pose.error_px < 1e-6
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    assert rotation[2, 2] == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("grid", [2, 3, 4, 8])
def test_cell_of_inverts_cell_centre_and_the_family_lattice_uses_it(grid):
    from glintmarkers.layout import cell_centre, cell_of
    from glintmarkers.pipeline.identify import _family, _Lattice

    rows, cols = np.meshgrid(np.arange(grid), np.arange(grid), indexing="ij")
    x, y = cell_centre(grid, 75.0, rows.ravel(), cols.ravel())
    back_rows, back_cols = cell_of(grid, 75.0, x, y)
    np.testing.assert_allclose(back_rows, rows.ravel(), atol=1e-12)
    np.testing.assert_allclose(back_cols, cols.ravel(), atol=1e-12)
    layouts = [l for l in BOARD.layouts + PAPER.layouts if l.grid == grid]
    if layouts:
        family = _family(grid, layouts[0].anchor_corner, layouts[:1])
        # the family's unit-pitch cells hold each patch's cell centre at its (row, col), its lattice the (col, row)
        for p in layouts[0].patches():
            assert tuple(family.cells[p.row * grid + p.col] * layouts[0].pitch) == pytest.approx((p.x, p.y))
            assert tuple(family.lattice[p.row * grid + p.col]) == (p.col, p.row)
    # through an identity homography, lattice points sit on their own cells and half-cells on none
    lattice = np.column_stack([cols.ravel(), rows.ravel()]).astype(float)
    on = _Lattice.of(lattice, np.eye(3)[None])
    assert np.array_equal(on.assign(grid, 0.1)[0], np.arange(grid * grid))
    assert (_Lattice.of(lattice + 0.5, np.eye(3)[None]).assign(grid, 0.1) == -1).all()
    # Euclidean, not per axis: 0.25 cells along each axis is 0.35 cells away
    assert (_Lattice.of(lattice + 0.25, np.eye(3)[None]).assign(grid, 0.3) == -1).all()


def test_raw_pose_keeps_both_ippe_solutions():
    camera = Camera.paper_default()
    layout = PAPER.get(11)
    obj = np.array([[p.x / 1000.0, p.y / 1000.0, 0.0] for p in layout.patches()])
    R_true = cv2.Rodrigues(np.array([0.3, -0.2, 0.1]))[0]
    pixels = camera.project(obj @ R_true.T + [0.05, -0.02, 2.0])
    pixels = pixels + np.random.default_rng(2).normal(0.0, 0.05, pixels.shape)
    pose = solve_raw_pose(obj, pixels, camera)
    assert pose.alternative_rotation is not None and rotation_angle_deg(pose.rotation, pose.alternative_rotation) > 1.0
    # the two kept poses are IPPE's two solutions, whichever was chosen
    normalised = camera.undistort_points(pixels).reshape(-1, 1, 2)
    count, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj.reshape(-1, 1, 3), normalised, np.eye(3), None, flags=cv2.SOLVEPNP_IPPE)
    assert count == 2
    order = (pose.solution, 1 - pose.solution)
    for R, t, k in (
        (pose.rotation, pose.translation_m, order[0]),
        (pose.alternative_rotation, pose.alternative_translation_m, order[1]),
    ):
        np.testing.assert_allclose(R, cv2.Rodrigues(rvecs[k])[0], atol=1e-9)
        np.testing.assert_allclose(t, np.ravel(tvecs[k]), atol=1e-9)
    assert rotation_angle_deg(pose.rotation, R_true) < 1.0 or rotation_angle_deg(pose.alternative_rotation, R_true) < 1.0
    alternative = pose.to_dict()["alternative"]
    assert alternative["translation_m"] == pytest.approx(pose.alternative_translation_m, abs=1e-6)


# ---- hypothesise-and-verify on the lattice ---------------------------------------------------------
def _board_d3_library():
    """Four 4×4 codes pairwise ≥ 3 apart, rotation included (quarter-turns of each other are ≥ 3 from every code)."""
    from glintdesign import codes

    family = codes.search_family(codes.FamilySpec(grid=4, min_distance=3, rotation_aware=True), iterations=5)
    layouts = [MarkerLayout(4, 120.0, 16.0, 30.0, code=c, id=i, name=f"b3-{i}") for i, c in enumerate(family.codes[:4])]
    return LayoutLibrary(tuple(layouts), name="b3")


def _stray(rng, centre, spread, count, brightness=10.0 * 14.0**2):
    return [(centre[0] + dx, centre[1] + dy) for dx, dy in rng.uniform(-spread, spread, (count, 2))], brightness


def test_a_marker_among_many_stray_glints_is_read_and_its_outliers_reported():
    library = _board_d3_library()
    layout = library.get(2)
    rng = np.random.default_rng(3)
    clean, _ = pattern(layout, px_per_mm=0.12, angle=12.0)
    cell = math.dist(clean[0].xy, clean[1].xy)
    extra = []
    while len(extra) < 16:  # stray spots all over and around the board, none on its lattice
        p = rng.uniform(120.0, 280.0, 2)
        if min(math.dist(p, g.xy) for g in clean) > 0.3 * cell:
            extra.append(tuple(p))
    glints, cluster = pattern(layout, px_per_mm=0.12, angle=12.0, extra=extra)
    found = identify(glints, cluster, LayoutIndex(library))
    assert found is not None and found.layout_id == 2 and found.bit_errors == 0
    assert len(found.glint_indices) == len(layout.patches())
    inside = [i for i in found.outliers]
    assert inside and all(i >= len(clean) for i in inside)  # only stray spots, inside the grid, are its outliers


def test_an_extra_glint_exactly_on_an_empty_cell_is_a_bit_error_the_distance_absorbs():
    d3 = _distance3_library()
    layout = d3.get(2)  # 00111: bits 0 and 1 (top-middle, middle-left) empty
    full = pattern(full_grid_of(layout))[0]
    empty = full[1].xy  # the top-middle cell (bit 0)
    glints, cluster = pattern(layout, extra=[empty])
    found = identify(glints, cluster, LayoutIndex(d3))
    assert found is not None and found.layout_id == 2 and found.bit_errors == 1
    assert found.outliers == (len(glints) - 1,)  # the glint on the empty cell is reported, not a patch
    # the paper's d = 1 family cannot absorb it: the extra glint is read as a set bit, another valid ID
    paper_layout = PAPER.lookup(layout.code)[0]
    glints, cluster = pattern(paper_layout, extra=[empty])
    misread = identify(glints, cluster, LayoutIndex(PAPER))
    assert misread is not None and PAPER.get(misread.layout_id).code == layout.code | 0b00001


def full_grid_of(layout):
    from glintmarkers.glint_model import full_grid

    return full_grid(layout)


def test_a_spot_a_quarter_cell_from_an_empty_cell_is_an_outlier_not_a_bit():
    layout = PAPER.lookup(0b01001)[0]  # the centre cell (bit 2) empty
    full = pattern(full_grid_of(layout))[0]
    centre = np.array(full[4].xy)  # the (1, 1) cell
    step = np.array(full[5].xy) - centre  # one cell along a row
    for offset in (0.25, 0.4):
        spot = centre + offset * np.array([step[1], -step[0]]) / np.linalg.norm(step) * np.linalg.norm(step)
        glints, cluster = pattern(layout, extra=[tuple(spot)])
        found = identify(glints, cluster, LayoutIndex(PAPER))
        assert found is not None and found.layout_id == layout.id, offset
        assert found.outliers == (len(glints) - 1,)


def test_two_markers_two_cells_apart_are_read_marker_by_marker():
    """15 cm markers 30 cm apart: one cluster, a lattice that straddles both, and both read."""
    a, b = PAPER.lookup(0b00001)[0], PAPER.lookup(0b10000)[0]
    ga, _ = pattern(a, centre=(200.0, 200.0), angle=0.0, keystone=0.0)
    gb, _ = pattern(b, centre=(230.0, 200.0), angle=0.0, keystone=0.0)  # 300 mm × 0.1 px/mm to the right
    glints = ga + gb
    cluster = Cluster(tuple(range(len(glints))), tuple(np.mean([g.xy for g in glints], axis=0)))
    found = identify_clusters(glints, [cluster], LayoutIndex(PAPER)).identifications
    assert sorted(f.layout_id for f in found) == sorted([a.id, b.id])


def test_hypotheses_are_bounded_per_glint_and_a_cluster_past_the_budget_is_rejected():
    rng = np.random.default_rng(0)
    points = rng.uniform(0.0, 400.0, (300, 2))
    glints = [Glint(x, y, 1000.0, 4.0, 200.0, 1.0) for x, y in points]
    cluster = Cluster(tuple(range(len(glints))), (200.0, 200.0))
    params = IdentifyParams()
    budget = Budget(10**9)
    _, complete = _corner_hypotheses(points, cKDTree(points), np.full(300, 1000.0), np.zeros(300, int), None, params, budget)
    per_anchor = params.max_neighbours * (params.max_neighbours - 1) // 2
    assert complete.all() and 10**9 - budget.left == 300 * per_anchor  # linear in glints, never their subsets
    # a frame budget smaller than one anchor's pairs: nothing is searched, the cluster is rejected at once
    tight = IdentifyParams(budget_per_frame=per_anchor - 1)
    result = identify_clusters(glints, [cluster], LayoutIndex(PAPER), params=tight)
    assert result.identifications == () and {r.reason for r in result.rejected} == {"budget"}
    # the per-glint budget caps a cluster whatever the frame allows
    budget = Budget(10**9)
    _corner_hypotheses(
        points, cKDTree(points), np.full(300, 1000.0), np.zeros(300, int), None, IdentifyParams(budget_per_glint=10), budget
    )
    assert 10**9 - budget.left <= 300 * 10


def test_the_frame_budget_is_sized_from_the_library():
    """Every glint the library's markers can show at once (each ID once), plus the stray allowance, at the per-glint rate."""
    board = open_library("paper-board-4x4")
    params = IdentifyParams()
    assert LayoutIndex(PAPER).glints_in_view == sum(len(layout.patches()) for layout in PAPER) == 208
    assert params.frame_budget(LayoutIndex(PAPER)) == params.budget_per_glint * (208 + params.budget_stray_glints)
    assert params.frame_budget(LayoutIndex(board)) == params.budget_per_glint * (16 + params.budget_stray_glints)
    assert IdentifyParams(budget_per_frame=500).frame_budget(LayoutIndex(PAPER)) == 500  # an explicit budget stands
    # a frame of 300 junk glints: one board's budget runs out after a tenth of them, and the cluster is rejected
    rng = np.random.default_rng(1)
    points = rng.uniform(0.0, 400.0, (300, 2))
    glints = [Glint(x, y, 1000.0, 4.0, 200.0, 1.0) for x, y in points]
    result = identify_clusters(glints, [Cluster(tuple(range(300)), (200.0, 200.0))], LayoutIndex(board))
    assert result.identifications == () and {r.reason for r in result.rejected} == {"budget"}


def test_the_edge_quiet_zone_check_only_skips_hypotheses_that_verification_rejects():
    """Two 15 cm markers 30 cm apart, a stray spot and a random crowd: the same hypotheses survive the
    quiet-zone check of verification with and without the check along each anchor's edges first."""
    from glintmarkers.pipeline.identify import _quiet_corners

    a, b = PAPER.lookup(0b00001)[0], PAPER.lookup(0b10110)[0]
    ga, _ = pattern(a, centre=(200.0, 200.0), angle=10.0)
    gb, _ = pattern(b, centre=(230.0, 200.0), angle=10.0, extra=[(236.0, 214.0)])
    rng = np.random.default_rng(3)
    crowd = [Glint(x, y, 1000.0, 4.0, 200.0, 1.0) for x, y in rng.uniform(100.0, 300.0, (60, 2))]
    for glints in (ga + gb, ga + gb + crowd):
        points = np.array([g.xy for g in glints])
        tree, n = cKDTree(points), len(points)
        brightness = np.array([g.brightness for g in glints])
        params = IdentifyParams()
        surviving, found = [], []
        for grids in ((), (3,)):
            quads, _ = _corner_hypotheses(points, tree, brightness, np.zeros(n, int), None, params, Budget(10**9), grids)
            quiet = quads[_quiet_corners(points, tree, quads, 3, params.cell_tolerance, params.max_border)]
            surviving.append({tuple(q) for q in quiet.tolist()})
            found.append(len(quads))
        assert surviving[0] and surviving[0] == surviving[1]
        assert found[1] < found[0]  # the edges' check skipped some


@pytest.mark.parametrize("per_cell", [1, 2, 3])  # 9, 18, 27 glints of the 67
def test_verifying_on_local_glints_reads_what_all_glints_read(per_cell):
    """Hypotheses judged on their nearest glints (falling back to all where their grid reaches further)
    give exactly the readings and rejections that judging them on every glint of the frame gives."""
    markers = [PAPER.lookup(code)[0] for code in (0b00001, 0b10110, 0b01101, 0b11111)]
    glints = []
    for k, layout in enumerate(markers):
        glints += pattern(layout, centre=(150.0 + 30.0 * (k % 2), 150.0 + 30.0 * (k // 2)), angle=5.0 * k)[0]
    rng = np.random.default_rng(7)
    glints += [Glint(x, y, 1000.0, 4.0, 200.0, 1.0) for x, y in rng.uniform(80.0, 260.0, (40, 2))]
    cluster = Cluster(tuple(range(len(glints))), (165.0, 165.0))

    def read(params):
        result = identify_clusters(glints, [cluster], LayoutIndex(PAPER), params=params)
        found = [(f.layout_id, f.glint_indices, f.outliers, f.erasures, f.error_px, f.homography) for f in result.identifications]
        return found, [(r.reason, r.glints) for r in result.rejected]

    everything = read(IdentifyParams(local_glints_per_cell=10**6))
    assert everything[0]  # some markers read among the stray glints
    assert read(IdentifyParams(local_glints_per_cell=per_cell)) == everything


def test_the_homography_maps_marker_millimetres_to_pixels():
    layout = PAPER.lookup(0b10110)[0]
    glints, cluster = pattern(layout, px_per_mm=0.12, angle=25.0, keystone=0.0)
    found = identify(glints, cluster, LayoutIndex(PAPER))
    H = np.array(found.homography)
    patches = layout.patches()
    for glint, patch in zip(found.glint_indices, found.patch_indices):
        p = H @ [patches[patch].x, patches[patch].y, 1.0]
        assert p[:2] / p[2] == pytest.approx(glints[glint].xy, abs=1e-6)


def test_rejections_say_why():
    layout = PAPER.lookup(0b11111)[0]
    hidden = next(i for i, p in enumerate(layout.patches()) if p.bit == 4)
    glints, cluster = pattern(layout, drop=(hidden,))
    where = pattern(layout)[0][hidden].xy
    frame = np.full((400, 400), 22, np.uint8)
    cv2.circle(frame, (round(where[0]), round(where[1])), 6, 140, -1)
    readable = ReadableRegion(Ellipse(200.0, 200.0, 300.0, 300.0, 0.0), frame, 56.0)
    result = identify_clusters(glints, [cluster], LayoutIndex(PAPER), readable)
    assert result.identifications == () and [r.reason for r in result.rejected] == ["undecodable"]
    same = [Glint(g.x, g.y, 10.0 * 12.0**2, g.area, g.peak, g.scale) for g in pattern(PAPER.lookup(0b01010)[0])[0]]
    result = identify_clusters(same, [Cluster(tuple(range(len(same))), (200.0, 200.0))], LayoutIndex(PAPER))
    assert result.identifications == () and [r.reason for r in result.rejected] == ["ambiguous"]  # no anchor stands out
    four = [Glint(x, y, 1000.0, 4.0, 200.0, 1.0) for x, y in [(0, 0), (10, 1), (3, 20), (30, 35)]]
    result = identify_clusters(four, [Cluster((0, 1, 2, 3), (10.0, 14.0))], LayoutIndex(PAPER))
    assert [r.reason for r in result.rejected] == ["no-corners"]
    assert result.rejected[0].to_dict()["centroid"] == [10.75, 14.0]


def test_a_blend_of_two_unresolved_glints_never_decides_the_anchor():
    """A stray spot on a corner: the blend is as bright as the anchor, but elongated; the anchor stays the anchor."""
    layout = PAPER.lookup(0b10010)[0]
    glints, cluster = pattern(layout)
    anchor = next(i for i, p in enumerate(layout.patches()) if p.role.value == "anchor")
    corner = next(i for i, p in enumerate(layout.patches()) if p.role.value == "corner")
    brighter = [
        Glint(
            g.x,
            g.y,
            1.2 * glints[anchor].brightness if i == corner else g.brightness,
            g.area,
            g.peak,
            g.scale,
            elongation=1.6 if i == corner else 1.0,
        )
        for i, g in enumerate(glints)
    ]
    assert brighter[corner].brightness > brighter[anchor].brightness
    found = identify(brighter, cluster, LayoutIndex(PAPER))
    assert found is not None and found.layout_id == layout.id


def _marker_and_the_top_row_of_the_next(dy, *, keystone, alike, upper=16, lower=22):
    """Marker 16, and below it (``dy`` px between centres: 4 cells is 30 cm at 15 cm markers) only the
    image-top row of marker 22; ``alike`` gives those two glints a corner's brightness, so a lattice
    across the gap (16's bottom row and them) has no corner that stands out as its anchor."""
    a, _ = pattern(PAPER.get(upper), angle=0.0, keystone=keystone)
    b, _ = pattern(PAPER.get(lower), centre=(200.0, 200.0 + dy), angle=0.0, keystone=keystone)
    top = min(g.y for g in b)
    b = [Glint(g.x, g.y, 10.0 * 12.0**2 if alike else g.brightness, g.area, g.peak, g.scale) for g in b if g.y < top + 1.0]
    glints = a + b
    return identify_clusters(glints, [Cluster(tuple(range(len(glints))), (200.0, 210.0))], LayoutIndex(PAPER))


def test_a_lattice_across_a_gap_that_reads_as_several_ids_is_no_rival():
    """Its rotations read as IDs 1, 2, 8 and 16 on the same glints: no ID, so marker 16 is read."""
    found = _marker_and_the_top_row_of_the_next(28.0, keystone=0.0004, alike=True)
    assert [f.layout_id for f in found.identifications] == [16]
    assert sorted(found.identifications[0].glint_indices) == [0, 1, 2, 3, 4]  # marker 16's own glints


def test_a_kept_reading_that_reads_as_several_ids_stays_ambiguous():
    """Seven glints across both markers fit one lattice best, and its rotations read as IDs 14 and 21:
    it names no ID itself, so it is ambiguous (never 14 or 21), whatever its rivals."""
    found = _marker_and_the_top_row_of_the_next(28.0, keystone=0.0, alike=False)
    assert found.identifications == () and [r.reason for r in found.rejected] == ["ambiguous"]


@pytest.mark.parametrize(
    ("upper", "lower", "dy", "keystone"), [(16, 22, 28.0, 0.0), (16, 22, 28.0, -0.0004), (9, 30, 27.375, 0.0), (9, 30, 27.0, 0.0)]
)
def test_a_lattice_across_a_gap_with_unevenly_spaced_rows_reads_no_wrong_id(upper, lower, dy, keystone):
    """Marker 16 and, 28 px below its centre, the top row of marker 22 (3.7 cells: no multiple of the
    pitch): a lattice over 16's two rows and that row has rows 15 and 13 px apart, its columns 7.5 px,
    and its anchor is 16's. Its homography absorbs the uneven rows as perspective within the
    residual limit, and it read as ID 14; 16 reads evenly inside it, so it is ambiguous instead.
    Marker 9 over 30's top row read as ID 11 the same way (9's even reading holds a glint the
    lattice does not: it shares most of its glints, not all)."""
    found = _marker_and_the_top_row_of_the_next(dy, keystone=keystone, alike=True, upper=upper, lower=lower)
    assert all(f.layout_id == upper for f in found.identifications)
    assert found.identifications or [r.reason for r in found.rejected] == ["ambiguous"]


def test_an_unevenly_spaced_marker_with_no_better_reading_inside_is_still_read():
    """One glint of a full marker moved 1.3 px along its row (a glint pulled by a neighbour's tail)
    makes that row uneven beyond perspective; the even reading of another ID inside it (two columns
    at half the pitch) fits no better, so the marker is still read."""
    layout = PAPER.lookup(0b11111)[0]
    glints, cluster = pattern(layout, px_per_mm=0.2, angle=0.0, keystone=0.0)
    i = next(k for k, p in enumerate(layout.patches()) if (p.row, p.col) == (0, 1))
    glints[i] = Glint(glints[i].x + 1.3, glints[i].y, glints[i].brightness, glints[i].area, glints[i].peak, glints[i].scale)
    row = np.array([glints[k].xy for k, p in enumerate(layout.patches()) if p.row == 0])
    row = row[np.argsort(-row[:, 0])]  # cells (0, 0), (0, 1), (0, 2) run right to left in the mirrored view
    scales = GlintScales.prototype()
    params = IdentifyParams()
    gaps = np.linalg.norm(np.diff(row, axis=0), axis=1)
    allowed = (
        params.unevenness_margin * scales.unevenness_per_px * gaps.prod() + params.unevenness_noise_blur * point_blur_sigma_px()
    )
    assert np.linalg.norm(row[0] - 2 * row[1] + row[2]) > allowed  # the row is uneven
    found = identify(glints, cluster, LayoutIndex(PAPER))
    assert found is not None and found.layout_id == layout.id


@pytest.mark.parametrize("distance", [1.0, 2.0, 5.0])
def test_the_optics_unevenness_is_per_pixel_of_spacing_and_covers_the_sweep(distance):
    """Full 3×3 and 4×4 grids over the sweep: no line of three glints is more uneven than the scales say,
    and at the sweep's worst turn the unevenness per px of spacing hardly changes with distance."""
    from glintmarkers.glint_model import GlintImaging, GlintModel, expected_glints, full_grid, line_triples, line_unevenness

    imaging = GlintImaging()
    for library in (PAPER, BOARD):
        scales = expected_glints(library, imaging, 1.0, 5.0)
        grid_layout = full_grid(library.layouts[0])
        patches = grid_layout.patches()
        index = {(p.row, p.col): i for i, p in enumerate(patches)}
        lines = np.array([[index[cell] for cell in triple] for triple in line_triples(grid_layout.grid)])
        images = GlintModel(imaging).images(patches, imaging.orientations(), distance)
        unevenness = line_unevenness(images.pixels[images.visible.all(axis=1)][:, lines])
        assert unevenness.max() <= scales.unevenness_per_px + 1e-12
        assert unevenness.max() >= 0.8 * scales.unevenness_per_px  # perspective per px: about the same at 1, 2 and 5 m
