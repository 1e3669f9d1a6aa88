#!/usr/bin/env python
"""The paper's section-4 example, headless.

    python sims/paper.py --case {C1,C2,all} --plant {ode,mujoco,manipulator}
        --law {prop1,paper-B} --robust {worst-case,paper,none} --delta d1,d2
        --duration S --dt S --npz PATH --out PATH.rrd

Prints a one-screen summary and records the run to runs/paper_<case>_<plant>.rrd (open it with
``rerun FILE.rrd``). Bad arguments get a one-line message and exit code 2. A run that stops
early (divergence, NaN, an exception, Ctrl-C) keeps everything recorded up to then, says what
happened and when, and exits 1 (130 for Ctrl-C).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from clfadapt.errors import ClfadaptError, ConfigurationError
from clfadapt.io.result import SimulationResult
from clfadapt.paper.scenarios import PLANTS, Scenario, run_engine, run_ode


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        sys.stderr.write(f"paper.py: error: {message}\n")
        raise SystemExit(2)


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"malformed number {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(description="The paper's section-4 example, headless.", allow_abbrev=False)
    p.add_argument("--case", default="C1", help="C1, C2 or all (default C1)")
    p.add_argument("--plant", default="ode", help=f"one of {', '.join(PLANTS)} (default ode)")
    p.add_argument("--law", default="prop1", choices=["prop1", "paper-B"])
    p.add_argument("--robust", default="worst-case", choices=["worst-case", "paper", "none"])
    p.add_argument("--delta", default="0,0", help="d1,d2 | adversarial | sin (default 0,0)")
    p.add_argument("--duration", type=_float, default=20.0, help="[s] (default 20)")
    p.add_argument("--dt", type=_float, default=1e-3, help="[s] (default 1e-3)")
    p.add_argument("--gamma", type=_float, default=None,
                   help="adaptation gain (default 1; 1e4 on the manipulator, i.e. 1 in cm)")
    p.add_argument("--torque-bound", type=_float, default=None,
                   help="per-actuator bound [N m]; paper-B defaults to 50 (1 N m on the "
                        "manipulator)")
    p.add_argument("--npz", type=Path, default=None, help="write the arrays to this .npz")
    p.add_argument("--out", type=Path, default=None,
                   help="recording path (default runs/paper_<case>_<plant>.rrd)")
    p.add_argument("--no-record", action="store_true", help="write no .rrd recording")
    p.add_argument("--spawn", action="store_true", help="also stream to a live Rerun viewer")
    p.add_argument("--x0", default=None, metavar="X,Y,VX,VY",
                   help="initial error and velocity (default 5,-2,0,0; manipulator "
                        "0.05,-0.02,0,0 m)")
    p.add_argument("--model", default=None, metavar="MJCF",
                   help="use this MJCF file instead of the shipped model (engine plants)")
    p.add_argument("--no-compensation", action="store_true",
                   help="manipulator: no nominal friction compensation")
    p.add_argument("--no-friction", action="store_true",
                   help="manipulator: switch the joint friction off")
    p.add_argument("--peer", default=None, metavar="NAME",
                   help="run a peer controller instead of --law (slotine-li, pd, "
                        "computed-torque, ref10, ref10-raw, ...; see clfadapt.taskspace.baselines)")
    p.add_argument("--fault-nan-at", type=_float, default=None, metavar="S",
                   help="inject a NaN into the plant at sim time S (tests clean stops)")
    return p


def summary(res: SimulationResult) -> str:
    """The one-screen table."""
    m = res.metrics()
    meta = res.meta
    bound = meta.get("torque_bound")
    settle = "not reached" if np.isnan(m.settle_2pct_s) else f"{m.settle_2pct_s:.3f} s"
    rise = f"{m.max_w_rise:.3e}" + (" (W fell on every step)" if m.max_w_rise < 0 else "")
    rows = [
        ("case / plant", f"{meta.get('case')} / {meta.get('plant')}"),
        ("law / robust", f"{meta.get('law')} / {meta.get('robust')}" if not meta.get("peer")
         else f"peer {meta['peer']}"),
        ("delta", str(meta.get("delta"))),
        ("dt / duration", f"{meta['dt']:g} s / {meta['duration']:g} s"),
        ("gamma", f"{meta.get('gamma'):g}"),
        ("torque bound", "none" if bound is None else
         f"{np.max(bound):g} (saturated {100 * m.saturated_fraction:.1f}% of samples)"),
        ("status", res.status + (f": {res.message}" if res.message else "")),
        ("2% settling time", settle),
        ("final |x|", f"{m.final_norm:.3e}"),
        ("IAE of |x|", f"{m.iae:.4f}"),
        ("integral |tau|^2", f"{m.effort:.4f}"),
        ("peak |tau|", f"{m.peak_tau:.4f}"),
        ("largest rise of W", rise),
        (f"Chat at {res.t[-1]:g} s", np.array2string(res.c_hat[-1], precision=3)
         .replace("\n", "")),
        ("true C", np.array2string(res.c_true, precision=3).replace("\n", "")),
        ("V, W at end", f"{res.V[-1]:.3e}, {res.W[-1]:.4f}"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


def _record_path(args: argparse.Namespace, sc: Scenario, n_runs: int) -> Path:
    if args.out is None:
        return Path("runs") / f"paper_{sc.case}_{sc.plant}.rrd"
    if n_runs == 1:
        return args.out
    return args.out.with_name(f"{args.out.stem}_{sc.case}{args.out.suffix or '.rrd'}")


class Progress:
    """A sink that shows progress on a terminal (stderr) and forwards chunks to ``inner``.

    Quiet when stderr is not a terminal. Updated once per chunk of samples.
    """

    def __init__(self, inner: object | None, duration: float, label: str) -> None:
        self.inner = inner
        self.duration = duration
        self.label = label
        self.tty = sys.stderr.isatty()

    def log_columns(self, t: np.ndarray, *args: object, **kwargs: object) -> None:
        if self.inner is not None:
            self.inner.log_columns(t, *args, **kwargs)  # type: ignore[attr-defined]
        if self.tty and len(t):
            frac = min(1.0, float(t[-1]) / self.duration)
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\r  {self.label} [{bar:<30}] {t[-1]:6.2f} / {self.duration:g} s")
            sys.stderr.flush()

    def done(self) -> None:
        if self.tty:
            sys.stderr.write("\r" + " " * 70 + "\r")
            sys.stderr.flush()


def parse_x0(text: str | None) -> np.ndarray | None:
    """``x,y,vx,vy`` -> (4,) array; ConfigurationError if malformed."""
    if text is None:
        return None
    try:
        x0 = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ConfigurationError(f"malformed --x0 {text!r}: expected 'x,y,vx,vy'") from None
    if x0.shape != (4,) or not np.all(np.isfinite(x0)):
        raise ConfigurationError(f"malformed --x0 {text!r}: expected four numbers x,y,vx,vy")
    return x0


def _peer(name: str, sc: Scenario) -> object:
    """A peer controller at its default gains, with the scenario's friction model and gain."""
    from clfadapt.taskspace.baselines import make_peer

    friction = None
    if sc.plant == "manipulator" and sc.compensate:
        from clfadapt.paper.scenarios import make_view
        from clfadapt.taskspace.friction import FrictionModel

        fp = make_view(sc.plant).friction_params()
        friction = FrictionModel(fp.coulomb, fp.viscous, sc.v_eps)
    return make_peer(name, c_true=sc.c_true(), friction=friction, gamma=sc.adaptation_gain())


