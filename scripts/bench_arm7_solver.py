"""Why MuJoCo's step costs more along arm7's closed loop than in its bare fall (issue 25,
helper arm7r): per step, MuJoCo's Newton iterations (``d.solver_niter``), its constraint rows
(``d.nefc``; joint limits, and the dry-friction rows in the quadratic, sticking zone) and the
torque's step-to-step change, along the bare fall (zero torque from the start pose, the
bench's bare step) and along the compiled runs' own motion (their ``ctrl`` and
``qfrc_applied`` replayed, ``benchlib.bench_manipulator._compiled_inputs``; the logic is
``benchlib.bench_solver``'s): regulating and
tracking the 3 cm circle, with the friction cover exact (the shipped law) and with its
boundary layer EPS [m] (and, as diagnostics only: the solver warm-started from two steps
back, ``warm2``, and the closed loops on the model with MuJoCo's default friction impedance,
``soft``; neither is the shipped engine or model); then the same cases timed as
``arm7_over_bare`` times them (the CPU slope between a 2-s and a DURATION-s compiled run, a
bare ``mj_step(nstep=N)`` and the own replays by ``mujoco.rollout``, ROUNDS interleaved
rounds in one process, medians).

Usage: ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 PYTHONPATH=$PWD:$PWD/scripts python
scripts/bench_arm7_solver.py [--rounds 5] [--duration 20] [--eps-reg rest] [--eps-trk auto]``
(docs/compiled.md, "Round 38" and "Round 40", has the figures).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
from typing import Any  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from benchlib.args import layer, positive  # noqa: E402
from benchlib.bench_manipulator import _compiled_inputs  # noqa: E402
from benchlib.bench_solver import (  # noqa: E402
    SPEC,
    compiled_run,
    error_rms_um,
    solver_walk,
    timed_rounds,
)

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf  # noqa: E402
from clfadapt.sim.arm_loop import ArmSettings  # noqa: E402
from clfadapt.sim.references import parse_reference  # noqa: E402


def _widths(text: str) -> list[float | str]:
    """--widths: ``benchlib.args.layer`` s, comma-separated (argparse's type)."""
    return [layer(w) for w in text.split(",")]


def _row(name: str, err: float, w: dict[str, float]) -> str:
    return (f"{name:18s} {err:10.1f} {w['newton']:7.2f} {w['ge5']:5.2f} {w['nefc']:5.2f} "
            f"{w['limits']:6.2f} {w['stick']:5.2f} {w['du']:8.2e} {w['flips']:9.2f}")


def _widths_table(robot: Any, widths: list[float | str], dur: float, n: int, dt: float) -> None:
    """Regulating and tracking at each boundary layer width (and the exact cover): the rms
    error after 2 s [um], Newton iterations a step along the run's own motion, |du| a step."""
    circle = parse_reference("circle:0.03,0.5")
    print(f"{'motion':10s} {'layer m':>8s} {'|e| rms um':>10s} {'|e| max um':>10s} "
          f"{'Newton':>7s} {'|du|':>8s} {'reversals':>9s}")
    for name, ref in (("regulating", None), ("tracking", circle)):
        for w in (None, *widths):
            kw: dict[str, Any] = {} if ref is None else {"reference": ref}
            if w is not None:
                kw["boundary_layer"] = w
            _, res = compiled_run(robot, dur, **kw)
            en = np.linalg.norm(res.extras["ee"] - res.extras["x_ref"], axis=1)[round(2 / dt):]
            st = solver_walk(robot, _compiled_inputs(robot, ArmSettings(duration=dur, **kw), n,
                                                     SPEC), n)
            lab = "exact" if w is None else f"{res.meta['boundary_layer']:.3g}" + (
                {"auto": "a", "rest": "r"}.get(str(w), ""))
            print(f"{name:10s} {lab:>8s} {error_rms_um(res, 2.0, dt):10.1f} "
                  f"{1e6 * float(en.max()):10.1f} {st['newton']:7.2f} {st['du']:8.2e} "
                  f"{st['flips']:9.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description="arm7: MuJoCo's solver work along the bare fall "
                                 "and the closed loops, and their cost over a bare mj_step")
    ap.add_argument("--rounds", type=positive(int), default=5, help="interleaved rounds")
    ap.add_argument("--duration", type=positive(float), default=20.0, help="run [s] (> 2)")
    ap.add_argument("--eps-reg", type=layer, default="rest",
                    help="the boundary layer [m], auto or rest of the regulating case "
                    "(default: rest, the CLI's default at a point)")
    ap.add_argument("--eps-trk", type=layer, default="auto",
                    help="the boundary layer [m], auto or rest of the tracking case "
                    "(default: auto, the CLI's default along the circle)")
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
    dur, short = args.duration, 2.0
    n = round((dur - short) / dt)
    try:
        compiled_run(robot, 0.01)  # built, loaded
        if args.widths is not None:
            _widths_table(robot, args.widths, dur, n, dt)
            return
        own = {c: _compiled_inputs(robot, ArmSettings(duration=dur, **kw), n, SPEC)
               for c, kw in cases.items()}
        print(f"arm7, per step over {n} steps (MuJoCo {mujoco.__version__}, solver "
              f"{robot.model.opt.solver}, iterations {robot.model.opt.iterations}, tolerance "
              f"{robot.model.opt.tolerance:g})")
        print(f"{'motion':18s} {'|e| rms um':>10s} {'Newton':>7s} {'>=5':>5s} {'nefc':>5s} "
              f"{'limits':>6s} {'stick':>5s} {'|du|':>8s} {'reversals':>9s}")
        rows = [("bare fall", None, np.nan)]
        for c, kw in cases.items():
            rows.append((c, own[c], error_rms_um(compiled_run(robot, dur, **kw)[1], short, dt)))
        rows.append(("regulation, warm2", own["regulation"], np.nan))
        rows.append(("tracking, warm2", own["tracking"], np.nan))
        soft = from_mjcf(ARM7_XML, ee="ee")  # MuJoCo's default friction impedance: a diagnostic
        soft.model.dof_solimp[:] = [0.9, 0.95, 0.001, 0.5, 2.0]
        soft.model.dof_solref[:] = [0.02, 1.0]
        for c in ("regulation", "tracking"):
            kw = cases[c]
            err = error_rms_um(compiled_run(soft, dur, **kw)[1], short, dt)
            inp = _compiled_inputs(soft, ArmSettings(duration=dur, **kw), n, SPEC)
            print(_row(c + ", soft", err, solver_walk(soft, inp, n)))
        for name, inp, err in rows:
            print(_row(name, err, solver_walk(robot, inp, n, warm2=name.endswith("warm2"))))
        per, loads = timed_rounds(robot, cases, own, dur, short, n, args.rounds)
    except RuntimeError as e:
        raise SystemExit(f"bench_arm7_solver.py: error: {e}") from None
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
