"""The pupil detector on a real NIR eye image and on drawn eyes with known ellipses."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from glintmarkers.pipeline.pupil import PupilDetector

FIXTURE = Path(__file__).resolve().parents[2] / ".." / "shared" / "fixtures" / "nir-eyes" / "pure-open-eye.png"
#: Published PuRe output for the fixture (fixtures/nir-eyes/README.md): centre and full axes.
PURE_CENTRE = (347.73, 259.92)
PURE_AXES = (78.58, 92.72)
#: An independent PuRe build's centre on the fixture (the same README).
PURE_INDEPENDENT_CENTRE = (348.0, 260.5)
#: PuRe's preprocessing shrinks a frame larger than 192×192 px of area by this factor (INTER_AREA)
#: and multiplies the centre it finds by its inverse, which leaves out the half-pixel offset of
#: pixel centres: a shift of −(1/f − 1)/2 px per axis, −0.94 px for a 640×480 frame.
PURE_SHRINK = math.sqrt(192 * 192 / (640 * 480))


def _pixel_centred(centre: tuple[float, float], factor: float) -> tuple[float, float]:
    """A centre scaled back by ``1 / factor`` the naive way, re-expressed with pixel centres aligned."""
    return tuple(c - 0.5 + 0.5 / factor for c in centre)


def test_real_eye_matches_published_pure_result():
    """Within 0.6 px of both PuRe runs once the published centre's scaling convention is undone
    (the two runs are 0.76 px apart themselves), and within 1.2 px of the published number as is."""
    if not FIXTURE.exists():
        pytest.skip(f"fixture {FIXTURE} not available")
    frame = cv2.imread(str(FIXTURE))
    pupil = PupilDetector().detect(frame)
    assert not pupil.blink
    published = _pixel_centred(PURE_CENTRE, PURE_SHRINK)
    errors = [math.dist(pupil.centre, c) for c in (PURE_CENTRE, published, PURE_INDEPENDENT_CENTRE)]
    print(
        f"centre error {errors[0]:.2f} px from the published centre, {errors[1]:.2f} px from it with pixel centres "
        f"aligned, {errors[2]:.2f} px from the independent build; axes {pupil.ellipse.minor:.2f}×{pupil.ellipse.major:.2f}"
    )
    assert errors[0] <= 1.2
    assert max(errors[1:]) <= 0.6
    assert pupil.ellipse.minor == pytest.approx(PURE_AXES[0], rel=0.05)
    assert pupil.ellipse.major == pytest.approx(PURE_AXES[1], rel=0.05)
    assert pupil.confidence > 0.8


def test_published_pure_centre_carries_the_shrunk_frames_pixel_convention():
    """Our detector on the fixture shrunk as PuRe's preprocessing shrinks it: its centre scaled back
    PuRe's way (× 1/f) lands within 0.4 px of PuRe's published centre; scaled back with pixel
    centres aligned, within 0.25 px of our full-resolution result. So the published centre's
    0.9 px from ours is mostly that convention (−0.94 px per axis), not an edge bias of either."""
    if not FIXTURE.exists():
        pytest.skip(f"fixture {FIXTURE} not available")
    grey = cv2.cvtColor(cv2.imread(str(FIXTURE)), cv2.COLOR_BGR2GRAY)
    full = PupilDetector().detect(grey)
    small = PupilDetector().detect(cv2.resize(grey, None, fx=PURE_SHRINK, fy=PURE_SHRINK, interpolation=cv2.INTER_AREA))
    assert not small.blink
    naive = tuple(c / PURE_SHRINK for c in small.centre)
    aligned = _pixel_centred(naive, PURE_SHRINK)
    print(f"shrunk: × 1/f {math.dist(naive, PURE_CENTRE):.2f} px from PuRe's published centre; aligned "
          f"{math.dist(aligned, full.centre):.2f} px from full resolution")  # fmt: skip
    assert math.dist(naive, PURE_CENTRE) < 0.4
    assert math.dist(aligned, full.centre) < 0.25


def test_real_eye_gives_the_same_pupil_at_every_resolution():
    """The fixture upscaled to 1280, 1920 and 3840 px wide (4K width): the same ellipse in the
    original's pixels, since the fine steps run at one working scale; no setting changed."""
    if not FIXTURE.exists():
        pytest.skip(f"fixture {FIXTURE} not available")
    grey = cv2.imread(str(FIXTURE), cv2.IMREAD_GRAYSCALE)
    native = PupilDetector().detect(grey)
    errors = []
    for scale in (2, 3, 6):
        big = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
        pupil = PupilDetector().detect(big)
        assert not pupil.blink and pupil.confidence > 0.8
        back = pupil.ellipse.scaled(scale)  # in the original's pixels
        errors.append(math.dist(back.centre, PURE_CENTRE))
        print(f"×{scale}: centre {back.cx:.2f}, {back.cy:.2f}; {math.dist(back.centre, native.centre):.2f} px from ×1")
        assert math.dist(back.centre, native.centre) < 0.25
        assert sorted(back.axes) == pytest.approx(sorted(native.ellipse.axes), rel=0.01)
    assert np.median(errors) <= 1.2


