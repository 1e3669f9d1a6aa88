"""Peer controllers for the task-space plant of eq. (31), behind one interface.

Every peer is a callable ``ctrl(st: TaskSpaceState, p: (2, 2)) -> TaskSpaceOutput`` exactly
like :class:`~clfadapt.taskspace.TaskSpaceController`: ``p`` is the controller's internal
adaptation state (an estimate of C for the adaptive peers; zeros, with zero rate, for the
non-adaptive ones) and ``TaskSpaceOutput.c_hat_dot`` its rate. V, a and beta are NaN where a
peer has no such quantity. Every peer has a ``torque_bound`` attribute (None unless stated)
and, only where it has a Lyapunov function, a ``W(V, c_hat, c_true)`` method.

The plant (eq. (31), task space, regulation to X1 = 0):

    M X2' = J^T tau - bias - C X2 + delta X2 - J^T f_fric,   X1' = X2,   |delta_i| <= N_i

The peers that command a task-space force F allocate it with the minimum-norm torque
``tau = J (J^T J)^-1 F`` (the least-|tau| solution of J^T tau = F, for k = 2 or 3 actuators).

Peers (``make_peer`` builds each at a scalar gain scale, for the fair comparison):

1. ``prop1``: :class:`TaskSpaceController` at its defaults (Proposition 1, worst-case rho).
2. ``paper-B``: ``TaskSpaceController(law="paper-B", torque_bound=b)``.
3. :class:`SlotineLi`: Slotine-Li adaptive control in task space (``slotine-li``: the
   Slotine-Li regressor qr'; ``slotine-li-x2``: certainty equivalence on C X2).
4. :class:`PDFriction`: PD with nominal friction and bias compensation (``pd``).
5. :class:`ComputedTorque`: computed torque with the exact C, a known-model bound
   (``computed-torque``).
6. :class:`Ref10`: the controller of the paper's reference [10], the closest well-defined
   reading of section 4's partial specification (see its docstring for every assumption):
   ``ref10-raw`` as specified (unbounded), ``ref10`` with a per-actuator torque bound (its
   torque cannot be brought down to prop1's by any scale of its P, see
   :func:`ref10_torque_floor`).

``SCALE_RULES`` says what the scalar scale of each is; ``DEFAULT_SCALES`` its default.

Written on Python floats, like the task-space controller: these run four times per RK4 step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clfadapt.control.clf import check_spd
from clfadapt.control.feedback import sontag_gain
from clfadapt.control.floatsum import fsum_lr
from clfadapt.control.saturation import TorqueBound
from clfadapt.control.synthesis import lyapunov_solve
from clfadapt.errors import ConfigurationError, ShapeError
from clfadapt.paper.constants import PAPER_N
from clfadapt.taskspace.controller import TaskSpaceController, TaskSpaceOutput
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.state import TaskSpaceState

NAN = float("nan")
ZERO_RATE = np.zeros((2, 2))
ZERO_RATE.setflags(write=False)

REF10_P = np.kron(np.array([[14.0, 5.0], [5.0, 3.0]]), np.eye(2))  # (4, 4), section 4, 2)
REF10_LAMBDAS = (-0.25, 2.0, 3.0)  # (Lambda1, Lambda2, Lambda3) / I: the default reading
REF10_LAMBDAS_LYAP_Q10 = (5.0 / 3.0, -11.0 / 3.0, 10.0 / 3.0)  # the Q = 10 I reconstruction


# -- shared pieces -----------------------------------------------------------------------------
def _gain2(value: float | np.ndarray, name: str) -> list[list[float]]:
    """A 2x2 gain as nested floats from a scalar (times I) or a (2, 2) array."""
    G = np.asarray(value, dtype=float)
    G = G * np.eye(2) if G.ndim == 0 else G
    if G.shape != (2, 2) or not np.all(np.isfinite(G)):
        raise ShapeError(f"{name} must be a scalar or a finite (2, 2) matrix, got {G.shape}")
    return G.tolist()


def _spd2(value: float | np.ndarray, name: str) -> np.ndarray:
    G = np.asarray(value, dtype=float)
    G = G * np.eye(2) if G.ndim == 0 else G
    G = check_spd(G, name)
    if G.shape != (2, 2):
        raise ShapeError(f"{name} must be a scalar or (2, 2), got {G.shape}")
    return G


def min_norm_torque(J: list[list[float]], fx: float, fy: float) -> list[float]:
    """tau = J (J^T J)^-1 F: the minimum-norm solution of J^T tau = F  # J: (k, 2) rows."""
    g11 = g12 = g22 = 0.0
    for r0, r1 in J:
        g11 += r0 * r0
        g12 += r0 * r1
        g22 += r1 * r1
    det = g11 * g22 - g12 * g12
    y1 = (g22 * fx - g12 * fy) / det
    y2 = (g11 * fy - g12 * fx) / det
    return [r0 * y1 + r1 * y2 for r0, r1 in J]


