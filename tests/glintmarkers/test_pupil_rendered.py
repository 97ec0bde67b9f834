"""The pupil detector on rendered eyes (the renderer's true ellipse as the oracle): glints on the border."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from glintmarkers.pipeline.pupil import (
    PupilDetector,
    PupilParams,
    _seed_from,
    detect_in_region,
    outline_points,
    to_grey,
    working_factor,
)
from glintmarkers.sim import render_frame, study2
from glintmarkers.sim.realism import CONDITIONS, apply_conditions


def _rendered(participant: int, frame: int, condition: str, size: tuple[int, int]):
    """One frame of ``participant``'s Study 2 session 8 s in, as ``benchmarks/bench_pupil.py`` renders it."""
    scene, person = study2(participant=participant, seed=1, sweeps=1)
    rig = person.rig(0)
    rig = rig.with_camera(rig.camera.scaled(*size))
    scene, appearance, settings = apply_conditions(scene, person, CONDITIONS[condition])
    t = 8.0 + frame / scene.fps
    return render_frame(scene, rig, t, np.random.default_rng([participant, frame]), appearance=appearance, settings=settings)


#: Hard imaging at 640×480: the LED's glint and a row of marker glints cross the pupil's border, defocused.
GLINTS_ON_BORDER = (2, 18, "hard", (640, 480))


def test_glints_filled_on_the_border_do_not_pull_the_fit():
    """Without the precision test the fit took the rim of the LED glint's fill for the border:
    1.89 px off (``python benchmarks/bench_pupil.py accuracy --condition hard`` found it)."""
    image, truth = _rendered(*GLINTS_ON_BORDER)
    assert not truth.blinking and truth.pupil.visible_fraction > 0.999
    pupil = PupilDetector().detect(image)
    assert not pupil.blink
    assert math.dist(pupil.centre, truth.pupil.ellipse.centre) < 0.3


def test_edge_points_measured_across_a_glint_fill_are_marked_imprecise_and_are_the_biased_ones():
    """The points ``outline_points`` marks imprecise (their smoothing kernel or stencil reads a
    filled glint and their outside is not iris: a fill's rim, a glint's halo) lie farther from the
    true outline than the precise ones."""
    import glintmarkers.pipeline.pupil as pupil_module

    image, truth = _rendered(*GLINTS_ON_BORDER)
    seen = {}

    def outline_spy(*args, **kwargs):
        seen["points"], seen["precise"] = outline_points(*args, **kwargs)
        return seen["points"], seen["precise"]

    def factor_spy(*args, **kwargs):
        seen["factor"] = working_factor(*args, **kwargs)
        return seen["factor"]

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(pupil_module, "outline_points", outline_spy)
        patch.setattr(pupil_module, "working_factor", factor_spy)
        pupil = PupilDetector().detect(image)
    points, precise, factor = seen["points"], seen["precise"], seen["factor"]
    assert precise.sum() >= 0.5 * len(points) and (~precise).sum() >= 5
    x0, y0 = pupil.roi[:2]
    true = truth.pupil.ellipse.shifted(-x0, -y0).scaled(factor)  # in working pixels
    off = true.radial_distance(points)
    assert np.median(off[~precise]) > 2.0 * np.median(off[precise])


#: Realistic imaging at 4K: marker glints cross the pupil's right border, and where the working
#: grid fell decided how far the edges their blurred skirts push outward pulled the fit.
GLINTS_ACROSS_THE_BORDER_4K = (2, 27, "realistic", (3840, 2160))


def test_the_4k_centre_does_not_depend_on_where_the_working_grid_falls():
    """A tracked region starts wherever the last pupil put it, so the working image's blocks fall
    anywhere on the pupil. At every phase of that grid the centre stays within 0.3 px of the truth;
    before the tightened refit it was 0.15–0.64 px off as the phase went (Study 2's frames 290–291
    were 1.5 px off this way)."""
    image, truth = _rendered(*GLINTS_ACROSS_THE_BORDER_4K)
    grey, params = to_grey(image), PupilParams()
    seed = _seed_from(PupilDetector(params).detect(grey))
    factor = working_factor(seed.radius, params)
    errors = []
    for dx in range(factor):
        for dy in range(0, factor, 2):
            found = detect_in_region(grey, replace(seed, cx=seed.cx + dx, cy=seed.cy + dy), params, params.seeded_margin)
            assert not found.blink
            errors.append(math.dist(found.centre, truth.pupil.ellipse.centre))
    print(f"centre error over {len(errors)} grid phases: {min(errors):.3f}–{max(errors):.3f} px")
    assert max(errors) < 0.3


def test_a_closed_eyes_lashes_cut_wider_are_still_a_blink():
    """A closed eye's lash tangle is a dark blob that fills little of its hull, like a pupil with a
    lid's shadow joined to it; opened wider it falls apart into a ragged fragment. Taken as cut, it
    read as a pupil (confidence 0.625, participant 4's frame 21 at 640×480): the cut is kept only
    when what is left is solid and most of the blob."""
    image, truth = _rendered(4, 21, "realistic", (640, 480))
    assert truth.blinking and truth.pupil.visible_fraction == 0.0
    assert PupilDetector().detect(image).blink
