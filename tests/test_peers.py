"""Peer controllers (clfadapt.taskspace.baselines): the interface, and what each one's
analysis claims."""

from __future__ import annotations

import math

import numpy as np
import pytest
from independent import numpy_law
from scipy.linalg import solve_continuous_lyapunov

from clfadapt.control.synthesis import check_clf_conditions
from clfadapt.paper.constants import PAPER_C, PAPER_J, PAPER_N, PAPER_P, PAPER_X0
from clfadapt.run.scenarios import Scenario, run_ode
from clfadapt.taskspace.baselines import (
    PEERS,
    REF10_LAMBDAS_LYAP_Q10,
    REF10_P,
    ComputedTorque,
    PDFriction,
    Ref10,
    SlotineLi,
    make_peer,
    min_norm_torque,
    ref10_torque_floor,
)
from clfadapt.taskspace.controller import TaskSpaceOutput
from clfadapt.taskspace.state import TaskSpaceState

J3 = np.array([[0.9, -0.4], [-0.1, 1.0], [-0.8, -0.6]])  # a 3x2 Jacobian (redundant)
M2 = np.array([[1.4, 0.3], [0.3, 0.9]])
C1, C2 = PAPER_C["C1"], PAPER_C["C2"]
I2 = np.eye(2)


def _state(x: np.ndarray, M: np.ndarray = I2, J: np.ndarray = PAPER_J,
           bias: np.ndarray | None = None) -> TaskSpaceState:
    return TaskSpaceState(x[:2], x[2:], M, J, np.zeros(2) if bias is None else bias)


