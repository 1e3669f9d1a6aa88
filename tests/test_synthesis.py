"""Proposition 2 synthesis and the CLF-condition checker."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.control.synthesis import check_clf_conditions, lyapunov_solve, synthesize_prop2
from clfadapt.errors import ShapeError, SynthesisError
from clfadapt.paper.constants import PAPER_B, PAPER_J, PAPER_P
from clfadapt.taskspace.controller import TaskSpaceController


def test_lyapunov_sign_convention_reproduces_the_papers_P() -> None:
    """(-B)^T P + P (-B) = -Q with Q = 10 I gives P = [[2I, I], [I, 3I]] (section 4)."""
    P = lyapunov_solve(-PAPER_B, 10 * np.eye(4))
    np.testing.assert_allclose(P, PAPER_P, atol=1e-12)
    A = np.array([[-1.0, 2.0], [0.0, -3.0]])
    Q = np.array([[2.0, 0.5], [0.5, 1.0]])
    P = lyapunov_solve(A, Q)
    np.testing.assert_allclose(A.T @ P + P @ A, -Q, atol=1e-12)


def test_prop2_synthesis_gives_a_clf() -> None:
    A = np.zeros((4, 4))
    A[:2, :2] = [[-1.0, 0.5], [0.0, -2.0]]  # A1* Hurwitz
    A[:2, 2:] = np.eye(2)
    res = synthesize_prop2(A, 2, np.eye(2), PAPER_J)
    np.testing.assert_allclose(A[:2, :2].T @ res.P + res.P @ A[:2, :2], -np.eye(2), atol=1e-12)
    np.testing.assert_allclose(res.P_star[2:, 2:], np.eye(2))
    assert np.all(np.linalg.eigvalsh(res.P_star) > 0)


def test_prop2_rejects_the_papers_example_where_A1_star_is_zero() -> None:
    """In eq. (31), A1* = 0 (X1' = X2): Proposition 2 does not apply (notes, item 3)."""
    A = np.zeros((4, 4))
    A[:2, 2:] = np.eye(2)
    with pytest.raises(SynthesisError, match="A1\\* is not Hurwitz"):
        synthesize_prop2(A, 2, np.eye(2), PAPER_J)


def test_prop2_failed_checks_name_the_condition() -> None:
    A = -np.eye(4)
    with pytest.raises(SynthesisError, match="det g~ = 0"):
        synthesize_prop2(A, 2, np.eye(2), np.array([[1.0, 2.0], [2.0, 4.0]]))
    with pytest.raises(SynthesisError, match="Q is not positive definite"):
        synthesize_prop2(A, 2, -np.eye(2), PAPER_J)
    with pytest.raises(ShapeError, match="g~ has shape"):
        synthesize_prop2(A, 2, np.eye(2), np.eye(3))


def _terms(ctrl: TaskSpaceController, c_hat: np.ndarray | None = None):
    return lambda x: ctrl.terms(x, np.eye(2), PAPER_J, c_hat)


def test_checker_prop1_satisfies_condition_8_with_sigma_two_thirds() -> None:
    """On s = X1 + 3 X2 = 0: a = -(10/9)|X1|^2 and V = (5/3)|X1|^2, so sigma = 2/3."""
    rng = np.random.default_rng(3)
    for c_hat in (None, rng.normal(size=(2, 2)) * 10):
        rep = check_clf_conditions(_terms(TaskSpaceController(), c_hat), 4, n_samples=300)
        assert rep.satisfied
        assert rep.n_samples == 300
        assert rep.worst_a < 0
        assert rep.sigma_max == pytest.approx(2.0 / 3.0, rel=1e-6)
        x = rep.worst_state
        np.testing.assert_allclose(x[:2] + 3 * x[2:], 0.0, atol=1e-9)


def test_checker_paper_B_violates_condition_8() -> None:
    """paper-B adds V_x B X = 10|X|^2: on s = 0 it makes a = +10 |X1|^2 > 0."""
    ctrl = TaskSpaceController(law="paper-B", torque_bound=1e9)
    rep = check_clf_conditions(_terms(ctrl), 4, n_samples=300)
    assert not rep.satisfied
    x = rep.worst_state
    assert rep.worst_a == pytest.approx(10 * float(x[:2] @ x[:2]), rel=1e-6)
    assert rep.sigma_max < 0
