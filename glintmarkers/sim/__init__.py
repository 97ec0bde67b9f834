"""Physically based NIR eye-image renderer with ground truth.

Typical use (the pipeline's test frames)::

    import numpy as np
    from glintmarkers.sim import RenderSettings, render_frame, render_session, study1

    scene, person = study1(participant=2, distance_m=3.0, seconds=4.0)
    rig = person.rig(session=0)
    image, truth = render_frame(scene, rig, t=1.0, rng=np.random.default_rng(0),
                                appearance=person.appearance)
    for image, truth in render_session(scene, rig, seed=7, appearance=person.appearance):
        ...

Modules: ``scene`` (markers with poses over time, gaze, blinks), ``participants`` (seeded eyes,
glasses fit, appearance), ``render`` (the image model; glint brightness from :mod:`glintmarkers.photometry`),
``truth`` (frozen ground-truth records and JSON Lines), ``scenarios`` (Study 1/2/3 and custom
scenes). See ``docs/simulator.md``.
"""

from glintmarkers.sim.participants import Appearance, Fit, Participant, participant
from glintmarkers.sim.render import RenderSettings, render_frame, render_session
from glintmarkers.sim.scenarios import read_scene, scene_from_dict, study1, study2, study3, turned_start
from glintmarkers.sim.scene import BlinkProfile, GazeTrack, MarkerPose, MarkerTrack, Scene, SpuriousSource
from glintmarkers.sim.truth import FrameTruth, GlintTruth, MarkerTruth, PupilTruth, SpuriousTruth, read_truth

__all__ = [
    "Appearance",
    "BlinkProfile",
    "Fit",
    "FrameTruth",
    "GazeTrack",
    "GlintTruth",
    "MarkerPose",
    "MarkerTrack",
    "MarkerTruth",
    "Participant",
    "PupilTruth",
    "RenderSettings",
    "Scene",
    "SpuriousSource",
    "SpuriousTruth",
    "participant",
    "read_scene",
    "read_truth",
    "render_frame",
    "render_session",
    "scene_from_dict",
    "study1",
    "study2",
    "study3",
    "turned_start",
]
