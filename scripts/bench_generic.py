"""The dedicated planar path against the generic one, per step, side by side in one process:
``python scripts/bench_generic.py [--states N] [--repeat R] [--loops SECONDS]``; the logic is
:mod:`clfadapt.experiments.generic_bench`."""

from __future__ import annotations

import argparse

from clfadapt.experiments.generic_bench import loops, per_step, table


def main() -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--states", type=int, default=200, help="states of the run (default 200)")
    p.add_argument("--repeat", type=int, default=5, help="passes, the best kept (default 5)")
    p.add_argument("--loops", type=float, default=0.0,
                   help="also time whole runs of this many seconds (default 0: not)")
    a = p.parse_args()
    rows = per_step(a.states, a.repeat)
    if a.loops > 0.0:
        rows += loops(a.loops)
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
