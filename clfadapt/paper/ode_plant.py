"""The paper's example plant, eq. (31), integrated exactly in numpy.

    X1' = X2
    X2' = M^-1 ( -C X2 - J^T f_fric + J^T tau + delta(t, X) X2 ),   |delta_i| <= N_i

The true C and delta are the plant's hidden truth; the controller only sees M, J and X.

With a reference x_d(t) (:class:`~clfadapt.sim.references.Trajectory`) the state is the
error X1 = x - x_d, X2 = xdot - xdot_d, and the plant integrates the true dynamics in it:

    X1' = X2
    X2' = M^-1 ( -C xdot - J^T f_fric(J xdot) + J^T tau + delta(t, X) xdot ) - xdd_d,
    xdot = X2 + xdot_d(t)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.paper.constants import PAPER_J, PAPER_N
from clfadapt.paper.deltas import ConstantDelta, DeltaProfile
from clfadapt.sim.references import Trajectory
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.state import TaskSpaceState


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
        reference: x_d(t) to track; the state is then the error (module docstring). None =
            regulation (the state is X1 = q - q_d, X2 = qdot).
    """

    C: np.ndarray
    delta: DeltaProfile
    M: np.ndarray = field(default_factory=lambda: np.eye(2))
    J: np.ndarray = field(default_factory=lambda: PAPER_J.copy())
    N: np.ndarray = field(default_factory=lambda: PAPER_N.copy())
    friction: FrictionModel | None = None
    reference: Trajectory | None = None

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
        if self.reference is not None:
            return self._rhs_tracking(t, x, tau)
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

    def _rhs_tracking(self, t: float, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """X' in error coordinates: the true dynamics at xdot = X2 + xdot_d(t)."""
        _, _, vdx, vdy, adx, ady = self.reference.full(t)  # type: ignore[union-attr]
        d1, d2 = self.delta(t, x, self.M_inv).tolist()
        _, _, e1, e2 = x.tolist()
        v1, v2 = e1 + vdx, e2 + vdy  # the true velocity
        (c11, c12), (c21, c22) = self._C
        fx = d1 * v1 - c11 * v1 - c12 * v2
        fy = d2 * v2 - c21 * v1 - c22 * v2
        if self.friction is not None:
            tau = tau - self.friction.torque(self.J @ np.array((v1, v2)))
        for (jx, jy), tj in zip(self._J, tau.tolist(), strict=True):
            fx += jx * tj
            fy += jy * tj
        (a11, a12), (a21, a22) = self._Minv
        return np.array((e1, e2, a11 * fx + a12 * fy - adx, a21 * fx + a22 * fy - ady))
