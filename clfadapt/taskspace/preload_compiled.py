"""The detector's probe of :mod:`clfadapt.taskspace.preload` (``--detect-probe``) in the form
:mod:`clfadapt.sim.compiled_kernel` compiles (numba, ``error_model="numpy"``; issue 25).

The readable reference is ``FaultAwareController._probe`` with :func:`~clfadapt.taskspace.
preload.square`, :func:`~clfadapt.taskspace.preload.null_vector` and
:func:`~clfadapt.taskspace.preload.clamp`; :func:`probe` is the same arithmetic, term by term
and in the same order (so the same bits), on pointers instead of lists: J (k, 2) row-major as
``J[2 j + c]`` [1/m], the believed effectiveness d_j at ``lp[e0 + j]`` when ``health`` (the
law's vector, :mod:`clfadapt.taskspace.law_compiled`), the command tau (k,) [N m] changed in
place. The null vector n (k,) of J^T D has at most three entries that are not zero (the
first three motors believed healthy), so it is three indices and three floats here, no
array (the kernel allocates nothing):

- :func:`square`: the level +a / -a at sample n (t = n dt) [N m];
- :func:`null_vector`: (ok, i0, i1, i2, n0, n1, n2): Cramer's cross products of the three
  rows d_j J_j, normalised, the sign with sum n >= 0; ok False below three healthy motors or
  for degenerate rows (the probe is then off);
- :func:`clamp`: the level within the headroom the command leaves, 1e-9 inside the limit
  (|tau_j + p n_j| <= limit (1 - 1e-9) for every j), 0 where the command itself is beyond it
  on a probed motor;
- :func:`probe`: tau + p n in place (tau unchanged where p = 0 or the probe is off); the level
  applied into ``pr[PR_LEVEL]`` (the supervisor's ``probe_level``).

``pr`` (:func:`pack`): [amplitude a [N m] (0: no probe), frequency [Hz], the supervisor's dt
[s], has a limit, the limit [N m], the last level [N m]]. The detector's floor grows by
:data:`~clfadapt.taskspace.preload.PROBE_LEAK` a in the supervisor's own detector, which
:mod:`clfadapt.taskspace.detect_compiled` packs as it is (no term here).

This module imports no numba; :data:`COMPILED` names the functions the kernel module jits.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from clfadapt.sim.compiled_abi import source_digest

__all__ = ["COMPILED", "PR_AMP", "PR_LEVEL", "PR_N", "clamp", "null_vector", "pack", "probe",
           "square"]

SOURCE_SHA256 = source_digest(__file__)  # the code this process imported (the kernel cache key)

COMPILED = ("square", "null_vector", "clamp", "probe")

PR_AMP, PR_FREQ, PR_DT, PR_HAS_LIM, PR_LIM, PR_LEVEL = 0, 1, 2, 3, 4, 5
PR_N = 6


def square(n: int, dt: float, amp: float, freq: float) -> float:
    """preload.square: +amp on the first half of each period, -amp on the second [N m]."""
    return amp if int(2.0 * freq * n * dt + 1e-9) % 2 == 0 else -amp


def null_vector(J: Any, lp: Any, e0: int, health: bool, k: int,
                ) -> tuple[bool, int, int, int, float, float, float]:
    """preload.null_vector on the first three motors believed healthy (``lp[e0 + j]`` != 0
    where ``health``): (ok, their indices i0 < i1 < i2, n at them); the other entries of n are
    0. ok False (and the rest 0) where fewer than three are healthy or the rows degenerate."""
    i0 = i1 = i2 = -1
    got = 0
    for j in range(k):
        if health and lp[e0 + j] == 0.0:
            continue
        if got == 0:
            i0 = j
        elif got == 1:
            i1 = j
        elif got == 2:
            i2 = j
        got += 1
        if got == 3:
            break
    if got < 3:
        return False, -1, -1, -1, 0.0, 0.0, 0.0
    d0 = lp[e0 + i0] if health else 1.0
    d1 = lp[e0 + i1] if health else 1.0
    d2 = lp[e0 + i2] if health else 1.0
    g0x = J[2 * i0] * d0
    g0y = J[2 * i0 + 1] * d0
    g1x = J[2 * i1] * d1
    g1y = J[2 * i1 + 1] * d1
    g2x = J[2 * i2] * d2
    g2y = J[2 * i2 + 1] * d2
    c0 = g1x * g2y - g1y * g2x
    c1 = g2x * g0y - g2y * g0x
    c2 = g0x * g1y - g0y * g1x
    s = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    if not s > 0.0:
        return False, -1, -1, -1, 0.0, 0.0, 0.0
    if c0 + c1 + c2 < 0.0:
        s = -s
    return True, i0, i1, i2, c0 / s, c1 / s, c2 / s


def clamp(p: float, tau: Any, i0: int, i1: int, i2: int, n0: float, n1: float, n2: float,
          has_lim: bool, limit: float) -> float:
    """preload.clamp: the level p' nearest p [N m] with |tau_j + p' n_j| <= limit (1 - 1e-9)
    on the three probed motors (the others' n_j = 0 are skipped there too, in the same order);
    0 where no p' of either sign helps; p without a limit."""
    if not has_lim:
        return p
    limit *= 1.0 - 1e-9  # strictly inside: tau_j + p n_j rounds to at most the limit
    lo = -math.inf
    hi = math.inf
    for q in range(3):
        if q == 0:
            j, v = i0, n0
        elif q == 1:
            j, v = i1, n1
        else:
            j, v = i2, n2
        if v == 0.0:
            continue
        u = tau[j]
        a = (-limit - u) / v
        b = (limit - u) / v
        if a > b:
            a, b = b, a
        if a > lo:
            lo = a
        if b < hi:
            hi = b
    if not (lo <= 0.0 <= hi):
        return 0.0
    return hi if p > hi else (lo if p < lo else p)


def probe(pr: Any, tau: Any, J: Any, lp: Any, e0: int, health: bool, k: int, n: int) -> None:
    """FaultAwareController._probe at its n-th call: tau (k,) [N m] plus the level along the
    null vector of J^T D within the headroom, in place; ``pr[PR_LEVEL]`` the level applied
    (0 where the probe is off: below three healthy motors, or no headroom)."""
    ok, i0, i1, i2, n0, n1, n2 = null_vector(J, lp, e0, health, k)
    if not ok:
        pr[PR_LEVEL] = 0.0
        return
    p = clamp(square(n, pr[PR_DT], pr[PR_AMP], pr[PR_FREQ]), tau, i0, i1, i2, n0, n1, n2,
              pr[PR_HAS_LIM] != 0.0, pr[PR_LIM])
    pr[PR_LEVEL] = p
    if p == 0.0:
        return
    for j in range(k):
        if j == i0:
            v = n0
        elif j == i1:
            v = n1
        elif j == i2:
            v = n2
        else:
            v = 0.0
        tau[j] = tau[j] + p * v


def pack(sup: Any) -> np.ndarray:
    """The supervisor's probe for the kernel (PR_N floats; amplitude 0 without one, or for a
    controller that is not a fault-aware supervisor)."""
    pr = np.zeros(PR_N)
    amp = float(getattr(sup, "probe_amp", 0.0)) if sup is not None else 0.0
    if amp > 0.0:
        pr[PR_AMP], pr[PR_FREQ], pr[PR_DT] = amp, float(sup.probe_freq), float(sup.dt)
        pr[PR_HAS_LIM] = sup.limit is not None
        pr[PR_LIM] = 0.0 if sup.limit is None else float(sup.limit)
        pr[PR_LEVEL] = float(sup.probe_level)
    return pr
