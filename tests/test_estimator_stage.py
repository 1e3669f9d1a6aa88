"""The estimator stage (clfadapt.sim.estimator_stage) against plain numpy: its prediction
a = M^-1 F_pred(clamp(tau)) for a peer (J^T tau - bias) and for the one law (its model:
J^T (D tau + s) - bias - J^T f_nom(J u) - Chat u), its residual M d^ from the fast filter; and
the run builder's wiring of a tracking run with a Kalman filter (clfadapt.run.imperfections)."""

from __future__ import annotations

import math

import numpy as np

from clfadapt.sim.estimator_stage import make_estimator
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.law import TaskSpaceLaw
from clfadapt.taskspace.state import TaskSpaceState

M = np.array([[2.0, 0.6], [0.6, 1.5]])
J = np.array([[1.0, 0.2], [-0.4, 1.1], [0.7, -0.9]])
BIAS = np.array([0.3, -0.2])
LIM = 0.5
TAU = [0.9, -0.8, 0.1]  # one above, one below the limit
CLIPPED = np.clip(TAU, -LIM, LIM)


def _stage(detect: bool = False):
    return make_estimator(1e-3, (1e-5, 1e-3), True, limit=LIM, detect=detect)


def test_peer_prediction_is_minv_of_the_rigid_body_force() -> None:
    st = _stage()
    st.predict(object(), TAU, M.tolist(), J.tolist(), BIAS.tolist(), (0.0, 0.0, 0.0, 0.0))
    np.testing.assert_allclose((st.ax, st.ay), np.linalg.solve(M, J.T @ CLIPPED - BIAS),
                               rtol=1e-12)


def test_law_prediction_is_minv_of_its_model() -> None:
    fr = FrictionModel(np.array([0.05, 0.04, 0.03]), np.array([0.01, 0.02, 0.0]), v_eps=0.05)
    d, s = np.array([1.0, 0.5, 0.0]), np.array([0.0, 0.0, 0.07])
    law = TaskSpaceLaw(friction=fr, effectiveness=d, stuck=s, feedforward=True)
    law.keep_mismatch = True
    C = np.array([[0.4, -0.1], [0.2, 0.3]])
    x2, vd = np.array([0.02, -0.01]), np.array([0.03, 0.05])
    law(TaskSpaceState(np.array([0.01, 0.02]), x2, M, J, BIAS), C, vd, (0.1, -0.2))
    st = _stage()
    st.predict(law, TAU, M.tolist(), J.tolist(), BIAS.tolist(), tuple(C.reshape(-1)))
    u = x2 + vd
    qd = J @ u
    f_nom = fr.coulomb * np.tanh(qd / fr.v_eps) + fr.viscous * qd
    F = J.T @ (d * CLIPPED + s) - BIAS - J.T @ f_nom - C @ u
    np.testing.assert_allclose((st.ax, st.ay), np.linalg.solve(M, F), rtol=1e-12)


def test_residual_is_M_times_the_fast_filters_disturbance() -> None:
    st = _stage(detect=True)
    st.predict(object(), TAU, M.tolist(), J.tolist(), BIAS.tolist(), (0.0, 0.0, 0.0, 0.0))
    a = np.array([st.ax, st.ay])
    d_true = np.array([0.8, -0.5])
    p, v = np.zeros(2), np.zeros(2)
    for _ in range(20):  # 20 ms of the true motion: the model's acceleration plus d_true
        st.estimate(*p, *v)
        st.predict(object(), TAU, M.tolist(), J.tolist(), BIAS.tolist(), (0.0,) * 4)
        v = v + 1e-3 * (a + d_true)
        p = p + 1e-3 * v
    d_fast = np.array(st.detect_kalman.disturbance())
    assert not np.allclose(d_fast, st.kalman.disturbance(), rtol=0.05)  # the two differ
    np.testing.assert_allclose(st.residual(), M @ d_fast, rtol=1e-12)


def test_tracking_run_wires_the_fast_filter_into_the_feedforward() -> None:
    from clfadapt.run import imperfections
    from clfadapt.run.scenarios import Scenario, friction_model, prepare_view
    from clfadapt.sim.stages import HiddenForce

    sc = Scenario(plant="manipulator", reference="circle:0.01,0.5", noise=(1e-5, 1e-3),
                  estimator="kalman", duration=0.1)
    view = prepare_view(sc)
    ctrl = sc.controller(friction=friction_model(sc, view))
    _, stages, _ = imperfections.engine_stages(
        sc, view, HiddenForce(sc.c_true(), sc.delta_profile(), math.inf))
    stage = stages.estimator
    imperfections.attach_estimator(ctrl, stage, True)
    assert ctrl.feedforward and ctrl.keep_mismatch  # the tracking form, feeding its model
    fast = stage.detect_kalman
    assert abs(fast.settle_time() - 0.025) < 1e-3 < abs(stage.kalman.settle_time() - 0.025)
    fast._dx, fast._dy = 0.3, -0.7  # what the feedforward cancels is the fast filter's d^
    assert ctrl.disturbance() == (0.3, -0.7)
