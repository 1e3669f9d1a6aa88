"""The residual detector of :mod:`clfadapt.taskspace.fault_detect` in the form
:mod:`clfadapt.sim.compiled_kernel` compiles (numba, ``error_model="numpy"``; issue 25).

The readable reference is ``ResidualDetector.check`` / ``check_residual`` / ``store``;
:func:`check` and :func:`store` are the same arithmetic, term by term and in the same order
(so the same bits): the ball |C|_F <= c_bound (exact measurements or the estimator's noise
terms), the payload bound, and through the estimator the identification of C
(:mod:`clfadapt.taskspace.c_ident`: the filtered signals, the polygons, the queue of slabs,
the restarts, the quarantine, the snapshots and the frozen set's test). The lists and the
deques of the Python detector are slots of one flat float vector ``ds`` (its state) and one
of parameters ``dp``; the change test's history is a ring buffer of ``lag`` entries. No
allocation, no Python object: the kernel passes C pointers, Python (the tests) numpy arrays.
A polygon lives in a slot of ``DP_VCAP`` vertices; where a sample's clipping might not fit
(4 m > the slot for a polygon of m vertices: a clip gives at most two vertices for each, a
slab is two clips) :func:`check` returns :data:`GROW` before it changes anything, and the
caller moves the state to slots twice as wide (:func:`grow`) and checks again.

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
``DP_ID``         1 with the identification of C (``identify``); then ``DP_IDELAY``,
                  ``DP_IPERIOD``, ``DP_IEVERY`` (the slabs' delay, the restarts' period, one
                  slab in every [samples]), ``DP_ISO`` (iso_emptied), ``DP_ISOBACK``,
                  ``DP_ISOHOLD``, ``DP_ISOSNAP`` [samples], ``DP_QUAR`` (the quarantine on),
                  ``DP_VCAP`` (vertices per polygon slot), ``DP_NSNAP`` (snapshots kept),
                  ``DP_A`` 9 (the filter's error dynamics A, row-major)
``DP_FC``  k      the detector's Coulomb friction per joint [N m] (0: none)
================  ==========================================================================

``ds``: [has a prediction, M (3), F_pred (2), X2 (2), Chat (4), the static and the change
test's candidates (2) and counts (2), max_ratio, inconsistent, declarations, the history's
length and next slot, this sample's residual (2), the change thresholds are set, this sample
was tested, the motor declared, the accelerations kept and their next slot]; from ``DS_J``
on: J (2 k), the mismatch (k), the static thresholds (k), the change thresholds (k), scratch
(the generators (3 k), a margin per strip (k)), the history: ``lag`` entries of [r (2), X2
(2), Chat (4), |N X2|, the generators (3 k)]; the payload's generators of this sample (static,
change: 3 each); the task accelerations of the last 2 lag + 1 samples (2 each, a ring);
with the identification (:func:`_id_sizes`): the filter's errors (4 x 3) and last inputs (4),
the last filtered regressor, the ages, the slabs pushed, emptied and dropped, the queue's
length and head, the samples identified, the frozen set's flag and last sample, the
snapshots' count and next slot, this sample's filtered values (4), the slot width, scratch
thresholds (k); the filtered values' ring (lag x 4, beside the history), the queue
((delay + 1) x 6), the polygons (row a, stagger s in slot 2 a + s), a scratch slot, the
frozen set (2 slots), the snapshots (nsnap x [sample, 2 slots]).

This module imports no numba; :data:`COMPILED` names the functions the kernel module jits.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from clfadapt.sim.compiled_abi import source_digest

__all__ = ["COMPILED", "DELAY_CAP", "DS_CAND", "DS_DECL", "DS_HN", "DS_J", "GROW", "SNAP_CAP",
           "VCAP0", "check", "grow", "pack", "restart", "store", "sync", "unsupported"]

SOURCE_SHA256 = source_digest(__file__)  # the code this process imported (the kernel cache key)

COMPILED = ("_sizes", "_size", "_id_sizes", "_spread", "_acc_push", "_strips", "_box", "_clip",
            "_inside", "_row_terms", "_filter", "_push", "_quarantine", "_iso_decide", "check",
            "store", "restart")

DP_NOISY, DP_N, DP_CB, DP_FLOOR, DP_PERSIST, DP_LAG, DP_VCREEP = 0, 1, 3, 4, 5, 6, 7
DP_NK = 8  # k, v_std, d_std, dchange_std, spread
DP_INVDT = 13
DP_LIM = 14  # has a limit, the limit
DP_TWO = 16  # 2.0, read at run time: x ** 2 is libm's pow (not always x * x), unfolded
DP_PB = 17  # the payload bound pbar [kg] (0: none)
DP_ID = 18  # 1 with the identification of C (c_ident), 0 the ball
DP_IDELAY, DP_IPERIOD, DP_IEVERY = 19, 20, 21  # its delay, period, every [samples]
DP_ISO, DP_ISOBACK, DP_ISOHOLD, DP_ISOSNAP = 22, 23, 24, 25  # iso_emptied and its samples
DP_QUAR = 26  # 1 where the quarantine is on (ident_quarantine resolved)
DP_VCAP = 27  # the vertices a polygon's slot holds (grow() doubles it)
DP_NSNAP = 28  # the snapshots kept (iso_back // iso_snap + 2)
DP_A = 29  # the filter's error dynamics A (3, 3) row-major
DP_FC = 38

DS_PREV, DS_M, DS_F, DS_P, DS_CHAT = 0, 1, 4, 6, 8
DS_CAND, DS_COUNT, DS_MAXR, DS_INC, DS_NDEC = 12, 14, 16, 17, 18
DS_HN, DS_HH, DS_RES, DS_THR1, DS_TESTED, DS_DECL = 19, 20, 21, 23, 24, 25
DS_AN, DS_AH = 26, 27  # the accelerations kept (the payload's deque): how many, next slot
DS_FCAND, DS_FCOUNT = 28, 29  # the frozen set's test: its candidate and count
DS_J = 30

# the identification's block, from _size(k, lag) on (offsets within it)
IO_FE, IO_FS, IO_LU, IO_AGE, IO_N, IO_EMP, IO_DROP = 0, 12, 16, 19, 21, 22, 23
IO_PN, IO_PH, IO_NID, IO_ISO, IO_UNTIL, IO_SN, IO_SH = 24, 25, 26, 27, 28, 29, 30
IO_FL = 31  # this sample's filtered (u~x, u~y, h~x, h~y)
IO_VCAP = 35  # DP_VCAP's copy (sync reads the layout from ds)
IO_FTHR = 36  # the frozen strips' thresholds (k, scratch)
GROW = -3
""":func:`check`'s return where a polygon's slot might not hold this sample's clipping (a
polygon of m vertices clipped twice has at most 4 m: the check waits until :func:`grow`)."""
VCAP0 = 128
"""The vertices a polygon's slot holds at the start (measured on the whole robot, 20 s on the
circle and the Lissajous figure: at most 20 vertices; the check grows it beyond 32)."""

_SQRT2 = math.sqrt(2.0)
LAG_CAP = 256
"""The longest change-test lag the kernel's ring buffer takes [samples] (35 through the
estimator, 15 exact)."""
DELAY_CAP = 1 << 16
"""The longest wait of the identification's slabs the kernel's queue takes [samples] (45, or
100 with a payload bound, by default)."""
SNAP_CAP = 4096
"""The most snapshots of the identified set the kernel keeps (22 by default: 500 / 25 + 2)."""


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


def _id_sizes(k: int, lag: int, delay: int, vcap: int, nsnap: int,
              ) -> tuple[int, int, int, int, int, int, int, int, int]:
    """The identification's block: (its start, the filtered regressors' ring (lag x 4), the
    pending slabs' ring ((delay + 1) x 6), the polygons (4 slots: row a, stagger s at
    a * 2 + s), a slot's width, the clipping's scratch slot, the frozen set (2 slots), the
    snapshots (nsnap x [sample, 2 slots]), the end). A slot: [vertex count, (x, y) x vcap]."""
    io = _size(k, lag)
    fh = io + IO_FTHR + k
    pq = fh + 4 * lag
    pw = 1 + 2 * vcap
    pg = pq + 6 * (delay + 1)
    sc = pg + 4 * pw
    iso = sc + pw
    sn = iso + 2 * pw
    return io, fh, pq, pg, pw, sc, iso, sn, sn + nsnap * (1 + 2 * pw)


def _box(ds: Any, b: int, bound: float) -> None:
    """c_ident.Polygon(bound) into the slot at ``b``: the box |x_i| <= bound."""
    ds[b] = 4.0
    ds[b + 1] = -bound
    ds[b + 2] = -bound
    ds[b + 3] = bound
    ds[b + 4] = -bound
    ds[b + 5] = bound
    ds[b + 6] = bound
    ds[b + 7] = -bound
    ds[b + 8] = bound


def _clip(ds: Any, src: int, dst: int, ax: float, ay: float, b: float) -> None:
    """c_ident.Polygon.clip: the polygon of slot ``src`` cut to {x : a . x <= b} into slot
    ``dst`` (Sutherland-Hodgman; fewer than 3 vertices: empty). The caller keeps 2 m <= the
    slot's capacity (each vertex gives at most two)."""
    n = int(ds[src])
    if n == 0:
        ds[dst] = 0.0
        return
    px = ds[src + 2 * n - 1]
    py = ds[src + 2 * n]
    fp = ax * px + ay * py - b
    m = 0
    for i in range(n):
        qx = ds[src + 1 + 2 * i]
        qy = ds[src + 2 + 2 * i]
        fq = ax * qx + ay * qy - b
        if fq <= 0.0:
            if fp > 0.0:
                s = fp / (fp - fq)
                ds[dst + 1 + 2 * m] = px + s * (qx - px)
                ds[dst + 2 + 2 * m] = py + s * (qy - py)
                m += 1
            ds[dst + 1 + 2 * m] = qx
            ds[dst + 2 + 2 * m] = qy
            m += 1
        elif fp <= 0.0:
            s = fp / (fp - fq)
            ds[dst + 1 + 2 * m] = px + s * (qx - px)
            ds[dst + 2 + 2 * m] = py + s * (qy - py)
            m += 1
        px = qx
        py = qy
        fp = fq
    ds[dst] = float(m) if m >= 3 else 0.0


