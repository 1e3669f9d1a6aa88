#!/usr/bin/env python
"""The task-space Kalman filter alone, offline: its error against the raw sensor's.

    python scripts/estimator_demo.py [--duration 10] [--seed 1] [--warmup 0.5]

Runs the manipulator (C1, default start) with ``--noise 1e-5,1e-3`` and with
``--encoder 65536`` (the controller sees the raw sensor, as today), then replays each run
through the filter (with the model's acceleration from the logged torque and the engine's
M, J, bias, and with a = 0) and prints the RMS errors against the true state. The logic is in
:mod:`clfadapt.experiments.estimation`. Exit status 0, 2 on bad arguments (one line).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import NoReturn

from clfadapt.errors import ClfadaptError


class ArgError(Exception):
    """A bad command-line argument (one line)."""


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise ArgError(message)


def _number(lo: float, strict: bool) -> object:
    def parse(s: str) -> float:
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {s!r}") from None
        if not math.isfinite(v) or v < lo or (strict and v == lo):
            raise argparse.ArgumentTypeError(f"must be {'>' if strict else '>='} {lo:g}, got {s}")
        return v
    return parse


def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="estimator_demo.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=_number(0.0, True), default=10.0, help="[s] per run")
    ap.add_argument("--seed", type=int, default=1, help="seed of the noise")
    ap.add_argument("--warmup", type=_number(0.0, False), default=0.5,
                    help="[s] left out of the RMS (the filter's start)")
    try:
        args = ap.parse_args(argv)
        if args.warmup >= args.duration:
            raise ArgError(f"--warmup {args.warmup:g} must be below --duration {args.duration:g}")
        from clfadapt.experiments.estimation import estimation_table, format_table

        rows = estimation_table(args.duration, args.seed, args.warmup)
    except (ArgError, ClfadaptError) as e:
        print(f"estimator_demo.py: error: {e}", file=sys.stderr)
        return 2
    print(format_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
