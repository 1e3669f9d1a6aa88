"""Where the compiled whole robot's time goes beyond a bare ``mj_step`` (issue 25, round 39;
``scripts/bench_whole_split.py`` prints the tables).

The whole robot is docs/real-robot.md's row (``clfadapt.experiments.real_robot.WHOLE``:
encoders 65536, the Kalman filter, 20 % model error, 0.5 kg at 3 s, a 0.5 N m limit, the
projection guard, motor 1 off at 5 s detected with the identification of C, the 3 cm
circle). Its step is split into the engine's work along the run's own motion and the
controller's:

- :func:`recorded_run` runs it compiled and records, at each of the kernel's ``mj_step2``
  calls (its C address swapped for a ctypes callback, as ``bench_manipulator.
  _compiled_inputs`` does for the arm), the plant's ``ctrl`` and ``qfrc_applied``, and its
  joint positions after the step; and where the payload entered the plant's model;
- :func:`replay_walk` steps the engine along those inputs from the run's first state (the
  model without, then with the payload, switched where the run switched it; the joint
  positions are checked bit for bit) and counts MuJoCo's Newton iterations a step
  (``solver_niter``), its constraint rows, the friction rows sticking, and the command's
  reversals (chatter); :func:`bare_walk` the same along the bare step (home, zero torque);
- :func:`timed_split` times, round by round in one process, the compiled run (the CPU slope
  between a short and a long run), a bare ``mj_step(nstep=N)``, a ``mujoco.rollout`` of zero
  inputs from home and one of the run's own inputs: the engine alone along the run's motion
  (the replay less the rollout's own overhead) and the controller (the step less that).
"""

from __future__ import annotations

import copy
import ctypes
import os
import time
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout

__all__ = ["SPEC", "STAGES", "bare_walk", "outcome", "recorded_run", "replay_walk", "scenario",
           "split_table", "timed_split"]

SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
"""The recorded inputs' layout (n, nu + nv): ctrl, then qfrc_applied."""
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS


def scenario(duration: float, **kw: Any) -> Any:
    """The whole robot's Scenario (``WHOLE`` with ``kw`` over it), ``duration`` [s] long; its
    RMS over WHOLE's window (6-20 s, docs/real-robot.md's figure) where the run reaches 20 s,
    else over the whole run."""
    from clfadapt.experiments.real_robot import WHOLE
    from clfadapt.run.scenarios import Scenario

    window = WHOLE["rms_window"] if duration >= WHOLE["rms_window"][1] else (0.0, duration)
    return Scenario(plant="manipulator", **{**WHOLE, **kw, "duration": duration,
                                            "rms_window": window})


def recorded_run(duration: float, **kw: Any) -> dict[str, Any]:
    """The compiled run of :func:`scenario` (``duration``, ``kw``), recorded at each
    ``mj_step2``: ``inputs`` (n, nu + nv: ctrl, qfrc_applied), ``qpos`` (n, nq: after each
    step), ``states`` (n, the full physics state before each step), ``models`` (the plant's
    model before the run and after it: with the payload), ``switch`` (the first step whose
    ``mj_step2`` ran on the changed model; n where none did) and ``result``. RuntimeError
    where the run did not take the compiled step."""
    from clfadapt.run.scenarios import prepare_view, run_engine
    from clfadapt.sim import compiled

    sc = scenario(duration, **kw)
    view = prepare_view(sc)
    m0 = copy.copy(view.model)
    mass0 = view.model.body_mass.copy()
    d = view.data
    inputs: list[np.ndarray] = []
    qpos: list[np.ndarray] = []
    changed: list[bool] = []
    states: list[np.ndarray] = []
    size = mujoco.mj_stateSize(view.model, _FULL)
    step1, step2 = compiled._engine()
    c_step2 = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)(step2)

    @ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
    def hook(m: Any, dp: Any) -> None:  # the kernel's mj_step2 of the plant
        states.append(np.zeros(size))
        mujoco.mj_getState(view.model, d, states[-1], _FULL)
        inputs.append(np.concatenate([d.ctrl, d.qfrc_applied]))
        changed.append(not np.array_equal(view.model.body_mass, mass0))
        c_step2(m, dp)
        qpos.append(d.qpos.copy())

    compiled._ENGINE = (step1, int(ctypes.cast(hook, ctypes.c_void_p).value or 0))
    try:
        res = run_engine(sc, view=view, compiled="wait")
    finally:
        compiled._ENGINE = (step1, step2)
    if res.meta.get("loop") != "compiled":
        raise RuntimeError(f"the whole robot did not run compiled: {res.meta.get('loop')}")
    n = len(inputs)
    switch = next((i for i, c in enumerate(changed) if c), n)
    return {"inputs": np.stack(inputs), "qpos": np.stack(qpos), "states": np.stack(states),
            "models": (m0, copy.copy(view.model)), "switch": switch, "result": res}


