"""What a housing is made of: the user's printing parameters, validated once.

A housing is designed from a :class:`~glintmarkers.layout.MarkerLayout` and one
:class:`HousingOptions`. Lengths are millimetres. The defaults follow the printability rules of
``docs/housing.md``: FDM holes print 0.1–0.2 mm small, so a pocket is the patch diameter plus
0.4 mm; retroreflective sheeting is ≈ 0.41–0.43 mm thick, so pockets are 0.6 mm deep.
:meth:`HousingOptions.for_material` derives pocket depth and clearance from a sheeting preset
(:mod:`glintdesign.materials`) and the print's layer height instead.

Examples
--------
>>> HousingOptions().pocket_depth
0.6
>>> HousingOptions(mounting=Mounting.MAGNETS, magnet=MagnetSize(10.0, 2.0)).magnet.diameter
10.0
>>> options = HousingOptions.for_material("3m-7610", layer_height=0.2)
>>> options.pocket_depth, round(options.clearance, 3), options.z_clearance
(0.2, 0.3, 0.3)
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from glintdesign.errors import ParameterError

if TYPE_CHECKING:
    from glintdesign.materials import Material

#: Thinnest wall or floor that prints solid: three 0.2 mm layers / three 0.4 mm perimeters.
MIN_FLOOR_MM = 0.6
MIN_WALL_MM = 1.2
#: Layer heights an FDM printer with a 0.4 mm nozzle prints.
LAYER_HEIGHT_RANGE_MM = (0.04, 0.4)
#: Vertical clearance of an alignment pin in its socket, in layers. A slicer rounds the pin's top
#: up and the socket's roof down by up to half a layer each, so a nominal gap of more than one
#: layer always prints at least one whole layer of gap, whatever the first layer's height.
Z_CLEARANCE_LAYERS = 1.5


class Mounting(enum.Enum):
    """How the housing attaches to the marked object."""

    ADHESIVE = "adhesive"
    """A flat back for double-sided tape or glue (the default)."""
    SCREWS = "screws"
    """Countersunk M3 holes at the four corners of the plate."""
    MAGNETS = "magnets"
    """Pockets for disc magnets under the four corner patches, opened from the top."""


class Style(enum.Enum):
    """One backing plate (tiled when it exceeds the bed), or one puck per patch."""

    PLATE = "plate"
    PUCKS = "pucks"


@dataclass(frozen=True)
class MagnetSize:
    """A disc magnet: diameter × thickness, mm (``10x2`` on the command line)."""

    diameter: float
    thickness: float

    def __post_init__(self) -> None:
        for label, value in (("magnet diameter", self.diameter), ("magnet thickness", self.thickness)):
            if not math.isfinite(value) or value <= 0:
                raise ParameterError("magnet", f"{label} must be a positive length, got {value!r} mm")


@dataclass(frozen=True)
class HousingOptions:
    """Printing parameters of a housing (mm).

    Parameters
    ----------
    thickness : float
        Plate (and puck) thickness.
    pocket_depth : float
        Depth of each patch pocket (sheeting is ≈ 0.42 mm thick).
    clearance : float
        Added to every patch diameter (and magnet diameter): FDM holes print small.
    margin : float
        Material between the largest pocket and the outline; for pucks, the rim.
    chamfer : float
        Chamfer of the top outer edge.
    mounting : Mounting
        Adhesive (flat back), screws or magnets.
    magnet : MagnetSize
        The disc magnets for :attr:`Mounting.MAGNETS`.
    as_printed_pitch : float or None
        The pitch measured on a test print of this layout; pocket centres are pre-scaled by
        ``pitch / as_printed_pitch`` so the next print comes out at the designed pitch.
    label : bool
        Deboss the ID and name on the top face.
    label_depth : float
        Depth of the debossed label.
    window_thickness : float or None
        Thickness of a clear IR-pass acrylic window; when given, a window frame is designed too.
    layer_height : float
        The print's layer height; tile pins get :data:`Z_CLEARANCE_LAYERS` layers of vertical
        clearance in their sockets (at least half the clearance).
    """

    thickness: float = 4.0
    pocket_depth: float = 0.6
    clearance: float = 0.4
    margin: float = 6.0
    chamfer: float = 0.6
    mounting: Mounting = Mounting.ADHESIVE
    magnet: MagnetSize = MagnetSize(8.0, 2.0)
    as_printed_pitch: float | None = None
    label: bool = True
    label_depth: float = 0.4
    window_thickness: float | None = None
    layer_height: float = 0.2

    def __post_init__(self) -> None:
        positive = {
            "thickness": self.thickness,
            "pocket_depth": self.pocket_depth,
            "margin": self.margin,
            "label_depth": self.label_depth,
            "layer_height": self.layer_height,
        }
        if self.as_printed_pitch is not None:
            positive["as_printed_pitch"] = self.as_printed_pitch
        if self.window_thickness is not None:
            positive["window_thickness"] = self.window_thickness
        for name, value in positive.items():
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(name, f"{name.replace('_', ' ')} must be a positive length, got {value!r} mm")
        for name, value in (("clearance", self.clearance), ("chamfer", self.chamfer)):
            if not math.isfinite(value) or value < 0:
                raise ParameterError(name, f"{name} must be zero or a positive length, got {value!r} mm")
        low, high = LAYER_HEIGHT_RANGE_MM
        if not low <= self.layer_height <= high:
            raise ParameterError("layer_height", f"layer height {self.layer_height:g} mm is outside {low:g}–{high:g} mm")
        if self.thickness - self.pocket_depth < MIN_FLOOR_MM - 1e-9:
            raise ParameterError(
                "thickness",
                f"thickness {self.thickness:g} mm leaves {self.thickness - self.pocket_depth:.3g} mm under the "
                f"{self.pocket_depth:g} mm pockets; at least {MIN_FLOOR_MM:g} mm of floor is needed",
            )
        if self.label and self.label_depth > self.thickness - self.pocket_depth - MIN_FLOOR_MM + 1e-9:
            raise ParameterError(
                "label_depth", f"label depth {self.label_depth:g} mm is too deep for a {self.thickness:g} mm plate"
            )
        if self.margin < 2 * self.chamfer + 1.0:
            raise ParameterError(
                "margin",
                f"margin {self.margin:g} mm is too small for a {self.chamfer:g} mm chamfer (need ≥ {2 * self.chamfer + 1.0:g} mm)",
            )
        if self.chamfer >= self.thickness - self.pocket_depth:
            raise ParameterError(
                "chamfer", f"chamfer {self.chamfer:g} mm must be smaller than the plate's floor under the pockets"
            )

    @classmethod
    def for_material(cls, material: str | Material, *, layer_height: float = 0.2, **overrides) -> HousingOptions:
        """Options whose pocket depth and clearance follow a sheeting preset and the layer height.

        ``overrides`` (any other field, or an explicit ``pocket_depth``/``clearance``) win.

        Raises
        ------
        ParameterError
            For an unknown material or a bad option.
        """
        from glintdesign.materials import material as find_material
        from glintdesign.materials import pocket_clearance, pocket_depth

        sheeting = find_material(material) if isinstance(material, str) else material
        derived = {"pocket_depth": pocket_depth(sheeting, layer_height), "clearance": pocket_clearance(sheeting)}
        return cls(**{**derived, **overrides, "layer_height": layer_height})

    def pocket_diameter(self, patch_diameter: float) -> float:
        """The pocket for a patch: its diameter plus the clearance."""
        return patch_diameter + self.clearance

    @property
    def z_clearance(self) -> float:
        """Vertical clearance of a tile's alignment pin in its socket, mm (see :data:`Z_CLEARANCE_LAYERS`)."""
        return round(max(self.clearance / 2.0, Z_CLEARANCE_LAYERS * self.layer_height), 9)
