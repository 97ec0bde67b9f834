"""The debossed label as polygons: Vera glyph outlines, flattened and fitted into their box.

Glyph outlines come from the bundled Vera font through :func:`glintdesign.export.glyphs.outlines`
(the same outlines the SVG templates draw), so nothing depends on system fonts. They are
flattened to polygons (each Bézier segment split in :data:`CURVE_STEPS` chords) because a
boolean cut of planar faces is faster than of the font's B-spline surfaces (the board's label:
1.3 s → 0.8 s CPU here). Three chords keep the error under 0.07 mm on an 8 mm label (a quarter
circle of a 2 mm bowl), well below a 0.4 mm nozzle; each chord more costs ≈ 0.18 s.

Examples
--------
>>> from glintdesign.housing.geometry import Label
>>> shapes = label_shapes(Label("ID 3", 0.0, 0.0, 40.0, 8.0))
>>> len(shapes)  # I, D, 3: "D" has a counter, the space has no outline
3
>>> sorted(len(holes) for _, holes in shapes)
[0, 0, 1]
"""

from __future__ import annotations

import numpy as np

from glintdesign.export.glyphs import flatten_contour, outlines
from glintdesign.export.pages import Text
from glintdesign.housing.geometry import Label

#: Line segments per Bézier segment of a glyph outline.
CURVE_STEPS = 3

#: A filled region: its outer boundary (n, 2) and its holes, counter-clockwise/any orientation.
Shape = tuple[np.ndarray, tuple[np.ndarray, ...]]


def label_shapes(label: Label) -> tuple[Shape, ...]:
    """The glyph regions of ``label`` scaled to fit its box (never enlarged past its height) and centred on it."""
    polygons = [flatten_contour(contour, CURVE_STEPS) for contour in outlines(Text(0.0, 0.0, label.text, label.max_height))]
    if not polygons:
        return ()
    points = np.concatenate(polygons)
    lo, hi = points.min(axis=0), points.max(axis=0)
    width, height = hi - lo
    scale = min(1.0, label.max_width / width, label.max_height / height)
    centre = (lo + hi) / 2.0
    target = np.array([label.x, label.y])
    polygons = [(p - centre) * scale + target for p in polygons]
    return _regions(polygons)


def shapes_area(shapes: tuple[Shape, ...]) -> float:
    """Total filled area of ``shapes`` (mm²)."""
    return sum(abs(_signed_area(outer)) - sum(abs(_signed_area(h)) for h in holes) for outer, holes in shapes)


def _regions(polygons: list[np.ndarray]) -> tuple[Shape, ...]:
    """Group contours into filled regions by nesting depth (even: outer boundary, odd: hole)."""
    order = sorted(range(len(polygons)), key=lambda i: -abs(_signed_area(polygons[i])))
    outers: list[tuple[np.ndarray, list[np.ndarray]]] = []
    for rank, i in enumerate(order):
        polygon = polygons[i]
        containers = [j for j in order[:rank] if _contains(polygons[j], polygon[0])]
        if len(containers) % 2 == 0:
            outers.append((polygon, []))
        else:
            parent = polygons[containers[-1]]  # the smallest container: its direct parent
            next(holes for outer, holes in outers if outer is parent).append(polygon)
    return tuple((outer, tuple(holes)) for outer, holes in outers)


def _signed_area(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _contains(polygon: np.ndarray, point: np.ndarray) -> bool:
    """Even-odd point-in-polygon test."""
    x, y = point
    xs, ys = polygon[:, 0], polygon[:, 1]
    xj, yj = np.roll(xs, 1), np.roll(ys, 1)
    crosses = (ys > y) != (yj > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = (xj - xs) * (y - ys) / (yj - ys) + xs
    return bool(np.count_nonzero(crosses & (x < x_cross)) % 2)
