"""Retroreflective sheeting presets: what a material's thickness means for pockets, cuts and checks.

A :class:`Material` names a sheeting a maker buys and the numbers fabrication needs from it:

* its **thickness** (sheeting and adhesive, without the liner) sets the housing's pocket depth:
  the thickness plus :data:`FLUSH_ALLOWANCE_MM`, rounded up to whole layers of the print
  (:func:`pocket_depth`), so the patch sits flush or less than one layer below the rim. A
  0.6 mm pocket suits 0.42 mm Diamond Grade but leaves a 0.1 mm glass-bead film 0.5 mm deep,
  where the pocket wall shadows part of the patch at oblique angles (:func:`shadowed_fraction`);
* its **edge allowance** (how much larger than designed a cut patch can come out) adds to the
  FDM allowance in the pocket **clearance**;
* its **kerf** is the default cut compensation (drag knives: 0; measure yours with the kerf test
  page, ``glint-design kerf-test``);
* its **sheeting** names the photometry class the design checks use
  (:data:`glintmarkers.photometry.SHEETINGS`).

The table and its sources are in ``docs/fabrication.md``. Thicknesses are typical values: measure
your roll with calipers and pass the pocket depth yourself when it differs.

Examples
--------
>>> material("3m-983").sheeting
'diamond-grade'
>>> pocket_depth(material("3m-983"), layer_height=0.2), pocket_depth(material("3m-7610"), layer_height=0.2)
(0.6, 0.2)
>>> round(pocket_clearance(material("3m-7610")), 3)
0.3
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from glintdesign.errors import ParameterError

#: A patch should sit at most this far proud of its pocket's rim: the depth is at least thickness + this.
FLUSH_ALLOWANCE_MM = 0.05
#: FDM holes print 0.1–0.2 mm small: the pocket clearance before the material's edge allowance.
FDM_HOLE_ALLOWANCE_MM = 0.2


@dataclass(frozen=True)
class Material:
    """A retroreflective sheeting preset (lengths in mm).

    Attributes
    ----------
    key : str
        The name ``--material`` takes.
    name : str
        The product, as sold.
    construction : str
        Prismatic (cube-corner), enclosed or exposed glass beads.
    thickness : float
        Sheeting and adhesive without the liner (typical; measure your roll).
    edge_allowance : float
        How much larger than designed a cut patch can come out (thick prismatic sheeting flares
        at a drag knife's cut); added to the FDM allowance in the pocket clearance.
    kerf : float
        Default cut compensation for this sheeting on a vinyl cutter (a drag knife: 0).
    note : str
        What to know when cutting it.
    """

    key: str
    name: str
    construction: str
    thickness: float
    edge_allowance: float
    kerf: float
    note: str

    @property
    def sheeting(self) -> str:
        """The photometry class of :data:`glintmarkers.photometry.SHEETINGS` the checks use
        (mapped in :data:`glintmarkers.photometry.MATERIAL_SHEETINGS`)."""
        from glintmarkers.photometry import MATERIAL_SHEETINGS

        return MATERIAL_SHEETINGS[self.key]


MATERIALS: dict[str, Material] = {
    m.key: m
    for m in (
        Material(
            "3m-983",
            "3M Diamond Grade 983 (conspicuity)",
            "wide-angle prismatic",
            0.42,
            0.2,
            0.0,
            "the recommended class at the 0.3–0.9° observation angles of glasses; check the SDS before any laser",
        ),
        Material(
            "3m-7610",
            "3M Scotchlite 7610 High Gain",
            "exposed glass beads",
            0.10,
            0.1,
            0.0,
            "exposed beads need air in front: no window or cover over it",
        ),
        Material(
            "oralite-5900",
            "ORAFOL ORALITE 5900",
            "microprismatic",
            0.30,
            0.2,
            0.0,
            "flexible prismatic film; check the SDS before any laser",
        ),
        Material(
            "glass-bead",
            "generic glass-bead reflective tape",
            "enclosed glass beads",
            0.15,
            0.1,
            0.0,
            "many are PVC-based: never laser-cut them",
        ),
    )
}


def material(key: str) -> Material:
    """The preset named ``key`` (case-insensitive).

    Raises
    ------
    ParameterError
        For an unknown name, listing the known ones.
    """
    found = MATERIALS.get(key.strip().lower())
    if found is None:
        raise ParameterError("material", f"unknown material {key!r} (known: {', '.join(MATERIALS)})")
    return found


def pocket_depth(sheeting: Material, layer_height: float) -> float:
    """The pocket depth for ``sheeting``: thickness + :data:`FLUSH_ALLOWANCE_MM`, in whole layers (mm)."""
    layers = math.ceil((sheeting.thickness + FLUSH_ALLOWANCE_MM) / layer_height - 1e-9)
    return round(max(layers, 1) * layer_height, 6)


def pocket_clearance(sheeting: Material) -> float:
    """The pocket clearance for ``sheeting``: FDM hole allowance + the sheeting's edge allowance (mm)."""
    return round(FDM_HOLE_ALLOWANCE_MM + sheeting.edge_allowance, 9)


def shadowed_fraction(patch_diameter: float, pocket_diameter: float, recess: float, angle_deg: float) -> float:
    """The fraction of a patch, centred in its pocket and ``recess`` below the rim, that the rim hides
    when seen ``angle_deg`` off the normal (the visible part is the patch's overlap with the
    opening's outline projected down onto it)."""
    shift = max(recess, 0.0) * math.tan(math.radians(angle_deg))
    r, opening = patch_diameter / 2, pocket_diameter / 2
    return 1.0 - _circle_overlap(r, opening, shift) / (math.pi * r * r)


def _circle_overlap(r1: float, r2: float, d: float) -> float:
    """The area shared by two circles of radii ``r1``, ``r2`` whose centres are ``d`` apart."""
    if d >= r1 + r2:
        return 0.0
    if d <= abs(r1 - r2):
        return math.pi * min(r1, r2) ** 2
    a1 = r1 * r1 * math.acos((d * d + r1 * r1 - r2 * r2) / (2 * d * r1))
    a2 = r2 * r2 * math.acos((d * d + r2 * r2 - r1 * r1) / (2 * d * r2))
    return a1 + a2 - 0.5 * math.sqrt((-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2))
