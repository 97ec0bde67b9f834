"""The design checks: verdicts with their numbers, and the paper's design findings coming out of them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from glintdesign import codes
from glintdesign.checks import CheckSettings, Status, anchor, code_distance, farthest, geometry, pose, resolvability, run_checks
from glintdesign.checks.glints import RESOLUTION_FACTOR, GlintModel, full_grid
from glintdesign.design import design_layout
from glintmarkers.bundled import open_library
from glintmarkers.frames import marker_points_in_head, rotation_from_angles
from glintmarkers.layout import MarkerLayout
from glintmarkers.library import LayoutLibrary

FAST = CheckSettings(ippe_trials=10)


def library_of(*layouts: MarkerLayout) -> LayoutLibrary:
    return LayoutLibrary(tuple(layout.with_id(i) for i, layout in enumerate(layouts)), name="test")


def marker(grid: int, span_mm: float, patch: float | None = None, anchor_mm: float | None = None, code: int | None = None):
    layout, _ = design_layout(grid=grid, span=span_mm, patch_diameter=patch, anchor_diameter=anchor_mm, code=code)
    return full_grid(layout) if code is None else layout


@pytest.fixture(scope="module")
def model() -> GlintModel:
    return GlintModel(FAST)


# ---- code distance ---------------------------------------------------------------------------
def test_paper_family_warns_about_distance_one_and_names_the_single_glint_failure():
    result = code_distance.check_code_distance(open_library("paper-3x3"))
    assert result.status is Status.WARN
    numbers = result.numbers["3×3"]
    assert numbers["min_distance"] == 1 and numbers["single_glint_error"] == "silent wrong ID"
    assert numbers["missed_glint_gives_valid_id"] == "80/80"  # 32 codes × 5 bits, half set
    text = " ".join(result.details)
    assert "single missed glint" in text and "silently turns an ID into another valid ID" in text
    assert "--min-distance 2 (detects one glint error): 16 IDs" in text
    assert "--min-distance 3 (corrects one): 4 IDs" in text
    assert "--constant-weight 2 (detects any one missed or extra glint): 10 IDs" in text


@pytest.mark.parametrize("d, effect", [(2, "detected"), (3, "corrected")])
def test_families_with_distance_detect_or_correct_single_errors(d, effect):
    family = codes.search_family(codes.FamilySpec(grid=3, min_distance=d))
    result = code_distance.check_code_distance(codes.family_library(family, span=150.0))
    assert result.status is Status.PASS
    assert result.numbers["3×3"]["single_glint_error"] == effect
    assert result.numbers["3×3"]["missed_glint_gives_valid_id"].startswith("0/")


def test_rotation_aware_family_has_no_misread_anchor_confusion():
    family = codes.search_family(codes.FamilySpec(grid=4, min_distance=3, rotation_aware=True), iterations=50)
    numbers = code_distance.check_code_distance(codes.family_library(family, span=240.0)).numbers["4×4"]
    assert numbers["misread_anchor_gives_valid_id"] == 0 and numbers["rotation_distance"] >= 3
    paper = code_distance.check_code_distance(open_library("paper-3x3")).numbers["3×3"]
    assert paper["misread_anchor_gives_valid_id"] > 0


def test_same_code_at_two_pitches_never_reaches_the_check():
    """The reader cannot tell them apart (d = 0): the library refuses them, saying so (issue 14)."""
    from glintmarkers.errors import LayoutError

    with pytest.raises(LayoutError, match="distance 0 in the 3×3 family"):
        library_of(marker(3, 150.0, code=5), marker(3, 200.0, code=5))


# ---- geometry ----------------------------------------------------------------------------------
def test_gap_and_symmetric_codes_of_the_paper_family():
    result = geometry.check_geometry(open_library("paper-3x3"))
    assert result.numbers["smallest_gap_mm"] == pytest.approx(75.0 - (12.0 + 20.0) / 2)
    # Codes whose dot pattern (corners + bits) maps onto itself under a quarter- or half-turn.
    expected = sorted(c for c in range(32) if any(codes.rotate_code(c, 3, k) == c for k in (1, 2, 3)))
    assert result.numbers["symmetric_ids"] == expected and len(expected) == 8
    assert result.status is Status.WARN


def test_tight_custom_gap_warns():
    tight = MarkerLayout(grid=3, pitch=16.0, patch_diameter=12.0, anchor_diameter=15.0, code=0b00001, min_gap=0.5)
    result = geometry.check_geometry(library_of(tight))
    assert result.status is Status.WARN
    assert result.numbers["smallest_gap_mm"] == pytest.approx(16.0 - 13.5)  # anchor next to bit 0
    assert "below the recommended" in " ".join(result.details)


# ---- anchor ------------------------------------------------------------------------------------
def test_anchor_ratio_facing_the_eye_is_the_area_ratio(model):
    result = anchor.check_anchor(library_of(marker(4, 240.0)), FAST, model)  # 12 / 20 mm
    numbers = next(iter(result.numbers.values()))
    assert numbers["area_ratio"] == pytest.approx((20 / 12) ** 2, rel=1e-3)
    for distance in ("2 m", "4 m"):
        assert numbers[distance]["facing_ratio"] == pytest.approx(numbers["area_ratio"], rel=0.1)
        assert numbers[distance]["worst_ratio"] < numbers[distance]["facing_ratio"]
    assert result.status is Status.PASS


def test_small_anchor_warns(model):
    result = anchor.check_anchor(library_of(marker(3, 150.0, patch=12.0, anchor_mm=15.0)), FAST, model)
    assert result.status is Status.WARN
    assert "enlarge it" in " ".join(result.details)


# ---- resolvability: the paper's spacing and size findings --------------------------------------
def test_12mm_patches_at_5cm_pitch_stop_being_resolvable_by_4m(model):
    layouts = [marker(3, 100.0, patch=12.0, anchor_mm=20.0)]
    at_3m = resolvability.evaluate(layouts, 3.0, FAST, model)
    at_4m = resolvability.evaluate(layouts, 4.0, FAST, model)
    assert at_3m.margin > 1.0 and at_3m.status(FAST) is not Status.FAIL
    assert at_4m.margin < 1.0 and at_4m.status(FAST) is Status.FAIL
    assert at_4m.min_separation_px < at_4m.threshold_px


def test_16mm_patches_at_10cm_pitch_pass_at_4m(model):
    for layout in (marker(3, 200.0, patch=16.0, anchor_mm=30.0), marker(4, 300.0, patch=16.0, anchor_mm=30.0)):
        result = resolvability.evaluate([layout], 4.0, FAST, model)
        assert result.status(FAST) is Status.PASS
        assert result.margin > 1.5 and result.detectable_fraction == 1.0


def test_16mm_glints_stay_detectable_longer_than_12mm(model):
    from glintmarkers.layout import Patch, PatchRole

    def detectable(diameter, distance):
        images = model.images([Patch(0.0, 0.0, diameter, PatchRole.CORNER, 0, 0)], FAST.orientations(), distance)
        return float((images.snr[:, 0] >= FAST.detection_snr).mean())

    assert detectable(16.0, 5.0) == pytest.approx(FAST.calibration_fraction, abs=0.05)  # the calibration point
    assert detectable(12.0, 5.0) < detectable(16.0, 5.0) < detectable(20.0, 5.0)
    assert detectable(16.0, 4.0) == 1.0


def test_threshold_is_the_half_dip_separation_of_two_gaussians():
    sigma = 1.3
    x = np.linspace(-20, 20, 40001)
    separation = RESOLUTION_FACTOR * sigma
    profile = np.exp(-((x - separation / 2) ** 2) / (2 * sigma**2)) + np.exp(-((x + separation / 2) ** 2) / (2 * sigma**2))
    assert profile[len(x) // 2] == pytest.approx(0.5, rel=1e-9)  # half of each glint's own peak


def test_worst_separation_scales_inversely_with_distance(model):
    layouts = [marker(4, 240.0)]
    near, far = (resolvability.evaluate(layouts, d, FAST, model) for d in (2.0, 4.0))
    assert near.min_separation_px / far.min_separation_px == pytest.approx(2.0, rel=0.05)
    assert abs(far.worst_orientation[0]) == FAST.yaw_limit_deg


def test_predicted_separations_match_the_forward_projection_of_patch_rims(model):
    """Independent of the glint model: the centroid of each projected rim equals the projected centre."""
    layout = marker(4, 240.0)
    R = rotation_from_angles(30.0, -20.0, 0.0)
    images = model.images(layout.patches(), np.array([[30.0, -20.0, 0.0]]), 3.0)
    angles = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    rims = np.concatenate(
        [np.column_stack([p.x + p.radius * np.cos(angles), p.y + p.radius * np.sin(angles)]) for p in layout.patches()]
    )
    pixels = FAST.rig.project_to_glints(marker_points_in_head(rims, R, (0.0, 0.0, 3.0))).pixels
    centroids = pixels.reshape(len(layout.patches()), 64, 2).mean(axis=1)
    measured = np.linalg.norm(centroids[:, None] - centroids[None], axis=-1)
    predicted = images.separations_px[0]
    off = ~np.eye(len(centroids), dtype=bool)
    assert np.max(np.abs(measured[off] / predicted[off] - 1)) < 0.01


# ---- pose quality --------------------------------------------------------------------------------
def test_orientation_bound_falls_as_the_span_grows_like_table_2():
    """The paper's Table 2: yaw and pitch errors fall as the four-corner span grows 12 → 24 → 36 cm."""
    for distance in (2.0, 3.0, 4.0):
        bounds = [pose.evaluate(marker(4, span), distance, FAST, flips=False) for span in (120.0, 240.0, 360.0)]
        yaw = [b.yaw_std_deg for b in bounds]
        pitch = [b.pitch_std_deg for b in bounds]
        assert yaw[0] > yaw[1] > yaw[2] and pitch[0] > pitch[1] > pitch[2]


