"""The detector's probe on a redundant arm (:mod:`clfadapt.taskspace.preload_nd`,
``--model ... --detect-probe``) in the form :mod:`clfadapt.sim.arm_kernel` compiles (numba,
no LAPACK, no allocation; issue 25).

The readable reference is :meth:`~clfadapt.taskspace.preload_nd.ArmProbe.apply`. What the
kernel does per sample, on pointers (numpy arrays here, so the functions run as they are in
Python too; ``tests/test_arm_compiled_probe.py`` compares them with ``preload_nd`` on random
cases):

- :func:`null_vector`: the unit n (k,) of null((D J_u)^T) nearest the held sign pattern s,
  n = Z Z^T s / |Z Z^T s| on the healthy motors (d_j != 0), 0 on the others. Z Z^T is the
  projector onto that null space whatever basis numpy's ``qr`` picks, so it is computed here
  as s - Q1 Q1^T s from Householder reflections of the healthy rows of D J_u (k_h, m):
  Q^T s, its first m entries zeroed, Q back. The same vector as ``null_vector_nd`` to
  rounding (numpy's geqrf orders its sums otherwise: not the same bits).
- **The rank** is numpy's ``matrix_rank`` (an SVD) there. The kernel decides it only where it
  is clear: R of the QR (the tall orientation: D J_u's healthy rows, or their transpose where
  k_h <= m) has cond(R) <= |R|_F |R^-1|_F, and a bound below :data:`RANK_CLEAR` (1e8, against
  numpy's cut at 1 / (max(k_h, m) eps), about 6e14 for 7 motors) makes the rank min(k_h, m)
  for certain; the probe is then off where k_h <= m (no null space) and on with k_h - m
  directions elsewhere. A bound above it, and a projection |Z Z^T s| within a factor 2 of
  ``null_vector_nd``'s cut 1e-12 sqrt(k_h), return :data:`UNDECIDED`: the kernel hands that
  sample to the Python loop.
- **The pattern** s is ``choose_signs``'s, chosen by the Python loop when the healthy set
  changes (a search over 2^(k-1) patterns whose ties the rounding could break otherwise):
  :func:`stale` is True while the held pattern is not the current healthy set's (the run's
  first sample, a declaration), and the kernel hands that sample to Python, whose
  ``ArmProbe`` chooses it; :func:`sync` copies it back.
- :func:`clamp`: ``preload.clamp`` over the limited motors in order (the same arithmetic);
  :func:`probe`: u + p n in place, the level applied in ``pa[PA_LEVEL]``.

``pa`` (:func:`pack`, :func:`offsets`): [amplitude a [-] (a share of each actuator's range),
frequency [Hz], dt [s], has a limit, the torque share [-], the last level [-], valid (1: the
held pattern is the healthy set's)], then the pattern s (k), the healthy set it was chosen
for (k, 1 / 0), the limited actuators (k, 1 / 0), the null vector n (k), and scratch: the
QR's matrix (k m), its reflectors (k m), Q^T s (k) and R^-1 (m m).

This module imports no numba; :data:`COMPILED` names the functions the kernel module jits.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from clfadapt.sim.compiled_abi import source_digest
from clfadapt.taskspace.preload_compiled import square

__all__ = ["COMPILED", "OFF", "ON", "PA_LEVEL", "PA_N", "RANK_CLEAR", "UNDECIDED", "absorb",
           "clamp", "null_vector", "offsets", "pack", "probe", "stale", "sync"]

SOURCE_SHA256 = source_digest(__file__)  # the code this process imported (the kernel cache key)

COMPILED = ("square", "offsets", "householder", "rank_clear", "null_vector", "clamp",
            "probe", "stale")

PA_AMP, PA_FREQ, PA_DT, PA_HAS_LIM, PA_SHARE, PA_LEVEL, PA_VALID = 0, 1, 2, 3, 4, 5, 6
PA_N = 7  # the header's floats

OFF, ON, UNDECIDED = 0, 1, 2  # null_vector's and probe's codes
RANK_CLEAR = 1e8  # cond(R) bounds below this decide the rank here (module docstring)


def offsets(k: int, m: int) -> tuple[int, int, int, int, int, int, int, int, int]:
    """Where the pattern s, its healthy set, the limited mask, n, the QR's matrix, its
    reflectors, Q^T s and R^-1 sit in ``pa``; the last entry is the size."""
    o_s = PA_N
    o_h = o_s + k
    o_l = o_h + k
    o_n = o_l + k
    o_a = o_n + k
    o_v = o_a + k * m
    o_w = o_v + k * m
    o_r = o_w + k
    return o_s, o_h, o_l, o_n, o_a, o_v, o_w, o_r, o_r + m * m


def householder(pa: Any, o_a: int, o_v: int, rows: int, cols: int) -> None:
    """pa[o_a:] (rows, cols; rows >= cols) = Q R in place: R in its top cols rows, the
    reflectors' vectors in pa[o_v:] (rows, cols; zero above the diagonal)."""
    for j in range(cols):
        nrm = 0.0
        for i in range(j, rows):
            nrm += pa[o_a + i * cols + j] * pa[o_a + i * cols + j]
        nrm = math.sqrt(nrm)
        alpha = -nrm if pa[o_a + j * cols + j] >= 0.0 else nrm
        vv = 0.0
        for i in range(rows):
            v = 0.0 if i < j else pa[o_a + i * cols + j]
            if i == j:
                v -= alpha
            pa[o_v + i * cols + j] = v
            vv += v * v
        if vv == 0.0:
            continue
        tv = 2.0 / vv
        for col in range(j, cols):
            d = 0.0
            for i in range(j, rows):
                d += pa[o_v + i * cols + j] * pa[o_a + i * cols + col]
            f = d * tv
            for i in range(j, rows):
                pa[o_a + i * cols + col] -= f * pa[o_v + i * cols + j]


