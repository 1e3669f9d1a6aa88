"""The paper's section-4 controller in task space, for any plant that yields a TaskSpaceState.

The plant (eq. (30)-(31)) with X1 = q - q_d, X2 = qdot:

    X1' = X2
    X2' = M^-1 ( -bias - C X2 - J^T f_fric + J^T tau + delta X2 ),  delta = diag(d), |d_i| <= N_i

In the form of eq. (3): f = (X2 ; M^-1 (-bias - J^T f_nom)), Theta F = (0 ; -M^-1 C X2),
e delta = (0 ; M^-1 delta X2) with n(X) = N X2 (box of eq. (17)), g = (0 ; M^-1 J^T).
``bias`` is the known task-space Coriolis/centrifugal force (0 for the paper's reduced plant)
and ``f_nom`` the nominal friction model of the active joints (0 unless given).

For V = X^T P X with V_x = (v1, v2) and w = M^-1 v2 (so L_e V = w^T):

    L_f V = v1 . X2 + w . (-bias - J^T f_nom)
    L_{Chat} V = -w . (Chat X2)                   (L_{Thetahat F} V in C coordinates)
    L_g V = (J w)^T                               # (k,)
    rho   = sum_i |w_i| N_i |X2_i|  (worst-case)   or   w . (N X2)  (paper)
    a     = L_f V + L_{Chat} V + rho  [+ V_x B X  for paper-B]
    tau   = -p_s(a, beta) J w,   beta = |J w|^2   (eq. (10)-(11))
    Chat' = -Gamma w X2^T                          (= -2 Gamma M^-1 s X2^T for the paper's P)

Redundancy: tau lies along (L_g V)^T = J w, i.e. in the range of J. Among all tau giving the
same task-space force J^T tau it is the minimum-norm one (the minimum-norm solution of
J^T tau = F is J (J^T J)^-1 F, also in range(J)); Sontag's formula needs no extra allocation.

The arithmetic is written out on Python floats: for 2x2 blocks that is several times faster
than numpy calls, and this runs every physics step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from clfadapt.control.clf import check_spd
from clfadapt.control.controller import Law
from clfadapt.control.robust import RobustTerm
from clfadapt.control.saturation import TorqueBound
from clfadapt.errors import ConfigurationError, ShapeError
from clfadapt.paper.constants import PAPER_B, PAPER_N, PAPER_P
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.state import TaskSpaceState

_WORST_CASE, _PAPER = RobustTerm.WORST_CASE, RobustTerm.PAPER


class TaskSpaceOutput(NamedTuple):
    """One evaluation of the task-space controller."""

    tau: np.ndarray  # (k,) actuator torques
    c_hat_dot: np.ndarray  # (2, 2) adaptation rate Chat'
    V: float  # CLF value
    a: float  # Sontag's a
    beta: float  # |L_g V|^2
    saturated: bool  # the torque bound scaled tau down


LawFloats = Callable[..., tuple[list[float], float, float, float, float, float, float, float,
                                bool]]
"""(x1x, x1y, x2x, x2y, M, J, bias, c11, c12, c21, c22)
-> (tau, d11, d12, d21, d22, V, a, beta, saturated), with Chat' = [[d11, d12], [d21, d22]]."""


@runtime_checkable
class FloatKernel(Protocol):
    """A controller whose law can also run on Python floats, for the hot loops.

    ``law_floats(x1x, x1y, x2x, x2y, M, J, bias, c11, c12, c21, c22)`` takes the state,
    ``M`` (2, 2), ``J`` (k, 2) and ``bias`` (2,) as nested lists and Chat's entries, and returns
    ``(tau (k,), d11, d12, d21, d22, V, a, beta, saturated)`` with
    ``Chat' = [[d11, d12], [d21, d22]]`` (for the paper's law ``Chat' = r X2^T``). A class
    that implements it promises that ``__call__`` gives the
    same numbers (``tests/test_hot_path.py`` checks it bit for bit for
    :class:`TaskSpaceController`). The loops choose it through :func:`float_kernel`, never by
    looking at which methods a class overrides: a subclass that changes ``__call__`` must
    change ``law_floats`` too, or set ``law_floats = None`` to opt out.
    """

    law_floats: LawFloats


def float_kernel(controller: object) -> LawFloats | None:
    """The controller's float kernel (:class:`FloatKernel`), or None if it offers none."""
    law = getattr(controller, "law_floats", None)
    return law if callable(law) else None


