"""How fabrication outputs name a marker: file stems, printed labels and report references.

Templates, sticker sheets, housings and check reports all name a marker the same way: by its
library ID, or by its code when the layout has no ID (a single layout file that was never added
to a library), followed by its name.

Examples
--------
>>> from glintmarkers.layout import MarkerLayout
>>> lamp = MarkerLayout(grid=3, pitch=75.0, patch_diameter=12.0, anchor_diameter=20.0, code=10, name="lamp", id=3)
>>> marker_stem(lamp), marker_label(lamp), marker_ref(lamp)
('marker-03-lamp', 'ID 3 lamp', 'id 3')
>>> loose = lamp.with_id(None)
>>> marker_stem(loose), marker_label(loose), marker_ref(loose)
('marker-code10-lamp', 'code 10 lamp', 'code 10')
"""

from __future__ import annotations

import re

from glintmarkers.layout import MarkerLayout


def marker_stem(layout: MarkerLayout) -> str:
    """The file stem of a marker's outputs: ``marker-03-lamp`` (ID, then the name made file-safe).

    A layout without an ID is named by its code: ``marker-code10-lamp``.
    """
    ident = f"marker-{layout.id:02d}" if layout.id is not None else f"marker-code{layout.code}"
    slug = re.sub(r"[^A-Za-z0-9._-]+", "-", layout.name).strip("-.")
    return f"{ident}-{slug}" if slug else ident


def marker_label(layout: MarkerLayout) -> str:
    """``"ID 3 lamp"`` (``"code 10 lamp"`` without an ID): the name printed on templates, sheets and plates.

    Characters the bundled Vera font lacks become ``?``, so the label drawn is the label measured.
    """
    from glintdesign.export.glyphs import printable

    ident = f"ID {layout.id}" if layout.id is not None else f"code {layout.code}"
    return printable(f"{ident} {layout.name}".strip())


def marker_ref(layout: MarkerLayout) -> str:
    """``"id 3"`` (``"code 10"`` without an ID): how a check report points at one marker."""
    return f"id {layout.id}" if layout.id is not None else f"code {layout.code}"
