"""Code distance: can one missed or extra glint, or a misread anchor, turn an ID into another valid ID?"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from glintdesign import codes
from glintdesign.checks.report import CheckResult, Status
from glintmarkers.library import LayoutLibrary

CHECK = "code-distance"
TITLE = "Code distance"

#: Confusable pairs listed in the report (all are counted).
_SHOWN_PAIRS = 5


def check_code_distance(library: LayoutLibrary) -> CheckResult:
    """Minimum Hamming distance per grid size, confusable pairs and the effect of single glint errors.

    Codes compete within a grid size: the reader counts the grid from the glints, not the pitch.
    A code repeated at another pitch cannot be told apart (fail); d = 1 means a single missed or
    extra glint is a silent wrong ID (warn, naming better families); d = 2 detects it; d ≥ 3
    corrects it.
    """
    by_grid: dict[int, list] = defaultdict(list)
    for layout in library:
        by_grid[layout.grid].append(layout)
    numbers, details, statuses = {}, [], []
    for grid, layouts in sorted(by_grid.items()):
        status, grid_numbers, grid_details = _check_grid(grid, layouts)
        numbers[f"{grid}×{grid}"] = grid_numbers
        details += grid_details
        statuses.append(status)
    status = Status.worst(statuses)
    summary = "; ".join(
        f"{key}: {value['codes']} codes, d = {value['min_distance'] if value['min_distance'] is not None else '—'}, "
        f"single glint error {value['single_glint_error']}"
        for key, value in numbers.items()
    )
    return CheckResult(CHECK, TITLE, status, summary, numbers, tuple(details))


def _check_grid(grid: int, layouts: list) -> tuple[Status, dict, list[str]]:
    words = [layout.code for layout in layouts]
    ids = {layout.code: layout.id for layout in layouts}
    n_bits = grid * grid - 4
    details: list[str] = []
    repeated = sorted({code for code in words if words.count(code) > 1})
    unique = sorted(set(words))
    d = codes.min_distance(unique)
    missed, extra, total_missed, total_extra = _single_errors(unique, n_bits)
    turned = _rotation_confusions(unique, grid)
    effect = _effect(d)
    numbers = {
        "codes": len(words),
        "bits": n_bits,
        "min_distance": d,
        "rotation_distance": codes.rotation_distance(unique, grid),
        "histogram": {str(k): v for k, v in codes.distance_histogram(unique).items()},
        "confusable_pairs": codes.distance_histogram(unique).get(d, 0) if d is not None else 0,
        "single_glint_error": effect,
        "missed_glint_gives_valid_id": f"{missed}/{total_missed}",
        "extra_glint_gives_valid_id": f"{extra}/{total_extra}",
        "misread_anchor_gives_valid_id": turned,
    }
    status = Status.PASS
    if repeated:
        status = Status.FAIL
        details.append(
            f"{grid}×{grid}: codes {', '.join(map(str, repeated))} appear at more than one pitch; the reader counts "
            f"glints, not millimetres, and cannot tell those markers apart"
        )
    if d is not None and d <= 1:
        status = Status.worst([status, Status.WARN])
        details.append(
            f"{grid}×{grid}: minimum distance d = 1 — a single missed glint (a dot too faint, off the pupil or under a "
            f"lid) or a single extra glint (a stray reflection) silently turns an ID into another valid ID: "
            f"{missed} of {total_missed} possible missed glints and {extra} of {total_extra} extra glints do so"
        )
        details.append(f"{grid}×{grid}: better families: {_better_families(grid)}")
    if d is not None:
        distances = codes.pairwise_distances(unique, unique)
        pairs = [(unique[i], unique[j]) for i, j in np.argwhere(np.triu(distances == d, k=1))[:_SHOWN_PAIRS]]
        details.append(
            f"{grid}×{grid}: {numbers['confusable_pairs']} pairs at the minimum distance {d}, e.g. "
            + ", ".join(f"id {ids[a]} (code {a}) ↔ id {ids[b]} (code {b})" for a, b in pairs)
        )
    if turned:
        details.append(
            f"{grid}×{grid}: {turned} (code, quarter-turn) combinations read as another valid code when the "
            f"orientation anchor is misread; a rotation-aware family (glint-design codes --rotation-aware) has none"
        )
    return status, numbers, details


def _effect(d: int | None) -> str:
    if d is None:
        return "not applicable (one code)"
    if d <= 1:
        return "silent wrong ID"
    if d == 2:
        return "detected"
    return "corrected"


def _single_errors(words: list[int], n_bits: int) -> tuple[int, int, int, int]:
    """How many single missed / extra glints turn a code into another code of the family."""
    valid = set(words)
    missed = extra = total_missed = total_extra = 0
    for code in words:
        for bit in range(n_bits):
            flipped = code ^ (1 << bit)
            if code >> bit & 1:
                total_missed += 1
                missed += flipped in valid
            else:
                total_extra += 1
                extra += flipped in valid
    return missed, extra, total_missed, total_extra


def _rotation_confusions(words: list[int], grid: int) -> int:
    valid = set(words)
    return sum(1 for code in words for k in (1, 2, 3) if (turned := codes.rotate_code(code, grid, k)) in valid and turned != code)


def _better_families(grid: int) -> str:
    """Sizes of the better families for this grid, found by the same search ``glint-design codes`` runs."""
    if grid > codes.MAX_SEARCH_GRID or grid < 3:
        return "use a grid with more ID cells and glint-design codes --min-distance 2 or more"
    options = []
    for label, spec in (
        ("--min-distance 2 (detects one glint error)", codes.FamilySpec(grid, 2)),
        ("--min-distance 3 (corrects one)", codes.FamilySpec(grid, 3)),
        (
            f"--constant-weight {2 if grid == 3 else 6} (detects any one missed or extra glint)",
            codes.FamilySpec(grid, 2, constant_weight=2 if grid == 3 else 6),
        ),
        (
            "--min-distance 2 --rotation-aware (also safe against a misread anchor)",
            codes.FamilySpec(grid, 2, rotation_aware=True),
        ),
    ):
        size = codes.search_family(spec, iterations=50).size
        options.append(f"{label}: {size} IDs")
    if grid == 3:
        options.append("a 4×4 grid with --min-distance 4: 144 IDs")
    return f"glint-design codes --grid {grid} " + "; ".join(options)
