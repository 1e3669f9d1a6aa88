"""Per-step cost of the closed loop against a bare ``mj_step`` (issue 4, part 4).

``scripts/bench_speed.py`` is the command line over :func:`run_speed` and :func:`table`.

Every figure is the median, over interleaved blocks, of (block time) / (steps in the block), in
microseconds: all items run one block each in turn (round robin), and the round is repeated
until every item has run at least ``steps`` steps, so that slow phases of a shared machine
hit every item alike. A ratio "x mj_step" is the median over rounds of (item / mj_step of the
same round). Items, per registered robot (:func:`engine_items`):

- ``mj_step``: bare ``mujoco.mj_step`` from the run's initial state (the reference).
- ``mj_step1+mj_step2``: the split step the closed loop needs (sample-and-hold).
- ``view.state()``: the task-space quantities alone (after ``mj_forward``).
- ``controller()``: ``TaskSpaceController.__call__`` as ``scenarios.run_engine`` builds it
  (with the plant's friction model, :func:`clfadapt.run.scenarios.friction_model`), on a
  fixed state.
- ``controller.law_floats()``: its float kernel (chosen by ``float_kernel(controller)``),
  which ``simulate_engine`` calls.
- ``hand-written step``: mj_step1, view.state(), controller, view.apply,
  view.apply_task_force, mj_step2, Chat += dt Chat' (numpy), nothing recorded.
- ``hand-written step, float core``: the same with the float kernel and Chat on floats: what
  ``simulate_engine`` does per step minus its bookkeeping (recording, W, the divergence and
  MuJoCo-warning checks, the loop residual).
- ``simulate_engine``: the real loop, total time of ``simulate_engine`` over a block / steps
  (no sink; includes its per-call setup, reported separately as ``simulate_engine setup``).
- ``simulate_engine, 20 s run`` and ``simulate_engine + Recorder, 20 s run``: whole runs of the
  seed scenario's length (20001 samples), without and with a ``clfadapt.io.recording.Recorder``
  sink as ``sims/paper.py`` builds it (its construction and ``close`` not timed; see
  ``scripts/bench_recording.py`` for whole runs end to end), five of each.

and on the exact ODE plant (:func:`ode_items`): ``simulate_ode (RK4)``, one RK4 step (four
controller calls).

The key figure, ``closed_loop_over_bare_step``, is ``simulate_engine, 20 s run`` / ``mj_step``
on :data:`KEY_PLANT` (the manipulator). The ``cpu`` clock is ``time.process_time`` (CPU time of
this process, all threads: excludes the time the OS gives other processes).
"""

from __future__ import annotations

import math
import os
import platform
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from clfadapt import robots
from clfadapt.io.summary import fmt, markdown_table
from clfadapt.paper.constants import PAPER_X0
from clfadapt.paper.ode_plant import PaperODEPlant
from clfadapt.run.scenarios import (
    Scenario,
    W_function,
    default_x0,
    friction_model,
    prepare_view,
)
from clfadapt.sim.engine_loop import simulate_engine
from clfadapt.sim.ode_loop import simulate_ode
from clfadapt.taskspace.controller import TaskSpaceController, float_kernel

__all__ = ["CLOCKS", "KEY_PLANT", "engine_items", "engine_plants", "measure", "ode_items",
           "paired_ratio", "run_speed", "table"]

Block = Callable[[], int]  # runs one block, returns the number of steps it ran
SETUP_CALLS = 20
KEY_PLANT = "manipulator"  # the plant of closed_loop_over_bare_step
CLOCKS: dict[str, Callable[[], float]] = {"wall": time.perf_counter, "cpu": time.process_time}
RECORDED = "simulate_engine + Recorder, 20 s run"
RUN_20S = "simulate_engine, 20 s run"


def engine_plants() -> tuple[str, ...]:
    """The registered robots, :data:`KEY_PLANT` first."""
    names = robots.names()
    return (KEY_PLANT, *(n for n in names if n != KEY_PLANT)) if KEY_PLANT in names else names


def _controller(sc: Scenario, view: Any) -> TaskSpaceController:
    """The controller exactly as scenarios.run_engine builds it."""
    return sc.controller(friction=friction_model(sc, view))


def _kernel(ctrl: Any) -> Callable[..., Any]:
    law = float_kernel(ctrl)
    if law is None:
        raise TypeError(f"{type(ctrl).__name__} has no float kernel (law_floats)")
    return law