def _eye(centre, axes, angle, *, glints=(), lid_y=None, seed=0, size=(480, 640)):
    """A drawn NIR eye: skin, iris, pupil ellipse, saturated glints, noise; optionally a lid."""
    rng = np.random.default_rng(seed)
    frame = np.full(size, 135.0)
    cv2.circle(frame, (int(centre[0]), int(centre[1])), int(max(axes) * 1.6), 90.0, -1, cv2.LINE_AA)
    big = np.zeros((size[0] * 4, size[1] * 4), np.uint8)
    cv2.ellipse(big, ((centre[0] * 4 + 1.5, centre[1] * 4 + 1.5), (axes[0] * 4, axes[1] * 4), angle), 255, -1)
    coverage = cv2.resize(big.astype(np.float32) / 255.0, (size[1], size[0]), interpolation=cv2.INTER_AREA)
    frame = frame * (1 - coverage) + 22.0 * coverage
    for gx, gy in glints:
        cv2.circle(frame, (gx, gy), 4, 255.0, -1)
    if lid_y is not None:
        frame[: int(lid_y)] = 140.0
    frame += rng.normal(0.0, 2.0, size)
    return np.clip(frame, 0, 255).astype(np.uint8)


@pytest.mark.parametrize(
    "centre, axes, angle",
    [((320.3, 241.7), (80.0, 70.0), 30.0), ((250.6, 200.2), (56.0, 48.0), 100.0), ((400.1, 280.9), (110.0, 96.0), 0.0)],
)
def test_drawn_pupil_centre_sub_pixel_despite_glints_on_the_border(centre, axes, angle):
    glints = [(int(centre[0] + axes[0] / 2), int(centre[1])), (int(centre[0]), int(centre[1] + 5))]
    pupil = PupilDetector().detect(_eye(centre, axes, angle, glints=glints))
    assert not pupil.blink
    assert math.dist(pupil.centre, centre) < 0.5
    assert sorted((pupil.ellipse.width, pupil.ellipse.height)) == pytest.approx(sorted(axes), rel=0.03)


def test_upper_lid_over_the_pupil_is_not_fitted():
    centre, axes = (320.0, 240.0), (90.0, 90.0)
    pupil = PupilDetector().detect(_eye(centre, axes, 0.0, lid_y=centre[1] - 30))
    assert not pupil.blink
    assert math.dist(pupil.centre, centre) < 1.5
    assert pupil.ellipse.major == pytest.approx(90.0, rel=0.05)


