"""The dedicated planar path against the generic one, per step, side by side in one process
(``python scripts/bench_generic.py [--states N] [--repeat R] [--loops SECONDS]`` prints
:func:`table` of :func:`per_step` and :func:`loops`).

On the states of a real run (C1 from (5, -2, 0, 0) cm on the manipulator, the dedicated path
driving it), each piece of one control step is timed for both paths on the same states:

- **readout**: the dedicated ``ManipulatorView.state()`` (closed-form 2x2 blocks on the
  engine's efc_J, M and qfrc_bias after ``mj_step1``) against ``MjcfRobot.state()`` of
  :func:`~clfadapt.robots.oracle.planar_robot` (SVD null space, M-weighted reduction;
  ``forward=False``: on the same step1'd data, and with its own mj_fwdPosition +
  mj_fwdVelocity as the arm loop calls it on the controller's copy);
- **law**: the dedicated float kernel ``TaskSpaceLaw.law_floats`` (Proposition 1, friction
  model) against :class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND` with the same settings
  (:func:`~clfadapt.robots.oracle.generic_law`);
- **engine**: ``mj_step1 + mj_step2`` of the model, for scale;
- with ``--loops``: whole runs of that length, the dedicated Python loop
  (``run_engine``), the dedicated compiled step (``compiled="wait"``: built first if need
  be, the build not timed) and the generic arm loop with the paper's law
  (``ArmSettings(clf="paper")``; the compiled arm step does not take closed chains), per
  step.

Each figure is the best of R repeats over the N states (microseconds per step); the ratio
column is generic over dedicated. On a shared machine compare the ratios.
"""

from __future__ import annotations

import time
from typing import Any

import mujoco
import numpy as np

from clfadapt.robots.oracle import generic_law, planar_robot
from clfadapt.run.scenarios import Scenario, friction_model, prepare_view, run_engine

__all__ = ["loops", "per_step", "table"]


def _states(n: int) -> tuple[Any, Any, list[tuple[np.ndarray, np.ndarray]]]:
    """The view, the dedicated law and n (qpos, qvel) of a real C1 run (every 10 ms)."""
    sc = Scenario(plant="manipulator", case="C1", duration=max(0.01 * n, 0.01))
    view = prepare_view(sc)
    law = sc.controller(friction=friction_model(sc, view))
    res = run_engine(sc, view=prepare_view(sc))
    x = res.x[::10][:n]
    out = []
    for row in x:
        view.set_task_state(view.target + row[:2], row[2:])
        out.append((view.data.qpos.copy(), view.data.qvel.copy()))
    return view, law, out


