"""Independent references (issue 13): hand-computed values and closed-form solutions where other
tests compare the code with itself (fast path vs view method, recording vs npz of the same
run)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from clfadapt.io.recording import read_recording
from clfadapt.paper.constants import PAPER_C, PAPER_J, PAPER_P
from clfadapt.robots.planar_pm import PlanarPMProbe, planar_pm_ik
from clfadapt.run.runner import Outputs, run_case
from clfadapt.run.scenarios import Scenario, make_view
from clfadapt.taskspace.baselines import ComputedTorque


# -- the loop-closure residual: the largest gap, by hand -----------------------------------------
@pytest.fixture(scope="module")
def pm():  # type: ignore[no-untyped-def]
    view = make_view("manipulator")
    view.reset("home")
    view.set_task_state(view.target + np.array([0.01, -0.005]), np.zeros(2))
    return view


def _site(view, name: str) -> int:  # type: ignore[no-untyped-def]
    return int(view.model.site(name).id)


def test_loop_residual_is_the_largest_tip_gap(pm) -> None:  # type: ignore[no-untyped-def]
    """Move tip 2 by (3, -4, 0) * 0.1 mm and tip 1 by 0.1 mm: the residual is 0.5 mm, the
    largest of the three gaps (a min over chains would stay at the closed loop's ~1e-9 m).
    Both the view's method and the fast probe (PlanarPMProbe) are checked."""
    xpos = pm.data.site_xpos
    saved = xpos.copy()
    try:
        closed = pm.loop_residual()
        assert 0.0 <= closed < 1e-7
        probe = PlanarPMProbe(pm, 4, 1, False)
        arr = {"loop_residual": np.zeros(4)}
        probe.bind(arr)

        def record(i: int) -> None:  # what the engine loop does with a probe, per step
            if probe.snapshot is not None:
                rows, src = probe.snapshot
                rows[i] = src
            if probe.step is not None:
                probe.step(i)

        record(0)
        xpos[_site(pm, "tip_2")] += np.array([3e-4, -4e-4, 0.0])
        assert pm.loop_residual() == pytest.approx(5e-4, abs=2e-7)
        record(1)
        xpos[_site(pm, "tip_1")] += np.array([1e-4, 0.0, 0.0])
        assert pm.loop_residual() == pytest.approx(5e-4, abs=2e-7)
        record(2)
        xpos[_site(pm, "tip_3")] += np.array([0.0, 0.0, -2e-3])  # out of the plane counts too
        assert pm.loop_residual() == pytest.approx(2e-3, abs=2e-7)
        record(3)
        probe.finish(4)
        np.testing.assert_allclose(arr["loop_residual"], [closed, 5e-4, 5e-4, 2e-3],
                                   rtol=0, atol=2e-7)
    finally:
        xpos[:] = saved


def test_chain_points_are_the_analytic_ik(pm) -> None:  # type: ignore[no-untyped-def]
    """A_i, B_i = A_i + l1 (cos theta_i, sin theta_i) and the tip C from the analytic IK of
    the EE position, against what the view draws (from MuJoCo's kinematics)."""
    ee = pm.target + np.array([0.01, -0.005])
    th, _ = planar_pm_ik(ee, pm.bases, pm.l1, pm.l2, pm.branch)
    elbows = pm.bases + np.asarray(pm.l1).reshape(-1, 1) * np.column_stack((np.cos(th),
                                                                             np.sin(th)))
    pts = pm.chain_points()
    np.testing.assert_allclose(pts[:, 0], pm.bases, atol=1e-9)
    np.testing.assert_allclose(pts[:, 1], elbows, atol=1e-7)
    np.testing.assert_allclose(pts[:, 2], np.tile(ee, (3, 1)), atol=1e-7)
    np.testing.assert_allclose(pm.ee_position(), ee, atol=1e-9)


def test_set_task_state_at_home_is_the_home_keyframe() -> None:
    """The IK's elbow branches are the model's: placing the EE at home reproduces the MJCF's
    home keyframe joint angles (an independent reference: the model file), and a point 1 cm
    away moves every joint by less than 0.2 rad (the same assembly mode)."""
    view = make_view("manipulator")
    view.reset("home")
    home = view.data.qpos.copy()
    key = view.model.key("home").qpos
    np.testing.assert_allclose(home, key, atol=1e-12)
    view.set_task_state(view.home_position(), np.zeros(2))
    np.testing.assert_allclose(view.data.qpos, key, atol=1e-9)
    view.set_task_state(view.home_position() + np.array([0.01, 0.0]), np.zeros(2))
    assert np.max(np.abs(view.data.qpos - key)) < 0.2


# -- a recording against a closed-form solution ----------------------------------------------
def test_recording_follows_the_closed_form(tmp_path: Path) -> None:
    """Computed torque with the true C on the ode plant (delta = 0) makes each axis
    x(t) = (x0 + (v0 + w x0) t) exp(-w t). The .rrd's state, torque and V channels are checked
    against that solution (tau = J^-T (-Kp X1 - Kd X2 + C X2), V = X^T P X with
    A^T P + P A = -I), not against the npz of the same run."""
    w = 1.3
    C = PAPER_C["C2"]
    x0 = np.array([0.8, -0.4, 0.5, 0.3])
    sc = Scenario(case="C2", duration=1.5, x0=x0)
    rrd = tmp_path / "ct.rrd"
    ctrl = ComputedTorque(c_true=C, kp=w * w, kd=2 * w)
    res, code = run_case(sc, Outputs(rrd=rrd), peer=ctrl, peer_name="computed-torque",
                         stdout=io.StringIO(), stderr=io.StringIO())
    assert code == 0 and res.completed
    rec = read_recording(rrd)
    t = rec["state/position/x"][0]
    np.testing.assert_allclose(t, np.arange(1501) * 1e-3, rtol=0, atol=1e-9)
    tt = t[:, None]
    p0, v0 = x0[:2], x0[2:]
    pos = (p0 + (v0 + w * p0) * tt) * np.exp(-w * tt)
    vel = (v0 - w * (v0 + w * p0) * tt) * np.exp(-w * tt)
    for j, name in enumerate(("x", "y")):
        np.testing.assert_allclose(rec[f"state/position/{name}"][1], pos[:, j], atol=1e-10)
        np.testing.assert_allclose(rec[f"state/velocity/{name}"][1], vel[:, j], atol=1e-10)
        assert np.array_equal(rec[f"state/position/{name}"][0], t)
    force = -w * w * pos - 2 * w * vel + vel @ C.T
    tau = np.linalg.solve(PAPER_J.T, force.T).T
    for j in range(2):
        np.testing.assert_allclose(rec[f"tau/tau{j + 1}"][1], tau[:, j], rtol=1e-9, atol=1e-9)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-w * w * np.eye(2), -2 * w * np.eye(2)]])
    P = solve_continuous_lyapunov(A.T, -np.eye(4))
    X = np.hstack((pos, vel))
    np.testing.assert_allclose(rec["lyapunov/V"][1], np.einsum("ni,ij,nj->n", X, P, X),
                               rtol=1e-9)
    for k, name in enumerate(("c11", "c12", "c21", "c22")):
        assert np.all(rec[f"c_hat/{name}"][1] == 0.0)  # no estimate
        assert np.all(rec[f"c_hat/{name}_true"][1] == C.flat[k])


