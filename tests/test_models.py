"""Tests of the MJCF models: stated values, home keyframe, loop closure in simulation."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from clfadapt import robots as E

PM_ROBOT = E.MODELS_DIR / "planar_pm" / "planar_pm.xml"
PP_ROBOT = E.MODELS_DIR / "paper_plant" / "paper_plant.xml"

# Loop-closure bounds [m] (connect solref 0.002, solimp 0.999 0.9999; see the README).
# Near home (seed scenario, PD to home) the measured max is 3e-7 m: bound 1 um, 5e-6 of a
# link length. Wandering over most of the well-conditioned workspace (7-12 cm from home,
# cond(J) <= 1.8) under 0.6 N m random torques the measured max is 1.1e-6 m: bound 10 um.
# The MuJoCo default connect (solref 0.02) gives 4e-4 m and fails both.
LOOP_RESIDUAL_MAX = 1e-6
LOOP_RESIDUAL_MAX_WANDER = 1e-5


def warnings_total(d: mujoco.MjData) -> int:
    return sum(int(w.number) for w in d.warning)


# ----- loading / structure ---------------------------------------------------------------
@pytest.mark.parametrize(
    ("robot", "names"), [(PM_ROBOT, E.PLANAR_PM_NAMES), (PP_ROBOT, E.PAPER_PLANT_NAMES)]
)
def test_models_load_and_scene_includes_robot(robot, names) -> None:
    m_robot = E.load_model(robot, names)
    m_scene = E.load_model(robot.parent / "scene.xml", names)
    assert "include" in (robot.parent / "scene.xml").read_text()
    for attr in ("nq", "nv", "nu", "neq", "ntendon", "nbody", "nkey"):
        assert getattr(m_scene, attr) == getattr(m_robot, attr), attr
    np.testing.assert_array_equal(m_scene.qpos0, m_robot.qpos0)
    assert mujoco.mj_name2id(m_scene, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0
    assert mujoco.mj_name2id(m_scene, mujoco.mjtObj.mjOBJ_KEY, "home") >= 0
    for m in (m_robot, m_scene):
        np.testing.assert_array_equal(m.opt.gravity, 0.0)
        assert m.opt.timestep == 1e-3
        assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
        assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_planar_pm_stated_values() -> None:
    """The numbers models/planar_pm/README.md states."""
    m = E.load_model(E.PLANAR_PM_XML)
    view = E.ManipulatorView(m, mujoco.MjData(m))
    assert (m.nq, m.nv, m.nu, m.neq) == (8, 8, 3, 3)
    np.testing.assert_allclose(np.linalg.norm(view.bases, axis=1), 0.28, atol=1e-12)
    side = np.linalg.norm(view.bases - np.roll(view.bases, 1, axis=0), axis=1)
    np.testing.assert_allclose(side, 0.28 * math.sqrt(3), atol=1e-12)
    np.testing.assert_allclose(view.l1, 0.22, atol=1e-12)
    np.testing.assert_allclose(view.l2, 0.22, atol=1e-12)
    mass = {m.body(i).name: m.body_mass[i] for i in range(1, m.nbody)}
    for i in (1, 2, 3):
        assert mass[f"chain_{i}_proximal"] == pytest.approx(0.6)
        assert mass[f"chain_{i}_distal"] == pytest.approx(0.5)
    assert mass["end_effector"] == pytest.approx(0.1)
    act = view.active_dofs
    pas = view.passive_dofs
    np.testing.assert_array_equal(m.dof_frictionloss[act], 0.05)
    np.testing.assert_array_equal(m.dof_damping[act], 0.02)
    np.testing.assert_array_equal(m.dof_armature[act], 1e-3)
    np.testing.assert_array_equal(m.dof_frictionloss[pas], 0.0)
    np.testing.assert_array_equal(m.dof_damping[pas], 0.0)
    np.testing.assert_array_equal(m.eq_solref, [[0.002, 1.0]] * 3)
    np.testing.assert_array_equal(m.eq_solimp[:, :3], [[0.999, 0.9999, 0.001]] * 3)
    np.testing.assert_array_equal(m.actuator_gear[:, 0], 1.0)
    assert not m.actuator_ctrllimited.any()
    assert not mujoco.mj_isSparse(m)


def test_paper_plant_stated_values() -> None:
    m = E.load_model(E.PAPER_PLANT_XML)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert (m.nq, m.nv, m.nu, m.ntendon) == (2, 2, 2, 2)
    J = np.zeros((2, 2))
    for t in range(2):
        for k in range(m.ten_J_rownnz[t]):
            J[t, m.ten_J_colind[m.ten_J_rowadr[t] + k]] = d.ten_J[m.ten_J_rowadr[t] + k]
    np.testing.assert_array_equal(J, [[0.5, 0.2], [0.3, 0.5]])
    M = np.zeros((2, 2))
    mujoco.mj_fullM(m, d, M)
    np.testing.assert_array_equal(M, np.eye(2))
    np.testing.assert_array_equal(m.tendon_frictionloss, 0.0)
    np.testing.assert_array_equal(m.tendon_damping, 0.0)
    np.testing.assert_array_equal(m.actuator_gear[:, 0], 1.0)
    assert not m.actuator_ctrllimited.any()
    assert not m.actuator_forcelimited.any()
    np.testing.assert_array_equal(m.key("paper_initial").qpos, [5.0, -2.0])


# ----- home keyframe ---------------------------------------------------------------------
def test_home_keyframe_at_triangle_centre_well_conditioned() -> None:
    m = E.load_model(E.PLANAR_PM_XML)
    d = mujoco.MjData(m)
    view = E.ManipulatorView(m, d)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    centre = np.mean([d.site_xpos[m.site(f"base_{i}").id, :2] for i in (1, 2, 3)], axis=0)
    np.testing.assert_allclose(view.ee_position(), centre, atol=1e-15)
    assert view.loop_residual() < 1e-14
    s = view.state()
    assert 1.0 <= view.last_cond < 1.0 + 1e-9  # stated: cond(J) = 1 at home
    np.testing.assert_allclose(s.M, 1.4739232 * np.eye(2), atol=1e-6)
    # the keyframe is qpos0 and is the analytic IK of the centre (home elbow branches)
    np.testing.assert_array_equal(m.key("home").qpos, m.qpos0)
    qa, qp = view.inverse_kinematics(centre)
    np.testing.assert_allclose(m.qpos0[view._aqpos], qa, atol=1e-13)
    np.testing.assert_allclose(m.qpos0[view._pqpos], qp, atol=1e-13)
    np.testing.assert_array_equal(view.branch, [1, 1, 1])


# ----- simulation ------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_loop_closure_under_random_torques(seed: int) -> None:
    """5 s of piecewise-constant random torques (|tau_i| <= 0.6 N m, new every 50 ms) on top
    of a weak centring term, so the mechanism wanders 7-12 cm from home (cond(J) <= 1.8)."""
    m = E.load_model(E.PLANAR_PM_XML)
    d = mujoco.MjData(m)
    view = E.ManipulatorView(m, d)
    view.reset()
    rng = np.random.default_rng(seed)
    worst = 0.0
    reach = 0.0
    tau_r = np.zeros(3)
    for k in range(5000):
        mujoco.mj_step1(m, d)
        s = view.state()
        reach = max(reach, float(np.hypot(*s.x1)))
        if k % 50 == 0:
            tau_r = rng.uniform(-0.6, 0.6, 3)
        view.apply(tau_r + s.J @ (-0.5 * s.x1 - 0.1 * s.x2))
        mujoco.mj_step2(m, d)
        worst = max(worst, view.loop_residual())
    assert worst < LOOP_RESIDUAL_MAX_WANDER, f"loop residual {worst:.2e} m"
    assert warnings_total(d) == 0
    assert reach > 0.05  # it did wander


def test_seed_scenario_pd_to_home() -> None:
    """EE starts at home + (0.05, -0.02) m at rest; PD torque tau = J (-Kp x1 - Kd x2)."""
    m = E.load_model(E.PLANAR_PM_XML)
    d = mujoco.MjData(m)
    view = E.ManipulatorView(m, d)
    view.set_task_state(view.home_position() + np.array([0.05, -0.02]))
    mujoco.mj_forward(m, d)
    e0 = np.linalg.norm(view.state().x1)
    assert e0 == pytest.approx(math.hypot(0.05, 0.02), abs=1e-12)
    worst = 0.0
    for _ in range(3000):
        mujoco.mj_step1(m, d)
        s = view.state()
        view.apply(s.J @ (-20.0 * s.x1 - 5.0 * s.x2))
        mujoco.mj_step2(m, d)
        worst = max(worst, view.loop_residual())
    mujoco.mj_forward(m, d)
    s = view.state()
    assert worst < LOOP_RESIDUAL_MAX, f"loop residual {worst:.2e} m"
    assert warnings_total(d) == 0
    # Coulomb friction (0.05 N m per motor) stops it short: force balance gives < 1 mm.
    assert np.linalg.norm(s.x1) < 1e-3
    assert np.linalg.norm(s.x2) < 1e-3


def test_seed_scenario_open_loop_stays_closed() -> None:
    """Same start, tau = 0 and a task force pulling home: the loops stay closed too."""
    m = E.load_model(E.PLANAR_PM_XML)
    d = mujoco.MjData(m)
    view = E.ManipulatorView(m, d)
    view.set_task_state(view.home_position() + np.array([0.05, -0.02]))
    worst = 0.0
    for _ in range(2000):
        mujoco.mj_step1(m, d)
        s = view.state()
        view.apply_task_force(-30.0 * s.x1 - 10.0 * s.x2)
        mujoco.mj_step2(m, d)
        worst = max(worst, view.loop_residual())
    assert worst < LOOP_RESIDUAL_MAX
    assert warnings_total(d) == 0
    assert np.linalg.norm(view.state().x1) < 0.02
