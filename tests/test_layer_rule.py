"""The boundary layer's width rule (issue 25; :func:`clfadapt.taskspace.boundary_layer.
layer_width`): its numbers against an independent computation from Sontag's formula, the
sampled loop it is about (monotone at eps >= K, oscillating and converging for K / 2 < eps
< K, chatter below and with the exact cover), and an arm's ``boundary_layer="auto"``: the
width resolved at set-up, in the run's metadata, the same run as that width given, in either
loop, and the arm CLI's default, ``exact`` and bad values; the rest rule
(:func:`~clfadapt.taskspace.boundary_layer.rest_width`): its cycle gain against the formulas,
its edge (K / 2 without break-away), a stick-slip toy engine that chatters below the edge and
rests above it, and arm7 regulating at it without chatter."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import ARM7_XML
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.taskspace.boundary_layer import (
    CYCLE_SPAN,
    LAYER_C,
    REST_C,
    cycle_gain,
    directions,
    layer_width,
    rest_width,
)
from clfadapt.taskspace.law_nd import TaskSpaceLawND

DT = 2e-3  # [s]


def _setup(m: int, seed: int) -> tuple[TaskSpaceLawND, np.ndarray, np.ndarray,
                                        tuple[np.ndarray, np.ndarray]]:
    """A random law and plant: Lambda (m, m) SPD, J (k, m), the friction rows F (n, m) and
    bounds fl (n,)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, m))
    M = A @ A.T + m * np.eye(m)
    J = rng.normal(size=(m + 2, m))
    F = rng.normal(size=(m + 3, m))
    fl = rng.uniform(0.1, 0.4, m + 3)
    law = TaskSpaceLawND(m=m, scale=0.01, omega=20.0, gamma=1.0)
    return law, M, J, (F, fl)


def _independent(law: TaskSpaceLawND, M: np.ndarray, J: np.ndarray, F: np.ndarray,
                 fl: np.ndarray, eps0: float, D: np.ndarray) -> tuple[float, float]:
    """(delta_s, K) from the formulas, not the law: at rest (X2 = 0, xdot_d = 0) and
    s = h d, w = 2 P21 h M^-1 d; the exact cover's relay torque is the limit of Sontag's
    -p L_g V, p -> 2 a / beta: tau+ = -2 (fl . |F w1|) J w1 / |J w1|^2 (w1 = w / h), tau- =
    -tau+; the layer's is -p J w with p = (a + sqrt(a^2 + beta^2)) / beta, a = sum fl g^2 /
    e (tanh at 0), both quadratic in h."""
    m = law.m
    P21, P22 = law.P[m:, :m], law.P[m:, m:]
    S = np.linalg.solve(P21, P22)
    e = 2.0 * np.linalg.norm(P21, 2) * eps0 * np.linalg.norm(np.linalg.solve(M, F.T), axis=0)
    ds, k = 0.0, 0.0
    for d in D:
        w1 = 2.0 * np.linalg.solve(M, P21 @ d)
        lg = J @ w1
        jump = 2.0 * (-2.0 * float(fl @ np.abs(F @ w1)) / float(lg @ lg) * lg)
        ds = max(ds, float(np.linalg.norm(S @ (DT * np.linalg.solve(M, J.T @ jump)))))
        g = F @ w1
        a, beta = float(fl @ (g * g / e)), float(lg @ lg)
        p = (a + math.hypot(a, beta)) / beta
        k = max(k, eps0 * float(np.linalg.norm(S @ (DT * np.linalg.solve(M, J.T @ (p * lg))))))
    return ds, k


@pytest.mark.parametrize(("m", "seed"), [(2, 0), (3, 1), (3, 2)])
def test_the_rule_against_the_formulas(m: int, seed: int) -> None:
    """delta_s and K from the law (``layer_width``) equal the formulas' over the same
    directions, and the fine search's maximum to within the coarse grid's loss; the width is
    LAYER_C K."""
    law, M, J, (F, fl) = _setup(m, seed)
    r = layer_width(law, M, J, (F, fl), DT)
    ds, k = _independent(law, M, J, F, fl, 1e-3 * r.delta_s, directions(m))
    assert r.delta_s >= ds * (1.0 - 1e-6) and r.K >= k * (1.0 - 1e-4)  # the grid, then more
    fine, k_fine = _independent(law, M, J, F, fl, 1e-3 * r.delta_s, directions(m, 6000))
    assert r.delta_s == pytest.approx(fine, rel=2e-3)
    assert r.K == pytest.approx(k_fine, rel=2e-3)
    assert r.width == LAYER_C * r.K and r.c == LAYER_C == 0.75
    assert r.K < r.delta_s  # the layer's slope is below the relay's jump


