"""float_exact.hypot against math.hypot, bit for bit, over magnitudes, ratios and the special
values CPython treats apart."""

from __future__ import annotations

import math

import numpy as np

from clfadapt.sim.float_exact import hypot


def test_hypot_is_math_hypot_bit_for_bit() -> None:
    rng = np.random.default_rng(2024)
    n = 200_000
    a = rng.normal(size=n) * 10.0 ** rng.uniform(-12, 12, n)
    b = np.abs(rng.normal(size=n)) * 10.0 ** rng.uniform(-12, 12, n)
    near = np.abs(a[: n // 2]) * 10.0 ** rng.uniform(-1, 1, n // 2)  # comparable sizes
    b[: n // 2] = near
    b[-1000:] = np.abs(a[-1000:]) * 10.0 ** rng.uniform(-250, -20, 1000)  # one negligible
    special = np.array([0.0, -0.0, 3.0, math.inf, -math.inf, math.nan, 1e-310, 5e-324,
                        1e308, -1.7e308, 2.0 ** -1021, 2.0 ** 1015])
    a = np.concatenate((a, special, special[::-1], np.zeros(3)))
    b = np.concatenate((b, special[::-1], special, [0.0, 4.0, -0.0]))
    ref = np.array([math.hypot(u, v) for u, v in zip(a.tolist(), b.tolist(), strict=True)])
    got = hypot(a, b)
    same = (got == ref) | (np.isnan(got) & np.isnan(ref))
    assert same.all(), list(zip(a[~same][:5], b[~same][:5], strict=True))
    # np.hypot (the C library) is not the same function: the test can tell them apart
    assert not np.array_equal(np.hypot(a[:n], b[:n]), ref[:n])
