"""Faults and torque limits on the manipulator, measured: the tables of docs/faults.md
("Faults and torque limits"). ``scripts/fault_table.py`` is the command line over this module.

- :func:`fault_table`: each motor off at 2 s x fault mode (none, known, detect) x case, from
  the default start (home + (5, -2) cm): |X1| at the end, the detection time, the peak
  per-motor torque, the largest rise of W after the fault.
- :func:`bounded_table`: the torque limit B with prop1 clamped by the motors, prop1 with its
  direction-keeping bound (``--torque-bound``), and the bounded law ``prop1-bounded``; with
  the certified level c* and W(0).
- :func:`healthy_alarms`: the detector on random healthy plants (the sweep's distribution):
  how many alarms, and the largest residual-to-bound ratio.
- :func:`cond_survey`: cond of the healthy 2x2 Jacobian with one motor off, around home.
"""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

__all__ = ["bounded_table", "cond_survey", "fault_table", "healthy_alarms"]


def _fault_task(args: tuple[str, int, str, float]) -> dict[str, Any]:
    from clfadapt.io.fault_summary import fault_figures
    from clfadapt.run.scenarios import Scenario, run

    case, motor, mode, duration = args
    res = run(Scenario(case=case, plant="manipulator", duration=duration,
                       faults=(f"motor{motor}:off@2",), fault_mode=mode))
    f = fault_figures(res)
    after = res.t >= 2.0
    return {
        "case": case, "motor": motor, "mode": mode, "status": res.status,
        "x1_end_mm": 1e3 * f.x1_final, "detection_s": f.detection_time,
        "detected_motor": f.detected_motor, "false_alarms": f.false_alarms,
        "peak_tau_j": float(np.max(np.abs(res.tau))),
        "peak_tau_j_after": float(np.max(np.abs(res.tau[after]))),
        "peak_x1_after_mm": 1e3 * f.peak_x1_after,
        "max_w_rise_after": float(np.max(np.diff(res.W[after]))) if after.sum() > 1 else 0.0,
    }


def _map(fn: Any, tasks: list[Any], workers: int) -> list[Any]:
    if workers <= 1:
        return [fn(t) for t in tasks]
    with ProcessPoolExecutor(workers) as ex:
        return list(ex.map(fn, tasks))


def fault_table(cases: tuple[str, ...] = ("C1", "C2"), motors: tuple[int, ...] = (1, 2, 3),
                modes: tuple[str, ...] = ("none", "known", "detect"), duration: float = 30.0,
                workers: int = 1) -> list[dict[str, Any]]:
    """One row per (case, motor, mode): motor off at 2 s, ``duration`` [s] runs."""
    tasks = [(c, k, m, duration) for c in cases for k in motors for m in modes]
    return _map(_fault_task, tasks, workers)


def _bounded_task(args: tuple[str, float, str, float]) -> dict[str, Any]:
    from clfadapt.run.bounded_region import estimate_region
    from clfadapt.run.scenarios import Scenario, run

    case, B, variant, duration = args
    kw: dict[str, Any] = {"torque_limit": B}
    law = "prop1"
    if variant == "prop1-bounded":
        law = "prop1-bounded"
    elif variant == "prop1 + torque-bound":
        kw["torque_bound"] = B
    sc = Scenario(case=case, plant="manipulator", law=law, duration=duration, **kw)
    res = run(sc)
    x1 = np.linalg.norm(res.x[:, :2], axis=1)
    cmd = res.extras["tau_cmd"]
    row = {"case": case, "B": B, "law": variant, "status": res.status,
           "x1_20_mm": 1e3 * float(x1[min(20000, x1.size - 1)]), "x1_end_mm": 1e3 * float(x1[-1]),
           "peak_cmd": float(np.max(np.abs(cmd))), "peak_tau_j": float(np.max(np.abs(res.tau))),
           "over_B": float(np.mean(np.any(np.abs(cmd) > B, axis=1))),
           "max_w_rise": float(np.max(np.diff(res.W)))}
    if variant == "prop1-bounded":
        reg = estimate_region(sc)
        row.update(c_star=reg.c_star, W0=reg.W0, inside=reg.inside)
    return row


def bounded_table(cases: tuple[str, ...] = ("C1", "C2"), bounds: tuple[float, ...] = (0.2, 0.1),
                  duration: float = 30.0, workers: int = 1) -> list[dict[str, Any]]:
    """One row per (case, B, variant), the default start."""
    variants = ("prop1, motors clamp", "prop1 + torque-bound", "prop1-bounded")
    tasks = [(c, B, v, duration) for c in cases for B in bounds for v in variants]
    return _map(_bounded_task, tasks, workers)


def _healthy_task(args: tuple[int, float]) -> dict[str, Any]:
    from clfadapt.experiments.sweep import Config, draw_params, scenario
    from clfadapt.run.scenarios import run

    seed, duration = args
    cfg = Config(plant="manipulator", duration=duration, x0_radius=0.08)
    sc = scenario(draw_params(seed, cfg), cfg)
    sc.fault_mode = "detect"
    res = run(sc)
    return {"seed": seed, "status": res.status, "alarms": len(res.meta["detections"]),
            "inconsistent": res.meta["detector_inconsistent"],
            "max_ratio": res.meta["detector_max_ratio"]}


def healthy_alarms(n: int = 20, duration: float = 20.0, seed: int = 0,
                   workers: int = 1) -> list[dict[str, Any]]:
    """The detector on n healthy sweep cases (seeds as the sweep draws them)."""
    from clfadapt.experiments.sweep import case_seed

    return _map(_healthy_task, [(case_seed(seed, i), duration) for i in range(n)], workers)


def cond_survey(radii: tuple[float, ...] = (0.0, 0.02, 0.05, 0.08, 0.11), n: int = 72
                ) -> list[dict[str, Any]]:
    """Largest cond of the healthy 2x2 J on circles of these radii [m] around home, per dead
    motor (rows J_i = u_i / (l1_i sin phi_i), the analytic IK; inf where out of reach)."""
    from clfadapt.errors import SingularConfigurationError
    from clfadapt.robots import planar_pm_ik
    from clfadapt.robots.base import cond_2col
    from clfadapt.run.scenarios import make_view

    view = make_view("manipulator")
    home = view.home_position()
    rows = []
    for r in radii:
        worst = {k: 0.0 for k in (1, 2, 3)}
        for th in np.linspace(0.0, 2.0 * np.pi, n, endpoint=False):
            p = home + r * np.array([math.cos(th), math.sin(th)])
            try:
                t, ph = planar_pm_ik(p, view.bases, view.l1, view.l2, view.branch)
            except SingularConfigurationError:
                worst = {k: math.inf for k in worst}
                continue
            u = np.column_stack((np.cos(t + ph), np.sin(t + ph)))
            J = u / (view.l1 * np.sin(ph))[:, None]
            for k in (1, 2, 3):
                Jh = np.delete(J, k - 1, axis=0)
                G = Jh.T @ Jh
                worst[k] = max(worst[k], cond_2col(G[0, 0], G[0, 1], G[1, 1]))
        rows.append({"radius_m": r, **{f"motor{k}_off": worst[k] for k in (1, 2, 3)}})
    return rows