def _toy(eps: float | None, steps: int = 60) -> tuple[np.ndarray, float]:
    """The sampled loop of the rule on one axis: s_{j+1} = s_j + P21^-1 P22 dt M^-1 J^T
    tau(s_j), tau the law's at X1 = s_j, X2 = 0 (M = I, J = I, one friction row per axis,
    equal bounds: the step stays on the axis); (s along it, the rule's K)."""
    m = 2
    M, J, F, fl = np.eye(m), np.eye(m), np.eye(m), np.full(m, 0.3)
    law = TaskSpaceLawND(m=m, scale=0.01, omega=20.0, gamma=1.0, boundary_layer=eps)
    K = layer_width(law, M, J, (F, fl), DT).K
    S = np.linalg.solve(law.P[m:, :m], law.P[m:, m:])
    z, zm = np.zeros(m), np.zeros((m, m))
    s = np.array([2.0 * K, 0.0]) if eps is None else np.array([0.05 * eps, 0.0])
    out = [s[0]]
    for _ in range(steps):
        tau = law(s, z, z, z, M, J, z, zm, friction=(F, fl)).tau
        s = s + S @ (DT * np.linalg.solve(M, J.T @ tau))  # X2 gains dt M^-1 J^T tau
        assert abs(s[1]) < 1e-12 * abs(out[0])
        out.append(s[0])
    return np.array(out), K


def _K() -> float:
    return _toy(1.0, 1)[1]


def test_monotone_decay_from_eps_at_K() -> None:
    """eps >= K: s keeps its sign and shrinks every step, to below 1e-6 of its start (at
    eps = K the step is dead-beat: s reaches rounding's level and sign in a few steps, so
    from 1.05 K on)."""
    K = _K()
    for f in (1.05, 1.5, 3.0):
        s, _ = _toy(f * K)
        s = s[np.abs(s) > 1e-12 * s[0]]  # above rounding
        assert np.all(s > 0.0), f
        assert np.all(np.diff(s) < 0.0), f
        assert s[-1] < 1e-6 * s[0] or s.size < 61, f
    s, _ = _toy(0.95 * K)
    assert s[1] < 0.0  # just below K the first step overshoots


def test_the_rule_oscillates_and_converges() -> None:
    """eps = LAYER_C K (and 0.6 K): s flips sign every step and shrinks by |1 - K / eps|."""
    K = _K()
    for f in (LAYER_C, 0.6):
        s, _ = _toy(f * K)
        assert np.all(s[1:] * s[:-1] < 0.0), f
        assert abs(s[-1]) < 1e-5 * s[0], f
        assert s[1] / s[0] == pytest.approx(1.0 - 1.0 / f, abs=0.02), f


@pytest.mark.parametrize("eps", [None, 0.4])
def test_chatter_below_half_K_and_with_the_exact_cover(eps: float | None) -> None:
    """Below K / 2 (and with the exact cover) s flips every step and does not converge: the
    period-2 chatter, of about delta_s / 2 with the exact cover."""
    K = _K()
    s, _ = _toy(None if eps is None else eps * K, steps=200)
    tail = s[-50:]
    step = np.diff(tail)  # s moves by a K-sized step every sample, back and forth
    assert np.all(step[1:] * step[:-1] < 0.0)
    assert np.min(np.abs(step)) > 0.5 * K


def test_the_rule_refuses_a_cover_that_exerts_nothing() -> None:
    law, M, J, (F, fl) = _setup(3, 0)
    with pytest.raises(ConfigurationError, match="friction cover that switches"):
        layer_width(law, M, J, (F, 0.0 * fl), DT)
    with pytest.raises(ConfigurationError, match="factor"):
        layer_width(law, M, J, (F, fl), DT, c=0.0)


# == the rest rule (boundary_layer.rest_width) ===================================================

def _rest_setup(m: int, seed: int) -> tuple[TaskSpaceLawND, np.ndarray, np.ndarray,
                                             tuple[np.ndarray, np.ndarray], np.ndarray]:
    """A random law and plant whose command acts through its friction rows: the rows'
    torque t = B u (B (nf, k)) and J = B^T F, so J^T u = F^T t (an arm's J = B Jbar)."""
    law, M, _, (F, fl) = _setup(m, seed)
    B = np.random.default_rng(seed + 100).normal(size=(F.shape[0], m + 2))
    return law, M, B.T @ F, (F, fl), B


