"""GlintMarkers: passive retroreflective markers read through the corneal reflection.

The core package holds the shared marker model (:mod:`glintmarkers.layout`,
:mod:`glintmarkers.library`, :mod:`glintmarkers.frames`, :mod:`glintmarkers.units`) and the
runtime. The designer lives in the separate :mod:`glintdesign` package, which depends on this
one and never the other way round.
"""

from glintmarkers.errors import FormatError, GlintError, LayoutError, UsageError
from glintmarkers.layout import MarkerLayout, Patch, PatchRole
from glintmarkers.library import LayoutLibrary

__version__ = "0.1.0"

__all__ = [
    "FormatError",
    "GlintError",
    "LayoutError",
    "LayoutLibrary",
    "MarkerLayout",
    "Patch",
    "PatchRole",
    "UsageError",
    "__version__",
]
