"""The controller of Theorem 1 / Proposition 1, at the level of the vector field."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clfadapt.control.clf import QuadraticCLF
from clfadapt.control.controller import CLFAdaptiveController
from clfadapt.control.robust import RobustTerm, robust_term, worst_case_delta
from clfadapt.control.system import DeltaSet
from clfadapt.errors import ConfigurationError, NotPositiveDefiniteError
from clfadapt.paper.constants import PAPER_B, PAPER_C, PAPER_J, PAPER_N, PAPER_P
from clfadapt.paper.uncertain_system import paper_uncertain_system
from clfadapt.taskspace.controller import TaskSpaceController
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.state import TaskSpaceState

J3 = np.array([[0.9, -0.4], [-0.1, 1.0], [-0.8, -0.6]])  # a 3x2 Jacobian (redundant)
M2 = np.array([[1.4, 0.3], [0.3, 0.9]])


def _box_corners(N: np.ndarray) -> list[np.ndarray]:
    return [np.array([s1 * N[0], s2 * N[1]]) for s1 in (-1, 1) for s2 in (-1, 1)]


@pytest.mark.parametrize("robust", ["worst-case", "paper", "none"])
def test_general_and_task_space_controllers_agree(robust: str, rng: np.random.Generator) -> None:
    C = PAPER_C["C2"]
    sys_ = paper_uncertain_system(C)
    gen = CLFAdaptiveController(sys_, QuadraticCLF(PAPER_P), robust=robust, gamma=1.0)
    ts = TaskSpaceController(robust=robust)
    for _ in range(50):
        x = rng.normal(size=4) * 3
        c_hat = rng.normal(size=(2, 2)) * 5
        theta_hat = np.zeros((4, 4))
        theta_hat[2:, 2:] = -c_hat  # Theta = -M^-1 C with M = I
        g = gen(x, theta_hat)
        t = ts(TaskSpaceState(x[:2], x[2:], np.eye(2), PAPER_J, np.zeros(2)), c_hat)
        assert t.a == pytest.approx(g.a, rel=1e-12, abs=1e-12)
        assert t.beta == pytest.approx(g.beta, rel=1e-12)
        assert t.V == pytest.approx(g.V, rel=1e-12)
        np.testing.assert_allclose(t.tau, g.u, rtol=1e-11, atol=1e-12)
        # Thetahat_22' = +Gamma (V_x^T F^T)_22 and Chat' = -Gamma M^-1 v2 X2^T
        np.testing.assert_allclose(t.c_hat_dot, -g.theta_hat_dot[2:, 2:], rtol=1e-12)
        assert np.all(g.theta_hat_dot[~sys_.unknown] == 0.0)


def _closed_loop_W_dot(
    ctrl: TaskSpaceController, x: np.ndarray, c_hat: np.ndarray, C: np.ndarray,
    d: np.ndarray, M: np.ndarray, J: np.ndarray, h: float = 1e-6,
) -> tuple[float, float]:
    """dW/dt along the true closed loop, by central finite differences of W."""
    st = TaskSpaceState(x[:2], x[2:], M, J, np.zeros(2))
    out = ctrl(st, c_hat)
    x2 = x[2:]
    xdot = np.concatenate((x2, np.linalg.solve(M, J.T @ out.tau - C @ x2 + d * x2)))
    cdot = out.c_hat_dot

    def W(xx: np.ndarray, cc: np.ndarray) -> float:
        return ctrl.W(float(xx @ ctrl.P @ xx), cc, C)

    wdot = (W(x + h * xdot, c_hat + h * cdot) - W(x - h * xdot, c_hat - h * cdot)) / (2 * h)
    return wdot, -math.hypot(out.a, out.beta)


@pytest.mark.parametrize(("M", "J"), [(np.eye(2), PAPER_J), (M2, J3)])
def test_theorem1_bound_on_W_dot_for_every_admissible_delta(
    M: np.ndarray, J: np.ndarray, rng: np.random.Generator
) -> None:
    """W' <= -sqrt(a^2 + beta^2) for the worst-case robust term, all delta in the box."""
    ctrl = TaskSpaceController(gamma=np.array([[2.0, 0.5], [0.5, 1.0]]))
    C = PAPER_C["C1"]
    for _ in range(200):
        x = rng.normal(size=4) * 2
        c_hat = rng.normal(size=(2, 2)) * 4
        for d in [*_box_corners(PAPER_N), rng.uniform(-1, 1, 2) * PAPER_N]:
            wdot, bound = _closed_loop_W_dot(ctrl, x, c_hat, C, d, M, J)
            assert wdot <= bound + 1e-6 * (1 + abs(bound))


