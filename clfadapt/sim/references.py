"""Reference trajectories x_d(t) for tracking: ``circle:R,F``, ``lissajous:AX,AY,FX,FY`` and
``minjerk:DX,DY,T`` (``point``, the default, is regulation: no reference at all).

Every trajectory starts at the view's target (home) at rest with zero acceleration, so a run
from ``--x0 0,0,0,0`` starts exactly on it, and its acceleration is continuous:

- ``circle:R,F``: radius R [m; paper units on the ode and mujoco plants], frequency F [Hz].
  The centre is home - (R, 0), so the circle passes through home, counter-clockwise:
  x_d = R (cos th - 1, sin th). The phase speed is ramped in over the first period T = 1/F,
  th' = 2 pi F s(t/T), with the quintic smoothstep s (below); after T, th' = 2 pi F.
- ``lissajous:AX,AY,FX,FY``: x_d = (AX sin th_x, AY sin th_y), each phase ramped in over its
  own first period like the circle's.
- ``minjerk:DX,DY,T``: the minimum-jerk move from home to home + (DX, DY) in T [s],
  x_d = D s(t/T), then hold.

The smoothstep s(u) = 10u^3 - 15u^4 + 6u^5 has s(0) = 0, s(1) = 1 and s' = s'' = 0 at both
ends (it is also the minimum-jerk profile). Ramping th' with it makes th'' = 2 pi F s'(u) / T
continuous, so x_d, xdot_d and xddot_d are continuous in t, and xdot_d(0) = xddot_d(0) = 0.
The phase is th = 2 pi Phi(t/T) with Phi(u) = int_0^u s = 5/2 u^4 - 3 u^5 + u^6 for u < 1 and
Phi(u) = u - 1/2 after (Phi(1) = 1/2: the ramp covers half a turn).

Each trajectory is a :class:`~clfadapt.sim.stages.Reference` (``at(t)``: x_d, xdot_d) with
``full(t)``, which adds xddot_d, on Python floats for the hot loops, and :meth:`sample` on
arrays (the same formulas) for logs and the workspace check :func:`check_path`.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.sim.stages import Reference

__all__ = ["REFERENCE_COND_MAX", "REFERENCE_SPECS", "SCREEN_MARGIN", "Circle", "Lissajous",
           "MinJerk", "Trajectory", "check_path", "parse_reference"]

State6 = tuple[float, float, float, float, float, float]

REFERENCE_SPECS = "point, circle:R,F, lissajous:AX,AY,FX,FY or minjerk:DX,DY,T"

REFERENCE_COND_MAX = 5.0
"""Largest cond(J) [-] a reference path may reach on a robot that reports it (``cond_path``
or ``cond_at`` on its view): half the run-stopping ``DEFAULT_COND_MAX`` of 10, so the tracking
error and the initial error have room before the run would stop. On models/planar_pm cond is
<= 2 within 11 cm of home and <= 5 on 97.5% of the workspace."""

TWO_PI = 2.0 * math.pi

SCREEN_MARGIN = 1e-6
"""How far below ``cond_max`` (relative) a screened cond (``cond_screen``) must be for
:func:`check_path` to take it without the exact ``cond_path``: a million times the screen's
largest measured disagreement (6e-12 relative)."""


def _s(u: float) -> tuple[float, float, float]:
    """Quintic smoothstep on [0, 1] (clamped): (s, s', s'') at u."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    u2 = u * u
    return (u2 * u * (10.0 + u * (-15.0 + 6.0 * u)), 30.0 * u2 * (1.0 - u) * (1.0 - u),
            u * (60.0 + u * (-180.0 + 120.0 * u)))


def _s_arr(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_s` on an array."""
    u = np.clip(u, 0.0, 1.0)
    u2 = u * u
    return (u2 * u * (10.0 + u * (-15.0 + 6.0 * u)), 30.0 * u2 * (1.0 - u) * (1.0 - u),
            u * (60.0 + u * (-180.0 + 120.0 * u)))


def _phase(t: float, f: float) -> tuple[float, float, float]:
    """Ramped phase at t [s] for frequency f [Hz]: (th [rad], th' [rad/s], th'' [rad/s^2])."""
    u = t * f
    if u >= 1.0:
        return TWO_PI * (u - 0.5), TWO_PI * f, 0.0
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    u2 = u * u
    phi = u2 * u2 * (2.5 + u * (-3.0 + u))
    s0 = u2 * u * (10.0 + u * (-15.0 + 6.0 * u))
    s1 = 30.0 * u2 * (1.0 - u) * (1.0 - u)
    return TWO_PI * phi, TWO_PI * f * s0, TWO_PI * f * f * s1


def _phase_arr(t: np.ndarray, f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_phase` on an array of times."""
    u = np.asarray(t, dtype=float) * f
    uc = np.clip(u, 0.0, 1.0)
    u2 = uc * uc
    phi = np.where(u >= 1.0, u - 0.5, u2 * u2 * (2.5 + uc * (-3.0 + uc)))
    s0, s1, _ = _s_arr(uc)
    return TWO_PI * phi, TWO_PI * f * s0, TWO_PI * f * f * s1


class Trajectory(Reference):
    """A reference with its acceleration: what a tracking controller needs.

    Positions are relative to the view's target (home) [m, or paper units], velocities
    [m/s], accelerations [m/s^2].
    """

    #: the SPEC it was parsed from (``circle:0.03,0.5``)
    spec: str

    @abstractmethod
    def full(self, t: float) -> State6:
        """(x_d (2), xdot_d (2), xddot_d (2)) at sim time t [s], on Python floats."""

    @abstractmethod
    def sample(self, t: np.ndarray) -> np.ndarray:
        """The same as :meth:`full` at each of the times t  # (n,) -> (n, 6)."""

    def at(self, t: float) -> tuple[float, float, float, float]:
        x, y, vx, vy, _, _ = self.full(t)
        return x, y, vx, vy


@dataclass(frozen=True)
class Circle(Trajectory):
    """x_d = R (cos th - 1, sin th), th ramped in over the first period (module docstring).

    Attributes:
        R: radius [m, or paper units] (> 0).
        F: frequency [Hz] (> 0).
    """

    R: float
    F: float

    @property
    def spec(self) -> str:  # type: ignore[override]
        return f"circle:{self.R:g},{self.F:g}"

    def full(self, t: float) -> State6:
        th, w, al = _phase(t, self.F)
        c, s = math.cos(th), math.sin(th)
        R = self.R
        w2 = w * w
        return (R * (c - 1.0), R * s, -R * s * w, R * c * w,
                -R * (c * w2 + s * al), R * (c * al - s * w2))

    def sample(self, t: np.ndarray) -> np.ndarray:
        th, w, al = _phase_arr(t, self.F)
        c, s = np.cos(th), np.sin(th)
        R = self.R
        w2 = w * w
        return np.column_stack((R * (c - 1.0), R * s, -R * s * w, R * c * w,
                                -R * (c * w2 + s * al), R * (c * al - s * w2)))


@dataclass(frozen=True)
class Lissajous(Trajectory):
    """x_d = (AX sin th_x, AY sin th_y), each phase ramped in over its own first period.

    Attributes:
        AX, AY: amplitudes [m, or paper units] (> 0).
        FX, FY: frequencies [Hz] (> 0).
    """

    AX: float
    AY: float
    FX: float
    FY: float

    @property
    def spec(self) -> str:  # type: ignore[override]
        return f"lissajous:{self.AX:g},{self.AY:g},{self.FX:g},{self.FY:g}"

    def full(self, t: float) -> State6:
        tx, wx, ax = _phase(t, self.FX)
        ty, wy, ay = _phase(t, self.FY)
        cx, sx, cy, sy = math.cos(tx), math.sin(tx), math.cos(ty), math.sin(ty)
        A, B = self.AX, self.AY
        return (A * sx, B * sy, A * cx * wx, B * cy * wy,
                A * (cx * ax - sx * wx * wx), B * (cy * ay - sy * wy * wy))

    def sample(self, t: np.ndarray) -> np.ndarray:
        tx, wx, ax = _phase_arr(t, self.FX)
        ty, wy, ay = _phase_arr(t, self.FY)
        cx, sx, cy, sy = np.cos(tx), np.sin(tx), np.cos(ty), np.sin(ty)
        A, B = self.AX, self.AY
        return np.column_stack((A * sx, B * sy, A * cx * wx, B * cy * wy,
                                A * (cx * ax - sx * wx * wx), B * (cy * ay - sy * wy * wy)))


@dataclass(frozen=True)
class MinJerk(Trajectory):
    """The minimum-jerk move x_d = D s(t/T) from home to home + D in T seconds, then hold.

    Attributes:
        DX, DY: the move D [m, or paper units].
        T: its duration [s] (> 0).
    """

    DX: float
    DY: float
    T: float

    @property
    def spec(self) -> str:  # type: ignore[override]
        return f"minjerk:{self.DX:g},{self.DY:g},{self.T:g}"

    def full(self, t: float) -> State6:
        T = self.T
        s0, s1, s2 = _s(t / T)
        v, a = s1 / T, s2 / (T * T)
        return self.DX * s0, self.DY * s0, self.DX * v, self.DY * v, self.DX * a, self.DY * a

    def sample(self, t: np.ndarray) -> np.ndarray:
        T = self.T
        s0, s1, s2 = _s_arr(np.asarray(t, dtype=float) / T)
        v, a = s1 / T, s2 / (T * T)
        D = (self.DX, self.DY)
        return np.column_stack((D[0] * s0, D[1] * s0, D[0] * v, D[1] * v, D[0] * a, D[1] * a))


_SHAPES: dict[str, tuple[type[Trajectory], tuple[str, ...]]] = {
    "circle": (Circle, ("R", "F")),
    "lissajous": (Lissajous, ("AX", "AY", "FX", "FY")),
    "minjerk": (MinJerk, ("DX", "DY", "T")),
}
_POSITIVE = {"R", "F", "AX", "AY", "FX", "FY", "T"}


def parse_reference(spec: str | Trajectory | None) -> Trajectory | None:
    """The trajectory of ``spec`` (module docstring); None for ``point`` (regulation).

    Raises:
        ConfigurationError: one line, for an unknown shape, a malformed or non-finite number,
            the wrong count of numbers, or a value that must be positive and is not
            (R, F, the amplitudes and frequencies of a Lissajous figure, T).
    """
    if spec is None or isinstance(spec, Trajectory):
        return spec
    text = str(spec).strip()
    if text == "point":
        return None
    shape, sep, args = text.partition(":")
    if shape not in _SHAPES:
        raise ConfigurationError(
            f"unknown reference {text!r} (choose from {REFERENCE_SPECS})")
    cls, names = _SHAPES[shape]
    form = f"{shape}:{','.join(names)}"
    parts = args.split(",") if sep else []
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ConfigurationError(
            f"malformed reference {text!r}: expected {form} with numbers") from None
    if len(values) != len(names) or not all(math.isfinite(v) for v in values):
        raise ConfigurationError(
            f"malformed reference {text!r}: expected {form} with {len(names)} finite numbers")
    for name, v in zip(names, values, strict=True):
        if name in _POSITIVE and not v > 0.0:
            raise ConfigurationError(f"reference {text!r}: {name} must be positive, got {v:g}")
    traj = cls(*values)
    if not math.isfinite(_accel_bound(traj)):  # minjerk T = 1e-300: ZeroDivisionError
        raise ConfigurationError(f"reference {text!r}: too fast to compute, its acceleration "
                                 "overflows a float")
    return traj


ACCEL_FACTOR = 50.0  # > (2 pi)^2 + 2 pi 1.875 and > 5.78 (max s''): bounds |xddot_d| / (A f^2)


def _accel_bound(traj: Trajectory) -> float:
    """A bound on every intermediate of :meth:`Trajectory.full` (A f^2 x ACCEL_FACTOR, A and
    f at least 1): finite, no step of the formulas overflows or divides by zero."""
    if isinstance(traj, MinJerk):
        terms = [(max(abs(traj.DX), abs(traj.DY)), 1.0 / traj.T)]
    elif isinstance(traj, Circle):
        terms = [(traj.R, traj.F)]
    else:
        assert isinstance(traj, Lissajous)
        terms = [(traj.AX, traj.FX), (traj.AY, traj.FY)]
    return max(max(1.0, a) * max(1.0, f) * max(1.0, f) * ACCEL_FACTOR for a, f in terms)


def check_path(ref: Trajectory | None, duration: float, dt: float, view: Any,
               cond_max: float = REFERENCE_COND_MAX) -> None:
    """Check the whole path x_d(t), t in [0, duration], against the workspace of ``view``.

    The path is sampled at every control step (at most 200 001 samples) and cond(J) is
    evaluated at target + x_d with the view's ``cond_path`` (vectorized) or ``cond_at``
    (one point at a time); a view that has neither (the paper's plant, whose J is constant)
    has no workspace to leave. Nothing for ``ref`` None. A view with ``cond_screen`` (the
    same cond to rounding, cheaper) is screened first, and ``cond_path`` evaluated only at
    the samples the screen puts out of reach, not finite or within :data:`SCREEN_MARGIN`
    (relative) below ``cond_max`` or above it: the refusal, its sample and its value are
    ``cond_path``'s.

    Raises:
        ConfigurationError: one line, at the first sample where the path is out of reach
            (cond = inf), else at the first where cond(J) > ``cond_max``.
    """
    if ref is None or view is None:
        return
    cond_path = getattr(view, "cond_path", None)
    cond_at = getattr(view, "cond_at", None)
    if cond_path is None and cond_at is None:
        return
    n = int(min(max(2, round(duration / dt) + 1), 200_001))
    t = np.linspace(0.0, duration, n)
    pts = np.asarray(view.target, dtype=float) + ref.sample(t)[:, :2]
    screen = getattr(view, "cond_screen", None)
    if cond_path is not None and screen is not None:  # the exact value where it may matter
        cond = np.asarray(screen(pts), dtype=float)
        near = np.flatnonzero(~(cond <= cond_max * (1.0 - SCREEN_MARGIN)))
        if near.size:
            cond[near] = np.asarray(cond_path(pts[near]), dtype=float)
    elif cond_path is not None:
        cond = np.asarray(cond_path(pts), dtype=float)
    else:
        cond = np.array([cond_at(p) for p in pts])
    out = np.flatnonzero(~np.isfinite(cond))  # out of reach (or NaN): say so first
    bad = out if out.size else np.flatnonzero(~(cond <= cond_max))
    if bad.size == 0:
        return
    i = int(bad[0])
    where = f"at t = {t[i]:.3f} s, x_d = ({pts[i, 0]:.4g}, {pts[i, 1]:.4g})"
    if out.size:
        raise ConfigurationError(f"reference {ref.spec!r} leaves the workspace {where}")
    raise ConfigurationError(
        f"reference {ref.spec!r} comes near a singularity {where}: cond(J) = {cond[i]:.3g} "
        f"> {cond_max:g}")
