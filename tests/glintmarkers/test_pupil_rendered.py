"""The pupil detector on rendered eyes (the renderer's true ellipse as the oracle): glints on the border."""

from __future__ import annotations

import math

import numpy as np
import pytest

from glintmarkers.pipeline.pupil import PupilDetector, outline_points, working_factor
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
