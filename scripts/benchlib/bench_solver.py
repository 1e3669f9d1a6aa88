"""MuJoCo's solver work along arm7's bare fall and its closed loops, and their cost over a
bare ``mj_step`` (issue 25, round 38; ``scripts/bench_arm7_solver.py`` prints the tables,
docs/compiled.md "Round 38" has the figures).

:func:`solver_walk` steps the engine from the start pose with recorded inputs (or zero
torque) and counts, per step, Newton iterations, constraint rows and the command's
reversals; :func:`timed_rounds` times compiled runs, a bare ``mj_step`` and the runs' own
replays as ``bench_manipulator.arm7_over_bare`` does (CPU slopes between a short and a long
run, interleaved rounds, medians).
"""

from __future__ import annotations

import copy
import os
import time
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout

from clfadapt.sim.arm_loop import ArmSettings, simulate_arm

__all__ = ["SPEC", "compiled_run", "error_rms_um", "solver_walk", "timed_rounds"]

SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
"""The recorded inputs' layout (1, n, nu + nv): ctrl, then qfrc_applied."""


def error_rms_um(res: Any, after_s: float, dt: float) -> float:
    """The end effector's rms distance to its reference after ``after_s`` [s] (rows ``dt``
    [s] apart), in um."""
    en = np.linalg.norm(res.extras["ee"] - res.extras["x_ref"], axis=1)[round(after_s / dt):]
    return 1e6 * float(np.sqrt(np.mean(en ** 2)))


def solver_walk(robot: Any, inputs: np.ndarray | None, n: int, warm2: bool = False
                ) -> dict[str, float]:
    """Per-step means over n ``mj_step`` s from the start pose with ``inputs`` (1, n, nu +
    nv: ctrl, qfrc_applied) or zero torque (None): Newton iterations (``newton``),
    constraint rows (``nefc``), joint limit rows (``limits``), friction rows in the
    quadratic zone (``stick``), the share of steps with 5 or more iterations (``ge5``), and
    (with inputs) |ctrl change| a step [ctrl units] (``du``) and the share of steps where
    some actuator's change reverses sign (``flips``; NaN without inputs). ``warm2``: a
    diagnostic, not the engine's own step: each step's solver warm-started from the qacc of
    two steps back (where the torque alternates step by step) instead of MuJoCo's, the last
    step's."""
    fr, lim = mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF, mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT
    quad = mujoco.mjtConstraintState.mjCNSTRSTATE_QUADRATIC
    m = copy.copy(robot.model)
    d = mujoco.MjData(m)
    robot.set_start(d)
    it, nefc, nlim, stick = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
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


def compiled_run(robot: Any, t: float, **kw: Any) -> tuple[float, Any]:
    """(CPU seconds, result) of a compiled ``t``-s run; RuntimeError where it did not run
    compiled to its end."""
    t0 = time.process_time()
    res = simulate_arm(robot, ArmSettings(duration=t, **kw), compiled=True)
    took = time.process_time() - t0
    if res.meta.get("loop") != "compiled" or res.status != "completed":
        raise RuntimeError(f"the run did not complete compiled: {res.meta.get('loop')}, "
                           f"{res.message}")
    return took, res


def timed_rounds(robot: Any, cases: dict[str, dict[str, Any]], own: dict[str, np.ndarray],
                 dur: float, short: float, n: int, rounds: int
                 ) -> tuple[dict[str, list[float]], list[float]]:
    """Per round, seconds a step: each case's compiled CPU slope between a ``short`` and a
    ``dur`` run (n steps apart), a bare ``mj_step(nstep=n)`` (``bare``), a rollout of zero
    inputs (``rollout_bare``) and of each case's own inputs ``own`` (``own_<case>``); and
    the 1-minute load after each round."""
    cpu = time.process_time
    for kw in cases.values():  # one-time costs out of the rounds (the boundary layer's
        compiled_run(robot, short, **kw)  # rules among them: once per law, and the law
        compiled_run(robot, dur, **kw)  # follows the run's path)
    keys = [*cases, "bare", "rollout_bare", *(f"own_{c}" for c in cases)]
    per: dict[str, list[float]] = {k: [] for k in keys}
    loads: list[float] = []
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    zero = np.zeros_like(next(iter(own.values())))
    for _ in range(rounds):
        for c, kw in cases.items():
            lo, _ = compiled_run(robot, short, **kw)
            hi, _ = compiled_run(robot, dur, **kw)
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
        for key, inp in [("rollout_bare", zero), *((f"own_{c}", own[c]) for c in cases)]:
            t0 = cpu()
            rollout.rollout(m, md, s0, inp, control_spec=SPEC)
            per[key].append((cpu() - t0) / n)
        loads.append(os.getloadavg()[0])
    return per, loads