def _inside(ds: Any, src: int, ax: float, ay: float, b: float, b2: float) -> bool:
    """Whether every vertex of the polygon of slot ``src`` passes both of a slab's clips,
    :func:`_clip` with (a, b), then with (-a, b2), by the same tests (``<= 0``, so a NaN
    fails): then the two clips give the polygon back as it is (every vertex kept, in its
    order, no new one) and need not run."""
    n = int(ds[src])
    nax = -ax
    nay = -ay
    for i in range(n):
        qx = ds[src + 1 + 2 * i]
        qy = ds[src + 2 + 2 * i]
        if not ax * qx + ay * qy - b <= 0.0:
            return False
        if not nax * qx + nay * qy - b2 <= 0.0:
            return False
    return True


def _row_terms(ds: Any, b: int, ufx: float, ufy: float, cb: float,
               ) -> tuple[float, float, float, float]:
    """fault_detect's ``_set_terms`` for one row's polygon (slot ``b``): (the vertex mean
    C_c (x, y), the radius max |(C - C_c) . u~| over it, the largest |C| over it, at most
    ``cb``)."""
    n = int(ds[b])
    ccx = 0.0
    ccy = 0.0
    for i in range(n):
        ccx += ds[b + 1 + 2 * i]
        ccy += ds[b + 2 + 2 * i]
    ccx /= n
    ccy /= n
    hi = ccx * ufx + ccy * ufy
    lo = hi
    big = 0.0
    for i in range(n):
        vx = ds[b + 1 + 2 * i]
        vy = ds[b + 2 + 2 * i]
        q = vx * ufx + vy * ufy
        if q > hi:
            hi = q
        elif q < lo:
            lo = q
        q = vx * vx + vy * vy
        if q > big:
            big = q
    c0 = ccx * ufx + ccy * ufy
    ra = hi - c0
    rb = c0 - lo
    sq = math.sqrt(big)
    return ccx, ccy, (rb if rb > ra else ra), (cb if cb < sq else sq)