def _rho_formulas(law: TaskSpaceLawND, eps: float, M: np.ndarray, J: np.ndarray,
                  F: np.ndarray, fl: np.ndarray, B: np.ndarray, d: np.ndarray,
                  y: float) -> float:
    """The period-2 gain at (d, y) from the formulas, not the law: s = y d, w = 2 M^-1 P21 s,
    g = F w, the layer's cover a = sum fl g tanh(g / e), Sontag's p, u = -p J w; the rows
    absorb min(|B u|, fl) each; |P21^-1 P22 dt M^-1 F^T (t - a(t))| / (2 y)."""
    m = law.m
    P21, P22 = law.P[m:, :m], law.P[m:, m:]
    e = 2.0 * np.linalg.norm(P21, 2) * eps * np.linalg.norm(np.linalg.solve(M, F.T), axis=0)
    w = 2.0 * np.linalg.solve(M, P21 @ (y * d))
    lg, g = J @ w, F @ w
    a, beta = float(fl @ (g * np.tanh(g / e))), float(lg @ lg)
    u = -(a + math.hypot(a, beta)) / beta * lg
    t = B @ u
    net = t - np.sign(t) * np.minimum(np.abs(t), fl)
    ds = np.linalg.solve(P21, P22) @ (DT * np.linalg.solve(M, F.T @ net))
    return float(np.linalg.norm(ds)) / (2.0 * y)


@pytest.mark.parametrize(("m", "seed"), [(2, 0), (3, 1)])
def test_the_cycle_gain_against_the_formulas(m: int, seed: int) -> None:
    """cycle_gain's rho is the formulas' maximum over a finer grid of directions and
    amplitudes, to within that grid's loss (and never below it by more than rounding)."""
    law, M, J, (F, fl), B = _rest_setup(m, seed)
    eps = 0.2 * layer_width(law, M, J, (F, fl), DT).K
    rho, u, d = cycle_gain(law, eps, M, J, (F, fl), DT, B)
    assert _rho_formulas(law, eps, M, J, F, fl, B, d, u * eps) == pytest.approx(rho, rel=1e-9)
    fine = max(_rho_formulas(law, eps, M, J, F, fl, B, dd, y * eps)
               for dd in directions(m, 400 if m == 3 else 200)
               for y in np.geomspace(CYCLE_SPAN[0], CYCLE_SPAN[-1], 120))
    assert rho >= fine * (1.0 - 1e-9)
    assert rho == pytest.approx(fine, rel=1e-2)


@pytest.mark.parametrize(("m", "seed"), [(2, 0), (3, 1)])
def test_the_rest_rule_is_its_edge_times_c(m: int, seed: int) -> None:
    """The edge is where rho = 1 (within the iteration's 1e-3); below it rho > 1, at the
    width rho <= 1 / c (rho eps is nearly constant); the width is REST_C edge, and the
    friction brings the edge below the sliding loop's K / 2."""
    law, M, J, (F, fl), B = _rest_setup(m, seed)
    r = rest_width(law, M, J, (F, fl), DT, B)
    assert r.c == REST_C == 1.2 and r.width == REST_C * r.edge
    assert r.K == layer_width(law, M, J, (F, fl), DT).K
    assert cycle_gain(law, r.edge, M, J, (F, fl), DT, B)[0] == pytest.approx(1.0, abs=2e-3)
    assert cycle_gain(law, 0.9 * r.edge, M, J, (F, fl), DT, B)[0] > 1.0
    assert cycle_gain(law, r.width, M, J, (F, fl), DT, B)[0] < 1.0 / REST_C + 0.05
    assert r.edge < 0.5 * r.K


def test_without_break_away_the_edge_is_the_sliding_loops_half_K() -> None:
    """Rows that absorb nothing (B = 0: no break-away in the loop, the sliding mobility
    alone) give the sliding rule's chatter edge K / 2 (the layer's linear slope, reached as
    y -> 0; the grid's smallest y / eps is 0.05): the friction is what moves the edge
    below it, and a rule without it would give K / 2."""
    law, M, J, (F, fl), B = _rest_setup(3, 1)
    free = rest_width(law, M, J, (F, fl), DT, 0.0 * B)
    assert free.edge == pytest.approx(0.5 * free.K, rel=1e-2)
    stuck = rest_width(law, M, J, (F, fl), DT, B)
    assert stuck.edge < 0.9 * free.edge


