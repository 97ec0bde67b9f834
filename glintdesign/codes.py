"""ID code families for GlintMarkers: Hamming distance, rotations, and a search for large families.

The ID of a marker is the pattern of filled interior (non-corner) cells of its N×N grid, read in
the marker frame as printed (seen from the front, ``docs/frames.md``): bit i is the i-th
non-corner cell in row-major order. The corneal mirror flips the pattern; the reader undoes that
flip deterministically before decoding, so codes are defined *as printed*, never as seen in the
cornea.

A family is a set of codes that keeps a minimum Hamming distance d. With d = 1 (the paper's 32
codes on a 3×3 grid) one missed or extra glint turns an ID into another valid ID. With d ≥ 2 a
single glint error is detected, with d ≥ 3 it is corrected. Two extra constraints are offered:

*rotation-aware*
    every code is ≥ d from every quarter-turn of every code of the family, itself included, so
    a reader that takes the wrong corner for the orientation anchor cannot produce a valid ID
    (AprilTag and ArUco build their dictionaries this way). See :func:`rotate_code` for exactly
    how a turned view maps cells.
*constant weight*
    every code has the same number of dots, so any single missed or extra glint changes the
    count and is detected whatever d is.

:func:`search_family` finds a large family deterministically: known optimal constructions
(Julin's (12,144,4) code from the Steiner system S(5,6,12), the Nordstrom–Robinson (16,256,6)
code, shortened and punctured) and the greedy lexicode seed a conflict graph whose maximum
independent set is the family; an iterated (1,2)-swap local search then tries to grow it within
an iteration and time budget. Without the extra constraints it reaches the exact values
A(5,2) = 16, A(5,3) = 4, A(12,3) = 256, A(12,4) = 144 and A(12,5) = 32.

Examples
--------
>>> rotate_code(0b00001, grid=3, quarter_turns=1)  # cell (0,1) turns clockwise to (1,2)
8
>>> family = search_family(FamilySpec(grid=3, min_distance=3))
>>> len(family.codes), family.min_distance
(4, 3)
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np

from glintdesign.design import design_layout
from glintmarkers.dictionary import MarkerDictionary, rotate_codes, rotation_sources
from glintmarkers.errors import UsageError
from glintmarkers.layout import MIN_GRID, Corner, bit_cells, bit_count
from glintmarkers.library import LayoutLibrary

#: Largest grid whose family is searched exhaustively (12 ID bits, 4096 words).
MAX_SEARCH_GRID = 4

#: Exact A(n, d) for odd d and n ≤ 12 (MacWilliams & Sloane, Table A; Brouwer's tables).
#: Even d follows from A(n, 2t) = A(n − 1, 2t − 1).
_EXACT_ODD: dict[int, dict[int, int]] = {
    3: {3: 2, 4: 2, 5: 4, 6: 8, 7: 16, 8: 20, 9: 40, 10: 72, 11: 144, 12: 256},
    5: {5: 2, 6: 2, 7: 2, 8: 4, 9: 6, 10: 12, 11: 24, 12: 32},
    7: {7: 2, 8: 2, 9: 2, 10: 2, 11: 4, 12: 4},
    9: {9: 2, 10: 2, 11: 2, 12: 2},
    11: {11: 2, 12: 2},
}

#: Exact A(n, d, w) used as stopping targets (the Steiner system S(5,6,12) attains the first).
_EXACT_CONSTANT_WEIGHT: dict[tuple[int, int, int], int] = {(12, 4, 6): 132}


# ---- cells, distance and rotations ------------------------------------------------------------
def interior_cells(grid: int) -> tuple[tuple[int, int], ...]:
    """The ID cells of an N×N grid in bit order (row-major, the four corners skipped)."""
    return bit_cells(grid)


def hamming(a: int, b: int) -> int:
    """The Hamming distance of two codes: the number of cells where one has a dot and the other not."""
    return (a ^ b).bit_count()


def rotate_code(code: int, grid: int, quarter_turns: int = 1) -> int:
    """The code of the dot pattern turned ``quarter_turns`` × 90° clockwise, read in the upright frame.

    After the turn the orientation anchor sits at another corner (bottom-right after one turn).
    A reader that mistakes the plain corner now at the top-right for the anchor reads exactly
    this code, which is why a rotation-aware family keeps it ≥ d from every valid code.

    Examples
    --------
    >>> rotate_code(0b00001, grid=3)   # top edge cell → right edge cell (bit 3)
    8
    >>> rotate_code(rotate_code(5, 4, 1), 4, 3)
    5
    """
    return sum(1 << i for i, source in enumerate(rotation_sources(grid, quarter_turns)) if code >> source & 1)


def mirror_code(code: int, grid: int) -> int:
    """The code of the dot pattern flipped left–right, cell (r, c) → (r, N−1−c).

    The cornea shows a marker this way round (its reflection flips handedness; the anchor of a
    top-right layout appears at the top-left). Codes are defined as printed, so a reader that
    reads the cornea's pattern as if it were a direct view must apply this to get the code.

    >>> mirror_code(0b00001, grid=3)   # the top edge cell stays; (1,0) ↔ (1,2) swap
    1
    >>> mirror_code(0b00010, grid=3)
    8
    """
    cells = interior_cells(grid)
    index = {cell: i for i, cell in enumerate(cells)}
    return sum(1 << index[(row, grid - 1 - col)] for i, (row, col) in enumerate(cells) if code >> i & 1)


def pairwise_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamming distances between every code of ``a`` and every code of ``b`` (shape (len a, len b))."""
    a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
    small = np.uint16 if max(a.max(initial=0), b.max(initial=0)) < 1 << 16 else np.int64  # 4× less memory
    return np.bitwise_count(a.astype(small)[:, None] ^ b.astype(small)[None, :])


