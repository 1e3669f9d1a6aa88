"""A smooth friction robust term against the chatter at rest (``--boundary-layer EPS``).

The exact robust term for the Coulomb-friction mismatch (:mod:`clfadapt.taskspace.friction`)
is rho_f = sum_j |g_j| fc_j m_j, with g = L_g V = J w (k,), m_j = 1 - |tanh(qd_j / v_eps)|.
At rest m_j = 1, so rho_f = sum_j fc_j |g_j|: of first order in X while beta = |g|^2 is of
second. Sontag's gain is then p ~ 2 a / beta ~ 2 sum fc_j |g_j| / |g|^2, and tau = -p g has a
size of the order of fc that does not vanish as X -> 0, with the direction of g: a switching
(sliding-mode) torque. Held for a 1 ms step it makes the limit cycle the issue measured: the
velocity flips between about 3e-4 and 2e-6 m/s from one step to the next.

Smooth term. With the paper's P, w = M^-1 v2, v2 = 2 s, s = P21 X1 + P22 X2 (= X1 + 3 X2)
[m], so g_j = 2 r_j . s with r_j the j-th row of J M^-1. For a width eps [m] on s, let
eps_j = 2 eps |r_j| (the value of |g_j| at |s| = eps in the worst direction) and::

    rho_f,eps = sum_j fc_j m_j g_j tanh(g_j / eps_j)

It is smooth, even, of second order in g at g = 0 (g_j^2 / eps_j), and tends to the exact term
as eps -> 0. It is what the controller puts in a (TaskSpaceController(boundary_layer=eps)).

Bound. For every x, |x| - x tanh(x / e) <= kappa e with kappa = max_u u (1 - tanh u) =
0.2785 (at u = 0.639). Theorem 1's chain, with the true friction mismatch d_j
(|d_j| <= fc_j m_j), gives W' <= a_exact + L_g V tau with a_exact = a - rho_f,eps + rho_f, so::

    W' <= -sqrt(a^2 + beta^2) + eps_b,    eps_b = kappa sum_j fc_j m_j eps_j
                                               <= 2 kappa eps sum_j fc_j |row_j(J M^-1)|

(:func:`violation_bound`). W decreases wherever sqrt(a^2 + beta^2) > eps_b: W can rise only
inside the set {sqrt(a^2 + beta^2) <= eps_b}, and there at most at the rate eps_b. That set
shrinks to the origin with eps: near it a and beta are quadratic forms of X, and a < 0 where
beta = 0 (condition (8)), so sqrt(a^2 + beta^2) >= c |X|^2 for some c > 0 and the set lies
within |X| <= sqrt(eps_b / c) ~ sqrt(eps). Integrating, the mean of c |X|^2 over [0, T] is at
most eps_b + W(0) / T: the ultimate bound (in the mean) is |X|_rms <= sqrt(eps_b / c).
On the manipulator at home (fc_j = 0.05 N m, |r_j| = 3.14 /kg): eps_b = 0.262 eps [1/s, W's
units per second, eps in m] at rest. The tests check the vector-field bound by finite
differences with the worst admissible friction (and that it is reached to within a factor 2,
so it is not loose), and that along a run W never rises by more than eps_b dt per step.

What it gives up: inside the layer the robust term no longer dominates the worst stiction, so
the mechanism may rest where the torque the law spends, about 2 fc |s| / eps per joint, is
below the break-away torque: a position error of the order of eps. MuJoCo's dry friction is
soft and creeps, so in simulation it keeps converging, slowly.
"""

from __future__ import annotations

import math

import numpy as np

from clfadapt.taskspace.controller import TaskSpaceController

__all__ = ["KAPPA", "violation_bound"]

KAPPA = 0.27846454276107374  # max_u u (1 - tanh u)


def _kappa() -> float:
    """max_u u (1 - tanh u), by bisection on its derivative (the constant's check)."""
    lo, hi = 0.1, 2.0
    for _ in range(200):
        u = 0.5 * (lo + hi)
        d = 1.0 - math.tanh(u) - u / math.cosh(u) ** 2
        lo, hi = (u, hi) if d > 0.0 else (lo, u)
    u = 0.5 * (lo + hi)
    return u * (1.0 - math.tanh(u))


def violation_bound(ctrl: TaskSpaceController, M: np.ndarray, J: np.ndarray,
                    x2: np.ndarray) -> float:
    """eps_b = kappa sum_j fc_j m_j eps_j: how much W' may exceed -sqrt(a^2 + beta^2) with the
    smooth term at task-space mass M (2, 2), Jacobian J (k, 2) and velocity x2 (2,) [m/s].
    0 without a boundary layer or friction model."""
    fr, eps = ctrl.friction, ctrl.boundary_layer
    if fr is None or eps is None:
        return 0.0
    R = np.asarray(J, dtype=float) @ np.linalg.inv(np.asarray(M, dtype=float))  # rows r_j
    e = 2.0 * eps * np.hypot(R[:, 0], R[:, 1])
    m = 1.0 - np.abs(np.tanh((np.asarray(J) @ np.asarray(x2, dtype=float)) / fr.v_eps))
    return float(KAPPA * np.sum(fr.coulomb * m * e))
