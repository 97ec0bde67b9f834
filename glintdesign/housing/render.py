"""A small shaded orthographic preview of a triangle mesh (numpy + OpenCV, no GPU, no display).

Triangles are rotated into a view from the front and above, culled when facing away, shaded
with a Lambert term and painted far to near (painter's algorithm) into a supersampled canvas that
is then reduced with area averaging for smooth edges. That is enough for flat plates and pucks,
whose surfaces never interpenetrate; it is a preview, not a renderer.

Examples
--------
>>> import numpy as np
>>> v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
>>> f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
>>> render(v, f, size=(64, 48)).shape
(48, 64, 3)
"""

from __future__ import annotations

import math

import cv2
import numpy as np

#: Colours (RGB): printed plastic, retroreflective sheeting in the pockets, background.
PLASTIC_RGB = (62, 104, 168)
SHEETING_RGB = (215, 218, 222)
BACKGROUND_RGB = (255, 255, 255)
_SUPERSAMPLE = 3
_SHIFT = 4  # fixed-point bits for sub-pixel polygon corners


def render(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    size: tuple[int, int] = (1200, 800),
    elevation_deg: float = 50.0,
    azimuth_deg: float = -25.0,
    highlight_z: float | None = None,
) -> np.ndarray:
    """Render a mesh to an RGB image of ``size`` (width, height).

    Parameters
    ----------
    vertices, faces : ndarray
        The mesh, outward-wound triangles (as the exporters write them).
    elevation_deg, azimuth_deg : float
        View direction: 90° elevation looks straight down on the top face; azimuth turns the
        part about z first.
    highlight_z : float or None
        Faces lying flat at this height and facing up (the pocket floors) are drawn in the
        sheeting colour, showing where the patches go.
    """
    width, height = size
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    view = _view_rotation(elevation_deg, azimuth_deg)
    p = v @ view.T
    tri = p[f]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    lengths = np.linalg.norm(normals, axis=1)
    visible = (normals[:, 2] > 0) & (lengths > 0)
    normals = normals[visible] / lengths[visible, None]
    light = np.array([-0.35, 0.55, 0.76])
    light /= np.linalg.norm(light)
    shade = 0.3 + 0.7 * np.clip(normals @ light, 0.0, 1.0)
    colours = np.tile(np.array(PLASTIC_RGB, float), (len(shade), 1))
    if highlight_z is not None:
        world = v[f[visible]]
        flat_up = np.all(np.abs(world[:, :, 2] - highlight_z) < 1e-3, axis=1)
        colours[flat_up] = SHEETING_RGB
    colours = np.clip(colours * shade[:, None], 0, 255)
    tri = tri[visible]
    order = np.argsort(tri[:, :, 2].mean(axis=1))
    canvas = _paint(tri[order], colours[order], width * _SUPERSAMPLE, height * _SUPERSAMPLE, p)
    return cv2.resize(canvas, (width, height), interpolation=cv2.INTER_AREA)


def render_png(vertices: np.ndarray, faces: np.ndarray, **kwargs) -> bytes:
    """:func:`render` encoded as PNG bytes."""
    image = render(vertices, faces, **kwargs)
    ok, data = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("OpenCV could not encode the preview as PNG")
    return data.tobytes()


def _view_rotation(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Rows: screen right, screen up, toward the viewer (marker frame in, view frame out)."""
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    turn = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, math.sin(e), math.cos(e)], [0.0, -math.cos(e), math.sin(e)]])
    return tilt @ turn


def _paint(tri: np.ndarray, colours: np.ndarray, width: int, height: int, all_points: np.ndarray) -> np.ndarray:
    lo, hi = all_points[:, :2].min(axis=0), all_points[:, :2].max(axis=0)
    pad = 0.06
    scale = min(width / (hi[0] - lo[0]), height / (hi[1] - lo[1])) * (1 - 2 * pad)
    centre = (lo + hi) / 2.0
    px = (tri[:, :, 0] - centre[0]) * scale + width / 2.0
    py = height / 2.0 - (tri[:, :, 1] - centre[1]) * scale
    corners = np.round(np.stack([px, py], axis=-1) * (1 << _SHIFT)).astype(np.int32)
    canvas = np.empty((height, width, 3), np.uint8)
    canvas[:] = BACKGROUND_RGB
    for polygon, colour in zip(corners, colours.astype(np.uint8).tolist()):
        cv2.fillConvexPoly(canvas, polygon, colour, lineType=cv2.LINE_8, shift=_SHIFT)
    return canvas
