"""Encode housing parts as STL, 3MF and STEP bytes (imports build123d).

Each part is tessellated once, by OpenCASCADE's STL writer, at a chord tolerance of 0.005 mm
(a 24 mm puck's volume then differs from the B-rep by < 0.05 %, its bounds by < 0.005 mm). The
3MF is written from that same mesh (vertices merged, so it is an indexed manifold as the 3MF core
specification requires); STEP carries the exact B-rep. Everything is encoded in memory; the
command writes the files only once every part of every housing is encoded.

Examples
--------
>>> parse_formats("stl,3mf")
(<MeshFormat.STL: 'stl'>, <MeshFormat.THREEMF: '3mf'>)
"""

from __future__ import annotations

import enum
import io
import tempfile
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from glintdesign.errors import ParameterError

#: Chord and angular tolerance of the tessellation (mm, radians).
LINEAR_TOLERANCE_MM = 0.005
ANGULAR_TOLERANCE_RAD = 0.1
#: STEP files carry a header timestamp; a fixed one makes them reproducible.
STEP_TIMESTAMP = "2000-01-01T00:00:00"


class MeshFormat(enum.Enum):
    """An output format; the value is the file extension."""

    STL = "stl"
    THREEMF = "3mf"
    STEP = "step"


def parse_formats(text: str) -> tuple[MeshFormat, ...]:
    """Read ``stl,3mf,step`` (any order, no repeats) into formats."""
    known = {f.value: f for f in MeshFormat}
    names = [name.strip().lower() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in known]
    if not names or unknown:
        raise ParameterError("format", f"formats are a comma-separated list of {', '.join(known)}; got {text!r}")
    return tuple(dict.fromkeys(known[name] for name in names))


def encode_part(solid: Any, formats: Sequence[MeshFormat], title: str) -> dict[MeshFormat, bytes]:
    """The bytes of ``solid`` in each of ``formats``."""
    out: dict[MeshFormat, bytes] = {}
    if MeshFormat.STL in formats or MeshFormat.THREEMF in formats:
        stl = stl_bytes(solid)
        if MeshFormat.STL in formats:
            out[MeshFormat.STL] = stl
        if MeshFormat.THREEMF in formats:
            vertices, faces = indexed_mesh(stl)
            out[MeshFormat.THREEMF] = threemf_bytes(vertices, faces, title)
    if MeshFormat.STEP in formats:
        out[MeshFormat.STEP] = step_bytes(solid)
    return out


def stl_bytes(solid: Any) -> bytes:
    """A binary STL of ``solid`` tessellated at :data:`LINEAR_TOLERANCE_MM`."""
    import build123d as bd

    with tempfile.TemporaryDirectory(prefix="glint-housing-") as folder:
        path = Path(folder) / "part.stl"
        bd.export_stl(solid, str(path), tolerance=LINEAR_TOLERANCE_MM, angular_tolerance=ANGULAR_TOLERANCE_RAD)
        return path.read_bytes()


def step_bytes(solid: Any) -> bytes:
    """An AP214 STEP file of the exact B-rep (millimetres)."""
    import build123d as bd

    buffer = io.BytesIO()
    bd.export_step(solid, buffer, timestamp=STEP_TIMESTAMP)
    return buffer.getvalue()


def indexed_mesh(stl: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and triangles (m, 3) of a binary STL, identical corners merged.

    OpenCASCADE shares each edge's discretisation between the two faces that meet there, so
    coincident corners are bit-identical and exact merging yields a closed manifold.
    """
    count = int(np.frombuffer(stl, dtype="<u4", count=1, offset=80)[0])
    record = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attr", "<u2")])
    corners = np.frombuffer(stl, dtype=record, count=count, offset=84)["corners"].reshape(-1, 3)
    vertices, inverse = np.unique(corners, axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3)
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    return vertices.astype(np.float64), faces[keep]


_CONTENT_TYPES = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">'
    '<Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>'
    '<Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/>'
    "</Types>\n"
)
_RELS = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">'
    '<Relationship Target="/3D/3dmodel.model" Id="rel0" '
    'Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/>'
    "</Relationships>\n"
)


def threemf_bytes(vertices: np.ndarray, faces: np.ndarray, title: str) -> bytes:
    """A 3MF package (core specification, millimetres) holding one mesh object."""
    from xml.sax.saxutils import quoteattr

    vertex_xml = "".join(f'<vertex x="{x:.9g}" y="{y:.9g}" z="{z:.9g}"/>' for x, y, z in vertices.tolist())
    triangle_xml = "".join(f'<triangle v1="{a}" v2="{b}" v3="{c}"/>' for a, b, c in faces.tolist())
    model = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<model unit="millimeter" xml:lang="en-US" xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02">'
        f'<metadata name="Title">{_escape(title)}</metadata>'
        f'<resources><object id="1" type="model" name={quoteattr(title)}><mesh>'
        f"<vertices>{vertex_xml}</vertices><triangles>{triangle_xml}</triangles>"
        '</mesh></object></resources><build><item objectid="1"/></build></model>\n'
    )
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as package:
        for name, text in (("[Content_Types].xml", _CONTENT_TYPES), ("_rels/.rels", _RELS), ("3D/3dmodel.model", model)):
            info = zipfile.ZipInfo(name, date_time=(2000, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            package.writestr(info, text)
    return buffer.getvalue()


def _escape(text: str) -> str:
    from xml.sax.saxutils import escape

    return escape(text)
