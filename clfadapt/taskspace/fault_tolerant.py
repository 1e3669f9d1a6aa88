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

from dataclasses import dataclass

import numpy as np

from clfadapt.robots.base import cond_2col
from clfadapt.taskspace.law import TaskSpaceLaw

__all__ = ["HEALTHY_COND_WARN", "FaultTolerantController", "effective_cond", "reference_law"]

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
class FaultTolerantController(TaskSpaceLaw):
    """Proposition 1 for the post-fault plant (module docstring), optionally bounded: the one
    law (:class:`~clfadapt.taskspace.law.TaskSpaceLaw`) with its health and ball set.

    Args (beyond :class:`TaskSpaceController`'s):
        effectiveness: d_j per motor (k,) in [0, 1]; None = all 1 (healthy).
        stuck: known stuck torques s_j (k,) [N m]; None = all 0.
        bound: per-motor bound B [N m] for Lin and Sontag's formula; None = eq. (11).

    ``effectiveness`` and ``stuck`` may be changed between calls with :meth:`set_health`
    (the supervisor does, when it is told or detects a fault). It keeps the friction mismatch
    bounds and the known force of every call for a supervisor (``keep_mismatch``).
    """

    def __post_init__(self) -> None:
        super().__post_init__()
        self.keep_mismatch = True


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
