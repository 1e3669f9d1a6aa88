"""The uncertain control-affine system of the paper's eq. (3).

    x' = f(x) + Theta F(x) + e(x) delta(x) + g(x) u,

with x in R^n, u in R^m, Theta in R^{n x p} partly unknown, and a structural uncertainty
delta(x) in R^q bounded by a known function n(x) in R^q, either in a ball (eq. (4)) or a
diagonal box (eq. (17)).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from clfadapt.errors import ShapeError

Vector = np.ndarray
VectorField = Callable[[np.ndarray], np.ndarray]


class DeltaSet(Enum):
    """Admissible set of the structural uncertainty delta(x)."""

    BALL = "ball"
    """Eq. (4): delta^T delta <= n(x)^T n(x)."""
    BOX = "box"
    """Eq. (17): |delta_i| <= |n_i(x)| for each i (n(x) = N x for the paper's diagonal box)."""


def _check_shape(name: str, value: np.ndarray, expected: tuple[int, ...]) -> None:
    got = np.shape(value)
    if got != expected:
        raise ShapeError(f"{name} returned shape {got}, expected {expected}")


@dataclass(frozen=True)
class UncertainSystem:
    """x' = f(x) + Theta F(x) + e(x) delta(x) + g(x) u  (eq. (3), with Delta f = e delta).

    Attributes:
        f: drift, R^n -> R^n, f(0) = 0.
        F: parameter regressor, R^n -> R^p, F(0) = 0.
        g: input matrix, R^n -> R^{n x m}.
        e: uncertainty input matrix, R^n -> R^{n x q}.
        n: bound on delta, R^n -> R^q, n(0) = 0.
        theta: nominal Theta  # (n, p); entries marked unknown are the truth only for simulation
        unknown: mask of estimated entries of Theta  # (n, p) bool
        delta_set: ball (eq. 4) or box (eq. 17).
        n_states, n_inputs: n and m.
    """

    f: VectorField
    F: VectorField
    g: VectorField
    e: VectorField
    n: VectorField
    theta: np.ndarray
    unknown: np.ndarray
    n_states: int
    n_inputs: int
    delta_set: DeltaSet = DeltaSet.BOX
    probe: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        theta = np.asarray(self.theta, dtype=float)
        unknown = np.asarray(self.unknown, dtype=bool)
        if theta.ndim != 2 or theta.shape[0] != self.n_states:
            raise ShapeError(f"theta has shape {theta.shape}, expected ({self.n_states}, p)")
        if unknown.shape != theta.shape:
            raise ShapeError(f"unknown mask has shape {unknown.shape}, expected {theta.shape}")
        object.__setattr__(self, "theta", theta)
        object.__setattr__(self, "unknown", unknown)
        x = (
            np.linspace(0.3, 1.1, self.n_states)
            if self.probe is None
            else np.asarray(self.probe, dtype=float)
        )
        n, m, p = self.n_states, self.n_inputs, theta.shape[1]
        _check_shape("f", np.asarray(self.f(x)), (n,))
        _check_shape("F", np.asarray(self.F(x)), (p,))
        _check_shape("g", np.asarray(self.g(x)), (n, m))
        ex = np.asarray(self.e(x))
        if ex.ndim != 2 or ex.shape[0] != n:
            raise ShapeError(f"e returned shape {ex.shape}, expected ({n}, q)")
        _check_shape("n", np.asarray(self.n(x)), (ex.shape[1],))

    @property
    def n_params(self) -> int:
        """p, the number of columns of Theta."""
        return int(self.theta.shape[1])

    def rhs(
        self, x: np.ndarray, u: np.ndarray, delta: np.ndarray, theta: np.ndarray | None = None
    ) -> np.ndarray:
        """True dynamics x' for given input u  # (m,), uncertainty delta  # (q,), and Theta."""
        th = self.theta if theta is None else theta
        return self.f(x) + th @ self.F(x) + self.e(x) @ delta + self.g(x) @ u
