"""The general form (clfadapt.control) by hand on a small system (issue 19): the uncertain
system's right-hand side term by term, the general controller's a with each robust term and the
paper-B margin, and W with a gain other than 1."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.control.clf import QuadraticCLF
from clfadapt.control.controller import CLFAdaptiveController
from clfadapt.control.system import DeltaSet, UncertainSystem

P = np.array([[2.0, 0.5], [0.5, 1.0]])
B = np.array([[0.3, -0.2], [0.1, 0.4]])


def _system(delta_set: DeltaSet = DeltaSet.BOX) -> UncertainSystem:
    """x' = (x2, -x1^3) + Theta (x1, x2 x1) + diag(1, 2) delta + (0, 1)^T u, |delta_i| <= |x_i|."""
    return UncertainSystem(
        f=lambda x: np.array([x[1], -x[0] ** 3]),
        F=lambda x: np.array([x[0], x[1] * x[0]]),
        g=lambda x: np.array([[0.0], [1.0]]),
        e=lambda x: np.diag([1.0, 2.0]),
        n=lambda x: np.array([0.5 * x[0], 0.25 * x[1]]),
        theta=np.array([[0.0, 0.0], [1.5, -0.7]]),
        unknown=np.array([[False, False], [True, True]]),
        n_states=2, n_inputs=1, delta_set=delta_set)


def test_the_right_hand_side_by_hand() -> None:
    s = _system()
    x, u, d = np.array([0.4, -0.6]), np.array([0.8]), np.array([0.1, -0.3])
    th = np.array([[0.2, 0.0], [-1.0, 2.0]])
    f = np.array([-0.6, -0.064])
    F = np.array([0.4, -0.24])
    np.testing.assert_allclose(s.rhs(x, u, d), f + s.theta @ F + [0.1, -0.6] + [0.0, 0.8],
                               rtol=1e-15)
    np.testing.assert_allclose(s.rhs(x, u, d, th), f + th @ F + [0.1, -0.6] + [0.0, 0.8],
                               rtol=1e-15)


@pytest.mark.parametrize("robust", ["worst-case", "paper", "none"])
def test_the_general_a_by_hand(robust: str) -> None:
    s = _system()
    x = np.array([0.4, -0.6])
    th = np.array([[0.0, 0.0], [-1.0, 2.0]])
    Vx = 2.0 * P @ x
    LeV = Vx @ np.diag([1.0, 2.0])
    nx = np.array([0.2, -0.15])
    rho = {"worst-case": np.abs(LeV) @ np.abs(nx), "paper": LeV @ nx, "none": 0.0}[robust]
    a0 = Vx @ np.array([-0.6, -0.064]) + Vx @ (th @ np.array([0.4, -0.24])) + rho
    ctrl = CLFAdaptiveController(s, QuadraticCLF(P), robust=robust)
    a, lgv, V = ctrl.terms(x, th)
    assert a == pytest.approx(a0, rel=1e-13)
    np.testing.assert_allclose(lgv, [Vx[1]], rtol=1e-15)
    assert V == pytest.approx(x @ P @ x, rel=1e-15)
    pb = CLFAdaptiveController(s, QuadraticCLF(P), robust=robust, law="paper-B", B=B,
                               torque_bound=10.0)
    assert pb.terms(x, th)[0] == pytest.approx(a0 + Vx @ B @ x, rel=1e-13)


def test_W_by_hand_with_a_gain() -> None:
    s = _system()
    ctrl = CLFAdaptiveController(s, QuadraticCLF(P), gamma=4.0)
    x = np.array([0.4, -0.6])
    th_hat = np.array([[9.0, 9.0], [1.0, 0.5]])  # the known row's entries do not count
    th = np.array([[0.0, 0.0], [1.5, -0.7]])
    W = x @ P @ x + 0.5 * ((1.0 - 1.5) ** 2 + (0.5 + 0.7) ** 2) / 4.0
    assert ctrl.W(x, th_hat, th) == pytest.approx(W, rel=1e-14)
    out = ctrl(x, th_hat)
    Vx = 2.0 * P @ x
    np.testing.assert_allclose(out.theta_hat_dot, [[0.0, 0.0], 4.0 * Vx[1] * np.array(
        [0.4, -0.24])], rtol=1e-14)
