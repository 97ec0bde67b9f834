"""What a housing is made of: the user's printing parameters, validated once.

A housing is designed from a :class:`~glintmarkers.layout.MarkerLayout` and one
:class:`HousingOptions`. Lengths are millimetres. The defaults follow the printability rules of
``docs/housing.md``: FDM holes print 0.1–0.2 mm small, so a pocket is the patch diameter plus
0.4 mm; retroreflective sheeting is ≈ 0.41–0.43 mm thick, so pockets are 0.6 mm deep.

Examples
--------
>>> HousingOptions().pocket_depth
0.6
>>> HousingOptions(mounting=Mounting.MAGNETS, magnet=MagnetSize(10.0, 2.0)).magnet.diameter
10.0
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from glintmarkers.errors import UsageError

#: Thinnest wall or floor that prints solid: three 0.2 mm layers / three 0.4 mm perimeters.
MIN_FLOOR_MM = 0.6
MIN_WALL_MM = 1.2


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
                raise UsageError(f"{label} must be a positive length, got {value!r} mm")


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

    def __post_init__(self) -> None:
        positive = {
            "--thickness": self.thickness,
            "--pocket-depth": self.pocket_depth,
            "--margin": self.margin,
            "label depth": self.label_depth,
        }
        if self.as_printed_pitch is not None:
            positive["--as-printed-pitch"] = self.as_printed_pitch
        if self.window_thickness is not None:
            positive["--window"] = self.window_thickness
        for label, value in positive.items():
            if not math.isfinite(value) or value <= 0:
                raise UsageError(f"{label} must be a positive length, got {value!r} mm")
        for label, value in (("--clearance", self.clearance), ("chamfer", self.chamfer)):
            if not math.isfinite(value) or value < 0:
                raise UsageError(f"{label} must be zero or a positive length, got {value!r} mm")
        if self.thickness - self.pocket_depth < MIN_FLOOR_MM - 1e-9:
            raise UsageError(
                f"--thickness {self.thickness:g} mm leaves {self.thickness - self.pocket_depth:.3g} mm under the "
                f"{self.pocket_depth:g} mm pockets; at least {MIN_FLOOR_MM:g} mm of floor is needed"
            )
        if self.label and self.label_depth > self.thickness - self.pocket_depth - MIN_FLOOR_MM + 1e-9:
            raise UsageError(f"label depth {self.label_depth:g} mm is too deep for a {self.thickness:g} mm plate")
        if self.margin < 2 * self.chamfer + 1.0:
            raise UsageError(
                f"--margin {self.margin:g} mm is too small for a {self.chamfer:g} mm chamfer (need ≥ {2 * self.chamfer + 1.0:g} mm)"
            )
        if self.chamfer >= self.thickness - self.pocket_depth:
            raise UsageError(f"chamfer {self.chamfer:g} mm must be smaller than the plate's floor under the pockets")

    def pocket_diameter(self, patch_diameter: float) -> float:
        """The pocket for a patch: its diameter plus the clearance."""
        return patch_diameter + self.clearance