def _counts(m: Any, d: Any) -> tuple[int, int, int]:
    """(Newton iterations, constraint rows, friction rows sticking) of the step just made."""
    ne = int(d.nefc)
    fr = mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF
    quad = mujoco.mjtConstraintState.mjCNSTRSTATE_QUADRATIC
    stick = int(np.sum((d.efc_type[:ne] == fr) & (d.efc_state[:ne] == quad)))
    return int(d.solver_niter[0]), ne, stick


def _summary(it: np.ndarray, nefc: np.ndarray, stick: np.ndarray,
             ctrl: np.ndarray | None) -> dict[str, float]:
    """Per-step means: ``newton``, ``ge5`` (share of steps with >= 5 iterations), ``nefc``,
    ``stick``; with ``ctrl`` (n, nu) also ``du`` (|ctrl change| a step) and ``flips`` (the
    share of steps where some actuator's change reverses sign; NaN without)."""
    out = {"newton": float(it.mean()), "ge5": float(np.mean(it >= 5)),
           "nefc": float(nefc.mean()), "stick": float(stick.mean()), "du": np.nan,
           "flips": np.nan}
    if ctrl is not None:
        du = np.diff(ctrl, axis=0)
        out["du"] = float(np.abs(du).mean())
        out["flips"] = float(np.mean(np.any(np.sign(du[1:]) * np.sign(du[:-1]) < 0, axis=1)))
    return out


def replay_walk(rec: dict[str, Any], start: int = 0) -> dict[str, float]:
    """:func:`_summary` over the steps from ``start`` of the engine replaying ``rec``
    (:func:`recorded_run`) from its first state; RuntimeError where a joint position differs
    from the run's by a bit."""
    m0, m1 = rec["models"]
    inp, n, nu = rec["inputs"], rec["inputs"].shape[0], m0.nu
    d = mujoco.MjData(m0)
    mujoco.mj_setState(m0, d, rec["states"][0], _FULL)
    it, nefc, stick = np.zeros(n, int), np.zeros(n, int), np.zeros(n, int)
    for i in range(n):
        d.ctrl[:] = inp[i, :nu]
        d.qfrc_applied[:] = inp[i, nu:]
        mujoco.mj_step1(m0 if i <= rec["switch"] else m1, d)
        mujoco.mj_step2(m0 if i < rec["switch"] else m1, d)
        if not np.array_equal(d.qpos, rec["qpos"][i]):
            raise RuntimeError(f"the replay leaves the run's motion at step {i}")
        it[i], nefc[i], stick[i] = _counts(m1 if i >= rec["switch"] else m0, d)
    return _summary(it[start:], nefc[start:], stick[start:], inp[start:, :nu])


def bare_walk(n: int) -> dict[str, float]:
    """:func:`_summary` of the bare step: the manipulator from home at zero torque, n steps."""
    from clfadapt import robots

    view = robots.get("manipulator").make_view(None)
    view.reset("home")
    it, nefc, stick = np.zeros(n, int), np.zeros(n, int), np.zeros(n, int)
    for i in range(n):
        mujoco.mj_step(view.model, view.data)
        it[i], nefc[i], stick[i] = _counts(view.model, view.data)
    return _summary(it, nefc, stick, None)


