"""The paper's example plant, eq. (31), integrated exactly in numpy.

    X1' = X2
    X2' = M^-1 ( -C X2 - J^T f_fric + J^T tau + delta(t, X) X2 ),   |delta_i| <= N_i

The true C and delta are the plant's hidden truth; the controller only sees M, J and X.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.plant import TaskSpaceState
from clfadapt.taskspace import PAPER_J, PAPER_N, PAPER_P, FrictionModel


class DeltaProfile(ABC):
    """The structural uncertainty delta = diag(d(t, X)), inside |d_i| <= N_i."""

    @abstractmethod
    def __call__(self, t: float, x: np.ndarray, M_inv: np.ndarray) -> np.ndarray:
        """d at time t [s], state x  # (4,), with the plant's M^-1  # (2, 2) -> (2,)."""


@dataclass(frozen=True)
class ConstantDelta(DeltaProfile):
    """d constant."""

    d: np.ndarray

    def __call__(self, t: float, x: np.ndarray, M_inv: np.ndarray) -> np.ndarray:
        return self.d


@dataclass(frozen=True)
class SinusoidDelta(DeltaProfile):
    """d_i(t) = amplitude_i sin(omega_i t + phase_i), a time-varying delta inside the box."""

    amplitude: np.ndarray
    omega: np.ndarray = field(default_factory=lambda: np.array([1.3, 0.7]))  # [rad/s]
    phase: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0]))  # [rad]

    def __call__(self, t: float, x: np.ndarray, M_inv: np.ndarray) -> np.ndarray:
        return self.amplitude * np.sin(self.omega * t + self.phase)


@dataclass(frozen=True)
class AdversarialDelta(DeltaProfile):
    """The admissible d that maximises V' at each instant: d_i = N_i sign(w_i X2_i), where
    w = M^-1 v2 and V_x = (v1, v2) for V = X^T P X."""

    N: np.ndarray
    P: np.ndarray = field(default_factory=lambda: PAPER_P.copy())

    def __call__(self, t: float, x: np.ndarray, M_inv: np.ndarray) -> np.ndarray:
        p3, p4 = self.P[2].tolist(), self.P[3].tolist()
        xs = x.tolist()
        v1 = 2.0 * sum(a * b for a, b in zip(p3, xs, strict=True))
        v2 = 2.0 * sum(a * b for a, b in zip(p4, xs, strict=True))
        (a11, a12), (a21, a22) = M_inv.tolist()
        w1, w2 = a11 * v1 + a12 * v2, a21 * v1 + a22 * v2
        n1, n2 = self.N.tolist()
        return np.array((math.copysign(n1, w1 * xs[2]) if w1 * xs[2] != 0.0 else 0.0,
                         math.copysign(n2, w2 * xs[3]) if w2 * xs[3] != 0.0 else 0.0))


@dataclass
class PaperODEPlant:
    """Eq. (31) with known M, J and hidden C, delta and friction.

    Attributes:
        C: true C  # (2, 2)
        delta: the uncertainty profile.
        M: task-space mass  # (2, 2), default I
        J: Jacobian  # (k, 2), default the paper's
        N: box bounds  # (2,), used to validate constant deltas
        friction: the true friction of the active joints; None = none (the paper gives none).
    """

    C: np.ndarray
    delta: DeltaProfile
    M: np.ndarray = field(default_factory=lambda: np.eye(2))
    J: np.ndarray = field(default_factory=lambda: PAPER_J.copy())
    N: np.ndarray = field(default_factory=lambda: PAPER_N.copy())
    friction: FrictionModel | None = None

    def __post_init__(self) -> None:
        self.M_inv = np.linalg.inv(self.M)
        self._Minv = self.M_inv.tolist()
        self._C = np.asarray(self.C, dtype=float).tolist()
        self._J = np.asarray(self.J, dtype=float).tolist()
        self._zero = np.zeros(2)
        if isinstance(self.delta, ConstantDelta):
            d = np.asarray(self.delta.d, dtype=float)
            if d.shape != (2,) or np.any(np.abs(d) > self.N + 1e-12):
                raise ConfigurationError(
                    f"delta {d.tolist()} is outside the bounds |d_i| <= {self.N.tolist()}"
                )

    def state(self, x: np.ndarray) -> TaskSpaceState:
        """The controller's view at x  # (4,)."""
        return TaskSpaceState(x[:2], x[2:], self.M, self.J, self._zero)

    def rhs(self, t: float, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """X' at time t [s], state x  # (4,), torque tau  # (k,)."""
        x2 = x[2:]
        d1, d2 = self.delta(t, x, self.M_inv).tolist()
        _, _, v1, v2 = x.tolist()
        (c11, c12), (c21, c22) = self._C
        fx = d1 * v1 - c11 * v1 - c12 * v2
        fy = d2 * v2 - c21 * v1 - c22 * v2
        if self.friction is not None:
            tau = tau - self.friction.torque(self.J @ x2)
        for (jx, jy), tj in zip(self._J, tau.tolist(), strict=True):
            fx += jx * tj
            fy += jy * tj
        (a11, a12), (a21, a22) = self._Minv
        return np.array((v1, v2, a11 * fx + a12 * fy, a21 * fx + a22 * fy))