def _known_force(st: TaskSpaceState, J: list[list[float]],
                 friction: FrictionModel | None) -> tuple[float, float]:
    """bias + J^T f_nom(J X2): the known task-space force a compensating law adds [N], each
    joint's qd = J_j . X2 [rad/s] and f_nom = fc tanh(qd / v_eps) + b qd [N m] on Python
    floats (``math.tanh``, libm's, as the compiled step's: numpy's own ``tanh`` and ``J @
    X2`` round otherwise in the last bit), added to the bias joint by joint."""
    bx, by = st.bias.tolist()
    if friction is not None:
        x2x, x2y = st.x2.tolist()
        tanh, v_eps = math.tanh, friction.v_eps
        for (r0, r1), fc, b in zip(J, friction._coulomb, friction._viscous, strict=True):
            qd = r0 * x2x + r1 * x2y
            t = fc * tanh(qd / v_eps) + b * qd
            bx += r0 * t
            by += r1 * t
    return bx, by


# -- 3. Slotine-Li -----------------------------------------------------------------------------
@dataclass
class SlotineLi:
    """Slotine-Li adaptive control in task space, for regulation to X1 = 0.

        s = X2 + Lambda X1,   qr' = -Lambda X1,   qr'' = -Lambda X2     (s = X2 - qr')
        F = M qr'' + bias + J^T f_nom + Chat r - K_D s,   tau = J (J^T J)^-1 F
        Chat' = -Gamma s r^T

    with the regressor r = qr' (``regressor="qr"``, the Slotine-Li form: C multiplies the
    reference velocity) or r = X2 (``regressor="x2"``, certainty equivalence on the plant's
    own C X2 term).

    Derivation (constant M, delta = 0, exact friction): since J^T tau = F and
    M s' = M X2' - M qr'',

        qr:  M s' = Ctilde qr' - (K_D + C) s            (C X2 = C s + C qr')
        x2:  M s' = Ctilde X2 - K_D s                     (Ctilde = Chat - C)

    For V_SL = 1/2 s^T M s + 1/2 tr(Ctilde^T Gamma^-1 Ctilde),
    V_SL' = s^T Ctilde r + tr(Ctilde^T Gamma^-1 Chat') - s^T K s, and the cross term
    tr(Ctilde^T (s r^T + Gamma^-1 Chat')) vanishes exactly for Chat' = -Gamma s r^T. Then

        qr:  V_SL' = -s^T (K_D + C) s      <= 0 only if K_D + sym(C) >= 0
        x2:  V_SL' = -s^T K_D s            <= 0 for any K_D > 0

    The paper's C is a constant unknown matrix, not a Coriolis matrix: Mdot - 2C = -2C is not
    skew (sym(C1) has eigenvalues -0.41 and 5.41, sym(C2) -2.07 and 27.07), so the Slotine-Li
    form leaves -s^T C s, which K_D must dominate (K_D > 0.41 for C1, > 2.07 for C2). On the
    manipulator M = M(q) varies and V_SL' gains 1/2 s^T Mdot s; the standard law cancels it
    with the skew property of Mdot - 2 C_cor, using C_cor(q, qd) qr'. TaskSpaceState gives
    only the product bias = C_cor qd, not the matrix C_cor, so that cancellation is not
    available here: bias is compensated as a whole and 1/2 s^T Mdot s stays uncancelled; W is
    then not a Lyapunov function (it is one for constant M only).

    With delta != 0 the error dynamics gain delta X2; for a constant delta that is the same as
    the true C being C - delta, which the adaptation absorbs (then W measured against C is not
    the right W); a state-dependent delta is not covered.

    Args:
        lam: Lambda, scalar or (2, 2) with Lambda > 0.
        kd: K_D, scalar or SPD (2, 2).
        gamma: adaptation gain Gamma, scalar or SPD (2, 2).
        regressor: ``qr`` (default) or ``x2``.
        friction: nominal friction model to compensate; None = none.
    """

    lam: float | np.ndarray = 1.0
    kd: float | np.ndarray = 1.0
    gamma: float | np.ndarray = 1.0
    regressor: str = "qr"
    friction: FrictionModel | None = None
    torque_bound: None = None

    def __post_init__(self) -> None:
        if self.regressor not in ("qr", "x2"):
            raise ConfigurationError(f"unknown regressor {self.regressor!r} (qr or x2)")
        self._L = _gain2(self.lam, "Lambda")
        if np.min(np.linalg.eigvals(np.array(self._L)).real) <= 0:
            raise ConfigurationError("Lambda must have eigenvalues with positive real part")
        self._K = _spd2(self.kd, "K_D").tolist()
        self.gamma_matrix = _spd2(self.gamma, "Gamma")
        self.gamma_inv = np.linalg.inv(self.gamma_matrix)
        self._G = self.gamma_matrix.tolist()

    def __call__(self, st: TaskSpaceState, c_hat: np.ndarray) -> TaskSpaceOutput:
        x1x, x1y = st.x1.tolist()
        x2x, x2y = st.x2.tolist()
        (l11, l12), (l21, l22) = self._L
        qrx, qry = -(l11 * x1x + l12 * x1y), -(l21 * x1x + l22 * x1y)  # qr'
        ax, ay = -(l11 * x2x + l12 * x2y), -(l21 * x2x + l22 * x2y)  # qr''
        sx, sy = x2x - qrx, x2y - qry  # s = X2 + Lambda X1
        (m11, m12), (m21, m22) = st.M.tolist()
        J = st.J.tolist()
        bx, by = _known_force(st, J, self.friction)
        rx, ry = (qrx, qry) if self.regressor == "qr" else (x2x, x2y)
        (c11, c12), (c21, c22) = c_hat.tolist()
        (k11, k12), (k21, k22) = self._K
        fx = m11 * ax + m12 * ay + bx + c11 * rx + c12 * ry - (k11 * sx + k12 * sy)
        fy = m21 * ax + m22 * ay + by + c21 * rx + c22 * ry - (k21 * sx + k22 * sy)
        tau = min_norm_torque(J, fx, fy)
        (g11, g12), (g21, g22) = self._G
        e1, e2 = -(g11 * sx + g12 * sy), -(g21 * sx + g22 * sy)  # -Gamma s
        c_dot = np.array([[e1 * rx, e1 * ry], [e2 * rx, e2 * ry]])
        V = 0.5 * (sx * (m11 * sx + m12 * sy) + sy * (m21 * sx + m22 * sy))
        return TaskSpaceOutput(np.array(tau), c_dot, V, NAN, NAN, False)

    def W(self, V: float, c_hat: np.ndarray, c_true: np.ndarray) -> float:
        """V_SL = 1/2 s^T M s + 1/2 tr(Ctilde^T Gamma^-1 Ctilde) (V = 1/2 s^T M s)."""
        E = c_hat - c_true
        return V + 0.5 * float(np.sum(E * (self.gamma_inv @ E)))


