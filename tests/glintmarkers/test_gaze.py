"""Gazed-object honesty (issue 14): the nearest candidate cluster is the gazed object, identified
or not; an unidentified one is *unknown*, never the next identified marker; unknown votes."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from glintmarkers.bundled import open_library
from glintmarkers.ellipse import Ellipse
from glintmarkers.optics import Camera
from glintmarkers.pipeline.clusters import cluster_glints
from glintmarkers.pipeline.gaze import (
    BLINK,
    NO_CANDIDATE,
    UNIDENTIFIED,
    UNKNOWN,
    Candidate,
    GazeParams,
    GazeVote,
    choose_gazed,
    majority,
    vote_of,
)
from glintmarkers.pipeline.identify import LayoutIndex, ReadableRegion, identify
from glintmarkers.pipeline.results import Glint

FIXTURE = Path(__file__).parent / "data" / "issue14-study2-p3-glints.json"
PAPER_TOLERANCE_PX = GazeParams().tolerance * Camera.paper_default().K[0][0]


def test_the_nearest_cluster_wins_even_without_an_id():
    near_unknown = Candidate((110.0, 100.0), None)
    far_known = Candidate((180.0, 100.0), 3, 0.1)
    choice = choose_gazed((100.0, 100.0), [far_known, near_unknown], 116.0)
    assert (choice.candidate, choice.gazed_id, choice.reason) == (1, None, UNIDENTIFIED)
    assert choose_gazed((170.0, 100.0), [far_known, near_unknown], 116.0).gazed_id == 3


def test_nothing_is_gazed_beyond_the_tolerance_or_in_a_blink():
    far = [Candidate((300.0, 100.0), 3)]
    assert choose_gazed((100.0, 100.0), far, 116.0).reason == NO_CANDIDATE
    assert choose_gazed((100.0, 100.0), [], 116.0).reason == NO_CANDIDATE
    assert choose_gazed(None, far, 116.0).reason == BLINK
    assert choose_gazed((100.0, 100.0), [Candidate((150.0, 100.0), 3)], 116.0).gazed_id == 3


def test_unknown_is_a_vote_and_a_blink_abstains():
    assert vote_of(None, UNIDENTIFIED) is UNKNOWN and vote_of(None, NO_CANDIDATE) is UNKNOWN
    assert vote_of(None, BLINK) is None and vote_of(4, None) == 4
    assert majority([6, UNKNOWN, UNKNOWN, 6, UNKNOWN], [0.1] * 5) is None  # unknown wins
    assert majority([6, UNKNOWN, 6, None, None], [0.1] * 5) == 6  # blinks do not vote
    assert majority([6, 6, UNKNOWN, UNKNOWN, 3], [0.1] * 5) is None  # a tie with unknown is no ID
    assert majority([6, 6, 3, 3, None], [0.3, 0.3, 0.1, 0.1, 0.0]) == 3  # ties between IDs: lower error
    vote = GazeVote(3)
    assert [vote.push(v, 0.1) for v in (3, UNKNOWN, UNKNOWN, None, 3)] == [3, None, None, None, None]


def _fixture_frames():
    doc = json.loads(FIXTURE.read_text())
    for frame in doc["frames"]:
        glints = [Glint(x, y, b, a, p, s, bool(sat)) for x, y, b, a, p, s, sat in frame["glints"]]
        yield frame, glints, Ellipse(**frame["pupil_ellipse"])


@pytest.mark.parametrize("frame", [81, 86, 91])
def test_issue14_study2_participant_3_reports_unknown_not_marker_3(frame):
    """The exact input of issue 14 at the stage boundary: the glints the detector found in frames
    of ``glint-markers simulate --scenario study2 --participant 3 --seconds 10 -o s2``'s eye.mp4,
    where the target, marker 6, was reported as 3. Marker 6's cluster is nearest the gaze point
    (73 px) but is not identified; 3, identified, sits 86 px away. The answer is unknown."""
    found = {f["frame"]: (f, g, e) for f, g, e in _fixture_frames()}
    record, glints, ellipse = found[frame]
    point = ellipse.centre  # uncalibrated: the gaze point is the pupil centre
    index = LayoutIndex(open_library("paper-3x3"))
    clusters = cluster_glints(glints)
    readings = [identify(glints, c, index, ReadableRegion(ellipse)) for c in clusters]
    candidates = [Candidate(c.centroid, None if r is None else r.layout_id) for c, r in zip(clusters, readings)]
    identified = [c for c in candidates if c.marker_id is not None]
    assert [c.marker_id for c in identified] == [3]  # the old rule's answer: the nearest *identified* marker
    choice = choose_gazed(point, candidates, PAPER_TOLERANCE_PX)
    assert choice.gazed_id is None and choice.reason == UNIDENTIFIED, record["truth_gazed_id"]
    assert math.dist(candidates[choice.candidate].centroid, point) < math.dist(identified[0].centroid, point)


@pytest.mark.slow
def test_detector_answers_unknown_when_the_gazed_marker_is_not_in_the_library():
    """End to end on a rendered frame of the same session (frame 86): with marker 6 left out of
    the library its cluster is unidentified; the detector says unknown, not the neighbour 3."""
    from glintmarkers.library import LayoutLibrary
    from glintmarkers.pipeline.detector import Detector
    from glintmarkers.sim import render_session, study2

    scene, person = study2(3, fps=15.0, seed=0)
    scene = replace(scene, duration_s=10.0)
    paper = open_library("paper-3x3")
    ((image, truth),) = list(render_session(scene, person.rig(0), 0, appearance=person.appearance, frames=range(86, 87)))
    assert truth.gazed_marker_id == 6
    whole = Detector(paper).process(image, truth.time_s)
    assert whole.gazed_id == 6 and whole.gazed_reason is None
    without_6 = LayoutLibrary(tuple(layout for layout in paper if layout.id != 6), name="no-6")
    result = Detector(without_6).process(image, truth.time_s)
    assert 3 in [m.id for m in result.markers]
    assert result.gazed_id is None and result.gazed_reason == UNIDENTIFIED
    assert not any(m.gazed for m in result.markers)
    line = result.to_dict()
    assert line["gazed_id"] is None and line["gazed_reason"] == "unidentified"


def test_a_blink_frame_says_why_it_has_no_gazed_id():
    from glintmarkers.pipeline.detector import Detector

    result = Detector(open_library("paper-3x3")).process(np.full((480, 640), 120, np.uint8), 0.0)
    assert result.blink and result.gazed_id is None and result.gazed_reason == BLINK