def test_paper_robust_term_violates_property_7(rng: np.random.Generator) -> None:
    """The notes' counter-example: L_e V delta <= L_e V n(x) fails for delta = -N.

    (That W then rises along a trajectory is pinned in test_paper_ode.py.)
    """
    gaps = []
    for _ in range(200):
        x = rng.normal(size=4)
        LeV = 2 * (PAPER_P[2:] @ x)  # M = I
        nx = PAPER_N * x[2:]
        lhs = float(LeV @ (-PAPER_N * x[2:]))  # L_e V delta with delta = -N
        gaps.append(lhs - robust_term(RobustTerm.PAPER, LeV, nx, DeltaSet.BOX))
        assert lhs <= robust_term(RobustTerm.WORST_CASE, LeV, nx, DeltaSet.BOX) + 1e-12
    assert max(gaps) > 0.0  # (7) fails at some states ...
    assert min(gaps) < 0.0  # ... and holds at others: the sign of s^T N X2 decides


def test_worst_case_term_is_the_supremum(rng: np.random.Generator) -> None:
    for _ in range(200):
        LeV = rng.normal(size=3)
        nx = rng.normal(size=3)
        for kind in (DeltaSet.BOX, DeltaSet.BALL):
            rho = robust_term(RobustTerm.WORST_CASE, LeV, nx, kind)
            d_star = worst_case_delta(LeV, nx, kind)
            assert float(LeV @ d_star) == pytest.approx(rho, rel=1e-12, abs=1e-15)
            for _ in range(10):
                if kind is DeltaSet.BOX:
                    d = rng.uniform(-1, 1, 3) * np.abs(nx)
                else:
                    d = rng.normal(size=3)
                    d *= np.linalg.norm(nx) * rng.uniform() / np.linalg.norm(d)
                assert float(LeV @ d) <= rho + 1e-12


def test_redundant_tau_is_the_minimum_norm_torque(rng: np.random.Generator) -> None:
    """tau is along J w, so it is the least-norm tau with the same task force J^T tau."""
    ctrl = TaskSpaceController()
    for _ in range(50):
        x = rng.normal(size=4)
        st = TaskSpaceState(x[:2], x[2:], M2, J3, np.zeros(2))
        tau = ctrl(st, rng.normal(size=(2, 2))).tau
        force = J3.T @ tau
        tau_min = np.linalg.lstsq(J3.T, force, rcond=None)[0]  # min-norm solution
        np.testing.assert_allclose(tau, tau_min, rtol=1e-9, atol=1e-12)
        # and tau is parallel to (L_g V)^T = J M^-1 v2
        lgv = J3 @ np.linalg.solve(M2, 2 * (PAPER_P[2:] @ x))
        assert abs(np.linalg.norm(np.cross(np.append(tau, 0)[:3], lgv))) < 1e-9 * (
            1 + np.linalg.norm(tau) * np.linalg.norm(lgv)
        )


def test_torque_bound_scales_uniformly_and_records_saturation() -> None:
    ctrl = TaskSpaceController(torque_bound=0.5)
    st = TaskSpaceState(np.array([5.0, -2.0]), np.zeros(2), np.eye(2), PAPER_J, np.zeros(2))
    free = TaskSpaceController()(st, np.zeros((2, 2))).tau
    out = ctrl(st, np.zeros((2, 2)))
    assert out.saturated
    assert np.max(np.abs(out.tau)) == pytest.approx(0.5)
    np.testing.assert_allclose(out.tau / np.linalg.norm(out.tau), free / np.linalg.norm(free))
    small = ctrl(st._replace(x1=np.array([0.01, 0.0])), np.zeros((2, 2)))
    assert not small.saturated


def test_paper_B_margin_is_10_X_squared(rng: np.random.Generator) -> None:
    """V_x B X = 2 X^T P B X = 10 |X|^2 since P B = 5 I (notes, item 3)."""
    np.testing.assert_allclose(PAPER_P @ PAPER_B, 5 * np.eye(4))
    b = TaskSpaceController(law="paper-B", torque_bound=1e9)
    p = TaskSpaceController()
    for _ in range(20):
        x = rng.normal(size=4)
        st = TaskSpaceState(x[:2], x[2:], np.eye(2), PAPER_J, np.zeros(2))
        assert b(st, np.zeros((2, 2))).a - p(st, np.zeros((2, 2))).a == pytest.approx(
            10 * float(x @ x), rel=1e-12
        )