# -- 4. PD with nominal friction compensation --------------------------------------------------
@dataclass
class PDFriction:
    """F = -Kp X1 - Kd X2 + bias + J^T f_nom(J X2),  tau = J (J^T J)^-1 F. Not adaptive.

    No Lyapunov function is claimed: the energy 1/2 X2^T M X2 + 1/2 X1^T Kp X1 has
    derivative -X2^T (Kd + C - delta) X2, which is sign-definite only if Kd + sym(C) > delta
    (a condition on the unknown C), so V, a, beta are NaN and there is no W.
    """

    kp: float | np.ndarray = 1.0
    kd: float | np.ndarray = 2.0
    friction: FrictionModel | None = None
    torque_bound: None = None

    def __post_init__(self) -> None:
        self._Kp = _gain2(self.kp, "Kp")
        self._Kd = _gain2(self.kd, "Kd")

    def __call__(self, st: TaskSpaceState, p: np.ndarray) -> TaskSpaceOutput:
        x1x, x1y = st.x1.tolist()
        x2x, x2y = st.x2.tolist()
        J = st.J.tolist()
        bx, by = _known_force(st, J, self.friction)
        (p11, p12), (p21, p22) = self._Kp
        (d11, d12), (d21, d22) = self._Kd
        fx = bx - (p11 * x1x + p12 * x1y) - (d11 * x2x + d12 * x2y)
        fy = by - (p21 * x1x + p22 * x1y) - (d21 * x2x + d22 * x2y)
        return TaskSpaceOutput(np.array(min_norm_torque(J, fx, fy)), ZERO_RATE, NAN, NAN, NAN,
                               False)


