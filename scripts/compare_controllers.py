#!/usr/bin/env python
"""A fair comparison of the paper's controller (prop1) with its peers
(clfadapt.taskspace.baselines).

    python scripts/compare_controllers.py [--plants ode,mujoco,manipulator] [--cases C1,C2]
        [--deltas "0,0;0.5,1;adversarial"] [--json PATH] [--retune] [--gains PATH]
        [--workers 2] [--duration 20] [--dt 1e-3] [--tune-on {each,ode}]

Every peer is tuned to prop1's torque budget: its one scalar gain scale is bisected so that its
peak |tau| on the C1 seed scenario equals prop1's (the fairness rule, the engine plants and the
gains cache are described in :mod:`clfadapt.experiments.compare`, which holds the logic). A
plant or delta that cannot be run is skipped with a one-line note.

The tuned scales are cached in ``scripts/tuned_gains.json`` (``--gains``) with a fingerprint of
the source files they depend on; a mismatch, a missing entry or ``--retune`` recomputes them.

Output: the tuning table and one markdown table per plant on stdout, then where prop1 loses
and by how much (ratios prop1 / peer of each metric, > 1 = prop1 worse). ``--json PATH``
writes a list of rows with keys controller, case, plant, delta, settle_2pct_s, iae, effort,
peak_tau, final_norm, max_w_rise (only for controllers with a W), status, scale (NaN -> null;
settle_2pct_s null = never settled within the run).

``--reference "SPEC[;SPEC...]"`` (circle:R,F, lissajous:AX,AY,FX,FY, minjerk:DX,DY,T) runs the
tracking comparison instead (:mod:`clfadapt.experiments.tracking`): prop1's tracking law
against the tracking forms of Slotine-Li, PD+ and computed torque, each tuned on each reference
to prop1's peak |tau|, with RMS and max of |X1| over the second half; ``--deltas``, the gains
cache and ``--tune-on`` do not apply there.
"""


from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from clfadapt.experiments.compare import DEFAULT_DELTAS, compare
from clfadapt.paper.scenarios import plants
from clfadapt.taskspace.baselines import PEERS

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_GAINS = ROOT / "scripts" / "tuned_gains.json"


def _split(text: str, sep: str = ",") -> list[str]:
    return [v for v in text.split(sep) if v]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plants", default="ode",
                    help=f"comma-separated, from {', '.join(plants())}")
    ap.add_argument("--cases", default="C1,C2")
    ap.add_argument("--deltas", default=";".join(DEFAULT_DELTAS),
                    help="';'-separated delta specs (d1,d2 | adversarial | sin)")
    ap.add_argument("--controllers", default=",".join(PEERS))
    ap.add_argument("--json", type=Path)
    ap.add_argument("--gains", type=Path, default=DEFAULT_GAINS)
    ap.add_argument("--retune", action="store_true")
    ap.add_argument("--tune-on", choices=("each", "ode"), default="each")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--reference", default="point",
                    help="';'-separated references to track (default point: regulation)")
    args = ap.parse_args(argv)
    if args.reference != "point":
        return _tracking(ap, args)
    names = _split(args.controllers)
    for n in names:
        if n not in PEERS:
            ap.error(f"unknown controller {n!r} (choose from {', '.join(PEERS)})")
    result = compare(_split(args.plants), _split(args.cases), _split(args.deltas, ";"), names,
                     gains_path=args.gains, retune=args.retune, tune_on=args.tune_on,
                     workers=args.workers, duration=args.duration, dt=args.dt)
    print(result.report())
    if args.json:
        args.json.write_text(json.dumps(result.json_rows(), indent=1) + "\n")
    return 0


def _tracking(ap: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from clfadapt.errors import ClfadaptError
    from clfadapt.experiments.tracking import compare_tracking
    from clfadapt.taskspace.tracking_peers import TRACKING_PEERS

    names = [n for n in _split(args.controllers) if n in TRACKING_PEERS]
    try:
        result = compare_tracking(_split(args.reference, ";"), _split(args.plants),
                                  _split(args.cases), names, workers=args.workers,
                                  duration=args.duration, dt=args.dt)
    except ClfadaptError as exc:
        ap.error(str(exc))
    print(result.report())
    if args.json:
        args.json.write_text(json.dumps(result.json_rows(), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
