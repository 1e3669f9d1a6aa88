"""Control Lyapunov functions and their Lie derivatives (Definition 1, eq. (2))."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from clfadapt.control.system import UncertainSystem
from clfadapt.errors import NotPositiveDefiniteError, ShapeError


class CLF(ABC):
    """A smooth, positive definite, radially unbounded V(x)."""

    @abstractmethod
    def value(self, x: np.ndarray) -> float:
        """V(x)."""

    @abstractmethod
    def gradient(self, x: np.ndarray) -> np.ndarray:
        """dV/dx as a vector  # (n,)."""


def check_spd(P: np.ndarray, name: str = "P") -> np.ndarray:
    """Return P as a float array, or raise NotPositiveDefiniteError if not symmetric > 0."""
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[0] != P.shape[1]:
        raise NotPositiveDefiniteError(f"{name} must be square, got shape {P.shape}")
    if not np.all(np.isfinite(P)):
        raise NotPositiveDefiniteError(f"{name} has non-finite entries")
    scale = max(1.0, float(np.max(np.abs(P))))
    if not np.allclose(P, P.T, rtol=0.0, atol=1e-12 * scale):
        raise NotPositiveDefiniteError(f"{name} is not symmetric")
    lam_min = float(np.linalg.eigvalsh(P)[0])
    if lam_min <= 1e-12 * scale:
        raise NotPositiveDefiniteError(
            f"{name} is not positive definite (smallest eigenvalue {lam_min:.3g})"
        )
    return P


class QuadraticCLF(CLF):
    """V(x) = x^T P x with P symmetric positive definite (eq. (25))."""

    def __init__(self, P: np.ndarray) -> None:
        self.P = check_spd(P)  # (n, n)

    def value(self, x: np.ndarray) -> float:
        return float(x @ self.P @ x)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return 2.0 * (self.P @ x)


class FunctionCLF(CLF):
    """A general V given as a value callable plus a gradient callable."""

    def __init__(
        self, value: Callable[[np.ndarray], float], gradient: Callable[[np.ndarray], np.ndarray]
    ) -> None:
        self._value = value
        self._gradient = gradient

    def value(self, x: np.ndarray) -> float:
        return float(self._value(x))

    def gradient(self, x: np.ndarray) -> np.ndarray:
        grad = np.asarray(self._gradient(x), dtype=float)
        if grad.shape != np.shape(x):
            raise ShapeError(f"gradient returned shape {grad.shape}, expected {np.shape(x)}")
        return grad


class LieDerivatives(NamedTuple):
    """Lie derivatives of V along the parts of eq. (3) at one state."""

    Vx: np.ndarray  # (n,) dV/dx
    LfV: float  # V_x f(x)
    LgV: np.ndarray  # (m,) V_x g(x)
    LeV: np.ndarray  # (q,) V_x e(x)
    LthetaFV: float  # V_x Theta F(x), for the Theta passed in


def lie_derivatives(
    clf: CLF, system: UncertainSystem, x: np.ndarray, theta: np.ndarray
) -> LieDerivatives:
    """L_f V, L_g V, L_e V and L_{Theta F} V at x  # x: (n,), theta: (n, p)."""
    Vx = clf.gradient(x)
    return LieDerivatives(
        Vx=Vx,
        LfV=float(Vx @ system.f(x)),
        LgV=Vx @ system.g(x),
        LeV=Vx @ system.e(x),
        LthetaFV=float(Vx @ (theta @ system.F(x))),
    )
