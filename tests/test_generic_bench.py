"""scripts/bench_generic.py's logic (clfadapt.experiments.generic_bench): every piece of a
control step timed on both paths, on the same states of a real run, into one table."""

from __future__ import annotations

import math

from clfadapt.experiments import generic_bench as GB


def test_per_step_times_every_piece_on_both_paths() -> None:
    rows = GB.per_step(3, 1)
    assert len(rows) >= 4  # readout (twice), law, both, the engine
    assert all(math.isfinite(a) and math.isfinite(b) and a > 0.0 and b > 0.0
               for _, a, b in rows)
    text = GB.table(rows).splitlines()
    assert text[0].startswith("| per step |") and len(text) == 2 + len(rows)
    name, a, b = rows[0]
    assert text[2] == f"| {name} | {a:.1f} | {b:.1f} | {b / a:.1f} |"
