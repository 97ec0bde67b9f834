"""Evaluation: render with :mod:`glintmarkers.sim`, detect with :mod:`glintmarkers.pipeline`, score.

This package sits beside ``sim`` and ``pipeline`` because it needs both: the detector never
imports the renderer (``tests/test_architecture.py`` keeps that rule), so everything that
renders a scene and runs the detector on it lives here.

- :mod:`~glintmarkers.evaluation.scoring` — the paper's scoring rules (which frames count,
  votes, tallies) and the Study-2 session loop.
- :mod:`~glintmarkers.evaluation.demo` — ``glint-markers demo``.
"""
