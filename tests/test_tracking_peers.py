"""The peers on a moving reference (clfadapt.taskspace.tracking_peers) and the task-space
Coriolis matrix they need (clfadapt.robots.coriolis)."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.io.tracking_metrics import tracking_metrics
from clfadapt.robots.coriolis import CoriolisProbe, coriolis_matrix
from clfadapt.run.scenarios import Scenario, friction_model, make_view, run, run_ode
from clfadapt.taskspace.tracking_peers import (
    AugmentedPD,
    TrackingComputedTorque,
    TrackingSlotineLi,
    make_tracking_peer,
)

EPS = np.finfo(float).eps


def test_coriolis_matrix_is_christoffel_mdot_minus_2c_is_skew(rng: np.random.Generator) -> None:
    """C_cor from the engine's bias (polarization) against M(x) differentiated along the
    motion: C_cor xdot = bias, and N = Mdot - 2 C_cor is skew (N + N^T = 0)."""
    view, aux = make_view("manipulator"), make_view("manipulator")
    probe = CoriolisProbe(view)
    h = 1e-6
    for _ in range(8):
        x, v = rng.uniform(-0.07, 0.07, 2), rng.normal(size=2) * 0.3
        view.set_task_state(view.target + x, v)
        st = view.state()
        C = np.array(coriolis_matrix(probe.symbols(), *v)).reshape(2, 2)
        np.testing.assert_allclose(C @ v, st.bias, rtol=1e-9, atol=1e-12)
        Ms = []
        for sgn in (1.0, -1.0):
            aux.set_task_state(aux.target + x + sgn * h * v)
            Ms.append(aux.state().M.copy())
        Mdot = (Ms[0] - Ms[1]) / (2 * h)
        N = Mdot - 2.0 * C
        assert np.max(np.abs(N + N.T)) < 1e-6 * np.max(np.abs(Mdot))
        assert np.max(np.abs(N - N.T)) > 1e-3 * np.max(np.abs(Mdot))  # and not trivially 0


def test_the_probe_leaves_the_live_data_alone() -> None:
    view = make_view("manipulator")
    view.set_task_state(view.target + np.array([0.02, -0.01]), (0.1, 0.05))
    before = (view.data.qpos.copy(), view.data.qvel.copy(), view.data.qfrc_bias.copy())
    CoriolisProbe(view).symbols()
    for a, b in zip(before, (view.data.qpos, view.data.qvel, view.data.qfrc_bias), strict=True):
        np.testing.assert_array_equal(a, b)


def test_velocity_map_equals_the_null_space(rng: np.random.Generator) -> None:
    view = make_view("manipulator")
    for _ in range(5):
        view.set_task_state(view.target + rng.uniform(-0.08, 0.08, 2))
        np.testing.assert_allclose(view.velocity_map(), view.null_space(), atol=1e-12)


def test_no_coriolis_on_the_point_mass() -> None:
    view = make_view("mujoco")
    view.set_task_state(view.target + np.array([1.0, 2.0]), (0.5, -0.3))
    assert CoriolisProbe(view).symbols() == (0.0,) * 6


def test_computed_torque_tracks_with_the_closed_form_error() -> None:
    """With the true C and delta = 0 the error obeys X1'' = -Kp X1 - Kd X2 exactly:
    x(t) = (x0 + (v0 + w x0) t) exp(-w t) on each axis (w = 2)."""
    sc = Scenario(case="C2", reference="circle:3,0.5", duration=4.0)
    res = run_ode(sc, controller=make_tracking_peer("computed-torque", 2.0, c_true=sc.c_true()))
    expect = (np.array([5.0, -2.0]) * (1 + 2.0 * res.t[:, None])) * np.exp(-2.0 * res.t[:, None])
    np.testing.assert_allclose(res.x[:, :2], expect, atol=1e-9)


def test_slotine_li_x2_W_is_a_lyapunov_function() -> None:
    """W = 1/2 s^T M s + 1/2 tr(Ctilde^T Gamma^-1 Ctilde) with W' = -s^T K_D s: non-increasing
    along the exact ODE (to RK4's error); on the manipulator without friction, where M varies
    and the engine's C_cor cancels 1/2 s^T Mdot s, W falls and its rises are the sample-and-
    hold's (they shrink like dt^3 when dt halves)."""
    sc = Scenario(case="C1", reference="circle:3,0.5", duration=6.0)
    res = run_ode(sc, controller=make_tracking_peer("slotine-li-x2", 2.0), error_estimate=True)
    assert np.all(np.diff(res.W) <= res.extras["w_err"][:-1] + 16 * EPS * np.abs(res.W[:-1]))
    rises = []
    for dt in (1e-3, 5e-4):
        sc = Scenario(plant="manipulator", reference="circle:0.05,1", x0=np.zeros(4),
                      duration=3.0, dt=dt, friction=False, compensate=False)
        res = run(sc, controller=make_tracking_peer("slotine-li-x2", 5.0, gamma=1e4))
        assert res.completed
        assert res.W.max() < (1 + 1e-5) * res.W[0] and res.W[-1] < 0.3 * res.W[0]
        rises.append(float(np.max(np.diff(res.W))))
    assert rises[0] < 1e-4 * res.W[0] and rises[1] < rises[0] / 4


def test_peers_on_the_manipulator_circle() -> None:
    """At one gain (omega = 5): the oracle and Slotine-Li track to tenths of a millimetre,
    PD+ (no model of C) to millimetres; Slotine-Li learns C, the others do not adapt."""
    sc = Scenario(plant="manipulator", reference="circle:0.03,0.5", x0=np.zeros(4),
                  duration=10.0)
    got = {}
    fr = friction_model(sc, make_view("manipulator"))
    for name in ("computed-torque", "slotine-li", "pd"):
        ctrl = make_tracking_peer(name, 5.0, c_true=sc.c_true(), friction=fr, gamma=1e4)
        res = run(sc, controller=ctrl)
        assert res.completed, (name, res.message)
        got[name] = tracking_metrics(res)
    assert got["computed-torque"].rms_x1 < 0.2e-3
    assert got["slotine-li"].rms_x1 < 0.2e-3 and got["slotine-li"].c_err_rel < 0.1
    assert got["pd"].rms_x1 > 10 * got["slotine-li"].rms_x1


def test_make_tracking_peer() -> None:
    assert isinstance(make_tracking_peer("pd", 2.0), AugmentedPD)
    assert isinstance(make_tracking_peer("slotine-li"), TrackingSlotineLi)
    assert make_tracking_peer("slotine-li-x2").regressor == "xdot"
    ct = make_tracking_peer("computed-torque", c_true=np.eye(2))
    assert isinstance(ct, TrackingComputedTorque)
    with pytest.raises(ConfigurationError, match="peer 'ref10' has no tracking form"):
        make_tracking_peer("ref10")
    with pytest.raises(ConfigurationError, match="needs c_true"):
        make_tracking_peer("computed-torque")
    with pytest.raises(ConfigurationError, match="gain scale must be positive"):
        make_tracking_peer("pd", 0.0)
