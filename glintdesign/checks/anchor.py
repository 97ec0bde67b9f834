"""Anchor distinctness: is the orientation anchor's glint clearly the brightest corner?"""

from __future__ import annotations

import numpy as np

from glintdesign.checks.glints import GlintModel, describe_geometry, geometries
from glintdesign.checks.report import CheckResult, Status
from glintdesign.checks.settings import CheckSettings
from glintmarkers.layout import PatchRole
from glintmarkers.library import LayoutLibrary

CHECK = "anchor"
TITLE = "Anchor distinctness"


def check_anchor(library: LayoutLibrary, settings: CheckSettings, model: GlintModel) -> CheckResult:
    """Predicted brightness ratio of the anchor's glint to the brightest corner's, at near and far.

    The verdict uses the marker facing the eye, where the ratio of integrated glint signals is the
    area ratio times the ratio of the sheeting's retroreflection at each patch's observation and
    entrance angles: warn below ``settings.anchor_ratio_warn``. The worst orientation of the sweep
    is reported too: turned markers bring one corner nearer, and at short range a near corner
    can rival the anchor.
    """
    numbers, details, statuses = {}, [], []
    for layouts in geometries(library).values():
        layout = layouts[0]
        name = describe_geometry(layout)
        patches = [p for p in layout.patches() if p.role in (PatchRole.ANCHOR, PatchRole.CORNER)]
        anchor = next(i for i, p in enumerate(patches) if p.role is PatchRole.ANCHOR)
        corners = [i for i, p in enumerate(patches) if p.role is PatchRole.CORNER]
        orientations = np.vstack([np.zeros((1, 3)), settings.orientations()])
        per_distance = {}
        for distance in (settings.near_m, settings.far_m):
            images = model.images(patches, orientations, distance)
            ratio = images.signal_dn_px2[:, anchor] / images.signal_dn_px2[:, corners].max(axis=1)
            saturated = (images.peak_dn[:, anchor] > settings.headroom_dn) & (
                images.peak_dn[:, corners].min(axis=1) > settings.headroom_dn
            )
            worst = int(np.argmin(ratio[1:])) + 1
            per_distance[f"{distance:g} m"] = {
                "facing_ratio": round(float(ratio[0]), 3),
                "worst_ratio": round(float(ratio[worst]), 3),
                "worst_orientation_yaw_pitch_deg": [float(orientations[worst, 0]), float(orientations[worst, 1])],
                "both_saturated_fraction": round(float(saturated[1:].mean()), 3),
            }
            if ratio[worst] < settings.anchor_ratio_warn:
                details.append(
                    f"{name}: at {distance:g} m, turned to yaw {orientations[worst, 0]:+.0f}°, pitch "
                    f"{orientations[worst, 1]:+.0f}°, the nearest corner comes within {ratio[worst]:.2f}× of the anchor"
                )
            if saturated[1:].any():
                details.append(
                    f"{name}: at {distance:g} m anchor and corners saturate in {saturated[1:].mean():.0%} of "
                    f"orientations; there the anchor stands out by its larger (bloomed) glint, not its peak level"
                )
        facing = min(v["facing_ratio"] for v in per_distance.values())
        status = Status.PASS if facing >= settings.anchor_ratio_warn else Status.WARN
        if status is Status.WARN:
            details.append(
                f"{name}: anchor only {facing:.2f}× brighter than a corner when facing the eye (below "
                f"{settings.anchor_ratio_warn:g}); enlarge it to ≥ {layout.patch_diameter * np.sqrt(settings.anchor_ratio_warn):.1f} mm "
                f"or cut it from brighter sheeting"
            )
        statuses.append(status)
        area_ratio = (layout.anchor_diameter / layout.patch_diameter) ** 2
        numbers[name] = {"area_ratio": round(area_ratio, 3), "sheeting": settings.sheeting, **per_distance}
    summary = "; ".join(
        f"{key}: anchor {min(v['facing_ratio'] for k, v in value.items() if k.endswith(' m')):.2f}× as bright as a corner "
        f"facing the eye (area ratio {value['area_ratio']:.2f}), {min(v['worst_ratio'] for k, v in value.items() if k.endswith(' m')):.2f}× "
        f"at the worst orientation"
        for key, value in numbers.items()
    )
    return CheckResult(CHECK, TITLE, Status.worst(statuses), summary, numbers, tuple(details))
