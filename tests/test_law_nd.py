"""The m-axis law (:mod:`clfadapt.taskspace.law_nd`) against the 2-D float kernel and against
Theorem 1's inequality, on random inputs."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError, NotPositiveDefiniteError, ShapeError
from clfadapt.paper.constants import PAPER_P
from clfadapt.taskspace.friction import FrictionModel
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


EPS = float(np.finfo(float).eps)


def _conditioning(c: dict, eff: np.ndarray | None, stuck: np.ndarray | None, ff: bool,
                  bound: float | None) -> tuple[float, float, float]:
    """(kappa_tau, cond(M), A): the condition numbers of the two kernels' difference.

    Both compute the same formulas in another order (Cramer's rule for 2x2 against LAPACK),
    so they differ by rounding times the conditioning of what they solve:

    - tau: the allocation solves J^T D^2 J (cond = cond(D J)^2: two healthy rows nearly
      parallel make it large), and with ``bound`` the ball's room B - |tau_ff| is a
      difference (relative error eps |tau_ff| / room); kappa_tau = cond(J^T D^2 J)
      (1 + |tau_ff| / room);
    - Chat' and beta: w = M^-1 v2, relative error eps cond(M);
    - a: a sum whose terms cancel; its absolute error is eps cond(M) times A, the sum of
      the terms' magnitudes.
    """
    M, J = c["M"], c["J"]
    DJ = J if eff is None else eff[:, None] * J
    G = DJ.T @ DJ
    F = None
    if ff:
        F = M @ c["xdd_d"] + c["bias"] + c["c_hat"] @ c["xdot_d"]
        if stuck is not None:
            F = F - J.T @ stuck
    elif stuck is not None:
        F = -(J.T @ stuck)
    tff = np.zeros(J.shape[0]) if F is None else DJ @ np.linalg.solve(G, F)
    kap = float(np.linalg.cond(G))
    if bound is not None:
        room = bound - float(np.linalg.norm(tff))
        if room > 0.0:
            kap *= 1.0 + float(np.linalg.norm(tff)) / room
    X = np.concatenate((c["X1"], c["X2"]))
    vx = 2.0 * PAPER_P @ X
    w = np.linalg.solve(M, vx[2:])
    u = c["X2"] + c["xdot_d"]
    nw = float(np.linalg.norm(w))
    A = (float(np.abs(vx[:2]) @ np.abs(c["X2"])) + float(np.abs(w * u).sum())
         + nw * (float(np.linalg.norm(c["bias"])) + float(np.linalg.norm(c["c_hat"] @ u))
                 + (0.0 if F is None else float(np.linalg.norm(F)))))
    return kap, float(np.linalg.cond(M)), A


@pytest.mark.parametrize("ff", [False, True])
@pytest.mark.parametrize("robust", ["worst-case", "paper", "none"])
@pytest.mark.parametrize("health", ["healthy", "dead", "stuck"])
@pytest.mark.parametrize("bound", [None, 2.0])
def test_equals_the_2d_kernel(ff: bool, robust: str, health: str, bound: float | None) -> None:
    """The m-axis law on m = 2 is the 2-D kernel to rounding times the conditioning
    (:func:`_conditioning`): on 18000 random draws the largest |difference| / (eps kappa
    |value|) measured 10.3 for tau, 2.0 for Chat' and beta, 0.0 for V (the same formula),
    and 817 for a against eps cond(M) |a| (its cancellation, which A bounds)."""
    rng = np.random.default_rng(zlib.crc32(repr((ff, robust, health, bound)).encode()))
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
        kap, cm, A = _conditioning(c, eff, stuck, ff, bound)
        assert (np.linalg.norm(o2.tau - o1.tau)
                <= 32.0 * EPS * kap * np.linalg.norm(o1.tau))
        assert (np.linalg.norm(o2.c_hat_dot - o1.c_hat_dot)
                <= 16.0 * EPS * cm * np.linalg.norm(o1.c_hat_dot))
        assert abs(o2.beta - o1.beta) <= 16.0 * EPS * cm * o1.beta
        assert abs(o2.a - o1.a) <= 16.0 * EPS * cm * A
        assert abs(o2.V - o1.V) <= 4.0 * EPS * o1.V
        assert o2.saturated == o1.saturated


@pytest.mark.parametrize("ff", [False, True])
@pytest.mark.parametrize("layer", [None, 1e-3])
def test_friction_model_equals_the_2d_kernel(ff: bool, layer: float | None) -> None:
    """With the planar law's FrictionModel on the rows F = J (friction on the motors' own
    joints, as on the manipulator) the m-axis law is the 2-D kernel: compensation (in the
    drift or the feedforward) and the cover fc (1 - |tanh|) |J w|, or with a boundary layer
    its smooth form."""
    rng = np.random.default_rng(31 + ff)
    fm = FrictionModel(np.array([0.05, 0.02, 0.08]), np.array([0.02, 0.0, 0.01]), 1e-2)
    for _ in range(50):
        c = _case(rng, 2, 3)
        c["X2"] *= 0.01  # joint speeds around v_eps: tanh neither 0 nor 1
        if not ff:
            c["xdot_d"] = np.zeros(2)
            c["xdd_d"] = np.zeros(2)
        ref = TaskSpaceLaw(gamma=1e4, feedforward=ff, friction=fm, boundary_layer=layer)
        nd = TaskSpaceLawND(m=2, P=PAPER_P, gamma=1e4, feedforward=ff, friction_model=fm,
                            boundary_layer=layer)
        st = TaskSpaceState(c["X1"], c["X2"], c["M"], c["J"], c["bias"])
        o1 = ref(st, c["c_hat"], c["xdot_d"], c["xdd_d"])
        o2 = nd(c["X1"], c["X2"], c["xdot_d"], c["xdd_d"], c["M"], c["J"], c["bias"],
                c["c_hat"], friction=(c["J"], fm.coulomb))
        off = TaskSpaceLawND(m=2, P=PAPER_P, gamma=1e4, feedforward=ff,
                             boundary_layer=layer)(
            c["X1"], c["X2"], c["xdot_d"], c["xdd_d"], c["M"], c["J"], c["bias"], c["c_hat"],
            friction=(c["J"], fm.coulomb))
        kap, cm, _ = _conditioning(c, None, None, ff, None)
        scale = np.linalg.norm(o1.tau)
        assert np.linalg.norm(o2.tau - o1.tau) <= 64.0 * EPS * kap * cm * scale
        assert np.linalg.norm(off.tau - o1.tau) > 1e-6 * scale  # the model does act
        np.testing.assert_array_equal(o2.c_hat_dot, off.c_hat_dot)
    with pytest.raises(ShapeError, match="friction rows"):
        nd(c["X1"], c["X2"], c["xdot_d"], c["xdd_d"], c["M"], c["J"], c["bias"], c["c_hat"],
           friction=(c["J"][:2], fm.coulomb[:2]))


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