def _xdot(st: TaskSpaceState, tau: np.ndarray, C: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The ode plant of eq. (31) (no friction)."""
    x2 = st.x2
    acc = np.linalg.solve(st.M, st.J.T @ tau - st.bias - C @ x2 + d * x2)
    return np.concatenate((x2, acc))


def _W_dot(ctrl, x: np.ndarray, c_hat: np.ndarray, C: np.ndarray, d: np.ndarray,
           M: np.ndarray, J: np.ndarray, h: float = 1e-6) -> float:
    """dW/dt along the true closed loop by central differences of the controller's own W."""
    out = ctrl(_state(x, M, J), c_hat)
    xd = _xdot(_state(x, M, J), out.tau, C, d)

    def W(xx: np.ndarray, cc: np.ndarray) -> float:
        return ctrl.W(ctrl(_state(xx, M, J), cc).V, cc, C)

    return (W(x + h * xd, c_hat + h * out.c_hat_dot)
            - W(x - h * xd, c_hat - h * out.c_hat_dot)) / (2 * h)


# -- the interface -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", PEERS)
@pytest.mark.parametrize(("M", "J"), [(np.eye(2), PAPER_J), (M2, J3)])
def test_one_interface(name: str, M: np.ndarray, J: np.ndarray, rng: np.random.Generator) -> None:
    """Every peer takes a TaskSpaceState and returns a TaskSpaceOutput, with the values its
    definition gives: V (by the peer's own P or s), the Sontag relation |tau| = (a + hypot(a,
    beta)) / sqrt(beta) where unsaturated (CLF peers), the task force J^T tau (force laws),
    W = V + 1/2 |Chat - C|^2 (Gamma = I), and for prop1 / paper-B the whole output against
    the law written out in numpy (tests/independent.py)."""
    ctrl = make_peer(name, None, c_true=C1)
    assert hasattr(ctrl, "torque_bound")
    if name not in ("paper-B", "ref10"):
        assert ctrl.torque_bound is None
    else:
        assert ctrl.torque_bound == 50.0
    sontag = name in ("prop1", "paper-B", "ref10", "ref10-raw")
    for _ in range(5):
        x = rng.normal(size=4)
        bias = rng.normal(size=2)
        c_hat = rng.normal(size=(2, 2))
        st = _state(x, M, J, bias)
        out = ctrl(st, c_hat)
        assert isinstance(out, TaskSpaceOutput)
        assert out.tau.shape == (J.shape[0],) and np.all(np.isfinite(out.tau))
        assert out.c_hat_dot.shape == (2, 2)
        assert isinstance(out.saturated, bool)
        x1, x2 = x[:2], x[2:]
        if name in ("prop1", "paper-B"):
            ref = numpy_law(ctrl, st, c_hat)
            np.testing.assert_allclose(out.tau, ref.tau, rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(out.c_hat_dot, ref.c_hat_dot, rtol=1e-10, atol=1e-12)
            assert (out.a, out.beta) == pytest.approx((ref.a, ref.beta), rel=1e-10, abs=1e-12)
        if sontag:
            P = REF10_P if name.startswith("ref10") else PAPER_P
            assert out.V == pytest.approx(float(x @ P @ x), rel=1e-12)
            norm = np.linalg.norm(out.tau)
            free = (out.a + math.hypot(out.a, out.beta)) / math.sqrt(out.beta)
            if out.saturated:
                assert np.max(np.abs(out.tau)) == pytest.approx(50.0) and norm < free
            else:
                assert norm == pytest.approx(free, rel=1e-9)
        elif name.startswith("slotine-li"):
            s = x2 + x1  # Lambda = I
            assert out.V == pytest.approx(0.5 * float(s @ M @ s), rel=1e-12)
            r = -x1 if name == "slotine-li" else x2
            F = M @ (-x2) + bias + c_hat @ r - s
            np.testing.assert_allclose(J.T @ out.tau, F, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(out.c_hat_dot, -np.outer(s, r), rtol=1e-12)
        elif name == "computed-torque":
            F = M @ (-x1 - 2 * x2) + bias + C1 @ x2
            np.testing.assert_allclose(J.T @ out.tau, F, rtol=1e-9, atol=1e-12)
            A = np.block([[np.zeros((2, 2)), I2], [-I2, -2 * I2]])
            P = solve_continuous_lyapunov(A.T, -np.eye(4))
            assert out.V == pytest.approx(float(x @ P @ x), rel=1e-10)
        else:  # pd
            np.testing.assert_allclose(J.T @ out.tau, -x1 - 2 * x2 + bias, rtol=1e-9,
                                       atol=1e-12)
        if name not in ("pd", "computed-torque"):
            E = c_hat - C1
            assert ctrl.W(out.V, c_hat, C1) == pytest.approx(out.V + 0.5 * float(np.sum(E * E)),
                                                            rel=1e-12)
        if name not in ("prop1", "paper-B", "ref10", "ref10-raw", "slotine-li",
                        "slotine-li-x2"):
            assert np.all(out.c_hat_dot == 0)
    has_W = name not in ("pd",)
    assert hasattr(ctrl, "W") == has_W
    if name == "pd":
        assert math.isnan(out.V) and math.isnan(out.a) and math.isnan(out.beta)
        assert np.all(out.c_hat_dot == 0)


def test_min_norm_allocation(rng: np.random.Generator) -> None:
    for J in (PAPER_J, J3):
        for _ in range(20):
            F = rng.normal(size=2)
            tau = np.array(min_norm_torque(J.tolist(), *F))
            np.testing.assert_allclose(J.T @ tau, F, atol=1e-12)
            np.testing.assert_allclose(tau, np.linalg.lstsq(J.T, F, rcond=None)[0], atol=1e-12)


@pytest.mark.parametrize("name", ["pd", "computed-torque", "slotine-li"])
def test_force_laws_give_their_force_with_the_least_torque(
    name: str, rng: np.random.Generator
) -> None:
    """With a 3x2 J, J^T tau is the commanded task force and tau is its min-norm solution."""
    ctrl = make_peer(name, 0.8, c_true=C1)
    for _ in range(20):
        x = rng.normal(size=4)
        bias = rng.normal(size=2)
        c_hat = rng.normal(size=(2, 2))
        st = _state(x, M2, J3, bias)
        tau = ctrl(st, c_hat).tau
        x1, x2 = x[:2], x[2:]
        w = 0.8
        if name == "pd":
            F = -w * w * x1 - 2 * w * x2 + bias
        elif name == "computed-torque":
            F = M2 @ (-w * w * x1 - 2 * w * x2) + bias + C1 @ x2
        else:
            qr = -w * x1
            F = M2 @ (-w * x2) + bias + c_hat @ qr - w * (x2 + w * x1)
        np.testing.assert_allclose(J3.T @ tau, F, rtol=1e-10, atol=1e-12)
        tau_min = np.linalg.lstsq(J3.T, F, rcond=None)[0]
        np.testing.assert_allclose(tau, tau_min, rtol=1e-9, atol=1e-12)


# -- Slotine-Li ----------------------------------------------------------------------------------
@pytest.mark.parametrize("regressor", ["qr", "x2"])
@pytest.mark.parametrize(("M", "J"), [(np.eye(2), PAPER_J), (M2, J3)])
def test_slotine_li_V_dot_is_minus_s_K_s(
    regressor: str, M: np.ndarray, J: np.ndarray, rng: np.random.Generator
) -> None:
    """V_SL' = -s^T (K_D + C) s (qr) or -s^T K_D s (x2): the cross term cancels exactly, so
    with K_D = I > -sym(C1) (min eigenvalue -0.41) V_SL' <= 0 at every state (delta = 0)."""
    ctrl = SlotineLi(lam=np.array([[1.2, 0.1], [0.0, 0.8]]), kd=1.0,
                     gamma=np.array([[2.0, 0.3], [0.3, 0.5]]), regressor=regressor)
    L = np.array([[1.2, 0.1], [0.0, 0.8]])
    for _ in range(100):
        x = rng.normal(size=4) * 2
        c_hat = rng.normal(size=(2, 2)) * 3
        wdot = _W_dot(ctrl, x, c_hat, C1, np.zeros(2), M, J)
        s = x[2:] + L @ x[:2]
        expected = -s @ (np.eye(2) + (C1 if regressor == "qr" else 0)) @ s
        assert wdot == pytest.approx(expected, rel=1e-5, abs=1e-7)
        assert wdot <= 1e-7


def test_slotine_li_qr_needs_K_D_above_minus_sym_C() -> None:
    """The documented limitation: with C2 (sym(C2) has eigenvalue -2.07) and K_D = I the
    Slotine-Li form's V_SL rises where s is along that eigenvector."""
    ctrl = SlotineLi(lam=1.0, kd=1.0)
    evals, evecs = np.linalg.eigh(0.5 * (C2 + C2.T))
    s = evecs[:, 0]
    x = np.concatenate((np.zeros(2), s))  # X1 = 0, so s = X2
    wdot = _W_dot(ctrl, x, C2.copy(), C2, np.zeros(2), np.eye(2), PAPER_J)
    assert evals[0] < -2.0
    assert wdot == pytest.approx(-(1.0 + evals[0]), rel=1e-6)
    assert wdot > 0
    x2 = SlotineLi(lam=1.0, kd=1.0, regressor="x2")
    assert _W_dot(x2, x, C2.copy(), C2, np.zeros(2), np.eye(2), PAPER_J) < 0


def test_slotine_li_converges_on_C1() -> None:
    res = run_ode(Scenario(case="C1", dt=2e-3), controller=SlotineLi(lam=1.0, kd=1.0))
    m = res.metrics()
    assert res.completed
    assert m.settle_2pct_s < 10.0 and m.final_norm < 1e-2
    assert m.max_w_rise <= 1e-6 * res.W[0]


# -- computed torque and PD ----------------------------------------------------------------------
def test_computed_torque_follows_the_closed_form() -> None:
    """X1(t) = (x0 + omega x0 t) exp(-omega t) per axis from rest, for any C (it is known)."""
    w = 0.9
    ctrl = ComputedTorque(c_true=C2, kp=w * w, kd=2 * w)
    res = run_ode(Scenario(case="C2", duration=8.0), controller=ctrl)
    t = res.t[:, None]
    x1 = PAPER_X0[:2] * (1 + w * t) * np.exp(-w * t)
    v = -PAPER_X0[:2] * w * w * t * np.exp(-w * t)
    np.testing.assert_allclose(res.x[:, :2], x1, atol=1e-9)
    np.testing.assert_allclose(res.x[:, 2:], v, atol=1e-9)
    assert res.metrics().max_w_rise <= 1e-12


def test_pd_converges_on_C1_and_its_linear_rate() -> None:
    """PD on the ode plant is linear: X' = [[0, I], [-Kp, -(Kd I + C)]] X. It converges on C1,
    at the slowest eigenvalue's rate."""
    w = 1.0
    res = run_ode(Scenario(case="C1", dt=2e-3, duration=40.0), controller=PDFriction(w * w, 2 * w))
    assert res.completed and res.metrics().final_norm < 2e-3 * np.linalg.norm(PAPER_X0)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-w * w * np.eye(2), -(2 * w * np.eye(2) + C1)]])
    rate = -np.max(np.linalg.eigvals(A).real)
    norm = np.linalg.norm(res.x, axis=1)
    late = res.t > 20
    measured = -np.polyfit(res.t[late], np.log(norm[late]), 1)[0]
    assert measured == pytest.approx(rate, rel=0.05)


