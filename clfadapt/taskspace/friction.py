"""One friction model for the active joints: the nominal law, its mismatch bound, the robust
cover, and the coefficients read from a model."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from clfadapt.errors import ConfigurationError, ShapeError


@dataclass(frozen=True)
class FrictionModel:
    """Nominal active-joint friction f_nom = fc tanh(qd / v_eps) + b qd, with qd = J X2.

    The true friction fc sgn(qd) + b qd (stiction in [-fc, fc] at rest) differs from f_nom by
    at most fc (1 - |tanh(qd / v_eps)|) per joint. That mismatch enters through J^T, the input
    channel (it is matched), so the worst-case robust term covers it with
    rho_f = sum_j |(L_g V)_j| fc_j (1 - |tanh(qd_j / v_eps)|), which vanishes where L_g V = 0:
    condition (8) is untouched, and W' <= -sqrt(a^2 + beta^2) holds for the true friction.

    Attributes:
        coulomb: Coulomb friction per active joint [N m]  # (k,)
        viscous: viscous coefficient per active joint [N m s/rad]  # (k,)
        v_eps: velocity scale of the smooth sign [rad/s]; tanh keeps f(x) smooth (Theorem 1).
    """

    coulomb: np.ndarray
    viscous: np.ndarray
    v_eps: float = 1e-3

    def __post_init__(self) -> None:
        c = np.atleast_1d(np.asarray(self.coulomb, dtype=float))
        b = np.atleast_1d(np.asarray(self.viscous, dtype=float))
        if c.shape != b.shape or c.ndim != 1:
            raise ShapeError(f"coulomb has shape {c.shape} but viscous has shape {b.shape}")
        if np.any(c < 0) or np.any(b < 0) or not self.v_eps > 0:
            raise ConfigurationError("friction coefficients must be >= 0 and v_eps > 0")
        object.__setattr__(self, "coulomb", c)
        object.__setattr__(self, "viscous", b)
        object.__setattr__(self, "_coulomb", c.tolist())
        object.__setattr__(self, "_viscous", b.tolist())

    def torque(self, qd: np.ndarray) -> np.ndarray:
        """Friction torque at active-joint velocities qd [rad/s]  # (k,) -> (k,) [N m]."""
        return friction_torque(self.coulomb, self.viscous, qd, self.v_eps)

    def mismatch_bound(self, qd: np.ndarray) -> np.ndarray:
        """Largest |true - nominal| friction per joint: fc (1 - |tanh(qd / v_eps)|)  # (k,)."""
        return self.coulomb * (1.0 - np.abs(np.tanh(qd / self.v_eps)))

    @classmethod
    def from_params(cls, params: FrictionParams, v_eps: float = 1e-2) -> FrictionModel | None:
        """The nominal model of friction read from a model; None where it has none."""
        if not (np.any(params.coulomb > 0) or np.any(params.viscous > 0)):
            return None
        return cls(params.coulomb, params.viscous, v_eps)


class FrictionParams(NamedTuple):
    """Nominal friction of the active joints (or tendons), read from the model.

    The exposed friction law, per active coordinate with velocity ``qa = J xdot``::

        f_fric = coulomb * sign(qa) + viscous * qa          # (k,) [N m] or [N]
        F_fric = J^T f_fric                                 # (2,) task-space force [N]

    and the plant is ``M xdd = J^T tau - bias - F_fric + ...``. MuJoCo's dry friction is soft
    (a regularised constraint): below the break-away force it creeps instead of sticking.
    """

    coulomb: np.ndarray  # (k,) frictionloss [N m] (hinges) or [N] (tendons)
    viscous: np.ndarray  # (k,) damping [N m s/rad] (hinges) or [N s/m] (tendons)


def friction_torque(coulomb: np.ndarray, viscous: np.ndarray, qd: np.ndarray,
                    v_eps: float) -> np.ndarray:
    """``coulomb sgn(qd) + viscous qd``  # (k,) [N m], with ``sgn = tanh(. / v_eps)`` for
    ``v_eps > 0`` (the smooth nominal law) and ``sign`` for ``v_eps == 0`` (the ideal one)."""
    s = np.sign(qd) if v_eps <= 0.0 else np.tanh(qd / v_eps)
    return coulomb * s + viscous * qd
