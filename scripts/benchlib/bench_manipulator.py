"""How fast the manipulator's sweep cases run (``scripts/bench_sweep.py --plant manipulator``):
the Python single-run loop, the compiled single run, the sweep's batch (compiled runs on the
process pool) and the bare engine, on the same cases, in one run.

- **single**: the Python loop (:func:`clfadapt.sim.engine_loop._steps`), the first
  ``n_single`` cases one after the other in this process.
- **compiled**: the same cases on the compiled step (:mod:`clfadapt.sim.compiled`), in this
  process; ``max_x1_error_m`` is the largest |X1| difference to the single runs, over every
  sample of every case.
- **batched**: all ``n_batch`` cases as ``scripts/sweep.py --plant manipulator --batch`` runs
  them (compiled runs on ``workers`` processes); its records are compared with the Python
  pool's (``scripts/sweep.py --plant manipulator``) on the first ``n_single`` cases.
- **bare**: the same model and number of steps with zero torque (``mj_step`` in a loop: the
  engine alone), on the same ``workers`` processes, each case on a fresh copy of the model
  parsed once per process as a sweep case has (:func:`bare_chunk`); and for comparison
  MuJoCo's own ``mujoco.batch.Batch`` on ``workers`` threads.
- **realism**: the realism sweep with its remedies (``--realism --remedies --batch``: drawn
  faults detected, noise with the Kalman filter, payloads, model errors, the projection
  guard) beside the bare engine on the same pool, and on a Dask LocalCluster
  (:func:`realism_batched`): ``realism_batched_over_bare`` (issue 25's target >= 0.6),
  ``realism_dask_batched_over_bare``, whether every case ran compiled, and whether both
  tables are the Python pool's, exactly.
- **closed loop over bare step**: whole processes, side by side: a compiled run (no recording)
  and a bare ``mj_step`` loop of the same model, each at two durations; the per-step cost is
  the slope of the process CPU time (startup cancels), the ratio is compiled over bare.
- **the paper's command**: wall time of ``sims/paper.py --plant manipulator --no-record``
  with the Python loop (``CLFADAPT_COMPILED=0``), compiled with the kernel built, and the
  first run with none built (it runs the Python loop and starts the build).

Rates are 20-s cases per minute of wall time; on a shared machine compare the ratios, which
are measured side by side (the JSON keeps the load average before and after).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time
from typing import Any, TextIO

import numpy as np

from clfadapt.experiments import sweep, sweep_scale

__all__ = ["STAGE_CASES", "bare_chunk", "bare_steps", "format_report", "format_tracking",
           "realism_batched", "run_bench", "run_tracking", "stages_over_bare"]

_BARE = """
import sys, mujoco
from clfadapt import robots
v = robots.get("manipulator").make_view(None)
v.reset("home")
mujoco.mj_step(v.model, v.data, nstep=int(sys.argv[1]))
"""
_COMPILED = """
import sys
from clfadapt.run.scenarios import Scenario, run_engine
res = run_engine(Scenario(plant="manipulator", duration=float(sys.argv[1])), compiled=True)
assert res.meta["loop"] == "compiled", res.meta["loop"]
"""

_TRACK = """
import sys
from clfadapt.run.scenarios import Scenario, run_engine
how = sys.argv[3]
sc = Scenario(plant="manipulator", duration=float(sys.argv[1]),
              reference=None if sys.argv[2] == "point" else sys.argv[2])
res = run_engine(sc, compiled=how == "compiled")
assert res.meta.get("loop") == ("compiled" if how == "compiled" else None), res.meta.get("loop")
assert res.status == "completed", res.message
"""


_STAGE = """
import json, sys
from clfadapt.run.scenarios import Scenario, run_engine
kw = json.loads(sys.argv[3])
res = run_engine(Scenario(plant="manipulator", duration=float(sys.argv[1]), **kw),
                 compiled=sys.argv[2] == "compiled")
assert res.meta.get("loop") == ("compiled" if sys.argv[2] == "compiled" else None), \\
    res.meta.get("loop")
