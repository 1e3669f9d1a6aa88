"""Guards of the adaptation law against parameter drift (``--adapt-guard``).

Pure gradient adaptation, Chat' = R with R = -Gamma w X2^T (eq. (16) in C coordinates), has no
restoring term: under measurement noise n on X2 its mean is not zero. With the paper's P,
w = 2 M^-1 (X1 + 3 X2), so E[R] contains -6 Gamma M^-1 E[n n^T] = -6 sigma_v^2 Gamma M^-1:
Chat's diagonal drifts down linearly and without bound (the issue measured c11 -> -9.6 and
c22 -> -11.9 after 300 s at sigma_v = 1e-3 m/s, Gamma = 1e4; the formula gives about
-0.04 /s for M ~ 1.5 kg). Three classical remedies, each a map of the kernel's four rates
(R, Chat, X) -> Chat'; the control law itself is untouched.

W = V + 1/2 tr(E^T Gamma^-1 E), E = Chat - C. With the nominal rate R, Theorem 1 gives
W' = V' + tr(E^T Gamma^-1 R) <= -sqrt(a^2 + beta^2) =: -S (the notes' derivation). A guard
replaces R by Chat' = R + D, so W' <= -S + tr(E^T Gamma^-1 D): each guard is judged by the sign
of that extra term.

**projection** onto the Frobenius ball K = {||Chat||_F <= B} (Ioannou and Sun, Robust
Adaptive Control, sec. 4.4 and 8.5). With <A, B> = tr(A^T B)::

    D = 0                                               if ||Chat||_F < B or <Chat, R> <= 0
    D = -(Gamma Chat) <Chat, R> / <Chat, Gamma Chat>    otherwise (on the boundary, leaving)

Claim: if C lies in K (||C||_F <= B), then W stays non-increasing, W' <= -S. Proof: where
D != 0, lambda = <Chat, R> / <Chat, Gamma Chat> > 0, ||Chat||_F >= B and
tr(E^T Gamma^-1 D) = -lambda tr(E^T Chat) = -lambda (||Chat||^2 - <C, Chat>)
<= -lambda ||Chat|| (||Chat|| - ||C||) <= -lambda ||Chat|| (B - ||C||) <= 0 (Cauchy-Schwarz).
And K is invariant: on the boundary d/dt ||Chat||^2 / 2 = <Chat, R> - lambda <Chat, Gamma Chat>
= 0. B = 50 (default) contains C2 (||C2||_F = 27.4) and C1 (5.5). The sampled loops update
Chat by explicit Euler, which leaves the ball by O(dt^2) even on the tangent; with ``dt`` given
the guard also projects the step radially, Chat + dt Chat' -> B (Chat + dt Chat') / ||.||
when it would leave K, and returns the rate that lands there. The radial projection onto a
convex set is non-expansive in the Frobenius norm, so for a scalar Gamma it does not increase
||Chat - C|| for any C in K (for a matrix Gamma the continuous claim holds, the discrete step
is then only O(dt^2) from it).

**sigma**: sigma-modification (Ioannou and Kokotovic), a leak towards 0 with rate sigma [1/s]::

    D = -sigma Chat

tr(E^T Gamma^-1 D) = -sigma (||E||_G^2 + <E, C>_G) <= -sigma ||E||_G^2 / 2 + sigma ||C||_G^2 / 2
(||A||_G^2 = tr(A^T Gamma^-1 A), Young's inequality), so W' <= -S - sigma ||E||_G^2 / 2
+ sigma ||C||_G^2 / 2: W decreases wherever S + sigma ||E||_G^2 / 2 > sigma ||C||_G^2 / 2. It
bounds Chat whatever the noise, at the price of exactness in the ideal world: W is ultimately
bounded, not non-increasing, and Chat is pulled towards 0 when the state is at rest.

**deadzone**: no adaptation while the state the controller sees is small (Peterson and
Narendra)::

    D = -R   while |X| < d0   (|X| the Euclidean norm of the 4-vector (X1, X2), SI units)

Outside the zone the theorem holds as is (W' <= -S); inside, Chat is frozen and W' = V' may be
positive. The rule for d0 (``deadzone_threshold``): d0 = kappa sqrt(2 sigma_p^2 + 2 sigma_v^2),
kappa = 3, with (sigma_p, sigma_v) the sensor's per-sample noise std on each component of X1
and X2. That is 3 times the rms of the noise vector |n|: at rest, noise alone reaches d0 on a
fraction exp(-9) = 1.2e-4 of the samples when one of the two stds dominates (|n|^2 / sigma^2 is
then chi-square with 2 degrees of freedom; with 4 equal components the fraction is 3e-7).

Each guard is a :class:`AdaptGuard` (frozen) with a float map (:meth:`AdaptGuard.rates`, for
the hot loops) and a numpy reference (:meth:`AdaptGuard.rates_numpy`); they give the same bits
(``tests/test_guard.py``). :class:`GuardedController` wraps any controller with a float kernel
and keeps the :class:`~clfadapt.taskspace.controller.FloatKernel` protocol.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.taskspace.controller import TaskSpaceOutput, float_kernel
from clfadapt.taskspace.state import TaskSpaceState

__all__ = ["DEADZONE_KAPPA", "GUARDS", "AdaptGuard", "GuardedController", "deadzone_threshold"]

GUARDS = ("none", "projection", "sigma", "deadzone")
DEADZONE_KAPPA = 3.0  # d0 = kappa * rms of the noise vector (module docstring)
DEFAULT_CHAT_BOUND = 50.0  # ||Chat||_F <= B; contains C1 and C2
DEFAULT_SIGMA = 0.05  # [1/s] leak time 20 s, longer than the 14 s settling (README)


def deadzone_threshold(p_std: float, v_std: float, kappa: float = DEADZONE_KAPPA,
                       m: int = 2) -> float:
    """d0 = kappa sqrt(m sigma_p^2 + m sigma_v^2): the dead zone's radius on |X| for noise of
    std ``p_std`` [m] on each of the m components of X1 and ``v_std`` [m/s] on each of X2
    (m = 2: the planar manipulator's; an arm's m = 2 or 3 task axes,
    :class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND`)."""
    c = float(m)
    return kappa * math.sqrt(c * p_std * p_std + c * v_std * v_std)


@dataclass(frozen=True)
class AdaptGuard:
    """A guard of the adaptation rates (module docstring).

    Attributes:
        kind: ``none``, ``projection``, ``sigma`` or ``deadzone``.
        gamma: the adaptation gain Gamma  # (2, 2) SPD (the projection's direction Gamma Chat).
        bound: B, radius of the Frobenius ball [units of C] (projection).
        sigma: leak rate [1/s] (sigma).
        deadzone: d0, radius on |X| (deadzone) [SI, mixed m and m/s like the 2% band].
        dt: the loop's step [s]: the projection then keeps the explicit-Euler step inside the
            ball as well; None (the ODE's RK4) projects the rate only.
    """

    kind: str = "none"
    gamma: np.ndarray = field(default_factory=lambda: np.eye(2))
    bound: float = DEFAULT_CHAT_BOUND
    sigma: float = DEFAULT_SIGMA
    deadzone: float = 0.0
    dt: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in GUARDS:
            raise ConfigurationError(
                f"unknown adapt guard {self.kind!r} (choose from {', '.join(GUARDS)})")
        G = np.asarray(self.gamma, dtype=float)
        G = G * np.eye(2) if G.ndim == 0 else G
        if G.shape != (2, 2):
            raise ConfigurationError(f"Gamma has shape {G.shape}, expected (2, 2)")
        object.__setattr__(self, "gamma", G)
        for name in ("bound", "sigma", "deadzone"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0):
                raise ConfigurationError(f"adapt guard {name} must be finite and >= 0, got {v}")
            object.__setattr__(self, name, v)
        if self.kind == "projection" and not self.bound > 0.0:
            raise ConfigurationError(f"--chat-bound must be positive, got {self.bound:g}")
        if self.kind == "sigma" and not self.sigma > 0.0:
            raise ConfigurationError(f"--sigma must be positive, got {self.sigma:g}")
        if self.kind == "deadzone" and not self.deadzone > 0.0:
            raise ConfigurationError(f"the dead zone must be positive, got {self.deadzone:g}")
        if self.dt is not None and not (math.isfinite(self.dt) and self.dt > 0.0):
            raise ConfigurationError(f"dt must be positive, got {self.dt}")
        object.__setattr__(self, "_g", tuple(float(v) for v in G.reshape(-1)))

    # -- the float map (hot loops) ------------------------------------------------------
    def rates(self, x1x: float, x1y: float, x2x: float, x2y: float, c11: float, c12: float,
              c21: float, c22: float, d11: float, d12: float, d21: float, d22: float,
              ) -> tuple[float, float, float, float]:
        """Guarded Chat' (4 floats, row-major) from the state X the controller saw, Chat and
        the nominal rate R = (d11, d12, d21, d22)."""
        kind = self.kind
        if kind == "deadzone":
            if math.sqrt(x1x * x1x + x1y * x1y + x2x * x2x + x2y * x2y) < self.deadzone:
                return 0.0, 0.0, 0.0, 0.0
            return d11, d12, d21, d22
        if kind == "sigma":
            s = self.sigma
            return d11 - s * c11, d12 - s * c12, d21 - s * c21, d22 - s * c22
        if kind != "projection":
            return d11, d12, d21, d22
        B = self.bound
        n2 = c11 * c11 + c12 * c12 + c21 * c21 + c22 * c22
        cr = c11 * d11 + c12 * d12 + c21 * d21 + c22 * d22  # <Chat, R>
        if n2 >= B * B and cr > 0.0:
            g11, g12, g21, g22 = self._g  # type: ignore[attr-defined]
            q11 = g11 * c11 + g12 * c21  # Gamma Chat
            q12 = g11 * c12 + g12 * c22
            q21 = g21 * c11 + g22 * c21
            q22 = g21 * c12 + g22 * c22
            lam = cr / (c11 * q11 + c12 * q12 + c21 * q21 + c22 * q22)
            d11 -= lam * q11
            d12 -= lam * q12
            d21 -= lam * q21
            d22 -= lam * q22
        h = self.dt
        if h is not None:  # keep the explicit-Euler step in the ball
            n11, n12, n21, n22 = c11 + h * d11, c12 + h * d12, c21 + h * d21, c22 + h * d22
            nn = math.sqrt(n11 * n11 + n12 * n12 + n21 * n21 + n22 * n22)
            if nn > B:
                k = B / nn
                d11 = (k * n11 - c11) / h
                d12 = (k * n12 - c12) / h
                d21 = (k * n21 - c21) / h
                d22 = (k * n22 - c22) / h
        return d11, d12, d21, d22

    # -- the numpy reference --------------------------------------------------------------
    def rates_numpy(self, x: np.ndarray, c_hat: np.ndarray, rate: np.ndarray) -> np.ndarray:
        """The same map on arrays: x (4,), Chat (2, 2), R (2, 2) -> Chat' (2, 2).

        Written with whole-array operations (elementwise products, sums over the four entries,
        Gamma Chat by broadcasting); the order of the additions is numpy's, which for four
        entries is left to right, the order :meth:`rates` uses.
        """
        x = np.asarray(x, dtype=float)
        C = np.asarray(c_hat, dtype=float)
        R = np.array(rate, dtype=float)
        if self.kind == "deadzone":
            return np.zeros((2, 2)) if math.sqrt(float(np.sum(x * x))) < self.deadzone else R
        if self.kind == "sigma":
            return R - self.sigma * C
        if self.kind != "projection":
            return R
        B = self.bound
        if float(np.sum(C * C)) >= B * B and float(np.sum(C * R)) > 0.0:
            Q = np.sum(self.gamma[:, :, None] * C[None, :, :], axis=1)  # Gamma Chat
            R = R - (float(np.sum(C * R)) / float(np.sum(C * Q))) * Q
        if self.dt is not None:
            Nx = C + self.dt * R
            nn = math.sqrt(float(np.sum(Nx * Nx)))
            if nn > B:
                R = ((B / nn) * Nx - C) / self.dt
        return R

    def describe(self) -> str:
        """One line for the summary."""
        if self.kind == "projection":
            return f"projection, ||Chat||_F <= {self.bound:g}"
        if self.kind == "sigma":
            return f"sigma-modification, sigma = {self.sigma:g} /s"
        if self.kind == "deadzone":
            return f"dead zone, |X| < {self.deadzone:.3g}"
        return "none"


class GuardedController:
    """A controller whose Chat' goes through an :class:`AdaptGuard`.

    ``law_floats`` (the float kernel the loops use) is the inner controller's kernel followed by
    :meth:`AdaptGuard.rates`; ``__call__`` is the inner controller's call followed by the numpy
    reference :meth:`AdaptGuard.rates_numpy` (tested to give the same bits). Every other
    attribute (``W``, ``P``, ``torque_bound``, ...) is the inner controller's.
    """

    def __init__(self, inner: Any, guard: AdaptGuard) -> None:
        kernel = float_kernel(inner)
        if kernel is None:
            raise ConfigurationError(
                "an adapt guard needs a controller with a float kernel, got "
                f"{type(inner).__name__}")
        self.inner, self.guard = inner, guard
        rates = guard.rates

        def law_floats(x1x: float, x1y: float, x2x: float, x2y: float, M: list[list[float]],
                       J: list[list[float]], bias: list[float], c11: float, c12: float,
                       c21: float, c22: float) -> tuple[Any, ...]:
            tau, d11, d12, d21, d22, V, a, beta, sat = kernel(
                x1x, x1y, x2x, x2y, M, J, bias, c11, c12, c21, c22)
            d11, d12, d21, d22 = rates(x1x, x1y, x2x, x2y, c11, c12, c21, c22,
                                       d11, d12, d21, d22)
            return tau, d11, d12, d21, d22, V, a, beta, sat

        self.law_floats: Callable[..., tuple[Any, ...]] = law_floats

    def __call__(self, st: TaskSpaceState, c_hat: np.ndarray) -> TaskSpaceOutput:
        out = self.inner(st, c_hat)
        x = np.concatenate((np.asarray(st.x1, dtype=float), np.asarray(st.x2, dtype=float)))
        return out._replace(c_hat_dot=self.guard.rates_numpy(x, c_hat, out.c_hat_dot))

    def __getattr__(self, name: str) -> Any:
        if name == "inner":  # not set yet (copy, pickle): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)