def _rollout_own(rec: dict[str, Any], lo: int, hi: int) -> float:
    """CPU seconds of a ``mujoco.rollout`` of ``rec``'s inputs ``lo:hi`` from its recorded
    state before step ``lo``, on the model of that step's ``mj_step2`` (a span across the
    payload's switch: ValueError)."""
    m0, m1 = rec["models"]
    sw = rec["switch"]
    if lo < sw < hi:
        raise ValueError(f"the span {lo}:{hi} crosses the payload's step {sw}")
    m = m1 if lo >= sw else m0
    d = mujoco.MjData(m)
    t0 = time.process_time()
    rollout.rollout(m, d, rec["states"][None, lo], rec["inputs"][None, lo:hi],
                    control_spec=SPEC)
    return time.process_time() - t0


def timed_split(cases: dict[str, tuple[dict[str, Any], dict[str, Any]]], short: float,
                long: float, rounds: int) -> dict[str, Any]:
    """Seconds a step, round by round in this process, the cases interleaved in each round:
    for each case (name: (``kw``, its :func:`recorded_run`, at least ``long`` long))
    ``step`` (the compiled run of :func:`scenario` with ``kw``: its CPU slope between a
    ``short`` and a ``long`` run), ``kernel`` (the same slope of the CPU time inside its
    kernel's calls: the rest is Python's) and ``own`` (a rollout of the record's inputs over
    the same steps, from its state there); ``bare`` (``mj_step(nstep)`` from home at zero
    torque, the same slope) and ``rollout_bare`` (a rollout of zero inputs from home); and
    the 1-minute load after each round. Returns {"per": {case: {"step": [...], "kernel":
    [...], "own": [...]}, "bare": [...], "rollout_bare": [...]}, "loads": [...], "steps":
    n}. RuntimeError where no kernel is built or a run does not take it."""
    from clfadapt import robots
    from clfadapt.run.scenarios import prepare_view, run_engine
    from clfadapt.sim import compiled

    if not cases:
        raise ValueError("no cases to time")
    dt = float(next(iter(cases.values()))[1]["models"][0].opt.timestep)
    lo, hi = round(short / dt), round(long / dt)
    if not 0 < lo < hi:
        raise ValueError(f"need 0 < short < long: {short}, {long}")
    for name, (_, rec) in cases.items():
        if rec["inputs"].shape[0] < hi:
            raise ValueError(f"{name}: the record has {rec['inputs'].shape[0]} steps, fewer "
                             f"than {hi}")
    n = hi - lo
    cpu = time.process_time
    inside = [0.0]

    def run(dur: float, kw: dict[str, Any]) -> tuple[float, float]:
        """(CPU seconds of the run, of its kernel calls)."""
        sc = scenario(dur, **kw)
        view = prepare_view(sc)
        inside[0] = 0.0
        t0 = cpu()
        res = run_engine(sc, view=view, compiled=True)
        took = cpu() - t0
        if res.meta.get("loop") != "compiled":
            raise RuntimeError(f"the whole robot did not run compiled: {res.meta.get('loop')}")
        return took, inside[0]

    kernel = compiled._load()
    if kernel is None:
        raise RuntimeError("no built kernel to time")

    def timed_kernel(*args: Any) -> Any:  # the kernel's calls, their CPU time summed
        t0 = cpu()
        try:
            return kernel(*args)
        finally:
            inside[0] += cpu() - t0

    view = robots.get("manipulator").make_view(None)
    view.reset("home")
    m = copy.copy(view.model)
    home = np.zeros((1, mujoco.mj_stateSize(m, _FULL)))
    mujoco.mj_getState(m, view.data, home[0], _FULL)
    per: dict[str, Any] = {"bare": [], "rollout_bare": [],
                           **{c: {"step": [], "kernel": [], "own": []} for c in cases}}
    loads: list[float] = []
    compiled._LOADED[0] = timed_kernel
    try:
        for kw, _ in cases.values():
            run(0.5, kw)
        for _ in range(rounds):
            _round(per, cases, run, m, home, (short, long, lo, hi))
            loads.append(os.getloadavg()[0])
    finally:
        compiled._LOADED[0] = kernel
    return {"per": per, "loads": loads, "steps": n}


