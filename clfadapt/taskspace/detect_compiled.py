"""The residual detector of :mod:`clfadapt.taskspace.fault_detect` in the form
:mod:`clfadapt.sim.compiled_kernel` compiles (numba, ``error_model="numpy"``; issue 25).

The readable reference is ``ResidualDetector.check`` / ``check_residual`` / ``store``;
:func:`check` and :func:`store` are the same arithmetic, term by term and in the same order
(so the same bits), for the detector without identification and without a payload bound (the
ball |C|_F <= c_bound; exact measurements or the estimator's noise terms). The lists and the
deque of the Python detector are slots of one flat float vector ``ds`` (its state) and one of
parameters ``dp``; the change test's history is a ring buffer of ``lag`` entries. No
allocation, no Python object: the kernel passes C pointers, Python (the tests) numpy arrays.

``dp`` (:func:`pack`):

================  ==========================================================================
``DP_NOISY``      1 with the noise terms (``check_residual``, r = M d^), 0 exact (``check``)
``DP_N``   2      the box bounds N_1, N_2
``DP_CB``         c_bound [N s/m]
``DP_FLOOR``      floor [N]
``DP_PERSIST``    persist, ``DP_LAG`` lag [samples]
``DP_VCREEP``     v_creep [rad/s]
``DP_NK``         the noise terms: k, v_std [m/s], d_std, dchange_std [m/s^2], spread
``DP_INVDT``      1 / dt [1/s] (the difference quotient)
``DP_LIM``        has a limit, the supervisor's limit [N m] (the command clamped in F_pred)
``DP_TWO``        2.0: Python's ``x ** 2`` is libm's ``pow(x, 2.0)``, which differs from
                  ``x * x`` in the last bit for about 0.08 % of arguments (measured); the
                  kernel calls ``pow`` with this run-time 2.0, so LLVM cannot fold it to x * x
``DP_PB``         the payload bound pbar [kg] (``--detect-payload``; 0: none)
``DP_FC``  k      the detector's Coulomb friction per joint [N m] (0: none)
================  ==========================================================================

``ds``: [has a prediction, M (3), F_pred (2), X2 (2), Chat (4), the static and the change
test's candidates (2) and counts (2), max_ratio, inconsistent, declarations, the history's
length and next slot, this sample's residual (2), the change thresholds are set, this sample
was tested, the motor declared, the accelerations kept and their next slot]; from ``DS_J``
on: J (2 k), the mismatch (k), the static thresholds (k), the change thresholds (k), scratch
(the generators (3 k), a margin per strip (k)), the history: ``lag`` entries of [r (2), X2
(2), Chat (4), |N X2|, the generators (3 k)]; the payload's generators of this sample (static,
change: 3 each); the task accelerations of the last 2 lag + 1 samples (2 each, a ring).

This module imports no numba; :data:`COMPILED` names the functions the kernel module jits.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from clfadapt.sim.compiled_abi import source_digest

__all__ = ["COMPILED", "DS_CAND", "DS_DECL", "DS_HN", "DS_J", "check", "pack", "restart",
           "store", "sync", "unsupported"]

SOURCE_SHA256 = source_digest(__file__)  # the code this process imported (the kernel cache key)

COMPILED = ("_sizes", "_spread", "_strips", "check", "store", "restart")

DP_NOISY, DP_N, DP_CB, DP_FLOOR, DP_PERSIST, DP_LAG, DP_VCREEP = 0, 1, 3, 4, 5, 6, 7
DP_NK = 8  # k, v_std, d_std, dchange_std, spread
DP_INVDT = 13
DP_LIM = 14  # has a limit, the limit
DP_TWO = 16  # 2.0, read at run time: x ** 2 is libm's pow (not always x * x), unfolded
DP_PB = 17  # the payload bound pbar [kg] (0: none)
DP_FC = 18

DS_PREV, DS_M, DS_F, DS_P, DS_CHAT = 0, 1, 4, 6, 8
DS_CAND, DS_COUNT, DS_MAXR, DS_INC, DS_NDEC = 12, 14, 16, 17, 18
DS_HN, DS_HH, DS_RES, DS_THR1, DS_TESTED, DS_DECL = 19, 20, 21, 23, 24, 25
DS_AN, DS_AH = 26, 27  # the accelerations kept (the payload's deque): how many, next slot
DS_J = 28

_SQRT2 = math.sqrt(2.0)
LAG_CAP = 256
"""The longest change-test lag the kernel's ring buffer takes [samples] (35 through the
estimator, 15 exact)."""


def _sizes(k: int, lag: int) -> tuple[int, int, int, int, int, int, int, int]:
    """(mismatch, static thr, change thr, generators, margins, history, entry width, the
    payload's generators; then the accelerations' ring of 2 lag + 1 pairs, to the end)."""
    mo = DS_J + 2 * k
    t0 = mo + k
    t1 = t0 + k
    go = t1 + k
    xo = go + 3 * k
    ho = xo + k
    hw = 9 + 3 * k
    return mo, t0, t1, go, xo, ho, hw, ho + lag * hw


def _size(k: int, lag: int) -> int:
    """The length of ``ds``."""
    return _sizes(k, lag)[7] + 6 + 2 * (2 * lag + 1)


def _spread(ds: Any, ao: int, cap: int, an: int, ah: int, i: int, s: int) -> float:
    """fault_detect's ``spread(i)``: max |a_i - a_j| over max(0, i - s) <= j < i, over the
    ring of accelerations at ``ao`` (``an`` kept, the next slot ``ah``, ``cap`` slots)."""
    b = ao + 2 * ((ah - an + i + cap) % cap)
    cx = ds[b]
    cy = ds[b + 1]
    big = 0.0
    lo = i - s if i - s > 0 else 0
    for j in range(lo, i):
        b = ao + 2 * ((ah - an + j + cap) % cap)
        qx = ds[b]
        qy = ds[b + 1]
        q = (cx - qx) * (cx - qx) + (cy - qy) * (cy - qy)
        if q > big:
            big = q
    return math.sqrt(big)


def _strips(ds: Any, rx: float, ry: float, rho: float, k: int, go: int, g2: int, ng2: int,
            g3: int, ng3: int, xo: int, extra: bool, to: int) -> tuple:
    """fault_detect._strips on the slots of ``ds``: J at ``DS_J``, the generators (gx, gy, m)
    at ``go`` (k of them), then at ``g2`` (``ng2``), then at ``g3`` (``ng3``), the margins
    at ``xo`` (with ``extra``), the thresholds written at ``to``: (worst ratio,
    candidate)."""
    worst = 0.0
    cand = -1
    for i in range(k):
        jx = ds[DS_J + 2 * i]
        jy = ds[DS_J + 2 * i + 1]
        ni = math.sqrt(jx * jx + jy * jy)
        thr = rho + ds[xo + i] if extra else rho
        for g in range(k + ng2 + ng3):
            if g < k:
                b = go + 3 * g
            elif g < k + ng2:
                b = g2 + 3 * (g - k)
            else:
                b = g3 + 3 * (g - k - ng2)
            gx = ds[b]
            gy = ds[b + 1]
            m = ds[b + 2]
            if m != 0.0:
                c = jx * gy - jy * gx
                thr += (c if c >= 0.0 else -c) / ni * m
        ds[to + i] = thr
        c = rx * jy - ry * jx
        q = (c if c >= 0.0 else -c) / ni / thr
        if q > worst:
            worst = q
        if q <= 1.0:
            cand = i if cand == -1 else -2
    return worst, cand


def check(dp: Any, ds: Any, lp_health: bool, eff: Any, e0: int, k: int, x2x: float,
          x2y: float, rx: float, ry: float, accx: float, accy: float) -> int:
    """``ResidualDetector.check`` (exact: ``rx``, ``ry``, ``accx``, ``accy`` unused) or
    ``check_residual`` (noisy: r = (rx, ry) [N], M d^, and the acceleration estimate (accx,
    accy) [m/s^2], used with a payload bound) at this sample, X2 = (x2x, x2y) [m/s] what the
    controller sees (true coordinates); the motors believed off are those with
    ``eff[e0 + j] == 0`` (with ``lp_health``). Returns the 0-based motor declared, or -1."""
    noisy = dp[DP_NOISY] != 0.0
    two = dp[DP_TWO]
    if not noisy:
        ds[DS_RES] = 0.0
        ds[DS_RES + 1] = 0.0
    else:
        ds[DS_RES] = rx
        ds[DS_RES + 1] = ry
    if ds[DS_PREV] == 0.0:
        ds[DS_TESTED] = 0.0
        return -1
    ds[DS_TESTED] = 1.0
    lag = int(dp[DP_LAG])
    mo, t0, t1, go, xo, ho, hw, _n = _sizes(k, lag)
    m00 = ds[DS_M]
    m01 = ds[DS_M + 1]
    m11 = ds[DS_M + 2]
    px = ds[DS_P]
    py = ds[DS_P + 1]
    if not noisy:  # the difference quotient of what the controller sees
        ax = (x2x - px) * dp[DP_INVDT]
        ay = (x2y - py) * dp[DP_INVDT]
        rx = m00 * ax + m01 * ay - ds[DS_F]
        ry = m01 * ax + m11 * ay - ds[DS_F + 1]
        accx = ax
        accy = ay
    pb = dp[DP_PB]
    po = ho + lag * hw  # the payload's generators (fault_detect's _payload)
    pmar = 0.0
    pmar1 = 0.0
    npg = 0
    if pb > 0.0:
        npg = 1
        cap = 2 * lag + 1
        ao = po + 6
        an = int(ds[DS_AN])
        ah = int(ds[DS_AH])
        ds[ao + 2 * ah] = accx  # the deque's append
        ds[ao + 2 * ah + 1] = accy
        ah = (ah + 1) % cap
        if an < cap:
            an += 1
        ds[DS_AN] = float(an)
        ds[DS_AH] = float(ah)
        ib = an - 1 - lag if an - 1 - lag > 0 else 0
        b = ao + 2 * ((ah - an + ib + cap) % cap)
        ds[po] = accx
        ds[po + 1] = accy
        ds[po + 2] = 0.5 * pb
        ds[po + 3] = accx - ds[b]
        ds[po + 4] = accy - ds[b + 1]
        ds[po + 5] = 0.5 * pb
        if noisy:  # the filter's memory and the acceleration's noise
            sw = lag - int(dp[DP_PERSIST])
            noise = pb * dp[DP_NK] * dp[DP_NK + 2] * _SQRT2
            pmar = dp[DP_NK + 4] * pb * _spread(ds, ao, cap, an, ah, an - 1, sw) + noise
            pmar1 = (pmar + dp[DP_NK + 4] * pb * _spread(ds, ao, cap, an, ah, ib, sw)
                     + noise)
            ds[po + 2] = dp[DP_NK + 4] * ds[po + 2]  # the static generator, spread
        rx += 0.5 * pb * accx  # centred: the payload's -m a with m in [0, pbar]
        ry += 0.5 * pb * accy
    # the friction mismatch over the step (fc (1 -+ |tanh|)), the generators
    vc = dp[DP_VCREEP]
    kv = dp[DP_NK] * dp[DP_NK + 1] if noisy else 0.0
    for j in range(k):
        jx = ds[DS_J + 2 * j]
        jy = ds[DS_J + 2 * j + 1]
        m = ds[mo + j]
        fc = dp[DP_FC + j]
        if fc > 0.0:
            qa = jx * px + jy * py
            qb = jx * x2x + jy * x2y
            if noisy:
                vc = dp[DP_VCREEP] + kv * math.sqrt(jx * jx + jy * jy)
                if not (qa * qb > 0.0 and (qa if qa >= 0.0 else -qa) > vc
                        and (qb if qb >= 0.0 else -qb) > vc):
                    m = 2.0 * fc - ds[mo + j]
            elif not (qa * qb > 0.0 and (qb if qb >= 0.0 else -qb) > vc):
                m = 2.0 * fc - ds[mo + j]
        ds[go + 3 * j] = jx
        ds[go + 3 * j + 1] = jy
        ds[go + 3 * j + 2] = m
    n1 = dp[DP_N]
    n2 = dp[DP_N + 1]
    c11 = ds[DS_CHAT]
    c12 = ds[DS_CHAT + 1]
    c21 = ds[DS_CHAT + 2]
    c22 = ds[DS_CHAT + 3]
    cn = math.sqrt(c11 * c11 + c12 * c12 + c21 * c21 + c22 * c22)
    ux = n1 * px
    uy = n2 * py
    nd = math.sqrt(ux * ux + uy * uy)
    cb = dp[DP_CB]
    floor = dp[DP_FLOOR]
    rho = (cb + cn) * math.sqrt(px * px + py * py) + nd + floor
    vmar = 0.0
    if not noisy:
        ratio, cand0 = _strips(ds, rx, ry, rho, k, go, po, npg, po, 0, xo, False, t0)
        s = 0.0  # sum() of |J_j| m_j, left to right (Python 3.11's)
        for j in range(k):
            gx = ds[go + 3 * j]
            gy = ds[go + 3 * j + 1]
            s += math.sqrt(gx * gx + gy * gy) * ds[go + 3 * j + 2]
        if npg:
            s += math.sqrt(accx * accx + accy * accy) * ds[po + 2]
        rdisc = rho + s
    else:
        sp = dp[DP_NK + 4]
        nmax = n1 if n1 >= n2 else n2
        vmar = (cb + nmax) * _SQRT2 * dp[DP_NK] * dp[DP_NK + 1]
        rho = sp * rho + vmar + pmar
        ks = dp[DP_NK] * dp[DP_NK + 2]
        for j in range(k):
            ds[go + 3 * j + 2] = sp * ds[go + 3 * j + 2]
            jx = ds[DS_J + 2 * j]
            jy = ds[DS_J + 2 * j + 1]
            a = m00 * jy - m01 * jx
            b = m01 * jy - m11 * jx
            ds[xo + j] = ks * (math.sqrt(math.pow(a, two) + math.pow(b, two))
                               / math.sqrt(jx * jx + jy * jy))
        ratio, cand0 = _strips(ds, rx, ry, rho, k, go, po, npg, po, 0, xo, True, t0)
        h = 0.5 * (m00 + m11)
        d = 0.5 * (m00 - m11)
        m2 = h + math.sqrt(math.pow(d, two) + m01 * m01)
        s = 0.0
        for j in range(k):
            gx = ds[go + 3 * j]
            gy = ds[go + 3 * j + 1]
            s += math.sqrt(gx * gx + gy * gy) * ds[go + 3 * j + 2]
        if npg:
            s += math.sqrt(accx * accx + accy * accy) * ds[po + 2]
        rdisc = rho + s + ks * m2 * _SQRT2
    q = math.sqrt(rx * rx + ry * ry) / rdisc
    if q > ratio:
        ratio = q
    # the change test: r_n - r_{n-lag} against the healthy change
    cand1 = -1
    ratio1 = 0.0
    hn = int(ds[DS_HN])
    hh = int(ds[DS_HH])
    ds[DS_THR1] = 0.0
    if hn == lag:
        b0 = ho + hh * hw  # the oldest entry (the next one overwritten)
        brx = ds[b0]
        bry = ds[b0 + 1]
        bpx = ds[b0 + 2]
        bpy = ds[b0 + 3]
        e11 = c11 - ds[b0 + 4]
        e12 = c12 - ds[b0 + 5]
        e21 = c21 - ds[b0 + 6]
        e22 = c22 - ds[b0 + 7]
        bnd = ds[b0 + 8]
        dvx = px - bpx
        dvy = py - bpy
        rho1 = ((cb + cn) * math.sqrt(dvx * dvx + dvy * dvy)
                + math.sqrt(e11 * e11 + e12 * e12 + e21 * e21 + e22 * e22)
                * math.sqrt(bpx * bpx + bpy * bpy) + nd + bnd + 2.0 * floor)
        ds[DS_THR1] = 1.0
        if not noisy:
            ratio1, cand1 = _strips(ds, rx - brx, ry - bry, rho1 + pmar1, k, go, b0 + 9, k,
                                    po + 3, npg, xo, False, t1)
        else:
            kc = dp[DP_NK] * dp[DP_NK + 3]
            ks = dp[DP_NK] * dp[DP_NK + 2]
            for j in range(k):  # kc |M n_j| (the static margins were ks |M n_j|)
                jx = ds[DS_J + 2 * j]
                jy = ds[DS_J + 2 * j + 1]
                a = m00 * jy - m01 * jx
                b = m01 * jy - m11 * jx
                ds[xo + j] = kc * (math.sqrt(math.pow(a, two) + math.pow(b, two))
                                   / math.sqrt(jx * jx + jy * jy))
            ratio1, cand1 = _strips(ds, rx - brx, ry - bry,
                                    dp[DP_NK + 4] * rho1 + 2.0 * vmar + pmar1, k, go, b0 + 9,
                                    k, po + 3, npg, xo, True, t1)
    # the history: this sample's entry at the next slot
    b1 = ho + hh * hw
    ds[b1] = rx
    ds[b1 + 1] = ry
    ds[b1 + 2] = px
    ds[b1 + 3] = py
    ds[b1 + 4] = c11
    ds[b1 + 5] = c12
    ds[b1 + 6] = c21
    ds[b1 + 7] = c22
    ds[b1 + 8] = nd
    for j in range(3 * k):
        ds[b1 + 9 + j] = ds[go + j]
    ds[DS_HH] = float((hh + 1) % lag)
    if hn < lag:
        ds[DS_HN] = float(hn + 1)
    declared = ds[DS_NDEC] != 0.0
    big = ratio1 if ratio1 > ratio else ratio
    if not declared and big > ds[DS_MAXR]:
        ds[DS_MAXR] = big
    out0 = ratio > 1.0
    out1 = ratio1 > 1.0
    if not (out0 or out1):
        ds[DS_COUNT] = 0.0
        ds[DS_COUNT + 1] = 0.0
        return -1
    if not declared:
        ds[DS_INC] += 1.0
    persist = dp[DP_PERSIST]
    for test in range(2):
        cand = cand0 if test == 0 else cand1
        out = out0 if test == 0 else out1
        if not out or cand < 0:
            ds[DS_COUNT + test] = 0.0
            continue
        if cand != int(ds[DS_CAND + test]):
            ds[DS_CAND + test] = float(cand)
            ds[DS_COUNT + test] = 0.0
        ds[DS_COUNT + test] += 1.0
        if ds[DS_COUNT + test] >= persist and not (lp_health and eff[e0 + cand] == 0.0):
            ds[DS_COUNT] = 0.0
            ds[DS_COUNT + 1] = 0.0
            ds[DS_NDEC] += 1.0
            ds[DS_DECL] = float(cand)
            return cand
    return -1


def store(dp: Any, ds: Any, m00: float, m01: float, m11: float, J: Any, k: int, fx: float,
          fy: float, x2x: float, x2y: float, c11: float, c12: float, c21: float, c22: float,
          mis: Any, mi: int) -> None:
    """``ResidualDetector.store``: what this sample predicts for the next (M [kg], J (k, 2)
    row-major, F_pred (fx, fy) [N], X2 [m/s], Chat, the mismatch bounds ``mis[mi + j]``
    [N m])."""
    mo = DS_J + 2 * k
    ds[DS_PREV] = 1.0
    ds[DS_M] = m00
    ds[DS_M + 1] = m01
    ds[DS_M + 2] = m11
    ds[DS_F] = fx
    ds[DS_F + 1] = fy
    ds[DS_P] = x2x
    ds[DS_P + 1] = x2y
    ds[DS_CHAT] = c11
    ds[DS_CHAT + 1] = c12
    ds[DS_CHAT + 2] = c21
    ds[DS_CHAT + 3] = c22
    for j in range(2 * k):
        ds[DS_J + j] = J[j]
    for j in range(k):
        ds[mo + j] = mis[mi + j]


def restart(ds: Any) -> None:
    """``ResidualDetector.restart``: the history and both counts start again."""
    ds[DS_HN] = 0.0
    ds[DS_HH] = 0.0
    ds[DS_CAND] = -1.0
    ds[DS_CAND + 1] = -1.0
    ds[DS_COUNT] = 0.0
    ds[DS_COUNT + 1] = 0.0


# -- the Python side: what the kernel takes, its vectors, the detector after a run ---------------


def unsupported(det: Any, k: int) -> str | None:
    """None where :func:`check` reproduces this detector, else what it does not take (the
    words of the loop's note)."""
    import sys

    from clfadapt.taskspace.fault_detect import ResidualDetector

    if type(det) is not ResidualDetector:
        return f"the detector {type(det).__name__}"
    if det.identify:
        return "the detector's identification of C (--detect-identify)"
    if sys.version_info >= (3, 12):
        return ("the detector on Python >= 3.12 (its sum() of floats compensates there; "
                "the kernel adds left to right as 3.11 does)")
    if det.coulomb and len(det.coulomb) != k:
        return f"a detector's friction of {len(det.coulomb)} joints for {k} motors"
    if det.lag > LAG_CAP:
        return f"a change-test lag of {det.lag} samples (the kernel keeps {LAG_CAP})"
    if det._prev is not None or det.declared or det.max_ratio or det.inconsistent:
        return "a detector that has run before (fresh() it)"
    return None


def pack(det: Any, limit: float | None, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(dp, ds) of a fresh detector (:func:`unsupported` None) for k motors; ``limit`` the
    supervisor's known limit [N m] (None: none)."""
    nz = det.noise
    dp = np.zeros(DP_FC + k)
    dp[DP_NOISY] = nz is not None
    dp[DP_N], dp[DP_N + 1] = det.N
    dp[DP_CB], dp[DP_FLOOR] = det.c_bound, det.floor
    dp[DP_PERSIST], dp[DP_LAG], dp[DP_VCREEP] = det.persist, det.lag, det.v_creep
    if nz is not None:
        dp[DP_NK:DP_NK + 5] = (nz.k, nz.v_std, nz.d_std, nz.dchange_std, nz.spread)
    dp[DP_INVDT] = det._inv_dt
    dp[DP_LIM] = limit is not None
    dp[DP_LIM + 1] = 0.0 if limit is None else float(limit)
    dp[DP_TWO] = 2.0
    dp[DP_PB] = det.payload_bound
    if det.coulomb:
        dp[DP_FC:DP_FC + k] = det.coulomb
    ds = np.zeros(_size(k, det.lag))
    restart(ds)
    return dp, ds


def sync(det: Any, ds: np.ndarray, k: int) -> None:
    """The kernel's detector state into the Python one, as its own calls leave it (the
    figures, the last prediction, the history, the counts, the last thresholds)."""
    lag = det.lag
    mo, _t0, _t1, _go, _xo, ho, hw, _n = _sizes(k, lag)
    v = ds.tolist()
    det.max_ratio = v[DS_MAXR]
    det.inconsistent = int(v[DS_INC])
    det._cand = [int(v[DS_CAND]), int(v[DS_CAND + 1])]
    det._count = [int(v[DS_COUNT]), int(v[DS_COUNT + 1])]
    if v[DS_PREV] == 0.0:
        return

    def rows(o: int) -> list[list[float]]:
        return [[v[o + 2 * j], v[o + 2 * j + 1]] for j in range(k)]

    det._prev = (v[DS_M], v[DS_M + 1], v[DS_M + 2], v[DS_F], v[DS_F + 1], v[DS_P],
                 v[DS_P + 1], tuple(v[DS_CHAT:DS_CHAT + 4]), rows(DS_J), v[mo:mo + k])
    hn, hh = int(v[DS_HN]), int(v[DS_HH])
    hist: deque[tuple] = deque(maxlen=lag)
    for n in range(hn):
        b = ho + ((hh - hn + n) % lag) * hw
        e = v[b:b + hw]
        hist.append((e[0], e[1], e[2], e[3], tuple(e[4:8]),
                     [(e[9 + 3 * j], e[10 + 3 * j], e[11 + 3 * j]) for j in range(k)], e[8]))
    det._hist = hist
    an, ah = int(v[DS_AN]), int(v[DS_AH])
    cap, ao = 2 * lag + 1, _sizes(k, lag)[7] + 6
    det._ahist = deque(((v[ao + 2 * ((ah - an + i + cap) % cap)],
                         v[ao + 2 * ((ah - an + i + cap) % cap) + 1]) for i in range(an)),
                       maxlen=cap)
