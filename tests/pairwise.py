"""A pairwise covering of test factors (greedy, AETG style, a fixed seed): the rows of the
compiled-step comparisons (tests/test_compiled_estimator.py, test_compiled_detect.py,
test_arm_compiled_guards.py), each a dict factor -> value, that together hold every feasible
pair of values of two factors."""

from __future__ import annotations

import itertools
import random
from collections.abc import Callable

Row = dict[str, str]
Pair = tuple[str, str, str, str]


def pairs(c: Row) -> set[Pair]:
    """The pairs (factor a, its value, factor b, its value), a < b, that row ``c`` holds."""
    return {(a, c[a], b, c[b]) for a, b in itertools.combinations(sorted(c), 2)}


def feasible(factors: dict[str, list[str]], valid: Callable[[Row], bool]) -> set[Pair]:
    """Every pair that some valid full row holds."""
    out: set[Pair] = set()
    for vals in itertools.product(*factors.values()):
        c = dict(zip(factors, vals, strict=True))
        if valid(c):
            out |= pairs(c)
    return out


def covering(factors: dict[str, list[str]], valid: Callable[[Row], bool], seed: int,
             tries: int) -> list[Row]:
    """Rows that hold every feasible pair: each new row is the best of ``tries`` random valid
    rows seeded with an uncovered pair."""
    rng = random.Random(seed)
    todo = feasible(factors, valid)
    rows: list[Row] = []
    while todo:
        best, gain = None, -1
        for _ in range(tries):
            a, va, b, vb = rng.choice(sorted(todo))
            c = {k: rng.choice(v) for k, v in factors.items()}
            c[a], c[b] = va, vb
            if not valid(c):
                continue
            g = len(pairs(c) & todo)
            if g > gain:
                best, gain = c, g
        assert best is not None
        rows.append(best)
        todo -= pairs(best)
    return rows