def test_bounds_scale_with_noise_and_distance():
    layout = marker(4, 240.0)
    base = pose.evaluate(layout, 3.0, FAST, flips=False)
    noisy = pose.evaluate(layout, 3.0, CheckSettings(glint_noise_px=0.4), flips=False)
    assert noisy.yaw_std_deg == pytest.approx(2 * base.yaw_std_deg, rel=1e-3)
    far = pose.evaluate(layout, 4.0, FAST, flips=False)
    assert far.distance_std_m / base.distance_std_m == pytest.approx((4 / 3) ** 2, rel=0.1)  # σ_D ∝ D²


@pytest.mark.slow
def test_cramer_rao_bound_matches_the_spread_of_least_squares_fits():
    from scipy.optimize import least_squares

    rig = FAST.rig
    points = pose.corner_points_mm(marker(4, 240.0))
    truth = np.array([30.0, 15.0, 5.0, 3.0, 0.0, 0.0])
    clean = rig.project_to_glints(pose._head_points(points, truth)).pixels.ravel()
    rng = np.random.default_rng(7)
    steps = np.array([1e-3, 1e-3, 1e-3, 1e-5, 1e-6, 1e-6])
    offsets = np.concatenate([np.diag(steps), -np.diag(steps)])

    def pixels(p):
        return rig.project_to_glints(pose._head_points(points, p)).pixels.ravel()

    def jacobian(p):  # central differences, all twelve poses in one projection
        stacked = np.concatenate([pose._head_points(points, p + o) for o in offsets])
        moved = rig.project_to_glints(stacked).pixels.reshape(12, -1)
        return ((moved[:6] - moved[6:]) / (2 * steps[:, None])).T

    fits = []
    for _ in range(100):
        noisy = clean + rng.normal(0.0, 0.2, clean.shape)
        fits.append(least_squares(lambda p, noisy=noisy: pixels(p) - noisy, truth, jac=jacobian).x[:4])
    empirical = np.std(np.array(fits), axis=0)
    bound = pose.cramer_rao_std(rig, points, truth[None, :3], 3.0, 0.2)[0]
    assert empirical == pytest.approx(bound, rel=0.25)


