"""Per-step cost of the closed loop against a bare ``mj_step`` (issue 4, part 4).

Usage::

    python scripts/bench_speed.py [--steps 20000] [--block 1000] [--loop-block 2000]
                                  [--clock {wall,cpu}] [--json PATH]

The items, how they are interleaved and what the ratios mean: see
``scripts/benchlib/bench.py`` (this is its command line). The key figure,
``closed_loop_over_bare_step``, is ``simulate_engine, 20 s run`` / ``mj_step`` on the
manipulator. ``--clock cpu`` times with ``time.process_time`` (CPU time of this process, all
threads: excludes the time the OS gives other processes, which a shared machine has plenty of).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # 2x2 algebra: threads only compete
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
from pathlib import Path

from benchlib import bench

from clfadapt.io.outputs import check_cli, write_text


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=20_000, help="steps per item (>= 10000)")
    p.add_argument("--block", type=int, default=1000, help="calls per block (micro items)")
    p.add_argument("--loop-block", type=int, default=2000, help="steps per simulate_* call")
    p.add_argument("--clock", choices=list(bench.CLOCKS), default="wall")
    p.add_argument("--json", type=Path, default=None, help="write the figures here")
    p.add_argument("--force", action="store_true",
                   help="replace an existing --json that is not JSON")
    args = p.parse_args(argv)
    if not check_cli("bench_speed.py", [("--json", args.json)], force=args.force,
                     kinds={"--json": "json"}):
        return 2
    if args.steps < 10_000:
        p.error("--steps must be >= 10000")
    out = bench.run_speed(args.steps, args.block, args.loop_block, args.clock)
    print(bench.table(out))
    if args.json is not None:
        write_text(args.json, json.dumps(out, indent=2) + "\n")
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