def test_bad_configurations_raise() -> None:
    with pytest.raises(ConfigurationError, match="paper-B needs an explicit torque bound"):
        TaskSpaceController(law="paper-B")
    with pytest.raises(ConfigurationError, match="unknown law 'foo'"):
        TaskSpaceController(law="foo")
    with pytest.raises(ConfigurationError, match="unknown robust term 'bar'"):
        TaskSpaceController(robust="bar")
    with pytest.raises(NotPositiveDefiniteError, match="P is not positive definite"):
        TaskSpaceController(P=-np.eye(4))
    with pytest.raises(NotPositiveDefiniteError, match="Gamma"):
        TaskSpaceController(gamma=-1.0)
    with pytest.raises(ConfigurationError, match="torque bound must be positive"):
        TaskSpaceController(torque_bound=0.0)
    sys_ = paper_uncertain_system(PAPER_C["C1"])
    with pytest.raises(ConfigurationError, match="needs the margin matrix B"):
        CLFAdaptiveController(sys_, QuadraticCLF(PAPER_P), law="paper-B", torque_bound=1.0)
    with pytest.raises(ConfigurationError, match="Gamma must be positive"):
        CLFAdaptiveController(sys_, QuadraticCLF(PAPER_P), gamma=0.0)


def test_friction_compensation_enters_L_f_V() -> None:
    fr = FrictionModel(coulomb=np.array([0.1, 0.2]), viscous=np.array([0.05, 0.0]))
    x = np.array([0.3, -0.2, 0.4, 0.1])
    st = TaskSpaceState(x[:2], x[2:], np.eye(2), PAPER_J, np.zeros(2))
    a0 = TaskSpaceController(robust="none")(st, np.zeros((2, 2))).a
    a1 = TaskSpaceController(robust="none", friction=fr)(st, np.zeros((2, 2))).a
    w = 2 * (PAPER_P[2:] @ x)
    assert a1 - a0 == pytest.approx(float(w @ (-PAPER_J.T @ fr.torque(PAPER_J @ x[2:]))))


# -- independent references (issue 13): each of these fails for a one-line bug that the
#    comparisons of the code with itself let through -----------------------------------------
def _w(x: np.ndarray, M: np.ndarray) -> np.ndarray:
    """w = M^-1 v2 = (L_e V)^T for V = X^T P X, in numpy."""
    return np.linalg.solve(M, 2.0 * (PAPER_P[2:] @ x))


@pytest.mark.parametrize("coulomb", [0.0, 0.15])
def test_theorem1_bound_with_a_bias_and_true_friction(
    coulomb: float, rng: np.random.Generator
) -> None:
    """W' <= -sqrt(a^2 + beta^2) on a plant that has a Coriolis bias, M != I, a 3x2 J, every
    corner of the delta box and (second case) the true Coulomb friction fc sgn(qd) + b qd,
    which the law knows only through its smooth nominal model. W' is the central difference
    of W along the true vector field (exact for a quadratic V up to round-off).

    Catches: the bias dropped from the law (``fx, fy = 0.0, 0.0``), its sign, the friction
    compensation or its robust cover rho_f dropped, w = M v2 instead of M^-1 v2."""
    fc = np.array([coulomb, 0.5 * coulomb, coulomb])
    b = np.array([0.02, 0.0, 0.05])
    fr = FrictionModel(fc, b, 0.05)
    ctrl = TaskSpaceController(gamma=np.array([[2.0, 0.5], [0.5, 1.0]]), friction=fr)
    C = PAPER_C["C1"]
    worst = -np.inf
    for _ in range(150):
        x = rng.normal(size=4)
        c_hat = rng.normal(size=(2, 2)) * 3
        bias = rng.normal(size=2) * 3
        st = TaskSpaceState(x[:2], x[2:], M2, J3, bias)
        out = ctrl(st, c_hat)
        qd = J3 @ x[2:]
        f_true = fc * np.sign(qd) + b * qd
        for d in _box_corners(PAPER_N):
            acc = np.linalg.solve(M2, J3.T @ (out.tau - f_true) - bias - C @ x[2:]
                                  + d * x[2:])
            xdot = np.concatenate((x[2:], acc))
            h = 1e-6

            def W(xx: np.ndarray, cc: np.ndarray) -> float:
                return ctrl.W(float(xx @ PAPER_P @ xx), cc, C)

            wdot = (W(x + h * xdot, c_hat + h * out.c_hat_dot)
                    - W(x - h * xdot, c_hat - h * out.c_hat_dot)) / (2 * h)
            bound = -math.hypot(out.a, out.beta)
            assert wdot <= bound + 1e-6 * (1 + abs(bound))
            worst = max(worst, wdot - bound)
    assert worst > -0.5  # the worst corner comes close: the bound is tight, not vacuous


