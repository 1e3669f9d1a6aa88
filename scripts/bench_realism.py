"""Per-step cost of the sensing and model features on the manipulator.

Usage::

    python scripts/bench_realism.py [--duration 2] [--rounds 5]

See ``scripts/benchlib/bench_realism.py``. The run's setup (a nominal model copy, the
sensor) is included in each run's time, as it is in what ``sims/paper.py`` does.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse

from benchlib import bench_realism


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=2.0, help="sim time per run [s]")
    p.add_argument("--rounds", type=int, default=5)
    a = p.parse_args(argv)
    print(bench_realism.table(bench_realism.measure(a.duration, a.rounds)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
