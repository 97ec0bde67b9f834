"""Code families: distances, rotations, constructions and the search reaching the known optima."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from glintdesign import codes
from glintdesign.cli import main
from glintdesign.codes import FamilySpec, search_family
from glintmarkers.bundled import open_library
from glintmarkers.errors import UsageError
from glintmarkers.layout import Corner, MarkerLayout
from glintmarkers.library import load_library


def brute_min_distance(words) -> int:
    return min(bin(a ^ b).count("1") for a, b in itertools.combinations(words, 2))


def brute_rotation_distance(words, grid) -> int:
    return min(bin(a ^ codes.rotate_code(b, grid, k)).count("1") for a in words for b in words for k in (1, 2, 3))


# ---- cells, distance, rotation --------------------------------------------------------------
def test_interior_cells_skip_the_corners_in_row_major_order():
    assert codes.interior_cells(3) == ((0, 1), (1, 0), (1, 1), (1, 2), (2, 1))
    assert len(codes.interior_cells(4)) == 12


def test_hamming_counts_differing_cells():
    assert codes.hamming(0b10110, 0b00111) == 2
    assert codes.hamming(5, 5) == 0


@pytest.mark.parametrize("grid", [3, 4])
def test_four_quarter_turns_are_the_identity_and_turns_compose(grid):
    for code in range(1 << (grid * grid - 4)):
        once = codes.rotate_code(code, grid, 1)
        assert codes.rotate_code(once, grid, 1) == codes.rotate_code(code, grid, 2)
        assert codes.rotate_code(code, grid, 4) == code
        assert codes.rotate_code(once, grid, 3) == code
        assert once.bit_count() == code.bit_count()


@pytest.mark.parametrize("grid, code", [(3, 0b00001), (3, 0b10110), (4, 0b000000000001), (4, 0b101100111010)])
def test_rotated_code_is_the_physically_turned_marker(grid, code):
    """Turning the printed marker a quarter-turn clockwise moves the anchor top-right → bottom-right
    and its bit dots to exactly the cells of rotate_code(code)."""
    upright = MarkerLayout(grid=grid, pitch=80.0, patch_diameter=16.0, anchor_diameter=30.0, code=code)
    turned = MarkerLayout(
        grid=grid,
        pitch=80.0,
        patch_diameter=16.0,
        anchor_diameter=30.0,
        code=codes.rotate_code(code, grid, 1),
        anchor_corner=Corner.BOTTOM_RIGHT,
    )
    clockwise = {(round(p.y, 6), round(-p.x, 6), p.diameter) for p in upright.patches()}  # (x, y) → (y, −x)
    assert clockwise == {(round(p.x, 6), round(p.y, 6), p.diameter) for p in turned.patches()}


@pytest.mark.parametrize("grid, code", [(3, 0b00010), (4, 0b000000000110), (4, 0b101100111010)])
def test_mirrored_code_is_the_marker_flipped_left_right(grid, code):
    upright = MarkerLayout(grid=grid, pitch=80.0, patch_diameter=16.0, anchor_diameter=30.0, code=code)
    flipped = MarkerLayout(
        grid=grid,
        pitch=80.0,
        patch_diameter=16.0,
        anchor_diameter=30.0,
        code=codes.mirror_code(code, grid),
        anchor_corner=Corner.TOP_LEFT,
    )
    assert {(round(-p.x, 6), round(p.y, 6), p.diameter) for p in upright.patches()} == {
        (round(p.x, 6), round(p.y, 6), p.diameter) for p in flipped.patches()
    }
    assert codes.mirror_code(codes.mirror_code(code, grid), grid) == code


def test_the_cornea_shows_the_printed_pattern_mirrored():
    """Codes are defined as printed: the glint image has the opposite handedness of a direct view."""
    from glintmarkers.frames import marker_points_in_head, rotation_from_angles
    from glintmarkers.optics import Rig

    rig = Rig.paper_prototype()
    layout = MarkerLayout(grid=4, pitch=80.0, patch_diameter=16.0, anchor_diameter=30.0, code=4095)
    marker_xy = np.array([[p.x, p.y] for p in layout.patches()])
    head = marker_points_in_head(marker_xy, rotation_from_angles(0.0, 0.0, 0.0), (0.0, 0.0, 3.0))
    glints = rig.project_to_glints(head).pixels
    direct = rig.camera.project(head)  # a pinhole at the eye looking along +z (head axes are OpenCV-like)

    def handedness(pixels):
        design = np.column_stack([marker_xy, np.ones(len(marker_xy))])
        linear = np.linalg.lstsq(design, pixels, rcond=None)[0][:2]
        return np.sign(np.linalg.det(linear))

    assert handedness(glints) == -handedness(direct)


def test_rotate_codes_matches_the_scalar_version():
    words = np.arange(4096)
    for k in (1, 2, 3):
        expected = [codes.rotate_code(int(w), 4, k) for w in words[::37]]
        assert codes.rotate_codes(words[::37], 4, k).tolist() == expected


def test_histogram_is_recomputed_and_counts_every_pair():
    words = [0b00000, 0b00011, 0b11111, 0b01100]
    assert codes.distance_histogram(words) == {2: 2, 3: 2, 4: 1, 5: 1}
    assert codes.min_distance(words) == 2
    assert codes.min_distance([7]) is None


def test_paper_family_has_distance_one():
    paper = [layout.code for layout in open_library("paper-3x3")]
    assert sorted(paper) == list(range(32))
    assert codes.min_distance(paper) == 1
    assert codes.distance_histogram(paper)[1] == 80  # every code has 5 neighbours at distance 1


# ---- constructions --------------------------------------------------------------------------
def test_julin_code_is_a_12_144_4_code():
    words = codes.julin_code()
    assert len(set(words)) == 144 and max(words) < 1 << 12
    assert brute_min_distance(words) == 4
    assert sum(1 for w in words if w.bit_count() == 6) == 132  # the hexads of S(5,6,12)


def test_julin_hexads_form_a_steiner_system():
    hexads = [w for w in codes.julin_code() if w.bit_count() == 6]
    for five in itertools.combinations(range(12), 5):
        mask = sum(1 << i for i in five)
        assert sum(1 for h in hexads if h & mask == mask) == 1


def test_nordstrom_robinson_is_a_16_256_6_code():
    words = codes.nordstrom_robinson_code()
    assert len(set(words)) == 256
    assert codes.min_distance(words) == 6


def test_shortening_keeps_distance_and_puncturing_drops_at_most_one():
    nr = np.array(codes.nordstrom_robinson_code())
    short = codes.shorten(nr, 16)
    assert len(short) == 128 and codes.min_distance(short) == 6 and short.max() < 1 << 15
    punctured = codes.puncture(nr, 16)
    assert len(punctured) == 256 and codes.min_distance(punctured) == 5


# ---- the search -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "grid, d, size",
    [(3, 1, 32), (3, 2, 16), (3, 3, 4), (4, 3, 256), (4, 4, 144), (4, 5, 32)],
)
def test_search_reaches_the_exact_a_n_d(grid, d, size):
    family = search_family(FamilySpec(grid=grid, min_distance=d))
    assert family.size == size == family.best_known
    assert family.is_optimal
    assert codes.verify_family(family.codes, family.spec) == []
    if d > 1:
        assert brute_min_distance(family.codes) >= d


def test_greedy_lexicode_alone_falls_short_at_d4_and_d5():
    for d, lexicode_size in ((4, 128), (5, 16)):
        graph = codes.conflict_graph(FamilySpec(grid=4, min_distance=d))
        assert len(codes.greedy_independent_set(graph, np.arange(len(graph)))) == lexicode_size


def test_rotation_aware_3x3_d2_gives_three_codes_and_no_more():
    spec = FamilySpec(grid=3, min_distance=2, rotation_aware=True)
    family = search_family(spec)
    assert family.size == 3
    assert brute_rotation_distance(family.codes, 3) >= 2 and brute_min_distance(family.codes) >= 2
    # Exhaustive: no 4 codes of the 5-bit space are pairwise ≥ 2 apart under every quarter-turn.
    admissible = [c for c in range(32) if all(codes.hamming(c, codes.rotate_code(c, 3, k)) >= 2 for k in (1, 2, 3))]
    compatible = {
        (a, b): all(codes.hamming(a, codes.rotate_code(b, 3, k)) >= 2 for k in range(4)) for a in admissible for b in admissible
    }
    assert not any(
        all(compatible[pair] for pair in itertools.combinations(four, 2)) for four in itertools.combinations(admissible, 4)
    )


def test_rotation_aware_4x4_d3_gives_at_least_45():
    family = search_family(FamilySpec(grid=4, min_distance=3, rotation_aware=True))
    assert family.size >= 45
    assert brute_rotation_distance(family.codes, 4) >= 3
    assert brute_min_distance(family.codes) >= 3


def test_rotation_aware_excludes_self_symmetric_codes():
    family = search_family(FamilySpec(grid=4, min_distance=2, rotation_aware=True), iterations=20)
    assert all(codes.hamming(c, codes.rotate_code(c, 4, 2)) >= 2 for c in family.codes)
    assert 0 not in family.codes and 4095 not in family.codes


@pytest.mark.parametrize("grid, d, weight, size", [(3, 2, 2, 10), (4, 2, 6, 924), (4, 4, 6, 132)])
def test_constant_weight_families(grid, d, weight, size):
    family = search_family(FamilySpec(grid=grid, min_distance=d, constant_weight=weight))
    assert family.size == size
    assert {c.bit_count() for c in family.codes} == {weight}
    assert codes.min_distance(family.codes) >= d


def test_search_is_deterministic():
    spec = FamilySpec(grid=4, min_distance=4, rotation_aware=True)
    first, second = search_family(spec, iterations=300), search_family(spec, iterations=300)
    assert first.codes == second.codes
    assert first.size >= 24  # the greedy lexicode's size; local search only grows it


def test_an_exhausted_time_budget_still_returns_a_valid_family_and_says_so():
    spec = FamilySpec(grid=4, min_distance=3, rotation_aware=True)
    family = search_family(spec, time_budget_s=0.0)
    assert family.stopped_by_time and family.iterations == 0
    assert family.size >= 45 and codes.verify_family(family.codes, spec) == []


def test_verify_family_names_the_broken_guarantee():
    spec = FamilySpec(grid=3, min_distance=2, rotation_aware=True, constant_weight=2)
    problems = codes.verify_family([0b00011, 0b00001, 0b00011], spec)
    assert any("twice" in p for p in problems)
    assert any("minimum distance 0 < 2" in p for p in problems)
    assert any("quarter-turn" in p for p in problems)
    assert any("2 bit dots" in p for p in problems)


@pytest.mark.parametrize("kwargs", [{"grid": 5}, {"grid": 4, "min_distance": 0}, {"grid": 3, "constant_weight": 6}])
def test_spec_rejects_what_cannot_be_searched(kwargs):
    with pytest.raises(UsageError):
        FamilySpec(**kwargs)


def test_best_known_sizes():
    assert codes.best_known_size(12, 4) == 144
    assert codes.best_known_size(11, 3) == 144
    assert codes.best_known_size(12, 6) == 24
    assert codes.best_known_size(5, 2) == 16
    assert codes.best_known_size(12, 3, weight=6) == 132
    assert codes.best_known_size(16, 3) is None


# ---- libraries and the command --------------------------------------------------------------
def test_family_library_has_one_layout_per_code_with_ids_in_order(tmp_path):
    family = search_family(FamilySpec(grid=4, min_distance=5))
    library = codes.family_library(family, span=240.0, name_prefix="tool-")
    assert library.ids == tuple(range(32))
    assert [layout.code for layout in library] == list(family.codes)
    assert library.get(3).name == "tool-3"
    assert library.get(0).pitch == 80.0 and library.get(0).patch_diameter == 12.0


def test_codes_command_writes_the_family_and_prints_the_recomputed_histogram(tmp_path, capsys):
    out = tmp_path / "family.json"
    assert main(["codes", "--grid", "4", "--min-distance", "4", "--span", "24cm", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "144 codes" in text and "4: 3360 pairs" in text and "12: 72 pairs" in text
    library = load_library(out)
    assert library.ids == tuple(range(144))
    assert codes.min_distance([layout.code for layout in library]) == 4
    assert main(["codes", "--grid", "4", "--min-distance", "4", "--span", "24cm", "-o", str(out)]) == 1  # no --force


def test_codes_command_json_summary(tmp_path, capsys):
    out = tmp_path / "rot.json"
    argv = ["codes", "--grid", "3", "--min-distance", "2", "--rotation-aware", "--span", "15cm", "-o", str(out), "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["size"] == 3 and summary["rotation_distance"] >= 2 and summary["histogram"] == {"2": 3}


def test_codes_command_reports_an_empty_family(tmp_path, capsys):
    argv = ["codes", "--grid", "2", "--min-distance", "1", "--rotation-aware", "--span", "10cm", "-o", str(tmp_path / "x")]
    assert main(argv) == 1
    assert "no code satisfies" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "exit_code", "message"),
    [
        ([], 2, "give --span"),
        (["--span", "3cm"], 2, "overlap"),  # an impossible marker from the options: usage (issue 14)
        (["--span", "15cm", "--pitch", "80mm"], 2, "disagree"),
        (["--span", "15cm", "-o", "taken.json"], 1, "already exists; use --force"),
    ],
)
def test_codes_command_refuses_bad_geometry_and_outputs_before_searching(
    tmp_path, capsys, monkeypatch, extra, exit_code, message
):
    def no_search(*args, **kwargs):
        raise AssertionError("the search ran before the arguments were checked")

    monkeypatch.setattr(codes, "search_family", no_search)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "taken.json").write_text("{}")
    assert main(["codes", "--grid", "3", "--min-distance", "2", *extra]) == exit_code
    assert message in capsys.readouterr().err
    assert (tmp_path / "taken.json").read_text() == "{}"
