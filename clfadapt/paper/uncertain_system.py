"""The example of eq. (31) in the general form of eq. (3), for the reference controller."""

from __future__ import annotations

import numpy as np

from clfadapt.control.system import DeltaSet, UncertainSystem
from clfadapt.paper.constants import PAPER_J, PAPER_N


def paper_uncertain_system(
    C: np.ndarray,
    M: np.ndarray | None = None,
    J: np.ndarray | None = None,
    N: np.ndarray | None = None,
) -> UncertainSystem:
    """The example of eq. (31) in the general form of eq. (3), for constant M and J.

    f = (X2; 0), F = X, Theta = [[0, 0], [0, -M^-1 C]] with the lower-right block unknown,
    g = (0; M^-1 J^T), e = (0; M^-1), n(X) = N X2 on the box of eq. (17).
    """
    M = np.eye(2) if M is None else np.asarray(M, dtype=float)
    J = PAPER_J if J is None else np.asarray(J, dtype=float)
    Nv = PAPER_N if N is None else np.asarray(N, dtype=float)
    Minv = np.linalg.inv(M)
    theta = np.zeros((4, 4))
    theta[2:, 2:] = -Minv @ np.asarray(C, dtype=float)
    unknown = np.zeros((4, 4), dtype=bool)
    unknown[2:, 2:] = True
    g = np.vstack((np.zeros((2, J.shape[0])), Minv @ J.T))
    e = np.vstack((np.zeros((2, 2)), Minv))
    return UncertainSystem(
        f=lambda x: np.concatenate((x[2:], np.zeros(2))),
        F=lambda x: x,
        g=lambda x: g,
        e=lambda x: e,
        n=lambda x: Nv * x[2:],
        theta=theta,
        unknown=unknown,
        n_states=4,
        n_inputs=J.shape[0],
        delta_set=DeltaSet.BOX,
    )