# -- 5. computed torque with the exact C -------------------------------------------------------
@dataclass
class ComputedTorque:
    """F = M (-Kp X1 - Kd X2) + bias + C X2 + J^T f_nom(J X2) with the TRUE C (an oracle).

    With delta = 0 and exact friction the closed loop is X1'' = -Kp X1 - Kd X2 exactly; for
    Kp = omega^2 I, Kd = 2 omega I each axis is x(t) = (x0 + (v0 + omega x0) t) exp(-omega t).
    W = X^T P X with A^T P + P A = -I, A = [[0, I], [-Kp, -Kd]]: a strict Lyapunov function
    of the nominal closed loop (delta = 0); it does not depend on the estimate (there is none).
    """

    c_true: np.ndarray
    kp: float | np.ndarray = 1.0
    kd: float | np.ndarray = 2.0
    friction: FrictionModel | None = None
    torque_bound: None = None

    def __post_init__(self) -> None:
        C = np.asarray(self.c_true, dtype=float)
        if C.shape != (2, 2):
            raise ShapeError(f"c_true must be (2, 2), got {C.shape}")
        self._C = C.tolist()
        self._Kp = _gain2(self.kp, "Kp")
        self._Kd = _gain2(self.kd, "Kd")
        A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.array(self._Kp), -np.array(self._Kd)]])
        if np.max(np.linalg.eigvals(A).real) >= 0:
            raise ConfigurationError("Kp, Kd do not make [[0, I], [-Kp, -Kd]] Hurwitz")
        self.P = lyapunov_solve(A, np.eye(4))
        self._P = self.P.tolist()

    def __call__(self, st: TaskSpaceState, p: np.ndarray) -> TaskSpaceOutput:
        x1x, x1y = st.x1.tolist()
        x2x, x2y = st.x2.tolist()
        J = st.J.tolist()
        bx, by = _known_force(st, J, self.friction)
        (p11, p12), (p21, p22) = self._Kp
        (d11, d12), (d21, d22) = self._Kd
        ux = -(p11 * x1x + p12 * x1y) - (d11 * x2x + d12 * x2y)
        uy = -(p21 * x1x + p22 * x1y) - (d21 * x2x + d22 * x2y)
        (m11, m12), (m21, m22) = st.M.tolist()
        (c11, c12), (c21, c22) = self._C
        fx = m11 * ux + m12 * uy + bx + c11 * x2x + c12 * x2y
        fy = m21 * ux + m22 * uy + by + c21 * x2x + c22 * x2y
        X = (x1x, x1y, x2x, x2y)
        V = fsum_lr(X[i] * fsum_lr(self._P[i][j] * X[j] for j in range(4)) for i in range(4))
        return TaskSpaceOutput(np.array(min_norm_torque(J, fx, fy)), ZERO_RATE, V, NAN, NAN,
                               False)

    def W(self, V: float, c_hat: np.ndarray, c_true: np.ndarray) -> float:
        """W = X^T P X (no estimate)."""
        return V


