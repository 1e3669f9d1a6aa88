"""Time scaling of a reference path while the torque cannot follow it (``--governor``).

A path that the torque left after a fault cannot follow is clipped on most samples: the arm
falls behind x_d(t), the error grows and the adaptation has nothing true to learn from
(issue 24: C2 on the circle, motor 2 off at 5 s, a 0.5 N m limit: 48 mm off the path). The
governor keeps the *path* and changes its *timing*: the reference stage gives

    x_d = p(s),  xdot_d = p'(s) r,  xddot_d = p''(s) r^2 + p'(s) r',  s' = r,

where p is the given trajectory (:class:`~clfadapt.sim.references.Trajectory`: its own
``full(s)`` gives p, p', p''), s the path time [s] and r = s' its rate. Slowing to r scales
the inertial part of the demanded force by r^2 and the damping part (C xdot) by r, while the
geometric path stays the one given. The rate follows the clipping of the actuators:

- c, the share of clipped commands, is an exponential mean of the actuator stage's flag
  (some motor asked beyond the limit) over :data:`GOV_TAU_C`;
- the rate integrates the distance of that share from a target share:
  r' = :data:`GOV_GAIN` (:data:`GOV_C_TARGET` - c), so the path runs at the speed where the
  limit is met on all but that share of the samples; where the path is harder (a phase of
  the circle that needs more torque) it runs slower, where it is easier faster;
- r stays in [:data:`GOV_R_MIN`, min(:data:`GOV_R_MAX`, 1 + sqrt(2 a (t - s)))] with a =
  :data:`GOV_CATCH_DECEL`: above 1 only while behind, so it catches the lag t - s up in
  finite time and then runs at the given speed (s never passes t; it is clamped to it). r
  is continuous and r' bounded by GOV_GAIN, so the feedforward acceleration p'(s) r' has no
  impulse (it may step where the rate reaches a bound).

Without clipping the governor is the identity: s = t, r = 1, r' = 0 bit for bit (a run that
never clips is the ungoverned run; tested).

What still holds of Theorem 1: the governed x_d is a C^1 path with bounded xddot_d, the
tracking law's error system is the same (its feedforward takes xddot_d as it comes), so W'
<= 0 holds wherever the command is not clipped, exactly as without the governor; the
governor only changes how often it is clipped. It needs the actuator stage's limit (the
flag). Its rows follow the run, so the compiled step cannot evaluate them a chunk ahead as
it does a given path's: its kernel evaluates them itself, the same arithmetic
(:mod:`clfadapt.sim.governor_compiled`, bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.sim.references import State6, Trajectory

__all__ = ["GOV_CATCH_DECEL", "GOV_C_TARGET", "GOV_GAIN", "GOV_LAG_EVENT", "GOV_R_MAX",
           "GOV_R_MIN", "GOV_TAU_C", "TimeScaled",
           "TimeScaledND"]

GOV_TAU_C: float = 0.05
"""[s] the time constant of the clipped share c (a twentieth of the 1-s windows of
:func:`~clfadapt.sim.faults.infeasible_spans`: the governor acts long before a window is
lost). Measured with the gain below and a target share of 0.1 (the issue case, see
:data:`GOV_GAIN`; RMS |X1| over 6-20 s): 0.2 s 0.80 mm, 0.1 s 0.63 mm, 0.05 s 0.52 mm."""
GOV_C_TARGET: float = 0.05
"""The clipped share the rate settles at (a sixth of the infeasibility threshold
:data:`~clfadapt.sim.faults.INFEASIBLE_SHARE`). Measured (the issue case, gain 6, tau_c
0.05 s; RMS / max |X1| over 6-20 s, the lag behind the given timing at 20 s): 0.1: 0.52 /
0.85 mm, 5.4 s; 0.05: 0.44 / 0.76 mm, 5.9 s; 0.03: 0.39 / 0.69 mm, 6.3 s: a smaller share
buys accuracy with time."""
GOV_GAIN: float = 6.0
"""[1/s per unit share] the rate's integral gain: r' = GOV_GAIN (GOV_C_TARGET - c), so a
fully clipped command slows the path at 5.7 /s. Measured on the issue's case (C2 on
``circle:0.03,0.5``, the whole robot, motor 2 off at 5 s, a 0.5 N m limit; RMS / max |X1|
over 6-20 s, target share 0.1, tau_c 0.2 s): gain 1: 5.9 / 14 mm, 3: 2.2 / 3.9 mm, 6: 0.80
/ 1.46 mm, 10: 1.17 / 2.5 mm (the rate starts to swing with the path's phase); without the
governor 27.5 mm RMS."""
GOV_LAG_EVENT: float = 0.01
"""[s] the path counts as slowed (an event) once it is this far behind its given timing, and
back on it (an event) once within a tenth of that again (no event for a passing dip)."""
GOV_R_MIN: float = 0.2
"""[-] the slowest rate: a fifth of the given speed (a 0.5 Hz circle at 0.1 Hz)."""
GOV_R_MAX: float = 1.5
"""[-] the fastest rate while catching up."""
GOV_CATCH_DECEL: float = 0.25
"""[1/s] while behind by the lag L = t - s [s], the rate may reach 1 + sqrt(2 a L) (at most
GOV_R_MAX): on that ceiling L' = -sqrt(2 a L), so the lag closes in the finite time
sqrt(2 L / a) while the rate comes down to 1 at the constant rate a (no jump at the end;
a proportional rule, 1 + L / T, would close it only exponentially). From a lag of 1 s: about
3 s."""


class _Timing:
    """The path time s, its rate r = s' and the clipped share c (module docstring), one step
    of ``dt`` per sample; ``clipped()`` says whether the previous sample's command asked
    some actuator beyond its limit. Shared by :class:`TimeScaled` (the planar loops) and
    :class:`TimeScaledND` (the arm loop)."""

    def __init__(self, clipped: Callable[[], bool], dt: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigurationError(f"the governor needs a positive dt, got {dt}")
        self._clipped = clipped
        self.dt = float(dt)
        self.reset()

    def reset(self) -> None:
        """Back to s = 0, r = 1 (the start of a run)."""
        self._i = 0
        self.s, self.r, self.rdot, self.c = 0.0, 1.0, 0.0, 0.0
        self._slowed = False
        self.events: list[tuple[float, str, int, str]] = []
        self.history: list[tuple[float, float]] = [(0.0, 1.0)]

    def _to(self, t: float) -> int:
        """Advance to the sample of time t (a call at t = 0 starts a run); its index."""
        i = round(t / self.dt)
        if i == 0:
            self.reset()
        while self._i < i:
            self._advance()
        return i

    def _advance(self) -> None:
        """One step of dt: the clipped share, the rate's integral law, then r and s."""
        dt = self.dt
        self._i += 1
        t = self._i * dt
        over = 1.0 if self._clipped() else 0.0
        self.c += (dt / GOV_TAU_C) * (over - self.c)
        lag = (self._i - 1) * dt - self.s  # behind the given timing at the step's start
        ceiling = (1.0 if lag <= 0.0 else
                   min(GOV_R_MAX, 1.0 + math.sqrt(2.0 * GOV_CATCH_DECEL * lag)))
        r0 = self.r
        r = r0 + dt * GOV_GAIN * (GOV_C_TARGET - self.c)
        r = GOV_R_MIN if r < GOV_R_MIN else (ceiling if r > ceiling else r)
        if r == 1.0 and r0 == 1.0 and lag == 0.0:
            s = t  # on the given timing: s is the grid's t itself, bit for bit
        else:
            s = self.s + 0.5 * dt * (r0 + r)  # the trapezoid: s' = r to second order
            if s > t:  # never ahead of the given timing
                s = t
        self.s, self.r, self.rdot = s, r, (r - r0) / dt
        if not self._slowed and t - s > GOV_LAG_EVENT:
            self._slowed = True
            self.events.append((t, "governor", 0, (
                f"time scaling: the path slowed to {r:.2f} of its speed, "
                f"{1e3 * GOV_LAG_EVENT:g} ms behind its timing (the command clipped on "
                f"{100 * self.c:.0f}% of the last {GOV_TAU_C:g} s)")))
        elif self._slowed and t - s < 0.1 * GOV_LAG_EVENT:
            self._slowed = False
            self.events.append((t, "governor", 0, "time scaling: back on the given timing "
                                f"(within {100 * GOV_LAG_EVENT:g} ms)"))
        self.history.append((s, r))

    def summary(self) -> dict[str, Any]:
        """The slowest rate and when, the lag t - s at the end [s] and its largest [s]."""
        h = np.asarray(self.history)
        t = np.arange(h.shape[0]) * self.dt
        lag = t - h[:, 0]
        j = int(np.argmin(h[:, 1]))
        return {"r_min": float(h[j, 1]), "r_min_t": float(t[j]), "lag_end_s": float(lag[-1]),
                "lag_max_s": float(lag.max()), "slowed": bool(self.events)}


class TimeScaled(_Timing, Trajectory):
    """The path ``base`` with the timing of the module docstring; ``clipped()`` says whether
    the command of the previous sample asked some motor beyond the limit.

    The loop calls :meth:`full` once per sample, in order, at t = i dt; the state (s, r, c)
    advances one step of ``dt`` per sample (a call at t = 0 starts a run). ``log`` (n, 4),
    when bound (:meth:`bind_log`), receives each sample's x_d, xdot_d, and :attr:`history`
    keeps (s, r) per sample for the summary.

    Attributes:
        base: the given trajectory p.
        events: (t [s], kind, 0, message) where the path starts to slow and where it has
            caught up again.
    """

    def __init__(self, base: Trajectory, clipped: Callable[[], bool], dt: float) -> None:
        self.base = base
        self._log: np.ndarray | None = None
        _Timing.__init__(self, clipped, dt)

    @property
    def spec(self) -> str:  # type: ignore[override]
        return self.base.spec

    def bind_log(self, log: np.ndarray | None) -> None:
        """Write each sample's (x_d, xdot_d) into row i of ``log`` (n, 4)."""
        self._log = log

    def full(self, t: float) -> State6:
        i = self._to(t)
        x, y, vx, vy, ax, ay = self.base.full(self.s)
        r, rd = self.r, self.rdot
        if r != 1.0 or rd != 0.0:  # the identity while free: the same floats as the base
            r2 = r * r
            ax, ay = ax * r2 + vx * rd, ay * r2 + vy * rd
            vx, vy = vx * r, vy * r
        log = self._log
        if log is not None and i < log.shape[0]:
            log[i, 0], log[i, 1], log[i, 2], log[i, 3] = x, y, vx, vy
        return x, y, vx, vy, ax, ay

    def sample(self, t: np.ndarray) -> np.ndarray:
        """The given path's samples (its timing): where the governed path can go, for the
        workspace check (s <= t, so the governed path covers a part of it)."""
        return self.base.sample(t)


class TimeScaledND(_Timing):
    """The arm loop's form (:mod:`clfadapt.sim.arm_loop`): ``base(t) -> (x_d, xdot_d,
    xddot_d)`` (m,) each, called once per sample in order, governed like :class:`TimeScaled`
    (the same numbers for the same flags)."""

    def __init__(self, base: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]],
                 clipped: Callable[[], bool], dt: float) -> None:
        self.base = base
        _Timing.__init__(self, clipped, dt)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self._to(t)
        x, v, a = self.base(self.s)
        r, rd = self.r, self.rdot
        if r != 1.0 or rd != 0.0:
            a = a * (r * r) + v * rd
            v = v * r
        return x, v, a
