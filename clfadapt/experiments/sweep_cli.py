"""The command line of ``scripts/sweep.py``: a Monte-Carlo robustness sweep of the CLF robust
adaptive law on N random uncertain plants.

Usage::

    python scripts/sweep.py [--n 100] [--seed 0] [--workers K] [--plant {ode,mujoco,manipulator}]
                            [--duration 20] [--dt 1e-3] [--delta {mix,sin,const,adversarial}]
                            [--x0-radius R] [--c-range 20] [--gamma G] [--worst 5]
                            [--realism] [--json PATH]
    python scripts/sweep.py --replay SEED [the sweep's --plant/--duration/--dt/--delta/...]
                            [--json PATH] [--npz PATH]
    python scripts/sweep.py --bench-workers 1,2 [--n 40 ...]
    python scripts/sweep.py [--batch] [--scheduler [local|tcp://HOST:PORT]]
                            [--scheduler-timeout S] [--parquet PATH [--resume]] [--force]
                            [the sweep's flags]
    python scripts/sweep.py --replay SEED --out FILE.rrd [the sweep's flags]

At scale (:mod:`clfadapt.experiments.sweep_scale`): ``--batch`` runs the ode plant's cases on
the batched loop (many cases per numpy operation; within rounding of the single runs);
``--scheduler local`` runs the tasks on a Dask LocalCluster of ``--workers`` processes,
``--scheduler tcp://HOST:PORT`` on a running Dask cluster, a bare ``--scheduler`` on the one
in $DASK_SCHEDULER_ADDRESS (without ``--scheduler`` the process pool stays the engine);
``--parquet PATH`` writes one row per case (checkpointed while it runs), and ``--resume`` goes
on from the cases already in that table.

``--realism`` (manipulator only) also draws, per case and from its seed, a motor fault, sensor
noise, a payload and a model error, and reports each knob's success rate with and without it.

What a case is, the controller, determinism and success: see :mod:`clfadapt.experiments.sweep`
(this is its command line). The output does not depend on ``--workers``; the only JSON keys that
do are ``workers``, ``chunksize``, ``wall_s``, ``cpu_s``. Exit status: 0 on success (whatever
the success rate; with --bench-workers, 1 if the runs differ), 2 on bad arguments (one line on
stderr; also an unreachable scheduler, a bad --json/--npz/--out/--parquet path, checked before
any case runs, --resume on a table from other settings or one that lost columns, a scheduler
that does not answer within --scheduler-timeout (3 s), an existing output that is not what
sweep.py writes, unless --force; an --n whose records would not fit in the available memory;
a sweep none of whose first 64 cases can start, with the message sims/paper.py gives),
130 / 143 / 129 when interrupted by
Ctrl-C / SIGTERM / SIGHUP (the workers end with it). ``--workers`` above the CPUs available is
capped there, with a note.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

# Scalar loops and 2x2 algebra: BLAS threads only compete with the workers (before numpy loads)
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from clfadapt.errors import ClfadaptError, ConfigurationError  # noqa: E402
from clfadapt.experiments import sweep  # noqa: E402
from clfadapt.io import signals  # noqa: E402
from clfadapt.io.cli import join_negative_values  # noqa: E402
from clfadapt.io.outputs import (  # noqa: E402
    check_distinct,
    check_output,
    claim,
    npz_path,
    view_command,
)
from clfadapt.sim.buffers import check_timing  # noqa: E402

MAX_STEPS = 2**53  # as sims/paper.py (clfadapt.run.scenarios.MAX_STEPS)


class ArgError(Exception):
    """A bad command-line argument (one line)."""


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit status 2 (see main)
        raise ArgError(message)


def _number(kind: type, what: str, ok: Callable[[float], bool], bad: str) -> Callable[[str], float]:
    def parse(s: str) -> float:
        try:
            v = kind(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {s!r}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"{bad}, got {v if kind is int else s}")
        return v
    return parse


_positive_int = _number(int, "an integer", lambda v: v > 0, "must be positive")
_nonneg_int = _number(int, "an integer", lambda v: v >= 0, "must be >= 0")
_positive_float = _number(float, "a number", lambda v: math.isfinite(v) and v > 0,
                          "must be a positive finite number")


def _rate_or_auto(s: str) -> float | str:
    """--adapt-offset's value: a positive rate [1/s], or ``auto`` (the CLF's omega)."""
    return "auto" if s == "auto" else _positive_float(s)

# C entries are drawn uniform in [-c, c]: numpy needs the width 2c finite (1e308 overflowed)
_c_range = _number(float, "a number", lambda v: math.isfinite(2.0 * v) and v > 0,
                   f"must be a positive number of at most {sys.float_info.max / 2:.4g}")


def build_parser() -> Parser:
    p = Parser(prog="sweep.py", description="Monte-Carlo robustness sweep of the CLF adaptive "
               "law over random C, delta(t) and x0 (see clfadapt.experiments.sweep).")
    p.add_argument("--n", type=_positive_int, default=100, help="number of cases (100)")
    p.add_argument("--seed", type=_nonneg_int, default=0, help="master seed (0)")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="worker processes (default: the CPUs available)")
    p.add_argument("--chunksize", type=_positive_int, default=None,
                   help="cases per submitted task (default n // (16 workers), >= 1)")
    p.add_argument("--plant", choices=sweep.plants(), default="ode")
    p.add_argument("--model", default=None, metavar="PATH",
                   help="your own robot: its MJCF (with --ee); each case draws a hidden C and "
                   "a target within --x0-radius (default 0.05 m) of the start")
    p.add_argument("--ee", default=None, metavar="NAME",
                   help="with --model: the end-effector site or body")
    p.add_argument("--axes", default="xyz", choices=("xy", "xz", "yz", "xyz"),
                   help="with --model: the task axes (xyz)")
    p.add_argument("--adapt-offset", type=_rate_or_auto, nargs="?", const="auto", default=None,
                   metavar="RATE", help="with --model: every case adapts a constant task "
                   "force b_hat at RATE [1/s] (no value: the CLF's omega; default off)")
    p.add_argument("--duration", type=_positive_float, default=20.0, help="horizon T [s] (20)")
    p.add_argument("--dt", type=_positive_float, default=1e-3, help="step [s] (1e-3)")
    p.add_argument("--delta", choices=sweep.DELTA_MODES, default="mix",
                   help="how delta(t) is drawn (mix)")
    per_plant = {pl: sweep.make_config(pl) for pl in sweep.plants()}
    radii = ", ".join(f"{pl} {c.x0_radius:g}" for pl, c in per_plant.items())
    p.add_argument("--x0-radius", type=_positive_float, default=None,
                   help=f"largest |x0| (default per plant: {radii})")
    p.add_argument("--c-range", type=_c_range, default=20.0,
                   help="C entries uniform in [-c, c] (20)")
    gammas = ", ".join(f"{pl} {sweep.adaptation_gain(c):g}" for pl, c in per_plant.items())
    p.add_argument("--gamma", type=_positive_float, default=None,
                   help=f"adaptation gain Gamma (default per plant: {gammas})")
    p.add_argument("--realism", action="store_true",
                   help="manipulator: per case draw a motor fault (p 1/2), noise (1/2), a "
                   "payload (1/3) and a model error (1/3); the report gives each knob's "
                   "success rate with and without it")
    p.add_argument("--reference", default="point", metavar="SPEC",
                   help="every case tracks x_d(t) (circle:R,F, ...; x0 is then the error at "
                   "t = 0); the report adds the RMS and max of |X1| over the second half")
    p.add_argument("--remedies", action="store_true",
                   help="with --realism: the Kalman filter for drawn noise, detection for a "
                   "drawn fault, the projection guard on every case")
    p.add_argument("--worst", type=_nonneg_int, default=5,
                   help="worst cases listed per category (5)")
    p.add_argument("--json", type=Path, default=None, metavar="PATH", help="write the report")
    p.add_argument("--replay", type=_nonneg_int, default=None, metavar="SEED",
                   help="run the one case with this case seed and print it")
    p.add_argument("--npz", type=Path, default=None, metavar="PATH",
                   help="with --replay: save the run (scripts/plot_paper.py reads it)")
    p.add_argument("--bench-workers", type=lambda s: [_positive_int(v) for v in s.split(",")],
                   default=None, metavar="K1,K2,...", help="run the sweep once per worker "
                   "count, report times, speedups and whether the results are identical")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    g = p.add_argument_group("at scale")
    g.add_argument("--batch", action="store_true",
                   help="run the cases on the batched ODE loop (--plant ode) or on the "
                   "compiled step (--plant manipulator, --model)")
    g.add_argument("--scheduler", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="run on Dask: 'local' (a LocalCluster of --workers processes), "
                   "tcp://HOST:PORT, or nothing for $DASK_SCHEDULER_ADDRESS")
    g.add_argument("--scheduler-timeout", type=_positive_float, default=3.0, metavar="S",
                   help="[s] the deadline of connecting to the scheduler and of each exchange "
                   "with it (3)")
    g.add_argument("--parquet", type=Path, default=None, metavar="PATH",
                   help="write one row per case to this Parquet table")
    g.add_argument("--resume", action="store_true",
                   help="with --parquet: skip the cases already in the table")
    g.add_argument("--checkpoint-s", type=_number(float, "a number",
                                                  lambda v: math.isfinite(v) and v >= 0,
                                                  "must be >= 0"),
                   default=None, metavar="S", help="rewrite the table at most every S "
                   "seconds while the sweep runs (10)")
    g.add_argument("--out", type=Path, default=None, metavar="FILE.rrd",
                   help="with --replay: record the case to this Rerun file")
    p.add_argument("--force", action="store_true", help="replace an existing output that is "
                   "not what sweep.py writes (e.g. a --json that is not JSON)")
    return p


def _at_scale(args: argparse.Namespace) -> bool:
    """Whether the sweep needs clfadapt.experiments.sweep_scale (else: today's run_sweep)."""
    return (args.batch or args.scheduler is not None or args.parquet is not None
            or args.resume or args.checkpoint_s is not None)


def parse_args(argv: Sequence[str] | None) -> tuple[argparse.Namespace, sweep.Config]:
    parser = build_parser()
    args = parser.parse_args(join_negative_values(parser, sys.argv[1:] if argv is None
                                                  else argv))
    if args.dt > args.duration:
        raise ArgError(f"--dt {args.dt:g} is longer than --duration {args.duration:g}")
    try:  # every engine, before any case runs (the pool reported each case as an error)
        steps = check_timing(args.duration, args.dt)
    except ConfigurationError as exc:
        raise ArgError(str(exc)) from None
    except OverflowError:
        steps = MAX_STEPS + 1
    if steps > MAX_STEPS:
        raise ArgError(f"--duration {args.duration:g} at --dt {args.dt:g} is "
                       f"{args.duration / args.dt:.3g} steps, more than a run can count")
    if args.replay is None:
        try:  # before the seeds or the records are allocated
            sweep.check_size(args.n)
        except ClfadaptError as exc:
            raise ArgError(str(exc)) from None
    if args.npz is not None and args.replay is None:
        raise ArgError("--npz needs --replay SEED")
    if args.replay is not None and args.bench_workers is not None:
        raise ArgError("--replay and --bench-workers do not go together")
    if args.out is not None and args.replay is None:
        raise ArgError("--out needs --replay SEED")
    if _at_scale(args) and (args.replay is not None or args.bench_workers is not None):
        raise ArgError("--batch, --scheduler, --parquet and --resume are for a sweep, "
                       "not --replay or --bench-workers")
    if args.resume and args.parquet is None:
        raise ArgError("--resume needs --parquet PATH")
    if (args.model is None) != (args.ee is None):
        raise ArgError("--model PATH and --ee NAME go together (your own robot)")
    if args.model is not None:
        if "--plant" in (sys.argv[1:] if argv is None else list(argv)):
            raise ArgError("--model is the plant: leave out --plant")
        args.plant = "model"
    if args.batch and args.plant not in ("ode", "manipulator", "model"):
        raise ArgError(f"--batch runs the ode plant (batched loop), the manipulator or a "
                       f"--model arm (compiled step), not {args.plant!r}")
    if args.realism and args.plant not in ("manipulator", "model"):
        raise ArgError(f"--realism draws motor faults, noise, payloads and model errors on the "
                       f"manipulator only, not {args.plant!r}")
    if args.remedies and not args.realism:
        raise ArgError("--remedies answers the drawn imperfections: give --realism")
    extra: dict[str, Any] = {"realism": True} if args.realism else {}
    if args.remedies:
        extra["remedies"] = True
    if args.reference != "point":
        from clfadapt.sim.references import parse_reference
        from clfadapt.sim.references_3d import parse_reference_nd

        try:
            if args.model is not None:  # 2-D specs in the plane through the start, or 3-D
                ref = parse_reference_nd(args.reference, len(args.axes))
                if not hasattr(ref, "full_nd") and args.axes not in ("xy", "xyz"):
                    raise ArgError("--reference lies in the horizontal (x, y) plane: use "
                                   "--axes xy or xyz")
            else:
                parse_reference(args.reference)
        except ClfadaptError as exc:
            raise ArgError(str(exc)) from None
        if args.batch and args.plant == "ode":
            raise ArgError("--batch runs the ode plant's regulation loop; --reference runs on "
                           "the process pool or Dask (or --batch on the manipulator: the "
                           "compiled step tracks)")
        extra["reference"] = args.reference
    force = args.force
    try:  # the outputs, before any case runs
        if args.json is not None:
            args.json = check_output(args.json, "--json", kind="json", force=force)
        if args.npz is not None:
            check_output(args.npz, "--npz", force=True)
            args.npz = check_output(npz_path(args.npz), "--npz", kind="npz", force=force)
        if args.out is not None:
            args.out = check_output(args.out, "--out", ".rrd", kind="rrd", force=force)
        if args.parquet is not None:  # --resume reads it: a table is checked there
            args.parquet = check_output(args.parquet, "--parquet", kind="parquet",
                                        force=force)
        check_distinct([("--json", args.json), ("--npz", args.npz), ("--out", args.out),
                        ("--parquet", args.parquet)])
    except ClfadaptError as exc:
        raise ArgError(str(exc)) from None
    if args.model is not None:
        extra.update(model=str(Path(args.model).resolve()), ee=args.ee, axes=args.axes)
    if args.adapt_offset is not None:
        if args.model is None:
            raise ArgError("--adapt-offset is for a --model arm: the paper's plants have no "
                           "constant force for it to learn")
        extra["adapt_offset"] = args.adapt_offset
    cfg = sweep.make_config(args.plant, duration=args.duration, dt=args.dt, delta=args.delta,
                            x0_radius=args.x0_radius, c_range=args.c_range, gamma=args.gamma,
                            **extra)
    try:  # what sims/paper.py refuses, before any case runs (each was reported as an error)
        sweep.preflight(cfg, [args.replay] if args.replay is not None else
                        sweep.case_seeds(args.seed, min(args.n, sweep.PREFLIGHT_CASES)),
                        total=None if args.replay is not None else args.n)
    except ClfadaptError as exc:
        raise ArgError(" ".join(str(exc).split())) from None
    return args, cfg


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; returns the exit status."""
    try:
        args, cfg = parse_args(argv)
    except ArgError as exc:
        print(f"sweep.py: error: {exc}", file=sys.stderr)
        return 2
    progress = False if args.no_progress else None
    cpus = sweep.default_workers()
    if args.workers is not None and args.workers > cpus and args.scheduler is None:
        print(f"sweep.py: note: --workers {args.workers} capped at {cpus}, the CPUs available",
              file=sys.stderr)
        args.workers = cpus
    with signals.handling(), contextlib.ExitStack() as locks:
        try:  # a second sweep writing the same files is refused
            claim([args.json, args.npz, args.out, args.parquet], locks)
        except ClfadaptError as exc:
            print(f"sweep.py: error: {exc}", file=sys.stderr)
            return 2
        return _run(args, cfg, progress)


def run_as_script() -> NoReturn:
    """``scripts/sweep.py``'s entry point: :func:`main`, then an exit that does not wait for
    Dask. Interrupted on a Dask engine, its workers are killed and the table saved already;
    Dask's exit handlers then took 2-3 s more (closing the gone cluster, joining its
    threads), so the process ends with ``os._exit`` once its output is flushed. A Ctrl-C
    before the handlers are up (the parsing, the preflight's model) is one line, 130."""
    from clfadapt.io.cli import from_ctrl_c

    try:
        code = main()
    except BaseException as exc:  # a Ctrl-C, or an error a Ctrl-C caused (io.cli)
        if not from_ctrl_c(exc):
            raise
        print("sweep.py: interrupted", file=sys.stderr)
        code = 130
    if code in (129, 130, 143) and "distributed" in sys.modules:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    raise SystemExit(code)


def _run(args: argparse.Namespace, cfg: sweep.Config, progress: bool | None) -> int:
    try:
        if args.replay is not None:
            if args.out is not None:
                from clfadapt.experiments import sweep_replay

                rec, res, wall = sweep_replay.replay_recorded(args.replay, cfg, args.out)
            else:
                rec, res, wall = sweep.replay(args.replay, cfg)
            print(sweep.format_replay(args.replay, cfg, rec, wall))
            if args.out is not None:
                print(f"  recording {args.out}  (view: {view_command(args.out)})")
            sweep.save_replay(cfg, rec, res, wall, json_path=args.json, npz_path=args.npz)
            return 0
        same = True
        if _at_scale(args):
            from clfadapt.experiments import sweep_scale

            plan = sweep_scale.Plan(
                workers=args.workers or sweep.default_workers(), scheduler=args.scheduler,
                batch=args.batch, chunksize=args.chunksize, parquet=args.parquet,
                resume=args.resume, checkpoint_s=(sweep_scale.CHECKPOINT_S
                                                  if args.checkpoint_s is None
                                                  else args.checkpoint_s),
                scheduler_timeout_s=args.scheduler_timeout)
            rep = sweep_scale.run(cfg, args.n, args.seed, plan, args.worst, progress)
        elif args.bench_workers is not None:
            rep, same = sweep.bench_workers(cfg, args.n, args.seed, args.bench_workers,
                                            args.chunksize, args.worst, progress)
        else:
            rep = sweep.run_sweep(cfg, args.n, args.seed, args.workers or sweep.default_workers(),
                                  args.chunksize, args.worst, progress)
        sweep.print_summary(rep)
        if args.json is not None:
            sweep.write_json(args.json, rep)
        if rep.get("table_error"):
            print(f"sweep.py: error: {rep['table_error']}", file=sys.stderr)
            return 1
        return 0 if same else 1
    except ConfigurationError as exc:  # found once running: a scheduler, a table
        print(f"sweep.py: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        sig = signals.received()
        name = "" if sig is None else f" by {signals.signal_name(sig)}"
        print(f"sweep.py: interrupted{name}", file=sys.stderr)
        return 130 if sig is None else signals.exit_code(sig)
    except BrokenPipeError:  # e.g. piped into head: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
