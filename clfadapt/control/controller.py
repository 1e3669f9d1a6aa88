"""The CLF direct robust adaptive controller of Theorem 1 / Proposition 1 (general form).

    a    = L_f V + L_{Thetahat F} V + rho(x) [+ V_x B x for the paper-B margin]
    beta = L_g V (L_g V)^T
    u    = -p_s(a, beta) (L_g V)^T                                    eq. (10)-(11), (15)
    Thetahat' = Gamma (F V_x)^T  on the unknown entries               eq. (12), (16)

With rho >= sup_delta L_e V delta (property (7)), W = V + 1/2 sum (Thetahat-Theta)^2/Gamma
satisfies W' <= a + L_g V u = -sqrt(a^2 + beta^2) where beta != 0, and W' <= a where beta = 0,
so W is non-increasing wherever a < 0 on {L_g V = 0} (condition (8)).
"""

from __future__ import annotations

from enum import Enum
from typing import NamedTuple

import numpy as np

from clfadapt.control.adaptation import as_gain, theta_gradient_rate
from clfadapt.control.clf import CLF
from clfadapt.control.feedback import sontag_gain
from clfadapt.control.robust import RobustTerm, parse_enum, robust_term
from clfadapt.control.saturation import apply_torque_bound, check_torque_bound
from clfadapt.control.system import UncertainSystem
from clfadapt.errors import ConfigurationError, ShapeError


class Law(Enum):
    """Margin variant of a."""

    PROP1 = "prop1"
    """Proposition 1: a = L_f V + L_{Thetahat F} V + rho; satisfies (8) when V is a CLF of (9)."""
    PAPER_B = "paper-B"
    """The printed example's f* = f + e n + B X: adds V_x B X >= 0 to a, which breaks (8);
    it needs a torque bound."""

    @classmethod
    def parse(cls, name: str | Law) -> Law:
        """Look a law up by name; unknown names raise ConfigurationError."""
        return parse_enum(cls, name, "law")


class ControlOutput(NamedTuple):
    """One evaluation of the controller."""

    u: np.ndarray  # (m,) input (torque)
    theta_hat_dot: np.ndarray  # (n, p) adaptation rate
    V: float  # CLF value
    a: float  # Sontag's a
    beta: float  # Sontag's beta = |L_g V|^2
    saturated: bool  # the torque bound scaled u down


class CLFAdaptiveController:
    """Theorem 1 / Proposition 1 for a general :class:`UncertainSystem`.

    Args:
        system: the uncertain system of eq. (3).
        clf: a CLF of the system (9).
        robust: robust-term variant (``worst-case``, ``paper``, ``none``).
        gamma: adaptation gain, scalar or (n, p), positive.
        law: ``prop1`` (default) or ``paper-B``.
        B: the margin matrix of paper-B  # (n, n); required for paper-B.
        torque_bound: per-actuator bound, scalar or (m,); required for paper-B.
    """

    def __init__(
        self,
        system: UncertainSystem,
        clf: CLF,
        *,
        robust: str | RobustTerm = RobustTerm.WORST_CASE,
        gamma: float | np.ndarray = 1.0,
        law: str | Law = Law.PROP1,
        B: np.ndarray | None = None,
        torque_bound: float | np.ndarray | None = None,
    ) -> None:
        self.system = system
        self.clf = clf
        self.robust = RobustTerm.parse(robust)
        self.law = Law.parse(law)
        self.gamma = as_gain(gamma, system.theta.shape)
        self.torque_bound = check_torque_bound(torque_bound, system.n_inputs)
        if self.law is Law.PAPER_B:
            if B is None:
                raise ConfigurationError("law paper-B needs the margin matrix B")
            if self.torque_bound is None:
                raise ConfigurationError(
                    "law paper-B needs an explicit torque bound: its a > 0 on {L_g V = 0} "
                    "commands unbounded torque near that set"
                )
            B = np.asarray(B, dtype=float)
            n = system.n_states
            if B.shape != (n, n):
                raise ShapeError(f"B has shape {B.shape}, expected ({n}, {n})")
        self.B = B

    def terms(self, x: np.ndarray, theta_hat: np.ndarray) -> tuple[float, np.ndarray, float]:
        """(a, L_g V, V) at x for the estimate theta_hat: what the CLF checker samples."""
        sys_ = self.system
        Vx = self.clf.gradient(x)
        a = float(Vx @ sys_.f(x)) + float(Vx @ (theta_hat @ sys_.F(x)))
        a += robust_term(self.robust, Vx @ sys_.e(x), sys_.n(x), sys_.delta_set)
        if self.B is not None:
            a += float(Vx @ (self.B @ x))
        return a, Vx @ sys_.g(x), self.clf.value(x)

    def __call__(self, x: np.ndarray, theta_hat: np.ndarray) -> ControlOutput:
        """u and Thetahat' at state x  # (n,) for the estimate theta_hat  # (n, p)."""
        a, LgV, V = self.terms(x, theta_hat)
        beta = float(LgV @ LgV)
        u, saturated = apply_torque_bound(-sontag_gain(a, beta) * LgV, self.torque_bound)
        rate = theta_gradient_rate(
            self.clf.gradient(x), self.system.F(x), self.system.unknown, self.gamma
        )
        return ControlOutput(u=u, theta_hat_dot=rate, V=V, a=a, beta=beta, saturated=saturated)

    def W(self, x: np.ndarray, theta_hat: np.ndarray, theta_true: np.ndarray) -> float:
        """W of eq. (13) with the gain: V + 1/2 sum (Thetahat - Theta)^2 / Gamma."""
        err = np.where(self.system.unknown, theta_hat - theta_true, 0.0)
        return self.clf.value(x) + 0.5 * float(np.sum(err * err / self.gamma))
