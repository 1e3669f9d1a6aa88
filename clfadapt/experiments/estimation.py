"""The task-space Kalman filter alone, offline on logged runs: how much closer to the truth
its estimate is than the raw sensor's. ``scripts/estimator_demo.py`` is the command line.

A run of the manipulator with a sensor stage logs the true state ``x`` (N, 4) and what the
controller saw, ``extras["x_meas"]`` (N, 4), and the torque ``tau`` (N, k) and Chat (N, 2, 2)
it used. Offline, :func:`filter_run` replays the run through
:class:`~clfadapt.taskspace.estimator.TaskSpaceKalman`, as the live filter would run: at
sample i it takes the measurement and the model's acceleration over the previous step,

    a_{i-1} = M^-1 (J^T tau_{i-1} - bias - J^T f_nom(J X2_hat) - Chat_{i-1} X2_hat)

with M, J, bias of the engine at the true state of sample i-1 (what the loop hands the
controller), f_nom the controller's nominal friction, X2_hat the filter's estimate at i-1
(causal: no truth enters a). The unmodelled rest, -C X2 + delta X2 and the friction
mismatch, is the filter's d. With ``model=False`` a = 0 (everything is d).

The controller in these runs still sees the raw measurement (the estimator is not in the
loop), so the run is today's; only the estimate is new.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

__all__ = ["EstimationRow", "estimation_table", "filter_run", "format_table", "model_accel"]


class EstimationRow(NamedTuple):
    """RMS error of one quantity, per component, over the window.

    Attributes:
        sensor: what was measured (a label).
        quantity: "X1 [m]" or "X2 [m/s]".
        raw: RMS of the raw sensor's error.
        model: RMS of the filter's error with the model's acceleration.
        no_model: RMS of the filter's error with a = 0.
        stated: the filter's stated posterior std (``std()``).
    """

    sensor: str
    quantity: str
    raw: float
    model: float
    no_model: float
    stated: float


def model_accel(view: Any, x: np.ndarray, i: int, tau: np.ndarray, chat: np.ndarray,
                x2: tuple[float, float], friction: Any) -> tuple[float, float]:
    """The controller model's acceleration [m/s^2] for the torque ``tau`` (k,) at the true
    state ``x[i]`` (engine M, J, bias) with Chat (2, 2) and the velocity ``x2`` it believes."""
    view.set_task_state(view.target + x[i, :2], x[i, 2:])
    st = view.state()
    v = np.asarray(x2, dtype=float)
    f = st.J.T @ tau - st.bias - chat @ v
    if friction is not None:
        f = f - st.J.T @ friction.torque(st.J @ v)
    a = np.linalg.solve(st.M, f)
    return float(a[0]), float(a[1])


def filter_run(res: Any, view: Any, kf: Any, friction: Any = None, *,
               model: bool = True) -> np.ndarray:
    """The filter's estimate (N, 4) over the logged run ``res`` (module docstring)."""
    x, xm = np.asarray(res.x), np.asarray(res.extras["x_meas"])
    tau, chat = np.asarray(res.tau), np.asarray(res.c_hat)
    kf.reset()
    out = np.empty_like(xm)
    ax = ay = 0.0
    for i, (z1x, z1y, z2x, z2y) in enumerate(xm.tolist()):
        est = kf.step(z1x, z1y, z2x, z2y, ax, ay)
        out[i] = est
        if model:
            ax, ay = model_accel(view, x, i, tau[i], chat[i], est[2:], friction)
    return out


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(e))))


def estimation_table(duration: float = 10.0, seed: int = 1, warmup: float = 0.5,
                     ) -> list[EstimationRow]:
    """The manipulator (C1, default start) with ``--noise 1e-5,1e-3`` and with
    ``--encoder 65536``: RMS errors of the raw sensor and of the filter (with the model's
    acceleration and with a = 0) over [warmup, duration] s, per component of X1 and X2."""
    from clfadapt.run.scenarios import Scenario, friction_model, prepare_view, run
    from clfadapt.taskspace.estimator import TaskSpaceKalman

    rows: list[EstimationRow] = []
    for label, kw, vel in (("noise 1e-5 m, 1e-3 m/s", {"noise": (1e-5, 1e-3)}, True),
                           ("encoder 65536 CPR", {"encoder": 65536}, False)):
        sc = Scenario(plant="manipulator", duration=duration, seed=seed, **kw)
        res = run(sc)
        if not res.completed:
            raise RuntimeError(f"{label}: the run stopped: {res.message}")
        view = prepare_view(sc)
        kf = TaskSpaceKalman(sc.dt, res.meta["noise_level"], velocity_measured=vel)
        with_model = filter_run(res, view, kf, friction_model(sc, view))
        without = filter_run(res, view, kf, model=False)
        keep = np.asarray(res.t) >= warmup
        x = np.asarray(res.x)[keep]
        raw = np.asarray(res.extras["x_meas"])[keep] - x
        em, e0 = with_model[keep] - x, without[keep] - x
        s = kf.std()
        for name, cols, std in (("X1 [m]", slice(0, 2), s[0]), ("X2 [m/s]", slice(2, 4), s[1])):
            rows.append(EstimationRow(label, name, _rms(raw[:, cols]), _rms(em[:, cols]),
                                      _rms(e0[:, cols]), std))
    return rows


def format_table(rows: list[EstimationRow]) -> str:
    """A small plain-text table of :func:`estimation_table`'s rows."""
    head = (f"{'sensor':<24}{'quantity':<10}{'raw RMS':>11}{'KF (model a)':>14}"
            f"{'KF (a = 0)':>12}{'KF stated':>11}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r.sensor:<24}{r.quantity:<10}{r.raw:>11.3g}{r.model:>14.3g}"
                     f"{r.no_model:>12.3g}{r.stated:>11.3g}")
    return "\n".join(lines)
