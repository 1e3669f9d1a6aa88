"""The acceleration metric of the law's Sontag feedback (issue 23, arms the project never saw):
``tau_fb = -p c D J (J^T D^2 J)^-1 M v2``, ``beta' = c |v2|^2`` (clfadapt.taskspace.law_nd,
"The feedback's metric"; the rule for c: clfadapt.sim.arm_loop.acceleration_gain).

The theory is the oracle: ``L_g V . tau_fb = -p beta'`` and ``a + L_g V . tau_fb =
-sqrt(a^2 + beta'^2)`` on random inputs (health, stuck torques, friction cover, gain cap,
Lin-Sontag's ball); on a synthetic light wrist (cond(G) > 100) the input metric barely
moves in 1 s while the acceleration metric settles, W never rising; the gear and unit
invariances; check_run's predictions recomputed from the plant.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.run.cli import main
from clfadapt.sim.arm_loop import (
    COND_G_CAP,
    SETTLE_LN,
    ArmSettings,
    acceleration_gain,
    authority_kappa,
    check_run,
    clf_scale,
    feedback_G,
    feedback_metric,
    omega_rule,
    simulate_arm,
)
from clfadapt.taskspace.law_nd import TaskSpaceLawND
from tests.test_mjcf import _millimetre_model
from tests.test_unseen_arms import Q0, light_wrist


def _sontag(a: float, beta: float) -> float:
    rr = math.hypot(a, beta)
    return (a + rr) / beta if a >= 0.0 else beta / (rr - a)


def _inputs(rng: np.random.Generator, m: int, k: int):
    J = rng.normal(size=(k, m))
    A = rng.normal(size=(m, m))
    M = A @ A.T + 0.1 * np.eye(m)
    X1, X2 = 0.01 * rng.normal(size=m), 0.01 * rng.normal(size=m)
    xd, xdd = rng.normal(size=m), rng.normal(size=m)
    bias, ch = rng.normal(size=m), rng.normal(size=(m, m))
    return X1, X2, xd, xdd, M, J, bias, ch


def _tau_ff(law: TaskSpaceLawND, X2, xd, xdd, M, J, bias, ch, eff, stuck):
    DJ = eff[:, None] * J
    F = M @ xdd + bias + ch @ (X2 + xd) - J.T @ stuck
    return DJ @ np.linalg.solve(DJ.T @ DJ, F), DJ


@pytest.mark.parametrize("seed", range(6))
def test_the_feedback_identity_on_random_inputs(seed: int) -> None:
    """L_g V . tau_fb = -p beta', beta' = c |v2|^2, and a + L_g V . tau_fb = -sqrt(a^2 +
    beta'^2) (W' of Theorem 1), with health d, stuck torques, the robust term and the
    friction cover; the task force of tau_fb is -p c M v2 (the same rate in every
    direction); a is the input metric's a."""
    rng = np.random.default_rng(seed)
    m, k = (2, 3) if seed % 2 else (3, 6)
    X1, X2, xd, xdd, M, J, bias, ch = _inputs(rng, m, k)
    eff = rng.uniform(0.3, 1.0, k)
    stuck = np.where(rng.uniform(size=k) < 0.3, rng.normal(size=k), 0.0)
    fr = (rng.normal(size=(k, m)), rng.uniform(0.0, 0.5, k))
    c = float(rng.uniform(0.1, 50.0))
    kw = {"m": m, "scale": float(rng.uniform(0.1, 3.0)), "omega": 2.0,
          "effectiveness": eff, "stuck": stuck}
    law = TaskSpaceLawND(**kw, acceleration_gain=c)
    ref = TaskSpaceLawND(**kw)
    out = law(X1, X2, xd, xdd, M, J, bias, ch, friction=fr)
    v2 = 2.0 * (law.P @ np.concatenate((X1, X2)))[m:]
    tff, DJ = _tau_ff(law, X2, xd, xdd, M, J, bias, ch, eff, stuck)
    fb = out.tau - tff
    lgv = DJ @ np.linalg.solve(M, v2)
    beta = c * float(v2 @ v2)
    assert out.beta == pytest.approx(beta, rel=1e-12)
    assert out.a == ref(X1, X2, xd, xdd, M, J, bias, ch, friction=fr).a  # a: the same
    p = _sontag(out.a, beta)
    np.testing.assert_allclose(lgv @ fb, -p * beta, rtol=1e-9)
    np.testing.assert_allclose(out.a + lgv @ fb, -math.hypot(out.a, beta), rtol=1e-9)
    np.testing.assert_allclose(J.T @ (eff * fb), -p * c * (M @ v2), rtol=1e-9, atol=1e-12)


