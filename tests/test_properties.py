"""Property-based tests (issue 14): any library document either loads or is refused in one line,
a library that loads is readable by the runtime, and the runtime never raises on any frame."""

from __future__ import annotations

import json
import math
import os

import cv2
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from glintmarkers.errors import FormatError
from glintmarkers.formats import check_header, parse_json
from glintmarkers.layout import Corner
from glintmarkers.library import LayoutLibrary
from glintmarkers.pipeline.clusters import cluster_glints
from glintmarkers.pipeline.detector import Detector
from glintmarkers.pipeline.identify import LayoutIndex, identify
from glintmarkers.pipeline.results import Glint

CORNERS = [c.value for c in Corner]
#: Examples per property (``GLINT_FUZZ_SCALE=10`` runs ten times as many, to hunt further).
SCALE = int(os.environ.get("GLINT_FUZZ_SCALE", "1"))


#: Hostile values a field may be replaced by.
HOSTILE = [0, -1.5, 1e12, math.nan, math.inf, "75", True, None, [], {}, 2**70, 3.5]
FIELDS = ["grid", "pitch_mm", "patch_diameter_mm", "anchor_diameter_mm", "code", "anchor_corner", "id", "bits"]


@st.composite
def layout_objects(draw, layout_id: int):
    """A valid layout object (12/20 mm patches at a pitch where they fit, any code of its grid)."""
    grid = draw(st.integers(2, 5))
    return {
        "id": layout_id,
        "grid": grid,
        "pitch_mm": draw(st.floats(25.0, 150.0)),
        "patch_diameter_mm": 12.0,
        "anchor_diameter_mm": 20.0,
        "anchor_corner": draw(st.sampled_from(CORNERS)),
        "code": draw(st.integers(0, (1 << (grid * grid - 4)) - 1)),
    }


@st.composite
def dictionaries(draw, layouts):
    """A dictionary for one grid (top-right anchors) holding that grid's codes and more; its
    declared numbers are usually the true ones, sometimes not."""
    from glintmarkers.dictionary import MarkerDictionary

    grid = draw(st.integers(2, 5))
    own = {o["code"] for o in layouts if o["grid"] == grid and o["anchor_corner"] == "top-right"}
    extra = draw(st.lists(st.integers(0, (1 << (grid * grid - 4)) - 1), max_size=12))
    codes = sorted(own | set(extra)) or [0]
    real = MarkerDictionary(grid=grid, codes=tuple(codes))
    truthful = draw(st.integers(0, 9)) < 7
    return {
        "grid": grid,
        "codes": codes,
        "min_distance": real.min_distance if truthful else draw(st.sampled_from([1, 2, 3, None, 0])),
        "rotation_aware": real.rotation_aware if truthful else draw(st.booleans()),
        "constant_weight": real.constant_weight if truthful else draw(st.sampled_from([2, None, -1])),
    }


@st.composite
def library_documents(draw):
    """Mostly valid libraries; some with a duplicate, a bad field, a lying dictionary, a newer version."""
    count = draw(st.integers(0, 8))
    layouts = [draw(layout_objects(i)) for i in range(count)]
    doc = {"format": "glintmarkers.library", "version": 2, "name": "fuzz", "layouts": layouts}
    if draw(st.integers(0, 9)) < 4:
        doc["dictionaries"] = [draw(dictionaries(layouts))]
    damage = draw(st.integers(0, 9))
    if damage == 0 and layouts:
        entry = draw(st.sampled_from(layouts))
        entry[draw(st.sampled_from(FIELDS))] = draw(st.sampled_from(HOSTILE))
    elif damage == 1 and layouts:
        del draw(st.sampled_from(layouts))[draw(st.sampled_from(FIELDS[:5]))]
    elif damage == 2:
        doc[draw(st.sampled_from(["version", "layouts", "name", "dictionaries", "colour"]))] = draw(st.sampled_from(HOSTILE))
    return doc


def load(doc: dict) -> LayoutLibrary | None:
    """The library, or ``None`` when it is refused (with a one-line error)."""
    try:
        text = json.dumps(doc)
        return LayoutLibrary.from_document(check_header(parse_json(text, path="fuzz.json"), path="fuzz.json"), path="fuzz.json")
    except FormatError as error:
        message = str(error)
        assert message.startswith("fuzz.json: ") and "\n" not in message and "Traceback" not in message
        return None