assert res.status == "completed", res.message
"""

STAGE_CASES: dict[str, dict[str, Any]] = {
    "plain": {},
    "torque limit 0.5 N m (anti-windup on)": {"torque_limit": 0.5},
    "limit 0.2 N m, binding on part of the run": {"torque_limit": 0.2},
    "limit 0.5, motor2 stuck at 5 s (not told)": {"torque_limit": 0.5,
                                                  "faults": ["motor2:stuck@5"]},
    "motor1 off at 5 s (not told), no limit": {"faults": ["motor1:off@5"]},
    "circle 3 cm 0.5 Hz, limit 0.5, motor3 gain 0.5 at 5 s": {
        "torque_limit": 0.5, "faults": ["motor3:gain=0.5@5"], "reference": "circle:0.03,0.5"},
    "limit 0.5, motor2 stuck at 5 s, told (--fault-mode known)": {
        "torque_limit": 0.5, "faults": ["motor2:stuck@5"], "fault_mode": "known"},
    "noise 1e-5 m, 1e-3 m/s": {"noise": [1e-5, 1e-3]},
    "noise, limit 0.5, motor2 stuck at 5 s, told": {
        "noise": [1e-5, 1e-3], "torque_limit": 0.5, "faults": ["motor2:stuck@5"],
        "fault_mode": "known"},
    "encoders 4096": {"encoder": 4096},
    "encoders 65536, limit 0.5, motor2 stuck at 5 s, told": {
        "encoder": 65536, "torque_limit": 0.5, "faults": ["motor2:stuck@5"],
        "fault_mode": "known"},
    "noise + the Kalman filter": {"noise": [1e-5, 1e-3], "estimator": "kalman"},
    "model error 20 %, payload 0.5 kg at 3 s": {"model_error": 20.0, "seed": 3,
                                                "payload": [0.5, 3.0]},
    "the whole robot told of its fault (known), its projection guard": {
        "encoder": 65536, "estimator": "kalman", "model_error": 20.0, "seed": 3,
        "payload": [0.5, 3.0], "torque_limit": 0.5, "faults": ["motor1:off@5"],
        "fault_mode": "known", "reference": "circle:0.03,0.5", "x0": [0.0, 0.0, 0.0, 0.0],
        "adapt_guard": "projection"},
}
"""The configurations :func:`stages_over_bare` times (issue 25's stages: the actuator stage,
the sensors, the estimator, the controller's model and payload, the whole robot told)."""


def stages_over_bare(duration: float = 20.0, long_factor: float = 5.0, rounds: int = 3,
                     python: bool = True, dt: float = 1e-3,
                     cases: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """Per step, whole processes: each of :data:`STAGE_CASES` compiled (and, with
    ``python``, in the Python loop) beside a bare ``mj_step`` of the same model, the slope of
    the process's CPU time between a ``duration`` and a ``long_factor`` times longer run
    (the start-up cancels), round by round; returns the medians [us] and ratios over the
    bare step, and every round's."""
    import json

    cases = STAGE_CASES if cases is None else cases
    short, long = duration, duration * long_factor
    n = round(long / dt) - round(short / dt)
    out: dict[str, Any] = {"duration_s": [short, long], "rounds": rounds,
                           "load_avg_before": _load(), "cases": {}}
    per: dict[str, list[float]] = {"bare": []}
    for _ in range(rounds):
        per["bare"].append((_cpu_of(_BARE, str(round(long / dt)))
                            - _cpu_of(_BARE, str(round(short / dt)))) / n)
        for name, kw in cases.items():
            for how in ("compiled", "python") if python else ("compiled",):
                arg = json.dumps(kw)
                c = (_cpu_of(_STAGE, str(long), how, arg) - _cpu_of(_STAGE, str(short), how, arg))
                per.setdefault(f"{name}|{how}", []).append(c / n)
    bare = float(np.median(per["bare"]))
    out["bare_step_us"] = 1e6 * bare
    out["bare_step_us_rounds"] = [1e6 * v for v in per["bare"]]
    for key, vals in per.items():
        if key == "bare":
            continue
        name, how = key.split("|")
        ratios = [v / b for v, b in zip(vals, per["bare"], strict=True)]
        out["cases"].setdefault(name, {})[how] = {
            "step_us": 1e6 * float(np.median(vals)), "over_bare_step": float(np.median(ratios)),
            "over_bare_step_rounds": ratios}
    out["load_avg_after"] = _load()
    return out


def bare_steps(steps: int) -> float:
    """Step the manipulator's model ``steps`` times with zero torque; the wall seconds."""
    import mujoco

    from clfadapt import robots

    view = robots.get("manipulator").make_view(None)
    view.reset("home")
    t0 = time.perf_counter()
    mujoco.mj_step(view.model, view.data, nstep=steps)
    return time.perf_counter() - t0


def whole_robot_over_bare(duration: float = 50.0, short: float = 10.0, rounds: int = 3,
                          python_duration: float = 20.0) -> dict[str, Any]:
    """Issue 25's figure: the whole robot (docs/real-robot.md's row: encoders and the Kalman
    filter, 20 % model error, a payload, a 0.5 N m limit, the projection guard, motor 1 off at
    5 s, detected with the identification of C) on the compiled step, over a bare mj_step of
    the same model, in this process, side by side.

    Per step: the slope of this process's CPU time between a ``short`` and a ``duration`` run
    (the set-up cancels), each round beside a bare ``mj_step(nstep=N)`` from home at zero
    torque for the same two lengths (its slope); ``whole_robot_over_bare_step`` is the median
    of the rounds' ratios, each round's ratio and the load average (1 min) after it are kept.
    The earlier figure, one Python-loop run of ``python_duration`` timed on the wall clock
    with its set-up over a bare mj_step of as many steps, stays as
    ``whole_robot_python_over_bare_step`` (``python_duration`` 0: not measured)."""
    import mujoco

    from clfadapt import robots
    from clfadapt.experiments.real_robot import WHOLE
    from clfadapt.run.scenarios import Scenario, prepare_view, run_engine

    def cpu() -> float:
        return time.process_time()

    def run(dur: float, how: Any = True) -> float:
        sc = Scenario(plant="manipulator", **{**WHOLE, "duration": dur,
                                              "rms_window": (0.0, dur)})
        view = prepare_view(sc)
        t0 = cpu()
        res = run_engine(sc, view=view, compiled=how)
        took = cpu() - t0
        if res.meta.get("loop") != "compiled":
            raise RuntimeError(f"the whole robot did not run compiled: {res.meta.get('loop')}")
        return took

    def bare(n: int) -> float:
        view = robots.get("manipulator").make_view(None)
        view.reset("home")
        t0 = cpu()
        mujoco.mj_step(view.model, view.data, nstep=n)
        return cpu() - t0

    run(0.5, "wait")  # built, loaded, the first calls made
    dt = float(Scenario(plant="manipulator").dt)
    n_hi, n_lo = round(duration / dt), round(short / dt)
    n = n_hi - n_lo
    step: list[float] = []
    bare_step: list[float] = []
    loads: list[float] = []
    for _ in range(rounds):
        bare_step.append((bare(n_hi) - bare(n_lo)) / n)
        hi = run(duration)
        step.append((hi - run(short)) / n)
        loads.append(os.getloadavg()[0])
    ratios = [a / b for a, b in zip(step, bare_step, strict=True)]
    out: dict[str, Any] = {
        "whole_robot_over_bare_step": float(np.median(ratios)),
        "whole_robot_over_bare_step_rounds": ratios,
        "whole_robot_step_us": 1e6 * float(np.median(step)),
        "bare_step_us_same_run": 1e6 * float(np.median(bare_step)),
        "whole_robot_step_us_rounds": [1e6 * v for v in step],
        "whole_robot_bare_step_us_rounds": [1e6 * v for v in bare_step],
        "whole_robot_rounds": rounds, "whole_robot_load_avg_rounds": loads,
        "whole_robot_durations_s": [short, duration],
        "whole_robot_case": "the real-robot table's whole robot (WHOLE), compiled, detecting "
                            "with the identification of C"}
    if python_duration > 0:
        sc = Scenario(plant="manipulator", **{**WHOLE, "duration": python_duration,
                                              "rms_window": (0.0, python_duration)})
        view = prepare_view(sc)
        t0 = time.perf_counter()
        res = run_engine(sc, view=view, compiled=False)
        wall = time.perf_counter() - t0
        steps = int(res.t.size)
        bare_wall = bare_steps(steps)
        out.update({"whole_robot_python_over_bare_step": wall / bare_wall,
                    "whole_robot_python_step_us": 1e6 * wall / steps,
                    "whole_robot_python_bare_step_us": 1e6 * bare_wall / steps})
    return out


def arm7_over_bare(duration: float = 20.0, rounds: int = 3,
                   short: float = 2.0) -> dict[str, float]:
    """arm7 (models/arm7, gravity, the shipped friction) on the compiled arm step
    (:mod:`clfadapt.sim.arm_compiled`), regulating (the 5 cm offset) and tracking the 3 cm
    circle at 0.5 Hz, over a bare ``mj_step`` of the same model, in this process, side by side.

    Per step: the slope of this process's CPU time between a ``short`` and a ``duration``
    run (the set-up cancels); per round the compiled regulating and tracking runs, a bare
    ``mj_step(nstep=N)`` from the start pose at zero torque (the issue's bare step) and, for
    the engine's own work along the same motion, a ``mujoco.rollout`` replay of the tracking
    run's commands (open loop: without the hidden force; ``arm7_*_over_replay_step``) and
    one of the regulation run's (``arm7_replay_regulation_step_us``,
    ``arm7_regulation_over_its_replay_step``). Each ratio is the median over the
    rounds; ``arm7_over_bare_step`` (the bench's key) is tracking over the bare step. The
    Python loop's tracking run is timed once (the slope between ``short / 2`` and ``short``).

    The open-loop replays fall off the closed loop's motion (the regulated arm held by its
    motors and the joints' stuck dry friction), so the engine's own work along that motion is
    timed by an exact replay too: the Python loop's ``ctrl`` and ``qfrc_applied`` of every
    step of a ``duration`` run, recorded once, replayed by ``mujoco.rollout`` (the same
    states, bit for bit: checked), over a rollout of zero inputs from the start pose (the
    bare motion through the same rollout, its own overhead cancelled):
    ``arm7_*_exact_replay_over_bare_rollout`` (the engine's extra work along the closed loop)
    and ``arm7_*_over_exact_replay_step`` (the compiled step over it, both measured the same
    way less the rollout's overhead, ``arm7_rollout_overhead_step_us``).

    With dry friction the compiled run's motion leaves the Python loop's by rounding (1e-4
    rad after 20 s regulating: stick-slip), so the compiled run's own inputs are replayed too
    (:func:`_compiled_inputs`, bit for bit its joint positions): ``arm7_*_own_replay_step_us``,
    ``arm7_*_own_replay_over_bare_rollout`` (the engine alone along the compiled motion),
    ``arm7_*_over_own_replay_step`` (the compiled step over it) and
    ``arm7_*_controller_over_bare_step`` (what the controller adds, in bare steps: the
    compiled step less its own replay, over the bare step). ``arm7_load_avg_rounds``: the
    1-minute load average after each round.

    The runs take the arm CLI's defaults (:func:`clfadapt.run.arm_cli.arm_layer`): along
    the circle the friction cover's boundary layer at the width rule
    (``boundary_layer="auto"``, :func:`clfadapt.taskspace.boundary_layer.layer_width`),
    regulating at the rest rule (``boundary_layer="rest"``,
    :func:`~clfadapt.taskspace.boundary_layer.rest_width`: 7.3e-5 m, no chatter, resting
    below the exact cover's error); their widths ``arm7_layer_{regulation,tracking}_m``. The
    law's exact cover (the library's
    default, the theorem's law) makes the command chatter (its change reverses on 97 % of the
    regulating steps) and MuJoCo's Newton solver iterate 6.5 times a step against 0.8 in the
    bare fall (``scripts/bench_arm7_solver.py``, docs/compiled.md round 38); the same two runs
    with it are timed too: ``arm7_exact_{regulation,tracking}_over_bare_step``."""
    import copy

    import mujoco
    from mujoco import rollout

    from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
    from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
    from clfadapt.sim.references import parse_reference

    robot = from_mjcf(ARM7_XML, ee="ee")
    dt = float(robot.model.opt.timestep)
    circle = parse_reference("circle:0.03,0.5")
    cases = {"regulation": {"boundary_layer": "rest"},  # the CLI's defaults
             "tracking": {"reference": circle, "boundary_layer": "auto"}}
    exact_cover = {"regulation": {}, "tracking": {"reference": circle}}
    simulate_arm(robot, ArmSettings(duration=0.01), compiled="wait")  # built, loaded

    def cpu() -> float:
        return time.process_time()

    def run(dur: float, how: Any, **kw: Any) -> tuple[float, Any]:
        t0 = cpu()
        res = simulate_arm(robot, ArmSettings(duration=dur, **kw), compiled=how)
        took = cpu() - t0
        if how and res.meta.get("loop") != "compiled":
            raise RuntimeError(f"the arm run did not run compiled: {res.meta.get('loop')}")
        if res.status != "completed":
            raise RuntimeError(f"the arm run stopped: {res.message}")
        return took, res

    for kw in cases.values():  # one-time costs (imports, first calls) out of the rounds,
        run(short, True, **kw)  # the boundary layer's rules among them: computed once per
        run(duration, True, **kw)  # law, and the law follows the run's path (its gamma)
        run(0.5, False, **kw)
    n = round((duration - short) / dt)
    spec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    exact = {name: _recorded_inputs(robot, ArmSettings(duration=duration, **kw), n, spec)
             for name, kw in cases.items()}  # the Python loop's engine inputs, n steps
    own = {name: _compiled_inputs(robot, ArmSettings(duration=duration, **kw), n, spec)
           for name, kw in cases.items()}  # the compiled run's own, n steps
    per: dict[str, list[float]] = {"regulation": [], "tracking": [], "bare": [], "replay": [],
                                   "replay_regulation": [], "rollout_bare": [],
                                   "exact_replay_regulation": [], "exact_replay_tracking": [],
                                   "own_replay_regulation": [], "own_replay_tracking": [],
                                   "exact_regulation": [], "exact_tracking": []}
    loads: list[float] = []

    def replay(res: Any) -> float:
        """Seconds per step of a ``mujoco.rollout`` of ``res``'s commands from the start."""
        m = copy.copy(robot.model)
        d = mujoco.MjData(m)
        robot.set_start(d)
        ctrl = np.zeros((1, n, m.nu))
        ctrl[0][:, robot.actuators] = res.extras["force"][:n] / robot.gain
        state = np.zeros((1, mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
        mujoco.mj_getState(m, d, state[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        t0 = cpu()
        rollout.rollout(m, d, state, ctrl)
        return (cpu() - t0) / n

    for _ in range(rounds):
        runs = {}
        for name, kw in cases.items():
            lo, _ = run(short, True, **kw)
            hi, runs[name] = run(duration, True, **kw)
            per[name].append((hi - lo) / n)
        for name, kw in exact_cover.items():  # the exact cover: its chatter
            lo, _ = run(short, True, **kw)
            hi, _ = run(duration, True, **kw)
            per[f"exact_{name}"].append((hi - lo) / n)
        m = copy.copy(robot.model)
        d = mujoco.MjData(m)
        robot.set_start(d)
        t0 = cpu()
        mujoco.mj_step(m, d, nstep=n)
        per["bare"].append((cpu() - t0) / n)
        per["replay"].append(replay(runs["tracking"]))
        per["replay_regulation"].append(replay(runs["regulation"]))
        md = mujoco.MjData(m)
        robot.set_start(md)
        s0 = np.zeros((1, mujoco.mj_stateSize(m, full)))
        mujoco.mj_getState(m, md, s0[0], full)
        for key, inputs in (("rollout_bare", np.zeros_like(exact["regulation"])),
                            ("exact_replay_regulation", exact["regulation"]),
                            ("exact_replay_tracking", exact["tracking"]),
                            ("own_replay_regulation", own["regulation"]),
                            ("own_replay_tracking", own["tracking"])):
            t0 = cpu()
            rollout.rollout(m, md, s0, inputs, control_spec=spec)
            per[key].append((cpu() - t0) / n)
        loads.append(float(os.getloadavg()[0]))
    py_lo, _ = run(0.5 * short, False, **cases["tracking"])
    py_hi, _ = run(short, False, **cases["tracking"])
    py = (py_hi - py_lo) / round(0.5 * short / dt)
    med = {k: float(np.median(v)) for k, v in per.items()}
    out = {"arm7_over_bare_step": med["tracking"] / med["bare"],
           "arm7_regulation_over_bare_step": med["regulation"] / med["bare"],
           "arm7_tracking_over_bare_step": med["tracking"] / med["bare"],
           "arm7_regulation_over_replay_step": med["regulation"] / med["replay"],
           "arm7_tracking_over_replay_step": med["tracking"] / med["replay"],
           "arm7_regulation_over_its_replay_step": med["regulation"] / med["replay_regulation"],
           "arm7_python_tracking_over_bare_step": py / med["bare"],
           "arm7_exact_regulation_over_bare_step": med["exact_regulation"] / med["bare"],
           "arm7_exact_tracking_over_bare_step": med["exact_tracking"] / med["bare"],
           **{f"arm7_layer_{k}_m": float(runs[k].meta["boundary_layer"]) for k in cases},
           "arm7_rounds": float(rounds)}
    ro = med["rollout_bare"] - med["bare"]  # the rollout's own cost a step
    out["arm7_rollout_overhead_step_us"] = 1e6 * ro
    for name in cases:
        ex = med[f"exact_replay_{name}"]
        out[f"arm7_{name}_exact_replay_over_bare_rollout"] = ex / med["rollout_bare"]
        out[f"arm7_{name}_over_exact_replay_step"] = med[name] / (ex - ro)
        ow = med[f"own_replay_{name}"]
        out[f"arm7_{name}_own_replay_over_bare_rollout"] = ow / med["rollout_bare"]
        out[f"arm7_{name}_over_own_replay_step"] = med[name] / (ow - ro)
        out[f"arm7_{name}_controller_over_bare_step"] = (med[name] - (ow - ro)) / med["bare"]
    out.update({f"arm7_{k}_step_us": 1e6 * v for k, v in med.items()})
    out["arm7_python_tracking_step_us"] = 1e6 * py
    out.update({f"arm7_{k}_over_bare_step_rounds": [a / b for a, b in zip(v, per["bare"],
                                                                          strict=True)]
                for k, v in per.items()
                if k in ("regulation", "tracking", "exact_regulation", "exact_tracking")})
    out["arm7_load_avg_rounds"] = loads
    return out


def _recorded_inputs(robot: Any, s: Any, n: int, spec: int) -> np.ndarray:
    """(1, n, ctrl + qfrc_applied): what the Python arm loop hands MuJoCo in each of its first
    n ``mj_step2`` calls of a run with settings ``s`` (``mujoco.rollout``'s control rows
    under ``spec``); a RuntimeError where a rollout of them from the start pose does not
    reproduce the loop's joint positions bit for bit."""

    import mujoco

    from clfadapt.sim import arm_loop

    rec: list[np.ndarray] = []
    step2 = mujoco.mj_step2

    def recording(m: Any, d: Any) -> None:
        rec.append(np.concatenate([d.ctrl, d.qfrc_applied]))
        step2(m, d)

    arm_loop.mujoco.mj_step2 = recording  # the loop calls mujoco.mj_step2 by its module
    try:
        res = arm_loop.simulate_arm(robot, s, compiled=False)
    finally:
        arm_loop.mujoco.mj_step2 = step2
    if len(rec) < n:
        raise RuntimeError(f"the recorded arm run stopped after {len(rec)} steps: "
                           f"{res.message}")
    return _checked_replay(robot, np.stack(rec[:n])[None], spec, res.extras["qpos"][1:n + 1],
                           "the exact replay does not reproduce the arm loop's motion")


def _compiled_inputs(robot: Any, s: Any, n: int, spec: int) -> np.ndarray:
    """(1, n, ctrl + qfrc_applied): what the compiled arm step hands MuJoCo in each of its
    first n ``mj_step2`` calls of a run with settings ``s`` (``mujoco.rollout``'s control rows
    under ``spec``); a RuntimeError where the run does not take the compiled step, or where a
    rollout of them from the start pose does not reproduce its joint positions bit for bit.

    The kernel calls ``mj_step2`` through the C address :func:`clfadapt.sim.compiled.c_address`
    gives it: for this one run that address is a ctypes callback that records the plant's
    ``ctrl`` and ``qfrc_applied`` and calls MuJoCo's own ``mj_step2`` (a sample the kernel
    leaves to Python steps through ``mujoco.mj_step2``, recorded the same way)."""
    import ctypes

    import mujoco

    from clfadapt.sim import arm_compiled, arm_loop
    from clfadapt.sim import compiled as cache

    rec: list[np.ndarray] = []
    held: dict[str, Any] = {}
    c_step2 = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(
        cache.c_address("mj_step2"))

    @ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
    def hook(m: Any, d: Any) -> None:  # the kernel's mj_step2
        pd = held["pd"]
        rec.append(np.concatenate([pd.ctrl, pd.qfrc_applied]))
        c_step2(m, d)

    step2, run, c_address = mujoco.mj_step2, arm_compiled.run, cache.c_address

    def recording(m: Any, d: Any) -> None:  # Python's mj_step2 of a sample it steps
        rec.append(np.concatenate([d.ctrl, d.qfrc_applied]))
        step2(m, d)

    def held_run(r: Any) -> Any:
        held["pd"] = r.pd
        return run(r)

    def address(name: str) -> int:
        if name == "mj_step2":
            return int(ctypes.cast(hook, ctypes.c_void_p).value or 0)
        return int(c_address(name))

    arm_loop.mujoco.mj_step2 = recording
    arm_compiled.run = held_run
    cache.c_address = address
    try:
        res = arm_loop.simulate_arm(robot, s, compiled="wait")
    finally:
        arm_loop.mujoco.mj_step2 = step2
        arm_compiled.run = run
        cache.c_address = c_address
    if res.meta.get("loop") != "compiled":
        raise RuntimeError(f"the arm run did not run compiled: {res.meta.get('loop')}")
    if len(rec) < n:
        raise RuntimeError(f"the recorded compiled arm run stopped after {len(rec)} steps: "
                           f"{res.message}")
    return _checked_replay(robot, np.stack(rec[:n])[None], spec, res.extras["qpos"][1:n + 1],
                           "the replay does not reproduce the compiled arm run's motion")


def _checked_replay(robot: Any, inputs: np.ndarray, spec: int, qpos: np.ndarray,
                    words: str) -> np.ndarray:
    """``inputs`` (1, n, ctrl + qfrc_applied), once a ``mujoco.rollout`` of them from the start
    pose has reproduced ``qpos`` (n, the run's joint positions after each step) bit for bit;
    else a RuntimeError in ``words``."""
    import copy

    import mujoco
    from mujoco import rollout

    m = copy.copy(robot.model)
    d = mujoco.MjData(m)
    robot.set_start(d)
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s0 = np.zeros((1, mujoco.mj_stateSize(m, full)))
    mujoco.mj_getState(m, d, s0[0], full)
    states, _ = rollout.rollout(m, d, s0, inputs, control_spec=spec)
    q = states[0, :, 1:1 + m.nq][:, robot.qpos_adr]  # the state after step i: row i + 1's
    if not np.array_equal(q, qpos):
        raise RuntimeError(words)
    return inputs


def bare_chunk(cfg: sweep.Config, items: list[tuple[int, int]]) -> list[dict[str, Any]]:
    """A sweep task's worth of bare cases (a fresh model each, as a sweep case has: a copy of
    the model parsed once per process, :func:`clfadapt.experiments.sweep.parsed_model`; zero
    torque), for the engines of :mod:`clfadapt.experiments.engines`."""
    import mujoco

    from clfadapt.run.scenarios import make_view

    steps = round(cfg.duration / cfg.dt)
    out = []
    for i, _ in items:
        t0 = time.perf_counter()
        view = make_view(cfg.plant, model=sweep.parsed_model(cfg.plant))
        view.reset("home")
        mujoco.mj_step(view.model, view.data, nstep=steps)
        out.append({"index": i, "status": "completed", "wall_s": time.perf_counter() - t0})
    return out


REALISM_KEYS = ("status", "message", "settled", *sweep.METRIC_KEYS[1:], "realism",
                "settle_x1_2pct_s")


def realism_batched(n_batch: int = 40, n_single: int = 6, seed: int = 0,
                    workers: int | None = None, duration: float = 20.0, dt: float = 1e-3,
                    rounds: int = 2, dask: bool = True,
                    out: TextIO | None = None) -> dict[str, Any]:
    """The realism sweep (``scripts/sweep.py --plant manipulator --realism --remedies
    --batch``) against the bare engine, side by side (issue 25's target: >= 0.6 of the bare
    engine's cases a minute): per round, the ``n_batch`` cases batched (compiled, on the
    process pool of ``workers``) and as many bare cases (:func:`bare_chunk`) on the same
    pool; with ``dask``, the same on a LocalCluster of ``workers`` (started and warmed before
    the rounds: its start-up is not a case's). The tables: the Python pool's report
    (``--realism --remedies`` without ``--batch``) on the first ``n_single`` cases, exactly,
    against the batched and the Dask-batched sweeps' on those cases; and the loop each of
    those cases took compiled, at full length (``meta["loop"]``)."""
    from clfadapt.experiments import engines, sweep_batch

    def say(text: str) -> None:
        if out is not None:
            print(text, file=out, flush=True)

    workers = workers or sweep.default_workers()
    n_single = min(n_single, n_batch)
    cfg = sweep.make_config("manipulator", duration=duration, dt=dt, realism=True,
                            remedies=True)
    load0 = _load()
    seeds = sweep.case_seeds(seed, n_batch)
    loops = [(r.meta.get("loop") if r is not None else "error")
             for r in (sweep.simulate_case(i, s, cfg, compiled="wait")[1]
                       for i, s in enumerate(seeds[:n_single]))]
    pool = sweep_scale.run(cfg, n_single, seed, sweep_scale.Plan(workers=workers),
                           progress=False)
    batch_walls, bare_walls, loads = [], [], []
    cpus: dict[str, list[float]] = {"batch": [], "bare": []}
    batched: dict[str, Any] = {}
    for _ in range(rounds):
        loads.append(_load())
        t0, c0 = time.perf_counter(), sweep._cpu_s()
        batched = sweep_scale.run(cfg, n_batch, seed,
                                  sweep_scale.Plan(workers=workers, batch=True), progress=False)
        batch_walls.append(time.perf_counter() - t0)
        c1 = sweep._cpu_s()  # this process and its reaped workers (the pool is closed)
        bare_walls.append(_bare_pool(cfg, n_batch, seed, workers))
        cpus["batch"].append(c1 - c0)
        cpus["bare"].append(sweep._cpu_s() - c1)
    same = _same_cases(pool["cases"], batched["cases"][:n_single])
    ratios = [b / w for b, w in zip(bare_walls, batch_walls, strict=True)]
    cpu_ratios = [b / w for b, w in zip(cpus["bare"], cpus["batch"], strict=True)]
    rep: dict[str, Any] = {
        "realism_n_batch": n_batch, "realism_workers": workers,
        "realism_batched_runs_per_min": n_batch / float(np.median(batch_walls)) * 60.0,
        "realism_bare_runs_per_min": n_batch / float(np.median(bare_walls)) * 60.0,
        "realism_batched_over_bare": float(np.median(bare_walls) / np.median(batch_walls)),
        "realism_batched_over_bare_rounds": ratios,
        # the same over CPU seconds (parent and workers): less moved by a loaded machine
        "realism_batched_over_bare_cpu": float(np.median(cpu_ratios)),
        "realism_batched_over_bare_cpu_rounds": cpu_ratios,
        "realism_batched_wall_s_rounds": batch_walls, "realism_bare_wall_s_rounds": bare_walls,
        "realism_load_avg_rounds": loads,
        "realism_loops": loops, "realism_all_compiled": all(lp == "compiled" for lp in loops),
        "realism_batch_table_same": same,
    }
    say(f"realism sweep (--realism --remedies), {n_batch} cases on {workers} processes: "
        f"batched over bare {rep['realism_batched_over_bare']:.2f} (rounds "
        + ", ".join(f"{r:.2f}" for r in ratios) + f"; over CPU time "
        f"{rep['realism_batched_over_bare_cpu']:.2f}); the first {n_single} cases' loops: "
        f"{sorted(set(loops))}; table = the Python pool's: {same}")
    if dask:
        items = list(enumerate(seeds))
        dk: dict[str, list[float]] = {"batch": [], "bare": []}
        sweep_batch.prepare(cfg)
        with engines.DaskEngine("local", workers) as eng:
            tasks, _ = sweep_scale.split_tasks(
                items, sweep_scale.Plan(workers=workers, batch=True), eng.workers,
                sweep_scale.vectorized(cfg))
            for _ in eng.run(sweep_batch.run_batch_chunk, cfg, tasks[:eng.workers]):
                pass  # each worker's imports, its kernel's load, its parsed model
            got: list[dict[str, Any]] = []
            for _ in range(rounds):
                for key, fn in (("batch", sweep_batch.run_batch_chunk), ("bare", bare_chunk)):
                    t0 = time.perf_counter()
                    recs = [r for rs in eng.run(fn, cfg, tasks) for r in rs]
                    dk[key].append(time.perf_counter() - t0)
                    if key == "batch":
                        got = sorted(recs, key=lambda r: r["index"])
        rep.update({
            "realism_dask_batched_over_bare": float(np.median(dk["bare"])
                                                    / np.median(dk["batch"])),
            "realism_dask_batched_over_bare_rounds": [b / w for b, w in zip(
                dk["bare"], dk["batch"], strict=True)],
            "realism_dask_table_same": _same_cases(pool["cases"], got[:n_single]),
        })
        say(f"the same on Dask (LocalCluster, {workers} workers, warmed): batched over bare "
            f"{rep['realism_dask_batched_over_bare']:.2f}; table = the Python pool's: "
            f"{rep['realism_dask_table_same']}")
    rep["realism_load_avg_before"], rep["realism_load_avg_after"] = load0, _load()
    return rep


def _same_cases(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> bool:
    """Whether two sweeps' records are the same, case for case, every key of the record."""
    return len(a) == len(b) and all(x == y for x, y in zip(a, b, strict=True))


def _bare_pool(cfg: sweep.Config, n: int, seed: int, workers: int) -> float:
    """Wall seconds of n bare cases on the sweep's engine, split into tasks as the sweep."""
    from clfadapt.experiments import engines

    items = list(enumerate(sweep.case_seeds(seed, n)))
    plan = sweep_scale.Plan(workers=workers, batch=True)
    t0 = time.perf_counter()
    with engines.make_engine(workers, None) as engine:
        tasks, _ = sweep_scale.split_tasks(items, plan, engine.workers,
                                           sweep_scale.vectorized(cfg))
        for _ in engine.run(bare_chunk, cfg, tasks):
            pass
    return time.perf_counter() - t0


def _cpu_of(code: str, *args: str, env: dict[str, str] | None = None) -> float:
    """CPU seconds (user + system) of a whole child process running ``code`` with ``args``."""
    p = subprocess.Popen([sys.executable, "-c", code, *args], env=env)
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise RuntimeError(f"benchmark child failed ({p.returncode}): {code[:60]!r}")
    return ru.ru_utime + ru.ru_stime


def _wall_of(args: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(args, env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _load() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:  # pragma: no cover - not on Linux
        return math.nan


def run_bench(n_batch: int = 40, n_single: int = 6, seed: int = 0, workers: int | None = None,
              duration: float = 20.0, dt: float = 1e-3, rounds: int = 3,
              long_factor: int = 10, batch_rounds: int = 2,
              out: TextIO | None = None) -> dict[str, Any]:
    """Measure the rows; the report (the JSON of ``bench_sweep.py --plant manipulator``)."""
    from clfadapt.sim import compiled

    def say(text: str) -> None:
        if out is not None:
            print(text, file=out, flush=True)

    workers = workers or sweep.default_workers()
    n_single = min(n_single, n_batch)
    cfg = sweep.make_config("manipulator", duration=duration, dt=dt)
    steps = round(duration / dt)
    why = compiled.available() or compiled.ready(wait=True)
    if why is not None:
        raise RuntimeError(f"no compiled step here: {why}")
    load0 = _load()
    seeds = sweep.case_seeds(seed, n_batch)

    # single (Python) and compiled, case by case in this process, interleaved
    single_wall = compiled_wall = 0.0
    max_err = 0.0
    same_status = True
    for i, s in enumerate(seeds[:n_single]):
        t0 = time.perf_counter()
        _, py = sweep.simulate_case(i, s, cfg)
        single_wall += time.perf_counter() - t0
        t0 = time.perf_counter()
        _, cc = sweep.simulate_case(i, s, cfg, compiled=True)
        compiled_wall += time.perf_counter() - t0
        assert py is not None and cc is not None and cc.meta["loop"] == "compiled"
        same_status &= (py.status, py.message, len(py.t)) == (cc.status, cc.message, len(cc.t))
        if len(py.t) == len(cc.t):
            max_err = max(max_err, float(np.max(np.abs(py.x[:, :2] - cc.x[:, :2]))))
        else:
            max_err = math.inf
    say(f"single (Python) {n_single} cases: {single_wall:.2f} s; compiled: {compiled_wall:.2f} s;"
        f" max |X1| difference {max_err:.1e} m")

    # the sweep: Python pool (first n_single cases); batch = compiled on the pool (all) and
    # the bare engine on the same pool, interleaved; MuJoCo's Batch on as many threads
    pool = sweep_scale.run(cfg, n_single, seed, sweep_scale.Plan(workers=workers),
                           progress=False)
    batch_walls, bare_walls = [], []
    for _ in range(batch_rounds):
        t0 = time.perf_counter()
        batched = sweep_scale.run(cfg, n_batch, seed,
                                  sweep_scale.Plan(workers=workers, batch=True), progress=False)
        batch_walls.append(time.perf_counter() - t0)
        bare_walls.append(_bare_pool(cfg, n_batch, seed, workers))
    batch_wall, bare_wall = float(np.median(batch_walls)), float(np.median(bare_walls))
    keys = ("status", "message", "settled", *sweep.METRIC_KEYS[1:])
    table_rel = 0.0
    for a, b in zip(pool["cases"], batched["cases"][:n_single], strict=True):
        for k in keys:
            va, vb = a.get(k), b.get(k)
            if isinstance(va, float) and isinstance(vb, float):
                table_rel = max(table_rel, abs(va - vb) / max(1.0, abs(va)))
            elif va != vb:
                table_rel = math.inf
    import mujoco
    import mujoco.batch

    from clfadapt import robots

    view = robots.get("manipulator").make_view(None)
    view.reset("home")
    mb = mujoco.batch.Batch(view.model, nsim=n_batch, nthread=workers)
    mb.qpos = np.tile(view.data.qpos, (n_batch, 1))
    t0 = time.perf_counter()
    mb.step(nstep=steps)
    bare_batch_wall = time.perf_counter() - t0
    say(f"{n_batch} cases on {workers} processes (median of {batch_rounds}): batch (compiled) "
        f"{batch_wall:.2f} s, bare engine {bare_wall:.2f} s; mujoco.batch.Batch bare "
        f"({workers} threads) {bare_batch_wall:.2f} s; the batch's table vs the Python "
        f"pool's: max relative difference {table_rel:.1e}")

    # whole processes: compiled run vs bare mj_step, per step from the slope
    short, long = duration, duration * long_factor
    per: dict[str, list[float]] = {"compiled": [], "bare": []}
    for _ in range(rounds):
        for name, code in (("compiled", _COMPILED), ("bare", _BARE)):
            arg = (lambda T: str(T)) if name == "compiled" else (lambda T: str(round(T / dt)))
            c_short = _cpu_of(code, arg(short))
            c_long = _cpu_of(code, arg(long))
            per[name].append((c_long - c_short) / (round(long / dt) - round(short / dt)))
    ratios = [c / b for c, b in zip(per["compiled"], per["bare"], strict=True)]
    say(f"per step, whole process: compiled {1e6 * min(per['compiled']):.2f} us, bare "
        f"{1e6 * min(per['bare']):.2f} us (best of {rounds}); ratio median "
        f"{float(np.median(ratios)):.2f}")

    # the paper's command: Python loop, compiled (built), first run (none built)
    cmd = [sys.executable, "sims/paper.py", "--plant", "manipulator", "--no-record"]
    env = dict(os.environ)
    walls: dict[str, list[float]] = {"python": [], "compiled": [], "first": []}
    for _ in range(rounds):
        walls["python"].append(_wall_of(cmd, {**env, "CLFADAPT_COMPILED": "0"}))
        walls["compiled"].append(_wall_of(cmd, env))
        with tempfile.TemporaryDirectory() as empty:
            walls["first"].append(_wall_of(cmd, {**env, "CLFADAPT_CACHE_DIR": empty,
                                                 "CLFADAPT_NO_BUILD": "1"}))
    say("sims/paper.py --plant manipulator --no-record, wall (median): " + ", ".join(
        f"{k} {float(np.median(v)):.2f} s" for k, v in walls.items()))
    load1 = _load()

    def rate(n: int, wall: float) -> float:
        return n / wall * 60.0

    bare_rate = rate(n_batch, bare_wall)
    return {
        "plant": "manipulator", "duration_s": duration, "dt_s": dt, "seed": seed,
        "workers": workers, "n_batch": n_batch, "n_single": n_single,
        "single_runs_per_min": rate(n_single, single_wall),
        "compiled_runs_per_min": rate(n_single, compiled_wall),
        "batched_runs_per_min": rate(n_batch, batch_wall),
        "bare_runs_per_min": bare_rate,
        "bare_mujoco_batch_runs_per_min": rate(n_batch, bare_batch_wall),
        "batched_wall_s_rounds": batch_walls, "bare_wall_s_rounds": bare_walls,
        "batched_over_bare": rate(n_batch, batch_wall) / bare_rate,
        "compiled_over_single": single_wall / compiled_wall,
        "closed_loop_over_bare_step": float(np.median(ratios)),
        "closed_loop_over_bare_step_rounds": ratios,
        "compiled_step_us": [1e6 * v for v in per["compiled"]],
        "bare_step_us": [1e6 * v for v in per["bare"]],
        "max_x1_error_m": max_err, "same_statuses": bool(same_status),
        "batch_table_vs_pool_max_rel_diff": table_rel,
        "paper_command_wall_s": {k: float(np.median(v)) for k, v in walls.items()},
        "paper_command_wall_s_rounds": walls,
        "load_avg_before": load0, "load_avg_after": load1,
        **realism_batched(n_batch, n_single, seed, workers, duration, dt, batch_rounds, out=out),
        **whole_robot_over_bare(), **arm7_over_bare(),
    }


def format_report(rep: dict[str, Any]) -> str:
    """The table people read."""
    w = rep["paper_command_wall_s"]
    return "\n".join([
        f"{rep['duration_s']:g}-s manipulator cases of the sweep, seed {rep['seed']}, "
        f"load average {rep['load_avg_before']:.2f} -> {rep['load_avg_after']:.2f}",
        "| loop | cases | processes | runs/min |",
        "|---|---|---|---|",
        f"| Python single run | {rep['n_single']} | 1 | {rep['single_runs_per_min']:.0f} |",
        f"| compiled single run | {rep['n_single']} | 1 | {rep['compiled_runs_per_min']:.0f} |",
        f"| batch (compiled, process pool) | {rep['n_batch']} | {rep['workers']} | "
        f"{rep['batched_runs_per_min']:.0f} |",
        f"| bare engine (zero torque) | {rep['n_batch']} | {rep['workers']} | "
        f"{rep['bare_runs_per_min']:.0f} |",
        f"| bare engine, mujoco.batch.Batch | {rep['n_batch']} | {rep['workers']} threads | "
        f"{rep['bare_mujoco_batch_runs_per_min']:.0f} |",
        f"closed loop over bare mj_step, per step, whole process: "
        f"{rep['closed_loop_over_bare_step']:.2f}x (rounds: "
        + ", ".join(f"{r:.2f}" for r in rep["closed_loop_over_bare_step_rounds"]) + ")",
        f"whole robot (compiled, detecting with identification) over bare mj_step, per step, "
        f"in process: {rep['whole_robot_over_bare_step']:.2f}x "
        f"({rep['whole_robot_step_us']:.2f} us against {rep['bare_step_us_same_run']:.2f} us; "
        "rounds: " + ", ".join(f"{r:.2f}" for r in rep["whole_robot_over_bare_step_rounds"])
        + "; load " + ", ".join(f"{v:.1f}" for v in rep["whole_robot_load_avg_rounds"])
        + ")" + (f"; the Python loop, one run with its set-up: "
                 f"{rep['whole_robot_python_over_bare_step']:.1f}x"
                 if "whole_robot_python_over_bare_step" in rep else "")
        + f"; arm7 circle (compiled arm loop) over its bare mj_step: "
        f"{rep['arm7_over_bare_step']:.1f}x",
        f"arm7 compiled arm step (the CLI's defaults: the friction cover's boundary layer "
        f"at the rest rule regulating, {1e6 * rep['arm7_layer_regulation_m']:.0f} um, at the "
        f"width rule tracking, {1e6 * rep['arm7_layer_tracking_m']:.0f} um) over its "
        f"bare mj_step, "
        f"per step, in process: regulating "
        f"{rep['arm7_regulation_over_bare_step']:.2f}x, tracking "
        f"{rep['arm7_tracking_over_bare_step']:.2f}x (bare {rep['arm7_bare_step_us']:.2f} us); "
        f"over a replay of its commands: {rep['arm7_regulation_over_replay_step']:.2f}x, "
        f"{rep['arm7_tracking_over_replay_step']:.2f}x; the engine alone along the closed "
        f"loop's motion (exact replay) over the bare motion: regulating "
        f"{rep['arm7_regulation_exact_replay_over_bare_rollout']:.2f}x, tracking "
        f"{rep['arm7_tracking_exact_replay_over_bare_rollout']:.2f}x; the Python loop tracking: "
        f"{rep['arm7_python_tracking_over_bare_step']:.1f}x",
        f"arm7 with the exact friction cover (the theorem's law; its period-2 chatter): "
        f"regulating {rep['arm7_exact_regulation_over_bare_step']:.2f}x, tracking "
        f"{rep['arm7_exact_tracking_over_bare_step']:.2f}x",
        f"| realism sweep (--realism --remedies), batch | {rep['realism_n_batch']} | "
        f"{rep['realism_workers']} | {rep['realism_batched_runs_per_min']:.0f} |",
        f"| bare engine, beside the realism sweep | {rep['realism_n_batch']} | "
        f"{rep['realism_workers']} | {rep['realism_bare_runs_per_min']:.0f} |",
        f"realism batch over bare: {rep['realism_batched_over_bare']:.2f} (rounds "
        + ", ".join(f"{r:.2f}" for r in rep["realism_batched_over_bare_rounds"])
        + (f"; on Dask {rep['realism_dask_batched_over_bare']:.2f}"
           if "realism_dask_batched_over_bare" in rep else "")
        + f"; over CPU time {rep['realism_batched_over_bare_cpu']:.2f}); every case "
        f"compiled: {rep['realism_all_compiled']}; its table = the Python "
        f"pool's: {rep['realism_batch_table_same']}",
        f"batch over bare: {rep['batched_over_bare']:.2f}; compiled over Python: "
        f"{rep['compiled_over_single']:.1f}x; max |X1| difference {rep['max_x1_error_m']:.1e} m"
        f"; batch table vs the Python pool: {rep['batch_table_vs_pool_max_rel_diff']:.1e}",
        f"sims/paper.py --plant manipulator --no-record: Python loop {w['python']:.2f} s, "
        f"compiled {w['compiled']:.2f} s, first run with no kernel built {w['first']:.2f} s",
    ])


def run_tracking(reference: str, duration: float = 20.0, dt: float = 1e-3, rounds: int = 3,
                 long_factor: int = 10, check_s: float = 2.0,
                 out: TextIO | None = None) -> dict[str, Any]:
    """A tracking run's closed loop over a bare ``mj_step``, side by side, whole processes
    (``bench_sweep.py --plant manipulator --reference SPEC``): per round, the compiled and the
    Python loop tracking ``reference``, the compiled regulation run (the default scenario) and
    the bare step, each at ``duration`` and ``long_factor`` times it; the per-step cost is the
    slope of the process CPU time (startup, the path check and the kernel's load cancel). Also
    the largest |X1| difference of the two loops over a ``check_s`` run, every sample."""
    from clfadapt.run.scenarios import Scenario, run_engine
    from clfadapt.sim import compiled

    def say(text: str) -> None:
        if out is not None:
            print(text, file=out, flush=True)

    if abs(dt - 1e-3) > 1e-15:
        raise ValueError("the tracking bench runs the scenario's dt of 1 ms")
    why = compiled.available() or compiled.ready(wait=True)
    if why is not None:
        raise RuntimeError(f"no compiled step here: {why}")
    load0 = _load()
    sc = Scenario(plant="manipulator", duration=check_s, reference=reference)
    py, cc = run_engine(sc), run_engine(sc, compiled="wait")
    if cc.meta.get("loop") != "compiled":
        raise RuntimeError(f"the tracking run did not run compiled: {cc.meta.get('loop')}")
    same = (py.status, py.message, len(py.t)) == (cc.status, cc.message, len(cc.t))
    max_err = float(np.max(np.abs(py.x[:, :2] - cc.x[:, :2]))) if same else math.inf
    bits = bool(same and np.array_equal(py.x, cc.x) and np.array_equal(py.tau, cc.tau))
    say(f"{reference}, {check_s:g} s: max |X1| difference {max_err:.1e} m, same bits {bits}")
    short, long = duration, duration * long_factor
    runs = {"compiled": (_TRACK, reference, "compiled"), "python": (_TRACK, reference, "python"),
            "regulation_compiled": (_TRACK, "point", "compiled"), "bare": (_BARE,)}
    per: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(rounds):
        for name, (code, *rest) in runs.items():
            cpu = []
            for T in (short, long):
                first = str(round(T / dt)) if name == "bare" else str(T)
                cpu.append(_cpu_of(code, first, *rest))
            per[name].append((cpu[1] - cpu[0]) / (round(long / dt) - round(short / dt)))
    ratio = {name: [v / b for v, b in zip(per[name], per["bare"], strict=True)]
             for name in runs if name != "bare"}
    say("per step over bare mj_step (median of " + str(rounds) + "): " + ", ".join(
        f"{name} {float(np.median(r)):.2f}x" for name, r in ratio.items()))
    return {
        "plant": "manipulator", "reference": reference, "duration_s": duration, "dt_s": dt,
        "long_factor": long_factor, "rounds": rounds,
        "step_us": {name: [1e6 * v for v in vals] for name, vals in per.items()},
        "over_bare_step": {name: float(np.median(r)) for name, r in ratio.items()},
        "over_bare_step_rounds": ratio,
        "compiled_over_python": float(np.median(per["python"]) / np.median(per["compiled"])),
        "max_x1_error_m": max_err, "same_bits": bits, "check_s": check_s,
        "load_avg_before": load0, "load_avg_after": _load(),
    }


def format_tracking(rep: dict[str, Any]) -> str:
    """The table of :func:`run_tracking`."""
    us, over = rep["step_us"], rep["over_bare_step"]
    rows = [f"tracking {rep['reference']} on the manipulator, {rep['duration_s']:g}-s and "
            f"{rep['duration_s'] * rep['long_factor']:g}-s runs, load average "
            f"{rep['load_avg_before']:.2f} -> {rep['load_avg_after']:.2f}",
            "| loop | us per step (best) | over bare mj_step (median) | rounds |",
            "|---|---|---|---|"]
    for name in ("compiled", "python", "regulation_compiled"):
        rows.append(f"| {name} | {min(us[name]):.2f} | {over[name]:.2f}x | "
                    + ", ".join(f"{r:.2f}" for r in rep["over_bare_step_rounds"][name]) + " |")
    rows.append(f"| bare mj_step | {min(us['bare']):.2f} | 1 | |")
    rows.append(f"compiled over Python: {rep['compiled_over_python']:.1f}x; max |X1| "
                f"difference {rep['max_x1_error_m']:.1e} m over {rep['check_s']:g} s "
                f"(same bits: {rep['same_bits']})")
    return "\n".join(rows)
