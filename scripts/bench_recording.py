"""What recording costs: ``sims/paper.py``-equivalent runs with and without the Rerun sink.

Usage::

    python scripts/bench_recording.py [--repeats 5] [--plants ode,mujoco,manipulator]
                                      [--duration 20] [--dt 1e-3] [--case C1] [--json PATH]

For each plant, ``scenarios.run`` on the seed scenario with a Recorder sink built as
``sims/paper.py`` builds it, against the same run without one, interleaved; the overhead is the
median over repeats of recorded / plain - 1 (see ``scripts/benchlib/bench_recording.py``,
whose command line this is). The target is <= 15%.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
from pathlib import Path

from benchlib import bench_recording as bench

from clfadapt.io.outputs import check_cli, write_text
from clfadapt.run.scenarios import plants


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--plants", default=",".join(plants()))
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--dt", type=float, default=1e-3)
    p.add_argument("--case", default="C1")
    p.add_argument("--chunk", type=int, default=None,
                   help="samples per sink call (default: simulate_ode's / simulate_engine's)")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--force", action="store_true",
                   help="replace an existing --json that is not JSON")
    args = p.parse_args(argv)
    if not check_cli("bench_recording.py", [("--json", args.json)], force=args.force,
                     kinds={"--json": "json"}):
        return 2
    try:
        out = bench.run_overhead(args.repeats, [s for s in args.plants.split(",") if s],
                                 args.duration, args.dt, args.case, args.chunk)
    except bench.BenchError as exc:
        raise SystemExit(str(exc)) from None
    print(bench.table(out))
    if args.json is not None:
        write_text(args.json, json.dumps(out, indent=2) + "\n")
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
