"""Time the code-family searches against a baseline measured in the same run.

Baseline: building the 4×4 d ≥ 4 conflict graph and taking the greedy lexicode (128 codes).
Each family is searched with the default budget (2000 local-search rounds, 20 s cap); the table
prints size, known optimum, seconds and the ratio to the baseline. The issue's bar: the 4×4
d = 4 searches finish in under 30 s on this machine.

Run: ``python benchmarks/bench_codes.py``
"""

from __future__ import annotations

import time

import numpy as np

from glintdesign import codes

FAMILIES = (
    codes.FamilySpec(3, 2),
    codes.FamilySpec(3, 3),
    codes.FamilySpec(3, 2, rotation_aware=True),
    codes.FamilySpec(3, 2, constant_weight=2),
    codes.FamilySpec(4, 3),
    codes.FamilySpec(4, 4),
    codes.FamilySpec(4, 5),
    codes.FamilySpec(4, 3, rotation_aware=True),
    codes.FamilySpec(4, 4, rotation_aware=True),
    codes.FamilySpec(4, 5, rotation_aware=True),
    codes.FamilySpec(4, 4, constant_weight=6),
    codes.FamilySpec(4, 4, rotation_aware=True, constant_weight=6),
)


def baseline_seconds() -> float:
    start = time.perf_counter()
    graph = codes.conflict_graph(codes.FamilySpec(4, 4))
    size = len(codes.greedy_independent_set(graph, np.arange(len(graph))))
    assert size == 128
    return time.perf_counter() - start


def main() -> None:
    base = min(baseline_seconds() for _ in range(3))
    print(f"baseline (4×4 d≥4 graph + greedy lexicode, 128 codes): {base:.3f} s")
    print(f"{'family':<44} {'size':>5} {'known':>6} {'seconds':>8} {'× baseline':>11}  method")
    worst_d4 = 0.0
    for spec in FAMILIES:
        family = codes.search_family(spec)
        assert not codes.verify_family(family.codes, spec)
        if spec.grid == 4 and spec.min_distance == 4:
            worst_d4 = max(worst_d4, family.seconds)
        known = "" if family.best_known is None else str(family.best_known)
        print(
            f"{spec.describe():<44} {family.size:>5} {known:>6} {family.seconds:>8.2f} {family.seconds / base:>11.1f}  {family.method}"
        )
    verdict = "under" if worst_d4 < 30.0 else "OVER"
    print(f"slowest 4×4 d ≥ 4 search: {worst_d4:.2f} s ({verdict} the 30 s bar)")


if __name__ == "__main__":
    main()
