"""A fair comparison of the paper's controller (prop1) with its peers
(clfadapt.taskspace.baselines).

    python scripts/compare_controllers.py [--plants ode,mujoco,manipulator] [--cases C1,C2]
        [--deltas "0,0;0.5,1;adversarial"] [--json PATH] [--retune] [--gains PATH]
        [--workers 2] [--duration 20] [--dt 1e-3] [--tune-on {each,ode}]

Every peer is tuned to prop1's torque budget: its one scalar gain scale is bisected so that its
peak |tau| on the C1 seed scenario equals prop1's (the fairness rule, the engine plants and the
gains cache are described in :mod:`clfadapt.experiments.compare`, which holds the logic). A
plant or delta that cannot be run is skipped with a one-line note.

The tuned scales are cached in the user's cache folder (``$XDG_CACHE_HOME/clfadapt``, else
``~/.cache/clfadapt``; ``--gains PATH`` to choose), keyed on a fingerprint of the source files
they depend on; a mismatch, a missing entry or ``--retune`` recomputes them. Nothing in the
repository is written.

Exit status: 0; 2 with one line on stderr for bad input (an unknown plant, case, controller or
delta, a bad duration, dt or --workers, a bad --json or --gains path), before anything runs;
130 / 143 / 129 when interrupted by Ctrl-C / SIGTERM / SIGHUP (the workers end with it).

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
import contextlib
import json
import sys
from pathlib import Path
from typing import NoReturn

from clfadapt.errors import ClfadaptError
from clfadapt.experiments.compare import (
    DEFAULT_DELTAS,
    check_request,
    compare,
    default_gains_path,
    gains_file_problem,
)
from clfadapt.experiments.sweep import default_workers
from clfadapt.io import signals
from clfadapt.io.cli import join_negative_values
from clfadapt.io.outputs import check_cli, claim, write_text
from clfadapt.run.scenarios import plants
from clfadapt.taskspace.baselines import PEERS

__all__ = ["PROG", "main", "run_as_script"]

PROG = "compare_controllers.py"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
        sys.stderr.write(f"{PROG}: error: {message}\n")
        raise SystemExit(2)


def _number(kind: type) -> object:
    def parse(text: str) -> object:
        try:
            return kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"malformed number {text!r}") from None
    return parse


def _split(text: str, sep: str = ",") -> list[str]:
    return [v for v in text.split(sep) if v]


def main(argv: list[str] | None = None) -> int:
    ap = _Parser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--plants", default="ode",
                    help=f"comma-separated, from {', '.join(plants())}")
    ap.add_argument("--cases", default="C1,C2")
    ap.add_argument("--deltas", default=";".join(DEFAULT_DELTAS),
                    help="';'-separated delta specs (d1,d2 | adversarial | sin)")
    ap.add_argument("--controllers", default=",".join(PEERS))
    ap.add_argument("--json", type=Path)
    ap.add_argument("--gains", type=Path, default=None,
                    help="the tuned-gains cache (default: the user's cache folder)")
    ap.add_argument("--retune", action="store_true")
    ap.add_argument("--force", action="store_true",
                    help="replace an existing --json or --gains that is not JSON")
    ap.add_argument("--tune-on", choices=("each", "ode"), default="each")
    ap.add_argument("--workers", type=_number(int), default=2)
    ap.add_argument("--duration", type=_number(float), default=20.0)
    ap.add_argument("--dt", type=_number(float), default=1e-3)
    ap.add_argument("--reference", default="point",
                    help="';'-separated references to track (default point: regulation)")
    args = ap.parse_args(join_negative_values(ap, sys.argv[1:] if argv is None else argv))
    if args.reference != "point":
        return _tracking(ap, args)
    names = _split(args.controllers)
    plants_, cases, deltas = _split(args.plants), _split(args.cases), _split(args.deltas, ";")
    try:
        check_request(plants_, cases, deltas, names, args.duration, args.dt, args.workers)
        gains = default_gains_path() if args.gains is None else args.gains
    except ClfadaptError as exc:
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        return 2
    cache = [("--gains", gains)]
    if args.gains is None:  # the default cache: a folder we cannot write loses only the cache
        from clfadapt.io.outputs import OutputError, check_output
        try:
            check_output(gains, "the gains cache", kind="json", force=args.force)
        except OutputError as exc:
            sys.stderr.write(f"{PROG}: note: {exc}; the gains are tuned for this run and not "
                             "kept\n")
            cache = []
    if not check_cli(PROG, [("--json", args.json), *cache], force=args.force,
                     lock=False, kinds={"--json": "json", "--gains": "json"}):
        return 2
    problem = None if args.force or not cache else gains_file_problem(gains)
    if problem is not None:  # JSON, but not the gains cache: a traceback once read
        sys.stderr.write(f"{PROG}: error: --gains {gains}: not a gains cache ({problem}); "
                         "use --force to replace it, or another --gains\n")
        return 2
    cpus = default_workers()
    if args.workers > cpus:
        sys.stderr.write(f"{PROG}: note: --workers {args.workers} capped at {cpus}, the CPUs "
                         "available\n")
        args.workers = cpus
    with signals.handling(), contextlib.ExitStack() as locks:
        try:
            # a second comparison on these files is refused
            claim([args.json, gains if cache else None], locks)
            result = compare(plants_, cases, deltas, names, gains_path=gains,
                             retune=args.retune, tune_on=args.tune_on, workers=args.workers,
                             duration=args.duration, dt=args.dt)
        except ClfadaptError as exc:
            sys.stderr.write(f"{PROG}: error: {exc}\n")
            return 2
        except KeyboardInterrupt:
            sig = signals.received()
            name = "" if sig is None else f" by {signals.signal_name(sig)}"
            sys.stderr.write(f"{PROG}: interrupted{name}\n")
            return 130 if sig is None else signals.exit_code(sig)
        print(result.report())
        if args.json:
            write_text(args.json, json.dumps(result.json_rows(), indent=1) + "\n")
    return 0


def _tracking(ap: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from clfadapt.experiments.tracking import compare_tracking
    from clfadapt.taskspace.tracking_peers import TRACKING_PEERS

    names = [n for n in _split(args.controllers) if n in TRACKING_PEERS]
    if args.workers < 1:
        ap.error(f"--workers must be >= 1, got {args.workers}")
    if not check_cli(PROG, [("--json", args.json)], force=args.force, kinds={"--json": "json"}):
        return 2
    with signals.handling():
        try:
            result = compare_tracking(_split(args.reference, ";"), _split(args.plants),
                                      _split(args.cases), names, workers=args.workers,
                                      duration=args.duration, dt=args.dt)
        except ClfadaptError as exc:
            ap.error(" ".join(str(exc).split()))
        except KeyboardInterrupt:
            sig = signals.received()
            sys.stderr.write(f"{PROG}: interrupted\n")
            return 130 if sig is None else signals.exit_code(sig)
    print(result.report())
    if args.json:
        write_text(args.json, json.dumps(result.json_rows(), indent=1) + "\n")
    return 0


def run_as_script() -> None:
    """The script's entry point: :func:`main`; a Ctrl-C before its handlers are up (the
    parsing, the checks, the imports they make) is one line and exit status 130."""
    from clfadapt.io.cli import from_ctrl_c

    try:
        code = main()
    except BaseException as exc:  # a Ctrl-C, or an error a Ctrl-C caused (io.cli)
        if not from_ctrl_c(exc):
            raise
        sys.stderr.write(f"{PROG}: interrupted\n")
        code = 130
    sys.exit(code)