def _filter(dp: Any, ds: Any, io: int, s0: float, s1: float, s2: float, s3: float) -> None:
    """c_ident.FilteredSignal.step of the four signals (X2 (2), Chat X2 (2)): the filtered
    values into ``ds[io + IO_FL:]``."""
    a00 = dp[DP_A]
    a01 = dp[DP_A + 1]
    a02 = dp[DP_A + 2]
    a10 = dp[DP_A + 3]
    a11 = dp[DP_A + 4]
    a12 = dp[DP_A + 5]
    a20 = dp[DP_A + 6]
    a21 = dp[DP_A + 7]
    a22 = dp[DP_A + 8]
    for i in range(4):
        if i == 0:
            v = s0
        elif i == 1:
            v = s1
        elif i == 2:
            v = s2
        else:
            v = s3
        b = io + IO_FE + 3 * i
        e0 = ds[b]
        e1 = ds[b + 1]
        e2 = ds[b + 2] + v - ds[io + IO_FS + i]
        ds[io + IO_FS + i] = v
        f2 = a20 * e0 + a21 * e1 + a22 * e2
        ds[b] = a00 * e0 + a01 * e1 + a02 * e2
        ds[b + 1] = a10 * e0 + a11 * e1 + a12 * e2
        ds[b + 2] = f2
        ds[io + IO_FL + i] = v - f2


def _push(dp: Any, ds: Any, io: int, pq: int, pg: int, pw: int, sc: int, rx: float,
          ry: float, wx: float, wy: float) -> None:
    """c_ident.CIdentifier.push: this sample's slabs (the filtered values at ``io + IO_FL``,
    the residual r [N], the half-widths w [N]) queued; the restarts (``period``); the slab
    ``delay`` samples old clips both staggered polygons of each row (one in ``every``); an
    empty one restarts its stagger."""
    delay = int(dp[DP_IDELAY])
    period = dp[DP_IPERIOD]
    bound = dp[DP_CB]
    cap = delay + 1
    pn = int(ds[io + IO_PN])
    ph = int(ds[io + IO_PH])
    b = pq + 6 * ((ph + pn) % cap)
    ds[b] = ds[io + IO_FL]
    ds[b + 1] = ds[io + IO_FL + 1]
    ds[b + 2] = ds[io + IO_FL + 2] - rx
    ds[b + 3] = ds[io + IO_FL + 3] - ry
    ds[b + 4] = wx
    ds[b + 5] = wy
    pn += 1
    n = ds[io + IO_N] + 1.0
    ds[io + IO_N] = n
    for s in range(2):
        ds[io + IO_AGE + s] += 1.0
        if ds[io + IO_AGE + s] >= period:  # its restart: both rows' polygons
            _box(ds, pg + s * pw, bound)
            _box(ds, pg + (2 + s) * pw, bound)
            ds[io + IO_AGE + s] = 0.0
    if pn > delay:
        b = pq + 6 * ph
        ph = (ph + 1) % cap
        pn -= 1
        ds[io + IO_PN] = float(pn)
        ds[io + IO_PH] = float(ph)
        if n % dp[DP_IEVERY] != 0.0:
            return
        ux = ds[b]
        uy = ds[b + 1]
        for s in range(2):
            if ds[io + IO_AGE + s] <= 0.0:
                continue
            for a in range(2):
                c = ds[b + 2 + a]
                w = ds[b + 4 + a]
                p = pg + (2 * a + s) * pw
                hi = c + w
                nlo = -(c - w)
                if not _inside(ds, p, ux, uy, hi, nlo):  # else the slab leaves it as it is
                    _clip(ds, p, sc, ux, uy, hi)  # Polygon.slab: a . x <= hi, then >= lo
                    _clip(ds, sc, p, -ux, -uy, nlo)
                if ds[p] == 0.0:
                    ds[io + IO_EMP] += 1.0
                    _box(ds, pg + s * pw, bound)
                    _box(ds, pg + (2 + s) * pw, bound)
                    ds[io + IO_AGE + s] = 0.0
                    break
        return
    ds[io + IO_PN] = float(pn)
    ds[io + IO_PH] = float(ph)


