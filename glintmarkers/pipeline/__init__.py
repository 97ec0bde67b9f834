"""The live detection pipeline: eye-camera frames → pupil, glints, markers, gazed object, pose.

One module per stage, frozen records (:mod:`glintmarkers.pipeline.results`) between them:
:mod:`~glintmarkers.pipeline.pupil` → :mod:`~glintmarkers.pipeline.glints` →
:mod:`~glintmarkers.pipeline.clusters` → :mod:`~glintmarkers.pipeline.identify` →
:mod:`~glintmarkers.pipeline.pose` → :mod:`~glintmarkers.pipeline.gaze`, wired by
:class:`~glintmarkers.pipeline.detector.Detector`. The edges: frame sources in
:mod:`~glintmarkers.pipeline.sources`, result sinks in :mod:`~glintmarkers.pipeline.sinks`
(drawing in :mod:`~glintmarkers.pipeline.overlay`), the loop joining them in
:mod:`~glintmarkers.pipeline.runner`.
"""