def test_ippe_flip_fraction_grows_with_distance_and_vanishes_without_noise():
    rig, layout = FAST.rig, marker(4, 120.0)
    points = pose.corner_points_mm(layout)
    oblique = np.array([[30.0, 20.0, 0.0]])
    quiet = pose.ippe_flip_fraction(rig, points, oblique, 3.0, 1e-4, 20, np.random.default_rng(0))
    assert quiet == 0.0
    near = pose.evaluate(layout, 2.0, FAST)
    far = pose.evaluate(layout, 4.0, FAST)
    assert 0.0 <= near.flip_fraction < far.flip_fraction <= 1.0


# ---- the report and the farthest distance --------------------------------------------------------
def test_farthest_distance_brackets_the_failure(model):
    library = library_of(marker(3, 100.0, patch=12.0, anchor_mm=20.0))
    distance = farthest.farthest_passing_distance(library, FAST, model)
    assert 3.0 <= distance < 4.0
    assert farthest.passes_at(library, distance, FAST, model)
    assert not farthest.passes_at(library, distance + farthest.STEP_M, FAST, model)


def test_full_report_of_the_paper_family():
    report = run_checks(open_library("paper-3x3"), FAST)
    assert [r.check for r in report.results] == ["code-distance", "geometry", "anchor", "resolvability", "pose"]
    assert report.result("code-distance").status is Status.WARN
    assert report.status is Status.WARN and not report.failed
    document = json.loads(report.to_json())
    assert document["checks"][0]["numbers"]["3×3"]["min_distance"] == 1
    assert document["farthest_pass_m"] == report.farthest_pass_m
    markdown = report.to_markdown()
    assert "| Code distance | WARN |" in markdown and "silently turns an ID" in markdown


def test_glints_off_the_corneal_cap_count_as_undetectable():
    from glintmarkers.optics import EyeModel, Rig

    small_cap = Rig.paper_prototype(eye=EyeModel(iris_radius_mm=1.2, pupil_diameter_mm=2.0))
    settings = CheckSettings(rig=small_cap, ippe_trials=5)
    result = resolvability.evaluate([marker(4, 360.0)], 2.0, settings, GlintModel(settings))
    assert result.visible_fraction == 0.0 and result.detectable_fraction == 0.0
    assert result.status(settings) is Status.FAIL


def test_an_empty_library_is_refused_not_passed():
    from glintmarkers.errors import GlintError
    from glintmarkers.library import LayoutLibrary

    with pytest.raises(GlintError, match="empty: the library has no layouts"):
        run_checks(LayoutLibrary(name="empty"), CheckSettings(ippe_trials=5))