def test_recording_of_prop1_satisfies_its_own_definitions(tmp_path: Path) -> None:
    """prop1 on the ode plant, 1 s: in the .rrd, V = X^T P X and W = V + 1/2 |Chat - C|_F^2
    (Gamma = 1) from the recorded X and Chat, beta = |L_g V|^2 = |J^T (2 (X1 + 3 X2))|^2
    (M = I), and at t = 0 (X2 = 0, Chat = 0) a = 0 and tau = -J w with w = 2 X1: the formulas
    of the paper notes, evaluated on the recorded channels."""
    rrd = tmp_path / "p1.rrd"
    C = PAPER_C["C1"]
    _, code = run_case(Scenario(duration=1.0), Outputs(rrd=rrd), stdout=io.StringIO(),
                         stderr=io.StringIO())
    assert code == 0
    rec = read_recording(rrd)
    X = np.column_stack([rec[f"state/{k}"][1] for k in ("position/x", "position/y",
                                                         "velocity/x", "velocity/y")])
    Ch = np.column_stack([rec[f"c_hat/{k}"][1] for k in ("c11", "c12", "c21", "c22")])
    V = np.einsum("ni,ij,nj->n", X, PAPER_P, X)
    np.testing.assert_allclose(rec["lyapunov/V"][1], V, rtol=1e-12)
    W = V + 0.5 * np.sum((Ch - C.reshape(-1)) ** 2, axis=1)
    np.testing.assert_allclose(rec["lyapunov/W"][1], W, rtol=1e-12)
    w = 2.0 * (X[:, :2] + 3.0 * X[:, 2:])
    np.testing.assert_allclose(rec["sontag/beta"][1], np.sum((w @ PAPER_J.T) ** 2, axis=1),
                               rtol=1e-10)
    assert rec["sontag/a"][1][0] == 0.0
    # a = 0: p_s = (0 + beta) / beta = 1, so tau(0) = -J w(0), w(0) = 2 X1(0) = (10, -4)
    np.testing.assert_allclose([rec["tau/tau1"][1][0], rec["tau/tau2"][1][0]],
                               -PAPER_J @ np.array([10.0, -4.0]), rtol=1e-12)
    assert np.all(np.diff(rec["lyapunov/W"][1]) < 1e-9)  # Theorem 1