def test_pd_cannot_stabilise_C2_with_small_damping() -> None:
    """det(Kd I + C2) < 0 for Kd < 1.86: one anti-damped direction, whatever Kp."""
    ctrl = PDFriction(0.74, 1.72)
    res = run_ode(Scenario(case="C2", dt=2e-3, duration=30.0), controller=ctrl)
    assert np.linalg.det(1.72 * np.eye(2) + C2) < 0
    assert res.metrics().final_norm > np.linalg.norm(PAPER_X0)


# -- the controller of reference [10] ------------------------------------------------------------
def test_ref10_default_reading_satisfies_assumption_1(rng: np.random.Generator) -> None:
    """(5): V_x f_s <= -sigma V for every admissible delta, sampled; (8) holds strictly with
    a = -0.5 V on {L_g V = 0}; with Lambda1 = 0 only with a = 0; the Q = 10 I reconstruction
    satisfies (5) but violates (8)."""
    ctrl = Ref10()
    cond = ctrl.conditions()
    assert cond["sigma_5"] > 0.45 and cond["schur_a8"] < 0
    for _ in range(300):
        x = rng.normal(size=4)
        d = rng.uniform(-1, 1, 2) * PAPER_N
        xs = ctrl.f_s_matrix(d) @ x
        assert 2 * x @ ctrl.P @ xs <= -cond["sigma_5"] * (x @ ctrl.P @ x) + 1e-12
    chk = check_clf_conditions(lambda x: ctrl.terms(x, np.eye(2), PAPER_J), 4, n_samples=60)
    assert chk.n_samples > 30 and chk.satisfied
    assert chk.sigma_max == pytest.approx(0.5, rel=1e-6)  # sigma_8 = -2 Lambda1
    edge = Ref10(lambdas=(0.0, 1.0, 3.0))
    assert edge.conditions()["sigma_5"] > 0 and edge.conditions()["schur_a8"] == 0
    chk = check_clf_conditions(lambda x: edge.terms(x, np.eye(2), PAPER_J), 4, n_samples=60)
    assert chk.n_samples > 30 and abs(chk.worst_a) < 1e-9 and not chk.satisfied
    q10 = Ref10(lambdas=REF10_LAMBDAS_LYAP_Q10)
    A = q10.f_s_matrix(np.zeros(2))
    np.testing.assert_allclose(A.T @ q10.P + q10.P @ A, -10 * np.eye(4), atol=1e-12)
    assert q10.conditions()["sigma_5"] > 0 and q10.conditions()["schur_a8"] > 0
    chk = check_clf_conditions(lambda x: q10.terms(x, np.eye(2), PAPER_J), 4, n_samples=60)
    assert not chk.satisfied and chk.worst_a > 0