def _best(fn: Any, states: list[Any], repeat: int) -> float:
    """Best of ``repeat`` passes of fn over the states: microseconds per state."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for s in states:
            fn(s)
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / len(states)


def per_step(n: int = 200, repeat: int = 5) -> list[tuple[str, float, float]]:
    """(piece, dedicated us, generic us) per piece of the step (module docstring)."""
    view, law, states = _states(n)
    robot = planar_robot()
    gl = generic_law(law, robot)
    m, d = view.model, view.data
    gd = mujoco.MjData(robot.model)
    fd = robot.friction_dofs()
    fric = robot.fric[fd]
    zero = np.zeros(2)

    # the step1'd data of every state, once (both readouts then read the same engine arrays)
    prepared = []
    for q, v in states:
        d.qpos[:] = q
        d.qvel[:] = v
        mujoco.mj_step1(m, d)
        st = view.state()
        prepared.append((q, v, st.x1.copy(), st.x2.copy(), st.M.tolist(), st.J.tolist(),
                         st.bias.tolist()))
        gd.qpos[:] = q
        gd.qvel[:] = v
    gstates = []
    for q, v, *_ in prepared:
        gd.qpos[:] = q
        gd.qvel[:] = v
        gst = robot.state(gd)
        gstates.append((gst, q, v))

    def load(s: Any) -> None:
        d.qpos[:] = s[0]
        d.qvel[:] = s[1]
        mujoco.mj_step1(m, d)

    def ded_read(s: Any) -> None:
        load(s)
        view.state()

    gd_pre = mujoco.MjData(robot.model)

    def gen_read(s: Any) -> None:
        gd_pre.qpos[:] = s[0]
        gd_pre.qvel[:] = s[1]
        mujoco.mj_step1(robot.model, gd_pre)
        robot.state(gd_pre, forward=False)

    def gen_read_fwd(s: Any) -> None:
        gd_pre.qpos[:] = s[0]
        gd_pre.qvel[:] = s[1]
        mujoco.mj_step1(robot.model, gd_pre)
        robot.state(gd_pre)

    def step1_only(s: Any) -> None:
        load(s)

    def ded_law(s: Any) -> None:
        _, _, x1, x2, M, J, b = s
        law.law_floats(x1[0], x1[1], x2[0], x2[1], M, J, b, 0.1, 0.2, 0.3, 0.4)

    c_hat = np.array([[0.1, 0.2], [0.3, 0.4]])

    def gen_law(s: Any) -> None:
        gst = s[0]
        gl(gst.x, gst.xd, zero, zero, gst.M, gst.J, gst.bias, c_hat,
           friction=(gst.Jbar[fd], fric))

    def engine(s: Any) -> None:
        d.qpos[:] = s[0]
        d.qvel[:] = s[1]
        mujoco.mj_step1(m, d)
        mujoco.mj_step2(m, d)

    t_step1 = _best(step1_only, states, repeat)
    rows = [
        ("readout (after mj_step1)", _best(ded_read, states, repeat) - t_step1,
         _best(gen_read, states, repeat) - t_step1),
        ("readout, generic with its own forward", _best(ded_read, states, repeat) - t_step1,
         _best(gen_read_fwd, states, repeat) - t_step1),
        ("law (Prop. 1, friction model)", _best(ded_law, prepared, repeat),
         _best(gen_law, gstates, repeat)),
    ]
    rows.append(("readout + law", rows[0][1] + rows[2][1], rows[1][2] + rows[2][2]))
    eng = _best(engine, states, repeat)
    rows.append(("engine mj_step1 + mj_step2 (both)", eng, eng))
    return rows


def loops(duration: float) -> list[tuple[str, float, float]]:
    """Whole runs per step [us]: (name, dedicated, generic)."""
    from clfadapt.sim.arm_loop import ArmSettings, simulate_arm

    sc = Scenario(plant="manipulator", case="C1", duration=duration)
    n = round(duration / sc.dt) + 1
    t0 = time.perf_counter()
    run_engine(sc)
    py = time.perf_counter() - t0
    run_engine(Scenario(plant="manipulator", case="C1", duration=0.01), compiled="wait")
    t0 = time.perf_counter()
    r = run_engine(sc, compiled=True)
    comp = time.perf_counter() - t0
    if r.meta.get("loop") != "compiled":
        comp = float("nan")
    x0 = np.array([0.05, -0.02])
    view = prepare_view(sc)
    view.set_task_state(view.target + x0, (0.0, 0.0))
    from clfadapt.robots.mjcf import from_mjcf
    from clfadapt.robots.planar_pm import PLANAR_PM_XML

    probe = planar_robot()
    robot = from_mjcf(PLANAR_PM_XML, ee="ee", axes="xy", friction="model",
                      q0=view.data.qpos[probe.qpos_adr].copy())
    t0 = time.perf_counter()
    simulate_arm(robot, ArmSettings(duration=duration, clf="paper", gamma=1e4,
                                    target_offset=-x0))
    arm = time.perf_counter() - t0
    us = 1e6 / n
    return [("whole loop, Python (dedicated: run_engine; generic: simulate_arm)",
             py * us, arm * us),
            ("whole loop, dedicated compiled vs generic Python", comp * us, arm * us)]


def table(rows: list[tuple[str, float, float]]) -> str:
    out = ["| per step | dedicated [us] | generic [us] | generic / dedicated |",
           "| --- | ---: | ---: | ---: |"]
    for name, a, b in rows:
        out.append(f"| {name} | {a:.1f} | {b:.1f} | {b / a:.1f} |")
    return "\n".join(out)
