"""How fast the sweep's cases run: the batched loop against the single-run loop on the same
cases, in one run, with python-control's ``input_output_response`` as the peer row, and each
one's error against a tight ``solve_ivp`` reference (``scripts/bench_sweep.py``).

- **single**: :func:`clfadapt.experiments.sweep.run_chunk` on the first ``n_single`` cases,
  on ``workers`` processes (the sweep's default loop).
- **batched**: :mod:`clfadapt.sim.batch_ode` on all ``n_batch`` cases, on the same ``workers``.
  Its figures for the first ``n_single`` cases are compared with the single runs'.
- **python-control**: ``control.input_output_response`` (``solve_ivp`` RK45, rtol 1e-8, what a
  user would pick instead) on the paper's C1 example and the first ``n_peer`` cases, in this
  one process, over the same closed loop (plant, the law and Chat' as one 8-state vector
  field).
- **reference**: ``solve_ivp`` DOP853 at rtol = atol = 1e-12 on the same vector field; the
  error of each row is max over a 10 ms grid of max_i |z_i(t) - z_ref,i(t)|, z = (X, Chat).

Rates are runs per minute of wall time (cases of ``duration`` seconds). The ratio is batched
over single at the same number of workers, measured back to back; on a shared machine both
see the same load, and the JSON keeps the load average before and after.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import Any, TextIO

import numpy as np

from clfadapt.experiments import sweep, sweep_batch, sweep_scale
from clfadapt.paper.ode_plant import PaperODEPlant
from clfadapt.sim.batch_ode import simulate_batch

__all__ = ["PLANTS", "closed_loop", "format_any", "format_report", "run_any", "run_bench"]

GRID_DT = 0.01  # [s] the grid the errors are taken on
# the paper's example (C1, x0 = (5, -2, 0, 0), delta = 0) as a sweep case: the first peer row
PAPER_C1 = {"C": [[1.0, 2.0], [3.0, 4.0]], "delta": {"kind": "const", "d": [0.0, 0.0]},
            "x0": [5.0, -2.0, 0.0, 0.0]}
REF_TOL = 1e-12  # rtol = atol of the reference
# python-control's solve_ivp settings (RK45): as a user would call it (rtol 1e-8, the default
# atol 1e-6), and tight enough to come near the RK4 loop's accuracy
PEER_SETTINGS = (("rtol 1e-8", {"rtol": 1e-8}),
                 ("rtol = atol = 1e-10", {"rtol": 1e-10, "atol": 1e-10}))


def closed_loop(params: dict[str, Any], cfg: sweep.Config
                ) -> tuple[Callable[[float, np.ndarray], np.ndarray], np.ndarray]:
    """(f, z0): the case's closed loop as one vector field z' = f(t, z), z = (X, vec Chat)
    (8,), and its initial state; the plant and controller of the single-run loop."""
    sc = sweep.scenario(params, cfg)
    plant = PaperODEPlant(C=sc.c_true(), delta=sc.delta_profile())
    ctrl = sc.controller()

    def f(t: float, z: np.ndarray) -> np.ndarray:
        x = np.asarray(z[:4], dtype=float)
        out = ctrl(plant.state(x), np.asarray(z[4:], dtype=float).reshape(2, 2))
        return np.concatenate((plant.rhs(t, x, out.tau), out.c_hat_dot.reshape(-1)))

    return f, np.concatenate((np.asarray(params["x0"], dtype=float), np.zeros(4)))


def _grid(cfg: sweep.Config) -> tuple[np.ndarray, int]:
    every = max(1, round(GRID_DT / cfg.dt))
    steps = round(cfg.duration / cfg.dt)
    idx = np.arange(0, steps + 1, every)
    return idx * cfg.dt, every


def _err(z: np.ndarray, ref: np.ndarray) -> float:
    """max over the grid and the 8 entries of |z - ref|; inf if z stops early or is NaN."""
    if z.shape != ref.shape or not np.all(np.isfinite(z)):
        return math.inf
    return float(np.max(np.abs(z - ref)))


def _load() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:  # pragma: no cover - not on Linux
        return math.nan


PLANTS = ("ode", "manipulator")  # --plant: the ODE's batched loop, the robot's compiled step


def run_any(plant: str, n_batch: int | None, n_single: int | None, n_peer: int, seed: int,
            workers: int | None, duration: float, dt: float,
            out: TextIO | None = None) -> dict[str, Any]:
    """:func:`run_bench` for ``ode``, ``benchlib.bench_manipulator.run_bench``
    for ``manipulator`` (None: each one's default number of cases)."""
    if plant == "manipulator":
        from benchlib import bench_manipulator

        return bench_manipulator.run_bench(n_batch or 40, n_single or 6, seed, workers,
                                           duration, dt, out=out)
    return run_bench(n_batch or 8192, n_single or 20, n_peer, seed, workers, duration, dt,
                     out=out)


def format_any(rep: dict[str, Any]) -> str:
    """The table of either report."""
    if rep.get("plant") == "manipulator":
        from benchlib import bench_manipulator

        return bench_manipulator.format_report(rep)
    return format_report(rep)


def run_bench(n_batch: int = 8192, n_single: int = 20, n_peer: int = 3, seed: int = 0,
              workers: int | None = None, duration: float = 20.0, dt: float = 1e-3,
              progress: bool | None = False, out: TextIO | None = None) -> dict[str, Any]:
    """Measure the three rows and the errors; the report (the JSON of ``bench_sweep.py``)."""
    from scipy.integrate import solve_ivp

    workers = workers or sweep.default_workers()
    cfg = sweep.make_config("ode", duration=duration, dt=dt)
    n_single, n_peer = min(n_single, n_batch), min(n_peer, n_batch)
    load0 = _load()

    def say(text: str) -> None:
        if out is not None:
            print(text, file=out, flush=True)

    t0 = time.perf_counter()
    single = sweep_scale.run(cfg, n_single, seed, sweep_scale.Plan(workers=workers),
                             progress=progress)
    single_wall = time.perf_counter() - t0
    say(f"single-run loop: {n_single} cases in {single_wall:.2f} s on {workers} worker(s)")
    t0 = time.perf_counter()
    batched = sweep_scale.run(cfg, n_batch, seed, sweep_scale.Plan(workers=workers, batch=True),
                              progress=progress)
    batch_wall = time.perf_counter() - t0
    say(f"batched loop:    {n_batch} cases in {batch_wall:.2f} s on {workers} worker(s)")
    load1 = _load()
    agree = 0.0
    for a, b in zip(single["cases"], batched["cases"][:n_single], strict=True):
        for k in sweep.METRIC_KEYS[1:]:
            if a[k] is None or b[k] is None:
                if a[k] is not b[k]:
                    agree = math.inf
            else:
                agree = max(agree, abs(a[k] - b[k]) / max(1.0, abs(a[k])))
        if a["status"] != b["status"] or a["settled"] != b["settled"]:
            agree = math.inf

    # where the batched loop's time goes: one in-process batch, 1 s of sim time
    prof_cfg = sweep.make_config("ode", duration=min(1.0, duration), dt=dt)
    n_prof = min(n_batch, sweep_batch.DEFAULT_BATCH)
    gamma = sweep.adaptation_gain(cfg)
    prof_cases = [sweep_batch.batch_case(sweep.draw_params(s, prof_cfg), prof_cfg, gamma)
                  for s in sweep.case_seeds(seed, n_prof)]
    clock: dict[str, float] = {}
    simulate_batch(prof_cases, duration=prof_cfg.duration, dt=dt, clock=clock)
    total = clock["total"]
    shares = {
        "law": clock.get("law", 0.0) / total,
        "of_which_hypot": clock.get("hypot", 0.0) / total,
        "delta": clock.get("delta", 0.0) / total,
        "plant_and_field_rest": (clock.get("field", 0.0) - clock.get("law", 0.0)
                                 - clock.get("delta", 0.0)) / total,
        "W": clock.get("W", 0.0) / total,
        "rk4_sums_metrics_divergence": (total - clock.get("field", 0.0)
                                        - clock.get("W", 0.0)) / total,
    }
    steps_prof = round(prof_cfg.duration / dt)
    per_core_steps = n_prof * steps_prof / total

    # errors against the reference, and the peer row
    grid, every = _grid(cfg)
    params = [PAPER_C1] + [sweep.draw_params(s, cfg) for s in sweep.case_seeds(seed, n_peer)]
    peer_cases = [sweep_batch.batch_case(p, cfg, gamma) for p in params]
    _, trajs = simulate_batch(peer_cases, duration=duration, dt=dt, trajectories=True)
    rows: list[dict[str, Any]] = []
    peer_wall = [0.0] * len(PEER_SETTINGS)
    peer_ok = True
    try:
        import control as ct
    except ImportError:
        ct = None
        peer_ok = False
    for p, tr in zip(params, trajs or [], strict=True):
        f, z0 = closed_loop(p, cfg)
        t_ref = time.perf_counter()
        ref = solve_ivp(f, (0.0, duration), z0, method="DOP853", rtol=REF_TOL, atol=REF_TOL,
                        t_eval=grid)
        ref_wall = time.perf_counter() - t_ref
        zref = ref.y.T
        res = sweep.scenario(p, cfg)
        single_res = sweep.scenarios.run(res)
        z_single = np.hstack((single_res.x, single_res.c_hat.reshape(-1, 4)))[::every]
        z_batch = np.hstack((tr.x, tr.c_hat.reshape(-1, 4)))[::every]
        row = {"case": "C1" if p is PAPER_C1 else "sweep", "C": p["C"], "x0": p["x0"],
               "delta": p["delta"]["kind"],
               "reference_ok": bool(ref.success), "reference_wall_s": ref_wall,
               "err_batched": _err(z_batch, zref), "err_single": _err(z_single, zref)}
        text = ""
        if ct is not None:
            sysm = ct.nlsys(lambda t, x, u, params, f=f: f(t, x), None, inputs=0, outputs=8,
                            states=8, name="clf_closed_loop")
            for j, (label, kw) in enumerate(PEER_SETTINGS):
                t_pc = time.perf_counter()
                resp = ct.input_output_response(sysm, grid, 0.0, z0,  # (T, U, X0): 0.10.1 too
                                                solve_ivp_method="RK45", solve_ivp_kwargs=kw)
                wall = time.perf_counter() - t_pc
                peer_wall[j] += wall
                err = _err(np.asarray(resp.states).T, zref)
                suffix = "" if j == 0 else "_tight"
                row[f"python_control{suffix}_wall_s"] = wall
                row[f"err_python_control{suffix}"] = err
                text += f", python-control {label} {err:.2e} ({wall:.2f} s)"
        rows.append(row)
        say(f"case C={np.round(p['C'], 2).tolist()}: reference {ref_wall:.1f} s; error "
            f"batched {row['err_batched']:.2e}, single {row['err_single']:.2e}{text}")

    batched_rate = n_batch / batch_wall * 60.0
    single_rate = n_single / single_wall * 60.0
    return {
        "duration_s": duration, "dt_s": dt, "seed": seed, "workers": workers,
        "n_batch": n_batch, "n_single": n_single, "n_peer": n_peer,
        "batched_runs_per_min": batched_rate,
        "single_runs_per_min": single_rate,
        "ratio": batched_rate / single_rate,
        "python_control_runs_per_min": (len(rows) / peer_wall[0] * 60.0
                                        if peer_ok and peer_wall[0] > 0 else None),
        "python_control_tight_runs_per_min": (len(rows) / peer_wall[1] * 60.0
                                              if peer_ok and peer_wall[1] > 0 else None),
        "python_control_settings": {label: kw for label, kw in PEER_SETTINGS},
        "python_control_workers": 1,
        "batched_wall_s": batch_wall, "single_wall_s": single_wall,
        "batched_cpu_s": batched["cpu_s"], "single_cpu_s": single["cpu_s"],
        "batch_vs_single_max_rel_diff": agree,
        "batched_case_steps_per_s_per_core": per_core_steps,
        "batched_time_shares": shares,
        "errors_vs_reference": rows,
        "max_err_batched": max((r["err_batched"] for r in rows), default=None),
        "max_err_single": max((r["err_single"] for r in rows), default=None),
        "max_err_python_control": (max((r["err_python_control"] for r in rows), default=None)
                                   if peer_ok else None),
        "max_err_python_control_tight": (max((r["err_python_control_tight"] for r in rows),
                                             default=None) if peer_ok else None),
        "load_avg_before": load0, "load_avg_after": load1,
    }


def format_report(rep: dict[str, Any]) -> str:
    """The table people read."""
    T = rep["duration_s"]
    pc = rep["python_control_runs_per_min"]
    lines = [
        f"{T:g}-s cases of the sweep (ode plant, dt {rep['dt_s']:g} s), seed {rep['seed']}, "
        f"load average {rep['load_avg_before']:.2f} -> {rep['load_avg_after']:.2f}",
        "| loop | cases | workers | runs/min | max error vs reference |",
        "|---|---|---|---|---|",
        f"| batched (numpy, RK4) | {rep['n_batch']} | {rep['workers']} | "
        f"{rep['batched_runs_per_min']:.0f} | {_e(rep['max_err_batched'])} |",
        f"| single-run (RK4) | {rep['n_single']} | {rep['workers']} | "
        f"{rep['single_runs_per_min']:.1f} | {_e(rep['max_err_single'])} |",
        f"| python-control input_output_response (RK45, {PEER_SETTINGS[0][0]}) | "
        f"{rep['n_peer'] + 1} | 1 | {'-' if pc is None else f'{pc:.1f}'} | "
        f"{_e(rep['max_err_python_control'])} |",
        f"| python-control input_output_response (RK45, {PEER_SETTINGS[1][0]}) | "
        f"{rep['n_peer'] + 1} | 1 | {_f(rep['python_control_tight_runs_per_min'])} | "
        f"{_e(rep['max_err_python_control_tight'])} |",
        f"ratio batched / single: {rep['ratio']:.1f}x; batched vs single on the same cases: "
        f"max relative difference {rep['batch_vs_single_max_rel_diff']:.1e}",
        f"batched loop per core: {rep['batched_case_steps_per_s_per_core'] / 1e6:.2f} M "
        "case-steps/s; its time: " + ", ".join(
            f"{k} {100 * v:.0f}%" for k, v in rep["batched_time_shares"].items()),
    ]
    return "\n".join(lines)


def _f(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def _e(v: float | None) -> str:
    return "-" if v is None else f"{v:.1e}"
