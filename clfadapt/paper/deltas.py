"""The structural uncertainty delta(t, X) = diag(d) of eq. (31): constant, sinusoidal and
adversarial profiles inside the box |d_i| <= N_i of eq. (17)."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from clfadapt.control.floatsum import fsum_lr
from clfadapt.paper.constants import PAPER_P


class DeltaProfile(ABC):
    """The structural uncertainty delta = diag(d(t, X)), inside |d_i| <= N_i."""

    @abstractmethod
    def __call__(self, t: float, x: np.ndarray, M_inv: np.ndarray) -> np.ndarray:
        """d at time t [s], state x  # (4,), with the plant's M^-1  # (2, 2) -> (2,)."""

    def time_only(self) -> Callable[[float], tuple[float, float]] | None:
        """d(t) on Python floats when the profile depends on t alone (the same values as
        ``__call__``), else None. The hot loops use it; a subclass that changes ``__call__``
        must change this too (the base returns None: always correct, only slower)."""
        return None

    def constant(self) -> tuple[float, float] | None:
        """(d1, d2) when the profile is a constant (same values as ``__call__``), else None."""
        return None


@dataclass(frozen=True)
class ConstantDelta(DeltaProfile):
    """d constant."""

    d: np.ndarray

    def __call__(self, t: float, x: np.ndarray, M_inv: np.ndarray) -> np.ndarray:
        return self.d

    def time_only(self) -> Callable[[float], tuple[float, float]] | None:
        if type(self).__call__ is not ConstantDelta.__call__:
            return None
        d1, d2 = (float(v) for v in np.asarray(self.d, dtype=float).reshape(2))
        return lambda t: (d1, d2)

    def constant(self) -> tuple[float, float] | None:
        if type(self).__call__ is not ConstantDelta.__call__:
            return None
        d1, d2 = (float(v) for v in np.asarray(self.d, dtype=float).reshape(2))
        return d1, d2


@dataclass(frozen=True)
class SinusoidDelta(DeltaProfile):
    """d_i(t) = amplitude_i sin(omega_i t + phase_i), a time-varying delta inside the box."""

    amplitude: np.ndarray
    omega: np.ndarray = field(default_factory=lambda: np.array([1.3, 0.7]))  # [rad/s]
    phase: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0]))  # [rad]

    def __call__(self, t: float, x: np.ndarray, M_inv: np.ndarray) -> np.ndarray:
        return self.amplitude * np.sin(self.omega * t + self.phase)

    def time_only(self) -> Callable[[float], tuple[float, float]] | None:
        parts = (self.amplitude, self.omega, self.phase)
        if type(self).__call__ is not SinusoidDelta.__call__ or not all(
                isinstance(p, np.ndarray) and p.shape == (2,) and p.dtype == np.float64
                for p in parts):
            return None
        (a1, a2), (o1, o2), (p1, p2) = (p.tolist() for p in parts)
        sin = math.sin  # == np.sin on float64 (checked in tests/test_hot_path.py)
        return lambda t: (a1 * sin(o1 * t + p1), a2 * sin(o2 * t + p2))


@dataclass(frozen=True)
class AdversarialDelta(DeltaProfile):
    """The admissible d that maximises V' at each instant: d_i = N_i sign(w_i X2_i), where
    w = M^-1 v2 and V_x = (v1, v2) for V = X^T P X."""

    N: np.ndarray
    P: np.ndarray = field(default_factory=lambda: PAPER_P.copy())

    def __call__(self, t: float, x: np.ndarray, M_inv: np.ndarray) -> np.ndarray:
        p3, p4 = self.P[2].tolist(), self.P[3].tolist()
        xs = x.tolist()
        v1 = 2.0 * fsum_lr(a * b for a, b in zip(p3, xs, strict=True))
        v2 = 2.0 * fsum_lr(a * b for a, b in zip(p4, xs, strict=True))
        (a11, a12), (a21, a22) = M_inv.tolist()
        w1, w2 = a11 * v1 + a12 * v2, a21 * v1 + a22 * v2
        n1, n2 = self.N.tolist()
        return np.array((math.copysign(n1, w1 * xs[2]) if w1 * xs[2] != 0.0 else 0.0,
                         math.copysign(n2, w2 * xs[3]) if w2 * xs[3] != 0.0 else 0.0))