# -- 6. the controller of reference [10] -------------------------------------------------------
@dataclass
class Ref10:
    """The controller of the paper's reference [10]: Theorem 1 with section 4's g_n and h = 1.

    Section 4, 2) gives only g_n(X) = [[L1 X1, 0], [L2 X1 + L3 X2, -M^-1 X2bar]], h(X) = 1,
    K_theta = (I 0 0 0; 0 I 0 M^-1 C) and P = [[14I, 5I], [5I, 3I]]. As printed it is not
    well defined, and this class implements the closest reading that is:

    - **Shapes.** Theorem 1 needs g_n K_theta h in R^{n x 1}, n = 4. With h = 1 (1 x 1),
      K_theta must be a column; the printed K_theta (4 x 8) is the proposed controller's,
      copied, and no g_n makes g_n K_theta h a 4-vector with it. Reading: K_theta = (1; vec C)
      in R^5 and X2bar = I_2 kron X2^T (2 x 4, the regressor with X2bar vec C = C X2, vec
      row-major), so g_n is 4 x 5 and g_n K_theta = (L1 X1; L2 X1 + L3 X2 - M^-1 C X2).
      (The printed M^-1 C in K_theta would give M^-2 C with the M^-1 in g_n; identical for
      the paper's M = I.) The entry 1 of K_theta is known and not adapted, as Proposition 1
      keeps the I of its K_theta = (I Theta) known.
    - **Update law (12)**, K' = (h L_{g_n} V)^T, on the vec C part: Chat' = -Gamma w X2^T with
      w = M^-1 v2 and V_x = (v1, v2) = 2 P X (the same form as the proposed law, other P).
    - **a and u** (Theorem 1): a = V_x g_n Khat h = v1 . L1 X1 + v2 . (L2 X1 + L3 X2)
      - w . (Chat X2) [+ w . (-bias - J^T f_nom): the known drift, zero on the paper's
      plant], beta = |L_g V|^2, L_g V = (J w)^T, tau = -p_s(a, beta) J w (eq. (10)-(11)).
    - **Condition (5)** V_x f_s <= 0 with f_s = f + Theta F + e n - g_n K h. Here
      f_s = (X2 - L1 X1 ; -L2 X1 - L3 X2 + M^-1 delta X2) = A_s(delta) X, linear in X. There
      is no robust term in a: delta can only be covered through (5), which must then hold
      for every admissible delta (the worst-case reading of (5) with (7)): the LMI
      A_s(d)^T P + P A_s(d) <= 0 at the vertices d = (+-N1, +-N2) of the box.
    - **Condition (8)**: on {L_g V = 0}, i.e. v2 = 0, a = 2 X1^T S L1 X1 with S = P11 - P12
      P22^-1 P21 > 0 (the Schur complement; 17/3 I here), whatever Chat is. So (8) holds
      strictly iff L1 < 0 (for L1 = l1 I: a = -sigma_8 V there with sigma_8 = -2 l1). With
      L1 = 0 it holds only with a = 0: u stays bounded near the set (a vanishes linearly in
      L_g V) but is discontinuous across it, and W' <= V_x f_s < 0 there comes from (5)
      alone. With L1 > 0, a > 0 on the set and u is unbounded near it, exactly as for paper-B.
    - **The Lambdas** are not given. Default (-1/4, 2, 3) (times I): (5) holds for every
      admissible delta with the printed P and the paper's N with decay margin sigma_5 = 0.50
      (V_x f_s <= -sigma_5 V, at M = I), and (8) strictly with sigma_8 = 0.5: both margins
      equal. Strict (5) forces a > 0 wherever the drift vanishes (a = -V_x f_s at X2 = 0), so
      from rest ref10 must spend |tau(0)| >= 2 a / |L_g V| whatever the scale of P
      (:func:`ref10_torque_floor`); the settling time hardly depends on the choice (2.74-2.86
      s on C1 for the feasible Lambdas tried by scripts/check_paper_claims.py).
      The other reading that ties the given P to the Lambdas -- P solves the Lyapunov equation
      A_s^T P + P A_s = -Q with the paper's Q = 10 I, as in the first example -- gives
      (5/3, -11/3, 10/3) (``REF10_LAMBDAS_LYAP_Q10``): (5) holds (sigma = 0.11 over the box)
      but L1 > 0 violates (8), so that reading needs a torque bound.

    W = V + 1/2 tr(Ctilde^T Gamma^-1 Ctilde) (eq. (13)), non-increasing along the closed loop
    wherever (5) holds.

    Args:
        P: SPD (4, 4); default REF10_P.
        lambdas: (L1, L2, L3), scalars (times I) or (2, 2) matrices.
        gamma: adaptation gain, scalar or SPD (2, 2).
        N: box bounds on delta (used by :meth:`conditions`).
        torque_bound: None, or a per-actuator bound (needed when L1 > 0).
        friction: nominal friction model; None = none.
    """

    P: np.ndarray = field(default_factory=lambda: REF10_P.copy())
    lambdas: tuple[Any, Any, Any] = REF10_LAMBDAS
    gamma: float | np.ndarray = 1.0
    N: np.ndarray = field(default_factory=lambda: PAPER_N.copy())
    torque_bound: float | None = None
    friction: FrictionModel | None = None

    def __post_init__(self) -> None:
        self.P = check_spd(self.P)
        if self.P.shape != (4, 4):
            raise ShapeError(f"P has shape {self.P.shape}, expected (4, 4)")
        if len(self.lambdas) != 3:
            raise ConfigurationError("lambdas must be (Lambda1, Lambda2, Lambda3)")
        self._L = [_gain2(L, f"Lambda{i + 1}") for i, L in enumerate(self.lambdas)]
        self.gamma_matrix = _spd2(self.gamma, "Gamma")
        self.gamma_inv = np.linalg.inv(self.gamma_matrix)
        self._G = self.gamma_matrix.tolist()
        self._P = self.P.tolist()
        self._bound = TorqueBound.parse(self.torque_bound)
        self.N = np.asarray(self.N, dtype=float)

    def __call__(self, st: TaskSpaceState, c_hat: np.ndarray) -> TaskSpaceOutput:
        x1x, x1y = st.x1.tolist()
        x2x, x2y = st.x2.tolist()
        X = (x1x, x1y, x2x, x2y)
        v = [2.0 * (r[0] * x1x + r[1] * x1y + r[2] * x2x + r[3] * x2y) for r in self._P]
        V = 0.5 * (v[0] * x1x + v[1] * x1y + v[2] * x2x + v[3] * x2y)
        (m11, m12), (_, m22) = st.M.tolist()
        det = m11 * m22 - m12 * m12
        w1 = (m22 * v[2] - m12 * v[3]) / det
        w2 = (m11 * v[3] - m12 * v[2]) / det
        J = st.J.tolist()
        lgv = [r[0] * w1 + r[1] * w2 for r in J]
        beta = fsum_lr(g * g for g in lgv)
        (a11, a12), (a21, a22) = self._L[0]
        (b11, b12), (b21, b22) = self._L[1]
        (e11, e12), (e21, e22) = self._L[2]
        g1x = a11 * X[0] + a12 * X[1]  # Lambda1 X1
        g1y = a21 * X[0] + a22 * X[1]
        g2x = b11 * X[0] + b12 * X[1] + e11 * X[2] + e12 * X[3]  # Lambda2 X1 + Lambda3 X2
        g2y = b21 * X[0] + b22 * X[1] + e21 * X[2] + e22 * X[3]
        (c11, c12), (c21, c22) = c_hat.tolist()
        bx, by = _known_force(st, J, self.friction)
        a = v[0] * g1x + v[1] * g1y + v[2] * g2x + v[3] * g2y
        a -= w1 * (c11 * x2x + c12 * x2y + bx) + w2 * (c21 * x2x + c22 * x2y + by)
        p = sontag_gain(a, beta)
        tau = [-p * g for g in lgv]
        tau, saturated = (tau, False) if self._bound is None else self._bound.scale(tau)
        (g11, g12), (g21, g22) = self._G
        r1, r2 = -(g11 * w1 + g12 * w2), -(g21 * w1 + g22 * w2)
        c_dot = np.array([[r1 * x2x, r1 * x2y], [r2 * x2x, r2 * x2y]])
        return TaskSpaceOutput(np.array(tau), c_dot, V, a, beta, saturated)

    def W(self, V: float, c_hat: np.ndarray, c_true: np.ndarray) -> float:
        """W = V + 1/2 tr((Chat - C)^T Gamma^-1 (Chat - C)) (eq. (13) with the gain)."""
        E = c_hat - c_true
        return V + 0.5 * float(np.sum(E * (self.gamma_inv @ E)))

    def terms(self, x: np.ndarray, M: np.ndarray, J: np.ndarray,
              c_hat: np.ndarray | None = None) -> tuple[float, np.ndarray, float]:
        """(a, L_g V, V) at x  # (4,) for fixed M, J (for check_clf_conditions)."""
        st = TaskSpaceState(x[:2], x[2:], M, J, np.zeros(2))
        out = self(st, np.zeros((2, 2)) if c_hat is None else c_hat)
        lgv = J @ np.linalg.solve(M, 2.0 * (self.P[2:] @ x))
        return out.a, lgv, out.V

    def f_s_matrix(self, d: np.ndarray, M: np.ndarray | None = None) -> np.ndarray:
        """A_s(d) with f_s = A_s X for delta = diag(d)  # (4, 4)."""
        M = np.eye(2) if M is None else np.asarray(M, dtype=float)
        L1, L2, L3 = (np.array(L) for L in self._L)
        return np.block([[-L1, np.eye(2)],
                         [-L2, -L3 + np.linalg.solve(M, np.diag(np.asarray(d, dtype=float)))]])

    def conditions(self, M: np.ndarray | None = None) -> dict[str, float]:
        """The margins of Assumption 1 for this reading, at mass M (default I).

        ``sigma_5``: the largest sigma with V_x f_s <= -sigma V for every delta in the box
        (> 0: (5) holds strictly; it is checked at the box's vertices, which suffices because
        V_x f_s is affine in delta). ``schur_a8``: max over |X1| = 1 of a on {L_g V = 0}
        (< 0: (8) holds; 0: holds non-strictly; > 0: fails).
        """
        Lc = np.linalg.cholesky(self.P)
        Li = np.linalg.inv(Lc)
        sigma = math.inf
        for s1 in (-1.0, 1.0):
            for s2 in (-1.0, 1.0):
                A = self.f_s_matrix(np.array([s1, s2]) * self.N, M)
                S = A.T @ self.P + self.P @ A
                sigma = min(sigma, -float(np.max(np.linalg.eigvalsh(Li @ S @ Li.T))))
        P11, P12, P22 = self.P[:2, :2], self.P[:2, 2:], self.P[2:, 2:]
        Sch = P11 - P12 @ np.linalg.solve(P22, P12.T)
        L1 = np.array(self._L[0])
        H = Sch @ L1
        a8 = 2.0 * float(np.max(np.linalg.eigvalsh(0.5 * (H + H.T))))
        return {"sigma_5": sigma, "schur_a8": a8}