@pytest.mark.parametrize(("M", "J"), [(np.eye(2), PAPER_J), (np.eye(2), J3)])
def test_ref10_W_non_increasing_for_every_admissible_delta(
    M: np.ndarray, J: np.ndarray, rng: np.random.Generator
) -> None:
    ctrl = Ref10(gamma=np.array([[1.5, 0.2], [0.2, 0.7]]))
    corners = [np.array([s1, s2]) * PAPER_N for s1 in (-1, 1) for s2 in (-1, 1)]
    for _ in range(100):
        x = rng.normal(size=4) * 2
        c_hat = rng.normal(size=(2, 2)) * 4
        out = ctrl(_state(x, M, J), c_hat)
        for d in [*corners, rng.uniform(-1, 1, 2) * PAPER_N]:
            wdot = _W_dot(ctrl, x, c_hat, C1, d, M, J)
            assert wdot <= -math.hypot(out.a, out.beta) + 1e-6 * (1 + abs(out.a) + out.beta)


def test_ref10_torque_stays_bounded_near_LgV_zero_only_without_the_Q10_reading(
    rng: np.random.Generator,
) -> None:
    """As s' = 5 X1 + 3 X2 -> 0, |tau| / |X| goes to 0 for the default (Lambda1 < 0), stays
    bounded for Lambda1 = 0 and grows like 1/|s'| for the Q = 10 I reading (Lambda1 = 5/3 I)."""
    c_hat = rng.normal(size=(2, 2))
    x1 = np.array([1.0, -0.5])
    x2_on = -5.0 / 3.0 * x1
    ratios: dict[str, list[float]] = {"default": [], "edge": [], "q10": []}
    ctrls = {"default": Ref10(), "edge": Ref10(lambdas=(0.0, 1.0, 3.0)),
             "q10": Ref10(lambdas=REF10_LAMBDAS_LYAP_Q10)}
    for eps in (1e-2, 1e-4, 1e-6):
        x = np.concatenate((x1, x2_on + eps * np.array([0.3, 1.0])))
        for key, ctrl in ctrls.items():
            ratios[key].append(np.linalg.norm(ctrl(_state(x), c_hat).tau) / np.linalg.norm(x))
    assert ratios["default"][-1] < 1e-3  # strict (8): p_s -> 0 on the set
    assert max(ratios["edge"]) < 50 and ratios["edge"][-1] < 2 * ratios["edge"][0]
    assert ratios["q10"][-1] > 1e3 * ratios["q10"][0]


def test_ref10_converges_on_C1_and_no_scale_of_P_meets_prop1s_peak() -> None:
    res = run_ode(Scenario(case="C1", dt=2e-3, duration=10.0), controller=Ref10())
    m = res.metrics()
    assert res.completed and m.settle_2pct_s < 4.0 and m.final_norm < 1e-5
    assert m.max_w_rise <= 1e-9 * res.W[0]
    floor = ref10_torque_floor(PAPER_X0, PAPER_J)
    prop1_peak = 14.385  # prop1 on the C1 seed (compare_controllers.py measures it)
    assert floor > 1.05 * prop1_peak
    st = _state(PAPER_X0)
    for k in (1e-4, 1e-2, 1.0, 10.0):
        tau0 = Ref10(P=k * Ref10().P, gamma=1 / k)(st, np.zeros((2, 2))).tau
        assert np.linalg.norm(tau0) >= floor * (1 - 1e-9)
