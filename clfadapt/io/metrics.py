"""The figures of a run, accumulated chunk by chunk over every sample: one place computes each
number the summary prints, whether the run is kept in memory, streamed, or logged every N-th
sample.

Two accumulators read the loop's flat table rows (``t | x (4) | c_hat (4) | tau (k) | V | W |
a | beta | saturated``, :class:`clfadapt.sim.buffers.Buffers`):

- :class:`RunningMetrics` -> :class:`~clfadapt.io.result.Metrics` (full-state 2% settling,
  IAE, effort, peak torque, final norm, largest rise of W, saturated share);
- :class:`RunningFigures` -> :class:`Figures` (the rows the full-state metrics do not have):

  - ``settle_x1_s``: first time after which |X1| < 2% |X1(0)| for good [s] (nan when
    X1(0) = 0, or never, or only at the last sample);
  - ``torque_tv``: total variation of tau per second, sum_i sum_j |tau_j(t_{i+1}) -
    tau_j(t_i)| / (t_N - t_0) [N m / s] (nan below two samples);
  - ``max_chat_fro``: max over the run of ||Chat||_F;
  - ``rms_x1``, ``max_x1``: RMS and max of |X1| over the window ``T0 <= t <= T1``
    (:attr:`FigureSpec.window`; default the second half of the planned duration) [m];
  - ``peak_x1_after``, ``resettle_s``: the largest |X1| from the first fault's time T on, and
    from when on (in s after T) |X1| stays below 2% |X1(0)| (nan: never, or no fault);
  - ``x1_final``: |X1| at the last sample;
  - ``peak_tau_motor``: max over the run and the motors of |tau_j| [N m] (the figure to hold
    against a per-motor limit; :attr:`~clfadapt.io.result.Metrics.peak_tau` is the largest
    Euclidean norm |tau|).

The loop feeds both at the same chunk boundaries in every mode (:meth:`Buffers.commit`), so a
streamed run and a kept one print the same digits. A result that holds all its samples and no
precomputed figures (an npz loaded back, a batched sweep) gets them from :func:`figures_of`,
which feeds its arrays as one chunk.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from clfadapt.io.result import Metrics

__all__ = ["FigureSpec", "Figures", "RunningFigures", "RunningMetrics", "figures_of",
           "spec_from_meta"]

_NAN = float("nan")


class FigureSpec(NamedTuple):
    """What the figures need to know before the run starts."""

    window: tuple[float, float]  # [s] T0 <= t <= T1 of the RMS / max of |X1|
    fault_time: float = _NAN  # [s] the first fault's time; nan without faults


class Figures(NamedTuple):
    """The figures of the module docstring (nan where they do not apply)."""

    settle_x1_s: float  # [s]
    torque_tv: float  # [N m / s]
    max_chat_fro: float  # [N s / m]
    rms_x1: float  # [m] over the window
    max_x1: float  # [m] over the window
    peak_x1_after: float  # [m] from the first fault on
    resettle_s: float  # [s after the first fault]
    x1_final: float  # [m]
    window: tuple[float, float]  # [s] the window of rms_x1 and max_x1
    peak_tau_motor: float = _NAN  # [N m] max over t and j of |tau_j|; nan without a sample


def spec_from_meta(meta: dict[str, Any], duration: float | None = None) -> FigureSpec:
    """The spec of a run from its settings: ``meta["rms_window"]`` (T0, T1) or the second half
    of ``duration`` (default ``meta["duration"]``), and the first of ``meta["faults"]``."""
    dur = float(meta.get("duration", _NAN) if duration is None else duration)
    win = meta.get("rms_window")
    window = (0.5 * dur, dur) if win is None else (float(win[0]), float(win[1]))
    fault_time = _NAN
    specs = meta.get("faults") or []
    if specs:
        from clfadapt.sim.faults import parse_fault

        fault_time = min(parse_fault(s, 99).t for s in specs)
    return FigureSpec(window, fault_time)


class _LastAbove:
    """Where a series was last at or above its band, over chunks: the settling rule of
    :func:`clfadapt.io.result.settling_time` (the time of the sample after the last one above
    the band; nan if that is the last or the one before it)."""

    def __init__(self) -> None:
        self.n = 0
        self.last: int | None = None  # global index of the last sample above
        self.t_after = _NAN
        self._pending = False

    def add(self, t: np.ndarray, above: np.ndarray) -> None:
        if self._pending and len(t):
            self.t_after, self._pending = float(t[0]), False
        idx = np.flatnonzero(above)
        if idx.size:
            j = int(idx[-1])
            self.last = self.n + j
            if j + 1 < len(t):
                self.t_after = float(t[j + 1])
            else:
                self._pending = True
        self.n += len(t)

    def settle(self, t0: float) -> float:
        """The settling time; ``t0`` when nothing was above the band."""
        if self.last is None:
            return t0
        return _NAN if self.last >= self.n - 2 else self.t_after


class RunningMetrics:
    """:meth:`SimulationResult.metrics` accumulated chunk by chunk over table rows (every
    sample, whatever is kept). Equal to the metrics of the whole run up to the rounding of the
    sums (the integrals are summed per chunk)."""

    def __init__(self, k: int) -> None:
        self.k = k
        self.n = 0
        self.t0 = self.norm0 = _NAN
        self._band = _LastAbove()
        self.iae = self.effort = 0.0
        self.peak = float("-inf")
        self.rise: float | None = None
        self.sat = 0
        self.final = _NAN
        self._prev: tuple[float, float, float, float] | None = None  # t, |x|, |tau|^2, W

    def add(self, rows: np.ndarray) -> None:
        if len(rows) == 0:
            return
        k = self.k
        t = rows[:, 0]
        norm = np.linalg.norm(rows[:, 1:5], axis=1)
        tau_norm = np.linalg.norm(rows[:, 9:9 + k], axis=1)
        W = rows[:, 10 + k]
        if self.n == 0:
            self.t0, self.norm0 = float(t[0]), float(norm[0])
        self._band.add(t, norm >= 0.02 * self.norm0)
        tt, nn, ee, ww = t, norm, tau_norm**2, W
        if self._prev is not None:
            p = self._prev
            tt, nn = np.r_[p[0], t], np.r_[p[1], norm]
            ee, ww = np.r_[p[2], tau_norm**2], np.r_[p[3], W]
        if len(tt) > 1:
            self.iae += float(np.trapezoid(nn, tt))
            self.effort += float(np.trapezoid(ee, tt))
            d = float(np.max(np.diff(ww)))
            self.rise = d if self.rise is None else float(np.max([self.rise, d]))
        self.peak = float(np.max([self.peak, float(np.max(tau_norm))]))
        self.sat += int(np.count_nonzero(rows[:, 13 + k]))
        self.final = float(norm[-1])
        self.n += len(rows)
        self._prev = (float(t[-1]), float(norm[-1]), float(tau_norm[-1] ** 2), float(W[-1]))

    def metrics(self) -> Metrics:
        if self.n == 0:
            return Metrics(_NAN, _NAN, _NAN, _NAN, _NAN, _NAN, _NAN)
        settle = self.t0 if self.norm0 == 0.0 else self._band.settle(self.t0)
        return Metrics(settle_2pct_s=settle, iae=self.iae, effort=self.effort,
                       peak_tau=self.peak, final_norm=self.final,
                       max_w_rise=self.rise if self.rise is not None else 0.0,
                       saturated_fraction=self.sat / self.n)


class RunningFigures:
    """:class:`Figures` accumulated chunk by chunk over table rows (every sample)."""

    def __init__(self, k: int, spec: FigureSpec) -> None:
        self.k = k
        self.spec = spec
        self.n = 0
        self.t0 = self.t_last = _NAN
        self.x1_0 = _NAN
        self._band = _LastAbove()  # |X1| >= 2% |X1(0)|
        self._after = _LastAbove()  # the same, from the fault on
        self.n_after = 0
        self.tv = 0.0
        self.chat = _NAN
        self.sq = 0.0
        self.count = 0
        self.wmax = _NAN
        self.peak_after = _NAN
        self.final = _NAN
        self.tau_max = _NAN
        self._tau_prev: np.ndarray | None = None

    def add(self, rows: np.ndarray) -> None:
        if len(rows) == 0:
            return
        k = self.k
        t = rows[:, 0]
        x1 = np.hypot(rows[:, 1], rows[:, 2])
        if self.n == 0:
            self.t0, self.x1_0 = float(t[0]), float(x1[0])
        band = 0.02 * self.x1_0
        self._band.add(t, x1 >= band)
        T = self.spec.fault_time
        if T == T:  # a fault
            after = t >= T
            if np.any(after):
                ta, xa = t[after], x1[after]
                self._after.add(ta, xa >= band)
                self.n_after += int(ta.size)
                self.peak_after = _nanmax(self.peak_after, float(np.max(xa)))
        tau = rows[:, 9:9 + k]
        if k:
            self.tau_max = _nanmax(self.tau_max, float(np.max(np.abs(tau))))
        if self._tau_prev is not None:
            tau = np.vstack((self._tau_prev, tau))
        if len(tau) > 1:
            self.tv += float(np.sum(np.abs(np.diff(tau, axis=0))))
        self._tau_prev = rows[-1, 9:9 + k].copy()
        self.chat = _nanmax(self.chat, float(np.max(np.linalg.norm(rows[:, 5:9], axis=1))))
        T0, T1 = self.spec.window
        inw = (t >= T0) & (t <= T1)
        if np.any(inw):
            e = x1[inw]
            self.sq += float(np.dot(e, e))
            self.count += int(e.size)
            self.wmax = _nanmax(self.wmax, float(np.max(e)))
        self.final = float(x1[-1])
        self.t_last = float(t[-1])
        self.n += len(rows)

    def figures(self) -> Figures:
        span = self.t_last - self.t0
        tv = self.tv / span if self.n >= 2 and span > 0 else _NAN
        settle = _NAN if (self.n == 0 or self.x1_0 == 0.0) else self._band.settle(self.t0)
        resettle = _NAN
        T = self.spec.fault_time
        if T == T and self.n_after:
            if self._after.last is None:
                resettle = 0.0
            elif self._after.last < self.n_after - 2:
                resettle = self._after.t_after - T
        rms = math.sqrt(self.sq / self.count) if self.count else _NAN
        return Figures(settle_x1_s=settle, torque_tv=tv, max_chat_fro=self.chat, rms_x1=rms,
                       max_x1=self.wmax if self.count else _NAN,
                       peak_x1_after=self.peak_after, resettle_s=resettle,
                       x1_final=self.final, window=self.spec.window,
                       peak_tau_motor=self.tau_max)


def _nanmax(a: float, b: float) -> float:
    return b if a != a or b > a else a


def figures_of(res: Any) -> Figures:
    """The run's figures: those the loop accumulated (``res.figures``), or, for a result that
    holds all its samples without them, its arrays fed as one chunk."""
    got = getattr(res, "figures", None)
    if got is not None:
        return got
    k = res.tau.shape[1] if res.tau.ndim == 2 else 0
    n = res.t.size
    rows = np.zeros((n, 14 + k))
    if n:
        rows[:, 0] = res.t
        rows[:, 1:5] = res.x
        rows[:, 5:9] = res.c_hat.reshape(n, 4)
        rows[:, 9:9 + k] = res.tau
    acc = RunningFigures(k, spec_from_meta(res.meta, _duration(res)))
    acc.add(rows)
    return acc.figures()


def _duration(res: Any) -> float:
    d = res.meta.get("duration")
    if d is not None:
        return float(d)
    return float(res.t[-1]) if res.t.size else _NAN
