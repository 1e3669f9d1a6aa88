"""The task-space law of :class:`~clfadapt.taskspace.controller.TaskSpaceController`, in the
form :mod:`clfadapt.sim.compiled_kernel` compiles (numba, ``error_model="numpy"``).

The readable reference is ``TaskSpaceLaw.track_floats``; :func:`law` is the same
arithmetic, term by term and in the same order (so the same bits: ``math.hypot`` is CPython's
own algorithm, reproduced by :func:`py_hypot`), on a flat parameter vector instead of the
controller's attributes, and on pointers (``J[2 j + c]``, ``lp[i]``: a C pointer in the
compiled code, any indexable in Python):

=====================  =======================================================================
``LP_P``    16         P, row-major (V = X^T P X)
``LP_PB``   16         P B (paper-B's margin V_x B X = 2 X^T P B X); used when ``LP_HAS_B``
``LP_N``    2          the box bounds N_1, N_2
``LP_G``    4          Gamma, row-major (Chat' = -Gamma w X2^T)
``LP_GI``   4          Gamma^-1 (for W)
``LP_ROBUST``          0 none, 1 worst-case, 2 paper
``LP_HAS_B``           1 with paper-B's margin
``LP_BOUND``           0 unbounded, 1 one bound for every actuator, 2 one each
``LP_FRICTION``        0 no compensation, 1 the exact robust cover, 2 the boundary layer
``LP_VEPS``, ``LP_BL2``  the friction's v_eps [rad/s] and 2 eps [m] of the boundary layer
``LP_K``               k, the number of actuators
``LP_FF``              1 with the feedforward (tracking) form, 0 Proposition 1's
``LP_AW``              the anti-windup's limit [N m] (0: none): Chat' = 0 where the command
                       asks some motor beyond it
``LP_HEALTH``          1 with a health vector D (the fault-aware law): its d_j at ``LP_VEC + 3 k``
``LP_STUCK``           1 with a known stuck torque s != 0: its s_j at ``LP_VEC + 4 k``
``LP_DOB``             1 with the disturbance feedforward (the estimator's d^, read from
                       ``xo[0:2]``): F_ff - M d^ in the feedforward form
``LP_KAPPA``           kappa of the composite adaptation (0: none): Chat' -= kappa Gamma e u^T,
                       e = M d^ read from ``xo[4:6]``
``LP_BALL``            the bounded law's ball radius B [N m] (Lin and Sontag; 0: none)
``LP_QSV``             the quantized friction's sigma_v [m/s] (taskspace.quantized.known_sign
                       beyond sigma_v |J_j|; 0: tanh(qd / v_eps))
``LP_GATE``            1: no friction cover while the encoders read the target's counts
                       (``xo[6]`` != 0, the sensor's ``at_target_cell``)
``LP_GUARD``  9        the adapt guard (taskspace.guard.AdaptGuard.rates): its kind (0 none,
                       1 projection, 2 sigma, 3 dead zone), bound, sigma, dead zone, dt (0:
                       None), its Gamma (4, row-major)
``LP_VEC``  5 k        from here on: the bound (k), Coulomb (k), viscous (k), d (k), s (k)
=====================  =======================================================================

A new feature is a new slot (or flag) here, its packing in :func:`pack_law` and its term in
:func:`law`, in the same place as in ``track_floats``. :func:`pack_law` refuses a controller it
cannot reproduce (:class:`Unsupported`, with the reason the loop's note gives).

This module imports no numba: the functions are plain Python source that the kernel module
jits (:data:`COMPILED` names them), so a run that loads the cached kernel never imports it.
No division here can be by zero where ``track_floats`` does not raise (``det == 0`` is
returned as ``ok = False``): the compiled code has no Python exceptions.
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np

from clfadapt.control.controller import Law
from clfadapt.control.robust import RobustTerm
from clfadapt.sim.compiled_abi import source_digest

__all__ = ["COMPILED", "Unsupported", "law", "pack_health", "pack_law", "py_hypot",
           "w_value"]

SOURCE_SHA256 = source_digest(__file__)  # the code this process imported (the kernel cache key)

# jitted by clfadapt.sim.compiled_kernel, in this order
COMPILED = ("_frexp_exp", "_pow2", "py_hypot", "_known_sign", "_guard", "law", "w_value")

LP_P, LP_PB, LP_N, LP_G, LP_GI = 0, 16, 32, 34, 38
LP_ROBUST, LP_HAS_B, LP_BOUND, LP_FRICTION, LP_VEPS, LP_BL2, LP_K = 42, 43, 44, 45, 46, 47, 48
LP_FF = 49
LP_AW = 50
LP_HEALTH, LP_STUCK = 51, 52
LP_DOB = 53
LP_KAPPA = 54
LP_GUARD = 55  # kind, bound, sigma, deadzone, dt, Gamma (4)
LP_BALL = 64
LP_QSV, LP_GATE = 65, 66
LP_VEC = 67

_GUARD_CODE = {"none": 0.0, "projection": 1.0, "sigma": 2.0, "deadzone": 3.0}

_ROBUST_CODE = {RobustTerm.NONE: 0, RobustTerm.WORST_CASE: 1, RobustTerm.PAPER: 2}


class Unsupported(Exception):
    """The compiled step cannot reproduce this run; ``str()`` says what it lacks."""


def pack_law(controller: object, k: int, disturbance: Any = None,
             residual: Any = None, cover_gate: Any = None, detect: bool = False) -> np.ndarray:
    """The parameter vector of a :class:`TaskSpaceController` for :func:`law`  # (67 + 5k,).

    ``disturbance``: the estimator's d^ the caller hands the kernel (the bound ``disturbance``
    method of the filter it runs); the law's own ``disturbance`` must be that one.
    ``residual``: likewise the estimator's M d^ (its bound ``residual``) for the composite
    adaptation's prediction error; ``cover_gate`` the encoders' ``at_target_cell`` for the
    quantized friction's gate. ``detect``: the caller runs the supervisor's detector (and its
    residual source) itself (:mod:`clfadapt.taskspace.detect_compiled`); else refused.

    Raises:
        Unsupported: not exactly a TaskSpaceController (a subclass may change the law), or
            an option the compiled law does not have.
    """
    from clfadapt.sim.faults import FaultMode
    from clfadapt.taskspace.controller import TaskSpaceController
    from clfadapt.taskspace.fault_aware import FaultAwareController
    from clfadapt.taskspace.fault_tolerant import FaultTolerantController
    from clfadapt.taskspace.guard import AdaptGuard

    kind = type(controller)
    if kind not in (TaskSpaceController, FaultTolerantController, FaultAwareController):
        raise Unsupported(f"the controller {kind.__name__}")
    c = controller
    if kind is FaultAwareController:  # the supervisor told of the faults: compiled.py's
        if not detect and (c.mode is not FaultMode.KNOWN or c.detector is not None):
            raise Unsupported("the fault detector (--fault-mode detect)")
        if not detect and c.residual_source is not None:
            raise Unsupported("a fault-aware controller reading an estimator's residual")
        if c._n != 0 or c.events:
            raise Unsupported("a fault-aware controller that has run before (reset() it)")
    # the one law's terms this kernel has not compiled yet (clfadapt.taskspace.law)
    for on, what in ((c._rates is not None and (type(c.guard) is not AdaptGuard
                                                or c._rates != c.guard.rates),
                      "an adapt guard"),
                     (c.disturbance is not None and (disturbance is None
                                                     or c.disturbance != disturbance),
                      "the disturbance feedforward"),
                     (c._kappa is not None and (residual is None
                                                or c.residual != residual),
                      "the composite adaptation"),
                     (c.cover_gate is not None and (cover_gate is None
                                                    or c.cover_gate != cover_gate),
                      "the encoder's quantized friction")):
        if on:
            raise Unsupported(what)
    lp = np.zeros(LP_VEC + 5 * k)
    lp[LP_P:LP_P + 16] = c._Pf
    if c._PB2f is not None:
        lp[LP_PB:LP_PB + 16] = c._PB2f
        lp[LP_HAS_B] = 1.0
    lp[LP_N], lp[LP_N + 1] = c._N1, c._N2
    lp[LP_G:LP_G + 4] = c._Gf
    lp[LP_GI:LP_GI + 4] = c._Gif
    lp[LP_ROBUST] = _ROBUST_CODE[c.robust]
    lp[LP_K] = k
    lp[LP_FF] = 1.0 if c.feedforward else 0.0
    if c._aw is not None:  # a positive limit (the law refuses any other)
        lp[LP_AW] = c._aw
    bound = c._bound
    if bound is not None:
        if bound.is_scalar:
            lp[LP_BOUND] = 1.0
            lp[LP_VEC] = bound.limits
        else:
            if len(bound.limits) != k:
                raise Unsupported(f"a torque bound of {len(bound.limits)} entries for {k} motors")
            lp[LP_BOUND] = 2.0
            lp[LP_VEC:LP_VEC + k] = bound.limits
    fr = c.friction
    if fr is not None:
        if len(fr._coulomb) != k or len(fr._viscous) != k:
            raise Unsupported(f"a friction model of {len(fr._coulomb)} joints for {k} motors")
        lp[LP_FRICTION] = 1.0 if c._bl2 is None else 2.0
        lp[LP_VEPS] = fr.v_eps
        lp[LP_BL2] = 0.0 if c._bl2 is None else c._bl2
        lp[LP_VEC + k:LP_VEC + 2 * k] = fr._coulomb
        lp[LP_VEC + 2 * k:LP_VEC + 3 * k] = fr._viscous
    if c.law is not Law.PROP1 and c.law is not Law.PAPER_B:  # pragma: no cover - new laws
        raise Unsupported(f"law {c.law.value}")
    if c.bound is not None:
        lp[LP_BALL] = c.bound
    if c._qsv is not None:
        lp[LP_QSV] = c._qsv
    lp[LP_GATE] = c.cover_gate is not None
    lp[LP_DOB] = 1.0 if c.disturbance is not None and c.feedforward else 0.0
    if c._kappa is not None:
        lp[LP_KAPPA] = c._kappa
    if c._rates is not None:
        g = c.guard
        lp[LP_GUARD:LP_GUARD + 5] = (_GUARD_CODE[g.kind], g.bound, g.sigma, g.deadzone,
                                     0.0 if g.dt is None else g.dt)
        lp[LP_GUARD + 5:LP_GUARD + 9] = g._g
    pack_health(c, lp, k)
    return lp


def pack_health(controller: Any, lp: np.ndarray, k: int) -> None:
    """The controller's health (d (k,), s (k,) [N m]; ``set_health``) into ``lp``, in place:
    the kernel reads it from the next sample on (the fault-aware supervisor changes it).

    Raises:
        Unsupported: a health vector or stuck torques of other than k entries.
    """
    eff, stuck = controller._eff, controller._stuck
    for vec, what in ((eff, "a health vector"), (stuck, "stuck torques")):
        if vec is not None and len(vec) != k:
            raise Unsupported(f"{what} of {len(vec)} entries for {k} motors")
    lp[LP_HEALTH] = eff is not None
    lp[LP_VEC + 3 * k:LP_VEC + 4 * k] = 1.0 if eff is None else eff
    has_stuck = stuck is not None and any(sj != 0.0 for sj in stuck)  # as track_floats
    lp[LP_STUCK] = has_stuck
    lp[LP_VEC + 4 * k:LP_VEC + 5 * k] = stuck if has_stuck else 0.0


# Three primitives the kernel module binds to LLVM instructions; here their Python meaning.
def _fma(a: float, b: float, c: float) -> float:
    """a b + c with one rounding (``llvm.fma``; compiled only: Python 3.11 has no fma)."""
    raise NotImplementedError("_fma exists compiled only")


def _f64_bits(x: float) -> int:
    """The IEEE-754 bits of x as a signed 64-bit integer (a bitcast)."""
    return struct.unpack("<q", struct.pack("<d", x))[0]


def _bits_f64(b: int) -> float:
    """The float64 with bits b (a bitcast)."""
    return struct.unpack("<d", struct.pack("<q", b))[0]


_DBL_MIN = 2.2250738585072014e-308


def _frexp_exp(x: float) -> int:
    """``math.frexp(x)[1]`` for a finite x > 0, from the bits (numba's frexp calls a helper
    of its own library, which a loaded kernel does not have)."""
    e = (_f64_bits(x) >> 52) & 0x7FF
    if e == 0:  # subnormal: scale by 2^64 (exact) first
        e = ((_f64_bits(x * 18446744073709551616.0) >> 52) & 0x7FF) - 64
    return e - 1022


def _pow2(n: int) -> float:
    """``math.ldexp(1.0, n)`` for -1074 <= n <= 1023 (exact)."""
    if n >= -1022:
        return _bits_f64((n + 1023) << 52)
    return _bits_f64((n + 2045) << 52) * _DBL_MIN


def py_hypot(a: float, b: float) -> float:
    """CPython's ``math.hypot(a, b)`` bit for bit (``vector_norm`` of Modules/mathmodule.c:
    power-of-two scaling, exact squares, compensated sum, a corrected square root); libm's
    hypot differs from it in the last bit for about 0.2% of arguments."""
    x = abs(a)
    y = abs(b)
    mx = 0.0
    if x > mx:
        mx = x
    if y > mx:
        mx = y
    if math.isinf(mx):
        return mx
    if math.isnan(x) or math.isnan(y):
        return math.nan
    if mx == 0.0:
        return mx
    e = _frexp_exp(mx)
    pre = 1.0
    if e < -1023:  # subnormals to normals
        x /= _DBL_MIN
        y /= _DBL_MIN
        pre = _DBL_MIN
        e = _frexp_exp(mx / _DBL_MIN)
    scale = _pow2(-e)
    csum = 1.0
    f1 = 0.0
    f2 = 0.0
    for v in (x * scale, y * scale):
        hi = v * v
        lo = _fma(v, v, -hi)
        s = csum + hi
        f2 += hi - (s - csum)
        csum = s
        f1 += lo
    h = math.sqrt(csum - 1.0 + (f1 + f2))
    hi = -h * h
    lo = _fma(-h, h, -hi)
    s = csum + hi
    f2 += hi - (s - csum)
    csum = s
    f1 += lo
    h += (csum - 1.0 + (f1 + f2)) / (2.0 * h)
    return pre * (h / scale)


def law(x1x: float, x1y: float, x2x: float, x2y: float, vdx: float, vdy: float, adx: float,
        ady: float, m11: float, m12: float, m22: float, J: Any, bx: float, by: float,
        c11: float, c12: float, c21: float, c22: float, lp: Any, tau: Any, xo: Any) -> tuple:
    """``track_floats`` compiled: writes tau (k,) [N m] and the known force ``last_known``
    (-bias - J^T f_nom [+ J^T s]) [N] into ``xo[2:4]``, with friction the mismatch bounds
    ``last_mismatch`` (k,) [N m] into ``xo[7:7 + k]`` (without, the caller's zeros stay; with
    ``LP_DOB`` it reads the estimator's d^ [m/s^2] from ``xo[0:2]``), and returns
    (d11, d12, d21, d22, V, a, beta, saturated, ok) at the error state X for the reference
    velocity (vdx, vdy) [m/s] and acceleration (adx, ady) [m/s^2] (zero: regulation);
    M = [[m11, m12], [m12, m22]] (kg), J (k, 2) row-major, bias (bx, by) [N]. ``ok`` is
    False where ``track_floats`` raises (det M = 0): the caller lets the reference raise it."""
    k = int(lp[LP_K])
    v0 = 2.0 * (lp[0] * x1x + lp[1] * x1y + lp[2] * x2x + lp[3] * x2y)  # V_x = 2 P X
    v1 = 2.0 * (lp[4] * x1x + lp[5] * x1y + lp[6] * x2x + lp[7] * x2y)
    v2 = 2.0 * (lp[8] * x1x + lp[9] * x1y + lp[10] * x2x + lp[11] * x2y)
    v3 = 2.0 * (lp[12] * x1x + lp[13] * x1y + lp[14] * x2x + lp[15] * x2y)
    V = 0.5 * (v0 * x1x + v1 * x1y + v2 * x2x + v3 * x2y)
    det = m11 * m22 - m12 * m12
    if det == 0.0:
        return 0.0, 0.0, 0.0, 0.0, V, 0.0, 0.0, False, False
    w1 = (m22 * v2 - m12 * v3) / det  # w = M^-1 v2 = (L_e V)^T
    w2 = (m11 * v3 - m12 * v2) / det
    ff = lp[LP_FF] != 0.0
    ux = x2x + vdx  # u = xdot, the regressor of C (X2 in regulation)
    uy = x2y + vdy
    if ff:  # F_ff = M xdd_d + bias + Chat u (+ J^T f_nom in the loop)
        fx = m11 * adx + m12 * ady + bx + c11 * ux + c12 * uy
        fy = m12 * adx + m22 * ady + by + c21 * ux + c22 * uy
    else:  # the known force -bias - J^T f_nom
        fx = -bx
        fy = -by
    kx = -bx  # the known force, for the estimator's prediction (last_known)
    ky = -by
    beta = 0.0
    rho_f = 0.0  # robust bound on the friction mismatch, matched through L_g V
    g11 = 0.0  # J^T J (the feedforward's allocation)
    g12 = 0.0
    g22 = 0.0
    friction = lp[LP_FRICTION]
    v_eps = lp[LP_VEPS]
    bl2 = lp[LP_BL2]
    fc0 = LP_VEC + k
    vi0 = LP_VEC + 2 * k
    health = lp[LP_HEALTH] != 0.0
    ef0 = LP_VEC + 3 * k
    qsv = lp[LP_QSV]
    cover = not (lp[LP_GATE] != 0.0 and xo[6] != 0.0)
    for j in range(k):  # tau holds L_g V = (D J w)^T until the gain
        jx = J[2 * j]
        jy = J[2 * j + 1]
        g = jx * w1 + jy * w2  # (J w)_j, the full row (the friction cover's)
        if health:
            e = lp[ef0 + j]
            ge = e * g
            e2 = e * e
            g11 += e2 * jx * jx
            g12 += e2 * jx * jy
            g22 += e2 * jy * jy
        else:
            ge = g
            g11 += jx * jx
            g12 += jx * jy
            g22 += jy * jy
        tau[j] = ge
        beta += ge * ge
        if friction != 0.0:
            fc = lp[fc0 + j]
            qd = jx * ux + jy * uy
            if qsv == 0.0:
                th = math.tanh(qd / v_eps)
            else:  # the sign only beyond the speed estimate's std (taskspace.quantized)
                th = _known_sign(qd, qsv * py_hypot(jx, jy))
            t = fc * th + lp[vi0 + j] * qd
            kx -= jx * t
            ky -= jy * t
            if ff:
                fx += jx * t
                fy += jy * t
            else:
                fx -= jx * t
                fy -= jy * t
            if not cover:  # the target lies in the count's cell: no cover
                pass
            elif friction == 2.0:  # the smooth robust term (taskspace.boundary_layer)
                e = bl2 * py_hypot((jx * m22 - jy * m12) / det, (jy * m11 - jx * m12) / det)
                if e > 0.0:
                    rho_f += g * math.tanh(g / e) * fc * (1.0 - (th if th >= 0.0 else -th))
            else:
                rho_f += (g if g >= 0.0 else -g) * fc * (1.0 - (th if th >= 0.0 else -th))
            xo[7 + j] = fc * (1.0 - (th if th >= 0.0 else -th))  # last_mismatch
    sx = 0.0  # a known stuck torque's task force J^T s
    sy = 0.0
    stuck = lp[LP_STUCK] != 0.0
    if stuck:
        sk0 = LP_VEC + 4 * k
        for j in range(k):
            sx += J[2 * j] * lp[sk0 + j]
            sy += J[2 * j + 1] * lp[sk0 + j]
    if ff or stuck:  # track_floats' last_known
        xo[2] = kx + sx
        xo[3] = ky + sy
    else:
        xo[2] = kx
        xo[3] = ky
    robust = lp[LP_ROBUST]
    has_ff = False
    y1 = 0.0
    y2 = 0.0
    if ff:  # tracking: the known force and Chat u cancelled by a minimum-norm feedforward
        if stuck:
            fx -= sx
            fy -= sy
        if lp[LP_DOB] != 0.0:  # the estimated unmodelled force cancelled: F_d = -M d^
            dhx = xo[0]
            dhy = xo[1]
            fx += -(m11 * dhx + m12 * dhy)
            fy += -(m12 * dhx + m22 * dhy)
        gdet = g11 * g22 - g12 * g12
        if gdet > 0.0:
            has_ff = True
            y1 = (g22 * fx - g12 * fy) / gdet
            y2 = (g11 * fy - g12 * fx) / gdet
        a = v0 * x2x + v1 * x2y  # L_f V, f = (X2 ; 0)
        if robust == 1.0:
            u1 = w1 * ux
            u2 = w2 * uy
            a += (lp[LP_N] * (u1 if u1 >= 0.0 else -u1)
                  + lp[LP_N + 1] * (u2 if u2 >= 0.0 else -u2) + rho_f)
        elif robust == 2.0:
            a += lp[LP_N] * (w1 * ux) + lp[LP_N + 1] * (w2 * uy)
    else:  # Proposition 1: the known terms in the drift
        if stuck:  # law._cancel_stuck: -D J (J^T D^2 J)^-1 J^T s, none where singular
            a00 = 0.0
            a01 = 0.0
            a11 = 0.0
            for j in range(k):
                jx = J[2 * j]
                jy = J[2 * j + 1]
                e = lp[ef0 + j] if health else 1.0
                e2 = e * e
                a00 += e2 * jx * jx
                a01 += e2 * jx * jy
                a11 += e2 * jy * jy
            sdet = a00 * a11 - a01 * a01
            if sdet > 0.0:
                has_ff = True
                y1 = -(a11 * sx - a01 * sy) / sdet
                y2 = -(a00 * sy - a01 * sx) / sdet
        a = v0 * x2x + v1 * x2y + w1 * fx + w2 * fy  # L_f V
        a -= w1 * (c11 * ux + c12 * uy) + w2 * (c21 * ux + c22 * uy)  # L_{Chat} V
        if robust == 1.0:
            u1 = w1 * ux
            u2 = w2 * uy
            a += (lp[LP_N] * (u1 if u1 >= 0.0 else -u1)
                  + lp[LP_N + 1] * (u2 if u2 >= 0.0 else -u2) + rho_f)
        elif robust == 2.0:
            a += lp[LP_N] * w1 * ux + lp[LP_N + 1] * w2 * uy
    if lp[LP_HAS_B] != 0.0:  # paper-B margin V_x B X = 2 X^T P B X
        q = LP_PB
        s0 = lp[q] * x1x + lp[q + 1] * x1y + lp[q + 2] * x2x + lp[q + 3] * x2y
        s1 = lp[q + 4] * x1x + lp[q + 5] * x1y + lp[q + 6] * x2x + lp[q + 7] * x2y
        s2 = lp[q + 8] * x1x + lp[q + 9] * x1y + lp[q + 10] * x2x + lp[q + 11] * x2y
        s3 = lp[q + 12] * x1x + lp[q + 13] * x1y + lp[q + 14] * x2x + lp[q + 15] * x2y
        a += 2.0 * (x1x * s0 + x1y * s1 + x2x * s2 + x2y * s3)
    saturated = False
    ball = lp[LP_BALL]
    if ball == 0.0:
        if beta <= 0.0:  # Sontag's gain
            p = 0.0
        else:
            rr = py_hypot(a, beta)
            p = (a + rr) / beta if a >= 0.0 else beta / (rr - a)
        p = -p
        for j in range(k):
            tau[j] = p * tau[j]  # -p_s L_g V
    else:  # Lin and Sontag's ball (control.bounded.lin_sontag_ball), of radius B - |tau_ff|
        R = ball
        if has_ff:  # the feedforward takes its share of the ball first
            n2 = 0.0  # fsum_lr(v * v for v in tau_ff): left to right, on any Python
            for j in range(k):
                v = J[2 * j] * y1 + J[2 * j + 1] * y2
                if health:
                    v = lp[ef0 + j] * v
                n2 += v * v
            R = ball - math.sqrt(n2)
        if R > 0.0:
            b2 = 0.0
            for j in range(k):
                b2 += tau[j] * tau[j]
            if b2 <= 0.0:  # lin_sontag_gain
                pg = 0.0
            else:
                kap = 1.0 / (R * R)
                q = kap * R * R * b2
                r = py_hypot(a, q)
                kk = 1.0 + math.sqrt(1.0 + kap * q)
                pg = (a + r) / (b2 * kk) if a >= 0.0 else q * q / ((r - a) * b2 * kk)
            p = -pg
            n2 = 0.0
            for j in range(k):
                tau[j] = p * tau[j]
                n2 += tau[j] * tau[j]
            n = math.sqrt(n2)
            if n >= R:  # the margin keeps every |tau_j| <= B after rounding
                sc = R * (1.0 - 1e-12) / n
                for j in range(k):
                    tau[j] = tau[j] * sc
                saturated = True
        else:
            for j in range(k):
                tau[j] = 0.0
            saturated = True
    if has_ff:
        for j in range(k):  # tau_ff + tau_fb, tau_ff = D J (J^T D^2 J)^-1 F_ff
            if health:
                tau[j] = lp[ef0 + j] * (J[2 * j] * y1 + J[2 * j + 1] * y2) + tau[j]
            else:
                tau[j] = (J[2 * j] * y1 + J[2 * j + 1] * y2) + tau[j]
    bound = lp[LP_BOUND]
    if bound != 0.0:  # TorqueBound.scale: max() keeps the first of equals, as Python's
        ratio = 0.0
        for j in range(k):
            r = abs(tau[j])
            if bound == 2.0:
                r = r / lp[LP_VEC + j]
            if j == 0 or r > ratio:
                ratio = r
        if bound == 1.0:
            ratio = ratio / lp[LP_VEC]
        if ratio > 1.0:
            for j in range(k):
                tau[j] = tau[j] / ratio
            saturated = True
    r1 = -(lp[LP_G] * w1 + lp[LP_G + 1] * w2)  # r = -Gamma w; Chat' = r u^T
    r2 = -(lp[LP_G + 2] * w1 + lp[LP_G + 3] * w2)
    d11 = r1 * ux
    d12 = r1 * uy
    d21 = r2 * ux
    d22 = r2 * uy
    kap = lp[LP_KAPPA]
    if kap != 0.0:  # composite: Chat' -= kappa Gamma e u^T, e = M d^ ~ Ctilde u
        ex = xo[4]
        ey = xo[5]
        q1 = kap * (lp[LP_G] * ex + lp[LP_G + 1] * ey)  # kappa Gamma e
        q2 = kap * (lp[LP_G + 2] * ex + lp[LP_G + 3] * ey)
        d11 -= q1 * ux
        d12 -= q1 * uy
        d21 -= q2 * ux
        d22 -= q2 * uy
    gk = lp[LP_GUARD]
    if gk != 0.0:
        d11, d12, d21, d22 = _guard(x1x, x1y, x2x, x2y, c11, c12, c21, c22, d11, d12, d21,
                                    d22, lp)
    aw = lp[LP_AW]
    if aw > 0.0:  # anti-windup: no adaptation while a motor cannot deliver the command
        for j in range(k):
            v = tau[j]
            if v > aw or v < -aw:
                d11 = 0.0
                d12 = 0.0
                d21 = 0.0
                d22 = 0.0
                break
    return d11, d12, d21, d22, V, a, beta, saturated, True


def _known_sign(qd: float, width: float) -> float:
    """taskspace.quantized.known_sign: sgn(qd) tanh((|qd| - width) / width) beyond width."""
    a = (qd if qd >= 0.0 else -qd) - width
    if a <= 0.0:
        return 0.0
    th = math.tanh(a / width)
    return th if qd > 0.0 else -th


def _guard(x1x: float, x1y: float, x2x: float, x2y: float, c11: float, c12: float,
           c21: float, c22: float, d11: float, d12: float, d21: float, d22: float,
           lp: Any) -> tuple:
    """``AdaptGuard.rates`` compiled: the guarded Chat' (4 floats, row-major)."""
    g = LP_GUARD
    kind = lp[g]
    if kind == 3.0:  # dead zone
        if math.sqrt(x1x * x1x + x1y * x1y + x2x * x2x + x2y * x2y) < lp[g + 3]:
            return 0.0, 0.0, 0.0, 0.0
        return d11, d12, d21, d22
    if kind == 2.0:  # sigma
        s = lp[g + 2]
        return d11 - s * c11, d12 - s * c12, d21 - s * c21, d22 - s * c22
    if kind != 1.0:
        return d11, d12, d21, d22
    B = lp[g + 1]
    n2 = c11 * c11 + c12 * c12 + c21 * c21 + c22 * c22
    cr = c11 * d11 + c12 * d12 + c21 * d21 + c22 * d22  # <Chat, R>
    if n2 >= B * B and cr > 0.0:
        g11 = lp[g + 5]
        g12 = lp[g + 6]
        g21 = lp[g + 7]
        g22 = lp[g + 8]
        q11 = g11 * c11 + g12 * c21  # Gamma Chat
        q12 = g11 * c12 + g12 * c22
        q21 = g21 * c11 + g22 * c21
        q22 = g21 * c12 + g22 * c22
        lam = cr / (c11 * q11 + c12 * q12 + c21 * q21 + c22 * q22)
        d11 -= lam * q11
        d12 -= lam * q12
        d21 -= lam * q21
        d22 -= lam * q22
    h = lp[g + 4]
    if h != 0.0:  # keep the explicit-Euler step in the ball
        n11 = c11 + h * d11
        n12 = c12 + h * d12
        n21 = c21 + h * d21
        n22 = c22 + h * d22
        nn = math.sqrt(n11 * n11 + n12 * n12 + n21 * n21 + n22 * n22)
        if nn > B:
            kk = B / nn
            d11 = (kk * n11 - c11) / h
            d12 = (kk * n12 - c12) / h
            d21 = (kk * n21 - c21) / h
            d22 = (kk * n22 - c22) / h
    return d11, d12, d21, d22


def w_value(V: float, h11: float, h12: float, h21: float, h22: float, C: Any,
            lp: Any) -> float:
    """W = V + 1/2 tr((Chat - C)^T Gamma^-1 (Chat - C)), as ``TaskSpaceController.W``."""
    e11, e12, e21, e22 = h11 - C[0], h12 - C[1], h21 - C[2], h22 - C[3]
    g11, g12, g21, g22 = lp[LP_GI], lp[LP_GI + 1], lp[LP_GI + 2], lp[LP_GI + 3]
    return V + 0.5 * (e11 * (g11 * e11 + g12 * e21) + e12 * (g11 * e12 + g12 * e22)
                      + e21 * (g21 * e11 + g22 * e21) + e22 * (g21 * e12 + g22 * e22))
