"""The peers of the planar manipulator (:mod:`clfadapt.taskspace.baselines`,
:mod:`clfadapt.taskspace.tracking_peers`) in the form :mod:`clfadapt.sim.compiled_kernel`
compiles (numba, ``error_model="numpy"``; issue 25).

The readable references are the peers' own ``__call__`` (regulation: :class:`PDFriction`,
:class:`ComputedTorque`, :class:`SlotineLi` with either regressor, :class:`Ref10` with or
without its torque bound) and ``track_floats`` (tracking: :class:`TrackingComputedTorque`,
:class:`AugmentedPD` and :class:`TrackingSlotineLi`, the last two with the engine's Coriolis
matrix: ``CoriolisProbe.symbols``, which the kernel runs itself, ``compiled_kernel._coriolis``:
the plant's qpos into the probe's own mjData, mj_fwdPosition, the velocity map S, three
mj_fwdVelocity with qvel = S v and the view's bias each, through the same C addresses);
:func:`peer` is the same arithmetic, term by term and in the same order (so the same bits:
the minimum-norm allocation J (J^T J)^-1 F, computed torque's V = X^T P X added left to right
as ``fsum_lr``, Sontag's p_s with CPython's hypot (``law_compiled.py_hypot`` in the kernel),
``TorqueBound.scale``'s ratio as Python's ``max``). W is the peer's own: V for computed
torque; V + 1/2 tr(Ctilde^T Gamma^-1 Ctilde) for Slotine-Li and ref. [10], whose
``np.sum(E * (Gamma^-1 @ E))`` equals the law's left-to-right form where Gamma^-1 is diagonal
(numpy's 2 x 2 matmul rounds otherwise for a full one: about 2 % of random cases differ, so a
full Gamma falls back where W is logged); PD+ has none (NaN).

The friction compensation, regulating (``baselines._known_force``: the bias plus J^T f_nom
(J X2)) and tracking (``tracking_peers._friction_force``: J^T f_nom(J xdot) from 0), is one
helper, :func:`_friction`: each joint's qd = J_j . v as a sum of two products and libm's
``tanh`` (``math.tanh``), in both the Python peers and the kernel. (The regulating peers
used numpy's ``tanh`` and ``J @ X2`` until issue 25: they differ from libm's ``tanh`` and a
sum of products in the last bit on a third of random ``tanh`` arguments and 56 % of random
J X2 on this AVX-512 machine.)

Not taken (the Python loop runs, by name): a friction model of another number of joints than
motors, and a tracking peer whose Coriolis probe is not a ``CoriolisProbe`` of the plant's
own view.

The peer's numbers follow the law's vector (``lp``, :mod:`clfadapt.taskspace.law_compiled`:
``LP_K`` and ``LP_GI``, the rest zero) from ``PV0 = LP_VEC + 5 k`` on (:func:`pack`):

=====================  =======================================================================
``PV_KIND``            1 PD, 2 computed torque, 3 Slotine-Li (r = qr'), 4 Slotine-Li (r = X2),
                       5 ref. [10], 6 computed torque tracking, 7 PD+ tracking, 8 Slotine-Li
                       tracking (r = qr'), 9 Slotine-Li tracking (r = xdot)
``PV_A``    4          Kp (PD, PD+, computed torque), Lambda (Slotine-Li), Lambda1 (ref. [10])
``PV_B``    4          Kd (PD, PD+, computed torque), K_D (Slotine-Li), Lambda2 (ref. [10])
``PV_C``    4          the true C (computed torque), Gamma (Slotine-Li, ref. [10])
``PV_L3``   4          Lambda3 (ref. [10])
``PV_P``    16         P (computed torque, ref. [10]), row-major
``PV_W``               0: W = V; 1: W = V + 1/2 tr(Ctilde^T Gamma^-1 Ctilde) (``LP_GI``)
``PV_BOUND``           ref. [10]'s torque bound: 0 none, 1 one for all, 2 one each
``PV_FR``              1: the peer's friction compensation (its v_eps at ``PV_VEPS``)
``PV_VEPS``
``PV_SYM``  6          the sample's Christoffel symbols (c111, c112, c122, c211, c212, c222),
                       written by the kernel before the peer (PD+, Slotine-Li tracking)
``PV_VEC``  3 k        the bound (k), Coulomb (k), viscous (k)
=====================  =======================================================================

This module imports no numba; :data:`COMPILED` names the functions the kernel module jits.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from clfadapt.sim.compiled_abi import source_digest
from clfadapt.taskspace import law_compiled as lc

__all__ = ["COMPILED", "PEER_KINDS", "is_peer", "pack", "peer", "peer_w", "unsupported"]

SOURCE_SHA256 = source_digest(__file__)  # the code this process imported (the kernel cache key)

COMPILED = ("_allocate", "_friction", "_sontag", "peer", "peer_w")

PV_KIND, PV_A, PV_B, PV_C, PV_L3, PV_P = 0, 1, 5, 9, 13, 17
PV_W, PV_BOUND, PV_FR, PV_VEPS = 33, 34, 35, 36
PV_SYM = 37  # the six Christoffel symbols of the sample (the kernel writes them)
PV_VEC = 43

K_PD, K_CT, K_SL, K_SLX2, K_REF10, K_CT_TRACK = 1.0, 2.0, 3.0, 4.0, 5.0, 6.0
K_PDP, K_SLT, K_SLT_XDOT = 7.0, 8.0, 9.0  # PD+ and Slotine-Li tracking (C_cor)

_hypot = math.hypot  # the kernel binds law_compiled.py_hypot (CPython's hypot, bit for bit)

# the peer classes, by name (is_peer, unsupported); the last two read the engine's Coriolis
PEER_KINDS = ("PDFriction", "ComputedTorque", "SlotineLi", "Ref10", "TrackingComputedTorque",
              "AugmentedPD", "TrackingSlotineLi")


def _allocate(J: Any, k: int, fx: float, fy: float, tau: Any) -> bool:
    """baselines.min_norm_torque / tracking_peers._allocate into tau (k,); False where
    det(J^T J) = 0 (Python raises ZeroDivisionError there)."""
    g11 = 0.0
    g12 = 0.0
    g22 = 0.0
    for j in range(k):
        r0 = J[2 * j]
        r1 = J[2 * j + 1]
        g11 += r0 * r0
        g12 += r0 * r1
        g22 += r1 * r1
    det = g11 * g22 - g12 * g12
    if det == 0.0:
        return False
    y1 = (g22 * fx - g12 * fy) / det
    y2 = (g11 * fy - g12 * fx) / det
    for j in range(k):
        tau[j] = J[2 * j] * y1 + J[2 * j + 1] * y2
    return True


def _friction(J: Any, k: int, vx: float, vy: float, lp: Any, o: int, fx: float,
              fy: float) -> tuple[float, float]:
    """(fx, fy) + J^T f_nom(J v) [N], joint by joint: qd = J_j . v [rad/s], f_nom = fc
    tanh(qd / v_eps) + b qd [N m] (Coulomb fc, viscous b and v_eps at ``PV_VEC + k``,
    ``PV_VEC + 2 k``, ``PV_VEPS`` of the peer's numbers from ``o``); the sums of
    ``tracking_peers._friction_force`` (from 0) and of ``baselines._known_force`` (from the
    bias)."""
    v_eps = lp[o + PV_VEPS]
    for j in range(k):
        jx = J[2 * j]
        jy = J[2 * j + 1]
        qd = jx * vx + jy * vy
        t = lp[o + PV_VEC + k + j] * math.tanh(qd / v_eps) + lp[o + PV_VEC + 2 * k + j] * qd
        fx += jx * t
        fy += jy * t
    return fx, fy


def _sontag(a: float, beta: float) -> float:
    """control.feedback.sontag_gain: p_s(a, beta), 0 where beta <= 0."""
    if beta <= 0.0:
        return 0.0
    r = _hypot(a, beta)
    if a >= 0.0:
        return (a + r) / beta
    return beta / (r - a)


def peer(x1x: float, x1y: float, x2x: float, x2y: float, vdx: float, vdy: float, adx: float,
         ady: float, m11: float, m12: float, m22: float, J: Any, bx: float, by: float,
         c11: float, c12: float, c21: float, c22: float, lp: Any, tau: Any) -> tuple:
    """The peer of ``lp`` at the state the controller sees (X [m, m/s]; tracking: the error,
    with xdot_d (vdx, vdy) [m/s] and xddot_d (adx, ady) [m/s^2]), M = [[m11, m12], [m12,
    m22]] in kg, J (k, 2) row-major, bias (bx, by) [N], its estimate Chat (c11 ... c22):
    writes tau (k,) [N m] and returns (d11, d12, d21, d22, V, a, beta, saturated, ok) as the
    loop reads the peer's output (Chat' row-major; NaN where the peer has no such quantity);
    ``ok`` False where the peer raises (a singular J^T J or M)."""
    k = int(lp[lc.LP_K])
    o = lc.LP_VEC + 5 * k
    kind = lp[o + PV_KIND]
    nan = math.nan
    p11, p12, p21, p22 = lp[o + PV_A], lp[o + PV_A + 1], lp[o + PV_A + 2], lp[o + PV_A + 3]
    q11, q12, q21, q22 = lp[o + PV_B], lp[o + PV_B + 1], lp[o + PV_B + 2], lp[o + PV_B + 3]
    if kind <= K_REF10 and lp[o + PV_FR] != 0.0:  # a regulation peer's known force:
        bx, by = _friction(J, k, x2x, x2y, lp, o, bx, by)  # baselines._known_force
    if kind == K_PD:  # PDFriction.__call__
        fx = bx - (p11 * x1x + p12 * x1y) - (q11 * x2x + q12 * x2y)
        fy = by - (p21 * x1x + p22 * x1y) - (q21 * x2x + q22 * x2y)
        ok = _allocate(J, k, fx, fy, tau)
        return 0.0, 0.0, 0.0, 0.0, nan, nan, nan, False, ok
    if kind == K_PDP or kind == K_SLT or kind == K_SLT_XDOT:  # C_cor: the sample's symbols
        vx = x2x + vdx
        vy = x2y + vdy
        y = o + PV_SYM  # coriolis_matrix(symbols, vx, vy)
        k11 = lp[y] * vx + lp[y + 1] * vy
        k12 = lp[y + 1] * vx + lp[y + 2] * vy
        k21 = lp[y + 3] * vx + lp[y + 4] * vy
        k22 = lp[y + 4] * vx + lp[y + 5] * vy
        ffx = 0.0
        ffy = 0.0
        if lp[o + PV_FR] != 0.0:  # tracking_peers._friction_force
            ffx, ffy = _friction(J, k, vx, vy, lp, o, 0.0, 0.0)
        if kind == K_PDP:  # AugmentedPD.track_floats
            fx = (m11 * adx + m12 * ady + bx - (k11 * x2x + k12 * x2y) + ffx
                  - (p11 * x1x + p12 * x1y) - (q11 * x2x + q12 * x2y))
            fy = (m12 * adx + m22 * ady + by - (k21 * x2x + k22 * x2y) + ffy
                  - (p21 * x1x + p22 * x1y) - (q21 * x2x + q22 * x2y))
            ok = _allocate(J, k, fx, fy, tau)
            return 0.0, 0.0, 0.0, 0.0, nan, nan, nan, False, ok
        # TrackingSlotineLi.track_floats (Lambda in PV_A, K_D in PV_B, Gamma in PV_C)
        qrx = vdx - (p11 * x1x + p12 * x1y)  # qr'
        qry = vdy - (p21 * x1x + p22 * x1y)
        ax = adx - (p11 * x2x + p12 * x2y)  # qr''
        ay = ady - (p21 * x2x + p22 * x2y)
        sx = x2x + (p11 * x1x + p12 * x1y)  # s = xdot - qr'
        sy = x2y + (p21 * x1x + p22 * x1y)
        rx = qrx if kind == K_SLT else vx
        ry = qry if kind == K_SLT else vy
        fx = (m11 * ax + m12 * ay + bx - (k11 * sx + k12 * sy) + ffx
              + c11 * rx + c12 * ry - (q11 * sx + q12 * sy))
        fy = (m12 * ax + m22 * ay + by - (k21 * sx + k22 * sy) + ffy
              + c21 * rx + c22 * ry - (q21 * sx + q22 * sy))
        h11 = lp[o + PV_C]
        h12 = lp[o + PV_C + 1]
        h21 = lp[o + PV_C + 2]
        h22 = lp[o + PV_C + 3]
        e1 = -(h11 * sx + h12 * sy)  # -Gamma s
        e2 = -(h21 * sx + h22 * sy)
        V = 0.5 * (sx * (m11 * sx + m12 * sy) + sy * (m12 * sx + m22 * sy))
        ok = _allocate(J, k, fx, fy, tau)
        return e1 * rx, e1 * ry, e2 * rx, e2 * ry, V, nan, nan, False, ok
    if kind == K_CT or kind == K_CT_TRACK:  # ComputedTorque.__call__ / track_floats
        t11, t12, t21, t22 = lp[o + PV_C], lp[o + PV_C + 1], lp[o + PV_C + 2], lp[o + PV_C + 3]
        if kind == K_CT:  # (-A - B, not 0 - A - B: the sign of a zero)
            ux = -(p11 * x1x + p12 * x1y) - (q11 * x2x + q12 * x2y)
            uy = -(p21 * x1x + p22 * x1y) - (q21 * x2x + q22 * x2y)
            fx = m11 * ux + m12 * uy + bx + t11 * x2x + t12 * x2y
            fy = m12 * ux + m22 * uy + by + t21 * x2x + t22 * x2y
        else:
            ux = adx - (p11 * x1x + p12 * x1y) - (q11 * x2x + q12 * x2y)
            uy = ady - (p21 * x1x + p22 * x1y) - (q21 * x2x + q22 * x2y)
            vx = x2x + vdx
            vy = x2y + vdy
            ffx = 0.0
            ffy = 0.0
            if lp[o + PV_FR] != 0.0:  # tracking_peers._friction_force
                ffx, ffy = _friction(J, k, vx, vy, lp, o, 0.0, 0.0)
            fx = m11 * ux + m12 * uy + bx + t11 * vx + t12 * vy + ffx
            fy = m12 * ux + m22 * uy + by + t21 * vx + t22 * vy + ffy
        V = 0.0  # fsum_lr(X_i fsum_lr(P_ij X_j)), left to right from 0
        for i in range(4):
            xi = x1x if i == 0 else (x1y if i == 1 else (x2x if i == 2 else x2y))
            r = o + PV_P + 4 * i
            s = 0.0
            s += lp[r] * x1x
            s += lp[r + 1] * x1y
            s += lp[r + 2] * x2x
            s += lp[r + 3] * x2y
            V += xi * s
        ok = _allocate(J, k, fx, fy, tau)
        return 0.0, 0.0, 0.0, 0.0, V, nan, nan, False, ok
    g11, g12, g21, g22 = lp[o + PV_C], lp[o + PV_C + 1], lp[o + PV_C + 2], lp[o + PV_C + 3]
    if kind == K_SL or kind == K_SLX2:  # SlotineLi.__call__
        qrx = -(p11 * x1x + p12 * x1y)  # qr'
        qry = -(p21 * x1x + p22 * x1y)
        ax = -(p11 * x2x + p12 * x2y)  # qr''
        ay = -(p21 * x2x + p22 * x2y)
        sx = x2x - qrx
        sy = x2y - qry
        rx = qrx if kind == K_SL else x2x
        ry = qry if kind == K_SL else x2y
        fx = m11 * ax + m12 * ay + bx + c11 * rx + c12 * ry - (q11 * sx + q12 * sy)
        fy = m12 * ax + m22 * ay + by + c21 * rx + c22 * ry - (q21 * sx + q22 * sy)
        ok = _allocate(J, k, fx, fy, tau)
        e1 = -(g11 * sx + g12 * sy)
        e2 = -(g21 * sx + g22 * sy)
        V = 0.5 * (sx * (m11 * sx + m12 * sy) + sy * (m12 * sx + m22 * sy))
        return e1 * rx, e1 * ry, e2 * rx, e2 * ry, V, nan, nan, False, ok
    # Ref10.__call__
    pp = o + PV_P
    v0 = 2.0 * (lp[pp] * x1x + lp[pp + 1] * x1y + lp[pp + 2] * x2x + lp[pp + 3] * x2y)
    v1 = 2.0 * (lp[pp + 4] * x1x + lp[pp + 5] * x1y + lp[pp + 6] * x2x + lp[pp + 7] * x2y)
    v2 = 2.0 * (lp[pp + 8] * x1x + lp[pp + 9] * x1y + lp[pp + 10] * x2x + lp[pp + 11] * x2y)
    v3 = 2.0 * (lp[pp + 12] * x1x + lp[pp + 13] * x1y + lp[pp + 14] * x2x
                + lp[pp + 15] * x2y)
    V = 0.5 * (v0 * x1x + v1 * x1y + v2 * x2x + v3 * x2y)
    det = m11 * m22 - m12 * m12
    if det == 0.0:
        return 0.0, 0.0, 0.0, 0.0, V, nan, nan, False, False
    w1 = (m22 * v2 - m12 * v3) / det
    w2 = (m11 * v3 - m12 * v2) / det
    beta = 0.0  # fsum_lr(g * g for g in lgv)
    for j in range(k):
        g = J[2 * j] * w1 + J[2 * j + 1] * w2
        beta += g * g
    e11, e12, e21, e22 = (lp[o + PV_L3], lp[o + PV_L3 + 1], lp[o + PV_L3 + 2],
                          lp[o + PV_L3 + 3])
    g1x = p11 * x1x + p12 * x1y  # Lambda1 X1
    g1y = p21 * x1x + p22 * x1y
    g2x = q11 * x1x + q12 * x1y + e11 * x2x + e12 * x2y  # Lambda2 X1 + Lambda3 X2
    g2y = q21 * x1x + q22 * x1y + e21 * x2x + e22 * x2y
    a = v0 * g1x + v1 * g1y + v2 * g2x + v3 * g2y
    a -= w1 * (c11 * x2x + c12 * x2y + bx) + w2 * (c21 * x2x + c22 * x2y + by)
    p = _sontag(a, beta)
    for j in range(k):
        tau[j] = -p * (J[2 * j] * w1 + J[2 * j + 1] * w2)
    sat = False
    bk = lp[o + PV_BOUND]
    if bk != 0.0:  # TorqueBound.scale: the ratio as Python's max (the first of equals)
        ratio = 0.0
        for j in range(k):
            lim = lp[o + PV_VEC] if bk == 1.0 else lp[o + PV_VEC + j]
            v = abs(tau[j]) if bk == 1.0 else abs(tau[j]) / lim
            if j == 0 or v > ratio:
                ratio = v
        if bk == 1.0:
            ratio = ratio / lp[o + PV_VEC]
        if ratio > 1.0:
            for j in range(k):
                tau[j] = tau[j] / ratio
            sat = True
    r1 = -(g11 * w1 + g12 * w2)
    r2 = -(g21 * w1 + g22 * w2)
    return r1 * x2x, r1 * x2y, r2 * x2x, r2 * x2y, V, a, beta, sat, True


def peer_w(V: float, h11: float, h12: float, h21: float, h22: float, C: Any,
           lp: Any) -> float:
    """The peer's W: V (``PV_W`` 0), else V + 1/2 tr((Chat - C)^T Gamma^-1 (Chat - C)) with
    Gamma^-1 at ``LP_GI`` (diagonal: :func:`unsupported`), in ``np.sum``'s order."""
    k = int(lp[lc.LP_K])
    if lp[lc.LP_VEC + 5 * k + PV_W] == 0.0:
        return V
    e11, e12, e21, e22 = h11 - C[0], h12 - C[1], h21 - C[2], h22 - C[3]
    g11, g12, g21, g22 = lp[lc.LP_GI], lp[lc.LP_GI + 1], lp[lc.LP_GI + 2], lp[lc.LP_GI + 3]
    return V + 0.5 * (e11 * (g11 * e11 + g12 * e21) + e12 * (g11 * e12 + g12 * e22)
                      + e21 * (g21 * e11 + g22 * e21) + e22 * (g21 * e12 + g22 * e22))


