"""scripts/bench_generic.py's logic (clfadapt.experiments.generic_bench): every piece of a
control step timed on both paths, on the same states of a real run, into one table."""

from __future__ import annotations

import math

from clfadapt.experiments import generic_bench as GB


def test_per_step_times_every_piece_on_both_paths() -> None:
    rows = GB.per_step(3, 1)
    assert len(rows) >= 4  # readout (twice), law, both, the engine
    assert all(math.isfinite(a) and math.isfinite(b) for _, a, b in rows)
    # the law's and the engine's rows are timings; the readout rows are differences of two
    # timings (a readout after mj_step1, less mj_step1 alone), which a loaded machine can
    # put at or below zero (.ci/run once did): their sign is not behaviour
    by = {name: (a, b) for name, a, b in rows}
    assert min(by["law (Prop. 1, friction model)"]) > 0.0
    assert min(by["engine mj_step1 + mj_step2 (both)"]) > 0.0
    (ra, _), (_, rb), (la, lb) = (by["readout (after mj_step1)"],
                                  by["readout, generic with its own forward"],
                                  by["law (Prop. 1, friction model)"])
    assert by["readout + law"] == (ra + la, rb + lb)
    text = GB.table(rows).splitlines()
    assert text[0].startswith("| per step |") and len(text) == 2 + len(rows)
    name, a, b = rows[0]
    assert text[2] == f"| {name} | {a:.1f} | {b:.1f} | {b / a:.1f} |"