def _quarantine(dp: Any, ds: Any, io: int) -> None:
    """ResidualDetector._quarantine: with it on, the slabs still waiting dropped."""
    if dp[DP_QUAR] != 0.0:
        ds[io + IO_DROP] += ds[io + IO_PN]
        ds[io + IO_PN] = 0.0
        ds[io + IO_PH] = 0.0


def _iso_decide(dp: Any, ds: Any, io: int, ratio2: float, cand2: int, lp_health: bool,
                eff: Any, e0: int) -> int:
    """ResidualDetector._iso_decide: the frozen set's test declares ``cand2`` after
    ``persist`` samples of it as the unique consistent hypothesis (ratio2 > 1); -1 else."""
    if ds[io + IO_ISO] == 0.0:
        return -1
    if ds[DS_NDEC] != 0.0:  # a declaration closes the window
        ds[io + IO_ISO] = 0.0
        return -1
    if not (ratio2 > 1.0 and cand2 >= 0):
        ds[DS_FCOUNT] = 0.0
        return -1
    if cand2 != int(ds[DS_FCAND]):
        ds[DS_FCAND] = float(cand2)
        ds[DS_FCOUNT] = 0.0
    ds[DS_FCOUNT] += 1.0
    if ds[DS_FCOUNT] >= dp[DP_PERSIST] and not (lp_health and eff[e0 + cand2] == 0.0):
        ds[DS_COUNT] = 0.0
        ds[DS_COUNT + 1] = 0.0
        ds[DS_FCOUNT] = 0.0
        ds[io + IO_ISO] = 0.0
        ds[DS_NDEC] += 1.0
        ds[DS_DECL] = float(cand2)
        _quarantine(dp, ds, io)
        return cand2
    return -1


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


