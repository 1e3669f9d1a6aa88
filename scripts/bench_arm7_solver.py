"""Why MuJoCo's step costs more along arm7's closed loop than in its bare fall (issue 25,
helper arm7r): per step, MuJoCo's Newton iterations (``d.solver_niter``), its constraint rows
(``d.nefc``; joint limits, and the dry-friction rows in the quadratic, sticking zone) and the
torque's step-to-step change, along the bare fall (zero torque from the start pose, the
bench's bare step) and along the compiled runs' own motion (their ``ctrl`` and
``qfrc_applied`` replayed, ``benchlib.bench_manipulator._compiled_inputs``): regulating and
tracking the 3 cm circle, with the friction cover exact (the shipped law) and with its
boundary layer EPS [m] (and, as diagnostics only: the solver warm-started from two steps
back, ``warm2``, and the closed loops on the model with MuJoCo's default friction impedance,
``soft``; neither is the shipped engine or model); then the same cases timed as
``arm7_over_bare`` times them (the CPU slope between a 2-s and a DURATION-s compiled run, a
bare ``mj_step(nstep=N)`` and the own replays by ``mujoco.rollout``, ROUNDS interleaved
rounds in one process, medians).

Usage: ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 PYTHONPATH=$PWD:$PWD/scripts python
scripts/bench_arm7_solver.py [--rounds 5] [--duration 20] [--eps-reg 7e-5] [--eps-trk 3e-4]``
(docs/compiled.md, "Round 38", has the figures).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import time  # noqa: E402
from typing import Any  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from benchlib.bench_manipulator import _compiled_inputs  # noqa: E402
from mujoco import rollout  # noqa: E402

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf  # noqa: E402
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm  # noqa: E402
from clfadapt.sim.references import parse_reference  # noqa: E402

SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED


def _positive(kind: type) -> Any:
    def parse(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"must be positive: {text}")
        return v
    return parse


def _widths(text: str) -> list[float]:
    """--widths: positive numbers, comma-separated (argparse's type)."""
    return [_positive(float)(w) for w in text.split(",")]


def _widths_table(robot: Any, widths: list[float], dur: float, n: int) -> None:
    """Regulating and tracking at each boundary layer width (and the exact cover): the rms
    error after 2 s [um], Newton iterations a step along the run's own motion, |du| a step."""
    circle = parse_reference("circle:0.03,0.5")
    dt = float(robot.model.opt.timestep)
    print(f"{'motion':10s} {'layer m':>8s} {'|e| rms um':>10s} {'|e| max um':>10s} "
          f"{'Newton':>7s} {'|du|':>8s}")
    for name, ref in (("regulating", None), ("tracking", circle)):
        for w in (None, *widths):
            kw: dict[str, Any] = {} if ref is None else {"reference": ref}
            if w is not None:
                kw["boundary_layer"] = w
            res = simulate_arm(robot, ArmSettings(duration=dur, **kw), compiled=True)
            en = np.linalg.norm(res.extras["ee"] - res.extras["x_ref"], axis=1)[round(2 / dt):]
            st = _walk(robot, _compiled_inputs(robot, ArmSettings(duration=dur, **kw), n, SPEC),
                       n)
            rms = 1e6 * float(np.sqrt(np.mean(en ** 2)))
            print(f"{name:10s} {w or 'exact'!s:>8s} {rms:10.1f} {1e6 * float(en.max()):10.1f} "
                  f"{st['newton']:7.2f} {st['du']:8.2e}")


def _walk(robot: Any, inputs: np.ndarray | None, n: int, warm2: bool = False
          ) -> dict[str, float]:
    """Per-step means over n ``mj_step`` s from the start pose with ``inputs`` (1, n, nu +
    nv: ctrl, qfrc_applied) or zero torque (None): Newton iterations, constraint rows, joint
    limit rows, friction rows in the quadratic zone, the share of steps with 5 or more
    iterations, and (with inputs) |ctrl change| a step [ctrl units] and the share of steps
    where some actuator's change reverses sign. ``warm2``: a diagnostic, not the engine's
    own step: each step's solver warm-started from the qacc of two steps back (where the
    torque alternates step by step) instead of MuJoCo's, the last step's."""
    fr, lim = mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF, mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT
    quad = mujoco.mjtConstraintState.mjCNSTRSTATE_QUADRATIC
    m = copy.copy(robot.model)
    d = mujoco.MjData(m)
    robot.set_start(d)
    it = np.zeros(n)
    nefc = np.zeros(n)
    nlim = np.zeros(n)
    stick = np.zeros(n)
    back = [d.qacc.copy(), d.qacc.copy()]
    for i in range(n):
        if inputs is not None:
            d.ctrl[:] = inputs[0, i, :m.nu]
            d.qfrc_applied[:] = inputs[0, i, m.nu:]
        if warm2 and i >= 2:
            d.qacc_warmstart[:] = back[i % 2]
        mujoco.mj_step(m, d)
        back[i % 2] = d.qacc.copy()
        ne = int(d.nefc)
        t, st = d.efc_type[:ne], d.efc_state[:ne]
        it[i], nefc[i] = d.solver_niter[0], ne
        nlim[i] = np.sum(t == lim)
        stick[i] = np.sum((t == fr) & (st == quad))
    out = {"newton": it.mean(), "ge5": np.mean(it >= 5), "nefc": nefc.mean(),
           "limits": nlim.mean(), "stick": stick.mean(), "du": np.nan, "flips": np.nan}
    if inputs is not None:
        du = np.diff(inputs[0, :, :m.nu], axis=0)
        out["du"] = float(np.abs(du).mean())
        out["flips"] = float(np.mean(np.any(np.sign(du[1:]) * np.sign(du[:-1]) < 0, axis=1)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description="arm7: MuJoCo's solver work along the bare fall "
                                 "and the closed loops, and their cost over a bare mj_step")
    ap.add_argument("--rounds", type=_positive(int), default=5, help="interleaved rounds")
    ap.add_argument("--duration", type=_positive(float), default=20.0, help="run [s] (> 2)")
    ap.add_argument("--eps-reg", type=_positive(float), default=7e-5,
                    help="the boundary layer [m] of the regulating case")
    ap.add_argument("--eps-trk", type=_positive(float), default=3e-4,
                    help="the boundary layer [m] of the tracking case")
    ap.add_argument("--widths", type=_widths, default=None, metavar="W[,W...]",
                    help="only the solver table, both motions at each boundary layer W [m]")
    args = ap.parse_args()
    if not args.duration > 2.0:
        ap.error(f"--duration must exceed the 2-s short run: {args.duration}")
    robot = from_mjcf(ARM7_XML, ee="ee")
    dt = float(robot.model.opt.timestep)
    circle = parse_reference("circle:0.03,0.5")
    cases = {"regulation": {}, "regulation_layer": {"boundary_layer": args.eps_reg},
             "tracking": {"reference": circle},
             "tracking_layer": {"reference": circle, "boundary_layer": args.eps_trk}}
    simulate_arm(robot, ArmSettings(duration=0.01), compiled="wait")  # built, loaded
    dur, short = args.duration, 2.0
    n = round((dur - short) / dt)
    cpu = time.process_time
    if args.widths is not None:
        _widths_table(robot, args.widths, dur, n)
        return

    def run(t: float, **kw: Any) -> tuple[float, Any]:
        t0 = cpu()
        res = simulate_arm(robot, ArmSettings(duration=t, **kw), compiled=True)
        took = cpu() - t0
        if res.meta.get("loop") != "compiled" or res.status != "completed":
            raise SystemExit(f"bench_arm7_solver.py: error: the run did not complete compiled: "
                             f"{res.meta.get('loop')}, {res.message}")
        return took, res

    own = {c: _compiled_inputs(robot, ArmSettings(duration=dur, **kw), n, SPEC)
           for c, kw in cases.items()}
    print(f"arm7, per step over {n} steps (MuJoCo {mujoco.__version__}, solver "
          f"{robot.model.opt.solver}, iterations {robot.model.opt.iterations}, tolerance "
          f"{robot.model.opt.tolerance:g})")
    print(f"{'motion':18s} {'|e| rms um':>10s} {'Newton':>7s} {'>=5':>5s} {'nefc':>5s} "
          f"{'limits':>6s} {'stick':>5s} {'|du|':>8s} {'reversals':>9s}")
    rows = [("bare fall", None, np.nan)]
    for c, kw in cases.items():
        _, res = run(dur, **kw)
        en = np.linalg.norm(res.extras["ee"] - res.extras["x_ref"], axis=1)[round(short / dt):]
        rows.append((c, own[c], 1e6 * float(np.sqrt(np.mean(en ** 2)))))
    rows.append(("regulation, warm2", own["regulation"], np.nan))
    rows.append(("tracking, warm2", own["tracking"], np.nan))
    soft = from_mjcf(ARM7_XML, ee="ee")  # MuJoCo's default friction impedance: a diagnostic
    soft.model.dof_solimp[:] = [0.9, 0.95, 0.001, 0.5, 2.0]
    soft.model.dof_solref[:] = [0.02, 1.0]
    for c in ("regulation", "tracking"):
        kw = cases[c]
        res = simulate_arm(soft, ArmSettings(duration=dur, **kw), compiled=True)
        en = np.linalg.norm(res.extras["ee"] - res.extras["x_ref"], axis=1)[round(short / dt):]
        w = _walk(soft, _compiled_inputs(soft, ArmSettings(duration=dur, **kw), n, SPEC), n)
        print(f"{c + ', soft':18s} {1e6 * float(np.sqrt(np.mean(en ** 2))):10.1f} "
              f"{w['newton']:7.2f} {w['ge5']:5.2f} {w['nefc']:5.2f} {w['limits']:6.2f} "
              f"{w['stick']:5.2f} {w['du']:8.2e} {w['flips']:9.2f}")
    for name, inp, err in rows:
        w = _walk(robot, inp, n, warm2=name.endswith("warm2"))
        print(f"{name:18s} {err:10.1f} {w['newton']:7.2f} {w['ge5']:5.2f} {w['nefc']:5.2f} "
              f"{w['limits']:6.2f} {w['stick']:5.2f} {w['du']:8.2e} {w['flips']:9.2f}")
    for kw in cases.values():  # one-time costs out of the rounds
        run(0.5, **kw)
    keys = [*cases, "bare", "rollout_bare", *(f"own_{c}" for c in cases)]
    per: dict[str, list[float]] = {k: [] for k in keys}
    loads = []
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    for _ in range(args.rounds):
        for c, kw in cases.items():
            lo, _ = run(short, **kw)
            hi, _ = run(dur, **kw)
            per[c].append((hi - lo) / n)
        m = copy.copy(robot.model)
        d = mujoco.MjData(m)
        robot.set_start(d)
        t0 = cpu()
        mujoco.mj_step(m, d, nstep=n)
        per["bare"].append((cpu() - t0) / n)
        md = mujoco.MjData(m)
        robot.set_start(md)
        s0 = np.zeros((1, mujoco.mj_stateSize(m, full)))
        mujoco.mj_getState(m, md, s0[0], full)
        for key, inp in [("rollout_bare", np.zeros_like(own["regulation"])),
                         *((f"own_{c}", own[c]) for c in cases)]:
            t0 = cpu()
            rollout.rollout(m, md, s0, inp, control_spec=SPEC)
            per[key].append((cpu() - t0) / n)
        loads.append(os.getloadavg()[0])
    med = {k: float(np.median(v)) for k, v in per.items()}
    ro = med["rollout_bare"] - med["bare"]
    print(f"\n{args.rounds} rounds, load {min(loads):.2f}-{max(loads):.2f}; bare mj_step "
          f"{1e6 * med['bare']:.2f} us, the rollout's own cost {1e6 * ro:.2f} us a step")
    print(f"{'case':18s} {'us':>6s} {'/bare':>6s} {'replay us':>9s} {'replay/bare':>11s} "
          f"{'controller us':>13s}  rounds over bare")
    for c in cases:
        ow = med[f"own_{c}"] - ro
        print(f"{c:18s} {1e6 * med[c]:6.2f} {med[c] / med['bare']:6.2f} {1e6 * ow:9.2f} "
              f"{med[f'own_{c}'] / med['rollout_bare']:11.2f} {1e6 * (med[c] - ow):13.2f}  "
              + " ".join(f"{a / b:.2f}" for a, b in zip(per[c], per["bare"], strict=True)))


if __name__ == "__main__":
    main()