def test_a_friction_that_absorbs_the_relay_needs_no_layer() -> None:
    """Break-away torques above every torque the cover asks (the engine's, not the cover's
    bounds): no cycle at any width, width 0 (an arm then runs the exact cover); a factor
    below 1 is refused."""
    law, M, J, (F, fl), B = _rest_setup(3, 1)
    r = rest_width(law, M, J, (F, fl), DT, B, break_away=1e3 * fl)
    assert r.width == 0.0 and r.edge == 0.0
    with pytest.raises(ConfigurationError, match="at least 1"):
        rest_width(law, M, J, (F, fl), DT, B, c=0.9)


def _stick_slip(eps: float, amp: float, d: np.ndarray, edge: float, steps: int = 600
                ) -> tuple[float, float]:
    """A toy engine of the stick-slip loop, independent of the rule: M = J = F = B = I,
    break-away fl = 0.3 on each joint, the law at the true (X1, X2); a row stops its joint in
    one step where that takes at most fl (MuJoCo's friction with dt b ~ 1), else it slides
    against fl; semi-implicit Euler. From s = amp d (on a cycle: X2 = S^-1 s, X1 small): (the
    share of the last 50 steps whose velocity reverses, |v| max over them)."""
    m = 2
    M, fl = np.eye(m), np.full(m, 0.3)
    law = TaskSpaceLawND(m=m, scale=0.01, omega=20.0, gamma=1.0, boundary_layer=eps)
    S = np.linalg.solve(law.P[m:, :m], law.P[m:, m:])
    z, zm = np.zeros(m), np.zeros((m, m))
    X1, v = 0.1 * edge * np.array([0.6, -0.8]), np.linalg.solve(S, amp * d)
    vs = []
    for _ in range(steps):
        t = law(X1, v, z, z, M, M, z, zm, friction=(M, fl)).tau
        v = v + DT * (t + np.clip(-(v / DT + t), -fl, fl))
        X1 = X1 + DT * v
        vs.append(v.copy())
    tail = np.array(vs[-50:])
    return float(np.mean(np.any(tail[1:] * tail[:-1] < 0.0, axis=1))), float(np.abs(tail).max())


def test_the_rest_rule_against_a_stick_slip_toy() -> None:
    """The toy engine chatters (every step reverses) on the rule's cycle below the edge and
    from twice its amplitude, and comes to rest (v = 0 exactly) from either at 1.05 edge and
    at the rule's width."""
    m = 2
    M, fl = np.eye(m), np.full(m, 0.3)
    law = TaskSpaceLawND(m=m, scale=0.01, omega=20.0, gamma=1.0)
    r = rest_width(law, M, M, (M, fl), DT, M)
    _, u, d = cycle_gain(law, r.edge, M, M, (M, fl), DT, M)
    for amp in (u, 2.0 * u):
        flips, vmax = _stick_slip(0.95 * r.edge, amp * r.edge, d, r.edge)
        assert flips == 1.0 and vmax > 1e-5, amp
        for eps in (1.05 * r.edge, r.width):
            flips, vmax = _stick_slip(eps, amp * r.edge, d, r.edge)
            assert flips == 0.0 and vmax < 1e-15, (amp, eps)


# == an arm's boundary_layer="auto" ===========================================================


def test_auto_resolves_to_the_rule_at_set_up(arm7: Any) -> None:
    """The width is the rule's at the start pose (recorded with K, delta_s and c); the run is
    the one given that width, bit for bit, and not the exact cover's."""
    auto = simulate_arm(arm7, ArmSettings(duration=0.3, boundary_layer="auto"))
    w = auto.meta["boundary_layer"]
    rule = auto.meta["boundary_layer_rule"]
    assert w == pytest.approx(3.0144e-4, rel=1e-3)
    assert w == rule["c"] * rule["K"] and rule["c"] == LAYER_C
    assert rule["delta_s"] == pytest.approx(1.1588e-3, rel=1e-3)
    given = simulate_arm(arm7, ArmSettings(duration=0.3, boundary_layer=w))
    assert given.meta["boundary_layer"] == w and "boundary_layer_rule" not in given.meta
    for f in ("x", "tau", "a", "c_hat"):
        assert np.array_equal(getattr(auto, f), getattr(given, f)), f
    exact = simulate_arm(arm7, ArmSettings(duration=0.3))
    assert exact.meta["boundary_layer"] is None
    assert not np.array_equal(exact.tau, auto.tau)


