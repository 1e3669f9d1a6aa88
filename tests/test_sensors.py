"""Sensor stages (clfadapt.sim.sensors): what the controller sees, and x_meas in the log."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.planar_pm import planar_pm_fk, planar_pm_ik
from clfadapt.run.scenarios import Scenario, make_view, run_engine
from clfadapt.sim.sensors import EncoderSensor, GaussianNoise
from clfadapt.taskspace.state import TaskSpaceState


def test_gaussian_noise_has_its_stds_and_repeats_with_its_seed() -> None:
    a, b, c = GaussianNoise(1e-5, 1e-3, seed=7), GaussianNoise(1e-5, 1e-3, seed=7), \
        GaussianNoise(1e-5, 1e-3, seed=8)
    rows = np.array([a.measure(0.0, 1.0, 2.0, 3.0, 4.0) for _ in range(20_000)])
    assert rows.tolist() == [list(b.measure(0.0, 1.0, 2.0, 3.0, 4.0)) for _ in range(20_000)]
    assert rows[:10].tolist() != [list(c.measure(0.0, 1.0, 2.0, 3.0, 4.0)) for _ in range(10)]
    n = rows - [1.0, 2.0, 3.0, 4.0]
    # std within 3% (20000 samples: the std's relative error is 0.5%); mean within 4 sigma
    np.testing.assert_allclose(n.std(axis=0), [1e-5, 1e-5, 1e-3, 1e-3], rtol=0.03)
    assert np.all(np.abs(n.mean(axis=0)) < 4 * np.array([1e-5, 1e-5, 1e-3, 1e-3]) / math.sqrt(2e4))
    assert abs(np.corrcoef(n.T)[0, 2]) < 0.03  # independent axes
    assert GaussianNoise(0.0, 0.0).measure(0.0, 1.0, 2.0, 3.0, 4.0) == (1.0, 2.0, 3.0, 4.0)
    with pytest.raises(ConfigurationError, match="noise std must be finite and >= 0"):
        GaussianNoise(-1.0, 0.0)


def test_x_meas_is_what_the_controller_saw_and_x_stays_true() -> None:
    sc = Scenario(plant="mujoco", duration=0.3, noise=(0.01, 0.05), seed=3)
    inner = sc.controller()
    seen: list[list[float]] = []

    def ctrl(st: TaskSpaceState, c: np.ndarray) -> Any:
        seen.append([*st.x1.tolist(), *st.x2.tolist()])
        return inner(st, c)

    res = run_engine(sc, controller=ctrl)
    ideal = run_engine(Scenario(plant="mujoco", duration=0.3))
    np.testing.assert_array_equal(res.extras["x_meas"], np.array(seen))
    noise = res.extras["x_meas"] - res.x
    ref = GaussianNoise(0.01, 0.05, seed=3)  # the same stream
    np.testing.assert_allclose(noise, [np.subtract(ref.measure(0, 0, 0, 0, 0), 0)
                                       for _ in range(len(res.t))], atol=1e-12)
    assert res.x[0].tolist() == ideal.x[0].tolist()  # x is the true state
    assert "x_meas" not in ideal.extras  # no sensor, no column
    assert not np.array_equal(res.x, ideal.x)


def _view_at(pos: np.ndarray) -> Any:
    view = make_view("manipulator")
    view.reset("home")
    view.set_task_state(np.asarray(pos, dtype=float))
    return view


def test_forward_kinematics_inverts_the_ik_and_is_least_squares(rng: np.random.Generator) -> None:
    view = make_view("manipulator")
    bases = [tuple(b) for b in view.bases.tolist()]
    l1, l2 = view.l1.tolist(), view.l2.tolist()
    home = tuple(view.home_position().tolist())
    for _ in range(30):
        p = np.array(home) + rng.uniform(-0.08, 0.08, 2)
        th, _ = planar_pm_ik(p, view.bases, view.l1, view.l2, view.branch)
        np.testing.assert_allclose(planar_pm_fk(th.tolist(), bases, l1, l2, home), p,
                                   atol=1e-12)
        # angles off by dq: to first order r_i = (J_i dC - dq_i) / |J_i| (J = d qpos_active /
        # d x at p, |J_i| = 1 / (l1 sin phi_i)), so the EE moves by the least-squares solution
        # of that weighted system, not by any one chain's answer
        view.set_task_state(p)
        J = view.state().J.copy()
        w = 1.0 / np.linalg.norm(J, axis=1)
        dq = rng.uniform(-1e-5, 1e-5, 3)
        c = np.array(planar_pm_fk((th + dq).tolist(), bases, l1, l2, home))
        lin = np.linalg.lstsq(J * w[:, None], dq * w, rcond=None)[0]
        np.testing.assert_allclose(c - p, lin, rtol=0, atol=1e-3 * np.linalg.norm(lin))
        assert np.linalg.norm(J @ lin - dq) > 0.0  # the three circles do not meet


def test_encoder_quantizes_and_its_velocity_is_the_stated_filter() -> None:
    view = _view_at(make_view("manipulator").home_position() + np.array([0.03, -0.01]))
    s = EncoderSensor(view, 4096, tau=0.02)
    x1x, x1y, vx, vy = s.measure(0.0, 0.0, 0.0, 0.0, 0.0)
    assert (vx, vy) == (0.0, 0.0)  # v_0 = 0
    true = view.ee_position() - view.target
    err = math.hypot(x1x - true[0], x1y - true[1])
    step = 0.22 * 2 * math.pi / 4096  # one count at the elbow
    assert 0.0 < err < 2 * step  # quantized (not exact), by about a count
    # the filter: move the EE by d and read again at h = 1 ms
    sp, sv = s.noise_level()
    view2 = _view_at(view.ee_position() + np.array([2e-3, 0.0]))
    s.view = view2  # same sensor state, new joint angles
    p2x, p2y, vx, vy = s.measure(1e-3, 0.0, 0.0, 0.0, 0.0)
    k = 1e-3 / (0.02 + 1e-3)
    assert vx == pytest.approx(k * (p2x - x1x) / 1e-3, rel=1e-12)
    assert vy == pytest.approx(k * (p2y - x1y) / 1e-3, rel=1e-12, abs=1e-15)
    # stated noise level: one count's std through the LS map at home, and the filter's gain
    home = make_view("manipulator")
    home.reset("home")
    J = home.state().J
    sq = 2 * math.pi / 4096 / math.sqrt(12)
    assert sp == pytest.approx(sq * math.sqrt(max(np.linalg.eigvalsh(np.linalg.inv(J.T @ J)))),
                               rel=1e-9)
    alpha = 0.02 / 0.021
    assert sv == pytest.approx(sp * math.sqrt(2 / (1 + alpha)) / 0.021, rel=1e-12)


def test_encoder_noise_level_matches_white_rounding_in_a_moving_run() -> None:
    """While the joints move by many counts per sample the rounding error is white with the
    stated std (here: the position's, over the first, fast second of a run)."""
    sc = Scenario(plant="manipulator", duration=1.0, encoder=2**16, encoder_tau=0.0)
    res = run_engine(sc)
    sp, _ = EncoderSensor(make_view("manipulator"), 2**16, 0.0).noise_level()
    err = (res.extras["x_meas"] - res.x)[:, :2]
    assert res.completed
    assert 0.3 * sp < float(err.std()) < 1.5 * sp
    assert float(np.abs(err).max()) < 6 * sp


def test_encoder_needs_the_manipulator() -> None:
    with pytest.raises(ConfigurationError, match="plant 'manipulator' only"):
        EncoderSensor(make_view("mujoco"), 4096)
    with pytest.raises(ConfigurationError, match="integer >= 4"):
        EncoderSensor(make_view("manipulator"), 2)
