"""The post-fault law (clfadapt.taskspace.fault_tolerant) at the level of the vector field:
Theorem 1's W' <= -sqrt(a^2 + beta^2) by finite differences on the faulty plant, the numpy
reference, the allocation, the bounded formula."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clfadapt.control.bounded import lin_sontag_ball, lin_sontag_gain
from clfadapt.errors import ConfigurationError
from clfadapt.paper.constants import PAPER_C, PAPER_N
from clfadapt.sim.faults import parse_faults
from clfadapt.taskspace.controller import TaskSpaceController
from clfadapt.taskspace.fault_aware import FaultAwareController
from clfadapt.taskspace.fault_tolerant import (
    FaultTolerantController,
    effective_cond,
    reference_law,
)
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.state import TaskSpaceState

J3 = np.array([[0.9, -0.4], [-0.1, 1.0], [-0.8, -0.6]])  # a 3x2 Jacobian (redundant)
M2 = np.array([[1.4, 0.3], [0.3, 0.9]])
FRICTION = FrictionModel(np.array([0.3, 0.2, 0.4]), np.array([0.05, 0.02, 0.1]), v_eps=0.05)

# (effectiveness, stuck) of the post-fault plant: each motor off, stuck, at gain 0.3
HEALTHS = [
    *[(tuple(0.0 if i == j else 1.0 for i in range(3)), (0.0,) * 3) for j in range(3)],
    *[(tuple(0.0 if i == j else 1.0 for i in range(3)),
       tuple(0.7 * (-1) ** j if i == j else 0.0 for i in range(3))) for j in range(3)],
    *[(tuple(0.3 if i == j else 1.0 for i in range(3)), (0.0,) * 3) for j in range(3)],
]


def _box_corners(N: np.ndarray) -> list[np.ndarray]:
    return [np.array([s1 * N[0], s2 * N[1]]) for s1 in (-1, 1) for s2 in (-1, 1)]


def _true_friction(qd: np.ndarray, u: np.ndarray) -> np.ndarray:
    """A true friction inside the model's promise: fc sgn(qd) + b qd, and any value in
    [-fc, fc] (here fc u, |u| <= 1) where the joint is at rest."""
    coulomb = np.where(qd != 0.0, np.sign(qd), u) * FRICTION.coulomb
    return coulomb + FRICTION.viscous * qd


def _W_dot(ctrl: TaskSpaceController, x: np.ndarray, c_hat: np.ndarray, C: np.ndarray,
           d: np.ndarray, eff: np.ndarray, stuck: np.ndarray, u: np.ndarray,
           h: float = 1e-6) -> tuple[float, object]:
    """dW/dt by central differences along the *faulty* plant: the motors deliver
    D tau + s, every joint keeps its (true) friction."""
    st = TaskSpaceState(x[:2], x[2:], M2, J3, np.zeros(2))
    out = ctrl(st, c_hat)
    x2 = x[2:]
    qd = J3 @ x2
    force = J3.T @ (eff * out.tau + stuck) - C @ x2 + d * x2 - J3.T @ _true_friction(qd, u)
    xdot = np.concatenate((x2, np.linalg.solve(M2, force)))

    def W(xx: np.ndarray, cc: np.ndarray) -> float:
        return ctrl.W(float(xx @ ctrl.P @ xx), cc, C)

    cdot = out.c_hat_dot
    return (W(x + h * xdot, c_hat + h * cdot) - W(x - h * xdot, c_hat - h * cdot)) / (2 * h), out


@pytest.mark.parametrize(("eff", "stuck"), HEALTHS)
def test_theorem1_bound_holds_on_the_post_fault_system(
    eff: tuple[float, ...], stuck: tuple[float, ...], rng: np.random.Generator
) -> None:
    """W' <= -sqrt(a^2 + beta^2) for the law told of the fault, every delta in the box and a
    true friction anywhere the model allows (the dead joint's included)."""
    ctrl = FaultTolerantController(gamma=np.array([[2.0, 0.5], [0.5, 1.0]]), friction=FRICTION,
                                   effectiveness=eff, stuck=stuck)
    C = PAPER_C["C1"]
    e, s = np.array(eff), np.array(stuck)
    for _ in range(60):
        x = rng.normal(size=4) * 0.5
        if rng.uniform() < 0.3:
            x[2:] *= 1e-3  # slow joints: the friction mismatch is at its largest
        c_hat = rng.normal(size=(2, 2)) * 4
        u = rng.uniform(-1, 1, 3)
        for d in [*_box_corners(PAPER_N), rng.uniform(-1, 1, 2) * PAPER_N]:
            wdot, out = _W_dot(ctrl, x, c_hat, C, d, e, s, u)
            bound = -math.hypot(out.a, out.beta)
            assert wdot <= bound + 1e-6 * (1 + abs(bound))


def test_the_healthy_law_on_the_faulty_plant_breaks_the_bound(rng: np.random.Generator) -> None:
    """The same check with the law *not* told (motor 1 off): W' exceeds -sqrt(a^2 + beta^2)
    somewhere, so the test above can fail."""
    ctrl = FaultTolerantController(friction=FRICTION)
    e, s = np.array([0.0, 1.0, 1.0]), np.zeros(3)
    gaps = []
    for _ in range(100):
        x = rng.normal(size=4) * 0.5
        c_hat = rng.normal(size=(2, 2))
        wdot, out = _W_dot(ctrl, x, c_hat, PAPER_C["C1"], np.zeros(2), e, s, np.zeros(3))
        gaps.append(wdot + math.hypot(out.a, out.beta))
    assert max(gaps) > 1e-3


def test_without_faults_it_is_the_paper_law_bit_for_bit(rng: np.random.Generator) -> None:
    base = TaskSpaceController(gamma=1e4, friction=FRICTION)
    ft = FaultTolerantController(gamma=1e4, friction=FRICTION)
    for _ in range(200):
        x = rng.normal(size=4) * 0.05
        args = (*x.tolist(), M2.tolist(), J3.tolist(), rng.normal(size=2).tolist(),
                *rng.normal(size=4).tolist())
        assert ft.law_floats(*args) == base.law_floats(*args)


@pytest.mark.parametrize("bound", [None, 0.8])
@pytest.mark.parametrize(("eff", "stuck"), HEALTHS)
def test_float_kernel_matches_the_numpy_reference(
    eff: tuple[float, ...], stuck: tuple[float, ...], bound: float | None,
    rng: np.random.Generator,
) -> None:
    ctrl = FaultTolerantController(friction=FRICTION, effectiveness=eff, stuck=stuck,
                                   bound=bound if bound is None else bound + 1.0)
    for _ in range(40):
        x = rng.normal(size=4) * 0.3
        bias = rng.normal(size=2)
        c_hat = rng.normal(size=(2, 2))
        out = ctrl(TaskSpaceState(x[:2], x[2:], M2, J3, bias), c_hat)
        tau, a, beta = reference_law(ctrl, x, M2, J3, bias, c_hat)
        assert out.a == pytest.approx(a, rel=1e-12, abs=1e-12)
        assert out.beta == pytest.approx(beta, rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(out.tau, tau, rtol=1e-10, atol=1e-10 * np.abs(tau).max())


@pytest.mark.parametrize("j", [0, 1, 2])
def test_allocation_uses_the_healthy_motors_with_least_norm(j: int,
                                                           rng: np.random.Generator) -> None:
    eff = np.ones(3)
    eff[j] = 0.0
    ctrl = FaultTolerantController(friction=FRICTION, effectiveness=eff)
    healthy = [i for i in range(3) if i != j]
    for _ in range(30):
        x = rng.normal(size=4)
        tau = ctrl(TaskSpaceState(x[:2], x[2:], M2, J3, np.zeros(2)), rng.normal(size=(2, 2))).tau
        assert tau[j] == 0.0
        Jh = J3[healthy]  # (2, 2): the task force fixes the healthy torques
        np.testing.assert_allclose(tau[healthy], np.linalg.solve(Jh.T, J3.T @ tau), rtol=1e-10)


def test_a_stuck_torque_is_cancelled_by_the_healthy_motors() -> None:
    """At the origin (L_g V = 0) the command is exactly the least-norm cancellation."""
    stuck = np.array([0.0, 0.0, 0.5])
    ctrl = FaultTolerantController(effectiveness=(1.0, 1.0, 0.0), stuck=stuck)
    tau = ctrl(TaskSpaceState(np.zeros(2), np.zeros(2), M2, J3, np.zeros(2)), np.zeros((2, 2))).tau
    np.testing.assert_allclose(J3.T @ (tau * [1, 1, 0] + stuck), 0.0, atol=1e-14)
    assert tau[2] == 0.0


def test_lin_sontag_formula_is_bounded_and_decreases_V(rng: np.random.Generator) -> None:
    """|tau| < B and a + L_g V tau < 0 wherever a < B |L_g V|; the cancellation-free form
    equals the printed one."""
    B = 0.7
    hits = 0
    for _ in range(2000):
        lgv = (rng.normal(size=3) * 10.0 ** rng.uniform(-3, 2)).tolist()
        nb = math.sqrt(sum(g * g for g in lgv))
        a = rng.uniform(-2, 1.5) * B * nb
        tau, sat = lin_sontag_ball(a, lgv, B)
        assert max(abs(t) for t in tau) <= B
        vdot = a + sum(g * t for g, t in zip(lgv, tau, strict=True))
        if a < B * nb:
            hits += 1
            assert not sat
            assert vdot < 0.0
            for kappa in (None, 1.0, 7.0):  # the printed formula for kappa V, unit ball
                kap = 1.0 / B**2 if kappa is None else kappa
                ab, b = kap * a, kap * B * nb
                p = (ab + math.sqrt(ab * ab + b**4)) / (b * b * (1 + math.sqrt(1 + b * b)))
                assert lin_sontag_gain(a, nb * nb, B, kappa) == pytest.approx(
                    kap * B * B * p, rel=1e-7)
        else:
            assert sat  # outside the set where (8) holds under the bound
    assert hits > 500


def test_effective_cond_and_the_singularity_warning() -> None:
    """Two healthy rows nearly parallel: cond(D J) is large and the controller warns once,
    as an event, without stopping."""
    J = [[1.0, 0.0], [1.0, 0.02], [0.0, 1.0]]
    assert effective_cond(J, [1.0, 1.0, 1.0]) < 3.0
    assert effective_cond(J, [1.0, 1.0, 0.0]) > 50.0
    ctrl = FaultAwareController(dt=1e-3, mode="known", faults=parse_faults(["motor3:off@0.002"]))
    st = TaskSpaceState(np.array([0.01, 0.0]), np.zeros(2), np.eye(2), np.array(J), np.zeros(2))
    for _ in range(6):
        ctrl(st, np.zeros((2, 2)))
    kinds = [(e.kind, e.t) for e in ctrl.events]
    assert kinds == [("told", 0.002), ("cond-warning", 0.002)]


def test_known_mode_is_told_at_the_fault_sample() -> None:
    ctrl = FaultAwareController(dt=1e-3, mode="known",
                                faults=parse_faults(["motor2:gain=0.25@0.0025"]))
    st = TaskSpaceState(np.array([0.01, -0.02]), np.zeros(2), M2, J3, np.zeros(2))
    effs = []
    for _ in range(5):
        ctrl(st, np.zeros((2, 2)))
        effs.append(ctrl.effectiveness)
    assert effs[:3] == [None, None, None]  # t = 0, 1, 2 ms
    assert effs[3] == (1.0, 0.25, 1.0)  # t = 3 ms, the first sample at or after 2.5 ms
    assert [e.t for e in ctrl.events] == [0.003]


def test_paper_b_composes_with_faults() -> None:
    """paper-B is a configuration of the one law too: with a motor off its a is Proposition 1's
    plus the margin V_x B X = 2 X^T P B X (computed here in numpy)."""
    from clfadapt.paper.constants import PAPER_B, PAPER_P

    x = np.array([0.01, -0.02, 0.003, 0.004])
    M = np.array([[1.4, 0.1], [0.1, 1.2]])
    J = np.array([[3.0, 1.0], [-1.0, 2.5], [0.5, -3.0]])
    kw = dict(effectiveness=(0.0, 1.0, 1.0), torque_bound=100.0)
    a_b, _, _ = FaultTolerantController(law="paper-B", **kw).terms(x, M, J)
    a_1, _, _ = FaultTolerantController(**kw).terms(x, M, J)
    assert a_b - a_1 == pytest.approx(2.0 * x @ PAPER_P @ PAPER_B @ x, rel=1e-12)


def test_bad_law_settings_raise() -> None:
    with pytest.raises(ConfigurationError, match="bound must be positive"):
        FaultTolerantController(bound=-1.0)
    with pytest.raises(ConfigurationError, match=r"effectiveness must be in \[0, 1\]"):
        FaultTolerantController(effectiveness=(1.0, 1.5, 1.0))


def test_effective_cond_of_partly_effective_motors_is_numpys() -> None:
    """cond(D J) with fractional d (not just 0/1, where D = D^2) is numpy's 2-norm cond."""
    J = [[1.0, 0.3], [-0.5, 1.2], [0.8, -0.9]]
    for d in ([1.0, 0.5, 0.3], [0.2, 1.0, 0.7]):
        ref = np.linalg.cond(np.diag(d) @ np.array(J))
        assert effective_cond(J, d) == pytest.approx(ref, rel=1e-12)