def synthetic_frame(rng: np.random.Generator, library: LayoutLibrary, shape: tuple[int, int]) -> np.ndarray:
    """A dark pupil with glints of one of the library's markers (turned, scaled, some dropped), plus strays."""
    height, width = shape
    frame = np.full((height, width), int(rng.integers(60, 160)), np.uint8)
    cx, cy = width / 2 + rng.normal(0, width / 10), height / 2 + rng.normal(0, height / 10)
    radius = max(3, int(min(width, height) * rng.uniform(0.15, 0.45)))
    cv2.circle(frame, (int(cx), int(cy)), radius, int(rng.integers(10, 40)), -1)
    if len(library):
        layout = library.layouts[int(rng.integers(len(library)))]
        scale = rng.uniform(0.3, 1.5) * radius / max(layout.span, 1.0)
        angle = rng.uniform(-math.pi, math.pi)
        c, s = math.cos(angle), math.sin(angle)
        for patch in layout.patches():
            if rng.random() < 0.1:
                continue
            x = cx + scale * (c * patch.x - s * patch.y) + rng.normal(0, 0.3)
            y = cy - scale * (s * patch.x + c * patch.y) + rng.normal(0, 0.3)
            cv2.circle(frame, (int(round(x)), int(round(y))), max(1, int(scale * patch.radius)), 255, -1)
    for _ in range(int(rng.integers(0, 3))):
        cv2.circle(frame, (int(rng.integers(width)), int(rng.integers(height))), 1, 255, -1)
    return frame


def frames(rng: np.random.Generator, library: LayoutLibrary):
    """Synthetic eyes and hostile frames: noise, flat, saturated, tiny, 16-bit, colour."""
    yield synthetic_frame(rng, library, (int(rng.integers(60, 200)), int(rng.integers(60, 240))))
    yield rng.integers(0, 256, (int(rng.integers(8, 80)), int(rng.integers(8, 80))), dtype=np.uint8)
    yield np.full((int(rng.integers(1, 40)), int(rng.integers(1, 40))), int(rng.integers(0, 256)), np.uint8)
    yield (synthetic_frame(rng, library, (96, 128)).astype(np.uint16) << 8) | rng.integers(0, 256, (96, 128), dtype=np.uint16)
    yield cv2.cvtColor(synthetic_frame(rng, library, (90, 120)), cv2.COLOR_GRAY2BGR)


@settings(max_examples=40 * SCALE, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=SCALE == 1)
@given(doc=library_documents(), seed=st.integers(0, 2**32 - 1))
def test_a_library_that_loads_is_readable_and_the_runtime_never_raises_on_a_frame(doc, seed):
    library = load(doc)
    if library is None:
        return
    ids = set(library.ids)
    index = LayoutIndex(library)
    assert {f.distance for f in index.families} <= {
        library.dictionary_for((f.grid, f.anchor_corner)).decoding_distance for f in index.families
    }
    detector = Detector(library)
    rng = np.random.default_rng(seed)
    for number, frame in enumerate(frames(rng, library)):
        result = detector.process(frame, number / 15.0)
        line = json.loads(json.dumps(result.to_dict(), allow_nan=False))
        assert result.gazed_id is None or result.gazed_id in ids
        assert {m["id"] for m in line["markers"]} <= ids
        assert (result.gazed_id is None) == (result.gazed_reason is not None)


@settings(max_examples=30 * SCALE, deadline=None, derandomize=SCALE == 1)
@given(doc=library_documents(), seed=st.integers(0, 2**32 - 1))
def test_identification_of_any_glint_pattern_names_a_library_id_or_nothing(doc, seed):
    """The glint level, many patterns per library: projected markers with noise, drops and strays."""
    library = load(doc)
    if library is None or not len(library):
        return
    index = LayoutIndex(library)
    rng = np.random.default_rng(seed)
    for _ in range(5):
        layout = library.layouts[int(rng.integers(len(library)))]
        scale = rng.uniform(0.05, 1.0)
        points = [(p.x * scale, -p.y * scale) for p in layout.patches() if rng.random() > 0.1]
        points += [tuple(rng.normal(0, layout.span * scale / 2, 2)) for _ in range(int(rng.integers(0, 3)))]
        glints = [Glint(x + rng.normal(0, 0.2), y, float(rng.uniform(50, 500)), 4.0, 255.0, 1.0) for x, y in points]
        for cluster in cluster_glints(glints):
            found = identify(glints, cluster, index)
            assert found is None or found.layout_id in set(library.ids)
