"""The compiled loop of :mod:`clfadapt.sim.compiled` (numba; imported only where numba is).

Three low-level helpers (numba intrinsics: a call through a C address, two loads from an
address), the manipulator's task-space state (``ManipulatorView._update``, same order of
operations) and the loop itself, :func:`run`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from clfadapt.sim.compiled import (
    COMMIT,
    DIVERGED,
    DONE,
    ENGINE_BAD,
    LAW_FAIL,
    STATE_FAIL,
    TAU_BAD,
)
from clfadapt.taskspace.law_compiled import LP_K, law, py_hypot, w_value

__all__ = ["pm_state", "run"]


@intrinsic
def _call2(typingctx: Any, fn: Any, a: Any, b: Any) -> Any:
    """Call the C function ``void f(void*, void*)`` at address ``fn`` with ``(a, b)``."""
    sig = types.void(types.intp, types.intp, types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64 = ir.IntType(64)
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [i64, i64]).as_pointer())
        builder.call(f, [args[1], args[2]])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _load_intp(typingctx: Any, addr: Any) -> Any:
    """The pointer-sized integer stored at address ``addr``."""
    sig = types.intp(types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.load(builder.inttoptr(args[0], ir.IntType(64).as_pointer()))

    return sig, codegen


@intrinsic
def _load_f64(typingctx: Any, addr: Any) -> Any:
    """The float64 stored at address ``addr``."""
    sig = types.float64(types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.load(builder.inttoptr(args[0], ir.DoubleType().as_pointer()))

    return sig, codegen


@njit(cache=True)
def _cond_2col(a: float, b: float, c: float) -> float:
    """clfadapt.robots.base.cond_2col."""
    lmax = 0.5 * (a + c) + py_hypot(0.5 * (a - c), b)
    if lmax <= 0.0:
        return math.inf
    lmin = (a * c - b * b) / lmax
    if lmin <= 0.0:
        return math.inf
    return math.sqrt(lmax / lmin)


@njit(cache=True)
def pm_state(efc: int, Mv: np.ndarray, qv: np.ndarray, qp: np.ndarray, qb: np.ndarray,
             gi: np.ndarray, gf: np.ndarray, J: np.ndarray) -> tuple:
    """ManipulatorView._update: fills J (3, 2), returns (x1x, x1y, x2x, x2y, m00, m01, m11,
    bx, by, cond, ok); efc = the address of efc_J. ``ok`` is False where the view raises
    (a chain exactly stretched or folded)."""
    kxx, kxy, kyy, qx, qy, dx, dy = gi[30], gi[31], gi[32], gi[33], gi[34], gi[35], gi[36]
    m00 = Mv[kxx] if kxx >= 0 else 0.0  # task-space mass, starting from the EE's own
    m01 = Mv[kxy] if kxy >= 0 else 0.0
    m11 = Mv[kyy] if kyy >= 0 else 0.0
    bx = qb[dx]
    by = qb[dy]
    a00 = 0.0  # J^T J
    a01 = 0.0
    a11 = 0.0
    for c in range(3):
        b = 12 + 6 * c
        o, ia, ip, ka, kb, kc = gi[b], gi[b + 1], gi[b + 2], gi[b + 3], gi[b + 4], gi[b + 5]
        sg = gf[c]
        ga = _load_f64(efc + 8 * gi[o]) * sg
        gb = _load_f64(efc + 8 * gi[o + 1]) * sg
        gc = _load_f64(efc + 8 * gi[o + 2]) * sg
        gd = _load_f64(efc + 8 * gi[o + 3]) * sg
        det = ga * gd - gb * gc
        if det == 0.0:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.inf, False
        s00 = gd / det
        s01 = -gb / det
        s10 = -gc / det
        s11 = ga / det
        w1 = qv[ia]
        w2 = w1 + qv[ip]
        w1 *= w1
        w2 *= w2
        cx = w1 * (gc - gd) + w2 * gd
        cy = -(w1 * (ga - gb) + w2 * gb)
        v0 = s00 * cx + s01 * cy  # (Sdot xd)_i = S_i c_i
        v1 = s10 * cx + s11 * cy
        maa = Mv[ka] if ka >= 0 else 0.0
        mpa = Mv[kb] if kb >= 0 else 0.0
        mpp = Mv[kc] if kc >= 0 else 0.0
        u00 = maa * s00 + mpa * s10  # M_i S_i
        u01 = maa * s01 + mpa * s11
        u10 = mpa * s00 + mpp * s10
        u11 = mpa * s01 + mpp * s11
        m00 += s00 * u00 + s10 * u10  # + S_i^T M_i S_i
        m01 += s00 * u01 + s10 * u11
        m11 += s01 * u01 + s11 * u11
        h0 = qb[ia] + maa * v0 + mpa * v1  # qfrc_bias + M Sdot xd
        h1 = qb[ip] + mpa * v0 + mpp * v1
        bx += s00 * h0 + s10 * h1
        by += s01 * h0 + s11 * h1
        a00 += s00 * s00
        a01 += s00 * s01
        a11 += s01 * s01
        J[c, 0] = s00
        J[c, 1] = s01
    x1x = qp[qx] + gf[3] - gf[5]
    x1y = qp[qy] + gf[4] - gf[6]
    return (x1x, x1y, qv[dx], qv[dy], m00, m01, m11, bx, by, _cond_2col(a00, a01, a11), True)


@njit(cache=True)
def run(fn1: int, fn2: int, mp: int, dp: int, efc_off: int, i: int, stop_at: int,
        resume: bool, steps: int, dt: float, lim2: float, limit: float, Mv: np.ndarray, qv: np.ndarray,
        qp: np.ndarray, qb: np.ndarray, ctrl: np.ndarray, qfrc: np.ndarray,
        warn: np.ndarray, wl: np.ndarray, masks: np.ndarray, warn0: int, gi: np.ndarray,
        gf: np.ndarray, lp: np.ndarray, hp: np.ndarray, Cw: np.ndarray, has_w: bool,
        table: np.ndarray, snap_rows: np.ndarray, snap_src: np.ndarray,
        anchor_rows: np.ndarray, anchor_src: np.ndarray, every: int,
        st: np.ndarray) -> tuple:
    """Steps from sample ``i`` (``resume``: its row is written, go on after the commit) until
    a stop or the row of ``stop_at`` (a commit); returns (code, sample).

    ``st``: [Chat (4), x of the sample (4), cond (1), Chat' (4), tau (k)], carried between
    calls; ``wl`` the warning counters last seen; ``masks`` [bad, bad in mj_step1] over them.
    """
    k = int(lp[LP_K])
    J = np.empty((k, 2))
    tau = st[13:13 + k]
    cond_max = gf[7]
    nan_from = hp[11]
    C11, C12, C21, C22 = hp[1], hp[2], hp[3], hp[4]
    sinus = hp[0] != 0.0
    ncols = table.shape[1]
    nw = wl.shape[0]
    while True:
        if not resume:
            _call2(fn1, mp, dp)
            t = i * dt
            efc = _load_intp(dp + efc_off)
            (x1x, x1y, x2x, x2y, m00, m01, m11, bx, by, cond, ok) = pm_state(
                efc, Mv, qv, qp, qb, gi, gf, J)
            st[8] = cond
            if not ok or cond > cond_max:
                return STATE_FAIL, i
            st[4] = x1x
            st[5] = x1y
            st[6] = x2x
            st[7] = x2y
            ss = x1x * x1x + x1y * x1y + x2x * x2x + x2y * x2y
            if not ss < lim2:
                if not math.isfinite(ss) or math.sqrt(ss) > limit:  # divergence_message
                    return DIVERGED, i
            h11, h12, h21, h22 = st[0], st[1], st[2], st[3]
            d11, d12, d21, d22, V, a, beta, sat, ok = law(
                x1x, x1y, x2x, x2y, m00, m01, m11, J, bx, by, h11, h12, h21, h22, lp, tau)
            if not ok:
                return LAW_FAIL, i
            W = w_value(V, h11, h12, h21, h22, Cw, lp) if has_w else math.nan
            st[9] = d11
            st[10] = d12
            st[11] = d21
            st[12] = d22
            snap_rows[i, :] = snap_src
            if every > 0 and i % every == 0:
                anchor_rows[i // every, :] = anchor_src
            row = table[i]
            row[0] = t
            row[1] = x1x
            row[2] = x1y
            row[3] = x2x
            row[4] = x2y
            row[5] = h11
            row[6] = h12
            row[7] = h21
            row[8] = h22
            for j in range(k):
                row[9 + j] = tau[j]
            row[9 + k] = V
            row[10 + k] = W
            row[11 + k] = a
            row[12 + k] = beta
            row[ncols - 1] = 1.0 if sat else 0.0
            if i == stop_at:
                return COMMIT, i
        resume = False
        if i == steps:
            return DONE, i
        for j in range(k):
            v = tau[j]
            if v - v != 0.0:  # NaN or +-Inf
                return TAU_BAD, i
        t = i * dt
        x2x = st[6]
        x2y = st[7]
        if t >= nan_from:
            fx = math.nan
            fy = math.nan
        else:
            if sinus:
                d1 = hp[5] * math.sin(hp[7] * t + hp[9])
                d2 = hp[6] * math.sin(hp[8] * t + hp[10])
            else:
                d1 = hp[5]
                d2 = hp[6]
            fx = -(C11 * x2x + C12 * x2y) + d1 * x2x
            fy = -(C21 * x2x + C22 * x2y) + d2 * x2y
        for j in range(k):
            ctrl[gi[37 + j]] = tau[j]
        qfrc[gi[40]] = fx
        qfrc[gi[41]] = fy
        _call2(fn2, mp, dp)
        changed = False
        for w in range(nw):
            if warn[w] != wl[w]:
                changed = True
        if changed:
            total = 0
            for w in range(nw):
                total += warn[w] * masks[0, w]
            if total != warn0:
                return ENGINE_BAD, i
            for w in range(nw):
                wl[w] = warn[w]
        st[0] += dt * st[9]
        st[1] += dt * st[10]
        st[2] += dt * st[11]
        st[3] += dt * st[12]
        i += 1
