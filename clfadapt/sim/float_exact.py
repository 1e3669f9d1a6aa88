"""Python's ``math.hypot`` on numpy arrays, bit for bit.

The scalar loops call ``math.hypot`` (Sontag's formula: r = hypot(a, beta)). CPython does not
call the C library's ``hypot``: its ``vector_norm`` (Modules/mathmodule.c) scales by a power of
two, sums the squares in double-double arithmetic and applies one Newton correction, and is
correctly rounded in nearly every case. ``np.hypot`` calls the C library and differs from it in
about 2 of 1,000 calls by one unit in the last place; in a closed loop near chaos that is
enough to part two runs of the same case. :func:`hypot` follows ``vector_norm`` for two
arguments operation by operation, with the exact products (``dl_mul``, an ``fma`` in CPython)
done by Dekker's error-free two-product, which gives the same two doubles.

``tests/test_float_exact.py`` checks it against ``math.hypot`` on millions of pairs. It costs
about three ``np.hypot``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["hypot"]

_SPLIT = 134217729.0  # 2**27 + 1: Veltkamp's split of a double into two 26-bit halves


def _two_square(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x*x, the exact error x*x - fl(x*x)) for |x| < 2**996; ``x`` is overwritten.

    Dekker's two-product: x = hi + lo with 26-bit halves (Veltkamp), then
    err = (((hi*hi - z) + hi*lo) + lo*hi) + lo*lo, every product exact.
    """
    z = x * x
    t = x * _SPLIT
    hi = t - x
    np.subtract(t, hi, out=hi)  # hi = t - (t - x)
    x -= hi  # lo
    q = hi * x
    hi *= hi
    hi -= z
    hi += q
    hi += q
    x *= x
    hi += x
    return z, hi


def hypot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``math.hypot(a_i, b_i)`` for each i  # (n,), (n,) -> (n,) float64.

    Zeros, infinities, NaN and numbers whose larger magnitude is outside [2**-1020, 2**1016)
    go to ``math.hypot`` itself (CPython's subnormal and overflow paths).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    with np.errstate(all="ignore"):
        aa, ab = np.abs(a), np.abs(b)
        mx = np.maximum(aa, ab)
        biased = mx.view(np.int64) >> 52  # mx = m 2**e, m in [0.5, 1): e = biased - 1022
        scale = ((2045 - biased) << 52).view(np.float64)  # ldexp(1.0, -e), exactly
        # vector_norm's loop over (|a|, |b|): csum = 1 + the sum of the scaled squares, frac1
        # and frac2 the bits the products and the sums lost
        aa *= scale
        z0, frac1 = _two_square(aa)
        csum = z0 + 1.0
        frac2 = 1.0 - csum
        frac2 += z0
        ab *= scale
        z1, e1 = _two_square(ab)
        s = csum + z1
        csum -= s
        csum += z1
        frac2 += csum  # (csum - s) + z1
        frac1 += e1
        h = s - 1.0
        h += frac1 + frac2
        np.sqrt(h, out=h)
        zh, eh = _two_square(h.copy())  # dl_mul(-h, h) = (-zh, -eh)
        s2 = s - zh
        s -= s2
        s -= zh
        frac2 += s  # (csum - s2) - zh
        frac1 -= eh
        x = s2 - 1.0
        frac1 += frac2
        x += frac1
        x /= 2.0 * h
        h += x  # the differential correction
        h /= scale
        # 0, inf, nan and the extremes: mx outside [2**-1020, 2**1016), biased outside [3, 2039)
        odd = (biased - 3).view(np.uint64) >= 2036
    if odd.any():
        h[odd] = [math.hypot(u, v) for u, v in zip(a[odd].tolist(), b[odd].tolist(),
                                                    strict=True)]
    return h
