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

The arithmetic is the one law's float kernel (:mod:`clfadapt.taskspace.law`, ``feedforward``
form), shared with regulation, faults, guards and bounds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from clfadapt.taskspace.law import TaskSpaceLaw

__all__ = ["TrackFloats", "TrackingController", "TrackingKernel", "tracking_kernel"]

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
    if getattr(controller, "feedforward", True) is False:
        return None  # the regulation form: its drift keeps the known terms (see law.py)
    return law if callable(law) else None


@dataclass
class TrackingController(TaskSpaceLaw):
    """The CLF robust adaptive tracking law (module docstring, (T2)-(T5)):
    :class:`~clfadapt.taskspace.law.TaskSpaceLaw` with ``feedforward=True``.

    The same arguments as :class:`~clfadapt.taskspace.controller.TaskSpaceController` (P, N,
    Gamma, law, robust, B, torque bound, friction, and the health, bound and guard of the one
    law) and the same W (eq. (13)). Called as ``ctrl(st, c_hat)`` it tracks the fixed
    reference x_d = 0; the loops call its :meth:`track_floats` with the reference.
    """

    feedforward: bool = True