def rank_clear(pa: Any, o_a: int, o_r: int, cols: int) -> bool:
    """True where R (the top cols x cols of pa[o_a:], row stride cols) has cond(R) <=
    |R|_F |R^-1|_F < RANK_CLEAR: full rank for certain (R^-1 by back substitution into
    pa[o_r:])."""
    nr = 0.0
    for i in range(cols):
        if not pa[o_a + i * cols + i] != 0.0:
            return False
        for j in range(i, cols):
            nr += pa[o_a + i * cols + j] * pa[o_a + i * cols + j]
    ni = 0.0
    for c in range(cols):  # column c of R^-1: R x = e_c
        for i in range(cols - 1, -1, -1):
            acc = 1.0 if i == c else 0.0
            for j in range(i + 1, cols):
                acc -= pa[o_a + i * cols + j] * pa[o_r + j * cols + c]
            x = acc / pa[o_a + i * cols + i]
            pa[o_r + i * cols + c] = x
            ni += x * x
    b = math.sqrt(nr) * math.sqrt(ni)
    return math.isfinite(b) and b < RANK_CLEAR


def null_vector(pa: Any, DJ: Any, hl: Any, e0: int, k: int, m: int) -> int:
    """n of null((D J_u)^T) nearest the held pattern into ``pa`` (module docstring); ``DJ``
    (k, m) row-major D J_u, the law's d_j at ``hl[e0 + j]``. ON, OFF (no null space: n = 0)
    or UNDECIDED (the rank or the projection near numpy's cut: Python's sample)."""
    o_s, _o_h, _o_l, o_n, o_a, o_v, o_w, o_r, _ = offsets(k, m)
    kh = 0
    for j in range(k):
        pa[o_n + j] = 0.0
        if hl[e0 + j] != 0.0:
            kh += 1
    if kh == 0:
        return OFF
    tall = kh > m  # the healthy rows (kh, m), else their transpose (m, kh): rows >= cols
    rows = kh if tall else m
    cols = m if tall else kh
    r = 0
    for j in range(k):
        if hl[e0 + j] != 0.0:
            for b in range(m):
                if tall:
                    pa[o_a + r * m + b] = DJ[j * m + b]
                else:
                    pa[o_a + b * kh + r] = DJ[j * m + b]
            r += 1
    householder(pa, o_a, o_v, rows, cols)
    if not rank_clear(pa, o_a, o_r, cols):
        return UNDECIDED
    if not tall:  # rank kh: the healthy rows span R^kh, no null space
        return OFF
    r = 0
    for j in range(k):  # w = s on the healthy motors
        if hl[e0 + j] != 0.0:
            pa[o_w + r] = pa[o_s + j]
            r += 1
    for c in range(m):  # w = Q^T s = H_m ... H_1 s
        vv = 0.0
        d = 0.0
        for i in range(c, kh):
            vv += pa[o_v + i * m + c] * pa[o_v + i * m + c]
            d += pa[o_v + i * m + c] * pa[o_w + i]
        if vv == 0.0:
            continue
        f = d * (2.0 / vv)
        for i in range(c, kh):
            pa[o_w + i] -= f * pa[o_v + i * m + c]
    for c in range(m):  # the range's part out
        pa[o_w + c] = 0.0
    for c in range(m - 1, -1, -1):  # Q (0, w_2) = H_1 ... H_m (0, w_2)
        vv = 0.0
        d = 0.0
        for i in range(c, kh):
            vv += pa[o_v + i * m + c] * pa[o_v + i * m + c]
            d += pa[o_v + i * m + c] * pa[o_w + i]
        if vv == 0.0:
            continue
        f = d * (2.0 / vv)
        for i in range(c, kh):
            pa[o_w + i] -= f * pa[o_v + i * m + c]
    s2 = 0.0
    for i in range(kh):
        s2 += pa[o_w + i] * pa[o_w + i]
    s = math.sqrt(s2)
    cut = 1e-12 * math.sqrt(float(kh))  # null_vector_nd's: not s > cut is no probe
    if not s > 2.0 * cut:
        return OFF if s < 0.5 * cut else UNDECIDED  # (NaN: UNDECIDED)
    r = 0
    for j in range(k):
        if hl[e0 + j] != 0.0:
            pa[o_n + j] = pa[o_w + r] / s
            r += 1
    return ON


