#!/usr/bin/env python
"""Measure the paper's claims about its section-4 example and give each a verdict.

    python scripts/check_paper_claims.py [--out docs/paper_claims.md] [--workers 2]
        [--readme docs/paper-findings.md]

The claims and the verdict rules are listed in :mod:`clfadapt.experiments.claims`.

Every verdict is ``holds``, ``fails`` or ``depends`` (on the law, delta, reading or torque
budget), with the numbers behind it. All runs are on the exact ODE plant (eq. (31)) from the
paper's x0 = (5, -2, 0, 0), dt = 1e-3, 20 s unless stated. Prints the markdown report and
writes it to ``--out`` (default docs/paper_claims.md), and the summary table into
docs/paper-findings.md between its paper-claims markers. The logic lives in
:mod:`clfadapt.experiments.claims`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from clfadapt.experiments.claims import run_report, update_readme
from clfadapt.io.outputs import check_cli, write_text

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "paper_claims.md")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--readme", default=str(ROOT / "docs" / "paper-findings.md"),
                    help="rewrite this page's table of verdicts (between its paper-claims "
                         "markers; default docs/paper-findings.md); --readme '' to skip")
    args = ap.parse_args(argv)
    if not check_cli("check_paper_claims.py", [("--out", args.out), ("--readme", Path(
            args.readme) if args.readme else None)]):
        return 2
    if args.workers < 1:
        print(f"check_paper_claims.py: error: --workers must be >= 1, got {args.workers}",
              file=sys.stderr)
        return 2
    from clfadapt.io import signals

    with signals.handling():
        try:
            text, table = run_report(args.workers)
        except KeyboardInterrupt:
            sig = signals.received()
            print("check_paper_claims.py: interrupted", file=sys.stderr)
            return 130 if sig is None else signals.exit_code(sig)
    print(text)
    write_text(args.out, text)
    if args.readme and not update_readme(Path(args.readme), table):
        print(f"check_paper_claims.py: {args.readme} has no paper-claims markers; left alone")
    return 0


if __name__ == "__main__":
    sys.exit(main())
