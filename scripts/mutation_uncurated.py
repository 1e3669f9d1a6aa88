"""Uncurated mutation score: a seeded random sample of cosmic-ray's mutants of taskspace/,
sim/, io/metrics.py and run/, each applied to a temporary copy and run against the test files
that import or name its module.

Usage::

    python scripts/mutation_uncurated.py [--seed S] [-n N] [--json PATH] [--only ID[,ID...]]
                                         [--target PATH ...] [--list] [--no-control]

Needs the ``mutation`` extra (``pip install -e .[mutation]``: cosmic-ray, pinned). A
benchmark, run by hand (not in CI); the score: docs/mutation.md, "Uncurated sample". The
enumeration, the draw, the test selection and the timeouts: tests/mutants/uncurated.py.
``--list`` prints the drawn sample (id, file:line, operator, diff, test files) and runs
nothing. Exit status: 0 when every mutant run was killed, 1 if one survived, 2 on bad
arguments or without cosmic-ray, 3 when the unmutated tests fail (the control run).
"""

from __future__ import annotations

import argparse
import importlib.util
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the mutation tooling lives in tests/mutants

from mutants import uncurated as UC  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mutation_uncurated.py",
                                description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=UC.DEFAULT_SEED,
                   help=f"seed of the draw (default {UC.DEFAULT_SEED})")
    p.add_argument("-n", type=int, default=UC.DEFAULT_N,
                   help=f"mutants drawn (default {UC.DEFAULT_N})")
    p.add_argument("--target", action="append",
                   help="a folder or file under the root to mutate, repeatable (default: "
                   + ", ".join(UC.TARGETS) + ")")
    p.add_argument("--only", help="comma-separated mutant ids of the drawn sample to run")
    p.add_argument("--json", type=Path, help="write every outcome and the score here")
    p.add_argument("--list", action="store_true",
                   help="print the drawn sample and its test files, run nothing")
    p.add_argument("--no-control", action="store_true",
                   help="skip the control run (then each mutant gets 600 s)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.n < 1:
        print("mutation_uncurated.py: error: -n must be positive", file=sys.stderr)
        return 2
    files = UC.target_files(ROOT, tuple(args.target) if args.target else UC.TARGETS)
    if not files:
        print("mutation_uncurated.py: error: no Python file in the targets", file=sys.stderr)
        return 2
    if importlib.util.find_spec("cosmic_ray") is None:
        print("mutation_uncurated.py: error: cosmic-ray is not installed: "
              "pip install -e .[mutation]", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    population = UC.enumerate_mutants(files, ROOT)
    sample, skipped = UC.draw(population, args.n, args.seed, ROOT)
    head = (f"{UC.TOOL} {UC.tool_version()}: {len(population)} mutants in {len(files)} files; "
            f"seed {args.seed}, {len(sample)} drawn (skipped on the way: {skipped or 'none'})")
    print(head, flush=True)
    if args.only:
        want = set(args.only.split(","))
        unknown = want - {m.id for m in sample}
        if unknown:
            print(f"mutation_uncurated.py: error: not in the sample: {', '.join(sorted(unknown))}",
                  file=sys.stderr)
            return 2
        sample = [m for m in sample if m.id in want]
    if args.list:
        for m in sample:
            original, mutated = UC.mutated_source(m, ROOT)
            tests = UC.tests_for(m.file, ROOT)
            print(f"{m.id}\t{m.file}:{m.line}\t{UC.diff_line(original, mutated or original)}"
                  f"\t{' '.join(t.removeprefix('tests/') for t in tests)}")
        return 0
    try:
        outcomes, info = UC.run_sample(sample, ROOT, report=lambda s: print(s, flush=True),
                                       control=not args.no_control)
    except RuntimeError as exc:
        print(f"mutation_uncurated.py: {exc}; fix that first", file=sys.stderr)
        return 3
    wall = time.perf_counter() - t0
    print()
    print(UC.format_table(outcomes))
    print(f"\nwall {wall:.0f} s")
    if args.json is not None:
        UC.write_json(args.json, outcomes, {
            "tool": UC.TOOL, "tool_version": UC.tool_version(), "seed": args.seed, "n": args.n,
            "population": len(population), "skipped": skipped, "wall_s": round(wall, 1),
            "python": platform.python_version(), "timeout_factor": UC.TIMEOUT_FACTOR,
            "timeout_slack_s": UC.TIMEOUT_SLACK_S, **info})
    s = UC.score(outcomes)["counts"]
    return 0 if s["survived"] == 0 and s["error"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