def test_a_moves_by_minus_w_dot_bias(rng: np.random.Generator) -> None:
    """a(bias) - a(0) = -w . bias with w = M^-1 v2 computed in numpy (L_f V has -M^-1 bias in
    X2'); tau and beta do not depend on the bias except through p_s(a, beta)."""
    for robust in ("worst-case", "paper", "none"):
        ctrl = TaskSpaceController(robust=robust)
        for _ in range(50):
            x = rng.normal(size=4)
            bias = rng.normal(size=2) * 2
            c_hat = rng.normal(size=(2, 2))
            st0 = TaskSpaceState(x[:2], x[2:], M2, J3, np.zeros(2))
            a0 = ctrl(st0, c_hat).a
            out = ctrl(st0._replace(bias=bias), c_hat)
            assert out.a - a0 == pytest.approx(-float(_w(x, M2) @ bias), rel=1e-9, abs=1e-12)
            assert out.beta == pytest.approx(float(np.sum((J3 @ _w(x, M2)) ** 2)), rel=1e-12)


def test_w_is_M_inverse_v2_with_M_not_identity(rng: np.random.Generator) -> None:
    """w = M^-1 v2 (numpy) enters L_g V = J w (so beta = |J w|^2), Chat' = -Gamma w X2^T, and
    L_{Chat} V = -w . (Chat X2): a(Chat) - a(0) with robust = none."""
    G = np.array([[1.5, -0.2], [-0.2, 0.7]])
    ctrl = TaskSpaceController(gamma=G, robust="none")
    for _ in range(50):
        x = rng.normal(size=4)
        A = rng.normal(size=(2, 2))
        M = A @ A.T + 0.3 * np.eye(2)
        w = _w(x, M)
        st = TaskSpaceState(x[:2], x[2:], M, J3, np.zeros(2))
        c_hat = rng.normal(size=(2, 2))
        out = ctrl(st, c_hat)
        assert out.beta == pytest.approx(float(np.sum((J3 @ w) ** 2)), rel=1e-10)
        np.testing.assert_allclose(out.c_hat_dot, -np.outer(G @ w, x[2:]), rtol=1e-10,
                                   atol=1e-13)
        a0 = ctrl(st, np.zeros((2, 2))).a
        assert out.a - a0 == pytest.approx(-float(w @ (c_hat @ x[2:])), rel=1e-9, abs=1e-12)
        # L_f V = v1 . X2 when bias = 0: a(0) with robust none
        v1 = 2.0 * (PAPER_P[:2] @ x)
        assert a0 == pytest.approx(float(v1 @ x[2:]), rel=1e-12, abs=1e-12)
        # tau = -p_s J w with Sontag's p_s (eq. (11) as printed, fine for a >= 0)
        beta = float(np.sum((J3 @ w) ** 2))
        p = (out.a + math.sqrt(out.a**2 + beta**2)) / beta
        if out.a >= 0:
            np.testing.assert_allclose(out.tau, -p * (J3 @ w), rtol=1e-9)


def test_the_adversary_attains_the_worst_case_robust_term(rng: np.random.Generator) -> None:
    """AdversarialDelta's d gives L_e V delta = w . (d X2) equal to the worst-case rho at the
    same state (and the paper term for d = +N is w . (N X2)). With M != I; rho read off the
    controller as a(worst-case) - a(none)."""
    from clfadapt.paper.deltas import AdversarialDelta

    adv = AdversarialDelta(PAPER_N)
    worst = TaskSpaceController(robust="worst-case")
    none = TaskSpaceController(robust="none")
    paper = TaskSpaceController(robust="paper")
    signs = set()
    for _ in range(200):
        x = rng.normal(size=4)
        A = rng.normal(size=(2, 2))
        M = A @ A.T + 0.3 * np.eye(2)
        st = TaskSpaceState(x[:2], x[2:], M, J3, np.zeros(2))
        c_hat = rng.normal(size=(2, 2))
        rho = worst(st, c_hat).a - none(st, c_hat).a
        w = _w(x, M)
        d = adv(0.0, x, np.linalg.inv(M))
        assert np.all(np.abs(d) == PAPER_N)
        signs.add(tuple(np.sign(d)))
        assert float(w @ (d * x[2:])) == pytest.approx(rho, rel=1e-9, abs=1e-12)
        assert rho == pytest.approx(float(np.abs(w) @ (PAPER_N * np.abs(x[2:]))), rel=1e-9)
        assert paper(st, c_hat).a - none(st, c_hat).a == pytest.approx(
            float(w @ (PAPER_N * x[2:])), rel=1e-9, abs=1e-12)
    assert len(signs) == 4  # every corner of the box was the worst somewhere
