"""The laws pinned against plain-numpy references (issue 19): the bounded law's rounding
margin, the tracking law term by term with each robust term and paper-B, the projection guard
when the rate points back into the ball, and the boundary layer's smooth term and bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clfadapt.control.bounded import lin_sontag_ball, lin_sontag_gain
from clfadapt.paper.constants import PAPER_B, PAPER_P
from clfadapt.taskspace.boundary_layer import KAPPA, violation_bound
from clfadapt.taskspace.controller import TaskSpaceController
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.guard import AdaptGuard
from clfadapt.taskspace.state import TaskSpaceState
from clfadapt.taskspace.tracking import TrackingController

J3 = np.array([[0.9, -0.4], [-0.1, 1.0], [-0.8, -0.6]])
M2 = np.array([[1.4, 0.3], [0.3, 0.9]])
FR = FrictionModel(np.array([0.3, 0.2, 0.4]), np.array([0.1, 0.0, 0.2]), v_eps=0.05)
SMALL = settings(max_examples=40, deadline=None, derandomize=True)
vec = st.floats(-0.2, 0.2)


# -- Lin-Sontag in the ball: the rounding margin -----------------------------------------------
def test_the_saturated_ball_torque_stays_inside_after_rounding() -> None:
    """Scaled onto the ball, |tau| <= B and every |tau_j| <= B for every draw, and it lands
    on the ball within the margin (1e-12 relative), not inside it."""
    rng = np.random.default_rng(5)
    for _ in range(1500):
        k = int(rng.integers(2, 4))
        lgv = (rng.normal(size=k) * 10.0 ** rng.uniform(-3, 3)).tolist()
        B = float(10.0 ** rng.uniform(-2, 1))
        a = float(B * np.linalg.norm(lgv) * (1.0 + rng.uniform(0.0, 5.0)))  # outside the set
        tau, sat = lin_sontag_ball(a, lgv, B)
        n = math.sqrt(sum(t * t for t in tau))
        assert sat
        assert n <= B and max(abs(t) for t in tau) <= B
        assert n >= B * (1.0 - 1e-11)
        # the direction is -L_g V
        assert np.dot(tau, lgv) < 0.0
        np.testing.assert_allclose(np.array(tau) / n, -np.array(lgv) / np.linalg.norm(lgv),
                                   rtol=1e-9)


@given(st.floats(-10.0, 10.0), st.floats(1e-3, 10.0), st.floats(0.05, 5.0))
@SMALL
def test_lin_sontag_gain_is_the_closed_form(a: float, beta: float, B: float) -> None:
    """kappa = 1 / B^2: p = (a + sqrt(a^2 + beta^2)) / (beta (1 + sqrt(1 + beta / B^2))),
    evaluated in 60-digit decimal arithmetic (the printed form cancels for a < 0)."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = 60
        A, b, BB = Decimal(a), Decimal(beta), Decimal(B)
        p = (A + (A * A + b * b).sqrt()) / (b * (1 + (1 + b / (BB * BB)).sqrt()))
    assert lin_sontag_gain(a, beta, B) == pytest.approx(float(p), rel=1e-12, abs=1e-300)


# -- the tracking law, in numpy ------------------------------------------------------------------
def _sontag(a: float, beta: float) -> float:
    return 0.0 if beta <= 0.0 else (a + math.sqrt(a * a + beta * beta)) / beta


def _track_reference(ctrl: TrackingController, X: np.ndarray, vd: np.ndarray, ad: np.ndarray,
                     M: np.ndarray, J: np.ndarray, bias: np.ndarray, chat: np.ndarray,
                     robust: str, paper_b: bool, fr: FrictionModel | None,
                     bound: float | None) -> tuple[np.ndarray, np.ndarray, float, float, float]:
    """(T2)-(T5) of the tracking module's docstring: tau, Chat', V, a, beta."""
    P = ctrl.P
    Vx = 2.0 * P @ X
    w = np.linalg.solve(M, Vx[2:])
    xdot = X[2:] + vd
    qd = J @ xdot
    F = M @ ad + bias + chat @ xdot
    if fr is not None:
        F = F + J.T @ fr.torque(qd)
    tau_ff = J @ np.linalg.solve(J.T @ J, F)
    g = J @ w
    beta = float(g @ g)
    a = float(Vx[:2] @ X[2:])
    if robust == "worst-case":
        a += float(ctrl.N @ np.abs(w * xdot))
        if fr is not None:
            a += float(np.abs(g) @ fr.mismatch_bound(qd))
    elif robust == "paper":
        a += float(w @ (ctrl.N * xdot))
    if paper_b:
        a += float(2.0 * X @ P @ PAPER_B @ X)
    tau = tau_ff - _sontag(a, beta) * g
    if bound is not None:
        r = np.max(np.abs(tau)) / bound
        if r > 1.0:
            tau = tau / r
    cdot = -np.outer(ctrl.gamma_matrix @ w, xdot)
    return tau, cdot, float(X @ P @ X), a, beta