def _acc_push(ds: Any, po: int, lag: int, pb: float, ax: float, ay: float,
              ) -> tuple[int, int, int, int, int]:
    """fault_detect's payload terms of one sample: the task acceleration (ax, ay) [m/s^2]
    appended to the deque of the last 2 lag + 1 (the ring at ``po + 6``), and the payload's
    generators at ``po`` (static: (a, pbar / 2); change: (a - a_{n - lag}, pbar / 2), the
    oldest kept where fewer than lag + 1 are). Returns the ring after it: (its start, its
    slots, the accelerations kept, the next slot, the change test's sample back), for
    :func:`_spread`. The raw acceleration (the ball) and the filtered one (the
    identification) both go through it."""
    cap = 2 * lag + 1
    ao = po + 6
    an = int(ds[DS_AN])
    ah = int(ds[DS_AH])
    ds[ao + 2 * ah] = ax  # the deque's append
    ds[ao + 2 * ah + 1] = ay
    ah = (ah + 1) % cap
    if an < cap:
        an += 1
    ds[DS_AN] = float(an)
    ds[DS_AH] = float(ah)
    ib = an - 1 - lag if an - 1 - lag > 0 else 0
    b = ao + 2 * ((ah - an + ib + cap) % cap)
    ds[po] = ax
    ds[po + 1] = ay
    ds[po + 2] = 0.5 * pb
    ds[po + 3] = ax - ds[b]
    ds[po + 4] = ay - ds[b + 1]
    ds[po + 5] = 0.5 * pb
    return ao, cap, an, ah, ib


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
    ``eff[e0 + j] == 0`` (with ``lp_health``). Returns the 0-based motor declared, or -1;
    with the identification :data:`GROW`, before anything changed, where a polygon's slot
    might not hold this sample's clipping (then :func:`grow` and check again)."""
    noisy = dp[DP_NOISY] != 0.0
    ident = dp[DP_ID] != 0.0
    two = dp[DP_TWO]
    lag = int(dp[DP_LAG])
    io = fh = pq = pg = pw = sc = iso = sn = 0
    ratio2 = 0.0  # the frozen set's test (ResidualDetector._iso_decide)
    cand2 = -1
    c0x = c0y = c1x = c1y = dux = duy = cr0 = cr1 = qx = qy = 0.0
    if ident and ds[DS_PREV] != 0.0:
        vcap = int(dp[DP_VCAP])
        io, fh, pq, pg, pw, sc, iso, sn, _e = _id_sizes(k, lag, int(dp[DP_IDELAY]), vcap,
                                                        int(dp[DP_NSNAP]))
        for q in range(4):  # two clips make at most 4 m of m vertices
            if 4 * int(ds[pg + q * pw]) > vcap:
                return GROW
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
    if pb > 0.0 and not ident:
        npg = 1
        ao, cap, an, ah, ib = _acc_push(ds, po, lag, pb, accx, accy)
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
        s = 0.0  # fsum_lr of |J_j| m_j: left to right, on any Python
        for j in range(k):
            gx = ds[go + 3 * j]
            gy = ds[go + 3 * j + 1]
            s += math.sqrt(gx * gx + gy * gy) * ds[go + 3 * j + 2]
        if npg:
            s += math.sqrt(accx * accx + accy * accy) * ds[po + 2]
        rdisc = rho + s
    elif ident:  # noise, and C from the identified set (c_ident)
        sp = dp[DP_NK + 4]
        fl = io + IO_FL
        _filter(dp, ds, io, px, py, c11 * px + c12 * py, c21 * px + c22 * py)
        ufx = ds[fl]
        ufy = ds[fl + 1]
        afx = 0.0
        afy = 0.0
        if pb > 0.0:  # the payload's acceleration as the filter filters it
            if ds[io + IO_LU] != 0.0:
                afx = (ufx - ds[io + IO_LU + 1]) * dp[DP_INVDT]
                afy = (ufy - ds[io + IO_LU + 2]) * dp[DP_INVDT]
            ds[io + IO_LU] = 1.0
            ds[io + IO_LU + 1] = ufx
            ds[io + IO_LU + 2] = ufy
            npg = 1
            _acc_push(ds, po, lag, pb, afx, afy)
            rx += 0.5 * pb * afx  # centred, along the filtered acceleration
            ry += 0.5 * pb * afy
        s = 0 if ds[io + IO_AGE] >= ds[io + IO_AGE + 1] else 1  # the older stagger
        r0 = pg + s * pw  # the set in use (CIdentifier.current)
        r1 = pg + (2 + s) * pw
        c0x, c0y, rad0, cm0 = _row_terms(ds, r0, ufx, ufy, cb)
        c1x, c1y, rad1, cm1 = _row_terms(ds, r1, ufx, ufy, cb)
        ke = dp[DP_NK] * dp[DP_NK + 1]
        nmax = n1 if n1 >= n2 else n2
        q = math.sqrt(math.pow(cm0, two) + math.pow(cm1, two))
        vmar = ((cb if cb < q else q) + nmax) * _SQRT2 * ke
        rho = sp * (nd + floor) + vmar + pmar
        ks = dp[DP_NK] * dp[DP_NK + 2]
        fxw = 0.0  # the slabs' widths: the friction's share per axis
        fyw = 0.0
        for j in range(k):
            gx = ds[go + 3 * j]
            gy = ds[go + 3 * j + 1]
            fxw += (gx if gx >= 0.0 else -gx) * ds[go + 3 * j + 2]
            fyw += (gy if gy >= 0.0 else -gy) * ds[go + 3 * j + 2]
        if npg:  # the slabs hold the payload's force too
            fxw += abs(afx) * (0.5 * pb) + pmar / sp
            fyw += abs(afy) * (0.5 * pb) + pmar / sp
        wx = (sp * (n1 * abs(px) + fxw + floor) + (cm0 * _SQRT2 + n1) * ke
              + ks * math.sqrt(m00 * m00 + m01 * m01))
        wy = (sp * (n2 * abs(py) + fyw + floor) + (cm1 * _SQRT2 + n2) * ke
              + ks * math.sqrt(m01 * m01 + m11 * m11))
        for j in range(k):
            ds[go + 3 * j + 2] = sp * ds[go + 3 * j + 2]
        if npg:
            ds[po + 2] = sp * ds[po + 2]  # the static generator, spread
        for j in range(k):  # ks |M n_j| + the set's radius along |n_j| per axis
            jx = ds[DS_J + 2 * j]
            jy = ds[DS_J + 2 * j + 1]
            a = m00 * jy - m01 * jx
            b = m01 * jy - m11 * jx
            nj = math.sqrt(jx * jx + jy * jy)
            ds[xo + j] = (ks * (math.sqrt(math.pow(a, two) + math.pow(b, two)) / nj)
                          + rad0 * ((jy if jy >= 0.0 else -jy) / nj)
                          + rad1 * ((jx if jx >= 0.0 else -jx) / nj))
        cx = ds[fl + 2] - c0x * ufx - c0y * ufy
        cy = ds[fl + 3] - c1x * ufx - c1y * ufy
        ratio, cand0 = _strips(ds, rx - cx, ry - cy, rho, k, go, po, npg, po, 0, xo, True, t0)
        h = 0.5 * (m00 + m11)
        d = 0.5 * (m00 - m11)
        m2 = h + math.sqrt(math.pow(d, two) + m01 * m01)
        s2 = 0.0
        for j in range(k):
            gx = ds[go + 3 * j]
            gy = ds[go + 3 * j + 1]
            s2 += math.sqrt(gx * gx + gy * gy) * ds[go + 3 * j + 2]
        if npg:
            s2 += math.sqrt(afx * afx + afy * afy) * ds[po + 2]
        rdisc = (rho + s2 + ks * m2 * _SQRT2
                 + math.sqrt(math.pow(rad0, two) + math.pow(rad1, two)))
        rx0 = rx  # r less the identified prediction (the disc test's)
        ry0 = ry
        rx = rx - cx
        ry = ry - cy
        if ds[io + IO_ISO] != 0.0:  # the strips with C in the frozen set
            f0x, f0y, frad0, fcm0 = _row_terms(ds, iso, ufx, ufy, cb)
            f1x, f1y, frad1, fcm1 = _row_terms(ds, iso + pw, ufx, ufy, cb)
            q = math.sqrt(math.pow(fcm0, two) + math.pow(fcm1, two))
            fvmar = ((cb if cb < q else q) + nmax) * _SQRT2 * ke
            for j in range(k):
                jx = ds[DS_J + 2 * j]
                jy = ds[DS_J + 2 * j + 1]
                a = m00 * jy - m01 * jx
                b = m01 * jy - m11 * jx
                nj = math.sqrt(jx * jx + jy * jy)
                ds[xo + j] = (ks * (math.sqrt(math.pow(a, two) + math.pow(b, two)) / nj)
                              + frad0 * ((jy if jy >= 0.0 else -jy) / nj)
                              + frad1 * ((jx if jx >= 0.0 else -jx) / nj))
            ratio2, cand2 = _strips(ds, rx0 - ds[fl + 2] + f0x * ufx + f0y * ufy,
                                    ry0 - ds[fl + 3] + f1x * ufx + f1y * ufy,
                                    sp * (nd + floor) + fvmar + pmar, k, go, po, npg, po, 0,
                                    xo, True, io + IO_FTHR)
        # before the slab clips: the change test's radius over the set in use, and its
        # snapshot (ResidualDetector._iso_arm keeps the set in use before this sample's slab)
        hn = int(ds[DS_HN])
        if hn == lag:
            bf = fh + 4 * int(ds[DS_HH])  # the filtered values lag samples back
            dux = ds[fl] - ds[bf]
            duy = ds[fl + 1] - ds[bf + 1]
            cr0 = 0.0
            cr1 = 0.0
            for a in range(2):
                rb = r0 if a == 0 else r1
                ccx = c0x if a == 0 else c1x
                ccy = c0y if a == 0 else c1y
                big = 0.0
                for i in range(int(ds[rb])):
                    q = (ds[rb + 1 + 2 * i] - ccx) * dux + (ds[rb + 2 + 2 * i] - ccy) * duy
                    if q < 0.0:
                        q = -q
                    if q > big:
                        big = q
                if a == 0:
                    cr0 = big
                else:
                    cr1 = big
        nid = ds[io + IO_NID]
        if nid % dp[DP_ISOSNAP] == 0.0:  # a snapshot of the set in use
            nsnap = int(dp[DP_NSNAP])
            sh = int(ds[io + IO_SH])
            e = sn + sh * (1 + 2 * pw)
            ds[e] = nid
            for a in range(2):
                rb = r0 if a == 0 else r1
                for i in range(1 + 2 * int(ds[rb])):
                    ds[e + 1 + a * pw + i] = ds[rb + i]
            ds[io + IO_SH] = float((sh + 1) % nsnap)
            if ds[io + IO_SN] < nsnap:
                ds[io + IO_SN] += 1.0
        emp = ds[io + IO_EMP]
        _push(dp, ds, io, pq, pg, pw, sc, rx0, ry0, wx, wy)
        ds[io + IO_NID] = nid + 1.0  # ResidualDetector._iso_arm
        if ds[io + IO_EMP] != emp and dp[DP_ISO] != 0.0 and ds[DS_NDEC] == 0.0:
            if ds[io + IO_ISO] == 0.0:  # freeze the newest snapshot iso_back old
                nsnap = int(dp[DP_NSNAP])
                sh = int(ds[io + IO_SH])
                for i in range(int(ds[io + IO_SN])):
                    e = sn + ((sh - 1 - i + nsnap) % nsnap) * (1 + 2 * pw)
                    if ds[e] <= nid - dp[DP_ISOBACK]:
                        for j in range(2 * pw):
                            ds[iso + j] = ds[e + 1 + j]
                        ds[io + IO_ISO] = 1.0
                        ds[DS_FCAND] = -1.0
                        ds[DS_FCOUNT] = 0.0
                        break
            if ds[io + IO_ISO] != 0.0:
                ds[io + IO_UNTIL] = nid + dp[DP_ISOHOLD]
        elif ds[io + IO_ISO] != 0.0 and nid >= ds[io + IO_UNTIL]:
            ds[io + IO_ISO] = 0.0
        qx = rx
        qy = ry
        rx = rx0
        ry = ry0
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
    if not ident:
        qx = rx
        qy = ry
    q = math.sqrt(qx * qx + qy * qy) / rdisc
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
        elif ident:  # the change of the identified prediction
            fl = io + IO_FL
            bf = fh + 4 * hh
            dcx = ds[fl + 2] - ds[bf + 2] - c0x * dux - c0y * duy
            dcy = ds[fl + 3] - ds[bf + 3] - c1x * dux - c1y * duy
            kc = dp[DP_NK] * dp[DP_NK + 3]
            for j in range(k):  # kc |M n_j| + the radius along u~_n - u~_{n-lag}
                jx = ds[DS_J + 2 * j]
                jy = ds[DS_J + 2 * j + 1]
                a = m00 * jy - m01 * jx
                b = m01 * jy - m11 * jx
                nj = math.sqrt(jx * jx + jy * jy)
                ds[xo + j] = (kc * (math.sqrt(math.pow(a, two) + math.pow(b, two)) / nj)
                              + cr0 * ((jy if jy >= 0.0 else -jy) / nj)
                              + cr1 * ((jx if jx >= 0.0 else -jx) / nj))
            ratio1, cand1 = _strips(ds, rx - brx - dcx, ry - bry - dcy,
                                    dp[DP_NK + 4] * (nd + bnd + 2.0 * floor) + 2.0 * vmar
                                    + pmar1, k, go, b0 + 9, k, po + 3, npg, xo, True, t1)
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
    if ident:  # and the filtered values (ResidualDetector._fhist, the same ring)
        for j in range(4):
            ds[fh + 4 * hh + j] = ds[io + IO_FL + j]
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
        return _iso_decide(dp, ds, io, ratio2, cand2, lp_health, eff, e0) if ident else -1
    if not declared:
        ds[DS_INC] += 1.0
        if ident:
            _quarantine(dp, ds, io)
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
            if ident:
                _quarantine(dp, ds, io)
            return cand
    return _iso_decide(dp, ds, io, ratio2, cand2, lp_health, eff, e0) if ident else -1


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
    ds[DS_FCAND] = -1.0
    ds[DS_FCOUNT] = 0.0