# -- the Python side -----------------------------------------------------------------------------


def is_peer(controller: Any) -> bool:
    """Whether ``controller`` is exactly one of the peer classes (a subclass may change it)."""
    from clfadapt.taskspace import baselines, tracking_peers

    kind = type(controller)
    return any(kind is getattr(baselines, n, None) or kind is getattr(tracking_peers, n, None)
               for n in PEER_KINDS)


def unsupported(controller: Any, k: int, has_w: bool, view: Any = None) -> str | None:
    """None where :func:`peer` reproduces this peer (``is_peer``), else what it does not take
    (the words of the loop's note); ``has_w``: the run logs the peer's W; ``view``: the
    plant's (a tracking peer's Coriolis probe must read it)."""
    from clfadapt.control.saturation import TorqueBound
    from clfadapt.taskspace.baselines import Ref10, SlotineLi
    from clfadapt.taskspace.tracking_peers import TrackingComputedTorque

    c = controller
    name = type(c).__name__
    if name in ("AugmentedPD", "TrackingSlotineLi"):
        from clfadapt.robots.coriolis import CoriolisProbe
        from clfadapt.robots.planar_pm import ManipulatorView

        pr = c._probe
        if type(pr) is not CoriolisProbe or pr.view is not view or type(
                pr._shadow) is not ManipulatorView:
            return f"the peer {name} without a Coriolis probe on this view (bind_engine)"
        if name == "TrackingSlotineLi" and has_w:
            gi = np.asarray(c.gamma_inv, dtype=float)
            if gi[0, 1] != 0.0 or gi[1, 0] != 0.0:
                return (f"the W of the peer {name} with a full Gamma (numpy's 2 x 2 matmul "
                        "rounds otherwise)")
    fr = c.friction
    if fr is not None and (len(fr._coulomb) != k or len(fr._viscous) != k):
        return f"a friction model of {len(fr._coulomb)} joints for {k} motors"
    if type(c) is TrackingComputedTorque or name in ("AugmentedPD", "TrackingSlotineLi"):
        return None
    if type(c) in (SlotineLi, Ref10):
        gi = np.asarray(c.gamma_inv, dtype=float)
        if has_w and (gi[0, 1] != 0.0 or gi[1, 0] != 0.0):
            return (f"the W of the peer {name} with a full Gamma (numpy's 2 x 2 matmul "
                    "rounds otherwise)")
    if type(c) is Ref10:
        b = c._bound
        if b is not None and not (isinstance(b, TorqueBound) and (
                b.is_scalar or len(b.limits) == k)):
            return f"a torque bound of {len(b.limits)} entries for {k} motors"
    return None