def test_closed_eye_is_a_blink_and_the_next_open_frame_recovers():
    rng = np.random.default_rng(3)
    closed = np.clip(rng.normal(135.0, 2.0, (480, 640)), 0, 255).astype(np.uint8)
    cv2.line(closed, (100, 250), (540, 260), 60, 3)  # the lash line of a closed lid
    detector = PupilDetector()
    assert detector.detect(_eye((320.0, 240.0), (80.0, 80.0), 0.0)).blink is False
    assert detector.detect(closed).blink is True
    reopened = detector.detect(_eye((330.0, 236.0), (80.0, 80.0), 0.0, seed=4))
    assert not reopened.blink and math.dist(reopened.centre, (330.0, 236.0)) < 0.5


def test_previous_region_seeds_the_next_frame():
    detector = PupilDetector()
    first = detector.detect(_eye((320.0, 240.0), (80.0, 80.0), 0.0))
    second = detector.detect(_eye((326.0, 243.0), (80.0, 80.0), 0.0, seed=1))
    assert math.dist(second.centre, (326.0, 243.0)) < 0.5
    # the second search ran in a region centred on the first pupil, not on a fresh coarse search
    x0, y0, x1, y1 = second.roi
    assert ((x0 + x1) / 2, (y0 + y1) / 2) == pytest.approx(first.centre, abs=1.0)


def test_outline_sampling_handles_more_points_than_remap_rows():
    from glintmarkers.pipeline.pupil import _sample

    image = np.arange(200 * 300, dtype=np.float32).reshape(200, 300)
    pts = np.random.default_rng(0).uniform(0, 199, (40000, 2))
    values = _sample(image, pts[:, 0], pts[:, 1])
    # bilinear sampling of a plane is exact: value = 300·y + x
    assert values == pytest.approx(300 * pts[:, 1] + pts[:, 0], rel=1e-4)


def test_a_4k_copy_of_a_drawn_eye_is_read_at_the_working_scale():
    """Drawn at 640×480 and enlarged six times: the region is reduced by 6 (pupil radius ≈ 40 working
    px), and the centre lands within 0.1 px (original pixels) of the truth."""
    from glintmarkers.pipeline.pupil import PupilParams, working_factor

    centre, axes = (320.3, 241.7), (80.0, 70.0)
    small = _eye(centre, axes, 30.0, glints=[(330, 250)])
    big = cv2.resize(small, None, fx=6, fy=6, interpolation=cv2.INTER_CUBIC)
    pupil = PupilDetector().detect(big)
    assert working_factor(pupil.ellipse.major / 2, PupilParams()) == 7  # 240 px radius: factor 7, 34 working px
    assert math.dist(pupil.ellipse.scaled(6).centre, centre) < 0.1


def test_the_tracked_region_follows_a_moving_pupil():
    """A pupil moving 30 px a frame (0.75 radii): each region is centred where the last displacement
    takes the pupil, so it never falls back to the coarse search."""
    detector = PupilDetector()
    centres = [(200.0 + 30.0 * i, 240.0 + 6.0 * i) for i in range(6)]
    found = []
    for i, c in enumerate(centres):
        pupil = detector.detect(_eye(c, (80.0, 80.0), 0.0, seed=i))
        assert not pupil.blink and math.dist(pupil.centre, c) < 0.5
        found.append(pupil)
        assert detector.tracking
    for i in range(2, len(centres)):
        x0, y0, x1, y1 = found[i].roi
        predicted = 2 * np.array(found[i - 1].centre) - found[i - 2].centre
        assert ((x0 + x1) / 2, (y0 + y1) / 2) == pytest.approx(predicted, abs=2.0)


def test_tightened_fit_leaves_out_edges_pushed_outward_within_the_inlier_distance():
    """An arc of edges 1.2 working px outside the outline (a glint's blurred skirt) passes the
    1.5 px inlier distance and pulls the robust fit; the tightened refit leaves it out."""
    from glintmarkers.ellipse import Ellipse
    from glintmarkers.pipeline.pupil import PupilParams, ransac_ellipse, tightened_fit

    true = Ellipse(60.0, 55.0, 64.0, 56.0, 20.0)
    rng = np.random.default_rng(0)
    outline = true.points(240) + rng.normal(0.0, 0.05, (240, 2))
    skirt = true.points(240, 1.2)[:30]  # 45° of the outline
    points = np.concatenate([outline[30:], skirt])
    params = PupilParams()
    robust, _ = ransac_ellipse(points, true, params)
    tight = tightened_fit(robust, points, true, params)
    assert math.dist(robust.centre, true.centre) > 0.1
    assert math.dist(tight.centre, true.centre) < 0.03
    assert sorted(tight.axes) == pytest.approx(sorted(true.axes), abs=0.05)


