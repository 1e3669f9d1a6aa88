"""Lin and Sontag's universal formula for controls in a ball, and its per-motor box version.

Y. Lin and E. D. Sontag, "A universal formula for stabilization with bounded controls",
Systems & Control Letters 16 (1991). For V' = a + b u with b = L_g V (a row) and the controls
in the unit ball |u| <= 1::

    u = -p(a, |b|) b^T,   p = (a + sqrt(a^2 + |b|^4)) / (|b|^2 (1 + sqrt(1 + |b|^2))),
    u = 0 where b = 0.

Derivation of the two properties used here. Let q = |b|^2 and k = 1 + sqrt(1 + q). Then
V' = a - p q = a - (a + sqrt(a^2 + q^2)) / k.

- V' < 0 wherever a < |b| (b != 0): a k < a + sqrt(a^2 + q^2) <=> a sqrt(1 + q) <
  sqrt(a^2 + q^2); for a <= 0 this holds since q > 0; for a > 0 square both sides:
  a^2 (1 + q) < a^2 + q^2 <=> a^2 q < q^2 <=> a < sqrt(q) = |b|.
- |u| < 1 there: |u| = p |b| = (a + sqrt(a^2 + q^2)) / (|b| k) and, for a < |b|,
  a + sqrt(a^2 + q^2) < |b| + sqrt(q + q^2) = |b| k.

Where b = 0 it needs a < 0 (condition (8), as for eq. (11)). So the formula keeps V' < 0
exactly on the set where some |u| <= 1 could: inf_{|u| <= 1} (a + b u) = a - |b| < 0.

**Per-motor box |tau_j| <= B.** The ball |tau| <= B (Euclidean, over the motors the law
uses) lies inside the box, so put tau = B u. **Scale.** The formula is not invariant under a
rescaling of the CLF, and a rescaling is free: for Vbar = kappa V (kappa > 0, with W scaled
alike, which leaves the adaptation law Chat' = -Gamma w X2^T unchanged) abar = kappa a and
bbar = kappa B L_g V, and the condition abar < |bbar| is a < B |L_g V| whatever kappa. With
beta = |L_g V|^2, q = kappa B^2 beta and k = 1 + sqrt(1 + kappa q)::

    tau = -p_tau (L_g V)^T,   p_tau = kappa B^2 p(abar, |bbar|) = (a + sqrt(a^2 + q^2)) / (beta k)

so |tau_j| <= |tau| < B and V' = a + L_g V tau < 0 wherever a < B |L_g V| (B_eff = B: the
inscribed ball; the box's own support function B |L_g V|_1 is up to sqrt(k) larger, and left
unused). We take kappa = 1 / B^2: then q = beta, and where beta << B^2 the formula is half of
eq. (11), (a + sqrt(a^2 + beta^2)) / (2 beta). (kappa = 1, the formula applied in the units
of V, gives q = B^2 beta: on the manipulator, where B ~ 0.2 N m and |L_g V| ~ 0.5, that is
about B^4 / 2 ~ 1e-3 of eq. (11) near the target, and a run of 40 s still ends 0.1 mm off.)
Outside the set a < B |L_g V| the formula asks for |tau| >= B; the law then scales tau
radially onto the ball (direction kept: L_g V tau <= 0 still holds) and reports it as
saturated.

Without cancellation: with r = hypot(a, q), a + r = q^2 / (r - a) for a < 0, so
p_tau = q^2 / ((r - a) beta k) there and (a + r) / (beta k) for a >= 0.
"""

from __future__ import annotations

import math

from clfadapt.control.floatsum import fsum_lr

__all__ = ["lin_sontag_ball", "lin_sontag_gain"]


def lin_sontag_gain(a: float, beta: float, B: float, kappa: float | None = None) -> float:
    """p_tau >= 0 with tau = -p_tau (L_g V)^T for the ball |tau| <= B (B [N m] > 0).

    ``beta = |L_g V|^2``; 0 where beta == 0. ``kappa``: the CLF's scale (default 1 / B^2,
    module docstring). |tau| = p_tau sqrt(beta) < B iff a < B sqrt(beta); beyond, see
    :func:`lin_sontag_ball`.
    """
    if beta <= 0.0:
        return 0.0
    kap = 1.0 / (B * B) if kappa is None else kappa
    q = kap * B * B * beta
    r = math.hypot(a, q)
    k = 1.0 + math.sqrt(1.0 + kap * q)
    return (a + r) / (beta * k) if a >= 0.0 else q * q / ((r - a) * beta * k)


def lin_sontag_ball(a: float, lgv: list[float], B: float,
                    kappa: float | None = None) -> tuple[list[float], bool]:
    """tau (k,) [N m] for the row L_g V ``lgv`` and the ball |tau| <= B; (tau, saturated).

    ``saturated`` is True where the formula asked for |tau| >= B (then a >= B |L_g V|, outside
    the set where (8) holds under the bound) and tau was scaled radially to |tau| = B.
    """
    beta = 0.0
    for g in lgv:
        beta += g * g
    p = -lin_sontag_gain(a, beta, B, kappa)
    tau = [p * g for g in lgv]
    n = math.sqrt(fsum_lr(t * t for t in tau))
    if n >= B:
        s = B * (1.0 - 1e-12) / n  # the margin keeps every |tau_j| <= B after rounding
        return [t * s for t in tau], True
    return tau, False