def engine_items(plant: str, block: int, loop_block: int, tmp: Path,
                 clock: Callable[[], float], steps: int, rec_steps: int = 20_001,
                 rec_repeats: int = 5) -> dict[str, Block]:
    """The timed items of one registered robot (see the module docstring)."""
    spec = robots.get(plant)
    sc = Scenario(plant=plant)
    C = sc.c_true()
    x0 = default_x0(plant)
    dt = sc.dt

    def fresh() -> tuple[Any, Any, Any]:
        view = prepare_view(sc)
        view.model.opt.timestep = dt
        return view, view.model, view.data

    def start(view: Any) -> None:
        view.reset("home")
        view.set_task_state(view.target + x0[:2], x0[2:])

    items: dict[str, Block] = {}

    v_bare, m_bare, d_bare = fresh()

    def bare() -> int:
        step = mujoco.mj_step
        for _ in range(block):
            step(m_bare, d_bare)
        return block

    v_split, m_split, d_split = fresh()

    def split() -> int:
        s1, s2 = mujoco.mj_step1, mujoco.mj_step2
        for _ in range(block):
            s1(m_split, d_split)
            s2(m_split, d_split)
        return block

    v_st, m_st, d_st = fresh()
    start(v_st)
    mujoco.mj_forward(m_st, d_st)

    def state() -> int:
        f = v_st.state
        for _ in range(block):
            f()
        return block

    ctrl = _controller(sc, v_st)
    st = v_st.state()
    # a copy of a state away from the target, moving (the friction branch is exercised)
    st = type(st)(st.x1.copy() + 0.01, st.x2.copy() + 0.05, st.M.copy(), st.J.copy(),
                  st.bias.copy())
    c_fixed = np.array([[0.5, 0.1], [0.2, 0.7]])

    def controller() -> int:
        for _ in range(block):
            ctrl(st, c_fixed)
        return block

    args = (*st.x1.tolist(), *st.x2.tolist())
    kernel = _kernel(ctrl)

    def law() -> int:
        f = kernel
        x1x, x1y, x2x, x2y = args
        for _ in range(block):
            f(x1x, x1y, x2x, x2y, st.M.tolist(), st.J.tolist(), st.bias.tolist(),
              0.5, 0.1, 0.2, 0.7)
        return block

    v_hw, m_hw, d_hw = fresh()
    ctrl_hw = _controller(sc, v_hw)
    kernel_hw = _kernel(ctrl_hw)
    (k11, k12), (k21, k22) = C.tolist()

    def hand_written() -> int:
        s1, s2, state_, apply, force = (mujoco.mj_step1, mujoco.mj_step2, v_hw.state,
                                        v_hw.apply, v_hw.apply_task_force)
        c_hat = np.zeros((2, 2))
        for _ in range(block):
            s1(m_hw, d_hw)
            s = state_()
            out = ctrl_hw(s, c_hat)
            apply(out.tau)
            v1, v2 = s.x2.tolist()
            force((-(k11 * v1 + k12 * v2), -(k21 * v1 + k22 * v2)))
            s2(m_hw, d_hw)
            c_hat += dt * out.c_hat_dot
        return block

    def hand_written_floats() -> int:
        # the same step with the controller's float core and Chat on floats: simulate_engine
        # minus its bookkeeping (recording, W, divergence / warning checks, residual)
        s1, s2, state_, apply, force = (mujoco.mj_step1, mujoco.mj_step2, v_hw.state,
                                        v_hw.apply, v_hw.apply_task_force)
        law_ = kernel_hw
        c_hat = np.zeros((2, 2))
        c_flat = memoryview(c_hat.reshape(-1))
        c11 = c12 = c21 = c22 = 0.0
        for _ in range(block):
            s1(m_hw, d_hw)
            s = state_()
            x1x, x1y = s.x1.tolist()
            v1, v2 = s.x2.tolist()
            tau, d11, d12, d21, d22, *_ = law_(x1x, x1y, v1, v2, s.M.tolist(), s.J.tolist(),
                                               s.bias.tolist(), c11, c12, c21, c22)
            apply(tau)
            force((-(k11 * v1 + k12 * v2), -(k21 * v1 + k22 * v2)))
            s2(m_hw, d_hw)
            c11 += dt * d11
            c12 += dt * d12
            c21 += dt * d21
            c22 += dt * d22
            c_flat[0], c_flat[1], c_flat[2], c_flat[3] = c11, c12, c21, c22
        return block

    v_loop, _, _ = fresh()
    ctrl_loop = _controller(sc, v_loop)
    W_fn = W_function(ctrl_loop, C)
    delta = sc.delta_profile()
    duration = loop_block * dt

    def loop() -> int:
        res = simulate_engine(v_loop, ctrl_loop, C, delta, x0, duration=duration, dt=dt,
                              W_fn=W_fn)
        assert res.completed, res.message
        return loop_block

    def setup() -> int:
        # one-step runs: the fixed cost of a simulate_engine call (reported per call)
        for _ in range(SETUP_CALLS):
            simulate_engine(v_loop, ctrl_loop, C, delta, x0, duration=dt, dt=dt, W_fn=W_fn)
        return SETUP_CALLS

    setup.budget = loop_block  # type: ignore[attr-defined]  # counts as one loop block

    # every block of these starts from the run's initial state, set up outside the timing
    bare.prepare = lambda: start(v_bare)  # type: ignore[attr-defined]
    split.prepare = lambda: start(v_split)  # type: ignore[attr-defined]
    hand_written.prepare = lambda: start(v_hw)  # type: ignore[attr-defined]
    hand_written_floats.prepare = lambda: start(v_hw)  # type: ignore[attr-defined]
    items.update({
        "mj_step": bare,
        "mj_step1+mj_step2": split,
        "view.state()": state,
        "controller()": controller,
        "controller.law_floats()": law,
        "hand-written step": hand_written,
        "hand-written step, float core": hand_written_floats,
        "simulate_engine": loop,
        "simulate_engine setup": setup,
    })

    from clfadapt.io.recording import Recorder

    # recording: whole runs of rec_steps steps (the seed scenario's 20 s), with and without a
    # Recorder sink as sims/paper.py builds it; its construction and close() are not timed
    # here (scripts/bench_recording.py times whole runs)
    v_rec, _, _ = fresh()
    ctrl_rec = _controller(sc, v_rec)
    W_rec = W_function(ctrl_rec, C)
    rec_duration = (rec_steps - 1) * dt

    def run_20s() -> int:
        res = simulate_engine(v_rec, ctrl_rec, C, delta, x0, duration=rec_duration, dt=dt,
                              W_fn=W_rec)
        assert res.completed, res.message
        return rec_steps

    def recorded() -> int:
        rec = Recorder(tmp / f"{plant}.rrd", recording_name="bench", c_true=C,
                       n_act=spec.view.k, position_unit=spec.position_unit,
                       mechanism=spec.mechanism, mechanism_every=10)
        try:
            t0 = clock()
            res = simulate_engine(v_rec, ctrl_rec, C, delta, x0, duration=rec_duration, dt=dt,
                                  W_fn=W_rec, sink=rec)
            inner[0] = clock() - t0
        finally:
            rec.close()
        assert res.completed, res.message
        return rec_steps

    inner = [0.0]
    recorded.wall = inner  # type: ignore[attr-defined]  # timed inside: not the Recorder's setup
    for f in (run_20s, recorded):
        f.budget = -(-steps // rec_repeats)  # type: ignore[attr-defined]  # rec_repeats runs
    items[RUN_20S] = run_20s
    items[RECORDED] = recorded
    return items


def ode_items(loop_block: int) -> dict[str, Block]:
    """The timed item of the exact ODE plant: blocks of RK4 steps."""
    sc = Scenario(plant="ode")
    C = sc.c_true()
    plant = PaperODEPlant(C=C, delta=sc.delta_profile())
    ctrl = sc.controller()
    W_fn = W_function(ctrl, C)
    duration = loop_block * sc.dt

    def rk4() -> int:
        res = simulate_ode(plant, ctrl, PAPER_X0, C, duration=duration, dt=sc.dt, W_fn=W_fn)
        assert res.completed, res.message
        return loop_block

    return {"simulate_ode (RK4)": rk4}


def measure(items: dict[str, Block], steps: int, clock: Callable[[], float]) -> dict[str, Any]:
    """Round robin over the items until each ran >= steps steps; per-step medians [us].

    Each item's ``samples`` are (round, us per step): blocks of one round ran back to back.
    """
    samples: dict[str, list[tuple[int, float]]] = {k: [] for k in items}
    done = dict.fromkeys(items, 0)
    for f in items.values():  # warm-up: imports, caches, first-call costs
        f()
    rnd = 0
    while min(done.values()) < steps:
        for name, f in items.items():
            if done[name] >= steps:
                continue
            prepare = getattr(f, "prepare", None)
            if prepare is not None:
                prepare()  # not timed
            t0 = clock()
            n = f()
            elapsed = clock() - t0
            wall = getattr(f, "wall", None)
            if wall is not None:
                elapsed = wall[0]
            samples[name].append((rnd, elapsed / n * 1e6))
            done[name] += getattr(f, "budget", n)
        rnd += 1
    out = {}
    for k, v in samples.items():
        us = [u for _, u in v]
        out[k] = {"median_us": float(np.median(us)), "min_us": float(np.min(us)),
                  "blocks": len(v), "samples": v}
    return out


def paired_ratio(item: list[tuple[int, float]], ref: list[tuple[int, float]]) -> float:
    """Median over rounds of item / ref, each pair from the same round (both ran in it)."""
    by_round = dict(ref)
    return float(np.median([u / by_round[r] for r, u in item if r in by_round]))


def run_speed(steps: int = 20_000, block: int = 1000, loop_block: int = 2000,
              clock: str = "wall", plants: Sequence[str] | None = None,
              rec_steps: int = 20_001) -> dict[str, Any]:
    """Measure every item; the figures (JSON-ready) that :func:`table` prints.

    ``plants``: the robots to time (default :func:`engine_plants`; the key figure needs
    :data:`KEY_PLANT`); the ODE plant is always timed. ``rec_steps``: samples of the whole
    runs (20001: the seed scenario's 20 s; fewer for quick checks).
    """
    tick = CLOCKS[clock]
    plants = engine_plants() if plants is None else tuple(plants)
    out: dict[str, Any] = {
        "steps": steps, "block": block, "loop_block": loop_block,
        "clock": clock, "python": platform.python_version(),
        "mujoco": mujoco.__version__, "numpy": np.__version__, "machine": platform.machine(),
        "cpu_count": os.cpu_count(), "plants": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        items: dict[str, Block] = {}
        for plant in plants:
            items.update({f"{plant}|{k}": f for k, f in
                          engine_items(plant, block, loop_block, Path(tmp), tick, steps,
                                       rec_steps=rec_steps).items()})
        items.update({f"ode|{k}": f for k, f in ode_items(loop_block).items()})
        res = measure(items, steps, tick)
    for key, r in res.items():
        plant, name = key.split("|")
        out["plants"].setdefault(plant, {})[name] = r
    for rows in out["plants"].values():
        if "simulate_engine setup" in rows:
            r = rows["simulate_engine setup"]
            r["per_call_us"] = r.pop("median_us")
            r["min_per_call_us"] = r.pop("min_us")
        bare = rows.get("mj_step")
        for r in rows.values():
            if bare is not None and "median_us" in r:
                r["over_bare_step"] = paired_ratio(r["samples"], bare["samples"])
        if RECORDED in rows:
            rows["recording_overhead_pct"] = 100.0 * (paired_ratio(
                rows[RECORDED]["samples"], rows[RUN_20S]["samples"]) - 1.0)
    if KEY_PLANT in out["plants"]:
        pm = out["plants"][KEY_PLANT]
        # the real loop on the seed scenario's run (20 s, setup amortized), and in blocks of
        # loop_block steps; ratios are medians over rounds of same-round pairs
        out["closed_loop_over_bare_step"] = pm[RUN_20S]["over_bare_step"]
        out["closed_loop_over_bare_step_blocks"] = pm["simulate_engine"]["over_bare_step"]
    return out


def _md(headers: Sequence[str], align: str, rows: list[list[str]]) -> list[str]:
    """markdown_table with column alignment (``l``/``r`` per column) in the separator row."""
    lines = markdown_table(headers, rows).splitlines()
    lines[1] = "|" + "".join("---:|" if a == "r" else "---|" for a in align)
    return lines


def table(out: dict[str, Any]) -> str:
    """The figures of :func:`run_speed` as text: the key figure, then one markdown table."""
    lines = []
    if "closed_loop_over_bare_step" in out:
        lines += [
            f"closed_loop_over_bare_step ({KEY_PLANT}, simulate_engine per step on a 20 s run "
            f"/ mj_step): **{out['closed_loop_over_bare_step']:.2f}** "
            f"({out['closed_loop_over_bare_step_blocks']:.2f} in blocks of {out['loop_block']})",
            "",
        ]
    lines += [
        f"medians over interleaved blocks, {out['steps']} steps per item, clock {out['clock']}, "
        f"Python {out['python']}, MuJoCo {out['mujoco']}, {out['cpu_count']} CPUs",
        "",
    ]
    rows = []
    for plant, items in out["plants"].items():
        for name, r in items.items():
            if not isinstance(r, dict):
                continue
            if "per_call_us" in r:
                rows.append([plant, f"{name} (per call)", fmt(r["per_call_us"], 1),
                             fmt(r["min_per_call_us"], 1), ""])
                continue
            ratio = r.get("over_bare_step")
            rows.append([plant, name, fmt(r["median_us"], 2), fmt(r["min_us"], 2),
                         "" if ratio is None or not math.isfinite(ratio) else fmt(ratio, 2)])
        if "recording_overhead_pct" in items:
            rows.append([plant, "recording overhead (in the loop, 20 s run)",
                         f"{items['recording_overhead_pct']:.1f}%", "", ""])
    lines += _md(["plant", "item", "us/step", "min", "x mj_step"], "llrrr", rows)
    return "\n".join(lines)