def test_auto_runs_compiled_as_the_given_width(arm7: Any) -> None:
    """Compiled: the rule's width reaches the kernel (flag bl): bit for bit the compiled run
    given that width, within the loops' tolerances of the Python loop, not the exact
    cover's."""
    from test_arm_compiled import assert_same_run

    s = ArmSettings(duration=0.3, boundary_layer="auto")
    cc = simulate_arm(arm7, s, compiled="wait")
    assert cc.meta["loop"] == "compiled"
    given = simulate_arm(arm7, ArmSettings(duration=0.3, boundary_layer=cc.meta[
        "boundary_layer"]), compiled="wait")
    for f in ("x", "tau", "a", "c_hat"):
        assert np.array_equal(getattr(cc, f), getattr(given, f)), f
    py = simulate_arm(arm7, s)
    assert py.meta["boundary_layer"] == cc.meta["boundary_layer"]
    assert_same_run(py, cc)
    exact = simulate_arm(arm7, ArmSettings(duration=0.3), compiled="wait")
    assert np.max(np.abs(exact.tau - cc.tau)) > 1e-6  # (far from the target at 0.3 s)


def test_auto_without_friction_is_the_exact_law(arm7: Any) -> None:
    """No cover (friction_cover off) or a peer: no layer, and the rule's entry None."""
    for kw in ({"friction_cover": False}, {"peer": "computed-torque"}):
        res = simulate_arm(arm7, ArmSettings(duration=0.05, boundary_layer="auto", **kw))
        assert res.meta["boundary_layer"] is None and res.meta["boundary_layer_rule"] is None
        plain = simulate_arm(arm7, ArmSettings(duration=0.05, **kw))
        assert np.array_equal(res.tau, plain.tau)


def test_a_bad_setting_is_refused(arm7: Any) -> None:
    with pytest.raises(ConfigurationError, match="'auto', 'rest' or None"):
        simulate_arm(arm7, ArmSettings(duration=0.05, boundary_layer="wide"))


def test_rest_resolves_to_the_rest_rule_at_set_up(arm7: Any) -> None:
    """boundary_layer="rest": the rest rule's width at the start pose (recorded with its
    edge, K and c), the same run as that width given, bit for bit; the edge below the width
    rule's chatter edge K / 2 (0.15 K: the joints' break-away absorbs the layer's torque)."""
    rest = simulate_arm(arm7, ArmSettings(duration=0.3, boundary_layer="rest"))
    w, rule = rest.meta["boundary_layer"], rest.meta["boundary_layer_rule"]
    assert rule["rule"] == "rest" and rule["c"] == REST_C
    assert w == rule["width"] == REST_C * rule["edge"]
    assert w == pytest.approx(7.316e-5, rel=2e-3)
    assert rule["K"] == pytest.approx(4.019e-4, rel=1e-3)
    assert 0.14 < rule["edge"] / rule["K"] < 0.16
    given = simulate_arm(arm7, ArmSettings(duration=0.3, boundary_layer=w))
    for f in ("x", "tau", "a", "c_hat"):
        assert np.array_equal(getattr(rest, f), getattr(given, f)), f


def _reversals(res: Any, after: float, dt: float) -> float:
    """The share of steps after ``after`` [s] where some command's change reverses sign (a
    change above 1e-9 on both sides: rounding's own flips left out)."""
    du = np.diff(res.tau[round(after / dt):], axis=0)
    du[np.abs(du) < 1e-9] = 0.0
    return float(np.mean(np.any(du[1:] * du[:-1] < 0.0, axis=1)))


def test_regulating_at_the_rest_rule_rests_without_chatter(arm7: Any) -> None:
    """arm7 regulating (compiled, 6 s): at the rest rule no command reverses after 2 s and
    MuJoCo's Newton solver takes under 2 iterations a step over the run (its own inputs
    replayed), where the exact cover reverses on over 90 % of the steps and iterates over 5
    times; the rest error over the last 2 s no worse than the exact cover's."""
    from benchlib.bench_manipulator import _compiled_inputs
    from benchlib.bench_solver import SPEC, solver_walk

    dt, dur = float(arm7.model.opt.timestep), 6.0
    n = round(dur / dt) - 1
    out = {}
    for name, kw in (("rest", {"boundary_layer": "rest"}), ("exact", {})):
        res = simulate_arm(arm7, ArmSettings(duration=dur, **kw), compiled="wait")
        assert res.meta["loop"] == "compiled" and res.status == "completed"
        en = np.linalg.norm(res.extras["ee"] - res.extras["x_ref"], axis=1)
        walk = solver_walk(arm7, _compiled_inputs(arm7, ArmSettings(duration=dur, **kw), n,
                                                  SPEC), n)
        out[name] = (float(np.sqrt(np.mean(en[-round(2.0 / dt):] ** 2))),
                     _reversals(res, 2.0, dt), walk["newton"])
    (e_r, f_r, n_r), (e_x, f_x, n_x) = out["rest"], out["exact"]
    assert f_r == 0.0 and f_x > 0.9
    assert n_r < 2.0 and n_x > 5.0
    assert e_r <= e_x and e_r < 45e-6


