"""Motor-fault detection and isolation from the controller's own residual (set membership).

**The residual.** At sample n-1 the controller knows M, J, bias, its nominal friction f_nom,
its estimate Chat, the health it believes (D, s) and its command tau. Its model predicts the
task force::

    F_pred = J^T (D tau + s) - bias - J^T f_nom(J X2) - Chat X2          [N]

It measures the acceleration over the step by a finite difference of what it sees,
a_meas = (X2_n - X2_{n-1}) / dt (exact for MuJoCo's Euler integrator, whose velocity update
is X2_n = X2_{n-1} + dt X2'_{n-1}), and forms r = M a_meas - F_pred. For the true plant
(:mod:`clfadapt.taskspace.fault_tolerant`)::

    r = (Chat - C) X2 + delta X2 - J^T (f_true - f_nom)  [healthy]
        + J^T e_j (delivered_j - believed_j)            [a fault on motor j]

**The healthy set.** A healthy residual lies in Z + B(rho), with

    rho = (c_bound + |Chat|_F) |X2| + |N X2| + floor                         [N]
    Z   = { sum_j J_j m_j : |m_j| <= mbar_j }   (J_j = row j of J, as a task-space vector)

term by term: |(Chat - C) X2| <= (|C|_F + |Chat|_F) |X2| with the *assumption* |C|_F <=
``c_bound`` (default :data:`DETECT_C_BOUND` = 50 N s/m: C1 has 5.5, C2 27.4, the sweeps'
random C at most 40); |delta X2| <= |N X2| (the box of eq. (17)); the friction mismatch of
joint j acts along J_j, with mbar_j = fc_j (1 - |tanh(qd_j / v_eps)|) while the joint keeps its
direction over the step, and fc_j (1 + |tanh|) where it reverses or creeps (end-of-step
speed below :data:`DETECT_V_CREEP`): MuJoCo's dry friction is implicit, it acts with the sign
of the velocity at the *end* of the step, which the law's robust term (written for the
sampled velocity) does not see; ``floor`` (:data:`DETECT_FLOOR`, 0.02 N) covers the rest:
the O(dt) of the difference quotient, the implicit damping and the soft loop closure
(measured: at most 4e-3 N once the friction is accounted exactly, on C1).

**The hypotheses.** "Motor j lost torque" adds J_j eps for an unknown scalar eps: the set
line(J_j) + Z + B(rho) is the strip |n_j . r| <= rho + sum_{i != j} |n_j . J_i| mbar_i
(n_j the unit normal of J_j). The healthy set lies in the intersection of the three strips,
so: the healthy hypothesis fails when r leaves some strip, and motor j is isolated when r is
in strip j and outside the other two. The direction of r isolates the motor because the rows
J_j point three different ways (about 60 degrees apart as lines, at home).

**Two tests, one rule.** The *static test* applies the strips to r_n. The *change test*
applies them to r_n - r_{n-L} (L = :data:`DETECT_LAG` samples) with the healthy change
bounded by (c_bound + |Chat_n|_F) |X2_n - X2_{n-L}| + |Chat_n - Chat_{n-L}|_F |X2_{n-L}| +
|N X2_n| + |N X2_{n-L}| + 2 floor and the friction generators of both samples: the part of r
that (Chat - C) X2 contributes moves only as fast as X2 does, while a fault is a jump. The
static test finds faults at rest or slow ones; the change test finds them while the mechanism
moves, when (c_bound + |Chat|) |X2| makes the static bound large. A fault is declared on
motor j when one test isolates j on :data:`DETECT_PERSIST` consecutive samples (10 ms at
1 kHz; the change test sees a jump for L >= that many samples).

**Why a healthy run never raises an alarm.** Both bounds hold for every healthy residual
while the assumptions hold (|C|_F <= c_bound, delta in the box, exact measurements), so the
healthy hypothesis never fails; the persistence is a guard against single-sample artefacts,
not part of that argument. Measured on the manipulator's healthy runs (C1, C2 x delta 0, +N,
sin, adversarial, -N, and random plants: ``tests/test_faults.py``): the largest ratio of
residual to bound is 0.956-0.963, at stiction, where the friction of two joints sits at
+-fc, a vertex of Z. A fault whose effect stays inside the bounds (a small torque on the dead
motor, a gain close to 1) is not detected, and need not be: its effect is no larger than the
uncertainty the law already covers. The detector sees what the controller sees: with
measurement noise, the difference quotient's noise (about sqrt(2) sigma_v |M| / dt) must be
added to ``floor``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

__all__ = ["DETECT_C_BOUND", "DETECT_FLOOR", "DETECT_LAG", "DETECT_PERSIST",
           "DETECT_V_CREEP", "ResidualDetector"]

DETECT_C_BOUND: float = 50.0
"""Assumed bound on |C|_F [N s/m] in the detector's threshold (contains C1, C2 and the sweeps'
random C)."""

DETECT_FLOOR: float = 0.02
"""Floor of the threshold [N]: discretisation, implicit damping, soft loop closure."""

DETECT_V_CREEP: float = 1e-4
"""Joint speed [rad/s] below which a joint's dry friction counts as creeping (any force in
[-fc, fc]). MuJoCo's soft friction on models/planar_pm stays below fc only under 2.3e-5 rad/s
(measured); 1e-4 keeps a margin of four."""

DETECT_PERSIST: int = 10
"""Consecutive samples of the same unique consistent motor before a fault is declared."""

DETECT_LAG: int = 15
"""Samples between the two residuals of the change test (>= DETECT_PERSIST: a jump stays in
view for this many samples)."""


def _strips(rx: float, ry: float, rho: float, J: list[list[float]],
            gens: list[tuple[float, float, float]]) -> tuple[float, int]:
    """The strip tests of one residual r against the healthy set Z + B(rho), Z the zonotope
    of the friction generators ``gens`` (g_x, g_y, m): returns (the largest
    |n_i . r| / threshold_i over the hypotheses i (> 1: the healthy hypothesis fails),
    the unique consistent hypothesis, or -1 for none, -2 for several)."""
    worst = 0.0
    cand = -1
    for i, (jx, jy) in enumerate(J):
        ni = math.sqrt(jx * jx + jy * jy)
        thr = rho
        for gx, gy, m in gens:
            if m != 0.0:
                c = jx * gy - jy * gx
                thr += (c if c >= 0.0 else -c) / ni * m
        c = rx * jy - ry * jx
        q = (c if c >= 0.0 else -c) / ni / thr
        if q > worst:
            worst = q
        if q <= 1.0:
            cand = i if cand == -1 else -2
    return worst, cand


@dataclass
class ResidualDetector:
    """The set-membership detector of the module docstring; one :meth:`check` and one
    :meth:`store` per control sample (the fault-aware controller calls both).

    Attributes:
        dt: the control period [s].
        N: box bounds of delta (2,).
        c_bound: assumed |C|_F bound [N s/m].
        floor: threshold floor [N].
        persist: samples of persistence.
        lag: samples between the two residuals of the change test.
        coulomb: the nominal Coulomb friction per joint (k,) [N m]; () = none.
        v_creep: joint speed below which friction may creep [rad/s].
        max_ratio: largest (residual / its healthy bound) seen before any declaration, over
            both tests (below 1: the bound held at every sample).
        inconsistent: samples where the healthy hypothesis failed (before any declaration).
        declared: (t [s], 0-based motor) of every declaration.
    """

    dt: float
    N: tuple[float, float] = (0.5, 1.0)
    c_bound: float = DETECT_C_BOUND
    floor: float = DETECT_FLOOR
    persist: int = DETECT_PERSIST
    lag: int = DETECT_LAG
    coulomb: tuple[float, ...] = ()
    v_creep: float = DETECT_V_CREEP
    max_ratio: float = 0.0
    inconsistent: int = 0
    declared: list[tuple[float, int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.dt > 0.0:
            raise ValueError(f"dt must be positive, got {self.dt}")
        if not 1 <= self.persist <= self.lag:
            raise ValueError(f"need 1 <= persist <= lag, got {self.persist}, {self.lag}")
        self._prev: tuple | None = None
        self._hist: deque[tuple] = deque(maxlen=self.lag)
        self._cand = [-1, -1]  # per test: static, change
        self._count = [0, 0]
        self._inv_dt = 1.0 / self.dt

    def check(self, t: float, x2x: float, x2y: float, excluded: list[bool]) -> int | None:
        """The 0-based motor newly isolated at sample time t [s], or None.

        ``excluded``: motors already believed failed (they remain hypotheses, so a residual
        they explain, e.g. a stuck torque, isolates nothing new).
        """
        prev = self._prev
        if prev is None:
            return None
        m00, m01, m11, fpx, fpy, px, py, chat, J, mism0 = prev
        ax = (x2x - px) * self._inv_dt
        ay = (x2y - py) * self._inv_dt
        rx = m00 * ax + m01 * ay - fpx
        ry = m01 * ax + m11 * ay - fpy
        # friction mismatch per joint over the step: fc (1 - |tanh|) while the joint keeps
        # its direction, fc (1 + |tanh|) where it reverses or creeps (module docstring)
        mism = list(mism0)
        vc = self.v_creep
        for j, ((jx, jy), fc) in enumerate(zip(J, self.coulomb or [0.0] * len(J),
                                               strict=True)):
            if fc > 0.0:
                qa = jx * px + jy * py
                qb = jx * x2x + jy * x2y
                if not (qa * qb > 0.0 and (qb if qb >= 0.0 else -qb) > vc):
                    mism[j] = 2.0 * fc - mism0[j]
        n1, n2 = self.N
        c11, c12, c21, c22 = chat
        cn = math.sqrt(c11 * c11 + c12 * c12 + c21 * c21 + c22 * c22)
        ux = n1 * px
        uy = n2 * py
        nd = math.sqrt(ux * ux + uy * uy)  # |N X2|
        rho = (self.c_bound + cn) * math.sqrt(px * px + py * py) + nd + self.floor
        gens = [(jx, jy, m) for (jx, jy), m in zip(J, mism, strict=True)]
        # the static test: r against the healthy set
        ratio, cand0 = _strips(rx, ry, rho, J, gens)
        # the disc test (a looser outer bound, for the margin): |r| <= rho + sum |J_j| m_j
        rdisc = rho + sum(math.sqrt(gx * gx + gy * gy) * m for gx, gy, m in gens)
        ratio = max(ratio, math.sqrt(rx * rx + ry * ry) / rdisc)
        # the change test: r_n - r_{n-lag} against the healthy change
        hist = self._hist
        cand1, ratio1 = -1, 0.0
        if len(hist) == self.lag:
            brx, bry, bpx, bpy, bchat, bgens, bnd = hist[0]
            b11, b12, b21, b22 = bchat
            e11, e12, e21, e22 = c11 - b11, c12 - b12, c21 - b21, c22 - b22
            dvx, dvy = px - bpx, py - bpy
            rho1 = ((self.c_bound + cn) * math.sqrt(dvx * dvx + dvy * dvy)
                    + math.sqrt(e11 * e11 + e12 * e12 + e21 * e21 + e22 * e22)
                    * math.sqrt(bpx * bpx + bpy * bpy) + nd + bnd + 2.0 * self.floor)
            ratio1, cand1 = _strips(rx - brx, ry - bry, rho1, J, gens + bgens)
        hist.append((rx, ry, px, py, chat, gens, nd))
        if not self.declared and max(ratio, ratio1) > self.max_ratio:
            self.max_ratio = max(ratio, ratio1)
        outside = (ratio > 1.0, ratio1 > 1.0)
        if not (outside[0] or outside[1]):
            self._count[0] = self._count[1] = 0
            return None
        if not self.declared:
            self.inconsistent += 1
        for test, cand in ((0, cand0), (1, cand1)):
            if not outside[test] or cand < 0:
                self._count[test] = 0
                continue
            if cand != self._cand[test]:
                self._cand[test] = cand
                self._count[test] = 0
            self._count[test] += 1
            if self._count[test] >= self.persist and not excluded[cand]:
                self._count[0] = self._count[1] = 0
                self.declared.append((t, cand))
                return cand
        return None

    def store(self, M: list[list[float]], J: list[list[float]], fpx: float, fpy: float,
              x2x: float, x2y: float, chat: tuple[float, float, float, float],
              mismatch: list[float]) -> None:
        """What sample n-1 predicts: M (2, 2), J (k, 2), F_pred (2,) [N], X2 (2,) [m/s],
        Chat's entries (row-major) and the friction mismatch bound per joint (k,) [N m]."""
        (m00, m01), (_, m11) = M
        self._prev = (m00, m01, m11, fpx, fpy, x2x, x2y, chat, J, mismatch)