def test_glint_blocks_are_the_blocks_that_hold_a_bright_pixel():
    from glintmarkers.pipeline.pupil import _glint_mask

    rng = np.random.default_rng(1)
    sparse = rng.integers(0, 200, (70, 84)).astype(np.uint8)
    sparse[rng.integers(0, 70, 12), rng.integers(0, 84, 12)] = 250
    skin = np.where(rng.random((70, 84)) < 0.7, 240, 100).astype(np.uint8)  # mostly bright: reduced block by block
    for full in (sparse, skin):
        for factor in (1, 7):
            blocks = full.reshape(70 // factor, factor, 84 // factor, factor).max(axis=(1, 3))
            assert np.array_equal(_glint_mask(full, 220.5, factor), blocks > 220.5)


def test_a_glint_mask_grown_in_its_box_is_the_whole_dilation():
    from glintmarkers.pipeline.pupil import _disc, _grown

    mask = np.zeros((60, 80), bool)
    mask[[3, 20, 21, 57], [2, 40, 41, 78]] = True  # near the corners too: the box is clipped
    for radius in (2, 5.0, 7.4):
        expected = cv2.dilate(mask.view(np.uint8), _disc(radius)).view(bool)
        assert np.array_equal(_grown(mask, radius), expected)
    assert not _grown(np.zeros((5, 5), bool), 2).any()


def test_glints_are_filled_with_the_mean_of_their_unmasked_neighbours():
    """The fill computed on the glints' box equals the definition: each grown glint pixel takes the
    rounded mean of the unmasked pixels within ``fill_radius`` (the box doubling where none are;
    mirrored at the region's border, as ``cv2.blur`` reads it)."""
    from glintmarkers.pipeline.pupil import PupilParams, remove_glints

    rng = np.random.default_rng(2)
    patch = rng.integers(20, 120, (40, 50)).astype(np.uint8)
    glints = np.zeros(patch.shape, bool)
    glints[10:13, 30:33] = glints[0:2, 0:2] = glints[25:37, 5:20] = True  # the last needs a doubled box
    params = PupilParams()
    clean, mask = remove_glints(patch, glints, params)
    assert np.array_equal(clean[~mask], patch[~mask])
    padded_keep = np.pad(~mask, 20, mode="reflect")
    padded = np.pad(patch.astype(float), 20, mode="reflect")
    for y, x in zip(*np.nonzero(mask)):
        radius = params.fill_radius
        while True:
            half = int(round(radius))
            box = np.s_[y + 20 - half : y + 21 + half, x + 20 - half : x + 21 + half]
            if padded_keep[box].any():
                break
            radius *= 2
        assert clean[y, x] == np.round(padded[box][padded_keep[box]].mean())


def test_a_poor_ransac_sample_loses_to_the_first_estimate_refitted_on_its_inliers():
    """With lashes and glint rims among the edges, RANSAC's best 5-point sample can hold a
    fraction of the outline; the first estimate (the dark blob's ellipse), refitted on its
    inliers, places the pupil when more points support it. A robust fit holding the consensus
    stays as it is."""
    from glintmarkers.ellipse import Ellipse
    from glintmarkers.pipeline.pupil import PupilParams, larger_consensus, ransac_ellipse

    true = Ellipse(60.0, 55.0, 64.0, 56.0, 20.0)
    rng = np.random.default_rng(3)
    outline = true.points(300) + rng.normal(0.0, 0.1, (300, 2))
    clutter = true.centre + rng.uniform(-45.0, 45.0, (200, 2))  # lash and lid edges around the outline
    points = np.concatenate([outline, clutter])
    first = Ellipse(61.5, 54.0, 60.0, 58.0, 0.0)  # the blob's ellipse: a few px off
    params = PupilParams(ransac_iterations=1, ransac_seed=1)  # one sample: a poor consensus
    sampled, sampled_distance = ransac_ellipse(points, first, params)
    assert math.dist(sampled.centre, true.centre) > 0.2
    ellipse, distance = larger_consensus(sampled, sampled_distance, points, first, params)
    assert math.dist(ellipse.centre, true.centre) < 0.05
    assert np.count_nonzero(distance < 1.5) >= 300
    clean = true.points(300) + rng.normal(0.0, 0.1, (300, 2))
    fitted, fitted_distance = ransac_ellipse(clean, first, params)  # the direct fit holds the consensus
    assert larger_consensus(fitted, fitted_distance, clean, Ellipse(80.0, 40.0, 30.0, 30.0, 0.0), params)[0] is fitted


def test_a_dark_spur_joined_to_the_pupil_is_cut_from_the_first_ellipse():
    """A lid's shadow joined to the pupil (DeepVOG's demo video, frames 445–470) pulled the dark
    blob's hull, hence the first ellipse, out so far that the real border fell outside the edge
    band: the frame read as a blink. The blob is opened wider when it fills little of its hull."""
    centre, axes = (300.3, 250.6), (100.0, 90.0)
    frame = _eye(centre, axes, 10.0)
    cv2.line(frame, (330, 210), (420, 165), 24, 14)  # a dark band from the pupil's upper right
    pupil = PupilDetector().detect(frame)
    assert not pupil.blink
    assert math.dist(pupil.centre, centre) < 0.5
    assert sorted(pupil.ellipse.axes) == pytest.approx(sorted(axes), rel=0.03)


def test_an_overexposed_surround_is_not_filled_as_a_glint():
    """With the iris and skin saturated (DeepVOG's demo video, frame 20) everything but the pupil
    passes the glint threshold; filled from the pupil's border it became a dark ring joined to the
    pupil. A bright region larger than half the pupil is left bright; the real glint is still filled."""
    centre, axes = (320.4, 240.2), (90.0, 86.0)
    frame = _eye(centre, axes, 0.0, glints=[(300, 250)])
    frame = np.where(frame > 60, 255, frame).astype(np.uint8)  # all but the pupil saturated
    frame[(frame == 255) & (np.random.default_rng(1).random(frame.shape) < 0.3)] = 232  # a little texture
    pupil = PupilDetector().detect(frame)
    assert not pupil.blink
    assert math.dist(pupil.centre, centre) < 0.5
    assert sorted(pupil.ellipse.axes) == pytest.approx(sorted(axes), rel=0.03)


def test_a_letterbox_darker_than_the_pupil_is_left_out_of_the_coarse_search():
    """An analog capture's letterbox (mrgaze's BiasedPupil.png: rows at 6 DN below, columns at 0
    and 6 DN at the sides) is darker than the pupil and bordered by brighter image: the coarse
    search took its corner for the pupil and the frame read as a blink."""
    centre, axes = (400.6, 180.3), (90.0, 80.0)
    frame = _eye(centre, axes, 20.0)
    frame[464:] = 6
    frame[:, :9] = 6
    frame[:, 648:] = 0
    frame[:, 9:11] = (20, 40)  # the band's blurred edge
    pupil = PupilDetector().detect(frame)
    assert not pupil.blink
    assert math.dist(pupil.centre, centre) < 0.5


@pytest.mark.parametrize("shape", [(4, 4), (4, 30), (30, 3), (39, 2)])
def test_a_frame_flat_all_over_is_no_letterbox(shape):
    """Flat lines along every edge of a uniform frame are not a letterbox around content: the
    coarse search keeps the whole frame rather than search what little the bands leave."""
    pupil = PupilDetector().detect(np.full(shape, 120, np.uint8))
    assert pupil.ellipse is None or pupil.blink
