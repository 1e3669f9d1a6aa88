"""Mutation score of the test suite: apply each curated mutant to a temporary copy of the
repository, run the tests that cover the mutated module, report killed / survived / timed out.

Usage::

    python scripts/mutation.py [--json PATH] [--only NAME[,NAME...]] [--module PREFIX]
                               [--jobs N] [--timeout S] [--list] [--self-check] [--no-control]

A benchmark, run by hand (not in CI); run it by module (``--module sim/``) on a busy machine.
The scores per batch: docs/mutation.md. The mutants, the runner and what "stale" means:
tests/mutants/harness.py (and the lists beside it in tests/mutants/).
The working tree is never modified. Exit status: 0 when every mutant that ran was killed, 1 if
one survived, timed out, is stale or ambiguous, 2 on bad arguments, 3 when the unmutated tests
fail (the control run).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  # the checkout this script belongs to
sys.path.insert(0, str(ROOT / "tests"))  # the mutants are test tooling: tests/mutants

from mutants import harness as MU  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mutation.py", description=__doc__.splitlines()[0])
    p.add_argument("--json", type=Path, help="write every outcome and the score here")
    p.add_argument("--only", help="comma-separated mutant names (default: all)")
    p.add_argument("--module", help="only the mutants of files under clfadapt/ that start with "
                   "this (e.g. taskspace/fault, sim/, io/outputs.py): a batch by module")
    p.add_argument("--timeout", type=float, default=600.0,
                   help="seconds per mutant before it counts as timed out (default 600)")
    p.add_argument("--jobs", type=int, default=1,
                   help="mutants run at once (default 1; at most the free cores)")
    p.add_argument("--list", action="store_true", help="list the mutants and exit")
    p.add_argument("--self-check", action="store_true",
                   help="show that the copy is what gets tested, then exit")
    p.add_argument("--no-control", action="store_true",
                   help="skip the control run (the mutants' test files on an unmutated copy)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.list:
        for m in MU.MUTANTS:
            n = MU.count(m, ROOT)
            state = "ok" if n == 1 else ("stale" if n <= 0 else f"ambiguous ({n})")
            print(f"{m.name:28s} {m.file.removeprefix('clfadapt/'):28s} {state:10s} "
                  f"{m.description}")
        return 0
    if args.self_check:
        res = MU.self_check(ROOT)
        print(res)
        return 0 if res["ok"] else 1
    try:
        mutants = MU.select(args.only.split(",") if args.only else None)
    except KeyError as exc:
        print(f"mutation.py: error: unknown mutant(s): {exc.args[0]}", file=sys.stderr)
        return 2
    if args.module:
        mutants = [m for m in mutants if m.file.startswith("clfadapt/" + args.module)]
        if not mutants:
            print(f"mutation.py: error: no mutant under clfadapt/{args.module}", file=sys.stderr)
            return 2
    if not args.timeout > 0:
        print("mutation.py: error: --timeout must be positive", file=sys.stderr)
        return 2
    if args.jobs < 1:
        print("mutation.py: error: --jobs must be positive", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    if not args.no_control:
        status, failed, secs = MU.control_run(mutants, ROOT)
        if status != "passed":
            print(f"mutation.py: the unmutated tests do not pass ({status}: {failed}); "
                  "fix that first", file=sys.stderr)
            return 3
        print(f"control run: the unmutated tests pass ({secs:.0f} s)", flush=True)
    print(f"{len(mutants)} mutants, each in a temporary copy of {ROOT}", flush=True)
    outcomes = MU.run_all(mutants, ROOT, timeout_s=args.timeout, jobs=args.jobs,
                          report=lambda o: print(MU.format_line(o), flush=True))
    wall = time.perf_counter() - t0
    print()
    print(MU.format_table(outcomes))
    print(f"\nwall {wall:.0f} s")
    if args.json is not None:
        MU.write_json(args.json, outcomes, {"wall_s": round(wall, 1), "jobs": args.jobs,
                                            "python": platform.python_version(),
                                            "timeout_s": args.timeout})
    s = MU.score(outcomes)["counts"]
    return 0 if s["killed"] == len(outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