# -- building peers at a gain scale, for the fair comparison -----------------------------------
PEERS = ("prop1", "paper-B", "slotine-li", "slotine-li-x2", "pd", "computed-torque", "ref10",
         "ref10-raw")
UNTUNED = ("prop1", "ref10-raw")
SCALE_RULES = {
    "prop1": "not tuned (the reference): TaskSpaceController() at its defaults",
    "paper-B": "scale = the per-actuator torque bound b [N m] (its only free gain)",
    "slotine-li": "scale = omega [1/s]: Lambda = omega I, K_D = omega I, Gamma = I fixed",
    "slotine-li-x2": "scale = omega [1/s]: Lambda = omega I, K_D = omega I, Gamma = I fixed",
    "pd": "scale = omega [1/s]: Kp = omega^2 I, Kd = 2 omega I (zeta = 1 for M = I)",
    "computed-torque": "scale = omega [1/s]: Kp = omega^2 I, Kd = 2 omega I (zeta = 1)",
    "ref10": "scale = the per-actuator torque bound b [N m] at the printed P (like paper-B): "
             "no scale of P reaches prop1's peak (see ref10_torque_floor)",
    "ref10-raw": "not tuned: Ref10() as specified (printed P, Gamma = I, no bound)",
}
DEFAULT_SCALES = {"paper-B": 50.0, "slotine-li": 1.0, "slotine-li-x2": 1.0, "pd": 1.0,
                  "computed-torque": 1.0, "ref10": 50.0}