@dataclass
class TaskSpaceController:
    """CLF robust adaptive controller for the task-space plant of eq. (31).

    Args:
        P: SPD matrix of V = X^T P X  # (4, 4); default the paper's [[2I, I], [I, 3I]].
        N: box bounds on delta  # (2,).
        gamma: adaptation gain Gamma, scalar or SPD (2, 2).
        law: ``prop1`` (default) or ``paper-B`` (needs B and torque_bound).
        robust: ``worst-case`` (default), ``paper`` or ``none``.
        B: margin matrix of paper-B  # (4, 4); default the paper's.
        torque_bound: per-actuator bound [N m], scalar or (k,); None = unbounded.
        friction: nominal friction model for compensation in f(x); None = none.
        boundary_layer: width eps [m] of a smooth friction robust term (against chatter); None
            = the exact term. See :mod:`clfadapt.taskspace.boundary_layer` for the law and its
            ultimate bound.
    """

    P: np.ndarray = field(default_factory=lambda: PAPER_P.copy())
    N: np.ndarray = field(default_factory=lambda: PAPER_N.copy())
    gamma: float | np.ndarray = 1.0
    law: str | Law = Law.PROP1
    robust: str | RobustTerm = RobustTerm.WORST_CASE
    B: np.ndarray | None = None
    torque_bound: float | np.ndarray | None = None
    friction: FrictionModel | None = None
    boundary_layer: float | None = None

    def __post_init__(self) -> None:
        self.P = check_spd(self.P)
        if self.P.shape != (4, 4):
            raise ShapeError(f"P has shape {self.P.shape}, expected (4, 4)")
        self.N = np.asarray(self.N, dtype=float)
        if self.N.shape != (2,) or np.any(self.N < 0):
            raise ConfigurationError(f"N must be two non-negative bounds, got {self.N}")
        self.law = Law.parse(self.law)
        self.robust = RobustTerm.parse(self.robust)
        G = np.asarray(self.gamma, dtype=float)
        G = G * np.eye(2) if G.ndim == 0 else G
        self.gamma_matrix = check_spd(G, "Gamma")
        if self.gamma_matrix.shape != (2, 2):
            raise ShapeError(f"Gamma has shape {G.shape}, expected () or (2, 2)")
        self.gamma_inv = np.linalg.inv(self.gamma_matrix)
        if self.law is Law.PAPER_B:
            self.B = PAPER_B.copy() if self.B is None else np.asarray(self.B, dtype=float)
            if self.B.shape != (4, 4):
                raise ShapeError(f"B has shape {self.B.shape}, expected (4, 4)")
            if self.torque_bound is None:
                raise ConfigurationError(
                    "law paper-B needs an explicit torque bound: its a > 0 on {L_g V = 0} "
                    "commands unbounded torque near that set"
                )
        self._bound = TorqueBound.parse(self.torque_bound)
        self._bl2 = None  # 2 eps: eps_j = 2 eps |row_j(J M^-1)|
        if self.boundary_layer is not None:
            if not (math.isfinite(self.boundary_layer) and self.boundary_layer > 0.0):
                raise ConfigurationError(
                    f"boundary layer must be a positive width [m], got {self.boundary_layer}")
            self._bl2 = 2.0 * float(self.boundary_layer)
        # float copies for the hot path
        self._Pf = tuple(float(v) for v in self.P.reshape(-1))
        self._PB2f = (None if self.law is not Law.PAPER_B
                      else tuple(float(v) for v in (self.P @ self.B).reshape(-1)))
        self._N1, self._N2 = (float(v) for v in self.N)
        self._Gf = tuple(float(v) for v in self.gamma_matrix.reshape(-1))
        self._Gif = tuple(float(v) for v in self.gamma_inv.reshape(-1))

    # -- the law ------------------------------------------------------------------------
    def __call__(self, st: TaskSpaceState, c_hat: np.ndarray) -> TaskSpaceOutput:
        """tau and Chat' for the task-space state ``st`` and the estimate ``c_hat``  # (2, 2)."""
        x1x, x1y = st.x1.tolist()
        x2x, x2y = st.x2.tolist()
        (c11, c12), (c21, c22) = c_hat.tolist()
        tau, d11, d12, d21, d22, V, a, beta, saturated = self.law_floats(
            x1x, x1y, x2x, x2y, st.M.tolist(), st.J.tolist(), st.bias.tolist(),
            c11, c12, c21, c22,
        )
        c_dot = np.array([[d11, d12], [d21, d22]])
        return TaskSpaceOutput(np.array(tau), c_dot, V, a, beta, saturated)

    def law_floats(
        self, x1x: float, x1y: float, x2x: float, x2y: float, M: list[list[float]],
        J: list[list[float]], bias: list[float], c11: float, c12: float, c21: float, c22: float,
    ) -> tuple[list[float], float, float, float, float, float, float, float, bool]:
        """The law on floats: (tau (k,), Chat' (4 floats, row-major), V, a, beta, saturated).

        Chat' = -Gamma w X2^T = r X2^T with r = -Gamma w.

        ``M`` (2, 2), ``J`` (k, 2) and ``bias`` (2,) as nested lists: the
        :class:`FloatKernel` protocol. ``__call__`` wraps it; the loops call it directly
        (same arithmetic, so the same bits).
        """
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
        lgv = []  # L_g V = (J w)^T, (k,)
        beta = 0.0
        rho_f = 0.0  # robust bound on the friction mismatch, matched through L_g V
        fr = self.friction
        if fr is None:
            for jx, jy in J:
                g = jx * w1 + jy * w2
                lgv.append(g)
                beta += g * g
        elif self._bl2 is not None:  # the smooth robust term (taskspace.boundary_layer)
            v_eps = fr.v_eps
            tanh = math.tanh
            bl2 = self._bl2
            for (jx, jy), fc, b in zip(J, fr._coulomb, fr._viscous, strict=True):
                g = jx * w1 + jy * w2
                lgv.append(g)
                beta += g * g
                qd = jx * x2x + jy * x2y
                th = tanh(qd / v_eps)
                t = fc * th + b * qd
                fx -= jx * t
                fy -= jy * t
                e = bl2 * math.hypot((jx * m22 - jy * m12) / det, (jy * m11 - jx * m12) / det)
                if e > 0.0:
                    rho_f += g * tanh(g / e) * fc * (1.0 - (th if th >= 0.0 else -th))
        else:
            v_eps = fr.v_eps
            tanh = math.tanh
            for (jx, jy), fc, b in zip(J, fr._coulomb, fr._viscous, strict=True):
                g = jx * w1 + jy * w2
                lgv.append(g)
                beta += g * g
                qd = jx * x2x + jy * x2y
                th = tanh(qd / v_eps)
                t = fc * th + b * qd
                fx -= jx * t
                fy -= jy * t
                rho_f += (g if g >= 0.0 else -g) * fc * (1.0 - (th if th >= 0.0 else -th))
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
        q = self._PB2f
        if q is not None:  # paper-B margin V_x B X = 2 X^T P B X
            s0 = q[0] * x1x + q[1] * x1y + q[2] * x2x + q[3] * x2y
            s1 = q[4] * x1x + q[5] * x1y + q[6] * x2x + q[7] * x2y
            s2 = q[8] * x1x + q[9] * x1y + q[10] * x2x + q[11] * x2y
            s3 = q[12] * x1x + q[13] * x1y + q[14] * x2x + q[15] * x2y
            a += 2.0 * (x1x * s0 + x1y * s1 + x2x * s2 + x2y * s3)
        # p = sontag_gain(a, beta), inlined (same arithmetic)
        if beta <= 0.0:
            p = 0.0
        else:
            rr = math.hypot(a, beta)
            p = (a + rr) / beta if a >= 0.0 else beta / (rr - a)
        p = -p
        tau = [p * g for g in lgv]  # -p_s L_g V
        saturated = False
        if self._bound is not None:
            tau, saturated = self._bound.scale(tau)
        g11, g12, g21, g22 = self._Gf
        r1 = -(g11 * w1 + g12 * w2)  # r = -Gamma w
        r2 = -(g21 * w1 + g22 * w2)
        return (tau, r1 * x2x, r1 * x2y, r2 * x2x, r2 * x2y, V, a, beta, saturated)

    # -- what the theory says about it --------------------------------------------------
    def W(self, V: float, c_hat: np.ndarray, c_true: np.ndarray) -> float:
        """W = V + 1/2 tr((Chat - C)^T Gamma^-1 (Chat - C)) (eq. (13) with the gain)."""
        if (type(c_hat) is not np.ndarray or c_hat.shape != (2, 2)
                or type(c_true) is not np.ndarray or c_true.shape != (2, 2)):
            E = c_hat - c_true
            return V + 0.5 * float(np.sum(E * (self.gamma_inv @ E)))
        # on floats (every step of a run)
        (h11, h12), (h21, h22) = c_hat.tolist()
        (t11, t12), (t21, t22) = c_true.tolist()
        e11, e12, e21, e22 = h11 - t11, h12 - t12, h21 - t21, h22 - t22
        g11, g12, g21, g22 = self._Gif
        return V + 0.5 * (e11 * (g11 * e11 + g12 * e21) + e12 * (g11 * e12 + g12 * e22)
                          + e21 * (g21 * e11 + g22 * e21) + e22 * (g21 * e12 + g22 * e22))

    def terms(
        self, x: np.ndarray, M: np.ndarray, J: np.ndarray, c_hat: np.ndarray | None = None
    ) -> tuple[float, np.ndarray, float]:
        """(a, L_g V, V) at the full state x  # (4,) for fixed M, J: what the checker samples."""
        st = TaskSpaceState(x[:2], x[2:], M, J, np.zeros(2))
        out = self(st, np.zeros((2, 2)) if c_hat is None else c_hat)
        v2 = 2.0 * (self.P[2:] @ x)
        lgv = J @ np.linalg.solve(M, v2)
        return out.a, lgv, out.V
