"""Gradient adaptation laws of eq. (12)/(16), with a gain Gamma.

General form (Proposition 1, eq. (16)), for the W of eq. (13) with a gain
W = V + 1/2 sum_ij (Thetahat - Theta)_ij^2 / Gamma_ij:

    Thetahat' = Gamma * (F(x) V_x)^T = Gamma * (V_x^T F^T),   on the unknown entries only.

This cancels -V_x (Thetahat - Theta) F from W', since d/dThetahat (V_x Thetahat F) = V_x^T F^T.

Task-space form, in C coordinates (the manipulator of eq. (31), Theta F = (0; -M^-1 C X2)):
with W = V + 1/2 tr((Chat - C)^T Gamma^-1 (Chat - C)), V_x = (v1, v2),

    L_{Thetahat F} V = -v2^T M^-1 Chat X2,    Chat' = -Gamma M^-1 v2 X2^T.

For V = X^T P X with P = [[2I, I], [I, 3I]], v2 = 2 s with s = X1 + 3 X2, so
Chat' = -2 Gamma M^-1 s X2^T. It holds for a configuration-dependent M(q), since M^-1 is known
at each instant; in Theta coordinates (M = I) it is Thetahat_22' = +2 Gamma s X2^T.
"""

from __future__ import annotations

import numpy as np

from clfadapt.errors import ConfigurationError


def as_gain(gamma: float | np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Broadcast a positive gain to ``shape``; non-positive entries raise ConfigurationError."""
    g = np.broadcast_to(np.asarray(gamma, dtype=float), shape).copy()
    if not np.all(np.isfinite(g)) or np.any(g <= 0.0):
        raise ConfigurationError("adaptation gain Gamma must be positive")
    return g


def theta_gradient_rate(
    Vx: np.ndarray, Fx: np.ndarray, unknown: np.ndarray, gamma: np.ndarray
) -> np.ndarray:
    """Thetahat' = Gamma (F V_x)^T on the unknown entries, 0 elsewhere  # -> (n, p)."""
    return np.where(unknown, gamma * np.outer(Vx, Fx), 0.0)
