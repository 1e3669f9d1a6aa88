"""Figures of a run that the full-state 2% band does not show: how much the torque chatters,
when the position settles, and how large Chat grew.

- **Torque total variation per second** [N m / s]:
  TV = sum_i sum_j |tau_j(t_{i+1}) - tau_j(t_i)| / (t_N - t_0), the summed absolute change of
  every motor's torque per second of sim time. A smooth law spends TV of the order of its peak
  torque over the settling time; a chattering one adds about 2 |amplitude| per sample period
  and per motor (at 1 ms, a 0.01 N m limit cycle is 20 N m / s per motor).
- **2% settling on the position** (``settle_position_2pct_s``): first time after which
  |X1| < 2% |X1(0)| for good. The summary reports it beside the full-state 2% time, which
  keeps its old definition for comparability. On the manipulator the full state mixes m and
  m/s, and a velocity limit cycle of 3e-4 m/s at rest crosses a band of 2% |x(0)| = 3.1e-4 while
  the position error is 1e-6 of it; the position band does not see the velocity at all. nan
  when X1(0) = 0 (no band to define) or never.
- **largest ||Chat||_F**: the Frobenius norm's maximum over the run (the projection guard's
  bound is on it).
"""

from __future__ import annotations

import numpy as np

from clfadapt.io.metrics import figures_of
from clfadapt.io.result import SimulationResult, settling_time

__all__ = ["largest_chat_norm", "settle_position_2pct", "torque_tv_per_s"]


def torque_tv_per_s(res: SimulationResult) -> float:
    """Total variation of tau per second of sim time [N m / s] (nan for < 2 samples), over
    every sample of the run (:func:`clfadapt.io.metrics.figures_of`)."""
    return figures_of(res).torque_tv


def settle_position_2pct(res: SimulationResult, fraction: float = 0.02) -> float:
    """First time [s] after which |X1| < fraction |X1(0)| for good; nan if never or X1(0) = 0.
    The 2% band is the run's own figure (every sample); another fraction reads the arrays."""
    if fraction == 0.02:
        return figures_of(res).settle_x1_s
    if res.t.size == 0:
        return float("nan")
    norm = np.linalg.norm(res.x[:, :2], axis=1)
    if norm[0] == 0.0:
        return float("nan")
    return settling_time(res.t, norm, fraction)


def largest_chat_norm(res: SimulationResult) -> float:
    """max over the run of ||Chat||_F (every sample)."""
    return figures_of(res).max_chat_fro