CASES = [(robust, law, fr) for robust in ("worst-case", "paper", "none")
         for law in ("prop1", "paper-B") for fr in (None, FR)]


@pytest.mark.parametrize(("robust", "law", "fr"), CASES)
@given(x=st.lists(vec, min_size=4, max_size=4), vd=st.lists(vec, min_size=2, max_size=2),
       ad=st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2))
@settings(max_examples=12, deadline=None, derandomize=True)
def test_the_tracking_law_term_by_term(robust: str, law: str, fr: FrictionModel | None,
                                       x: list[float], vd: list[float], ad: list[float]
                                       ) -> None:
    bound = 50.0 if law == "paper-B" else None
    gamma = np.array([[3.0, 0.5], [0.5, 2.0]])
    ctrl = TrackingController(gamma=gamma, law=law, robust=robust, torque_bound=bound,
                              friction=fr, N=np.array([0.4, 0.9]))
    X, vd_, ad_ = np.array(x), np.array(vd), np.array(ad)
    bias = np.array([0.3, -0.1])
    chat = np.array([[1.0, -2.0], [0.5, 3.0]])
    out = ctrl(TaskSpaceState(X[:2], X[2:], M2, J3, bias), chat, tuple(vd), tuple(ad))
    tau, cdot, V, a, beta = _track_reference(ctrl, X, vd_, ad_, M2, J3, bias, chat, robust,
                                             law == "paper-B", fr, bound)
    scale = 1.0 + abs(a) + beta
    assert out.a == pytest.approx(a, rel=1e-10, abs=1e-12 * scale)
    assert out.beta == pytest.approx(beta, rel=1e-10, abs=1e-15)
    assert out.V == pytest.approx(V, rel=1e-12, abs=1e-18)
    np.testing.assert_allclose(out.tau, tau, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(out.c_hat_dot, cdot, rtol=1e-10, atol=1e-14)


def test_the_paper_B_margin_is_nonzero_where_it_is_tested() -> None:
    """The paper-B term 2 X^T P B X is not small at the states above (else the test could
    not see it dropped or halved)."""
    X = np.array([0.1, -0.15, 0.12, 0.05])
    assert abs(2.0 * X @ PAPER_P @ PAPER_B @ X) > 1e-3


# -- the projection guard ------------------------------------------------------------------------
G2 = np.array([[2.0, 0.3], [0.3, 1.0]])


@given(st.lists(st.floats(-1.0, 1.0), min_size=8, max_size=8), st.floats(1.001, 1.5))
@SMALL
def test_projection_leaves_a_rate_that_points_back_into_the_ball(v: list[float],
                                                                 out: float) -> None:
    """On or outside the ball with <Chat, R> <= 0 the rate is untouched; leaving, the rate is
    R - Gamma Chat <Chat, R> / <Chat, Gamma Chat>, tangent: <Chat, R'> = 0."""
    B = 5.0
    C = np.array(v[:4]).reshape(2, 2)
    if np.linalg.norm(C) < 1e-3:
        return
    C = C * (out * B / np.linalg.norm(C))
    R = np.array(v[4:]).reshape(2, 2)
    g = AdaptGuard("projection", gamma=G2, bound=B)
    cr = float(np.sum(C * R))
    args = (0.0, 0.0, 0.0, 0.0, *C.reshape(-1), *R.reshape(-1))
    got = np.array(g.rates(*args)).reshape(2, 2)
    if cr <= 0.0:
        np.testing.assert_array_equal(got, R)
    else:
        Q = G2 @ C
        np.testing.assert_allclose(got, R - Q * cr / float(np.sum(C * Q)), atol=1e-12)
        assert abs(float(np.sum(C * got))) <= 1e-12
    # inward from outside: the rate is kept; inside the ball any rate is kept
    inward = -C
    got = np.array(g.rates(0.0, 0.0, 0.0, 0.0, *C.reshape(-1), *inward.reshape(-1)))
    np.testing.assert_array_equal(got, inward.reshape(-1))
    inner = C * (0.5 / out)
    got = np.array(g.rates(0.0, 0.0, 0.0, 0.0, *inner.reshape(-1), *R.reshape(-1)))
    np.testing.assert_array_equal(got, R.reshape(-1))


def test_projection_with_a_step_lands_on_the_ball_and_keeps_an_inward_step() -> None:
    B, h = 5.0, 0.01
    C = np.array([[3.0, 0.0], [0.0, 4.0]])  # on the sphere
    g = AdaptGuard("projection", gamma=G2, bound=B, dt=h)
    inward = np.array([[-1.0, 0.5], [0.2, -2.0]])  # <C, R> < 0 and the step stays inside
    assert np.linalg.norm(C + h * inward) < B
    got = np.array(g.rates(0, 0, 0, 0, *C.reshape(-1), *inward.reshape(-1))).reshape(2, 2)
    np.testing.assert_array_equal(got, inward)
    tangent = np.array([[4.0, 1.0], [-1.0, -3.0]]) * 30.0  # <C, R> = 0: the step leaves
    assert abs(np.sum(C * tangent)) < 1e-12
    got = np.array(g.rates(0, 0, 0, 0, *C.reshape(-1), *tangent.reshape(-1))).reshape(2, 2)
    step = C + h * got
    assert np.linalg.norm(step) == pytest.approx(B, rel=1e-12)
    np.testing.assert_allclose(step, B * (C + h * tangent) / np.linalg.norm(C + h * tangent),
                               rtol=1e-12)


# -- the boundary layer --------------------------------------------------------------------------
def test_kappa_is_the_maximum_of_u_times_1_minus_tanh() -> None:
    u = np.linspace(0.0, 3.0, 300001)
    assert np.max(u * (1.0 - np.tanh(u))) == pytest.approx(KAPPA, rel=1e-9)


def test_the_violation_bound_by_hand() -> None:
    """M = diag(2, 4), J = I2 plus a row (1, 1): rows of J M^-1 = (0.5, 0), (0, 0.25),
    (0.5, 0.25); at rest m_j = 1: eps_b = kappa 2 eps (fc1 0.5 + fc2 0.25 + fc3 |(.5, .25)|);
    moving, each term times 1 - |tanh(qd_j / v_eps)|."""
    fr = FrictionModel(np.array([0.1, 0.2, 0.3]), np.zeros(3), v_eps=0.01)
    eps = 0.003
    ctrl = TaskSpaceController(friction=fr, boundary_layer=eps)
    M = np.diag([2.0, 4.0])
    J = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    rows = [0.5, 0.25, math.hypot(0.5, 0.25)]
    at_rest = KAPPA * 2 * eps * (0.1 * rows[0] + 0.2 * rows[1] + 0.3 * rows[2])
    assert violation_bound(ctrl, M, J, np.zeros(2)) == pytest.approx(at_rest, rel=1e-14)
    x2 = np.array([0.004, -0.001])
    m = [1 - abs(math.tanh(q / 0.01)) for q in (0.004, -0.001, 0.003)]
    terms = zip((0.1, 0.2, 0.3), m, rows, strict=True)
    moving = KAPPA * 2 * eps * sum(f * mm * r for f, mm, r in terms)
    assert violation_bound(ctrl, M, J, x2) == pytest.approx(moving, rel=1e-14)
    assert violation_bound(TaskSpaceController(friction=fr), M, J, x2) == 0.0


@given(st.lists(vec, min_size=4, max_size=4))
@settings(max_examples=25, deadline=None, derandomize=True)
def test_the_smooth_robust_term_in_a(x: list[float]) -> None:
    """a with the layer = a without friction cover + sum_j fc_j m_j g_j tanh(g_j / eps_j),
    eps_j = 2 eps |row_j(J M^-1)| (numpy), and it undercuts the exact term by at most eps_b."""
    eps = 0.002
    X = np.array(x)
    layer = TaskSpaceController(friction=FR, boundary_layer=eps)
    exact = TaskSpaceController(friction=FR)
    st_ = TaskSpaceState(X[:2], X[2:], M2, J3, np.zeros(2))
    a_l = layer(st_, np.zeros((2, 2))).a
    a_e = exact(st_, np.zeros((2, 2))).a
    w = np.linalg.solve(M2, 2.0 * (PAPER_P @ X)[2:])
    g = J3 @ w
    mis = FR.mismatch_bound(J3 @ X[2:])
    e = 2.0 * eps * np.linalg.norm(J3 @ np.linalg.inv(M2), axis=1)
    exact_term = float(np.abs(g) @ mis)
    smooth = float(np.sum(mis * g * np.tanh(g / e)))
    assert a_l - a_e == pytest.approx(smooth - exact_term, rel=1e-9, abs=1e-14)
    assert 0.0 <= exact_term - smooth <= violation_bound(layer, M2, J3, X[2:]) + 1e-15


def test_the_ideal_friction_law_is_the_sign_by_hand() -> None:
    """v_eps = 0: fc sign(qd) + b qd, 0 Coulomb at rest; v_eps > 0: fc tanh(qd / v_eps)."""
    from clfadapt.taskspace.friction import friction_torque

    fc, b = np.array([0.3, 0.2, 0.4]), np.array([0.1, 0.0, 0.2])
    qd = np.array([0.0, 1.5, -2.0])
    np.testing.assert_array_equal(friction_torque(fc, b, qd, 0.0), [0.0, 0.2, -0.8])
    np.testing.assert_allclose(friction_torque(fc, b, qd, 0.5),
                               [0.0, 0.2 * math.tanh(3.0), -0.4 * math.tanh(4.0) - 0.4])
    np.testing.assert_allclose(FR.mismatch_bound(np.array([0.0, 0.05, -0.1])),
                               [0.3, 0.2 * (1 - math.tanh(1.0)), 0.4 * (1 - math.tanh(2.0))])
