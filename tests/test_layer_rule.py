"""The boundary layer's width rule (issue 25; :func:`clfadapt.taskspace.boundary_layer.
layer_width`): its numbers against an independent computation from Sontag's formula, the
sampled loop it is about (monotone at eps >= K, oscillating and converging for K / 2 < eps
< K, chatter below and with the exact cover), and an arm's ``boundary_layer="auto"``: the
width resolved at set-up, in the run's metadata, the same run as that width given, in either
loop, and the arm CLI's default, ``exact`` and bad values."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.taskspace.boundary_layer import LAYER_C, directions, layer_width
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


# == an arm's boundary_layer="auto" ===========================================================

@pytest.fixture(scope="module")
def arm7() -> Any:
    return from_mjcf(ARM7_XML, ee="ee")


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
    with pytest.raises(ConfigurationError, match="'auto' or None"):
        simulate_arm(arm7, ArmSettings(duration=0.05, boundary_layer="wide"))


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

    assert arm_layer(None) is None and arm_layer(None, "point") is None
    assert arm_layer(None, "minjerk:0.02,0,1") is None
    assert arm_layer(None, "minjerk3:0.02,0,0.01,1") is None
    for ref in ("circle:0.03,0.5", " lissajous:0.02,0.02,0.5,1", "circle3:0.03,0.5,30"):
        assert arm_layer(None, ref) == "auto"
    assert arm_layer("auto") == "auto" and arm_layer("auto", "circle:0.03,0.5") == "auto"
    assert arm_layer("exact", "circle:0.03,0.5") is None and arm_layer(2e-4) == 2e-4
    rc, out, err = _cli(ARM)  # regulation: the exact cover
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
    (["--boundary-layer", "0"], "--boundary-layer must be auto, exact or a positive width"),
    (["--boundary-layer", "-1e-4"], "--boundary-layer must be auto, exact or a positive"),
    (["--boundary-layer", "nan"], "--boundary-layer must be auto, exact or a positive"),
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