def _round(per: dict[str, Any], cases: dict[str, tuple[dict[str, Any], dict[str, Any]]],
           run: Any, m: Any, home: np.ndarray, spans: tuple[float, float, int, int]) -> None:
    """One round of :func:`timed_split` into ``per``; ``spans``: (short, long) [s] and their
    steps (lo, hi)."""
    cpu = time.process_time
    short, long, lo, hi = spans
    n = hi - lo
    bare = []
    for steps in (hi, lo):
        d = mujoco.MjData(m)
        mujoco.mj_setState(m, d, home[0], _FULL)
        t0 = cpu()
        mujoco.mj_step(m, d, nstep=steps)
        bare.append(cpu() - t0)
    per["bare"].append((bare[0] - bare[1]) / n)
    d = mujoco.MjData(m)
    zero = np.zeros((1, n, m.nu + m.nv))
    t0 = cpu()
    rollout.rollout(m, d, home, zero, control_spec=SPEC)
    per["rollout_bare"].append((cpu() - t0) / n)
    for c, (kw, rec) in cases.items():
        (a, ka), (b, kb) = run(long, kw), run(short, kw)
        per[c]["step"].append((a - b) / n)
        per[c]["kernel"].append((ka - kb) / n)
        per[c]["own"].append(_rollout_own(rec, lo, hi) / n)


def split_table(timed: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Per case of :func:`timed_split`'s result, medians over the rounds [us a step]:
    ``step``, ``engine`` (its own replay less the rollout's own overhead: the rollout of zero
    inputs less the bare step), ``controller`` (step less engine), ``in_kernel`` (the
    kernel's calls less the engine: the controller's compiled share), ``python`` (step less
    the kernel's calls); and as ratios ``over_bare`` (step / bare, each round's, median),
    ``engine_over_bare`` (own replay over the rollout of zero inputs), ``controller_over_bare``
    (in bare steps)."""
    per = timed["per"]
    bare = np.array(per["bare"])
    rb = np.array(per["rollout_bare"])
    out: dict[str, dict[str, float]] = {}
    for c, v in per.items():
        if c in ("bare", "rollout_bare"):
            continue
        step, own, kern = np.array(v["step"]), np.array(v["own"]), np.array(v["kernel"])
        engine = own - (rb - bare)
        out[c] = {"step": 1e6 * float(np.median(step)),
                  "engine": 1e6 * float(np.median(engine)),
                  "controller": 1e6 * float(np.median(step - engine)),
                  "in_kernel": 1e6 * float(np.median(kern - engine)),
                  "python": 1e6 * float(np.median(step - kern)),
                  "bare": 1e6 * float(np.median(bare)),
                  "over_bare": float(np.median(step / bare)),
                  "engine_over_bare": float(np.median(own / rb)),
                  "controller_over_bare": float(np.median((step - engine) / bare))}
    return out


STAGES: dict[str, dict[str, Any]] = {
    "whole robot": {},
    "identification off (the ball)": {"detect_identify": False},
    "told (--fault-mode known)": {"fault_mode": "known"},
    "no Kalman filter": {"estimator": "none"},
    "exact sensing, no filter": {"encoder": None, "estimator": "none"},
    "no model error, no payload": {"model_error": 0.0, "payload": None},
}
"""The whole robot and the configurations :func:`timed_split` compares it with, each with one
stage of the kernel off where the scenario allows (the run's motion changes with it, so each
is split against its own replay)."""


def outcome(rec: dict[str, Any]) -> dict[str, Any]:
    """A recorded run's documented figures: ``rms_x1_mm`` (RMS |X1| over the run's window
    [mm]), ``detections`` ([(t [s], motor)]), ``status``."""
    res = rec["result"]
    return {"rms_x1_mm": 1e3 * float(res.figures.rms_x1),
            "detections": list(res.meta.get("detections", [])), "status": res.status}
