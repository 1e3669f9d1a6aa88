"""The plant stage's state-dependent delta (:class:`~clfadapt.paper.deltas.AdversarialDelta`,
``--delta adversarial``) in the form :mod:`clfadapt.sim.compiled_kernel` compiles (numba,
``error_model="numpy"``; issue 25).

The readable reference is ``HiddenForce.force`` with ``AdversarialDelta.__call__``:
d_i = N_i sign(w_i X2_i), w = M^-1 v2, V_x = (v1, v2) = 2 P X, on the true state X (relative to
the target, also when tracking) and the plant's own M of the sample (not the controller's
model's; before a payload's pick-up, as ``Payload.hot`` hands its inner stage the sample's
state). :func:`adversarial` is the same arithmetic in the same order (so the same bits): the
rows 3 and 4 of P times X added left to right from 0 (``fsum_lr``), doubled; M^-1 as
:func:`inv2`, which is numpy's ``np.linalg.inv`` of a 2 x 2 matrix bit for bit (LAPACK's
``dgesv`` on the identity, as numpy's OpenBLAS computes it: partial pivoting on the first
column, the multiplier and both back substitutions by the reciprocal of the pivot; equal on
300,000 random matrices, measured, and on 30,000 in the tests); ``copysign``, and 0 where
w_i X2_i is 0.

The kernel writes the plant's M of each sample into ``hp`` (:data:`HP_M`) after the
engine's readout, and calls :func:`adversarial` where the hidden force is formed (after the
sample's row and a payload's pick-up, which returns to Python between the two).

``hp`` (:func:`pack`, the kernel's hidden-force vector): [kind (0 constant, 1 sinusoid, 2
adversarial), C (4), the constant d or the sinusoid's amplitude (2) / N (2), omega (2), phase
(2), nan_from [s], rows 3 and 4 of P (8), the sample's M (3: m00, m01, m11)].

This module imports no numba; :data:`COMPILED` names the functions the kernel module jits.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from clfadapt.sim.compiled_abi import source_digest

__all__ = ["COMPILED", "HP_M", "HP_N", "HP_P", "KIND_ADVERSARIAL", "adversarial", "inv2",
           "pack", "unsupported"]

SOURCE_SHA256 = source_digest(__file__)  # the code this process imported (the kernel cache key)

COMPILED = ("inv2", "adversarial")

KIND_ADVERSARIAL = 2.0
HP_N = 5  # N_1, N_2 (the slots of the constant d / the sinusoid's amplitude)
HP_P = 12  # P[2, :], P[3, :]
HP_M = 20  # the plant's m00, m01, m11 of the sample
HP_LEN = 23


def inv2(a: float, b: float, c: float, d: float) -> tuple[float, float, float, float]:
    """(i11, i12, i21, i22) of ``np.linalg.inv([[a, b], [c, d]])``, bit for bit: LU with
    partial pivoting (rows swapped where |c| > |a|), l = c (1 / a), u22 = d - l b, then for
    each column of the (permuted) identity y2 -= l y1, x2 = y2 (1 / u22), x1 = (y1 - b x2)
    (1 / a). Singular input gives inf or NaN (numpy raises there)."""
    if abs(c) > abs(a):  # idamax: the first of equal magnitudes
        p, q, r, s = c, d, a, b
        y11, y21, y12, y22 = 0.0, 1.0, 1.0, 0.0
    else:
        p, q, r, s = a, b, c, d
        y11, y21, y12, y22 = 1.0, 0.0, 0.0, 1.0
    rp = 1.0 / p
    lm = r * rp
    u22 = s - lm * q
    ru = 1.0 / u22
    z2 = y21 - lm * y11  # the first column
    x21 = z2 * ru
    x11 = (y11 - q * x21) * rp
    z2 = y22 - lm * y12  # the second column
    x22 = z2 * ru
    x12 = (y12 - q * x22) * rp
    return x11, x12, x21, x22


def adversarial(hp: Any, x1x: float, x1y: float, x2x: float, x2y: float,
                ) -> tuple[float, float]:
    """AdversarialDelta's (d1, d2) at the true state X  # (4,) [m, m/s], with the P rows, N
    and the sample's M of ``hp``."""
    v1 = 0.0
    v1 += hp[HP_P] * x1x
    v1 += hp[HP_P + 1] * x1y
    v1 += hp[HP_P + 2] * x2x
    v1 += hp[HP_P + 3] * x2y
    v1 = 2.0 * v1
    v2 = 0.0
    v2 += hp[HP_P + 4] * x1x
    v2 += hp[HP_P + 5] * x1y
    v2 += hp[HP_P + 6] * x2x
    v2 += hp[HP_P + 7] * x2y
    v2 = 2.0 * v2
    a11, a12, a21, a22 = inv2(hp[HP_M], hp[HP_M + 1], hp[HP_M + 1], hp[HP_M + 2])
    w1 = a11 * v1 + a12 * v2
    w2 = a21 * v1 + a22 * v2
    s1 = w1 * x2x
    s2 = w2 * x2y
    d1 = math.copysign(hp[HP_N], s1) if s1 != 0.0 else 0.0
    d2 = math.copysign(hp[HP_N + 1], s2) if s2 != 0.0 else 0.0
    return d1, d2


# -- the Python side -----------------------------------------------------------------------------


def unsupported(delta: Any) -> str | None:
    """None where the kernel reproduces this delta profile, else what it does not take (the
    words of the loop's note)."""
    from clfadapt.paper.deltas import AdversarialDelta, ConstantDelta, SinusoidDelta

    if type(delta) in (ConstantDelta, SinusoidDelta) and delta.time_only() is not None:
        return None
    if type(delta) is AdversarialDelta:
        P, N = delta.P, delta.N
        if (isinstance(P, np.ndarray) and P.shape == (4, 4) and P.dtype == np.float64
                and isinstance(N, np.ndarray) and N.shape == (2,) and N.dtype == np.float64):
            return None
        return "an adversarial delta whose P is not a (4, 4) or N not a (2,) float64 array"
    return f"the delta profile {type(delta).__name__}"


def pack(plant: Any) -> np.ndarray:
    """The kernel's hidden-force vector  # (HP_LEN,) of a ``HiddenForce`` (or a ``Payload``
    around one) whose delta :func:`unsupported` takes."""
    from clfadapt.paper.deltas import AdversarialDelta, ConstantDelta
    from clfadapt.sim.payload import Payload

    if type(plant) is Payload:
        plant = plant.inner
    hp = np.zeros(HP_LEN)
    hp[1:5] = plant._k
    delta = plant.delta
    if type(delta) is ConstantDelta:
        hp[5:7] = delta.constant()
    elif type(delta) is AdversarialDelta:
        hp[0] = KIND_ADVERSARIAL
        hp[HP_N:HP_N + 2] = delta.N
        hp[HP_P:HP_P + 4] = delta.P[2]
        hp[HP_P + 4:HP_P + 8] = delta.P[3]
    else:
        hp[0] = 1.0
        hp[5:7], hp[7:9], hp[9:11] = delta.amplitude, delta.omega, delta.phase
    hp[11] = plant.nan_from
    return hp
