"""Sontag-type feedback of eq. (10)-(11) and (15), evaluated without cancellation.

    u = -p_s(a, beta) (L_g V)^T,    beta = L_g V (L_g V)^T,
    p_s = (a + sqrt(a^2 + beta^2)) / beta   for beta != 0,   p_s = 0 for beta = 0.

With r = hypot(a, beta), p_s = (a + r) / beta when a >= 0 and p_s = beta / (r - a) when a < 0.
The two are equal in exact arithmetic; the second never subtracts nearly equal numbers, so it
stays accurate and goes to 0 smoothly as beta -> 0 with a < 0. Then L_g V u = -(a + r), which is
what gives W' <= -sqrt(a^2 + beta^2) in the proof of Theorem 1.
"""

from __future__ import annotations

import math

import numpy as np


def sontag_gain(a: float, beta: float) -> float:
    """p_s(a, beta) of eq. (11), cancellation-free. beta >= 0; returns 0 where beta == 0."""
    if beta <= 0.0:
        return 0.0
    r = math.hypot(a, beta)
    if a >= 0.0:
        return (a + r) / beta
    return beta / (r - a)


def sontag_gain_naive(a: float, beta: float) -> float:
    """p_s as printed in eq. (11); loses all digits when a < 0 and beta << |a|. Reference only."""
    if beta == 0.0:
        return 0.0
    return (a + math.sqrt(a * a + beta * beta)) / beta


def sontag_feedback(a: float, LgV: np.ndarray) -> np.ndarray:
    """u = -p_s (L_g V)^T of eq. (10)  # LgV: (m,) -> u: (m,)."""
    beta = float(LgV @ LgV)
    return -sontag_gain(a, beta) * LgV
