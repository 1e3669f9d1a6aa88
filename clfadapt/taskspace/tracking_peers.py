"""The peers of the tracking law on the same references: computed torque with the true C,
PD+ (augmented PD: PD with the model feedforward) and Slotine-Li, each a
:class:`~clfadapt.taskspace.tracking.TrackingKernel`.

The plant in error coordinates (:mod:`clfadapt.taskspace.tracking`, (T1)), with
bias = C_cor(x, xdot) xdot the known Coriolis force (gravity is off in both models; the laws
below are written with bias - C_cor v so that a gravity term would be compensated too):

    M X2' = J^T tau - bias - C xdot + delta xdot - J^T f_fric - M xdd_d,   xdot = X2 + xdot_d

Every peer commands a task force F and allocates it with minimum norm,
tau = J (J^T J)^-1 F, and compensates the nominal friction J^T f_nom(J xdot) as prop1 does.

1. :class:`TrackingComputedTorque` (``computed-torque``, an oracle: it knows C)

       F = M (xdd_d - Kp X1 - Kd X2) + bias + C xdot + J^T f_nom

   With delta = 0 and exact friction, X1'' = -Kp X1 - Kd X2 exactly; W = X^T P X with
   A^T P + P A = -I is a strict Lyapunov function of that loop.

2. :class:`AugmentedPD` (``pd``), PD+ of Paden and Panja ("augmented PD"):

       F = M xdd_d + C_cor(x, xdot) xdot_d + J^T f_nom - Kp X1 - Kd X2
         = M xdd_d + (bias - C_cor X2) + J^T f_nom - Kp X1 - Kd X2

   With the known model only, M X2' = -C_cor X2 - Kp X1 - Kd X2 - C xdot: E = 1/2 X2^T M X2 +
   1/2 X1^T Kp X1 has E' = -X2^T Kd X2 - X2^T C xdot (skew-symmetry of Mdot - 2 C_cor). The
   unknown C xdot_d is a persistent force it does not learn, so it tracks with an error of
   about Kp^-1 C xdot_d. Not adaptive; no W.

3. :class:`TrackingSlotineLi` (``slotine-li``; ``slotine-li-x2`` with the regressor xdot),
   Slotine and Li's adaptive tracking law:

       qr' = xdot_d - Lambda X1,   qr'' = xdd_d - Lambda X2,   s = xdot - qr' = X2 + Lambda X1
       F   = M qr'' + C_cor(x, xdot) qr' + J^T f_nom + Chat r - K_D s
           = M qr'' + (bias - C_cor s) + J^T f_nom + Chat r - K_D s
       Chat' = -Gamma s r^T

   with r = qr' (the canonical regressor, at the reference velocity) or r = xdot. Then
   M s' = -C_cor s + Ctilde r - K_D s - C (xdot - r), and for
   W = 1/2 s^T M s + 1/2 tr(Ctilde^T Gamma^-1 Ctilde), the skew-symmetry of Mdot - 2 C_cor
   cancels 1/2 s^T Mdot s - s^T C_cor s, and Chat' cancels the cross term:

       r = qr':   W' = -s^T (K_D + C) s       (<= 0 only if K_D + sym(C) >= 0)
       r = xdot:  W' = -s^T K_D s

   The paper's C is not a Coriolis matrix; for r = qr' the gain K_D must dominate -sym(C)
   (eigenvalues of sym(C1): -0.41, 5.41; sym(C2): -2.07, 27.07). The matrix C_cor comes from
   the engine (:class:`~clfadapt.robots.coriolis.CoriolisProbe`, bound by
   :meth:`bind_engine`); on the exact ODE plant M is constant and C_cor = 0.

``make_tracking_peer`` builds each at one scalar gain scale (the rules of
:data:`clfadapt.taskspace.baselines.SCALE_RULES`: omega for PD and computed torque,
Kp = omega^2 I, Kd = 2 omega I; omega for Slotine-Li, Lambda = K_D = omega I) for the
torque-matched comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clfadapt.control.floatsum import fsum_lr
from clfadapt.control.synthesis import lyapunov_solve
from clfadapt.errors import ConfigurationError, ShapeError
from clfadapt.robots.coriolis import CoriolisProbe, Symbols, coriolis_matrix
from clfadapt.taskspace.baselines import DEFAULT_SCALES, _gain2, _spd2
from clfadapt.taskspace.controller import TaskSpaceOutput
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.state import TaskSpaceState
from clfadapt.taskspace.tracking import TrackingController

__all__ = ["ARM_PEERS", "TRACKING_PEERS", "AugmentedPD", "ComputedTorqueND", "PDPlusND",
           "SlotineLiND", "TrackingComputedTorque", "TrackingSlotineLi", "arm_peer_refusal",
           "least_norm_command",
           "make_tracking_peer"]

NAN = float("nan")
TRACKING_PEERS = ("prop1", "slotine-li", "slotine-li-x2", "pd", "computed-torque")
_ZERO6: Symbols = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

Out = tuple[list[float], float, float, float, float, float, float, float, bool]


def _allocate(J: list[list[float]], fx: float, fy: float) -> list[float]:
    """tau = J (J^T J)^-1 F (minimum norm)."""
    g11 = g12 = g22 = 0.0
    for r0, r1 in J:
        g11 += r0 * r0
        g12 += r0 * r1
        g22 += r1 * r1
    det = g11 * g22 - g12 * g12
    y1 = (g22 * fx - g12 * fy) / det
    y2 = (g11 * fy - g12 * fx) / det
    return [r0 * y1 + r1 * y2 for r0, r1 in J]


def _friction_force(fr: FrictionModel | None, J: list[list[float]], ux: float,
                    uy: float) -> tuple[float, float]:
    """J^T f_nom(J xdot) [N]."""
    if fr is None:
        return 0.0, 0.0
    fx = fy = 0.0
    tanh, v_eps = math.tanh, fr.v_eps
    for (jx, jy), fc, b in zip(J, fr._coulomb, fr._viscous, strict=True):
        qd = jx * ux + jy * uy
        t = fc * tanh(qd / v_eps) + b * qd
        fx += jx * t
        fy += jy * t
    return fx, fy


class _Tracker:
    """Shared plumbing: ``__call__`` (x_d = 0, or the given xdot_d, xdd_d) over
    ``track_floats``, the engine binding for C_cor."""

    torque_bound: None = None
    _probe: CoriolisProbe | None = None

    def bind_engine(self, view: Any) -> None:
        """Read C_cor from this engine view from now on (see CoriolisProbe)."""
        self._probe = CoriolisProbe(view)

    def _symbols(self) -> Symbols:
        return _ZERO6 if self._probe is None else self._probe.symbols()

    def track_floats(self, *args: Any) -> Out:  # pragma: no cover - overridden
        raise NotImplementedError

    def __call__(self, st: TaskSpaceState, c_hat: np.ndarray,
                 xdot_d: tuple[float, float] = (0.0, 0.0),
                 xdd_d: tuple[float, float] = (0.0, 0.0)) -> TaskSpaceOutput:
        (c11, c12), (c21, c22) = np.asarray(c_hat, dtype=float).tolist()
        tau, d11, d12, d21, d22, V, a, beta, sat = self.track_floats(
            *st.x1.tolist(), *st.x2.tolist(), *(float(v) for v in xdot_d),
            *(float(v) for v in xdd_d), st.M.tolist(), st.J.tolist(), st.bias.tolist(),
            c11, c12, c21, c22)
        return TaskSpaceOutput(np.array(tau), np.array([[d11, d12], [d21, d22]]), V, a, beta,
                               sat)


@dataclass
class TrackingComputedTorque(_Tracker):
    """Computed torque with the TRUE C (module docstring, 1.)."""

    c_true: np.ndarray
    kp: float | np.ndarray = 1.0
    kd: float | np.ndarray = 2.0
    friction: FrictionModel | None = None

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

    def track_floats(self, x1x: float, x1y: float, x2x: float, x2y: float, vdx: float,
                     vdy: float, adx: float, ady: float, M: list[list[float]],
                     J: list[list[float]], bias: list[float], c11: float, c12: float,
                     c21: float, c22: float) -> Out:
        (p11, p12), (p21, p22) = self._Kp
        (d11, d12), (d21, d22) = self._Kd
        ux = adx - (p11 * x1x + p12 * x1y) - (d11 * x2x + d12 * x2y)
        uy = ady - (p21 * x1x + p22 * x1y) - (d21 * x2x + d22 * x2y)
        vx, vy = x2x + vdx, x2y + vdy
        (m11, m12), (m21, m22) = M
        (k11, k12), (k21, k22) = self._C
        ffx, ffy = _friction_force(self.friction, J, vx, vy)
        fx = m11 * ux + m12 * uy + bias[0] + k11 * vx + k12 * vy + ffx
        fy = m21 * ux + m22 * uy + bias[1] + k21 * vx + k22 * vy + ffy
        X = (x1x, x1y, x2x, x2y)
        V = fsum_lr(X[i] * fsum_lr(self._P[i][j] * X[j] for j in range(4)) for i in range(4))
        return (_allocate(J, fx, fy), 0.0, 0.0, 0.0, 0.0, V, NAN, NAN, False)

    def W(self, V: float, c_hat: np.ndarray, c_true: np.ndarray) -> float:
        """W = X^T P X (no estimate)."""
        return V


@dataclass
class AugmentedPD(_Tracker):
    """PD+ / augmented PD (module docstring, 2.). Not adaptive, no W."""

    kp: float | np.ndarray = 1.0
    kd: float | np.ndarray = 2.0
    friction: FrictionModel | None = None

    def __post_init__(self) -> None:
        self._Kp = _gain2(self.kp, "Kp")
        self._Kd = _gain2(self.kd, "Kd")

    def track_floats(self, x1x: float, x1y: float, x2x: float, x2y: float, vdx: float,
                     vdy: float, adx: float, ady: float, M: list[list[float]],
                     J: list[list[float]], bias: list[float], c11: float, c12: float,
                     c21: float, c22: float) -> Out:
        (p11, p12), (p21, p22) = self._Kp
        (d11, d12), (d21, d22) = self._Kd
        (m11, m12), (m21, m22) = M
        k11, k12, k21, k22 = coriolis_matrix(self._symbols(), x2x + vdx, x2y + vdy)
        ffx, ffy = _friction_force(self.friction, J, x2x + vdx, x2y + vdy)
        fx = (m11 * adx + m12 * ady + bias[0] - (k11 * x2x + k12 * x2y) + ffx
              - (p11 * x1x + p12 * x1y) - (d11 * x2x + d12 * x2y))
        fy = (m21 * adx + m22 * ady + bias[1] - (k21 * x2x + k22 * x2y) + ffy
              - (p21 * x1x + p22 * x1y) - (d21 * x2x + d22 * x2y))
        return (_allocate(J, fx, fy), 0.0, 0.0, 0.0, 0.0, NAN, NAN, NAN, False)


@dataclass
class TrackingSlotineLi(_Tracker):
    """Slotine-Li adaptive tracking with the engine's C_cor (module docstring, 3.).

    Args:
        lam: Lambda, scalar or (2, 2) with eigenvalues of positive real part.
        kd: K_D, scalar or SPD (2, 2).
        gamma: Gamma, scalar or SPD (2, 2).
        regressor: ``qr`` (r = qr', canonical) or ``xdot`` (r = xdot).
        friction: nominal friction to compensate; None = none.
    """

    lam: float | np.ndarray = 1.0
    kd: float | np.ndarray = 1.0
    gamma: float | np.ndarray = 1.0
    regressor: str = "qr"
    friction: FrictionModel | None = None
    gamma_matrix: np.ndarray = field(init=False)
    gamma_inv: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        if self.regressor not in ("qr", "xdot"):
            raise ConfigurationError(f"unknown regressor {self.regressor!r} (qr or xdot)")
        self._L = _gain2(self.lam, "Lambda")
        if np.min(np.linalg.eigvals(np.array(self._L)).real) <= 0:
            raise ConfigurationError("Lambda must have eigenvalues with positive real part")
        self._K = _spd2(self.kd, "K_D").tolist()
        self.gamma_matrix = _spd2(self.gamma, "Gamma")
        self.gamma_inv = np.linalg.inv(self.gamma_matrix)
        self._G = self.gamma_matrix.tolist()
        self._qr = self.regressor == "qr"

    def track_floats(self, x1x: float, x1y: float, x2x: float, x2y: float, vdx: float,
                     vdy: float, adx: float, ady: float, M: list[list[float]],
                     J: list[list[float]], bias: list[float], c11: float, c12: float,
                     c21: float, c22: float) -> Out:
        (l11, l12), (l21, l22) = self._L
        qrx = vdx - (l11 * x1x + l12 * x1y)  # qr'
        qry = vdy - (l21 * x1x + l22 * x1y)
        ax = adx - (l11 * x2x + l12 * x2y)  # qr''
        ay = ady - (l21 * x2x + l22 * x2y)
        sx = x2x + (l11 * x1x + l12 * x1y)  # s = xdot - qr'
        sy = x2y + (l21 * x1x + l22 * x1y)
        vx, vy = x2x + vdx, x2y + vdy
        rx, ry = (qrx, qry) if self._qr else (vx, vy)
        (m11, m12), (m21, m22) = M
        k11, k12, k21, k22 = coriolis_matrix(self._symbols(), vx, vy)
        ffx, ffy = _friction_force(self.friction, J, vx, vy)
        (g11, g12), (g21, g22) = self._K
        fx = (m11 * ax + m12 * ay + bias[0] - (k11 * sx + k12 * sy) + ffx
              + c11 * rx + c12 * ry - (g11 * sx + g12 * sy))
        fy = (m21 * ax + m22 * ay + bias[1] - (k21 * sx + k22 * sy) + ffy
              + c21 * rx + c22 * ry - (g21 * sx + g22 * sy))
        (h11, h12), (h21, h22) = self._G
        e1, e2 = -(h11 * sx + h12 * sy), -(h21 * sx + h22 * sy)  # -Gamma s
        V = 0.5 * (sx * (m11 * sx + m12 * sy) + sy * (m21 * sx + m22 * sy))
        return (_allocate(J, fx, fy), e1 * rx, e1 * ry, e2 * rx, e2 * ry, V, NAN, NAN, False)

    def W(self, V: float, c_hat: np.ndarray, c_true: np.ndarray) -> float:
        """W = 1/2 s^T M s + 1/2 tr(Ctilde^T Gamma^-1 Ctilde)."""
        E = c_hat - c_true
        return V + 0.5 * float(np.sum(E * (self.gamma_inv @ E)))


def make_tracking_peer(name: str, scale: float | None = None, c_true: np.ndarray | None = None,
                       friction: FrictionModel | None = None, gamma: float = 1.0) -> Any:
    """The tracking form of peer ``name`` at gain scale ``scale`` (None = the regulation
    peers' DEFAULT_SCALES); ``prop1`` is :class:`TrackingController` at its defaults."""
    if name == "prop1":
        return TrackingController(gamma=gamma, friction=friction)
    if name not in TRACKING_PEERS:
        raise ConfigurationError(
            f"peer {name!r} has no tracking form (choose from {', '.join(TRACKING_PEERS)})")
    k = DEFAULT_SCALES[name] if scale is None else float(scale)
    if not k > 0:
        raise ConfigurationError(f"gain scale must be positive, got {scale}")
    if name in ("slotine-li", "slotine-li-x2"):
        return TrackingSlotineLi(lam=k, kd=k, gamma=gamma, friction=friction,
                                 regressor="qr" if name == "slotine-li" else "xdot")
    if name == "pd":
        return AugmentedPD(kp=k * k, kd=2.0 * k, friction=friction)
    if c_true is None:
        raise ConfigurationError("computed-torque needs c_true (the known-model oracle)")
    return TrackingComputedTorque(c_true=c_true, kp=k * k, kd=2.0 * k, friction=friction)


ARM_PEERS = ("computed-torque", "pd", "slotine-li", "slotine-li-x2")
"""The peers an arm (:func:`clfadapt.sim.arm_loop.simulate_arm` ``peer``) runs (``pd``,
``slotine-li`` and ``slotine-li-x2`` where the mechanism has as many freedoms as task axes:
:func:`arm_peer_refusal`)."""

_CORIOLIS_PEERS = ("pd", "slotine-li", "slotine-li-x2")


def arm_peer_refusal(name: str, m: int, n: int, loops: bool = False) -> str | None:
    """None when peer ``name`` runs on an arm of m task axes whose mechanism has n freedoms
    (a serial chain's dofs; a closed chain's (``loops``) mobility dim null(J_c)), else why
    not (the words of the one-line refusal).

    PD+ and Slotine-Li need a task-space Coriolis matrix C_cor(x, xdot) with Lambda' - 2 C_cor
    skew-symmetric. It exists when x is a set of independent coordinates of the mechanism
    (n = m: qdot = S(q) xdot, the task-space dynamics Lagrangian in x with kinetic energy
    1/2 xdot^T Lambda(x) xdot), serial or closed alike; with n > m it does not."""
    if name not in ARM_PEERS:
        return (f"peer {name!r} has no arm form (an arm runs {', '.join(ARM_PEERS)}, or its "
                f"own law without --peer)")
    if name in _CORIOLIS_PEERS and n > m:
        what = (f"on a closed chain of mobility {n} > m = {m} axes" if loops
                else f"on a redundant arm (n = {n} dofs > m = {m} axes)")
        return (f"{name} needs a task-space Coriolis matrix C_cor(x, xdot) with Lambda' - "
                f"2 C_cor skew-symmetric (its proof's energy argument); {what} the task-space "
                f"inertia Lambda(q) depends on the null-space configuration as well as on x, "
                f"so no such matrix in x alone exists")
    return None


def least_norm_command(F: np.ndarray, J: np.ndarray, eff: np.ndarray | None = None,
                       stuck: np.ndarray | None = None) -> np.ndarray:
    """u (k,) with J_u^T (D u + s) = F (m,) [N] and |u| least: u = D J_u (J_u^T D^2 J_u)^-1
    (F - J_u^T s), J_u (k, m), D = diag(eff) the believed health, s the stuck commands."""
    D = np.ones(J.shape[0]) if eff is None else np.asarray(eff, dtype=float)
    Fr = F if stuck is None else F - J.T @ stuck
    DJ = D[:, None] * J
    return DJ @ np.linalg.solve(DJ.T @ DJ, Fr)


class ComputedTorqueND:
    """Computed torque with the TRUE C in m task axes, on any arm (module docstring, 1.):

        F = Lambda (xdd_d - Kp X1 - Kd X2) + bias + C xdot        # (m,) [N]
        u = D J_u (J_u^T D^2 J_u)^-1 (F - J_u^T s)                # (k,) normalised

    with Lambda (m, m) [kg], bias (m,) [N] (gravity included), J_u (k, m) the task force of a
    unit command [N], and the believed health D = diag(efficiency), s the stuck commands (the
    minimum-norm command over the healthy motors; D = I, s = 0 without faults). With the
    exact model the closed loop is linear, X1'' = -Kp X1 - Kd X2, and W = X^T P X with
    A^T P + P A = -I, A = [[0, I], [-Kp, -Kd]] (2m, 2m), is a strict Lyapunov function.

    Args:
        c_true: the hidden C (m, m) [N s/m] (the oracle knows it).
        omega: the gain scale [1/s]: Kp = omega^2 I, Kd = 2 omega I (critically damped).
    """

    def __init__(self, c_true: np.ndarray, omega: float) -> None:
        C = np.asarray(c_true, dtype=float)
        if C.ndim != 2 or C.shape[0] != C.shape[1] or C.shape[0] not in (2, 3):
            raise ShapeError(f"c_true must be (m, m) with m = 2 or 3, got {C.shape}")
        if not (math.isfinite(omega) and omega > 0.0):
            raise ConfigurationError(f"the computed torque's gain scale omega must be positive "
                                     f"[1/s], got {omega}")
        m = C.shape[0]
        self.m, self.C, self.omega = m, C, float(omega)
        self.kp, self.kd = self.omega ** 2, 2.0 * self.omega
        A = np.block([[np.zeros((m, m)), np.eye(m)],
                      [-self.kp * np.eye(m), -self.kd * np.eye(m)]])
        self.P = lyapunov_solve(A, np.eye(2 * m))

    def force(self, X1: np.ndarray, X2: np.ndarray, xdot_d: np.ndarray, xdd_d: np.ndarray,
              M: np.ndarray, bias: np.ndarray) -> np.ndarray:
        """The task force F (m,) [N] of the class docstring."""
        return M @ (xdd_d - self.kp * X1 - self.kd * X2) + bias + self.C @ (X2 + xdot_d)

    def command(self, F: np.ndarray, J: np.ndarray, eff: np.ndarray | None = None,
                stuck: np.ndarray | None = None) -> np.ndarray:
        """u (k,) with J_u^T (D u + s) = F, of minimum norm (:func:`least_norm_command`)."""
        return least_norm_command(F, J, eff, stuck)

    def W(self, X1: np.ndarray, X2: np.ndarray) -> float:
        """W = X^T P X (no estimate)."""
        X = np.concatenate([X1, X2])
        return float(X @ self.P @ X)


class PDPlusND:
    """PD+ (module docstring, 2.) in m task axes on a mechanism with m freedoms (a square
    serial arm, or a closed chain of mobility m):

        F = Lambda xdd_d + (bias - C_cor(x, xdot) X2) - Kp X1 - Kd X2      # (m,) [N]

    with C_cor from :func:`~clfadapt.robots.coriolis.christoffel_nd` (bias - C_cor X2 =
    C_cor xdot_d + gravity + damping), Kp = omega^2 Lambda0, Kd = 2 omega Lambda0 (Lambda0
    the task-space inertia at the start, (m, m) [kg]: constant SPD gains, critically damped
    there). Not adaptive; its W is the energy E = 1/2 X2^T Lambda X2 + 1/2 X1^T Kp X1, whose
    E' = -X2^T Kd X2 - X2^T C xdot (Lambda' - 2 C_cor skew) is not signed under the hidden C.
    """

    adapts = False

    def __init__(self, lambda0: np.ndarray, omega: float) -> None:
        L0 = np.asarray(lambda0, dtype=float)
        if not (math.isfinite(omega) and omega > 0.0):
            raise ConfigurationError(f"the PD+ gain scale omega must be positive [1/s], got "
                                     f"{omega}")
        self.omega = float(omega)
        self.Kp, self.Kd = self.omega ** 2 * L0, 2.0 * self.omega * L0
        self.kp, self.kd = float(self.omega ** 2), float(2.0 * self.omega)

    def step(self, X1: np.ndarray, X2: np.ndarray, xdot_d: np.ndarray, xdd_d: np.ndarray,
             M: np.ndarray, bias: np.ndarray, Ccor: np.ndarray,
             c_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(F (m,) [N], Chat' = 0 (m, m), E [J])."""
        F = M @ xdd_d + bias - Ccor @ X2 - self.Kp @ X1 - self.Kd @ X2
        E = 0.5 * float(X2 @ M @ X2) + 0.5 * float(X1 @ self.Kp @ X1)
        return F, np.zeros_like(c_hat), E

    def W(self, V: float, c_hat: np.ndarray, c_true: np.ndarray) -> float:
        """W = E (no estimate)."""
        return V


class SlotineLiND:
    """Slotine-Li (module docstring, 3.) in m task axes on a mechanism with m freedoms:

        s = X2 + L X1,   F = Lambda qr'' + (bias - C_cor s) + Chat r - K_D s,
        Chat' = -Gamma s r^T

    with L = omega I [1/s], K_D = omega Lambda0 [N s/m] and Gamma (m, m) SPD [1/kg/s], and
    the regressor r = qr' (``slotine-li``, canonical) or r = xdot (``slotine-li-x2``). The
    plant's hidden force is -C xdot, so Lambda s' = -C_cor s - K_D s + Chat r - C xdot, and
    W = 1/2 s^T Lambda s + 1/2 tr(Ctilde^T Gamma^-1 Ctilde) (Lambda' - 2 C_cor skew) has

        r = qr':   W' = -s^T (K_D + C) s    (<= 0 while K_D + sym(C) >= 0)
        r = xdot:  W' = -s^T K_D s           (<= 0 for any C: the regressor is C's own)

    the dedicated :class:`TrackingSlotineLi`'s two identities, in m axes.
    """

    adapts = True

    def __init__(self, lambda0: np.ndarray, omega: float, gamma: np.ndarray,
                 regressor: str = "qr") -> None:
        if not (math.isfinite(omega) and omega > 0.0):
            raise ConfigurationError(f"the Slotine-Li gain scale omega must be positive "
                                     f"[1/s], got {omega}")
        if regressor not in ("qr", "xdot"):
            raise ConfigurationError(f"unknown regressor {regressor!r} (qr or xdot)")
        G = np.asarray(gamma, dtype=float)
        if G.ndim != 2 or np.min(np.linalg.eigvalsh(0.5 * (G + G.T))) <= 0.0:
            raise ConfigurationError("Slotine-Li's Gamma must be a symmetric positive "
                                     "definite (m, m) matrix")
        self.omega = float(omega)
        self.regressor = regressor
        self.K = self.omega * np.asarray(lambda0, dtype=float)
        self.gamma_matrix, self.gamma_inv = G, np.linalg.inv(G)
        self.kp, self.kd = self.omega, self.omega  # L and K_D's scale (the summary's row)

    def step(self, X1: np.ndarray, X2: np.ndarray, xdot_d: np.ndarray, xdd_d: np.ndarray,
             M: np.ndarray, bias: np.ndarray, Ccor: np.ndarray,
             c_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(F (m,) [N], Chat' (m, m), V = 1/2 s^T Lambda s [J])."""
        w = self.omega
        qr, ar, sv = xdot_d - w * X1, xdd_d - w * X2, X2 + w * X1
        r = qr if self.regressor == "qr" else X2 + xdot_d
        F = M @ ar + bias - Ccor @ sv + c_hat @ r - self.K @ sv
        return F, -np.outer(self.gamma_matrix @ sv, r), 0.5 * float(sv @ M @ sv)

    def W(self, V: float, c_hat: np.ndarray, c_true: np.ndarray) -> float:
        """W = V + 1/2 tr(Ctilde^T Gamma^-1 Ctilde)."""
        E = c_hat - c_true
        return V + 0.5 * float(np.sum(E * (self.gamma_inv @ E)))
