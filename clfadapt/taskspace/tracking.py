"""The CLF robust adaptive law for trajectory tracking in task space, and the float-kernel
protocol the loops use to hand a tracking controller the reference.

**The plant** (eq. (30)-(31), in the true coordinates x, the EE position):

    M(x) xdd = J^T tau - bias - C xdot + delta xdot - J^T f_fric(J xdot),   |delta_i| <= N_i

with M, J and bias = C_cor(x, xdot) xdot (+ gravity) known, C and delta unknown, and the true
friction f_fric = fc sgn(qd) + b qd against the nominal f_nom = fc tanh(qd / v_eps) + b qd
(:class:`~clfadapt.taskspace.friction.FrictionModel`).

**Error coordinates.** For a reference x_d(t) with xdot_d, xddot_d (:mod:`clfadapt.sim.references`):

    X1 = x - x_d,   X2 = xdot - xdot_d,   xdot = X2 + xdot_d
    X1' = X2
    M X2' = J^T tau - bias - C xdot + delta xdot - J^T f_fric - M xdd_d            (T1)

The unknown C multiplies the full velocity xdot, not X2: the regressor of C is xdot, which
does not vanish at X = 0. Sontag's formula (eq. (10)-(11)) needs a drift that vanishes at
X = 0, which (T1) does not have (M xdd_d + bias + C xdot_d at X = 0). So the law splits:

    tau   = tau_ff + tau_fb
    F_ff  = M xdd_d + bias + Chat xdot + J^T f_nom(J xdot),   tau_ff = J (J^T J)^-1 F_ff   (T2)

a known feedforward (with the estimate Chat in place of C), allocated with minimum norm over
the motors (J^T tau_ff = F_ff, the least-|tau| solution), and the CLF feedback tau_fb. With
(T2) in (T1) and Ctilde = Chat - C:

    M X2' = J^T tau_fb + Ctilde xdot + delta xdot - J^T (f_fric - f_nom)                (T3)

This is eq. (3) in X with f = (X2 ; 0) (f(0) = 0), Theta F = (0 ; M^-1 Ctilde xdot),
e delta = (0 ; M^-1 delta xdot), g = (0 ; M^-1 J^T), and a matched friction mismatch.

**The CLF and the feedback.** V = X^T P X, V_x = 2 X^T P = (v1, v2), w = M^-1 v2^T, so
L_g V = (J w)^T and beta = |J w|^2. The robust term bounds the uncertain part as property
(7) requires, now with xdot in place of X2 (box of eq. (17), worst case):

    w . delta xdot <= rho_d = sum_i N_i |w_i xdot_i|
    -(J w) . (f_fric - f_nom) <= rho_f = sum_j |(J w)_j| fc_j (1 - |tanh(qd_j / v_eps)|)
                                                                    (qd = J xdot)
    a     = v1 . X2 + rho_d + rho_f  [+ V_x B X for paper-B]                             (T4)
    tau_fb = -p_s(a, beta) J w                                                  (eq. (10)-(11))

(``robust="paper"`` uses w . (N xdot) instead of rho_d and no rho_f, ``"none"`` neither.)
L_{Chat F} V does not appear in a: the feedforward (T2) already cancels Chat xdot, which is
the paper's K_theta h with the estimate moved into the input (Remark 3: information about
the parameters in f_s does not change Theorem 1). At L_g V = 0 (w = 0) a = v1 . X2, the same
as in regulation: -(10/9)|X1|^2 < 0 for the paper's P, so condition (8) holds.

**The adaptation law, re-derived** for the regressor xdot. With W of eq. (13),

    W = V + 1/2 tr(Ctilde^T Gamma^-1 Ctilde),
    W' = v1 . X2 + w . (J^T tau_fb + Ctilde xdot + delta xdot - J^T (f_fric - f_nom))
         + tr(Ctilde^T Gamma^-1 Chat')

and w . Ctilde xdot = tr(Ctilde^T w xdot^T), so

    Chat' = -Gamma w xdot^T                                       (T5; eq. (16) in C, F = xdot)

cancels the unknown cross term exactly, and with (7) for rho_d, rho_f:

    W' <= a + L_g V tau_fb = a - p_s beta = -sqrt(a^2 + beta^2)                 (Theorem 1)

(for beta = 0, tau_fb = 0 and W' <= a < 0 off X = 0). For x_d = 0 the law is not the
regulation law of :class:`~clfadapt.taskspace.controller.TaskSpaceController`: there the
estimate enters a (L_{Chat} V = -w . Chat X2); here it is cancelled in the feedforward. The
system is time-varying, so convergence follows from Barbalat's lemma rather than LaSalle's:
for bounded x_d, xdot_d, xdd_d, W' <= -beta makes |L_g V|^2 integrable, hence w -> 0, and on
w = 0 W' <= a = v1 . X2 < 0 makes X1 -> 0. Chat converges to C only if xdot is persistently
exciting (a circle is; regulation is not, which is why Chat settles away from C there).

**Redundancy.** tau_fb lies along J w and tau_ff along J (J^T J)^-1 F_ff, both in range(J),
so tau is the minimum-norm torque for its task force J^T tau. A torque bound scales the whole
tau (:class:`~clfadapt.control.saturation.TorqueBound`), feedforward included; the
guarantee above then holds only while it is inactive (``saturated`` says when it is not).

The arithmetic is written out on Python floats, like the regulation kernel.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from clfadapt.control.robust import RobustTerm
from clfadapt.taskspace.controller import TaskSpaceController, TaskSpaceOutput
from clfadapt.taskspace.state import TaskSpaceState

__all__ = ["TrackFloats", "TrackingController", "TrackingKernel", "tracking_kernel"]

_WORST_CASE, _PAPER = RobustTerm.WORST_CASE, RobustTerm.PAPER

TrackFloats = Callable[..., tuple[list[float], float, float, float, float, float, float, float,
                                  bool]]
"""(x1x, x1y, x2x, x2y, vdx, vdy, adx, ady, M, J, bias, c11, c12, c21, c22)
-> (tau, d11, d12, d21, d22, V, a, beta, saturated): the law in error coordinates with the
reference velocity xdot_d = (vdx, vdy) and acceleration xddot_d = (adx, ady)."""


@runtime_checkable
class TrackingKernel(Protocol):
    """A controller that tracks a reference, on Python floats.

    ``track_floats(x1x, x1y, x2x, x2y, vdx, vdy, adx, ady, M, J, bias, c11, c12, c21, c22)``
    takes the error state X1 = x - x_d, X2 = xdot - xdot_d, the reference's velocity and
    acceleration [m/s, m/s^2], ``M`` (2, 2), ``J`` (k, 2), ``bias`` (2,) as nested lists and
    the adaptation state's entries, and returns ``(tau (k,), Chat' (4 floats, row-major), V,
    a, beta, saturated)``, as :class:`~clfadapt.taskspace.controller.FloatKernel` does. Both
    loops hand it the reference when the run has a
    :class:`~clfadapt.sim.references.Trajectory`; they choose it through
    :func:`tracking_kernel`.
    """

    track_floats: TrackFloats


def tracking_kernel(controller: object) -> TrackFloats | None:
    """The controller's tracking kernel (:class:`TrackingKernel`), or None if it has none."""
    law = getattr(controller, "track_floats", None)
    return law if callable(law) else None