# == the arm CLI ================================================================================

def _cli(argv: list[str]) -> tuple[int, str, str]:
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    p = subprocess.run([sys.executable, str(root / "sims" / "paper.py"), *argv],
                       capture_output=True, text=True, cwd=root, timeout=300)
    return p.returncode, p.stdout, p.stderr


ARM = ["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.05", "--no-record"]


def test_the_arm_cli_defaults_to_the_rule_along_a_circle_and_takes_exact() -> None:
    from clfadapt.run.arm_cli import arm_layer

    assert arm_layer(None) == "rest" and arm_layer(None, "point") == "rest"
    assert arm_layer("rest", "circle:0.03,0.5") == "rest"
    assert arm_layer(None, "minjerk:0.02,0,1") is None
    assert arm_layer(None, "minjerk3:0.02,0,0.01,1") is None
    for ref in ("circle:0.03,0.5", " lissajous:0.02,0.02,0.5,1", "circle3:0.03,0.5,30"):
        assert arm_layer(None, ref) == "auto"
    assert arm_layer("auto") == "auto" and arm_layer("auto", "circle:0.03,0.5") == "auto"
    assert arm_layer("exact", "circle:0.03,0.5") is None and arm_layer(2e-4) == 2e-4
    rc, out, err = _cli(ARM)  # regulation: the rest rule
    assert rc == 0, err
    assert "| friction cover | boundary layer 7.32e-05 m" in out
    assert "the rest rule 1.2 x 6.1e-05 m" in out
    rc, out, err = _cli([*ARM, "--reference", "minjerk:0.02,0,1"])  # the exact cover
    assert rc == 0, err
    assert "friction cover" not in out
    rc, out, err = _cli([*ARM, "--reference", "circle:0.03,0.5"])
    assert rc == 0, err
    assert "| friction cover | boundary layer 0.000301 m" in out
    assert "the rule 0.75 K" in out
    rc, out, err = _cli([*ARM, "--boundary-layer", "auto"])  # asked for at rest too
    assert rc == 0, err
    assert "| friction cover | boundary layer 0.000301 m" in out
    rc, out, err = _cli([*ARM, "--boundary-layer", "exact"])
    assert rc == 0, err
    assert "friction cover" not in out
    rc, out, err = _cli([*ARM, "--boundary-layer", "1e-4"])
    assert rc == 0, err
    assert "| friction cover | boundary layer 0.0001 m on s = X1 + (3 / omega) X2 |" in out


@pytest.mark.parametrize(("argv", "msg"), [
    (["--boundary-layer", "0"], "--boundary-layer must be auto, rest, exact or a positive"),
    (["--boundary-layer", "-1e-4"], "--boundary-layer must be auto, rest, exact or a "),
    (["--boundary-layer", "nan"], "--boundary-layer must be auto, rest, exact or a "),
    (["--boundary-layer", "x"], "argument --boundary-layer: malformed number 'x'")])
def test_bad_widths_are_one_line_exit_2(argv: list[str], msg: str) -> None:
    rc, out, err = _cli([*ARM, *argv])
    assert rc == 2
    assert msg in err and len(err.strip().splitlines()) == 1 and out == ""


def test_the_planar_plants_take_a_width_or_exact_not_auto() -> None:
    from clfadapt.run.cli import _planar_layer

    assert _planar_layer(None) is None and _planar_layer("exact") is None
    assert _planar_layer(1e-3) == 1e-3
    rc, _out, err = _cli(["--plant", "manipulator", "--boundary-layer", "auto", "--duration",
                         "0.01", "--no-record"])
    assert rc == 2 and "auto is a --model arm's width rule" in err
    assert len(err.strip().splitlines()) == 1
    rc, _out, err = _cli(["--plant", "manipulator", "--boundary-layer", "rest", "--duration",
                         "0.01", "--no-record"])
    assert rc == 2 and "rest is a --model arm's width rule" in err