def run_one(sc: Scenario, args: argparse.Namespace, n_runs: int, peer: object = None) -> int:
    from clfadapt.io.recording import Recorder

    rec = None
    pm = sc.plant == "manipulator"
    runner = run_ode if sc.plant == "ode" else run_engine
    kwargs = {} if sc.plant == "ode" else {"model_path": args.model}
    if sc.plant != "ode":
        from clfadapt.paper.scenarios import make_view

        make_view(sc.plant, args.model)  # a bad model fails here, before a file is written
    if not args.no_record:
        path = _record_path(args, sc, n_runs)
        rec = Recorder(path, recording_name=f"paper {sc.case} {sc.plant} {args.peer or sc.law}",
                       c_true=np.asarray(sc.c_true()), n_act=3 if pm else 2,
                       position_unit="m" if pm else "", mechanism=pm, mechanism_every=10,
                       spawn=args.spawn)
    progress = Progress(rec, sc.duration, f"{sc.case} {sc.plant}")
    if peer is not None:
        kwargs["controller"] = peer
    try:
        res = runner(sc, sink=progress if (rec is not None or progress.tty) else None,
                     **kwargs)
        res.meta["peer"] = args.peer
        if rec is not None and not res.completed:
            rec.log_event(float(res.t[-1]), f"{res.status}: {res.message}", level="error")
    finally:
        progress.done()
        if rec is not None:
            rec.close()
    print(f"clfadapt: paper example, {sc.case} on the {sc.plant} plant")
    print(summary(res))
    if rec is not None:
        print(f"  recording          {rec.path}  (view: rerun {rec.path})")
    if args.npz is not None:
        path = args.npz if n_runs == 1 else args.npz.with_name(
            f"{args.npz.stem}_{sc.case}{args.npz.suffix or '.npz'}")
        path.parent.mkdir(parents=True, exist_ok=True)
        res.save_npz(path)
        print(f"  npz                {path}")
    if res.status == "interrupted":
        sys.stderr.write(f"paper.py: {sc.case}: {res.message}\n")
        return 130
    if not res.completed:
        sys.stderr.write(f"paper.py: {sc.case}: {res.status}: {res.message}\n")
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    cases = ["C1", "C2"] if args.case == "all" else [args.case]
    runs = []
    try:
        for case in cases:
            sc = Scenario(case=case, plant=args.plant, law=args.law, robust=args.robust,
                          delta=args.delta, duration=args.duration, dt=args.dt,
                          gamma=args.gamma, torque_bound=args.torque_bound,
                          fault_nan_at=args.fault_nan_at, x0=parse_x0(args.x0),
                          compensate=not args.no_compensation, friction=not args.no_friction)
            sc.validate()  # also parses the delta spec
            # an unknown peer fails here, before any file is written
            peer = None if args.peer is None else _peer(args.peer, sc)
            runs.append((sc, peer))
    except ClfadaptError as exc:
        sys.stderr.write(f"paper.py: error: {exc}\n")
        return 2
    code = 0
    for sc, peer in runs:
        try:
            code = max(code, run_one(sc, args, len(runs), peer))
        except ClfadaptError as exc:
            sys.stderr.write(f"paper.py: error: {exc}\n")
            return 2
    return code


if __name__ == "__main__":
    try:
        exit_code = main()
    except BrokenPipeError:  # e.g. piped into `head`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        exit_code = 1
    raise SystemExit(exit_code)
