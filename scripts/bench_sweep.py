"""Batched against single-run sweep cases, with python-control as the peer row.

Usage::

    python scripts/bench_sweep.py [--plant ode|manipulator] [--n-batch N] [--n-single N]
                                  [--n-peer 3] [--seed 0] [--workers K] [--duration 20]
                                  [--dt 1e-3] [--json PATH]
    python scripts/bench_sweep.py --plant manipulator --reference circle:0.02,0.5
                                  [--duration 20] [--rounds 3] [--json PATH]

What each row is, the reference and the errors: see ``scripts/benchlib/bench_sweep.py``
(ode: 8192 batched cases, 20 single ones by default). The JSON has ``batched_runs_per_min``,
``single_runs_per_min``, ``ratio`` and ``python_control_runs_per_min`` (None without the
extra ``[control]``), and the details. ``--plant manipulator``
(``scripts/benchlib/bench_manipulator.py``; 40 batched, 6 single cases by default):
``single_runs_per_min``, ``compiled_runs_per_min``, ``batched_runs_per_min``,
``bare_runs_per_min``, ``closed_loop_over_bare_step``, ``max_x1_error_m``,
``realism_batched_over_bare`` (the ``--realism --remedies`` sweep batched over the bare
engine, side by side; ``realism_batched_over_bare_cpu`` over CPU seconds;
``realism_dask_batched_over_bare`` the same on Dask; ``--realism-only`` measures only these,
``--rounds`` times), and (issue 25)
``whole_robot_over_bare_step`` and ``arm7_over_bare_step``, each in process beside a bare
``mj_step`` of its own model (the whole robot: the compiled step detecting with the
identification of C, the CPU-time slope of a 50-s minus a 10-s run, the median of 3 rounds,
each round's ratio and load in ``whole_robot_over_bare_step_rounds`` and
``whole_robot_load_avg_rounds``; the earlier figure, one Python-loop run timed with its
set-up, in ``whole_robot_python_over_bare_step``; arm7: the compiled arm step tracking the
3 cm circle, with the friction cover's boundary layer at the width rule (the arm CLI's default
along a circle; the exact cover's in ``arm7_exact_{regulation,tracking}_over_bare_step``);
with ``arm7_regulation_over_bare_step`` (regulating at the rest rule, the CLI's default at a
point), ``arm7_tracking_over_bare_step`` and the same over a
replay of the tracking run's commands, ``arm7_*_over_replay_step``, and regulation over a
replay of its own, ``arm7_regulation_over_its_replay_step``).
``--plant manipulator --reference SPEC`` measures a tracking run's closed loop over a bare
``mj_step`` instead, compiled and Python side by side
(``benchlib.bench_manipulator.run_tracking``): ``over_bare_step``,
``compiled_over_python``, ``max_x1_error_m``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # elementwise numpy and 2x2 algebra: threads only compete

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from benchlib.args import positive  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--plant", choices=("ode", "manipulator"), default="ode")
    p.add_argument("--n-batch", type=positive(int), default=None)
    p.add_argument("--n-single", type=positive(int), default=None)
    p.add_argument("--n-peer", type=positive(int), default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=positive(int), default=None)
    p.add_argument("--duration", type=positive(float), default=20.0)
    p.add_argument("--dt", type=positive(float), default=1e-3)
    p.add_argument("--reference", default=None, metavar="SPEC",
                   help="manipulator: time a tracking run's loop (circle:R,F, ...)")
    p.add_argument("--rounds", type=positive(int), default=3,
                   help="with --reference: rounds of the side-by-side processes")
    p.add_argument("--realism-only", action="store_true",
                   help="manipulator: only the realism sweep's row against the bare engine")
    p.add_argument("--json", type=Path, default=None, metavar="PATH")
    p.add_argument("--force", action="store_true",
                   help="replace an existing --json that is not JSON")
    args = p.parse_args(argv)
    from clfadapt.io.outputs import check_cli, write_text

    if not check_cli("bench_sweep.py", [("--json", args.json)], force=args.force,
                     kinds={"--json": "json"}):
        return 2
    if args.reference is not None:
        return _tracking(args)
    if args.realism_only:
        return _realism(args)
    from benchlib import bench_sweep

    rep = bench_sweep.run_any(args.plant, args.n_batch, args.n_single, args.n_peer, args.seed,
                              args.workers, args.duration, args.dt, out=sys.stdout)
    print(bench_sweep.format_any(rep))
    if args.json is not None:
        write_text(args.json, json.dumps(rep, indent=1, default=float) + "\n")
    return 0


def _tracking(args: argparse.Namespace) -> int:
    from benchlib import bench_manipulator

    from clfadapt.errors import ClfadaptError
    from clfadapt.io.outputs import write_text
    from clfadapt.sim.references import parse_reference

    try:
        if parse_reference(args.reference) is None or args.plant != "manipulator":
            raise ClfadaptError("--reference needs --plant manipulator and a trajectory")
    except ClfadaptError as exc:
        print(f"bench_sweep.py: error: {exc}", file=sys.stderr)
        return 2
    rep = bench_manipulator.run_tracking(args.reference, args.duration, args.dt, args.rounds,
                                         out=sys.stdout)
    print(bench_manipulator.format_tracking(rep))
    if args.json is not None:
        write_text(args.json, json.dumps(rep, indent=1, default=float) + "\n")
    return 0


def _realism(args: argparse.Namespace) -> int:
    """``--realism-only``: the realism sweep batched over the bare engine, on the pool and on
    Dask where it is installed (``benchlib.bench_manipulator.realism_batched``)."""
    import importlib.util

    from benchlib import bench_manipulator

    from clfadapt.io.outputs import write_text

    if args.plant != "manipulator":
        print("bench_sweep.py: error: --realism-only needs --plant manipulator", file=sys.stderr)
        return 2
    rep = bench_manipulator.realism_batched(
        args.n_batch or 40, args.n_single or 6, args.seed, args.workers, args.duration,
        args.dt, rounds=args.rounds, dask=importlib.util.find_spec("distributed") is not None,
        out=sys.stdout)
    if args.json is not None:
        write_text(args.json, json.dumps(rep, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
