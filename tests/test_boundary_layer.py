"""The smooth friction robust term (clfadapt.taskspace.boundary_layer): its bound on W' on the
vector field, and what it does to the chatter on the manipulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.io.smoothness import settle_position_2pct, torque_tv_per_s
from clfadapt.run.scenarios import Scenario, make_view, run_engine
from clfadapt.taskspace.boundary_layer import KAPPA, _kappa, violation_bound
from clfadapt.taskspace.controller import TaskSpaceController
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.state import TaskSpaceState

FR = FrictionModel(np.array([0.05, 0.05, 0.05]), np.array([0.02, 0.02, 0.02]), 1e-2)


def _W_dot_worst(ctrl: TaskSpaceController, x: np.ndarray, c_hat: np.ndarray, C: np.ndarray,
                 M: np.ndarray, J: np.ndarray, h: float = 1e-7) -> tuple[float, float]:
    """(W' along the true loop with the worst admissible friction, -sqrt(a^2 + beta^2)).

    True friction per joint: the nominal fc tanh(qd / v_eps) + b qd plus a mismatch
    -sign(g_j) fc_j m_j (|mismatch| <= fc (1 - |tanh|), the largest rise of V)."""
    st = TaskSpaceState(x[:2], x[2:], M, J, np.zeros(2))
    out = ctrl(st, c_hat)
    qd = J @ x[2:]
    g = J @ np.linalg.solve(M, 2.0 * (ctrl.P[2:] @ x))
    f = FR.torque(qd) - np.sign(g) * FR.mismatch_bound(qd)
    xdot = np.concatenate((x[2:], np.linalg.solve(M, J.T @ (out.tau - f) - C @ x[2:])))

    def W(xx: np.ndarray, cc: np.ndarray) -> float:
        return ctrl.W(float(xx @ ctrl.P @ xx), cc, C)

    cd = out.c_hat_dot
    wdot = (W(x + h * xdot, c_hat + h * cd) - W(x - h * xdot, c_hat - h * cd)) / (2 * h)
    return wdot, -math.hypot(out.a, out.beta)


def test_kappa_is_the_maximum_of_u_times_one_minus_tanh() -> None:
    assert KAPPA == pytest.approx(_kappa(), rel=1e-12)
    u = np.linspace(0, 5, 200_001)
    assert float(np.max(u * (1 - np.tanh(u)))) == pytest.approx(KAPPA, rel=1e-9)


def test_W_dot_bound_with_the_smooth_term_holds_and_is_tight(rng: np.random.Generator) -> None:
    """W' <= -sqrt(a^2 + beta^2) + eps_b at every state; the exact term keeps W' <= -S; the
    smooth one exceeds -S near L_g V = 0 by up to a large part of eps_b (the bound is needed,
    and not loose)."""
    view = make_view("manipulator")
    view.reset("home")
    st = view.state()
    M, J = st.M.copy(), st.J.copy()
    eps = 1e-3
    exact = TaskSpaceController(gamma=1e4, friction=FR)
    smooth = TaskSpaceController(gamma=1e4, friction=FR, boundary_layer=eps)
    C = np.array([[1.0, 2.0], [3.0, 4.0]])
    ratios = []
    for _ in range(400):
        x = np.concatenate((rng.normal(size=2) * 2e-3, rng.normal(size=2) * 1e-4))
        x[2:] = -x[:2] / 3 + rng.normal(size=2) * 3e-4  # near s = 0, where the layer acts
        c_hat = rng.normal(size=(2, 2))
        wdot, S = _W_dot_worst(exact, x, c_hat, C, M, J)
        assert wdot <= S + 1e-9 * (1 + abs(S))
        wdot, S = _W_dot_worst(smooth, x, c_hat, C, M, J)
        eb = violation_bound(smooth, M, J, x[2:])
        assert eb > 0.0
        assert wdot <= S + eb + 1e-9 * (1 + abs(S))
        ratios.append((wdot - S) / eb)
    assert max(ratios) > 0.5  # the exact theorem bound fails with the smooth term ...
    assert max(ratios) <= 1.0 + 1e-6  # ... by at most eps_b


@pytest.fixture(scope="module")
def chatter() -> dict[str, object]:
    return {bl: run_engine(Scenario(plant="manipulator", duration=20.0, boundary_layer=bl))
            for bl in (None, 1e-3)}


def test_the_smooth_term_stops_the_chatter(chatter: dict[str, object]) -> None:
    """Measured: torque TV 280 -> 13.8 N m / s over the run, 473 -> 0 in the last 5 s; the
    velocity limit cycle (3e-4 m/s) is gone; W never rises by more than eps_b dt."""
    ideal, smooth = chatter[None], chatter[1e-3]

    def tail_tv(res: object) -> float:
        tail = res.t >= 15.0  # type: ignore[attr-defined]
        return float(np.sum(np.abs(np.diff(res.tau[tail], axis=0)))) / 5.0  # type: ignore[attr-defined]

    assert torque_tv_per_s(smooth) < 0.1 * torque_tv_per_s(ideal)
    assert tail_tv(ideal) > 100.0 and tail_tv(smooth) < 0.01 * tail_tv(ideal)
    # the limit cycle: the exact term's velocity flips by 3e-4 m/s from one step to the next;
    # with the layer it creeps smoothly (below 4e-5 m/s, changing by < 1e-7 m/s per step)
    jump = np.abs(np.diff(ideal.x[-5000:, 2:], axis=0)).max()  # type: ignore[attr-defined]
    jump_s = np.abs(np.diff(smooth.x[-5000:, 2:], axis=0)).max()  # type: ignore[attr-defined]
    assert jump > 2.5e-4 and jump_s < 1e-7
    assert np.linalg.norm(smooth.x[-2000:, 2:], axis=1).max() < 4e-5  # type: ignore[attr-defined]
    view = make_view("manipulator")
    view.reset("home")
    st = view.state()
    eb = violation_bound(TaskSpaceController(friction=FR, boundary_layer=1e-3), st.M, st.J,
                         np.zeros(2))
    assert np.max(np.diff(smooth.W)) <= eb * 1e-3  # type: ignore[attr-defined]


def test_the_smooth_term_costs_a_position_error_of_the_order_of_eps(
        chatter: dict[str, object]) -> None:
    """Inside the layer the law no longer beats the worst stiction: the mechanism rests (and
    creeps, MuJoCo's dry friction being soft) where its torque is below the break-away one.
    Measured |X1| at 20 s: 0.8 mm for eps = 1 mm, against 3e-7 m with the exact term."""
    ideal, smooth = chatter[None], chatter[1e-3]
    e = np.linalg.norm(smooth.x[-1, :2])  # type: ignore[attr-defined]
    assert 2e-4 < e < 1e-3
    assert np.linalg.norm(ideal.x[-1, :2]) < 1e-5  # type: ignore[attr-defined]
    assert settle_position_2pct(smooth) < 16.0  # type: ignore[arg-type]


def test_bad_boundary_layer() -> None:
    with pytest.raises(ConfigurationError, match="boundary layer must be a positive width"):
        TaskSpaceController(boundary_layer=0.0)
    assert violation_bound(TaskSpaceController(), np.eye(2), np.eye(2), np.zeros(2)) == 0.0
