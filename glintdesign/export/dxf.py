"""DXF writer (ezdxf): one R2000 drawing per page, millimetres, cut circles on a ``CUT`` layer.

R2000 stores the drawing units (``$INSUNITS = 4``, mm; R12 cannot), which Silhouette Studio and
CAD programs read. Layers: ``CUT`` (ACI 1, red) holds exactly one ``CIRCLE`` per cut patch;
``DRAW`` (ACI 3, green) what the cutter draws (Silhouette "Sketch": labels, registration
crosses of a tiled cut); ``GUIDE`` (ACI 5, blue) and ``INK`` (ACI 7) hold lines, outlines,
polylines and ``TEXT`` entities in the bundled font's size. Named layers of the page model get
layers of their own: the placement jig's ``ANCHOR`` (ACI 30, orange) and ``EMPTY`` cells (ACI 8,
grey), print-then-cut ``REGMARK`` marks (ACI 7). Each marker of a sheet is a DXF ``GROUP``
named after it. Coordinates are page mm with the origin at the page's lower-left corner. Fills
have no DXF equivalent and are left out.
"""

from __future__ import annotations

import io

from glintdesign.export.glyphs import text_left
from glintdesign.export.pages import Circle, Document, Element, Line, Op, Page, Polygon
from glintdesign.export.writers import RenderOptions

SUFFIX = ".dxf"
LAYERS = {Op.CUT: ("CUT", 1), Op.DRAW: ("DRAW", 3), Op.GUIDE: ("GUIDE", 5), Op.INK: ("INK", 7)}
#: Colours (ACI) of the page model's named layers; any other named layer takes its operation's colour.
NAMED_LAYERS = {"ANCHOR": 30, "EMPTY": 8, "REGMARK": 7}


def render(document: Document, options: RenderOptions) -> tuple[bytes, ...]:
    """One DXF file per page of ``document``."""
    del options  # no DXF-specific options: units are always mm, cut paths always circles
    return tuple(page_dxf(page, document.title) for page in document.pages)


def page_dxf(page: Page, title: str) -> bytes:
    """The DXF file of one page, encoded as the drawing declares.

    R2000 declares ``$DWGCODEPAGE = ANSI_1252``; readers decode the file in that code page, so
    it is encoded with ezdxf's :meth:`~ezdxf.document.Drawing.encode`, which writes characters
    outside cp1252 (``−``) as ``\\U+2212`` escapes instead of UTF-8 bytes that read back garbled.
    """
    import ezdxf
    from ezdxf import units

    doc = ezdxf.new("R2000", setup=False)
    doc.units = units.MM
    doc.header["$MEASUREMENT"] = 1
    doc.header["$EXTMIN"] = (0.0, 0.0, 0.0)
    doc.header["$EXTMAX"] = (page.width, page.height, 0.0)
    doc.ezdxf_metadata()["TITLE"] = title
    if page.label:
        doc.ezdxf_metadata()["PAGE"] = page.label
    for name, colour in LAYERS.values():
        doc.layers.add(name, color=colour)
    for element in page.elements:
        if element.layer is not None and element.layer not in doc.layers:
            doc.layers.add(element.layer, color=NAMED_LAYERS.get(element.layer, LAYERS[element.op][1]))
    space = doc.modelspace()
    members: dict[str, list] = {group.key: [] for group in page.groups}
    for element in page.elements:
        entity = _add(space, element)
        if entity is not None and element.group in members:
            members[element.group].append(entity)
    for group in page.groups:
        doc.groups.new(f"MARKER-{group.key}", description=group.label).extend(members[group.key])
    stream = io.StringIO()
    doc.write(stream)
    return doc.encode(stream.getvalue())


def _add(space, element: Element):
    """Add one element to ``space``; returns its entity (``None`` for a fill without an outline)."""
    layer = {"layer": element.layer or LAYERS[element.op][0]}
    if isinstance(element, Circle):
        return space.add_circle((element.x, element.y), element.r, dxfattribs=layer) if element.stroke else None
    if isinstance(element, Line):
        return space.add_line((element.x0, element.y0), (element.x1, element.y1), dxfattribs=layer)
    if isinstance(element, Polygon):
        return space.add_lwpolyline(element.points, close=True, dxfattribs=layer)
    return space.add_text(
        element.text, height=element.size * 0.73, dxfattribs={**layer, "insert": (text_left(element), element.y)}
    )