def distance_histogram(codes: tuple[int, ...] | list[int] | np.ndarray) -> dict[int, int]:
    """How many unordered pairs of distinct codes lie at each Hamming distance (recomputed, never assumed)."""
    codes = np.asarray(codes, dtype=np.int64)
    counts = np.bincount(pairwise_distances(codes, codes).ravel())
    if len(counts):
        counts[0] -= len(codes)  # the diagonal
    return {distance: int(pairs) // 2 for distance, pairs in enumerate(counts) if pairs}


def min_distance(codes: tuple[int, ...] | list[int] | np.ndarray) -> int | None:
    """The smallest Hamming distance between two distinct codes; ``None`` for fewer than two codes."""
    histogram = distance_histogram(codes)
    return min(histogram) if histogram else None


def rotation_distance(codes: tuple[int, ...] | list[int] | np.ndarray, grid: int) -> int | None:
    """The smallest distance from any code to any quarter-turn of any code (itself included, turns ≠ 0).

    Together with :func:`min_distance` (turn 0, distinct codes) this is what a rotation-aware
    family guarantees; ``None`` when the grid has no ID bits.
    """
    codes = np.asarray(codes, dtype=np.int64)
    if len(codes) == 0 or bit_count(grid) == 0:
        return None
    return int(min(pairwise_distances(codes, rotate_codes(codes, grid, k)).min() for k in (1, 2, 3)))


# ---- family specification and result ---------------------------------------------------------
@dataclass(frozen=True)
class FamilySpec:
    """What a code family must guarantee.

    Parameters
    ----------
    grid : int
        N of the N×N grid (2–4 for searched families); N² − 4 ID bits.
    min_distance : int
        d: every two codes differ in at least d cells (1 = every code allowed).
    rotation_aware : bool
        Also keep every code ≥ d from every quarter-turn of every code, itself included.
    constant_weight : int or None
        Every code has exactly this many bit dots (corners not counted).
    """

    grid: int
    min_distance: int = 1
    rotation_aware: bool = False
    constant_weight: int | None = None

    def __post_init__(self) -> None:
        if not MIN_GRID <= self.grid <= MAX_SEARCH_GRID:
            raise UsageError(
                f"code families are searched for grids {MIN_GRID}–{MAX_SEARCH_GRID} "
                f"(a {self.grid}×{self.grid} grid has {bit_count(self.grid)} ID bits, too many words to search)"
            )
        if self.min_distance < 1:
            raise UsageError(f"minimum distance must be at least 1, got {self.min_distance}")
        if self.constant_weight is not None and not 0 <= self.constant_weight <= self.n_bits:
            raise UsageError(
                f"constant weight must be between 0 and {self.n_bits} for a {self.grid}×{self.grid} grid, "
                f"got {self.constant_weight}"
            )

    @property
    def n_bits(self) -> int:
        """The code length: N² − 4 interior cells."""
        return bit_count(self.grid)

    def describe(self) -> str:
        """A one-line description: ``4×4, d ≥ 4, rotation-aware, 6 dots``."""
        parts = [f"{self.grid}×{self.grid}", f"d ≥ {self.min_distance}"]
        if self.rotation_aware:
            parts.append("rotation-aware")
        if self.constant_weight is not None:
            parts.append(f"{self.constant_weight} bit dots each")
        return ", ".join(parts)


@dataclass(frozen=True)
class CodeFamily:
    """A searched family and how it was found.

    ``best_known`` is the exact A(n, d) or A(n, d, w) where it is known (not for rotation-aware
    families); ``method``
    names the seed the result grew from and whether local search improved it.
    """

    spec: FamilySpec
    codes: tuple[int, ...]
    method: str
    best_known: int | None
    iterations: int
    seconds: float
    stopped_by_time: bool

    @property
    def size(self) -> int:
        return len(self.codes)

    @property
    def histogram(self) -> dict[int, int]:
        """Pairs of codes per Hamming distance, recomputed from :attr:`codes`."""
        return distance_histogram(self.codes)

    @property
    def min_distance(self) -> int | None:
        return min_distance(self.codes)

    @property
    def rotation_distance(self) -> int | None:
        return rotation_distance(self.codes, self.spec.grid)

    @property
    def is_optimal(self) -> bool:
        """Whether the family reaches the exact A(n, d) or A(n, d, w) (unknown for rotation-aware ones)."""
        return self.best_known is not None and self.size >= self.best_known


def best_known_size(n_bits: int, d: int, weight: int | None = None) -> int | None:
    """The exact maximum size A(n, d) (or A(n, d, w) for constant weight w), where tabulated.

    Constant weight: distances are even, so d rounds up to even; d ≤ 2 allows all C(n, w) words;
    A(12, 4, 6) = 132 (the hexads of S(5,6,12) meet the Johnson bound ⌊12/6 · A(11, 4, 5)⌋ = 2 · 66).
    """
    if weight is not None:
        d += d % 2
        if d <= 2:
            return math.comb(n_bits, weight)
        if d > 2 * min(weight, n_bits - weight):
            return 1
        return _EXACT_CONSTANT_WEIGHT.get((n_bits, d, weight))
    if d <= 1:
        return 1 << n_bits
    if d > n_bits:
        return 1
    if d == 2:
        return 1 << (n_bits - 1)
    if d % 2 == 0:
        n_bits, d = n_bits - 1, d - 1
    return _EXACT_ODD.get(d, {}).get(n_bits)


# ---- known constructions ----------------------------------------------------------------------
def _to_ints(rows: np.ndarray) -> np.ndarray:
    """Binary rows (bit 0 first) as integers."""
    return (rows.astype(np.int64) << np.arange(rows.shape[1], dtype=np.int64)).sum(axis=1)


@cache
def julin_code() -> tuple[int, ...]:
    """Julin's (12, 144, 4) code: the 132 hexads of S(5,6,12), a perfect matching of pairs and their complements.

    The hexads are the supports of the weight-6 words of the extended ternary Golay code. Two
    hexads share at most 4 points (distance ≥ 4); a weight-2 word is ≥ 4 from any hexad; pairs of
    a matching are disjoint (distance 4); complements keep all these distances.
    """
    paley = np.array(
        [
            [0, 1, 1, 1, 1, 1],
            [1, 0, 1, 2, 2, 1],
            [1, 1, 0, 1, 2, 2],
            [1, 2, 1, 0, 1, 2],
            [1, 2, 2, 1, 0, 1],
            [1, 1, 2, 2, 1, 0],
        ]
    )
    generator = np.hstack([np.eye(6, dtype=int), paley])
    messages = np.array(list(itertools.product(range(3), repeat=6)))
    words = messages @ generator % 3
    support = words != 0
    hexads = np.unique(_to_ints(support[support.sum(axis=1) == 6]))
    pairs = np.array([3 << (2 * i) for i in range(6)], dtype=np.int64)
    complements = pairs ^ ((1 << 12) - 1)
    return tuple(sorted(np.concatenate([hexads, pairs, complements]).tolist()))


@cache
def nordstrom_robinson_code() -> tuple[int, ...]:
    """The Nordstrom–Robinson (16, 256, 6) code: the Gray image of the Z4 octacode.

    Generator of the octacode (Hammons, Kumar, Calderbank, Sloane & Solé 1994); the Gray map
    0→00, 1→01, 2→11, 3→10 turns Lee distance into Hamming distance.
    """
    octacode = np.array([[1, 0, 0, 0, 3, 1, 2, 1], [0, 1, 0, 0, 1, 2, 3, 1], [0, 0, 1, 0, 3, 3, 3, 2], [0, 0, 0, 1, 2, 3, 1, 1]])
    messages = np.array(list(itertools.product(range(4), repeat=4)))
    gray = np.array([[0, 0], [0, 1], [1, 1], [1, 0]])
    return tuple(sorted(_to_ints(gray[messages @ octacode % 4].reshape(len(messages), 16)).tolist()))


#: Parent codes (length, distance, words) that shortening and puncturing turn into good short codes.
def _parents() -> tuple[tuple[str, int, int, tuple[int, ...]], ...]:
    return (
        ("Julin (12,144,4)", 12, 4, julin_code()),
        ("Nordstrom-Robinson (16,256,6)", 16, 6, nordstrom_robinson_code()),
    )


def puncture(words: np.ndarray, length: int) -> np.ndarray:
    """Delete the last coordinate: length − 1, distance drops by at most 1, size kept when d ≥ 2."""
    return np.unique(np.asarray(words, dtype=np.int64) & ((1 << (length - 1)) - 1))


def shorten(words: np.ndarray, length: int) -> np.ndarray:
    """Keep the words with the more common value in the last coordinate and delete it (distance kept)."""
    words = np.asarray(words, dtype=np.int64)
    top = (words >> (length - 1)) & 1
    value = int(np.count_nonzero(top) > len(words) // 2)
    return words[top == value] & ((1 << (length - 1)) - 1)


def derived_constructions(n_bits: int, d: int) -> list[tuple[str, np.ndarray]]:
    """Codes of length ``n_bits`` and distance ≥ ``d`` derived from the parent codes.

    Each parent (N, M, D) with D ≥ d and N ≥ n is punctured min(D − d, N − n) times (size kept)
    and shortened the remaining times (size at least halved each time).
    """
    out = []
    for name, length, distance, words in _parents():
        if distance < d or length < n_bits:
            continue
        punctures = min(distance - d, length - n_bits)
        shortenings = length - n_bits - punctures
        current = np.asarray(words, dtype=np.int64)
        for _ in range(shortenings):
            current = shorten(current, length)
            length -= 1
        for _ in range(punctures):
            current = puncture(current, length)
            length -= 1
        steps = [f"{label} {count}×" for label, count in (("shortened", shortenings), ("punctured", punctures)) if count]
        out.append((", ".join([name, *steps]), current))
    return out


# ---- the conflict graph -----------------------------------------------------------------------
@dataclass(frozen=True)
class ConflictGraph:
    """Vertices are the admissible codes (for rotation-aware families, one per rotation orbit);
    two vertices conflict when some quarter-turn of one lies closer than d to the other.

    A family is an independent set of this graph.
    """

    words: np.ndarray
    lookup: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray

    def __len__(self) -> int:
        return len(self.words)

    def neighbours(self, vertex: int) -> np.ndarray:
        return self.indices[self.indptr[vertex] : self.indptr[vertex + 1]]

    def vertices_of(self, words: np.ndarray) -> np.ndarray:
        """The vertices of ``words`` (inadmissible words dropped), first occurrence order."""
        vertices = self.lookup[np.asarray(words, dtype=np.int64)]
        vertices = vertices[vertices >= 0]
        _, first = np.unique(vertices, return_index=True)
        return vertices[np.sort(first)]


def error_patterns(n_bits: int, max_weight: int) -> np.ndarray:
    """Every word of weight ≤ ``max_weight``: the XOR patterns of up to that many cell errors."""
    words = np.arange(1 << n_bits, dtype=np.int64)
    return words[np.bitwise_count(words) <= max_weight]


def conflict_graph(spec: FamilySpec) -> ConflictGraph:
    """Build the :class:`ConflictGraph` of a family specification (vectorised)."""
    n_bits, d = spec.n_bits, spec.min_distance
    words = np.arange(1 << n_bits, dtype=np.int64)
    admissible = np.ones(len(words), dtype=bool)
    if spec.constant_weight is not None:
        admissible &= np.bitwise_count(words) == spec.constant_weight
    representative = words
    if spec.rotation_aware:
        turned = [rotate_codes(words, spec.grid, k) for k in (1, 2, 3)]
        for other in turned:
            admissible &= np.bitwise_count(words ^ other) >= d
        representative = np.minimum.reduce([words, *turned])
    reps = np.unique(representative[admissible])
    lookup = np.full(len(words), -1, dtype=np.int64)
    lookup[words[admissible]] = np.searchsorted(reps, representative[admissible])
    near = lookup[reps[:, None] ^ error_patterns(n_bits, d - 1)[None, :]]
    near[near == np.arange(len(reps))[:, None]] = -1
    near.sort(axis=1)
    keep = near >= 0
    keep[:, 1:] &= near[:, 1:] != near[:, :-1]  # a rotation orbit may be near through several members
    indptr = np.concatenate([[0], np.cumsum(keep.sum(axis=1))])
    return ConflictGraph(reps, lookup, indptr, near[keep])


def greedy_independent_set(graph: ConflictGraph, order: np.ndarray) -> np.ndarray:
    """Take every vertex in ``order`` that conflicts with none taken so far (the lexicode for 0, 1, 2, ...)."""
    blocked = np.zeros(len(graph), dtype=bool)
    chosen = []
    for vertex in order.tolist():
        if not blocked[vertex]:
            chosen.append(vertex)
            blocked[vertex] = True
            blocked[graph.neighbours(vertex)] = True
    return np.array(chosen, dtype=np.int64)


class _SwapSearch:
    """Iterated local search for a large independent set (Andrade, Resende & Werneck 2012, simplified).

    A (1,2)-swap takes out one vertex of the set and puts in two non-adjacent vertices whose only
    neighbour in the set it was; perturbations force a random outside vertex in. The random
    generator is seeded, so a run with the same iteration count is reproducible.
    """

    def __init__(self, graph: ConflictGraph, start: np.ndarray, seed: int):
        self.graph = graph
        self.adjacent = np.zeros((len(graph), len(graph)), dtype=bool)
        for vertex in range(len(graph)):
            self.adjacent[vertex, graph.neighbours(vertex)] = True
        self.inside = np.zeros(len(graph), dtype=bool)
        self.tight = np.zeros(len(graph), dtype=np.int64)
        self.rng = np.random.default_rng(seed)
        for vertex in start.tolist():
            self._add(vertex)

    def _add(self, vertex: int) -> None:
        self.inside[vertex] = True
        self.tight[self.graph.neighbours(vertex)] += 1

    def _remove(self, vertex: int) -> None:
        self.inside[vertex] = False
        self.tight[self.graph.neighbours(vertex)] -= 1

    def _fill(self) -> None:
        free = np.flatnonzero(~self.inside & (self.tight == 0))
        while len(free):
            self._add(int(free[0]))
            free = free[~self.adjacent[free[0], free] & (free != free[0])]

    def _improve_once(self) -> bool:
        for vertex in self.rng.permutation(np.flatnonzero(self.inside)).tolist():
            neighbours = self.graph.neighbours(vertex)
            loose = neighbours[self.tight[neighbours] == 1]
            if len(loose) < 2:
                continue
            apart = ~self.adjacent[np.ix_(loose, loose)]
            np.fill_diagonal(apart, False)
            hits = np.argwhere(apart)
            if len(hits):
                self._remove(vertex)
                self._add(int(loose[hits[0, 0]]))
                self._add(int(loose[hits[0, 1]]))
                self._fill()
                return True
        return False

    def local_optimum(self) -> None:
        self._fill()
        while self._improve_once():
            pass

    def perturb(self) -> None:
        outside = np.flatnonzero(~self.inside)
        if not len(outside):
            return
        vertex = int(self.rng.choice(outside))
        for neighbour in self.graph.neighbours(vertex)[self.inside[self.graph.neighbours(vertex)]].tolist():
            self._remove(neighbour)
        self._add(vertex)

    def snapshot(self) -> tuple[np.ndarray, np.ndarray]:
        return self.inside.copy(), self.tight.copy()

    def restore(self, state: tuple[np.ndarray, np.ndarray]) -> None:
        self.inside, self.tight = state[0].copy(), state[1].copy()


# ---- the search -------------------------------------------------------------------------------
#: Local-search rounds after the seeds (deterministic for a given seed).
DEFAULT_ITERATIONS = 2000
#: Wall-clock cap on the local search, seconds (a run cut by it says so in ``stopped_by_time``).
DEFAULT_TIME_BUDGET_S = 20.0


def search_family(
    spec: FamilySpec,
    *,
    iterations: int = DEFAULT_ITERATIONS,
    time_budget_s: float = DEFAULT_TIME_BUDGET_S,
    seed: int = 0,
    progress: Callable[[int, int, str], None] | None = None,
) -> CodeFamily:
    """Find a large code family meeting ``spec``, deterministically.

    ``progress(round, iterations, "N codes")`` is called about a hundred times during the local
    search (it may take its whole time budget).

    Seeds: the greedy lexicode (codes in increasing order) and, for each known construction
    (:func:`derived_constructions`), a greedy pass that takes the construction's codes first.
    The largest seed is then grown by iterated (1,2)-swap local search for ``iterations`` rounds
    or ``time_budget_s`` seconds, whichever ends first, unless it already reaches the exact
    A(n, d). Codes are returned in increasing order.

    Examples
    --------
    >>> search_family(FamilySpec(grid=4, min_distance=4)).size
    144
    """
    start = time.perf_counter()
    graph = conflict_graph(spec)
    target = None if spec.rotation_aware else best_known_size(spec.n_bits, spec.min_distance, spec.constant_weight)
    everything = np.arange(len(graph), dtype=np.int64)
    seeds = [("greedy lexicode", everything)]
    for name, words in derived_constructions(spec.n_bits, spec.min_distance):
        first = graph.vertices_of(words)
        rest = np.setdiff1d(everything, first, assume_unique=True)
        seeds.append((name, np.concatenate([first, rest])))
    method, chosen = max(((name, greedy_independent_set(graph, order)) for name, order in seeds), key=lambda item: len(item[1]))
    rounds, cut = 0, False
    if len(graph) and (target is None or len(chosen) < target) and iterations > 0:
        found = len(chosen)
        budget = time_budget_s - (time.perf_counter() - start)
        chosen, rounds, cut = _grow(graph, chosen, iterations, budget, seed, target, progress)
        if len(chosen) > found:
            method += f" + (1,2)-swap local search ({found} → {len(chosen)})"
    codes = tuple(sorted(graph.words[chosen].tolist()))
    return CodeFamily(spec, codes, method, target, rounds, time.perf_counter() - start, cut)


def _grow(
    graph: ConflictGraph,
    chosen: np.ndarray,
    iterations: int,
    budget_s: float,
    seed: int,
    target: int | None,
    progress: Callable[[int, int, str], None] | None = None,
) -> tuple[np.ndarray, int, bool]:
    deadline = time.perf_counter() + budget_s
    search = _SwapSearch(graph, chosen, seed)
    search.local_optimum()
    best = search.snapshot()
    rounds = 0
    every = max(1, iterations // 100)
    while rounds < iterations:
        if progress is not None and rounds % every == 0:
            progress(rounds, iterations, f"{int(best[0].sum())} codes")
        if time.perf_counter() > deadline:
            return np.flatnonzero(best[0]), rounds, True
        rounds += 1
        search.perturb()
        search.local_optimum()
        size, best_size = int(search.inside.sum()), int(best[0].sum())
        if size > best_size:
            best = search.snapshot()
            if target is not None and size >= target:
                break
        elif size < best_size and search.rng.random() < 0.5:
            search.restore(best)
    return np.flatnonzero(best[0]), rounds, False


def verify_family(codes: tuple[int, ...] | list[int], spec: FamilySpec) -> list[str]:
    """What ``codes`` break of ``spec`` (an empty list when nothing), recomputed from the codes themselves."""
    problems = []
    if len(set(codes)) != len(codes):
        problems.append("a code appears twice")
    if any(not 0 <= code < 1 << spec.n_bits for code in codes):
        problems.append(f"a code is outside 0..{(1 << spec.n_bits) - 1}")
    found = min_distance(codes)
    if found is not None and found < spec.min_distance:
        problems.append(f"minimum distance {found} < {spec.min_distance}")
    if spec.rotation_aware:
        turned = rotation_distance(codes, spec.grid)
        if turned is not None and turned < spec.min_distance:
            problems.append(f"a quarter-turn of a code lies {turned} < {spec.min_distance} from a code")
    if spec.constant_weight is not None and any(code.bit_count() != spec.constant_weight for code in codes):
        problems.append(f"not every code has {spec.constant_weight} bit dots")
    return problems


# ---- families as libraries ---------------------------------------------------------------------
def family_library(
    family: CodeFamily,
    *,
    span: float | None = None,
    pitch: float | None = None,
    patch_diameter: float | None = None,
    anchor_diameter: float | None = None,
    anchor_corner: Corner = Corner.TOP_RIGHT,
    min_gap: float | None = None,
    name_prefix: str = "",
    library_name: str = "",
) -> LayoutLibrary:
    """One layout per code of ``family`` (IDs 0..n−1 in code order), sized by :func:`design_layout`.

    Lengths are millimetres; unset patch sizes follow the paper's variant for the pitch. The
    library declares the family as its grid's marker dictionary, with how it was found, so its
    distance travels with it (and is re-verified by every reader).
    """
    layouts = tuple(
        design_layout(
            grid=family.spec.grid,
            span=span,
            pitch=pitch,
            patch_diameter=patch_diameter,
            anchor_diameter=anchor_diameter,
            code=code,
            anchor_corner=anchor_corner,
            name=f"{name_prefix}{index}" if name_prefix else "",
            layout_id=index,
            min_gap=min_gap,
        )[0]
        for index, code in enumerate(family.codes)
    )
    made = f"glint-design codes ({family.spec.describe()}): {family.method}, {family.iterations} local-search rounds" + (
        ", cut short by the time budget" if family.stopped_by_time else ""
    )
    dictionary = MarkerDictionary(
        grid=family.spec.grid, codes=family.codes, anchor_corner=anchor_corner, name=library_name, provenance=made
    )
    return LayoutLibrary(
        layouts,
        name=library_name,
        description=f"code family {family.spec.describe()}: {family.method}",
        dictionaries=(dictionary,),
    )