def test_the_gain_cap_and_the_ball_in_the_acceleration_metric() -> None:
    """Near the target the friction cover's gain grows like 1/|X|; capped, p = max(p_0,
    cap) with beta' (p_0: the gain without the cover). Lin and Sontag's ball: |tau| <= B
    always, and where it does not saturate a + L_g V . tau_fb < 0."""
    rng = np.random.default_rng(11)
    m, k, c = 3, 5, 7.0
    X1, X2, xd, xdd, M, J, bias, ch = _inputs(rng, m, k)
    X1, X2, xd = 1e-6 * X1, 1e-6 * X2, np.zeros(m)
    fr = (rng.normal(size=(7, m)), np.full(7, 0.01))
    kw = {"m": m, "scale": 1.0, "omega": 2.0, "robust": "none", "acceleration_gain": c}
    free = TaskSpaceLawND(**kw)(X1, X2, xd, xdd, M, J, bias, ch, friction=fr)
    capped = TaskSpaceLawND(**kw, gain_cap=2.0)(X1, X2, xd, xdd, M, J, bias, ch, friction=fr)
    ones = np.ones(k)
    tff, DJ = _tau_ff(None, X2, xd, xdd, M, J, bias, ch, ones, np.zeros(k))
    v2 = 2.0 * (TaskSpaceLawND(**kw).P @ np.concatenate((X1, X2)))[m:]
    lgv = DJ @ np.linalg.solve(M, v2)
    beta = c * float(v2 @ v2)
    p_free = -(lgv @ (free.tau - tff)) / beta
    p_cap = -(lgv @ (capped.tau - tff)) / beta
    p0 = _sontag(float(capped.a - 0.01 * np.abs(fr[0] @ np.linalg.solve(M, v2)).sum()), beta)
    assert p_free > 100.0 * 2.0
    assert p_cap == pytest.approx(max(2.0, p0), rel=1e-9)
    for seed in range(20):
        r = np.random.default_rng(100 + seed)
        args = _inputs(r, m, k)
        B = float(r.uniform(0.5, 50.0))
        law = TaskSpaceLawND(m=m, omega=2.0, bound=B, acceleration_gain=c, feedforward=False)
        out = law(*args)
        assert np.linalg.norm(out.tau) <= B * (1.0 + 1e-12)
        v2 = 2.0 * (law.P @ np.concatenate(args[:2]))[m:]
        lgv = args[5] @ np.linalg.solve(args[4], v2)
        if not out.saturated:
            assert out.a + lgv @ out.tau < 0.0


def test_refusals_and_the_rule_for_c(tmp_path: Path) -> None:
    with pytest.raises(ConfigurationError, match="acceleration metric's gain c must be"):
        TaskSpaceLawND(m=3, acceleration_gain=0.0)
    with pytest.raises(ConfigurationError, match="feedback metric must be one of"):
        feedback_metric(np.eye(3), "velocity")
    G = np.diag([1.0, 4.0, 1.01 * COND_G_CAP])
    assert feedback_metric(G, "auto") == "acceleration"
    assert feedback_metric(np.diag([1.0, 2.0, COND_G_CAP]), "auto") == "input"
    sigma, dt = clf_scale(G, 0.002), 0.002
    c = acceleration_gain(sigma, dt)
    assert c == pytest.approx(float(np.max(np.linalg.eigvalsh(G))), rel=1e-12)  # lambda_max
    assert 2.0 * c * sigma * 3.0 * dt == pytest.approx(0.5, rel=1e-12)  # 1 - kappa per step
    np.testing.assert_array_equal(feedback_G(G, "input", sigma, dt), G)
    np.testing.assert_allclose(feedback_G(G, "acceleration", sigma, dt), c * np.eye(3))
    p = tmp_path / "arm.xml"
    p.write_text(light_wrist(wrist_mass=1.0, fl=0.0))
    robot = from_mjcf(p, ee="tip", q0=Q0)
    with pytest.raises(ConfigurationError, match="the paper's law has no CLF scale from dt"):
        simulate_arm(robot, ArmSettings(duration=0.01, clf="paper",
                                        feedback_metric="acceleration"))
    with pytest.raises(ConfigurationError, match="a peer controller has no Sontag feedback"):
        simulate_arm(robot, ArmSettings(duration=0.01, peer="computed-torque",
                                        feedback_metric="acceleration"))
    assert main(["--feedback-metric", "acceleration", "--duration", "0.1", "--no-record"]) == 2


