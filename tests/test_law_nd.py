"""The m-axis law (:mod:`clfadapt.taskspace.law_nd`) against the 2-D float kernel and against
Theorem 1's inequality, on random inputs."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError, NotPositiveDefiniteError, ShapeError
from clfadapt.paper.constants import PAPER_P
from clfadapt.taskspace.law import TaskSpaceLaw
from clfadapt.taskspace.law_nd import TaskSpaceLawND, paper_P
from clfadapt.taskspace.state import TaskSpaceState


def _spd(rng: np.random.Generator, m: int) -> np.ndarray:
    A = rng.normal(size=(m, m))
    return A @ A.T + m * np.eye(m)


def _case(rng: np.random.Generator, m: int, k: int) -> dict:
    return {"X1": rng.normal(size=m) * 0.05, "X2": rng.normal(size=m) * 0.1,
            "xdot_d": rng.normal(size=m) * 0.1, "xdd_d": rng.normal(size=m),
            "M": _spd(rng, m), "J": rng.normal(size=(k, m)) * 3.0,
            "bias": rng.normal(size=m), "c_hat": rng.normal(size=(m, m))}


@pytest.mark.parametrize("ff", [False, True])
@pytest.mark.parametrize("robust", ["worst-case", "paper", "none"])
@pytest.mark.parametrize("health", ["healthy", "dead", "stuck"])
@pytest.mark.parametrize("bound", [None, 2.0])
def test_equals_the_2d_kernel(ff: bool, robust: str, health: str, bound: float | None) -> None:
    rng = np.random.default_rng(hash((ff, robust, health, bound)) % 2**32)
    for _ in range(20):
        c = _case(rng, 2, 3)
        if not ff:
            c["xdot_d"] = np.zeros(2)
            c["xdd_d"] = np.zeros(2)
        eff = None if health == "healthy" else np.array([1.0, 0.0, 0.7])
        stuck = np.array([0.0, 0.3, 0.0]) if health == "stuck" else None
        tb = np.array([3.0, 2.0, 4.0])
        ref = TaskSpaceLaw(gamma=np.array([[2.0, 0.3], [0.3, 1.0]]), robust=robust,
                           feedforward=ff, effectiveness=eff, stuck=stuck, bound=bound,
                           torque_bound=tb)
        nd = TaskSpaceLawND(m=2, P=PAPER_P, gamma=np.array([[2.0, 0.3], [0.3, 1.0]]),
                            robust=robust, feedforward=ff, effectiveness=eff, stuck=stuck,
                            bound=bound, torque_bound=tb)
        st = TaskSpaceState(c["X1"], c["X2"], c["M"], c["J"], c["bias"])
        o1 = ref(st, c["c_hat"], c["xdot_d"], c["xdd_d"])
        o2 = nd(c["X1"], c["X2"], c["xdot_d"], c["xdd_d"], c["M"], c["J"], c["bias"],
                c["c_hat"])
        # the same formulas in another order of operations: rounding only
        np.testing.assert_allclose(o2.tau, o1.tau, rtol=1e-10, atol=1e-11)
        np.testing.assert_allclose(o2.c_hat_dot, o1.c_hat_dot, rtol=1e-10, atol=1e-13)
        for name in ("V", "a", "beta"):
            assert getattr(o2, name) == pytest.approx(getattr(o1, name), rel=1e-10, abs=1e-13)
        assert o2.saturated == o1.saturated


@pytest.mark.parametrize("ff", [False, True])
@pytest.mark.parametrize("m", [2, 3])
def test_theorem1_along_the_true_plant(ff: bool, m: int) -> None:
    """W' = V_x f + tr(Ctilde^T Gamma^-1 Chat') <= -sqrt(a^2 + beta^2) for the plant
    M xdd = J^T tau - bias - C xdot + delta xdot + F^T tau_f with |delta_i| <= N_i and
    |tau_f,i| <= fl_i, the worst case of both drawn at random."""
    rng = np.random.default_rng(7 + m + 10 * ff)
    P = paper_P(m) * 0.7
    for _ in range(200):
        c = _case(rng, m, 7)
        if not ff:
            c["xdot_d"] = np.zeros(m)
            c["xdd_d"] = np.zeros(m)
        C = rng.normal(size=(m, m))
        Fm = rng.normal(size=(7, m))
        fl = np.abs(rng.normal(size=7)) * 0.1
        law = TaskSpaceLawND(m=m, P=P, gamma=_spd(rng, m), feedforward=ff)
        o = law(c["X1"], c["X2"], c["xdot_d"], c["xdd_d"], c["M"], c["J"], c["bias"],
                c["c_hat"], friction=(Fm, fl))
        N = law.N
        delta = rng.uniform(-1, 1, size=m) * N
        tau_f = rng.uniform(-1, 1, size=7) * fl
        xdot = c["X2"] + c["xdot_d"]
        force = (c["J"].T @ o.tau - c["bias"] - C @ xdot + delta * xdot + Fm.T @ tau_f)
        xdd = np.linalg.solve(c["M"], force)
        X = np.concatenate((c["X1"], c["X2"]))
        Xd = np.concatenate((c["X2"], xdd - c["xdd_d"]))
        Vd = 2.0 * X @ P @ Xd
        Ct = c["c_hat"] - C
        Wd = Vd + float(np.sum(Ct * (law.gamma_inv @ o.c_hat_dot)))
        assert Wd <= -np.hypot(o.a, o.beta) + 1e-9 * (1 + abs(Vd))


def test_three_axes_stuck_and_dead_motor_are_cancelled() -> None:
    """The feedforward over the healthy motors gives exactly F_ff (J^T D tau_ff = F_ff)."""
    rng = np.random.default_rng(3)
    c = _case(rng, 3, 7)
    eff = np.ones(7)
    eff[2] = 0.0
    stuck = np.zeros(7)
    stuck[4] = 0.4
    eff[4] = 0.0
    law = TaskSpaceLawND(m=3, scale=1e-9, effectiveness=eff, stuck=stuck, robust="none")
    X0 = np.zeros(3)
    o = law(X0, X0, c["xdot_d"], c["xdd_d"], c["M"], c["J"], c["bias"], c["c_hat"])
    F = c["M"] @ c["xdd_d"] + c["bias"] + c["c_hat"] @ c["xdot_d"]
    delivered = c["J"].T @ (eff * o.tau + stuck)
    np.testing.assert_allclose(delivered, F, rtol=1e-11, atol=1e-11)
    assert o.tau[2] == 0.0


def test_refusals() -> None:
    with pytest.raises(ConfigurationError, match="2 or 3 task axes"):
        TaskSpaceLawND(m=4)
    with pytest.raises(ShapeError, match=r"expected \(6, 6\)"):
        TaskSpaceLawND(m=3, P=np.eye(4))
    with pytest.raises(NotPositiveDefiniteError):
        TaskSpaceLawND(m=2, P=-np.eye(4))
    with pytest.raises(ConfigurationError, match="CLF scale"):
        TaskSpaceLawND(m=3, scale=0.0)
    with pytest.raises(ConfigurationError, match="N must be 3"):
        TaskSpaceLawND(m=3, N=np.array([1.0, 1.0]))


def test_time_scaled_P_is_the_papers_P_of_omega_X1() -> None:
    """X^T P_omega X = (omega X1, X2)^T P0 (omega X1, X2) for any X (its definition)."""
    rng = np.random.default_rng(4)
    for m in (2, 3):
        P0 = paper_P(m)
        for w in (0.3, 2.0, 27.0):
            X1, X2 = rng.normal(size=m), rng.normal(size=m)
            Y = np.concatenate((w * X1, X2))
            X = np.concatenate((X1, X2))
            assert X @ paper_P(m, w) @ X == pytest.approx(Y @ P0 @ Y, rel=1e-12)
    with pytest.raises(ConfigurationError, match="omega must be positive"):
        paper_P(3, 0.0)


@pytest.mark.parametrize("m", [2, 3])
def test_anti_windup_holds_chat_exactly_where_a_motor_is_asked_too_much(m: int) -> None:
    """Stage 8: Chat' = 0 on an input whose command asks some |tau_j| > B_j, the law's own
    Chat' (bit for bit) elsewhere; on 2-D inputs the decision is the planar law's."""
    rng = np.random.default_rng(23 + m)
    base = np.array([1.0, np.inf, 1.2, 0.9])[: m + 1]
    held = kept = 0
    for i in range(60):
        c = _case(rng, m, m + 1)
        args = (c["X1"], c["X2"], c["xdot_d"], c["xdd_d"], c["M"], c["J"], c["bias"],
                c["c_hat"])
        gamma = _spd(rng, m)
        o0 = TaskSpaceLawND(m=m, gamma=gamma)(*args)
        limit = base * float(np.max(np.abs(o0.tau))) * (0.8 if i % 2 else 1.3)
        o = TaskSpaceLawND(m=m, gamma=gamma, anti_windup=limit)(*args)
        assert np.array_equal(o.tau, o0.tau) and o.V == o0.V and o.a == o0.a
        if np.any(np.abs(o.tau) > limit):
            held += 1
            assert np.array_equal(o.c_hat_dot, np.zeros((m, m)))
            assert np.any(o0.c_hat_dot != 0.0)
        else:
            kept += 1
            assert np.array_equal(o.c_hat_dot, o0.c_hat_dot)
        if m == 2:  # the planar law's rule on the same input (a scalar limit)
            ref = TaskSpaceLaw(gamma=gamma, feedforward=True, anti_windup=1.0)
            nd = TaskSpaceLawND(m=2, P=PAPER_P, gamma=gamma, anti_windup=1.0)
            st = TaskSpaceState(c["X1"], c["X2"], c["M"], c["J"], c["bias"])
            o1 = ref(st, c["c_hat"], c["xdot_d"], c["xdd_d"])
            o2 = nd(c["X1"], c["X2"], c["xdot_d"], c["xdd_d"], c["M"], c["J"], c["bias"],
                    c["c_hat"])
            assert (not np.any(o1.c_hat_dot)) == (not np.any(o2.c_hat_dot))
    assert held >= 5 and kept >= 5, (held, kept)
    with pytest.raises(ConfigurationError, match="anti-windup"):
        TaskSpaceLawND(m=m, anti_windup=0.0)


@pytest.mark.parametrize("m", [2, 3])
def test_boundary_layer_is_within_its_bound_of_the_exact_cover(m: int) -> None:
    """The smooth friction cover lies below the exact one by at most ``layer_bound``
    (|x| - x tanh(x / e) in [0, KAPPA e]), and tends to it as eps -> 0; the bound is nearly
    reached (it is not loose); a layer changes only the friction term."""
    from clfadapt.taskspace.boundary_layer import KAPPA

    rng = np.random.default_rng(40 + m)
    worst = 0.0
    for _ in range(40):
        c = _case(rng, m, m + 2)
        nf = 2 * m + 1
        F, fl = rng.normal(size=(nf, m)), rng.uniform(0.1, 1.0, nf)
        args = (c["X1"], c["X2"], c["xdot_d"], c["xdd_d"], c["M"], c["J"], c["bias"],
                c["c_hat"])
        scale = rng.uniform(0.1, 10.0)
        exact = TaskSpaceLawND(m=m, scale=scale, omega=2.0)
        layer = TaskSpaceLawND(m=m, scale=scale, omega=2.0, boundary_layer=1e-2)
        tiny = TaskSpaceLawND(m=m, scale=scale, omega=2.0, boundary_layer=1e-9)
        a0 = exact(*args, friction=(F, fl)).a
        a1 = layer(*args, friction=(F, fl)).a
        bound = layer.layer_bound(F, fl, c["M"])
        assert 0.0 <= a0 - a1 <= bound * (1 + 1e-12)
        assert tiny(*args, friction=(F, fl)).a == pytest.approx(a0, rel=1e-6)
        assert layer(*args).a == exact(*args).a  # no friction: no layer
        # near the target the layer's rows: |g_i| ~ e_i, where the bound is reached
        s_dir = rng.normal(size=m)
        X1 = 1e-2 * s_dir / np.linalg.norm(s_dir) * 0.64
        near = (X1, np.zeros(m), *args[2:])
        gap = exact(*near, friction=(F, fl)).a - layer(*near, friction=(F, fl)).a
        worst = max(worst, gap / layer.layer_bound(F, fl, c["M"]))
        assert layer.layer_bound(F, fl, c["M"]) == pytest.approx(
            KAPPA * float(fl @ (2 * scale * 2.0 * 1e-2 * np.linalg.norm(
                F @ np.linalg.inv(c["M"]), axis=1))))
    assert worst > 0.5, worst
    with pytest.raises(ConfigurationError, match="boundary layer"):
        TaskSpaceLawND(m=m, boundary_layer=-1.0)