@dataclass
class TrackingController(TaskSpaceController):
    """The CLF robust adaptive tracking law (module docstring, (T2)-(T5)).

    The same arguments as :class:`TaskSpaceController` (P, N, Gamma, law, robust, B, torque
    bound, friction) and the same W (eq. (13)). It is a :class:`TrackingKernel`, not a
    regulation :class:`~clfadapt.taskspace.controller.FloatKernel` (``law_floats`` is None):
    called as ``ctrl(st, c_hat)`` it tracks the fixed reference x_d = 0.
    """

    law_floats = None  # type: ignore[assignment]  # not the regulation kernel

    def __call__(self, st: TaskSpaceState, c_hat: np.ndarray,  # type: ignore[override]
                 xdot_d: tuple[float, float] = (0.0, 0.0),
                 xdd_d: tuple[float, float] = (0.0, 0.0)) -> TaskSpaceOutput:
        """tau and Chat' at the error state ``st`` for the reference velocity ``xdot_d`` (2,)
        and acceleration ``xdd_d`` (2,)."""
        x1x, x1y = st.x1.tolist()
        x2x, x2y = st.x2.tolist()
        (c11, c12), (c21, c22) = np.asarray(c_hat, dtype=float).tolist()
        vdx, vdy = (float(v) for v in xdot_d)
        adx, ady = (float(v) for v in xdd_d)
        tau, d11, d12, d21, d22, V, a, beta, sat = self.track_floats(
            x1x, x1y, x2x, x2y, vdx, vdy, adx, ady, st.M.tolist(), st.J.tolist(),
            st.bias.tolist(), c11, c12, c21, c22)
        return TaskSpaceOutput(np.array(tau), np.array([[d11, d12], [d21, d22]]), V, a, beta,
                               sat)

    def track_floats(
        self, x1x: float, x1y: float, x2x: float, x2y: float, vdx: float, vdy: float,
        adx: float, ady: float, M: list[list[float]], J: list[list[float]], bias: list[float],
        c11: float, c12: float, c21: float, c22: float,
    ) -> tuple[list[float], float, float, float, float, float, float, float, bool]:
        """(T2)-(T5) on floats: (tau (k,), Chat' (4 floats), V, a, beta, saturated)."""
        p00, p01, p02, p03, p10, p11, p12, p13, p20, p21, p22, p23, p30, p31, p32, p33 = self._Pf
        v0 = 2.0 * (p00 * x1x + p01 * x1y + p02 * x2x + p03 * x2y)  # V_x = 2 P X
        v1 = 2.0 * (p10 * x1x + p11 * x1y + p12 * x2x + p13 * x2y)
        v2 = 2.0 * (p20 * x1x + p21 * x1y + p22 * x2x + p23 * x2y)
        v3 = 2.0 * (p30 * x1x + p31 * x1y + p32 * x2x + p33 * x2y)
        V = 0.5 * (v0 * x1x + v1 * x1y + v2 * x2x + v3 * x2y)
        (m11, m12), (m21, m22) = M
        det = m11 * m22 - m12 * m12
        w1 = (m22 * v2 - m12 * v3) / det  # w = M^-1 v2
        w2 = (m11 * v3 - m12 * v2) / det
        ux = x2x + vdx  # xdot, the regressor of C
        uy = x2y + vdy
        bx, by = bias
        fx = m11 * adx + m12 * ady + bx + c11 * ux + c12 * uy  # F_ff (T2)
        fy = m21 * adx + m22 * ady + by + c21 * ux + c22 * uy
        lgv = []
        beta = 0.0
        rho_f = 0.0
        g11 = g12 = g22 = 0.0  # J^T J
        fr = self.friction
        if fr is None:
            for jx, jy in J:
                g = jx * w1 + jy * w2
                lgv.append(g)
                beta += g * g
                g11 += jx * jx
                g12 += jx * jy
                g22 += jy * jy
        else:
            v_eps = fr.v_eps
            tanh = math.tanh
            for (jx, jy), fc, b in zip(J, fr._coulomb, fr._viscous, strict=True):
                g = jx * w1 + jy * w2
                lgv.append(g)
                beta += g * g
                g11 += jx * jx
                g12 += jx * jy
                g22 += jy * jy
                qd = jx * ux + jy * uy
                th = tanh(qd / v_eps)
                t = fc * th + b * qd
                fx += jx * t
                fy += jy * t
                rho_f += (g if g >= 0.0 else -g) * fc * (1.0 - (th if th >= 0.0 else -th))
        a = v0 * x2x + v1 * x2y  # L_f V, f = (X2 ; 0)
        robust = self.robust
        u1 = w1 * ux
        u2 = w2 * uy
        if robust is _WORST_CASE:
            a += (self._N1 * (u1 if u1 >= 0.0 else -u1) + self._N2 * (u2 if u2 >= 0.0 else -u2)
                  + rho_f)
        elif robust is _PAPER:
            a += self._N1 * u1 + self._N2 * u2
        q = self._PB2f
        if q is not None:  # paper-B margin V_x B X = 2 X^T P B X
            s0 = q[0] * x1x + q[1] * x1y + q[2] * x2x + q[3] * x2y
            s1 = q[4] * x1x + q[5] * x1y + q[6] * x2x + q[7] * x2y
            s2 = q[8] * x1x + q[9] * x1y + q[10] * x2x + q[11] * x2y
            s3 = q[12] * x1x + q[13] * x1y + q[14] * x2x + q[15] * x2y
            a += 2.0 * (x1x * s0 + x1y * s1 + x2x * s2 + x2y * s3)
        if beta <= 0.0:  # Sontag's p_s (eq. (11)), without cancellation
            p = 0.0
        else:
            rr = math.hypot(a, beta)
            p = (a + rr) / beta if a >= 0.0 else beta / (rr - a)
        gdet = g11 * g22 - g12 * g12  # tau_ff = J (J^T J)^-1 F_ff
        y1 = (g22 * fx - g12 * fy) / gdet
        y2 = (g11 * fy - g12 * fx) / gdet
        tau = [jx * y1 + jy * y2 - p * g for (jx, jy), g in zip(J, lgv, strict=True)]
        saturated = False
        if self._bound is not None:
            tau, saturated = self._bound.scale(tau)
        h11, h12, h21, h22 = self._Gf
        r1 = -(h11 * w1 + h12 * w2)  # r = -Gamma w; Chat' = r xdot^T (T5)
        r2 = -(h21 * w1 + h22 * w2)
        return (tau, r1 * ux, r1 * uy, r2 * ux, r2 * uy, V, a, beta, saturated)

    def terms(self, x: np.ndarray, M: np.ndarray, J: np.ndarray,
              c_hat: np.ndarray | None = None) -> tuple[float, np.ndarray, float]:
        """(a, L_g V, V) at the error x  # (4,) for fixed M, J and x_d = 0."""
        st = TaskSpaceState(x[:2], x[2:], M, J, np.zeros(2))
        out = self(st, np.zeros((2, 2)) if c_hat is None else c_hat)
        lgv = J @ np.linalg.solve(M, 2.0 * (self.P[2:] @ x))
        return out.a, lgv, out.V

