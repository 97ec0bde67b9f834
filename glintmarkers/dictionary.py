"""Marker dictionaries: the code family a grid's markers are read against, and its guarantees.

The reader decodes a glint pattern in *cell units*: it counts the grid from the glints and walks
the corners from the orientation anchor, so it cannot see the pitch. What it can tell apart is
therefore fixed by the codes of one grid size and one anchor corner, whatever their pitches: a
:class:`MarkerDictionary`. Its minimum Hamming distance d says what a glint error does (d = 1:
one missed or extra glint is a silent wrong ID; d = 2 detects it; d ≥ 3 corrects it), so the
reader takes d from here, and the numbers a dictionary declares are recomputed from its codes
whenever one is made or read (AprilTag re-verifies its families' distances the same way).

A library either declares its dictionaries (``glint-design codes`` writes the family it searched,
with how it was made) or has them derived from its layouts' codes. The bundled
``glint-4x4-d3-rot`` library carries the recommended family for new designs: 49 rotation-aware
4×4 codes at d = 3, the way AprilTag ships tag36h11.

The distance computations scale: pairs are compared in chunks of bounded memory, and large
families of short codes are searched by neighbourhood (every code within r bit flips) instead,
whichever is cheaper; a dictionary holds at most :data:`MAX_CODES` codes.

Examples
--------
>>> family = MarkerDictionary(grid=3, codes=(1, 7, 11))
>>> family.min_distance, family.rotation_aware, family.constant_weight
(2, True, None)
>>> MarkerDictionary(grid=3, codes=(1, 7, 11), min_distance=3)
Traceback (most recent call last):
...
glintmarkers.errors.LayoutError: the 3×3 dictionary declares minimum distance 3, but its codes give 2 (codes 1 and 7 differ in 2 cells)
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cache, cached_property
from typing import Any

import numpy as np

from glintmarkers.errors import LayoutError
from glintmarkers.layout import MAX_GRID, MIN_GRID, Corner, bit_cells, bit_count

#: The most codes one dictionary holds (and the most layouts of one library).
MAX_CODES = 65_536
#: Elements of one block of the distance computations (bounds their memory: 32 MB of uint64).
_BLOCK = 1 << 22
#: How much dearer one neighbourhood probe is than one pair comparison (bitmap, sorted search).
_BITMAP_PROBE_COST, _SEARCH_PROBE_COST = 2.0, 12.0
#: Codes of at most this many bits are looked up in a bitmap of 2^bits flags (16 MB at most).
_BITMAP_BITS = 24

DERIVED = "derived from the library's layouts"


class _Derive:
    """Marks a property to be computed from the codes instead of declared."""

    def __repr__(self) -> str:
        return "DERIVE"


DERIVE: Any = _Derive()


# ---- rotations ---------------------------------------------------------------------------------
@cache
def rotation_sources(grid: int, quarter_turns: int) -> tuple[int, ...]:
    """For each bit of the turned pattern, the bit of the original it comes from.

    Turning the marker one quarter-turn clockwise (as seen from the front) moves cell (r, c) to
    (c, N−1−r); corners go to corners (the anchor from top-right to bottom-right), interior cells
    to interior cells.
    """
    cells = bit_cells(grid)
    index = {cell: i for i, cell in enumerate(cells)}
    last = grid - 1
    sources = []
    for row, col in cells:
        for _ in range(quarter_turns % 4):  # undo one clockwise turn: (r, c) came from (N−1−c, r)
            row, col = last - col, row
        sources.append(index[(row, col)])
    return tuple(sources)


def rotate_codes(codes: np.ndarray | Sequence[int], grid: int, quarter_turns: int) -> np.ndarray:
    """The codes of the dot patterns turned ``quarter_turns`` × 90° clockwise, read upright (vectorised)."""
    codes = np.asarray(codes, dtype=np.int64)
    out = np.zeros_like(codes)
    for i, source in enumerate(rotation_sources(grid, quarter_turns)):
        out |= ((codes >> source) & 1) << i
    return out


# ---- distances that scale ----------------------------------------------------------------------
def closest_pair_distance(a: Sequence[int] | np.ndarray, b: Sequence[int] | np.ndarray | None, n_bits: int, *, cap: int) -> int:
    """min(the smallest Hamming distance between a code of ``a`` and one of ``b``, ``cap``).

    With ``b`` None, pairs of two different codes of ``a`` (which must be unique). The search
    stops as soon as the answer is known, so a small ``cap`` (is anything closer than d?) is
    cheap. Two methods, whichever is estimated cheaper: pairs compared in bounded blocks, or the
    neighbourhood of every code of ``a`` (all words within r bit flips, r = 0, 1, ...) looked
    up among ``b``. Memory stays below a few tens of megabytes for any size.
    """
    a = np.asarray(a, dtype=np.uint64)
    same = b is None
    b = a if same else np.asarray(b, dtype=np.uint64)
    if not len(a) or not len(b) or cap <= 0:
        return cap
    bitmap = n_bits <= _BITMAP_BITS
    probe = _BITMAP_PROBE_COST if bitmap else _SEARCH_PROBE_COST
    pair_cost = len(a) * len(b) / (2 if same else 1)
    radius, spent = (1 if same else 0), 0.0
    member = _membership(b, n_bits, bitmap)
    while radius < cap:
        cost = probe * len(a) * math.comb(n_bits, radius)
        if spent + cost > pair_cost:
            break
        if any(member(a[:, None] ^ masks[None, :]).any() for masks in _flip_masks(n_bits, radius, len(a))):
            return radius
        spent += cost
        radius += 1
    if radius >= cap:
        return cap
    return _pairwise_min(a, b, same, floor=radius, cap=cap)


def _membership(words: np.ndarray, n_bits: int, bitmap: bool):
    """A vectorised ``x in words`` for arrays of words."""
    if bitmap:
        flags = np.zeros(1 << n_bits, dtype=bool)
        flags[words.astype(np.int64)] = True
        return lambda x: flags[x.astype(np.int64)]
    ordered = np.sort(words)

    def member(x: np.ndarray) -> np.ndarray:
        at = np.minimum(np.searchsorted(ordered, x), len(ordered) - 1)
        return ordered[at] == x

    return member


def _flip_masks(n_bits: int, radius: int, rows: int) -> Iterator[np.ndarray]:
    """Every word of weight ``radius`` (the XOR of ``radius`` bit flips), in blocks of bounded size."""
    size = max(1, _BLOCK // max(rows, 1))
    combos = itertools.combinations(range(n_bits), radius)
    while True:
        chunk = list(itertools.islice(combos, size))
        if not chunk:
            return
        yield np.array([sum(1 << bit for bit in combo) for combo in chunk], dtype=np.uint64)


def _pairwise_min(a: np.ndarray, b: np.ndarray, same: bool, *, floor: int, cap: int) -> int:
    best = cap
    rows = max(1, _BLOCK // len(b))
    for start in range(0, len(a), rows):
        stop = min(start + rows, len(a))
        if same:  # pairs i < j only
            block = np.bitwise_count(a[start:stop, None] ^ b[None, start:])
            block[np.tril_indices(stop - start, 0, block.shape[1])] = cap
        else:
            block = np.bitwise_count(a[start:stop, None] ^ b[None, :])
        best = min(best, int(block.min()))
        if best <= floor:
            return best
    return best


def distance_histogram(codes: Sequence[int] | np.ndarray) -> dict[int, int]:
    """How many unordered pairs of distinct codes lie at each Hamming distance, in bounded memory.

    The work is quadratic (a 16 384-code family is about 1.3 × 10⁸ pairs, a second or two).
    """
    words = np.asarray(codes, dtype=np.uint64)
    counts = np.zeros(65, np.int64)
    rows = max(1, _BLOCK // max(len(words), 1))
    for start in range(0, len(words), rows):
        stop = min(start + rows, len(words))
        block = np.bitwise_count(words[start:stop, None] ^ words[None, start:])
        keep = np.triu(np.ones(block.shape, bool), 1)  # pairs i < j
        counts += np.bincount(block[keep], minlength=65)[:65]
    return {distance: int(pairs) for distance, pairs in enumerate(counts) if pairs}


def pairs_at(codes: Sequence[int], distance: int, limit: int = 5) -> list[tuple[int, int]]:
    """Up to ``limit`` pairs of codes exactly ``distance`` apart, in code order (bounded memory)."""
    ordered = sorted(codes)
    words = np.asarray(ordered, dtype=np.uint64)
    found: list[tuple[int, int]] = []
    for i, code in enumerate(ordered):
        hits = np.flatnonzero(np.bitwise_count(words[i + 1 :] ^ np.uint64(code)) == distance)
        found += [(code, ordered[i + 1 + int(j)]) for j in hits[: limit - len(found)]]
        if len(found) >= limit:
            break
    return found


def rotation_distance(codes: Sequence[int], grid: int) -> int | None:
    """The smallest distance from a code to a quarter-turn (1–3) of a code, itself included; ``None`` without codes."""
    if not len(codes):
        return None
    n_bits = bit_count(grid)
    return min(closest_pair_distance(codes, rotate_codes(codes, grid, k), n_bits, cap=n_bits + 1) for k in (1, 2, 3))


def _closest_codes(codes: Sequence[int], distance: int) -> tuple[int, int]:
    """Two codes ``distance`` apart (for messages; only called when they exist)."""
    return pairs_at(codes, distance, limit=1)[0]


# ---- the dictionary ----------------------------------------------------------------------------
@dataclass(frozen=True)
class MarkerDictionary:
    """The codes of one grid size and anchor corner, and what they guarantee; validated on construction.

    Parameters
    ----------
    grid : int
        N of the N×N grid (2–8): codes have N² − 4 bits.
    codes : tuple of int
        The family, each code unique (bit i ↔ 2^i, bits in row-major cell order, corners skipped).
    min_distance : int or None
        The smallest Hamming distance between two codes (``None`` for a single code). Leave it
        out (:data:`DERIVE`) to compute it; a declared value must equal the recomputed one.
    rotation_aware : bool
        Every quarter-turn of every code, itself included, lies at least the decoding distance
        from every code, so a misread orientation anchor cannot give a valid ID. Derived or
        checked like ``min_distance``.
    constant_weight : int or None
        The dot count every code shares (corners not counted), or ``None``. Derived or checked.
    anchor_corner : Corner
        The corner of the orientation anchor: dictionaries of other corners are read apart.
    name : str
        A name for the family (``glint-4x4-d3-rot``).
    provenance : str
        How it was made: the search and its settings, or :data:`DERIVED`.

    Raises
    ------
    LayoutError
        For a grid out of range, no codes, too many, a repeated or out-of-range code, or a
        declared number the codes contradict.
    """

    grid: int
    codes: tuple[int, ...]
    min_distance: int | None = DERIVE
    rotation_aware: bool = DERIVE
    constant_weight: int | None = DERIVE
    anchor_corner: Corner = Corner.TOP_RIGHT
    name: str = ""
    provenance: str = DERIVED

    def __post_init__(self) -> None:
        object.__setattr__(self, "codes", tuple(self.codes))
        if isinstance(self.anchor_corner, str):
            object.__setattr__(self, "anchor_corner", Corner(self.anchor_corner))
        self._check_codes()
        facts = {
            "min_distance": self._recompute_distance(),
            "constant_weight": self._recompute_weight(),
        }
        facts["rotation_aware"] = self._recompute_rotation_aware(facts["min_distance"])
        for key, truth in facts.items():
            declared = getattr(self, key)
            if declared is DERIVE:
                object.__setattr__(self, key, truth)
            elif declared != truth or type(declared) is not type(truth):
                raise LayoutError(self._contradiction(key, declared, truth))

    def _check_codes(self) -> None:
        if not isinstance(self.grid, int) or isinstance(self.grid, bool) or not MIN_GRID <= self.grid <= MAX_GRID:
            raise LayoutError(f"a dictionary's grid must be a whole number from {MIN_GRID} to {MAX_GRID}, got {self.grid!r}")
        if not self.codes:
            raise LayoutError(f"the {self.label} dictionary has no codes")
        if len(self.codes) > MAX_CODES:
            raise LayoutError(f"the {self.label} dictionary has {len(self.codes)} codes; at most {MAX_CODES} are supported")
        limit = 1 << self.n_bits
        for code in self.codes:
            if isinstance(code, bool) or not isinstance(code, int) or not 0 <= code < limit:
                raise LayoutError(
                    f"the {self.label} dictionary holds code {code!r}; codes of a {self.grid}×{self.grid} grid "
                    f"are whole numbers from 0 to {limit - 1}"
                )
        if len(set(self.codes)) != len(self.codes):
            twice = next(code for code, count in _counts(self.codes) if count > 1)
            raise LayoutError(f"the {self.label} dictionary holds code {twice} twice")

    def _recompute_distance(self) -> int | None:
        if len(self.codes) < 2:
            return None
        return closest_pair_distance(self.codes, None, self.n_bits, cap=self.n_bits + 1)

    def _recompute_weight(self) -> int | None:
        weights = {code.bit_count() for code in self.codes}
        return weights.pop() if len(weights) == 1 else None

    def _recompute_rotation_aware(self, min_distance: int | None) -> bool:
        limit = self.n_bits + 1 if min_distance is None else min_distance
        return all(
            closest_pair_distance(self.codes, rotate_codes(self.codes, self.grid, k), self.n_bits, cap=limit) >= limit
            for k in (1, 2, 3)
        )

    def _contradiction(self, key: str, declared: Any, truth: Any) -> str:
        head = f"the {self.label} dictionary declares"
        if key == "min_distance":
            said = f"{head} minimum distance {_plain(declared)}, but its codes give {_plain(truth)}"
            if isinstance(truth, int):
                a, b = _closest_codes(self.codes, truth)
                said += f" (codes {a} and {b} differ in {truth} cells)"
            return said
        if key == "rotation_aware":
            if truth:
                return f"{head} rotation_aware {_plain(declared)}, but its codes are rotation-aware"
            return (
                f"{head} rotation_aware {_plain(declared)}, but a quarter-turn of one of its codes lies closer than "
                f"d = {self.decoding_distance} to a code, so a misread anchor could give a valid ID"
            )
        weights = sorted({code.bit_count() for code in self.codes})
        return f"{head} constant_weight {_plain(declared)}, but its codes have {', '.join(map(str, weights))} bit dots"

    # ---- derived ----------------------------------------------------------------------------
    @property
    def label(self) -> str:
        """``'4×4'``, ``'4×4 top-left'`` or ``'"name" (4×4)'``: how messages name the dictionary."""
        grid = f"{self.grid}×{self.grid}" + ("" if self.anchor_corner is Corner.TOP_RIGHT else f" {self.anchor_corner.value}")
        return f"{self.name!r} ({grid})" if self.name else grid

    @property
    def n_bits(self) -> int:
        """The code length: N² − 4 interior cells."""
        return bit_count(self.grid)

    @property
    def decoding_distance(self) -> int:
        """The d the reader decodes with (``2·errors + erasures < d``): the minimum distance, or
        one more than the bit count for a single code (nothing to confuse it with)."""
        return self.n_bits + 1 if self.min_distance is None else self.min_distance

    @property
    def key(self) -> tuple[int, Corner]:
        """What the reader tells dictionaries apart by: grid and anchor corner."""
        return (self.grid, self.anchor_corner)

    def __contains__(self, code: object) -> bool:
        return code in self._code_set

    @cached_property
    def _code_set(self) -> frozenset[int]:
        return frozenset(self.codes)

    def __len__(self) -> int:
        return len(self.codes)

    def summary(self) -> str:
        """One line: ``4×4, 49 codes, d = 3, rotation-aware``."""
        d = "—" if self.min_distance is None else self.min_distance
        parts = [self.label, f"{len(self.codes)} code{'s' if len(self.codes) != 1 else ''}", f"d = {d}"]
        if self.rotation_aware:
            parts.append("rotation-aware")
        if self.constant_weight is not None:
            parts.append(f"{self.constant_weight} bit dots each")
        return ", ".join(parts)


def _plain(value: Any) -> str:
    """A declared value as JSON writes it (``null``, ``true``, ``3``), never a Python repr."""
    import json

    try:
        return json.dumps(value)
    except (TypeError, ValueError):
        return str(value)


def _counts(values: Sequence[int]) -> Iterator[tuple[int, int]]:
    seen: dict[int, int] = {}
    for value in values:
        seen[value] = seen.get(value, 0) + 1
    return iter(seen.items())
