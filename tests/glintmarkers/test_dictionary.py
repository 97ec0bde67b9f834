"""Marker dictionaries (issue 14): what the reader decodes against, declared or derived, always
recomputed; the library format that stores them; libraries of any allowed size."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glintmarkers.bundled import RECOMMENDED, bundled_library
from glintmarkers.dictionary import (
    MAX_CODES,
    MarkerDictionary,
    closest_pair_distance,
    distance_histogram,
    rotate_codes,
    rotation_distance,
)
from glintmarkers.errors import FormatError, LayoutError
from glintmarkers.formats import dumps
from glintmarkers.layout import MarkerLayout
from glintmarkers.library import MAX_LAYOUTS, LayoutLibrary, load_library, save_library
from glintmarkers.pipeline.identify import LayoutIndex


def brute_min(codes):
    pairs = [(a ^ b).bit_count() for a, b in itertools.combinations(codes, 2)]
    return min(pairs) if pairs else None


@settings(max_examples=60, deadline=None)
@given(
    n_bits=st.sampled_from([5, 12, 21, 32]),
    data=st.data(),
)
def test_scalable_distance_equals_brute_force(n_bits, data):
    codes = data.draw(st.lists(st.integers(0, (1 << n_bits) - 1), min_size=2, max_size=40, unique=True))
    assert closest_pair_distance(codes, None, n_bits, cap=n_bits + 1) == brute_min(codes)
    other = data.draw(st.lists(st.integers(0, (1 << n_bits) - 1), min_size=1, max_size=20))
    brute_cross = min((a ^ b).bit_count() for a in codes for b in other)
    assert closest_pair_distance(codes, other, n_bits, cap=n_bits + 1) == brute_cross
    assert closest_pair_distance(codes, other, n_bits, cap=2) == min(brute_cross, 2)
    histogram = distance_histogram(codes)
    assert sum(histogram.values()) == len(codes) * (len(codes) - 1) // 2 and min(histogram) == brute_min(codes)


def test_large_families_are_measured_without_quadratic_memory():
    words = np.arange(53_248)  # a 5×5 family of consecutive codes: d = 1, found by neighbourhood
    assert closest_pair_distance(words, None, 21, cap=22) == 1
    rng = np.random.default_rng(0)
    sparse = np.unique(rng.integers(0, 1 << 60, 3000, dtype=np.uint64))
    assert closest_pair_distance(sparse, None, 60, cap=61) == brute_min([int(c) for c in sparse])


def test_declared_numbers_must_be_the_recomputed_ones():
    family = MarkerDictionary(grid=3, codes=(0b00000, 0b00111, 0b11100, 0b11011))
    assert (family.min_distance, family.constant_weight, family.decoding_distance) == (3, None, 3)
    with pytest.raises(LayoutError, match="declares minimum distance 4, but its codes give 3"):
        MarkerDictionary(grid=3, codes=family.codes, min_distance=4)
    with pytest.raises(LayoutError, match="declares rotation_aware true, but a quarter-turn"):
        MarkerDictionary(grid=3, codes=(0, 31), rotation_aware=True)
    with pytest.raises(LayoutError, match="declares constant_weight 2, but its codes have 1, 3 bit dots"):
        MarkerDictionary(grid=3, codes=(1, 7), constant_weight=2)
    with pytest.raises(LayoutError, match="holds code 5 twice"):
        MarkerDictionary(grid=3, codes=(5, 5))
    with pytest.raises(LayoutError, match="holds code 32; codes of a 3×3 grid are whole numbers from 0 to 31"):
        MarkerDictionary(grid=3, codes=(32,))
    single = MarkerDictionary(grid=4, codes=(4095,))
    assert single.min_distance is None and single.decoding_distance == 13 and not single.rotation_aware


def test_the_recommended_family_is_bundled_with_its_dictionary():
    """The rotation-aware 4×4 d = 3 family of 49 codes, as AprilTag ships tag36h11."""
    from glintdesign import codes

    library = bundled_library(RECOMMENDED)
    (family,) = library.dictionaries
    assert len(library) == len(family) == 49 and family.grid == 4
    assert family.min_distance == 3 and family.rotation_aware and "glint-design codes" in family.provenance
    assert rotation_distance(family.codes, 4) >= 3
    assert codes.verify_family(list(family.codes), codes.FamilySpec(4, 3, rotation_aware=True)) == []
    assert codes.search_family(codes.FamilySpec(4, 3, rotation_aware=True)).codes == family.codes  # reproducible
    assert {layout.pitch for layout in library} == {100.0}


def test_rotations_match_the_designer():
    from glintdesign import codes

    words = np.arange(1 << 12)
    for k in (1, 2, 3):
        assert rotate_codes(words, 4, k).tolist() == [codes.rotate_code(int(w), 4, k) for w in words]


def marker(code, **changes):
    fields = dict(grid=4, pitch=100.0, patch_diameter=16.0, anchor_diameter=30.0, code=code)
    fields.update(changes)
    return MarkerLayout(**fields)


def test_a_library_stores_its_dictionary_in_format_2_and_old_files_still_load(tmp_path):
    family = bundled_library(RECOMMENDED).dictionaries[0]
    library = LayoutLibrary((marker(family.codes[0], id=0),), name="home", dictionaries=(family,))
    path = save_library(library, tmp_path / "home.json")
    doc = json.loads(path.read_text())
    assert doc["version"] == 2 and doc["dictionaries"][0]["min_distance"] == 3
    again = load_library(path)
    assert again == library and again.dictionary_for(again.get(0)) == family
    assert LayoutIndex(again).families[0].distance == 3  # the reader decodes with the declared d
    plain = save_library(LayoutLibrary((marker(5, id=0),)), tmp_path / "plain.json")
    assert json.loads(plain.read_text())["version"] == 1  # no dictionary: still readable by older toolkits
    with pytest.raises(LayoutError, match="not in the library's 'glint-4x4-d3-rot' \\(4×4\\) dictionary"):
        library.with_layout(marker(family.codes[0] ^ 1))


def test_a_tampered_dictionary_is_refused_on_load(tmp_path):
    family = bundled_library(RECOMMENDED).dictionaries[0]
    doc = LayoutLibrary((marker(family.codes[0], id=0),), dictionaries=(family,)).to_document()
    doc["dictionaries"][0]["min_distance"] = 5  # a declared distance the codes do not have
    (tmp_path / "lie.json").write_text(json.dumps(doc))
    with pytest.raises(
        FormatError, match=r"lie.json: field 'dictionaries\[0\]': .*declares minimum distance 5, but its codes give 3"
    ):
        load_library(tmp_path / "lie.json")
    doc["dictionaries"][0]["min_distance"] = 3
    doc["version"] = 1
    (tmp_path / "old.json").write_text(json.dumps(doc))
    with pytest.raises(FormatError, match="field 'dictionaries': needs version 2"):
        load_library(tmp_path / "old.json")


def _study2_markers():
    paper = bundled_library("paper-3x3")
    return [paper.get(i) for i in (1, 2, 3, 4, 5, 6)]


def test_issue14_the_same_code_at_two_pitches_is_refused_with_the_true_distance(tmp_path, capsys):
    """Issue 14: the library accepted one code at two pitches; the reader then computed d = 0 for
    that grid and rejected every marker of it, while check said "d = 5". Now the file does not
    load, with one line naming both entries and d = 0, in every command."""
    from glintdesign.cli import main as design
    from glintmarkers.cli import main as markers

    layouts = [layout.with_id(i) for i, layout in enumerate(_study2_markers())]
    doc = LayoutLibrary(tuple(layouts), name="six").to_document()
    twin = dict(doc["layouts"][2], id=6, name="small-3", pitch_mm=50.0)
    doc["layouts"].append(twin)
    path = tmp_path / "six-and-twin.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=r"layouts\[6\] \(id 6\) has the code of id 2 .*distance 0 in the 3×3 family"):
        load_library(path)
    assert design(["check", str(path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "distance 0" in err[0] and "d = 5" not in err[0]
    (tmp_path / "frame").mkdir()
    assert markers(["run", str(tmp_path / "frame"), "--library", str(path)]) == 1
    assert "distance 0" in capsys.readouterr().err
    six = LayoutLibrary(tuple(layouts))
    assert six.dictionary_for(layouts[0]).min_distance == 1 and LayoutIndex(six).families[0].distance == 1


def test_check_reports_the_distance_the_reader_uses(capsys):
    from glintdesign.checks import code_distance

    result = code_distance.check_code_distance(bundled_library(RECOMMENDED))
    numbers = result.numbers["4×4"]
    assert numbers["min_distance"] == 3 and numbers["rotation_aware"] and numbers["dictionary"]["declared"]
    assert "4×4: 49 codes, d = 3" in result.summary
    six = LayoutLibrary(tuple(layout.with_id(i) for i, layout in enumerate(_study2_markers())))
    assert code_distance.check_code_distance(six).numbers["3×3"]["min_distance"] == 1


def _library_text(count: int, *, grid: int = 5, pitches=(40.0,)) -> str:
    per = count // len(pitches)
    entries = [
        f'{{"id": {i * len(pitches) + k}, "grid": {grid}, "pitch_mm": {pitch}, "patch_diameter_mm": 12.0, '
        f'"anchor_diameter_mm": 20.0, "code": {i}}}'
        for i in range(per)
        for k, pitch in enumerate(pitches)
    ]
    return '{"format": "glintmarkers.library", "version": 1, "name": "big", "layouts": [' + ", ".join(entries) + "]}"


@pytest.mark.slow
def test_issue14_a_53248_layout_library_runs_in_bounded_memory(tmp_path, fork_server):
    """Issue 14: a valid 53 248-layout library made ``run`` try to allocate 31.7 GiB (identify.py's
    pairwise code distances). Allowed 2 GiB more than it starts with, it now loads and runs a frame."""
    big = tmp_path / "big.json"
    big.write_text(_library_text(53_248))
    frames = tmp_path / "frames"
    frames.mkdir()
    import cv2

    cv2.imwrite(str(frames / "0.png"), np.full((120, 160), 120, np.uint8))
    argv = ["run", str(frames), "--library", str(big), "--jsonl", str(tmp_path / "o.jsonl")]
    code = fork_server.run("markers", argv, tmp_path, tmp_path / "stderr.txt", memory_limit=2 * 1024**3)
    assert code == 0, (tmp_path / "stderr.txt").read_text()
    assert json.loads((tmp_path / "o.jsonl").read_text())["frame"] == 0


def test_the_13_pitch_version_of_that_library_is_refused_at_once(tmp_path):
    """53 248 = 4096 codes × 13 pitches: every code repeated, which the reader cannot tell apart."""
    path = tmp_path / "pitches.json"
    path.write_text(_library_text(53_248, grid=4, pitches=tuple(100.0 + 5 * k for k in range(13))))
    with pytest.raises(FormatError, match=r"layouts\[1\] \(id 1\) has the code of id 0 .*distance 0 in the 4×4 family"):
        load_library(path)


def test_library_size_is_bounded_with_one_line(tmp_path):
    path = tmp_path / "huge.json"
    path.write_text(_library_text(MAX_LAYOUTS + 1))
    with pytest.raises(FormatError, match=f"holds {MAX_LAYOUTS + 1} layouts; a library holds at most {MAX_LAYOUTS}"):
        load_library(path)
    assert MAX_CODES == MAX_LAYOUTS == 65_536


def test_saving_refuses_nothing_a_loader_would_accept(tmp_path):
    family = bundled_library(RECOMMENDED)
    path = save_library(family, tmp_path / "copy.json")
    assert load_library(path) == family
    assert path.read_text() == dumps(family.to_document())
