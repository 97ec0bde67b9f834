"""glintdesign: design, check and fabricate GlintMarkers.

Builds on the shared model in :mod:`glintmarkers` (layouts, libraries, optics). The fabrication
back-ends need the ``design`` extra (``pip install "glintmarkers[design]"``) and import their
heavy dependencies only when they run.
"""

from glintdesign.design import PatchVariant, design_layout, variant_for_pitch

__all__ = ["PatchVariant", "design_layout", "variant_for_pitch"]