def pack(controller: Any, k: int) -> np.ndarray:
    """The law's vector  # (LP_VEC + 5 k + PV_VEC + 3 k,) for a peer :func:`unsupported`
    takes."""
    from clfadapt.taskspace.baselines import ComputedTorque, PDFriction, Ref10, SlotineLi

    c = controller
    o = lc.LP_VEC + 5 * k
    lp = np.zeros(o + PV_VEC + 3 * k)
    lp[lc.LP_K] = k

    def put(at: int, rows: Any) -> None:
        lp[o + at:o + at + 4] = np.asarray(rows, dtype=float).reshape(4)

    if type(c) is PDFriction:
        lp[o + PV_KIND] = K_PD
        put(PV_A, c._Kp)
        put(PV_B, c._Kd)
    elif type(c).__name__ in ("AugmentedPD", "TrackingSlotineLi"):
        slt = type(c).__name__ == "TrackingSlotineLi"
        lp[o + PV_KIND] = K_PDP if not slt else (K_SLT if c._qr else K_SLT_XDOT)
        put(PV_A, c._Kp if not slt else c._L)
        put(PV_B, c._Kd if not slt else c._K)
        if slt:
            put(PV_C, c._G)
            lp[o + PV_W] = 1.0
            lp[lc.LP_GI:lc.LP_GI + 4] = np.asarray(c.gamma_inv, dtype=float).reshape(4)
    elif type(c) is ComputedTorque or type(c).__name__ == "TrackingComputedTorque":
        lp[o + PV_KIND] = K_CT if type(c) is ComputedTorque else K_CT_TRACK
        put(PV_A, c._Kp)
        put(PV_B, c._Kd)
        put(PV_C, c._C)
        lp[o + PV_P:o + PV_P + 16] = np.asarray(c._P, dtype=float).reshape(16)
    elif type(c) is SlotineLi:
        lp[o + PV_KIND] = K_SL if c.regressor == "qr" else K_SLX2
        put(PV_A, c._L)
        put(PV_B, c._K)
        put(PV_C, c._G)
        lp[o + PV_W] = 1.0
        lp[lc.LP_GI:lc.LP_GI + 4] = np.asarray(c.gamma_inv, dtype=float).reshape(4)
    elif type(c) is Ref10:
        lp[o + PV_KIND] = K_REF10
        put(PV_A, c._L[0])
        put(PV_B, c._L[1])
        put(PV_L3, c._L[2])
        put(PV_C, c._G)
        lp[o + PV_P:o + PV_P + 16] = np.asarray(c._P, dtype=float).reshape(16)
        lp[o + PV_W] = 1.0
        lp[lc.LP_GI:lc.LP_GI + 4] = np.asarray(c.gamma_inv, dtype=float).reshape(4)
        b = c._bound
        if b is not None:
            if b.is_scalar:
                lp[o + PV_BOUND] = 1.0
                lp[o + PV_VEC] = b.limits
            else:
                lp[o + PV_BOUND] = 2.0
                lp[o + PV_VEC:o + PV_VEC + k] = b.limits
    _pack_friction(c.friction, lp, o, k)
    return lp


def _pack_friction(fr: Any, lp: np.ndarray, o: int, k: int) -> None:
    """A peer's friction model (regulating: its known force; tracking: its feedforward)
    into ``lp`` (``PV_FR``, ``PV_VEPS``, the Coulomb and viscous vectors); none: 0."""
    if fr is not None:
        lp[o + PV_FR] = 1.0
        lp[o + PV_VEPS] = fr.v_eps
        lp[o + PV_VEC + k:o + PV_VEC + 2 * k] = fr._coulomb
        lp[o + PV_VEC + 2 * k:o + PV_VEC + 3 * k] = fr._viscous