def ref10_torque_floor(x0: np.ndarray, J: np.ndarray, lambdas: tuple[Any, Any, Any] = REF10_LAMBDAS,
                       P: np.ndarray = REF10_P) -> float:
    """|tau(0)| of Ref10 from rest at X1 = x0 with M = I, Chat = 0, in the limit of V -> k V,
    k -> 0: the least initial torque any scale of P gives (2 a / |L_g V| for a > 0).

    With X2 = 0 the drift vanishes, so a = -V_x f_s >= sigma_5 V > 0 where (5) holds
    strictly, and |tau| = A + sqrt(A^2 + k^2 L^2) with A = a / L, L = |L_g V|: |tau(0)| >= 2A
    whatever k is.
    """
    x = np.concatenate((np.asarray(x0, dtype=float)[:2], np.zeros(2)))
    ctrl = Ref10(P=P, lambdas=lambdas)
    a, lgv, _ = ctrl.terms(x, np.eye(2), np.asarray(J, dtype=float))
    return 2.0 * max(a, 0.0) / float(np.linalg.norm(lgv))


def make_peer(name: str, scale: float | None = None, c_true: np.ndarray | None = None,
              friction: FrictionModel | None = None, gamma: float = 1.0) -> Any:
    """The peer ``name`` at gain scale ``scale`` (see SCALE_RULES; None = DEFAULT_SCALES).

    ``c_true`` is needed by ``computed-torque`` only (it is the known-model oracle);
    ``friction`` is the nominal friction model every peer compensates (None = none);
    ``gamma`` the adaptation gain of the adaptive ones (1 in the paper's units; the
    manipulator's scenarios use 1e4, the same gain in metres).
    """
    if name == "prop1":
        return TaskSpaceController(gamma=gamma, friction=friction)
    if name == "ref10-raw":
        return Ref10(gamma=gamma, friction=friction)
    if name not in PEERS:
        raise ConfigurationError(f"unknown peer {name!r} (choose from {', '.join(PEERS)})")
    k = DEFAULT_SCALES[name] if scale is None else float(scale)
    if not k > 0:
        raise ConfigurationError(f"gain scale must be positive, got {scale}")
    if name == "paper-B":
        return TaskSpaceController(law="paper-B", torque_bound=k, gamma=gamma, friction=friction)
    if name in ("slotine-li", "slotine-li-x2"):
        return SlotineLi(lam=k, kd=k, gamma=gamma, friction=friction,
                         regressor="qr" if name == "slotine-li" else "x2")
    if name == "pd":
        return PDFriction(kp=k * k, kd=2.0 * k, friction=friction)
    if name == "computed-torque":
        if c_true is None:
            raise ConfigurationError("computed-torque needs c_true (the known-model oracle)")
        return ComputedTorque(c_true=c_true, kp=k * k, kd=2.0 * k, friction=friction)
    return Ref10(torque_bound=k, gamma=gamma, friction=friction)


