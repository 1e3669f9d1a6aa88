"""The governed reference of :mod:`clfadapt.sim.governor` (``--governor``, :class:`TimeScaled`)
in the form :mod:`clfadapt.sim.compiled_kernel` compiles (numba, ``error_model="numpy"``;
issue 25).

The readable reference is ``_Timing._advance`` and ``TimeScaled.full`` with the given path's
own ``full(s)`` (:mod:`clfadapt.sim.references`: :class:`Circle`, :class:`Lissajous`,
:class:`MinJerk`); :func:`row` is the same arithmetic, term by term and in the same order
(so the same bits): the clipped share's exponential mean, the rate's integral law and its
bounds (the catch-up ceiling 1 + sqrt(2 a L), r_min), the trapezoid s' = r and the clamp s <=
t, then p(s), p'(s), p''(s) scaled by r and r'. The constants (the governor's and 2 pi) are
floats of ``gp`` read at run time, so a change of them in their own modules needs no rebuild;
sin and cos are libm's (numba lowers math.sin/cos to calls of libm's sin/cos on an operand
known only at run time, as CPython's math does: tested exactly on random s).

``gp`` (:func:`pack`): [the path's kind (0 circle R, F; 1 Lissajous AX, AY, FX, FY; 2
minjerk DX, DY, T), its 4 numbers, 2 pi, dt [s], tau_c [s], the target share, the gain
[1/s], r_min, r_max, the catch-up deceleration a [1/s]].
``gs``: [the sample the timing stands at, s [s], r [-], r' [1/s], c [-]].
``gl``: (steps + 1, 4) per sample (s, r, r', c), from which :func:`absorb` gives the Python
object its history and events; ``gx``: the run's x_ref rows (steps + 1, 4), written as
``TimeScaled.bind_log``'s log is.

This module imports no numba; :data:`COMPILED` names the functions the kernel module jits.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from clfadapt.sim.compiled_abi import source_digest

__all__ = ["COMPILED", "GP_N", "absorb", "pack", "path", "path_params", "row", "unsupported"]

SOURCE_SHA256 = source_digest(__file__)  # the code this process imported (the kernel cache key)

COMPILED = ("_s", "_phase", "path", "row")

GP_KIND, GP_P, GP_TWO_PI, GP_DT, GP_TAU, GP_TARGET, GP_GAIN, GP_RMIN, GP_RMAX, GP_DECEL = (
    0, 1, 5, 6, 7, 8, 9, 10, 11, 12)
GP_N = 13
GS_I, GS_S, GS_R, GS_RD, GS_C = 0, 1, 2, 3, 4
GS_N = 5


def _s(u: float) -> tuple[float, float, float]:
    """references._s: the quintic smoothstep (s, s', s'') at u, clamped to [0, 1]."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    u2 = u * u
    return (u2 * u * (10.0 + u * (-15.0 + 6.0 * u)), 30.0 * u2 * (1.0 - u) * (1.0 - u),
            u * (60.0 + u * (-180.0 + 120.0 * u)))


def _phase(t: float, f: float, two_pi: float) -> tuple[float, float, float]:
    """references._phase: the ramped phase (th [rad], th' [rad/s], th'' [rad/s^2])."""
    u = t * f
    if u >= 1.0:
        return two_pi * (u - 0.5), two_pi * f, 0.0
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    u2 = u * u
    phi = u2 * u2 * (2.5 + u * (-3.0 + u))
    s0 = u2 * u * (10.0 + u * (-15.0 + 6.0 * u))
    s1 = 30.0 * u2 * (1.0 - u) * (1.0 - u)
    return two_pi * phi, two_pi * f * s0, two_pi * f * f * s1


def path(gp: Any, t: float) -> tuple[float, float, float, float, float, float]:
    """The given path's ``full(t)`` (x_d (2) [m], xdot_d (2) [m/s], xddot_d (2) [m/s^2]) at
    its own time t [s], for the kind packed in ``gp``."""
    kind = gp[GP_KIND]
    two_pi = gp[GP_TWO_PI]
    if kind == 0.0:  # Circle.full
        th, w, al = _phase(t, gp[GP_P + 1], two_pi)
        c, s = math.cos(th), math.sin(th)
        R = gp[GP_P]
        w2 = w * w
        return (R * (c - 1.0), R * s, -R * s * w, R * c * w,
                -R * (c * w2 + s * al), R * (c * al - s * w2))
    if kind == 1.0:  # Lissajous.full
        tx, wx, ax = _phase(t, gp[GP_P + 2], two_pi)
        ty, wy, ay = _phase(t, gp[GP_P + 3], two_pi)
        cx, sx, cy, sy = math.cos(tx), math.sin(tx), math.cos(ty), math.sin(ty)
        A, B = gp[GP_P], gp[GP_P + 1]
        return (A * sx, B * sy, A * cx * wx, B * cy * wy,
                A * (cx * ax - sx * wx * wx), B * (cy * ay - sy * wy * wy))
    T = gp[GP_P + 2]  # MinJerk.full
    s0, s1, s2 = _s(t / T)
    v, a = s1 / T, s2 / (T * T)
    DX, DY = gp[GP_P], gp[GP_P + 1]
    return DX * s0, DY * s0, DX * v, DY * v, DX * a, DY * a


def row(gp: Any, gs: Any, gl: Any, gx: Any, over: Any, i: int, out: Any) -> None:
    """``TimeScaled.full(i dt)``: the timing advanced to sample i (``_Timing._to``: a call at
    sample 0 starts a run; each step reads ``over[i - 1]``, whether the last delivered
    command asked a motor beyond the limit), its (s, r, r', c) into row i of ``gl``, the
    governed (x_d, xdot_d) into row i of ``gx`` and (x_d, xdot_d, xddot_d) into ``out`` (6)."""
    dt = gp[GP_DT]
    if i == 0:  # reset
        gs[GS_I] = 0.0
        gs[GS_S] = 0.0
        gs[GS_R] = 1.0
        gs[GS_RD] = 0.0
        gs[GS_C] = 0.0
        gl[0] = 0.0
        gl[1] = 1.0
        gl[2] = 0.0
        gl[3] = 0.0
    n = int(gs[GS_I])
    while n < i:  # _Timing._advance
        n += 1
        t = n * dt
        ov = 1.0 if over[i - 1] == 1.0 else 0.0
        c = gs[GS_C]
        c += (dt / gp[GP_TAU]) * (ov - c)
        lag = (n - 1) * dt - gs[GS_S]
        if lag <= 0.0:
            ceiling = 1.0
        else:
            ceiling = 1.0 + math.sqrt(2.0 * gp[GP_DECEL] * lag)
            rmax = gp[GP_RMAX]
            ceiling = ceiling if ceiling < rmax else rmax  # min(GOV_R_MAX, ...)
        r0 = gs[GS_R]
        r = r0 + dt * gp[GP_GAIN] * (gp[GP_TARGET] - c)
        rmin = gp[GP_RMIN]
        r = rmin if r < rmin else (ceiling if r > ceiling else r)
        if r == 1.0 and r0 == 1.0 and lag == 0.0:
            s = t
        else:
            s = gs[GS_S] + 0.5 * dt * (r0 + r)
            if s > t:
                s = t
        gs[GS_I] = float(n)
        gs[GS_S] = s
        gs[GS_R] = r
        gs[GS_RD] = (r - r0) / dt
        gs[GS_C] = c
        gl[4 * n] = s
        gl[4 * n + 1] = r
        gl[4 * n + 2] = gs[GS_RD]
        gl[4 * n + 3] = c
    x, y, vx, vy, ax, ay = path(gp, gs[GS_S])
    r = gs[GS_R]
    rd = gs[GS_RD]
    if r != 1.0 or rd != 0.0:  # TimeScaled.full: the identity while free
        r2 = r * r
        ax, ay = ax * r2 + vx * rd, ay * r2 + vy * rd
        vx, vy = vx * r, vy * r
    gx[4 * i] = x
    gx[4 * i + 1] = y
    gx[4 * i + 2] = vx
    gx[4 * i + 3] = vy
    out[0] = x
    out[1] = y
    out[2] = vx
    out[3] = vy
    out[4] = ax
    out[5] = ay


# == Python's side: the refusals, the packing and the hand-back ===============================

def unsupported(ref: Any, act: Any) -> str | None:
    """None where :func:`row` reproduces the governed reference ``ref`` with the actuator
    stage ``act``, else what the kernel does not take (the words of ``meta["loop"]``)."""
    from clfadapt.sim.governor import TimeScaled
    from clfadapt.sim.references import Circle, Lissajous, MinJerk

    if type(ref) is not TimeScaled:
        return f"a governed reference {type(ref).__name__} (--governor)"
    if type(ref.base) not in (Circle, Lissajous, MinJerk):
        return f"a governed reference on the path {type(ref.base).__name__} (--governor)"
    if act is None or act.limit is None or ref._clipped != act.last_over:
        return "a governed reference that does not follow the actuator stage's limit"
    return None


def path_params(b: Any) -> np.ndarray:
    """``gp`` for :func:`path` alone (GP_N floats; the governor's constants 0): the kind and
    numbers of the path ``b`` (a Circle, Lissajous or MinJerk) and 2 pi. The kernel evaluates
    an ungoverned reference of these kinds with it at t = i dt (``IP.gov`` 2), the same floats
    as the path's own ``full(i dt)``."""
    from clfadapt.sim.references import TWO_PI, Circle, Lissajous

    if isinstance(b, Circle):
        kind, nums = 0.0, (b.R, b.F, 0.0, 0.0)
    elif isinstance(b, Lissajous):
        kind, nums = 1.0, (b.AX, b.AY, b.FX, b.FY)
    else:
        kind, nums = 2.0, (b.DX, b.DY, b.T, 0.0)
    gp = np.zeros(GP_N)
    gp[GP_KIND] = kind
    gp[GP_P:GP_P + 4] = nums
    gp[GP_TWO_PI] = TWO_PI
    return gp


def pack(gov: Any, x_ref: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(gp, gs, gl) for the governed reference ``gov`` (a TimeScaled at the start of its run)
    whose log is ``x_ref`` (steps + 1, 4)."""
    from clfadapt.sim import governor as g

    if gov._i != 0 or gov._log is not x_ref or x_ref.shape != (steps + 1, 4):
        raise ValueError("compiled step: the governed reference is not at its run's start")
    gp = path_params(gov.base)
    gp[GP_DT:GP_N] = (gov.dt, g.GOV_TAU_C, g.GOV_C_TARGET, g.GOV_GAIN, g.GOV_R_MIN,
                      g.GOV_R_MAX, g.GOV_CATCH_DECEL)
    gs = np.array([0.0, 0.0, 1.0, 0.0, 0.0])
    gl = np.zeros((steps + 1) * 4)
    gl[1] = 1.0
    return gp, gs, gl


def absorb(gov: Any, gs: np.ndarray, gl: np.ndarray) -> None:
    """Leave ``gov`` as its own calls up to the kernel's sample would have: s, r, r', c, the
    history of (s, r) and the events (replayed from the log, in ``_advance``'s words)."""
    from clfadapt.sim.governor import GOV_LAG_EVENT, GOV_TAU_C

    n = int(gs[GS_I])
    rows = gl.reshape(-1, 4)[:n + 1].tolist()
    dt = gov.dt
    gov._i = n
    gov.s, gov.r, gov.rdot, gov.c = (float(v) for v in gs[GS_S:GS_N])
    gov.history = [(s, r) for s, r, _, _ in rows]
    events: list[tuple[float, str, int, str]] = []
    slowed = False
    for j in range(1, n + 1):
        t = j * dt
        s, r, _, c = rows[j]
        if not slowed and t - s > GOV_LAG_EVENT:
            slowed = True
            events.append((t, "governor", 0, (
                f"time scaling: the path slowed to {r:.2f} of its speed, "
                f"{1e3 * GOV_LAG_EVENT:g} ms behind its timing (the command clipped on "
                f"{100 * c:.0f}% of the last {GOV_TAU_C:g} s)")))
        elif slowed and t - s < 0.1 * GOV_LAG_EVENT:
            slowed = False
            events.append((t, "governor", 0, "time scaling: back on the given timing "
                           f"(within {100 * GOV_LAG_EVENT:g} ms)"))
    gov.events = events
    gov._slowed = slowed
