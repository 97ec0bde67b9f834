"""Bundled data of GlintMarkers, installed as ``glintmarkers.templates``.

``libraries/`` holds the bundled layout libraries (usable by name wherever a library file is
accepted, see :mod:`glintmarkers.bundled`). This folder sits at the repository's top level, as
the product's design card draws the house; ``pyproject.toml`` maps it into the
``glintmarkers`` package so a normal install finds it without a path.
"""