# -- the Python side: what the kernel takes, its vectors, the detector after a run ---------------


def unsupported(det: Any, k: int) -> str | None:
    """None where :func:`check` reproduces this detector, else what it does not take (the
    words of the loop's note)."""
    from clfadapt.taskspace.fault_detect import ResidualDetector

    if type(det) is not ResidualDetector:
        return f"the detector {type(det).__name__}"
    if det.identify and det._ident.delay > DELAY_CAP:
        return (f"an identification delay of {det._ident.delay} samples (the kernel keeps "
                f"{DELAY_CAP})")
    if det.identify and det._snaps.maxlen > SNAP_CAP:
        return (f"{det._snaps.maxlen} snapshots of the identified set (iso_back / iso_snap; "
                f"the kernel keeps {SNAP_CAP})")
    if det.coulomb and len(det.coulomb) != k:
        return f"a detector's friction of {len(det.coulomb)} joints for {k} motors"
    if det.lag > LAG_CAP:
        return f"a change-test lag of {det.lag} samples (the kernel keeps {LAG_CAP})"
    if det._prev is not None or det.declared or det.max_ratio or det.inconsistent:
        return "a detector that has run before (fresh() it)"
    return None


def pack(det: Any, limit: float | None, k: int, vcap: int | None = None,
         ) -> tuple[np.ndarray, np.ndarray]:
    """(dp, ds) of a fresh detector (:func:`unsupported` None) for k motors; ``limit`` the
    supervisor's known limit [N m] (None: none); ``vcap`` the vertices per polygon slot at
    the start (with the identification; None: :data:`VCAP0`; :func:`grow` doubles it)."""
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
    if not det.identify:
        ds = np.zeros(_size(k, det.lag))
        restart(ds)
        return dp, ds
    idn = det._ident
    vcap = VCAP0 if vcap is None else int(vcap)
    if vcap < 4:
        raise ValueError(f"a polygon slot needs room for the box's 4 vertices, got {vcap}")
    dp[DP_ID] = 1.0
    dp[DP_IDELAY], dp[DP_IPERIOD], dp[DP_IEVERY] = idn.delay, idn.period, idn.every
    dp[DP_ISO], dp[DP_ISOBACK] = det.iso_emptied, det.iso_back
    dp[DP_ISOHOLD], dp[DP_ISOSNAP] = det.iso_hold, det.iso_snap
    quar = det._complete() if det.ident_quarantine is None else det.ident_quarantine
    dp[DP_QUAR] = bool(quar)
    dp[DP_VCAP] = vcap
    dp[DP_NSNAP] = det._snaps.maxlen
    dp[DP_A:DP_A + 9] = [float(v) for row in det.filter_A for v in row]
    io, _fh, _pq, pg, pw, *_r, end = _id_sizes(k, det.lag, idn.delay, vcap, det._snaps.maxlen)
    ds = np.zeros(end)
    restart(ds)
    for q in range(4):
        _box(ds, pg + q * pw, idn.bound)
    ds[io + IO_AGE + 1] = -(idn.period // 2)  # the second starts half a period later
    ds[io + IO_UNTIL] = -1.0
    ds[io + IO_VCAP] = vcap
    return dp, ds


def grow(dp: np.ndarray, ds: np.ndarray, k: int) -> np.ndarray:
    """The state of :func:`check` with twice the vertices per polygon slot (after its
    :data:`GROW`): the same polygons, frozen set and snapshots; ``dp`` is updated in
    place."""
    lag, delay, nsnap = int(dp[DP_LAG]), int(dp[DP_IDELAY]), int(dp[DP_NSNAP])
    old = _id_sizes(k, lag, delay, int(dp[DP_VCAP]), nsnap)
    vcap = 2 * int(dp[DP_VCAP])
    new = _id_sizes(k, lag, delay, vcap, nsnap)
    pg, pw, sn = old[3], old[4], old[7]
    npg, npw, nsn = new[3], new[4], new[7]
    out = np.zeros(new[-1])
    out[:pg] = ds[:pg]  # everything before the polygons keeps its place

    def slot(src: int, dst: int) -> None:
        n = 1 + 2 * int(ds[src])
        out[dst:dst + n] = ds[src:src + n]

    for q in range(4):
        slot(pg + q * pw, npg + q * npw)
    for a in range(2):
        slot(old[6] + a * pw, new[6] + a * npw)
    for e in range(nsnap):
        out[nsn + e * (1 + 2 * npw)] = ds[sn + e * (1 + 2 * pw)]
        for a in range(2):
            slot(sn + e * (1 + 2 * pw) + 1 + a * pw, nsn + e * (1 + 2 * npw) + 1 + a * npw)
    dp[DP_VCAP] = vcap
    out[new[0] + IO_VCAP] = vcap
    return out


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
    det._fcand, det._fcount = int(v[DS_FCAND]), int(v[DS_FCOUNT])
    if det.identify:
        _sync_ident(det, v, k)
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


def _sync_ident(det: Any, v: list[float], k: int) -> None:
    """The identification's part of :func:`sync`: the filter, the queue, the polygons, the
    counts (CIdentifier), the filtered values' history, the snapshots and the frozen set."""
    from clfadapt.taskspace.c_ident import Polygon

    idn, lag = det._ident, det.lag
    nsnap = det._snaps.maxlen
    io = _size(k, lag)
    io, fh, pq, pg, pw, _sc, iso, sn, _e = _id_sizes(k, lag, idn.delay, int(v[io + IO_VCAP]),
                                                     nsnap)

    def verts(b: int) -> list[tuple[float, float]]:
        return [(v[b + 1 + 2 * i], v[b + 2 + 2 * i]) for i in range(int(v[b]))]

    idn.filt._e = [v[io + IO_FE + 3 * i:io + IO_FE + 3 * i + 3] for i in range(4)]
    idn.filt._s = v[io + IO_FS:io + IO_FS + 4]
    det._last_uf = (v[io + IO_LU + 1], v[io + IO_LU + 2]) if v[io + IO_LU] else None
    idn._age = [int(v[io + IO_AGE]), int(v[io + IO_AGE + 1])]
    idn._n, idn.emptied, idn.dropped = (int(v[io + IO_N]), int(v[io + IO_EMP]),
                                        int(v[io + IO_DROP]))
    pn, ph, cap = int(v[io + IO_PN]), int(v[io + IO_PH]), idn.delay + 1
    idn._pend = deque(tuple(v[pq + 6 * ((ph + i) % cap):pq + 6 * ((ph + i) % cap) + 6])
                      for i in range(pn))
    polys = []
    for a in range(2):
        row = []
        for s in range(2):
            p = Polygon(idn.bound)
            p.v = verts(pg + (2 * a + s) * pw)
            row.append(p)
        polys.append(row)
    idn._poly = polys
    hn, hh = int(v[DS_HN]), int(v[DS_HH])
    det._fhist = deque((v[fh + 4 * ((hh - hn + n) % lag):fh + 4 * ((hh - hn + n) % lag) + 4]
                        for n in range(hn)), maxlen=lag)
    sc, sh = int(v[io + IO_SN]), int(v[io + IO_SH])
    snaps: deque[tuple[int, tuple]] = deque(maxlen=nsnap)
    for i in range(sc):
        e = sn + ((sh - sc + i) % nsnap) * (1 + 2 * pw)
        snaps.append((int(v[e]), (verts(e + 1), verts(e + 1 + pw))))
    det._snaps = snaps
    det._nid = int(v[io + IO_NID])
    det._iso_set = (verts(iso), verts(iso + pw)) if v[io + IO_ISO] else None
    det._iso_until = int(v[io + IO_UNTIL])
