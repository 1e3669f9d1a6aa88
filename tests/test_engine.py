"""Tests of clfadapt.robots: task-space quantities against independent references."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from clfadapt import robots as E
from clfadapt.errors import (
    ConfigurationError,
    ModelError,
    ShapeError,
    SingularConfigurationError,
)

# EE positions [m] (absolute; home is the origin) spread over the well-conditioned workspace.
CONFIGS = [(0.0, 0.0), (0.05, -0.02), (0.10, 0.05), (-0.08, -0.10), (0.02, 0.14)]
PAPER_J = np.array([[0.5, 0.2], [0.3, 0.5]])


@pytest.fixture()
def pm() -> E.ManipulatorView:
    m = E.load_model(E.PLANAR_PM_XML, E.PLANAR_PM_NAMES)
    d = mujoco.MjData(m)
    view = E.ManipulatorView(m, d)
    view.reset()
    return view


def frictionless_pm() -> E.ManipulatorView:
    """A model copy with the active-joint friction (Coulomb and viscous) switched off."""
    m = E.load_model(E.PLANAR_PM_XML)
    m.dof_frictionloss[:] = 0.0
    m.dof_damping[:] = 0.0
    return E.ManipulatorView(m, mujoco.MjData(m), cond_max=math.inf)


def joint_qpos(view: E.ManipulatorView, pos: np.ndarray) -> np.ndarray:
    """(8,) qpos from the analytic IK (independent of the engine's Jacobians)."""
    qa, qp = view.inverse_kinematics(pos)
    q = np.zeros(view.model.nq)
    q[view._aqpos] = qa
    q[view._pqpos] = qp
    q[view._eeqpos] = np.asarray(pos) - view._ee_off
    return q


# ----- paper plant -----------------------------------------------------------------------
def test_paper_plant_J_is_printed_J_and_M_is_identity() -> None:
    m = E.load_model(E.PAPER_PLANT_XML, E.PAPER_PLANT_NAMES)
    d = mujoco.MjData(m)
    view = E.PaperPlantView(m, d)
    view.set_task_state((5.0, -2.0), (0.3, -0.1))
    mujoco.mj_step1(m, d)
    s = view.state()
    np.testing.assert_array_equal(s.J, PAPER_J)
    np.testing.assert_array_equal(s.M, np.eye(2))
    np.testing.assert_array_equal(s.bias, np.zeros(2))
    np.testing.assert_allclose(s.x1, (5.0, -2.0), atol=1e-15)
    np.testing.assert_allclose(s.x2, (0.3, -0.1), atol=1e-15)
    assert view.last_cond == pytest.approx(np.linalg.cond(PAPER_J), rel=1e-12)


def test_paper_plant_generalized_force_is_JT_tau_plus_f() -> None:
    m = E.load_model(E.PAPER_PLANT_XML)
    d = mujoco.MjData(m)
    view = E.PaperPlantView(m, d, target=(1.0, 1.0))
    view.set_task_state((5.0, -2.0))
    tau = np.array([0.7, -1.3])
    f = np.array([0.25, 0.5])
    mujoco.mj_step1(m, d)
    s = view.state()
    np.testing.assert_allclose(s.x1, (4.0, -3.0), atol=1e-15)
    view.apply(tau)
    view.apply_task_force(f)
    mujoco.mj_step2(m, d)
    np.testing.assert_allclose(d.qfrc_actuator, PAPER_J.T @ tau, atol=1e-15)
    np.testing.assert_allclose(d.qacc, PAPER_J.T @ tau + f, atol=1e-12)


# ----- manipulator: kinematics -----------------------------------------------------------
@pytest.mark.parametrize("pos", CONFIGS)
def test_J_matches_central_fd_of_analytic_ik(pm: E.ManipulatorView, pos: tuple) -> None:
    pm.set_task_state(pos)
    mujoco.mj_step1(pm.model, pm.data)
    J = pm.state().J.copy()
    h = 1e-6
    fd = np.zeros((3, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        qa_p, _ = pm.inverse_kinematics(np.asarray(pos) + e)
        qa_m, _ = pm.inverse_kinematics(np.asarray(pos) - e)
        fd[:, j] = (qa_p - qa_m) / (2 * h)
    err = np.abs(J - fd).max() / np.abs(J).max()
    assert err < 1e-8, f"J vs FD of IK: relative error {err:.2e} at {pos}"
    # the fast path agrees with the generic pseudo-inverse null space
    np.testing.assert_allclose(J, pm.null_space()[pm.active_dofs], rtol=0, atol=1e-12)


@pytest.mark.parametrize("pos", CONFIGS)
def test_M_task_matches_kinetic_energy(pm: E.ManipulatorView, pos: tuple) -> None:
    rng = np.random.default_rng(7)
    pm.set_task_state(pos)
    mujoco.mj_step1(pm.model, pm.data)
    Mt = pm.state().M.copy()
    Mfull = np.zeros((pm.model.nv, pm.model.nv))
    mujoco.mj_fullM(pm.model, pm.data, Mfull)
    h = 1e-6
    for _ in range(3):
        xd = rng.normal(size=2)
        # joint velocities by central differences of the IK along xd (not from S)
        qvel = (joint_qpos(pm, np.asarray(pos) + h * xd) - joint_qpos(pm, np.asarray(pos) - h * xd))
        qvel /= 2 * h
        ke_task = 0.5 * xd @ Mt @ xd
        ke_joint = 0.5 * qvel @ Mfull @ qvel
        assert ke_task == pytest.approx(ke_joint, rel=1e-8)
    np.testing.assert_allclose(Mt, Mt.T, atol=1e-14)
    assert np.all(np.linalg.eigvalsh(Mt) > 0)


def test_bias_matches_mj_jacDot_reference(pm: E.ManipulatorView) -> None:
    """bias = S^T (qfrc_bias + M Sdot xd), Sdot xd from MuJoCo's Jacobian derivative."""
    m, d = pm.model, pm.data
    nv = m.nv
    rng = np.random.default_rng(3)
    for pos in CONFIGS[1:]:
        pm.set_task_state(pos, rng.uniform(-0.5, 0.5, 2))
        mujoco.mj_step1(m, d)
        bias = pm.state().bias.copy()
        S = pm.null_space()
        jc = d.efc_J[: d.nefc * nv].reshape(d.nefc, nv)[pm._rows_xy]
        jdot_qd = np.zeros(6)
        jp = np.zeros((3, nv))
        ee = m.site("ee").id
        for i in range(3):
            tip = m.site(f"tip_{i + 1}").id
            mujoco.mj_jacDot(m, d, jp, None, d.site_xpos[tip], m.site_bodyid[tip])
            jdot_qd[2 * i : 2 * i + 2] = (jp @ d.qvel)[:2]
            mujoco.mj_jacDot(m, d, jp, None, d.site_xpos[ee], m.site_bodyid[ee])
            jdot_qd[2 * i : 2 * i + 2] -= (jp @ d.qvel)[:2]
        dep = [q for q in range(nv) if q not in pm.ee_dofs]
        sdx = np.zeros(nv)
        sdx[dep] = -np.linalg.solve(jc[:, dep], jdot_qd)
        Mfull = np.zeros((nv, nv))
        mujoco.mj_fullM(m, d, Mfull)
        ref = S.T @ (d.qfrc_bias + Mfull @ sdx)
        np.testing.assert_allclose(bias, ref, rtol=1e-9, atol=1e-12)


def test_state_after_step1_equals_state_after_forward(pm: E.ManipulatorView) -> None:
    m, d = pm.model, pm.data
    pm.set_task_state((0.05, -0.02), (0.2, 0.1))
    mujoco.mj_forward(m, d)
    a = [np.array(x) for x in pm.state()]
    mujoco.mj_step1(m, d)
    b = [np.array(x) for x in pm.state()]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_state_arrays_are_read_only_views_overwritten_in_place(pm: E.ManipulatorView) -> None:
    mujoco.mj_step1(pm.model, pm.data)
    s1 = pm.state()
    with pytest.raises(ValueError):
        s1.x1[0] = 1.0
    pm.set_task_state((0.05, -0.02))
    s2 = pm.state()
    assert s2.x1 is s1.x1
    np.testing.assert_allclose(s1.x1, (0.05, -0.02), atol=1e-12)


# ----- manipulator: dynamics -------------------------------------------------------------
def test_acceleration_prediction_under_random_inputs() -> None:
    """M^-1 (J^T tau - bias + f) against the simulated EE acceleration (FD of velocity).

    Tolerance: the connect is soft; at zero violation it lets (1 - d0) = 1e-3 of the
    unconstrained acceleration through (solimp d0 = 0.999), which is the expected size of
    the error; measured median 8e-5, 95th percentile ~1e-3.
    """
    view = frictionless_pm()
    m, d = view.model, view.data
    dt = m.opt.timestep
    rng = np.random.default_rng(0)
    view.set_task_state((0.03, -0.02), (0.2, -0.3))
    errs = []
    for k in range(1000):
        mujoco.mj_step1(m, d)
        s = view.state()
        if k % 50 == 0:
            tau_r = rng.uniform(-0.3, 0.3, 3)
            f = rng.uniform(-1.0, 1.0, 2)
        tau = tau_r + s.J @ (-5.0 * s.x1 - 1.0 * s.x2)
        pred = np.linalg.solve(s.M, s.J.T @ tau - s.bias + f)
        v0 = s.x2.copy()
        view.apply(tau)
        view.apply_task_force(f)
        mujoco.mj_step2(m, d)
        sim = (d.qvel[view.ee_dofs] - v0) / dt
        errs.append(np.linalg.norm(pred - sim) / np.linalg.norm(sim))
    e = np.array(errs)
    assert np.median(e) < 1e-3, f"median relative error {np.median(e):.2e}"
    assert np.percentile(e, 95) < 1e-2, f"95th percentile {np.percentile(e, 95):.2e}"


def test_velocity_terms_need_sdot() -> None:
    """Coasting (tau = 0): the acceleration is all bias; dropping S^T M Sdot xd fails."""
    view = frictionless_pm()
    m, d = view.model, view.data
    rng = np.random.default_rng(1)
    for _ in range(4):
        view.set_task_state(rng.uniform(-0.08, 0.08, 2), rng.uniform(-0.5, 0.5, 2))
        mujoco.mj_step1(m, d)
        s = view.state()
        pred = np.linalg.solve(s.M, -s.bias)
        no_sdot = np.linalg.solve(s.M, -view.null_space().T @ d.qfrc_bias)
        mujoco.mj_step2(m, d)
        sim = d.qacc[view.ee_dofs]
        assert np.linalg.norm(pred - sim) < 1e-2 * np.linalg.norm(sim)
        assert np.linalg.norm(no_sdot - sim) > 0.5 * np.linalg.norm(sim)


# ----- singularities ---------------------------------------------------------------------
def test_unreachable_target_raises(pm: E.ManipulatorView) -> None:
    with pytest.raises(SingularConfigurationError, match=r"unreachable or singular for chain"):
        pm.set_task_state((0.3, 0.0))
    with pytest.raises(SingularConfigurationError, match=r"stretched"):
        E.planar_pm_ik((0.3, 0.0), pm.bases, pm.l1, pm.l2, pm.branch)


def test_near_singular_state_raises_and_names_configuration(pm: E.ManipulatorView) -> None:
    near = (0.1745, 0.0)  # 0.15 mm inside the stretched-chain boundary along +x
    assert pm.cond_at(near) > E.DEFAULT_COND_MAX
    q_before = pm.data.qpos.copy()
    with pytest.raises(SingularConfigurationError, match=r"EE \(0\.1745, .*cond\(J\) = .* >"):
        pm.set_task_state(near)
    np.testing.assert_array_equal(pm.data.qpos, q_before)  # left unchanged
    pm.cond_max = math.inf
    pm.set_task_state(near)
    mujoco.mj_step1(pm.model, pm.data)
    pm.state()
    pm.cond_max = E.DEFAULT_COND_MAX
    with pytest.raises(SingularConfigurationError, match=r"cond\(J\) = [0-9.e+]+ > cond_max = 10"):
        pm.state()


def test_cond_closed_form_matches_numpy() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        J = rng.normal(size=(3, 2))
        G = J.T @ J
        assert E.cond_2col(G[0, 0], G[0, 1], G[1, 1]) == pytest.approx(np.linalg.cond(J), rel=1e-9)
    assert E.cond_2col(1.0, 1.0, 1.0) == math.inf


# ----- placement, helpers ----------------------------------------------------------------
@pytest.mark.parametrize("pos", CONFIGS)
def test_set_task_state_closes_loop(pm: E.ManipulatorView, pos: tuple) -> None:
    vel = np.array([0.1, -0.2])
    pm.set_task_state(pos, vel)
    assert pm.loop_residual() < 1e-12
    np.testing.assert_allclose(pm.ee_position(), pos, atol=1e-12)
    d = pm.data
    jc = d.efc_J[: d.nefc * pm.model.nv].reshape(d.nefc, pm.model.nv)[pm._rows_xy]
    assert np.abs(jc @ d.qvel).max() < 1e-12  # velocity satisfies the loop constraints
    s = pm.state()
    np.testing.assert_allclose(s.x2, vel, atol=1e-15)
    pts = pm.chain_points()
    assert pts.shape == (3, 3, 2)
    np.testing.assert_allclose(pts[:, 0], pm.bases, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1), pm.l1, atol=1e-12)
    np.testing.assert_allclose(pts[:, 2], np.tile(pos, (3, 1)), atol=1e-12)


def test_apply_and_task_force(pm: E.ManipulatorView) -> None:
    d = pm.data
    pm.apply([0.1, -0.2, 0.3])
    np.testing.assert_array_equal(d.ctrl, [0.1, -0.2, 0.3])
    pm.apply_task_force([1.0, 2.0])
    pm.apply_task_force([0.5, -0.5])  # replaces, does not accumulate
    np.testing.assert_array_equal(d.qfrc_applied[pm.ee_dofs], [0.5, -0.5])
    assert np.count_nonzero(d.qfrc_applied) == 2
    with pytest.raises(ShapeError, match=r"tau must have shape \(3,\)"):
        pm.apply([1.0, 2.0])
    with pytest.raises(ShapeError, match=r"f must have shape \(2,\)"):
        pm.apply_task_force([1.0, 2.0, 3.0])


def test_friction_params_and_task_friction(pm: E.ManipulatorView) -> None:
    fp = pm.friction_params()
    np.testing.assert_array_equal(fp.coulomb, [0.05] * 3)
    np.testing.assert_array_equal(fp.viscous, [0.02] * 3)
    pm.set_task_state((0.05, -0.02), (0.1, 0.2))
    s = pm.state()
    qa = s.J @ s.x2
    np.testing.assert_allclose(qa, pm.data.qvel[pm.active_dofs], atol=1e-12)
    F = pm.task_friction()
    np.testing.assert_allclose(F, s.J.T @ (0.05 * np.sign(qa) + 0.02 * qa), atol=1e-15)
    pp = E.PaperPlantView(*(lambda m: (m, mujoco.MjData(m)))(E.load_model(E.PAPER_PLANT_XML)))
    np.testing.assert_array_equal(pp.friction_params().coulomb, [0.0, 0.0])


def test_ik_roundtrip_through_engine_kinematics(pm: E.ManipulatorView) -> None:
    m, d = pm.model, pm.data
    for pos in CONFIGS:
        d.qpos[:] = joint_qpos(pm, np.asarray(pos))
        mujoco.mj_kinematics(m, d)
        for i in range(3):
            np.testing.assert_allclose(d.site_xpos[m.site(f"tip_{i + 1}").id, :2], pos, atol=1e-12)


# ----- model errors ----------------------------------------------------------------------
def _robot_xml() -> str:
    return (E.MODELS_DIR / "planar_pm" / "planar_pm.xml").read_text()


def test_missing_file_raises(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match=r"MJCF file not found: .*nope\.xml"):
        E.load_model(tmp_path / "nope.xml")


def test_malformed_xml_raises_one_line(tmp_path: Path) -> None:
    p = tmp_path / "bad.xml"
    p.write_text(_robot_xml().replace("</worldbody>", ""))
    with pytest.raises(ModelError, match=r"cannot load MJCF .*bad\.xml") as exc:
        E.load_model(p)
    assert "\n" not in str(exc.value)
    p.write_text(_robot_xml().replace('mass="0.6"', 'mass="heavy"'))
    with pytest.raises(ModelError, match=r"cannot load MJCF") as exc:
        E.load_model(p)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize(
    ("old", "new", "missing"),
    [
        ('name="passive_2"', 'name="elbow_2"', "joint 'passive_2'"),
        ('<motor name="motor_3" joint="active_3" gear="1"/>', "", "actuator 'motor_3'"),
        ('"tip_3"', '"tip_three"', "site 'tip_3'"),
        ('name="loop_1"', 'name="closure_1"', "equality 'loop_1'"),
    ],
)
def test_model_lacking_names_raises(tmp_path: Path, old: str, new: str, missing: str) -> None:
    text = _robot_xml()
    assert old in text
    p = tmp_path / "robot.xml"
    p.write_text(text.replace(old, new))
    with pytest.raises(ModelError, match=rf"lacks {missing}"):
        E.load_model(p, E.PLANAR_PM_NAMES)
    m = E.load_model(p)
    with pytest.raises(ModelError, match=rf"model 'planar_pm' lacks {missing}"):
        E.ManipulatorView(m, mujoco.MjData(m))


def test_paper_plant_lacking_tendon_raises(tmp_path: Path) -> None:
    text = (E.MODELS_DIR / "paper_plant" / "paper_plant.xml").read_text()
    p = tmp_path / "pp.xml"
    p.write_text(text.replace('"tendon_2"', '"cable_2"'))
    m = E.load_model(p)
    with pytest.raises(ModelError, match=r"lacks tendon 'tendon_2'"):
        E.PaperPlantView(m, mujoco.MjData(m))


def test_sparse_jacobian_is_rejected(tmp_path: Path) -> None:
    p = tmp_path / "sparse.xml"
    p.write_text(_robot_xml().replace('jacobian="dense"', 'jacobian="sparse"'))
    m = E.load_model(p)
    with pytest.raises(ModelError, match=r"dense constraint Jacobian"):
        E.ManipulatorView(m, mujoco.MjData(m))


def test_state_before_forward_raises() -> None:
    for path, cls in ((E.PLANAR_PM_XML, E.ManipulatorView), (E.PAPER_PLANT_XML, E.PaperPlantView)):
        m = E.load_model(path)
        view = cls(m, mujoco.MjData(m))
        with pytest.raises(ConfigurationError, match=r"call mj_step1 or mj_forward first"):
            view.state()
