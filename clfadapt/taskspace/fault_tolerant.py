"""The CLF law for a plant whose motors are known to be faulty, and its bounded variant.

**The post-fault plant.** Motor j delivers ``d_j tau_j + s_j`` for the command ``tau_j``:
d_j = 1 and s_j = 0 when healthy, d_j = 0 and s_j = 0 when off, d_j = G and s_j = 0 under a
gain fault, d_j = 0 and s_j = (the torque it holds) when stuck. Every joint keeps its friction,
the failed ones included. With D = diag(d) (k, k) and s (k,), eq. (31) becomes::

    M X2' = J^T (D tau + s) - bias - C X2 + delta X2 - J^T f_true(J X2)

A stuck torque is a known input. The healthy motors cancel it with the least-norm command
tau_c = -D J (J^T D^2 J)^-1 J^T s (so J^T D tau_c = -J^T s) and the CLF law gives the rest,
tau = tau_c + v. (Leaving J^T s in f instead gives f(0) != 0: the origin is no equilibrium
of the drift, the holding torque must then come from Sontag's u, which vanishes with L_g V,
and with motor 1 stuck at 2 s (C1) |X1| is 0.34 mm at 30 s instead of 0.0003 mm.) With the
cancellation, in the form of eq. (3), for a controller that knows D and s (``--fault-mode known``):

    f       = (X2 ; M^-1 (-bias - J^T f_nom))             f + g tau_c, the drift with J^T s gone
    Theta F = (0 ; -M^-1 C X2)
    e delta = (0 ; M^-1 (delta X2 - J^T (f_true - f_nom)))   delta and the friction mismatch
    g       = (0 ; M^-1 J^T D)                             the column of a gain fault scaled by G

With V = X^T P X, V_x = (v1, v2) and w = M^-1 v2 (the same symbols as
:mod:`clfadapt.taskspace.controller`)::

    L_f V   = v1 . X2 + w . (-bias - J^T f_nom)
    L_g V   = (D J w)^T                                   # (k,): 0 on the off/stuck rows
    rho     = sum_i |w_i| N_i |X2_i| + sum_j |(J w)_j| fc_j (1 - |tanh(qd_j / v_eps)|)
    a       = L_f V - w . (Chat X2) + rho,   beta = |D J w|^2
    v       = -p_s(a, beta) (L_g V)^T                     eq. (10)-(11);  tau = tau_c + v
    Chat'   = -Gamma w X2^T                               unchanged

The friction sum runs over *all* joints with the *full* row (J w)_j = w . (J^T e_j): the dead
joint's nominal friction stays in f(x), and its mismatch (at most fc_j (1 - |tanh|), see
:class:`~clfadapt.taskspace.friction.FrictionModel`) enters through J^T e_j, so
w . J^T (f_nom - f_true) <= sum_j |(J w)_j| fc_j (1 - |tanh|): property (7) holds for it.

**Theorem 1 for the post-fault system.** Along the true plant,

    V' = v1 . X2 + w . (J^T (D v + D tau_c + s) - bias - C X2 + delta X2 - J^T f_true)
       <= L_f V - w . (C X2) + rho + L_g V v,     (J^T D tau_c + J^T s = 0)

and -w . (C X2) = -w . (Chat X2) + tr((Chat - C)^T w X2^T), which the adaptation term of
W' = V' + tr((Chat - C)^T Gamma^-1 Chat') cancels. So W' <= a + L_g V v =
-sqrt(a^2 + beta^2) where beta != 0 (tested by finite differences in
``tests/test_fault_tolerant.py``, for off, stuck and gain faults).

**Condition (8) after a fault.** L_g V = 0 iff D J w = 0. While the healthy rows
{j : d_j > 0} of J have rank 2 (two healthy motors whose rows are not parallel), that means
w = 0, i.e. s = X1 + 3 X2 = 0 for the paper's P, exactly as before the fault. There every
term of a that carries w vanishes, the dead joint's friction cover too (it is at most
|J_j| |w| fc_j), and a = v1 . X2 = -(10/9)|X1|^2 < 0: V is still a CLF of the post-fault
system, uniformly in C, delta and the friction. With fewer than two healthy motors (8) fails.

**Allocation.** v and tau_c lie in range(D J): zero on the off/stuck motors, and among all
commands with the same task force J^T D tau the one of least norm (the minimum-norm solution
of J^T D u = F is (J^T D)^+ F, which lies in range(D J)). For two healthy motors that is the
2x2 healthy Jacobian J_h: v_h = -p_s J_h w.

**Near-singular healthy Jacobian.** beta >= sigma_min(D J)^2 |w|^2: where the two healthy
rows turn parallel (a parallel singularity of the two-chain mechanism, which the third chain
would have removed) the law needs a torque of order cond(D J) times that at a well-conditioned
pose for the same force in the weak direction. :func:`effective_cond` gives cond(D J); the
supervisor (:mod:`clfadapt.taskspace.fault_aware`) warns above
:data:`HEALTHY_COND_WARN`.

**Bounded variant** (``bound=B``, the law ``prop1-bounded``): the same a and L_g V with Lin and
Sontag's formula for the ball |tau| <= B (:mod:`clfadapt.control.bounded`) instead of eq. (11):
|tau_j| <= B at every step, and W' <= a + L_g V v < 0 wherever a < B |L_g V|. A cancelling
torque tau_c takes its share first: v gets the ball of radius B - |tau_c|.

With d = 1, s = 0 and no bound the arithmetic is that of
:meth:`TaskSpaceController.law_floats` step for step, so the numbers are the same bits
(tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from clfadapt.control.bounded import lin_sontag_ball
from clfadapt.control.controller import Law
from clfadapt.control.robust import RobustTerm
from clfadapt.errors import ConfigurationError, ShapeError
from clfadapt.robots.base import cond_2col
from clfadapt.taskspace.controller import TaskSpaceController, TaskSpaceOutput
from clfadapt.taskspace.state import TaskSpaceState

__all__ = ["HEALTHY_COND_WARN", "FaultTolerantController", "effective_cond", "reference_law"]

_WORST_CASE, _PAPER = RobustTerm.WORST_CASE, RobustTerm.PAPER

HEALTHY_COND_WARN: float = 10.0
"""cond(D J) [-] above which a fault-aware controller warns (an event, not a stop).

