#!/usr/bin/env python
"""Faults and torque limits on the manipulator, measured (the tables of docs/faults.md).

    python scripts/fault_table.py [--duration 30] [--workers 2] [--json PATH]
        [--only faults,bounded,healthy,cond] [--healthy-n 20]

Tables (markdown, on stdout; the logic is :mod:`clfadapt.experiments.faults`):

- faults: each motor off at 2 s x mode (none, known, detect) x C1, C2: |X1| at the end, the
  detection time, the peak per-motor torque, the largest rise of W after the fault;
- bounded: the torque limit B = 0.2 and 0.1 N m with prop1 clamped by the motors, prop1 with
  ``--torque-bound B`` and ``--law prop1-bounded``; the certified level c* and W(0);
- healthy: the detector on random healthy plants drawn as the sweep draws them;
- cond: cond of the healthy 2x2 J with one motor off, on circles around home.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from clfadapt.experiments.faults import bounded_table, cond_survey, fault_table, healthy_alarms
from clfadapt.io.summary import fmt, markdown_table


def _clean(v: object) -> object:
    return None if isinstance(v, float) and not math.isfinite(v) else v


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=30.0, help="[s] per run (default 30)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--only", default="faults,bounded,healthy,cond")
    ap.add_argument("--healthy-n", type=int, default=20)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--force", action="store_true",
                    help="replace an existing --json that is not JSON")
    args = ap.parse_args(argv)
    from clfadapt.io.outputs import check_cli, write_text

    if not check_cli("fault_table.py", [("--json", args.json)], force=args.force,
                     kinds={"--json": "json"}):
        return 2
    only = set(args.only.split(","))
    out: dict[str, list[dict[str, object]]] = {}
    if "faults" in only:
        rows = fault_table(duration=args.duration, workers=args.workers)
        out["faults"] = rows
        print(f"motor off at 2 s, {args.duration:g} s runs, home + (5, -2) cm\n")
        print(markdown_table(
            ["case", "motor off", "mode", "abs(X1) at end", "detection",
             "peak abs(tau_j) after the fault", "largest rise of W after"],
            [(r["case"], str(r["motor"]), r["mode"], f"{r['x1_end_mm']:.4g} mm",
              "-" if r["mode"] != "detect" else (
                  "not detected" if r["detected_motor"] is None else
                  f"{r['detection_s']:.3f} s (motor {r['detected_motor']})"),
              f"{r['peak_tau_j_after']:.3f} N m", fmt(r["max_w_rise_after"])) for r in rows]))
        print()
    if "bounded" in only:
        rows = bounded_table(duration=args.duration, workers=args.workers)
        out["bounded"] = rows
        print(markdown_table(
            ["case", "B", "law", "abs(X1) at 20 s", "abs(X1) at end", "peak commanded",
             "commanded > B", "largest rise of W", "c* / W(0)"],
            [(r["case"], f"{r['B']:g} N m", r["law"], f"{r['x1_20_mm']:.3g} mm",
              f"{r['x1_end_mm']:.3g} mm", f"{r['peak_cmd']:.3f} N m",
              f"{100 * r['over_B']:.1f}%", fmt(r["max_w_rise"]),
              f"{r['c_star']:.3g} / {r['W0']:.3g}" if "c_star" in r else "-") for r in rows]))
        print()
    if "healthy" in only:
        rows = healthy_alarms(n=args.healthy_n, workers=args.workers)
        out["healthy"] = rows
        print(f"detector on {len(rows)} healthy sweep cases: "
              f"{sum(r['alarms'] for r in rows)} alarms, "
              f"{sum(r['inconsistent'] for r in rows)} samples outside the healthy bound, "
              f"largest residual / bound {max(r['max_ratio'] for r in rows):.3f}\n")
    if "cond" in only:
        rows = cond_survey()
        out["cond"] = rows
        print(markdown_table(
            ["radius", "cond, motor 1 off", "motor 2 off", "motor 3 off"],
            [(f"{100 * r['radius_m']:g} cm", *(fmt(r[f"motor{k}_off"]) for k in (1, 2, 3)))
             for r in rows]))
    if args.json is not None:
        write_text(args.json, json.dumps(
            {k: [{kk: _clean(vv) for kk, vv in r.items()} for r in v] for k, v in out.items()},
            indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
