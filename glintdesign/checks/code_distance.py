"""Code distance: can one missed or extra glint, or a misread anchor, turn an ID into another valid ID?"""

from __future__ import annotations

from glintdesign import codes
from glintdesign.checks.report import CheckResult, Status
from glintmarkers.dictionary import MarkerDictionary, distance_histogram, pairs_at, rotation_distance
from glintmarkers.layout import Corner
from glintmarkers.library import LayoutLibrary

CHECK = "code-distance"
TITLE = "Code distance"

#: Confusable pairs listed in the report (all are counted).
_SHOWN_PAIRS = 5
#: Families larger than this get no distance histogram (the count is quadratic).
_HISTOGRAM_CODES = 16_384


def check_code_distance(library) -> CheckResult:
    """Minimum Hamming distance per family, confusable pairs and the effect of single glint errors.

    Codes compete within a grid size and anchor corner whatever their pitch: the reader counts
    the grid from the glints, not the millimetres. The distance reported is the one the reader
    decodes with, its marker dictionary's (``LayoutLibrary.dictionary_for``: declared, or
    derived from the codes), recomputed from the codes. d = 1 means a single missed or extra
    glint is a silent wrong ID (warn, naming better families); d = 2 detects it; d ≥ 3 corrects
    it.
    """
    numbers, details, statuses = {}, [], []
    for dictionary, layouts, declared in _families(library):
        key = f"{dictionary.grid}×{dictionary.grid}" + (
            "" if dictionary.anchor_corner is Corner.TOP_RIGHT else f" {dictionary.anchor_corner.value}"
        )
        status, family_numbers, family_details = _check_family(key, dictionary, layouts, declared)
        numbers[key] = family_numbers
        details += family_details
        statuses.append(status)
    status = Status.worst(statuses)
    summary = "; ".join(
        f"{key}: {value['codes']} codes, d = {value['min_distance'] if value['min_distance'] is not None else '—'}, "
        f"single glint error {value['single_glint_error']}"
        for key, value in numbers.items()
    )
    return CheckResult(CHECK, TITLE, status, summary, numbers, tuple(details))


def _families(library) -> list[tuple[MarkerDictionary, list, bool]]:
    """Each family's dictionary, layouts and whether the dictionary is declared (else derived)."""
    groups: dict[tuple[int, Corner], list] = {}
    for layout in library:
        groups.setdefault((layout.grid, layout.anchor_corner), []).append(layout)
    out = []
    for key, layouts in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1].value)):
        if isinstance(library, LayoutLibrary):
            dictionary = library.dictionary_for(key)
            declared = dictionary in library.dictionaries
        else:
            dictionary = MarkerDictionary(
                grid=key[0], codes=tuple(sorted(layout.code for layout in layouts)), anchor_corner=key[1]
            )
            declared = False
        out.append((dictionary, layouts, declared))
    return out


def _check_family(key: str, dictionary: MarkerDictionary, layouts: list, declared: bool) -> tuple[Status, dict, list[str]]:
    words = sorted(layout.code for layout in layouts)
    ids = {layout.code: layout.id for layout in layouts}
    n_bits = dictionary.n_bits
    details: list[str] = []
    d = dictionary.min_distance
    missed, extra, total_missed, total_extra = _single_errors(words, n_bits)
    turned = _rotation_confusions(words, dictionary.grid)
    histogram = distance_histogram(words) if len(words) <= _HISTOGRAM_CODES else None
    numbers = {
        "codes": len(words),
        "bits": n_bits,
        "min_distance": d,
        "rotation_distance": rotation_distance(words, dictionary.grid),
        "rotation_aware": dictionary.rotation_aware,
        "constant_weight": dictionary.constant_weight,
        "dictionary": {
            "name": dictionary.name,
            "codes": len(dictionary),
            "declared": declared,
            "provenance": dictionary.provenance,
        },
        "histogram": None if histogram is None else {str(k): v for k, v in histogram.items()},
        "confusable_pairs": None if histogram is None or d is None else histogram.get(d, 0),
        "single_glint_error": _effect(d),
        "missed_glint_gives_valid_id": f"{missed}/{total_missed}",
        "extra_glint_gives_valid_id": f"{extra}/{total_extra}",
        "misread_anchor_gives_valid_id": turned,
    }
    status = Status.PASS
    if d is not None and d <= 1:
        status = Status.WARN
        details.append(
            f"{key}: minimum distance d = 1 — a single missed glint (a dot too faint, off the pupil or under a "
            f"lid) or a single extra glint (a stray reflection) silently turns an ID into another valid ID: "
            f"{missed} of {total_missed} possible missed glints and {extra} of {total_extra} extra glints do so"
        )
        details.append(f"{key}: better families: {_better_families(dictionary.grid)}")
    if d is not None:
        pairs = [(a, b) for a, b in pairs_at(words, d, _SHOWN_PAIRS)]
        count = "" if numbers["confusable_pairs"] is None else f"{numbers['confusable_pairs']} "
        shown = ", ".join(f"{_named(ids, a)} (code {a}) ↔ {_named(ids, b)} (code {b})" for a, b in pairs)
        details.append(f"{key}: {count}pairs at the minimum distance {d}" + (f", e.g. {shown}" if shown else ""))
    if len(dictionary) > len(words):
        details.append(
            f"{key}: the library uses {len(words)} of the {len(dictionary)} codes of its dictionary "
            f"{dictionary.name or ''} (d = {d}; {dictionary.provenance})".replace("  ", " ")
        )
    if turned:
        details.append(
            f"{key}: {turned} (code, quarter-turn) combinations read as another valid code when the "
            f"orientation anchor is misread; a rotation-aware family (glint-design codes --rotation-aware) has none"
        )
    return status, numbers, details


def _named(ids: dict[int, int | None], code: int) -> str:
    return f"id {ids[code]}" if code in ids and ids[code] is not None else "an unused code"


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
        options.append(
            "a 4×4 grid with --min-distance 4: 144 IDs; or the bundled glint-4x4-d3-rot (49 rotation-aware IDs, d = 3)"
        )
    return f"glint-design codes --grid {grid} " + "; ".join(options)
