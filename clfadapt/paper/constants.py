"""The section-4 example's constants (eq. (30)-(33)): P, B, N, J, the two cases of C, x0."""

from __future__ import annotations

import numpy as np

PAPER_P = np.kron(np.array([[2.0, 1.0], [1.0, 3.0]]), np.eye(2))  # (4, 4), the paper's P
PAPER_B = np.kron(np.array([[3.0, -1.0], [-1.0, 2.0]]), np.eye(2))  # (4, 4), the paper's B
PAPER_N = np.array([0.5, 1.0])  # (2,) bounds N_1, N_2 on delta
PAPER_J = np.array([[0.5, 0.2], [0.3, 0.5]])  # (2, 2)
PAPER_C = {
    "C1": np.array([[1.0, 2.0], [3.0, 4.0]]),
    "C2": np.array([[5.0, 10.0], [15.0, 20.0]]),
}
PAPER_X0 = np.array([5.0, -2.0, 0.0, 0.0])  # (4,) initial state of the paper's simulations