def _wrist(tmp_path: Path, name: str = "arm.xml", **kw):
    p = tmp_path / name
    p.write_text(light_wrist(**kw))
    return from_mjcf(p, ee="tip", q0=Q0)


def _cond(robot) -> float:
    robot.set_start(robot.data)
    st = robot.state(robot.data)
    Li = np.linalg.inv(st.M)
    ev = np.linalg.eigvalsh(Li @ st.J.T @ st.J @ Li)
    return float(ev[-1] / ev[0])


def test_a_light_wrist_settles_in_the_acceleration_metric_only(tmp_path: Path) -> None:
    """cond(G) = 145 (a 1 kg wrist on a heavy shoulder), no dry friction, dt = 0.5 ms, 1 s:
    the input metric is still at half the offset (its sliding mode: 5.9 s to 2%); the
    acceleration metric settles to 2% within its predicted time, W never rising while V
    holds more than 1% of it (near rest, by at most 1e-5 of its largest value). The run
    takes the compiled step (the arm kernel's acceleration metric)."""
    robot = _wrist(tmp_path, wrist_mass=1.0, fl=0.0, dt=0.0005)
    assert _cond(robot) > 100.0
    s_in = ArmSettings(duration=1.0, feedback_metric="input")
    s_acc = ArmSettings(duration=1.0, feedback_metric="acceleration")
    a, b = simulate_arm(robot, s_in), simulate_arm(robot, s_acc, compiled="wait")
    ea, eb = (np.linalg.norm(r.x[:, :3], axis=1) for r in (a, b))
    assert ea[-1] > 0.4 * ea[0]
    t_pred = check_run(robot, s_acc).t_settle
    out = np.nonzero(eb > 0.02 * eb[0])[0]
    assert b.status == "completed" and b.t[out[-1] + 1] < t_pred < 0.5
    assert eb[-1] < 0.002 * eb[0]
    dW = np.diff(b.W)
    moving = b.V[:-1] > 0.01 * b.W[:-1]  # V holds more than 1% of W
    assert moving[:100].all() and dW[moving].max() <= 0.0  # W never rises there
    # near rest W is the adaptation's share: the sampled cross term w . Ctilde u moves it
    # by steps measured at 2.6e-6 of W's largest value
    assert dW.max() <= 1e-5 * b.W.max()
    assert b.meta["loop"] == "compiled"
    assert b.meta["feedback_metric"] == "acceleration" and "feedback_metric" not in a.meta


def test_the_first_command_fits_the_actuators(tmp_path: Path) -> None:
    """authority_kappa: at the start of a regulation (X2 = 0, p = 1) the least-norm command
    u_ff + k_v^2 h reaches the share on its binding motor exactly (no null-space posture:
    it would add its own share); with a share that does not bind, kappa itself."""
    robot = _wrist(tmp_path, wrist_mass=1.0, fl=0.0)
    s = ArmSettings(duration=0.004, feedback_metric="acceleration", posture=0.0)
    robot.set_start(robot.data)
    st = robot.state(robot.data)
    off = -np.array([0.05, -0.02, 0.0])
    ke = authority_kappa(st, off, 0.002, 0.5, 1.0, robot.limited)
    assert ke < 0.5
    res = simulate_arm(robot, s)
    assert np.abs(res.tau[0]).max() == pytest.approx(1.0, rel=1e-9)
    assert not res.saturated[0]
    assert res.meta["omega"] == pytest.approx(0.3 * ke / 0.002, rel=1e-12)
    assert authority_kappa(st, 1e-6 * off, 0.002, 0.5, 1.0, robot.limited) == 0.5
    assert check_run(robot, s).t_settle == pytest.approx(3.0 * SETTLE_LN / res.meta["omega"])