def gains_text(name: str, scale: float | None, gamma: float = 1.0) -> str:
    """The gains ``make_peer(name, scale, gamma=gamma)`` uses, in words."""
    k = DEFAULT_SCALES.get(name, 1.0) if scale is None else float(scale)
    g = "I" if gamma == 1.0 else f"{gamma:.4g} I"
    if name == "prop1":
        return f"P = [[2I, I], [I, 3I]], Gamma = {g}, worst-case rho (defaults)"
    if name == "paper-B":
        return f"torque bound b = {k:.4g} N m per actuator, B = paper's, Gamma = {g}"
    if name in ("slotine-li", "slotine-li-x2"):
        return f"Lambda = {k:.4g} I, K_D = {k:.4g} I, Gamma = {g}"
    if name in ("pd", "computed-torque"):
        return f"Kp = {k * k:.4g} I, Kd = {2 * k:.4g} I"
    if name == "ref10":
        return (f"torque bound b = {k:.4g} N m per actuator, P = [[14I, 5I], [5I, 3I]], "
                f"Gamma = {g}, Lambdas = {REF10_LAMBDAS} I")
    if name == "ref10-raw":
        return f"P = [[14I, 5I], [5I, 3I]], Gamma = {g}, Lambdas = {REF10_LAMBDAS} I, no bound"
    raise ConfigurationError(f"unknown peer {name!r}")
