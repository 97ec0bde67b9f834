"""``glint-design check``: will this marker be read, and how far can its IDs and poses be trusted?

:func:`run_checks` runs every check on a layout or library and returns a
:class:`~glintdesign.checks.report.CheckReport` (pass / warn / fail per check with its numbers,
as Markdown or JSON). One module per check family:

``code_distance``  minimum Hamming distance, confusable pairs, effect of one missed/extra glint;
``geometry``       gaps between patches, codes whose dots are symmetric without the anchor;
``anchor``         brightness ratio of the orientation anchor to the corners;
``resolvability``  smallest glint separation and glint SNR at the far distance over the sweep;
``pose``           Cramér–Rao bounds of yaw/pitch/roll/distance and the IPPE flip fraction;
``farthest``       the farthest distance at which every range check passes.

Examples
--------
>>> from glintmarkers.bundled import open_library
>>> report = run_checks(open_library("paper-3x3"), CheckSettings(ippe_trials=5))
>>> report.result("code-distance").status.value
'warn'
"""

from __future__ import annotations

from collections.abc import Callable

from glintdesign.checks.anchor import check_anchor
from glintdesign.checks.code_distance import check_code_distance
from glintdesign.checks.farthest import farthest_passing_distance
from glintdesign.checks.geometry import check_geometry
from glintdesign.checks.glints import GlintModel
from glintdesign.checks.pose import check_pose
from glintdesign.checks.report import CheckReport, CheckResult, Status
from glintdesign.checks.resolvability import check_resolvability
from glintdesign.checks.settings import CheckSettings
from glintdesign.selection import Markers
from glintmarkers.errors import GlintError
from glintmarkers.library import LayoutLibrary

__all__ = ["CheckReport", "CheckResult", "CheckSettings", "Status", "run_checks"]


def run_checks(
    library: LayoutLibrary | Markers,
    settings: CheckSettings | None = None,
    *,
    subject: str = "",
    progress: Callable[[int, int, str], None] | None = None,
) -> CheckReport:
    """Run every check on ``library``: a library, or the layouts of a command's input (:class:`Markers`).

    ``progress(done, total, what)`` is called after each check (a large library takes seconds).

    Raises
    ------
    GlintError
        When there is no layout to check (an empty library would pass every range check).
    """
    if not len(library):
        raise GlintError(f"{subject or library.name or '(unnamed)'}: the library has no layouts")
    settings = settings or CheckSettings()
    model = GlintModel(settings)
    steps = (
        ("code distance", lambda: check_code_distance(library)),
        ("geometry", lambda: check_geometry(library)),
        ("anchor", lambda: check_anchor(library, settings, model)),
        ("resolvability", lambda: check_resolvability(library, settings, model)),
        ("pose", lambda: check_pose(library, settings)),
        ("farthest distance", lambda: farthest_passing_distance(library, settings, model)),
    )
    outcomes = []
    for done, (what, step) in enumerate(steps, start=1):
        outcomes.append(step())
        if progress is not None:
            progress(done, len(steps), what)
    return CheckReport(
        subject=subject or library.name or "(unnamed)",
        results=tuple(outcomes[:-1]),
        farthest_pass_m=outcomes[-1],
        settings=settings.describe(),
    )