def test_the_dry_friction_prediction_in_the_acceleration_metric(tmp_path: Path) -> None:
    """At rest the law's force is -K X1, K = (2 sigma omega / kappa) c Lambda (the gain
    cap's p = 1 / kappa on the task force -p c Lambda v2): the stall radius max |K^-1 z|
    over the friction zonotope's vertices, recomputed here from the plant, linear in the
    frictionloss, and far below the input metric's on the same arm."""
    import itertools

    robot = _wrist(tmp_path, fl=0.01)
    s = ArmSettings(duration=20.0, feedback_metric="acceleration")
    _, r, _ = check_run(robot, s)
    _, r_in, _ = check_run(robot, ArmSettings(duration=20.0, feedback_metric="input"))
    robot.set_start(robot.data)
    st = robot.state(robot.data)
    Li = np.linalg.inv(st.M)
    G = Li @ st.J.T @ st.J @ Li
    dt = float(robot.model.opt.timestep)
    sigma = clf_scale(G, dt)
    ke = authority_kappa(st, -np.array([0.05, -0.02, 0.0]), dt, 0.5, 1.0, robot.limited)
    c = acceleration_gain(sigma, dt, ke)
    omega = omega_rule(np.eye(3), dt, ke)
    K = (2.0 * sigma * omega / 0.5) * c * st.M
    fl = robot.fric
    want = max(float(np.linalg.norm(np.linalg.solve(K, st.Jbar.T @ (fl * np.array(sg)))))
               for sg in itertools.product((-1.0, 1.0), repeat=fl.size))
    assert r == pytest.approx(want, rel=1e-9)
    _, r2, _ = check_run(_wrist(tmp_path, "b.xml", fl=0.02), s)
    assert r2 == pytest.approx(2.0 * r, rel=1e-9)
    assert r < r_in / 100.0


def test_gear_and_units_do_not_change_the_acceleration_metric(tmp_path: Path) -> None:
    """gear x 8 and ctrlrange / 8: the same run bit for bit; arm7 in millimetres: the same
    trajectory in scaled units (no dry friction), to 1e-9 of each signal's range."""
    import re

    xml = light_wrist(wrist_mass=1.0, fl=0.0)
    xml8 = re.sub(r'ctrlrange="-([0-9.]+) ([0-9.]+)"',
                  lambda mt: f'gear="8" ctrlrange="-{float(mt.group(1)) / 8!r} '
                             f'{float(mt.group(2)) / 8!r}"', xml)
    assert xml8 != xml
    s = ArmSettings(duration=0.3, feedback_metric="acceleration")
    runs = []
    for name, text in (("a.xml", xml), ("b.xml", xml8)):
        p = tmp_path / name
        p.write_text(text)
        runs.append(simulate_arm(from_mjcf(p, ee="tip", q0=Q0), s))
    assert runs[0].status == "completed"
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    np.testing.assert_array_equal(runs[0].tau, runs[1].tau)
    robot_m = from_mjcf(ARM7_XML, ee="ee", axes="xyz")
    robot_m.model.dof_frictionloss[:] = 0.0
    mm = _millimetre_model(robot_m.model)
    p = tmp_path / "arm7_mm.mjb"
    mujoco.mj_saveModel(mm, str(p))
    robot_mm = from_mjcf(p, ee="ee", axes="xyz")
    a = simulate_arm(robot_m, ArmSettings(duration=0.3, target_offset=(0.05, -0.02, 0.0),
                                          feedback_metric="acceleration"))
    b = simulate_arm(robot_mm, ArmSettings(duration=0.3, target_offset=(50.0, -20.0, 0.0),
                                           stop_error=1000.0, feedback_metric="acceleration"))
    assert a.status == b.status == "completed"
    err = np.abs(b.x / 1000.0 - a.x) / np.abs(a.x).max(axis=0)
    assert err.max() <= 1e-9, err.max()
    assert b.meta["acceleration_gain"] == pytest.approx(a.meta["acceleration_gain"] * 1e6,
                                                       rel=1e-9)