Measured on models/planar_pm (``scripts/fault_table.py --only cond``): with any one motor off,
the healthy 2x2 J has cond 1.73 at home, at most 2.1 within 2 cm, 3.1 within 5 cm, 5.5 within
8 cm and 24 at 11 cm. For the same task force in the weak direction the minimum-norm torque
grows like cond, so 10 means about 6x what the home pose needs: the surviving motors run out
of margin well before the singularity itself (cond = inf). The view's own stop, cond(J) > 10
for all three rows (``DEFAULT_COND_MAX``), uses the same number."""


def effective_cond(J: list[list[float]], eff: list[float]) -> float:
    """cond(D J) [-] of the (k, 2) J (nested lists) with row weights ``eff`` (k,)."""
    a00 = a01 = a11 = 0.0
    for (jx, jy), e in zip(J, eff, strict=True):
        e2 = e * e
        a00 += e2 * jx * jx
        a01 += e2 * jx * jy
        a11 += e2 * jy * jy
    return cond_2col(a00, a01, a11)


@dataclass
class FaultTolerantController(TaskSpaceController):
    """Proposition 1 for the post-fault plant (module docstring), optionally bounded.

    Args (beyond :class:`TaskSpaceController`'s; ``law`` must be ``prop1``):
        effectiveness: d_j per motor (k,) in [0, 1]; None = all 1 (healthy).
        stuck: known stuck torques s_j (k,) [N m]; None = all 0.
        bound: per-motor bound B [N m] for Lin and Sontag's formula; None = eq. (11).

    ``effectiveness`` and ``stuck`` may be changed between calls with :meth:`set_health`
    (the supervisor does, when it is told or detects a fault).
    """

    effectiveness: Any = None
    stuck: Any = None
    bound: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.law is not Law.PROP1:
            raise ConfigurationError("the fault-tolerant law is Proposition 1 (law prop1)")
        if self.bound is not None and not (math.isfinite(self.bound) and self.bound > 0.0):
            raise ConfigurationError(f"bound must be positive [N m], got {self.bound}")
        self._eff: list[float] | None = None
        self._stuck: list[float] | None = None
        self.set_health(self.effectiveness, self.stuck)
        # filled by every law_floats call, for the supervisor (detector, cond check)
        self.last_known = (0.0, 0.0)  # -bias - J^T f_nom + J^T s [N]
        self.last_mismatch: list[float] = []  # fc_j (1 - |tanh|) per joint [N m]

    def set_health(self, effectiveness: Any, stuck: Any) -> None:
        """New d (k,) in [0, 1] and s (k,) [N m]; None = healthy / no stuck torque."""
        eff = None if effectiveness is None else [float(v) for v in effectiveness]
        st = None if stuck is None else [float(v) for v in stuck]
        if eff is not None and not all(0.0 <= v <= 1.0 for v in eff):
            raise ConfigurationError(f"effectiveness must be in [0, 1], got {eff}")
        if st is not None and not all(math.isfinite(v) for v in st):
            raise ConfigurationError(f"stuck torques must be finite, got {st}")
        if eff is not None and st is not None and len(eff) != len(st):
            raise ShapeError(f"effectiveness has {len(eff)} entries, stuck {len(st)}")
        self.effectiveness = None if eff is None else tuple(eff)
        self.stuck = None if st is None else tuple(st)
        self._eff = eff
        self._stuck = st

    def __call__(self, st: TaskSpaceState, c_hat: np.ndarray) -> TaskSpaceOutput:
        return super().__call__(st, c_hat)

    def law_floats(
        self, x1x: float, x1y: float, x2x: float, x2y: float, M: list[list[float]],
        J: list[list[float]], bias: list[float], c11: float, c12: float, c21: float, c22: float,
    ) -> tuple[list[float], float, float, float, float, float, float, float, bool]:
        """The law on floats (the :class:`FloatKernel` protocol); see the module docstring."""
        p00, p01, p02, p03, p10, p11, p12, p13, p20, p21, p22, p23, p30, p31, p32, p33 = self._Pf
        v0 = 2.0 * (p00 * x1x + p01 * x1y + p02 * x2x + p03 * x2y)  # V_x = 2 P X
        v1 = 2.0 * (p10 * x1x + p11 * x1y + p12 * x2x + p13 * x2y)
        v2 = 2.0 * (p20 * x1x + p21 * x1y + p22 * x2x + p23 * x2y)
        v3 = 2.0 * (p30 * x1x + p31 * x1y + p32 * x2x + p33 * x2y)
        V = 0.5 * (v0 * x1x + v1 * x1y + v2 * x2x + v3 * x2y)
        (m11, m12), (_, m22) = M
        det = m11 * m22 - m12 * m12
        w1 = (m22 * v2 - m12 * v3) / det  # w = M^-1 v2 = (L_e V)^T
        w2 = (m11 * v3 - m12 * v2) / det
        fx, fy = bias
        fx = -fx  # known task-space force
        fy = -fy
        k = len(J)
        eff = self._eff or [1.0] * k
        if len(eff) != k:
            raise ShapeError(f"effectiveness has {len(eff)} entries, J has {k} rows")
        lgv = []  # L_g V = (D J w)^T, (k,)
        beta = 0.0
        rho_f = 0.0  # robust bound on the friction mismatch of every joint
        mism: list[float] = []
        fr = self.friction
        if fr is None:
            for (jx, jy), e in zip(J, eff, strict=True):
                g = e * (jx * w1 + jy * w2)
                lgv.append(g)
                beta += g * g
                mism.append(0.0)
        else:
            v_eps = fr.v_eps
            tanh = math.tanh
            for (jx, jy), fc, b, e in zip(J, fr._coulomb, fr._viscous, eff, strict=True):
                gj = jx * w1 + jy * w2  # (J w)_j, the full row
                g = e * gj
                lgv.append(g)
                beta += g * g
                qd = jx * x2x + jy * x2y
                th = tanh(qd / v_eps)
                t = fc * th + b * qd
                fx -= jx * t
                fy -= jy * t
                ath = th if th >= 0.0 else -th
                rho_f += (gj if gj >= 0.0 else -gj) * fc * (1.0 - ath)  # as the base law
                mism.append(fc * (1.0 - ath))
        self.last_mismatch = mism
        stuck = self._stuck
        tau_c = None
        if stuck is not None and any(sj != 0.0 for sj in stuck):
            tau_c, sx, sy = _cancel_stuck(J, eff, stuck)
            self.last_known = (fx + sx, fy + sy)
        else:
            self.last_known = (fx, fy)
        a = v0 * x2x + v1 * x2y + w1 * fx + w2 * fy  # L_f V
        a -= w1 * (c11 * x2x + c12 * x2y) + w2 * (c21 * x2x + c22 * x2y)  # L_{Chat} V
        robust = self.robust
        if robust is _WORST_CASE:
            u1 = w1 * x2x
            u2 = w2 * x2y
            a += (self._N1 * (u1 if u1 >= 0.0 else -u1) + self._N2 * (u2 if u2 >= 0.0 else -u2)
                  + rho_f)
        elif robust is _PAPER:
            a += self._N1 * w1 * x2x + self._N2 * w2 * x2y
        saturated = False
        if self.bound is None:
            # p = sontag_gain(a, beta), inlined (same arithmetic as TaskSpaceController)
            if beta <= 0.0:
                p = 0.0
            else:
                rr = math.hypot(a, beta)
                p = (a + rr) / beta if a >= 0.0 else beta / (rr - a)
            p = -p
            tau = [p * g for g in lgv]  # -p_s L_g V
        elif tau_c is None:
            tau, saturated = lin_sontag_ball(a, lgv, self.bound)
        else:  # the cancelling torque takes its share of the ball first
            room = self.bound - math.sqrt(sum(v * v for v in tau_c))
            if room > 0.0:
                tau, saturated = lin_sontag_ball(a, lgv, room)
            else:
                tau, saturated = [0.0] * k, True
        if tau_c is not None:
            tau = [u + c for u, c in zip(tau, tau_c, strict=True)]
        if self._bound is not None:
            tau, sat2 = self._bound.scale(tau)
            saturated = saturated or sat2
        g11, g12, g21, g22 = self._Gf
        r1 = -(g11 * w1 + g12 * w2)  # r = -Gamma w
        r2 = -(g21 * w1 + g22 * w2)
        return (tau, r1 * x2x, r1 * x2y, r2 * x2x, r2 * x2y, V, a, beta, saturated)


def _cancel_stuck(J: list[list[float]], eff: list[float], stuck: list[float],
                  ) -> tuple[list[float] | None, float, float]:
    """(tau_c (k,), F_s (2,)): the least-norm command with J^T D tau_c = -F_s, F_s = J^T s.

    tau_c = -D J (J^T D^2 J)^-1 F_s; None (no cancellation) where J^T D^2 J is singular.
    """
    sx = sy = 0.0
    a00 = a01 = a11 = 0.0
    for (jx, jy), e, sj in zip(J, eff, stuck, strict=True):
        sx += jx * sj
        sy += jy * sj
        e2 = e * e
        a00 += e2 * jx * jx
        a01 += e2 * jx * jy
        a11 += e2 * jy * jy
    det = a00 * a11 - a01 * a01
    if not det > 0.0:
        return None, sx, sy
    yx = -(a11 * sx - a01 * sy) / det  # y = -(J^T D^2 J)^-1 F_s
    yy = -(a00 * sy - a01 * sx) / det
    return [e * (jx * yx + jy * yy) for (jx, jy), e in zip(J, eff, strict=True)], sx, sy


def reference_law(ctrl: FaultTolerantController, x: np.ndarray, M: np.ndarray, J: np.ndarray,
                  bias: np.ndarray, c_hat: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The module docstring's formulas in plain numpy: (tau (k,), a, beta).

    The independent reference the float kernel is tested against (to round-off, not bits).
    Uses ``ctrl``'s P, N, friction, effectiveness, stuck torques and bound.
    """
    from clfadapt.control.bounded import lin_sontag_gain
    from clfadapt.control.feedback import sontag_gain

    k = J.shape[0]
    D = np.diag(np.ones(k) if ctrl.effectiveness is None else np.array(ctrl.effectiveness))
    s = np.zeros(k) if ctrl.stuck is None else np.array(ctrl.stuck)
    x2 = x[2:]
    Vx = 2.0 * ctrl.P @ x
    w = np.linalg.solve(M, Vx[2:])
    qd = J @ x2
    fr = ctrl.friction
    f_nom = np.zeros(k) if fr is None else fr.torque(qd)
    mis = np.zeros(k) if fr is None else fr.mismatch_bound(qd)
    known = -bias - J.T @ f_nom
    LfV = Vx[:2] @ x2 + w @ known
    rho = ctrl.N @ np.abs(w * x2) + np.abs(J @ w) @ mis
    a = LfV - w @ (c_hat @ x2) + rho
    lgv = D @ J @ w
    beta = float(lgv @ lgv)
    tau_c = np.zeros(k)
    if np.any(s != 0.0):
        DJ = D @ J
        tau_c = -DJ @ np.linalg.solve(DJ.T @ DJ, J.T @ s)
    if ctrl.bound is None:
        v = -sontag_gain(a, beta) * lgv
    else:
        room = ctrl.bound - np.linalg.norm(tau_c)
        v = -lin_sontag_gain(a, beta, room) * lgv
        n = np.linalg.norm(v)
        if n >= room:
            v = v * (room / n)
    return v + tau_c, float(a), beta
