#!/usr/bin/env python
"""The tracking figure of docs/tracking.md: a circle on the manipulator, tracked by prop1's
tracking law with Gamma = 1 (C not learned) and with the default Gamma (1e4 in metres).

    python scripts/plot_tracking.py [--reference circle:0.03,0.5] [--case C1]
        [--x0 X,Y,VX,VY] [--duration 20] [--out docs/tracking_circle_C1.png]

It runs both (about 2 s each), prints their tracking metrics (RMS and max of |X1| over the
second half, ||Chat - C|| at the end) and draws :func:`clfadapt.io.tracking_plots.plot_tracking`.
The default x0 is today's initial error, (5, -2) cm, so the figure shows the approach too.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from clfadapt.errors import ClfadaptError
from clfadapt.io.plots import MISSING_MPL, use_agg
from clfadapt.io.tracking_metrics import tracking_metrics
from clfadapt.run.runner import parse_x0
from clfadapt.run.scenarios import Scenario, run

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reference", default="circle:0.03,0.5")
    ap.add_argument("--case", default="C1")
    ap.add_argument("--x0", default=None)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "tracking_circle_C1.png")
    args = ap.parse_args(argv)
    from clfadapt.io.outputs import check_cli

    if not check_cli("plot_tracking.py", [("--out", args.out)]):
        return 2
    try:
        use_agg()
    except ImportError:
        print(f"plot_tracking.py: {MISSING_MPL}", file=sys.stderr)
        return 2
    from clfadapt.io.tracking_plots import plot_tracking

    runs = {}
    try:
        for label, gamma in (("$\\Gamma$ = 1", 1.0), ("$\\Gamma$ = 1e4 (default)", None)):
            sc = Scenario(plant="manipulator", case=args.case, reference=args.reference,
                          gamma=gamma, x0=parse_x0(args.x0), duration=args.duration)
            sc.check_reference()
            res = run(sc)
            m = tracking_metrics(res)
            print(f"{args.case} {args.reference} gamma={sc.adaptation_gain():g}: {res.status}; "
                  f"RMS |X1| {1e3 * m.rms_x1:.4f} mm, max {1e3 * m.max_x1:.4f} mm over the "
                  f"second half; |Chat - C|/|C| at end {m.c_err_rel:.4f}")
            runs[label] = res
    except ClfadaptError as exc:
        print(f"plot_tracking.py: error: {exc}", file=sys.stderr)
        return 2
    x0 = "today's initial error (5, -2) cm" if args.x0 is None else f"x0 = {args.x0}"
    plot_tracking(runs, args.out, scale=1e3, unit="mm",
                  title=f"{args.case}, manipulator, {args.reference} (m, Hz), from {x0}")
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