def clamp(pa: Any, u: Any, k: int, p: float, limit: float) -> float:
    """preload.clamp over the limited motors (``pa``'s mask) in order: the p' nearest p with
    |u_j + p' n_j| <= limit (1 - 1e-9), 0 where the command itself is beyond that."""
    o_l, o_n = offsets(k, 0)[2], offsets(k, 0)[3]
    limit *= 1.0 - 1e-9  # strictly inside: u_j + p n_j rounds to at most the limit
    lo = -math.inf
    hi = math.inf
    for j in range(k):
        if pa[o_l + j] == 0.0:
            continue
        v = pa[o_n + j]
        if v == 0.0:
            continue
        a = (-limit - u[j]) / v
        b = (limit - u[j]) / v
        if a > b:
            a, b = b, a
        if a > lo:
            lo = a
        if b < hi:
            hi = b
    if not (lo <= 0.0 <= hi):
        return 0.0
    return hi if p > hi else (lo if p < lo else p)


def probe(pa: Any, u: Any, DJ: Any, hl: Any, e0: int, k: int, m: int, n: int) -> int:
    """ArmProbe.apply at sample n: u (k,) plus the level along n in place, the level into
    ``pa[PA_LEVEL]`` (0 where off); null_vector's code (UNDECIDED: u untouched, Python's
    sample)."""
    code = null_vector(pa, DJ, hl, e0, k, m)
    if code == UNDECIDED:
        return code
    if code == OFF:
        pa[PA_LEVEL] = 0.0
        return code
    p = square(n, pa[PA_DT], pa[PA_AMP], pa[PA_FREQ])
    if pa[PA_HAS_LIM] != 0.0:
        p = clamp(pa, u, k, p, pa[PA_SHARE])
    pa[PA_LEVEL] = p
    if p == 0.0:
        return code
    o_n = offsets(k, m)[3]
    for j in range(k):
        u[j] = u[j] + p * pa[o_n + j]
    return code


def stale(pa: Any, hl: Any, e0: int, k: int) -> bool:
    """True where the held pattern is not the current healthy set's (or none is held): the
    Python loop chooses it on this sample."""
    if pa[PA_VALID] == 0.0:
        return True
    o_h = offsets(k, 0)[1]
    for j in range(k):
        if (hl[e0 + j] != 0.0) != (pa[o_h + j] != 0.0):
            return True
    return False


def pack(pr: Any, k: int, m: int, lim: np.ndarray, share: float) -> np.ndarray:
    """The loop's :class:`~clfadapt.taskspace.preload_nd.ArmProbe` ``pr`` for the kernel
    (``lim`` (k,) bool the limited actuators, ``share`` the torque share [-])."""
    pa = np.zeros(offsets(k, m)[-1])
    pa[PA_AMP], pa[PA_FREQ], pa[PA_DT] = pr.amp, pr.freq, pr.dt
    pa[PA_HAS_LIM] = bool(np.any(lim))
    pa[PA_SHARE] = float(share)
    pa[offsets(k, m)[2]:offsets(k, m)[3]] = np.asarray(lim, dtype=bool)
    sync(pr, pa, k)
    return pa


def sync(pr: Any, pa: np.ndarray, k: int) -> None:
    """The pattern the loop's ArmProbe holds (and its healthy set, its last level) into
    ``pa``; not valid where it holds none yet."""
    o_s, o_h = offsets(k, 0)[0], offsets(k, 0)[1]
    pa[PA_LEVEL] = pr.level
    if pr._signs is None or pr._healthy is None:
        pa[PA_VALID] = 0.0
        return
    pa[o_s:o_s + k] = pr._signs
    pa[o_h:o_h + k] = np.asarray(pr._healthy, dtype=float)
    pa[PA_VALID] = 1.0


def absorb(pr: Any, pa: np.ndarray) -> None:
    """The kernel's last level into the loop's ArmProbe (as the loop leaves it)."""
    pr.level = float(pa[PA_LEVEL])
