"""Any MJCF robot as the task-space plant (:mod:`clfadapt.robots.mjcf`), checked against the
engine itself: random serial arms generated here, the planar manipulator's dedicated view,
finite differences, invariance to units and gears, and one test per refusal."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

import clfadapt.robots.planar_pm as PPM
from clfadapt.errors import ConfigurationError, ModelError, SingularConfigurationError
from clfadapt.robots.base import load_model
from clfadapt.robots.mjcf import from_mjcf, parse_axes
from clfadapt.robots.planar_pm import PLANAR_PM_XML

ROOT = Path(__file__).resolve().parents[1]
ARM7 = ROOT / "models" / "arm7" / "scene.xml"


def random_arm(rng: np.random.Generator, n: int, integrator: str = "Euler",
               actuator: str = "motor", gravity: bool = True, extra: str = "",
               joint_extra: str = "", act_extra: str = "", ctrlrange: str | None = None) -> str:
    """An n-dof serial arm of capsules with hinges about random axes (and, on dof 2 of
    arms with n >= 4, a slide), motors of random gear and ctrlrange (or ``ctrlrange``)."""
    body = ""
    close = ""
    for i in range(n):
        ax = rng.normal(size=3)
        ax /= np.linalg.norm(ax)
        L = rng.uniform(0.1, 0.3)
        kind = "slide" if (i == 2 and n >= 4) else "hinge"
        pos = "0 0 0.1" if i == 0 else f"0 0 {prev:.4f}"  # noqa: F821
        body += (f'<body name="b{i}" pos="{pos}">'
                 f'<joint name="j{i}" type="{kind}" axis="{ax[0]:.4f} {ax[1]:.4f} {ax[2]:.4f}" '
                 f'damping="{rng.uniform(0, 0.3):.3f}" {joint_extra}/>'
                 f'<geom type="capsule" fromto="0 0 0 0 0 {L:.4f}" size="0.03" '
                 f'mass="{rng.uniform(0.3, 2.0):.3f}"/>')
        close += "</body>"
        prev = L
    body += f'<site name="tip" pos="0 0 {prev:.4f}"/>'
    acts = "".join(
        f'<{actuator} name="a{i}" joint="j{i}" gear="{rng.uniform(0.5, 20):.3f}" '
        f'ctrlrange="{ctrlrange or f"-{rng.uniform(1, 10):.3f} {rng.uniform(1, 10):.3f}"}" '
        f'{act_extra}/>'
        for i in range(n))
    g = "0 0 -9.81" if gravity else "0 0 0"
    return (f'<mujoco><option timestep="0.002" integrator="{integrator}" gravity="{g}"/>'
            f'{extra}<worldbody>{body}{close}</worldbody><actuator>{acts}</actuator></mujoco>')


def _write(tmp_path: Path, xml: str, name: str = "arm.xml") -> Path:
    p = tmp_path / name
    p.write_text(xml)
    return p


def well_posed(path: Path, rng: np.random.Generator, n: int, axes: str = "xyz"):
    """from_mjcf at the first random start (|q_i| <= 1.2) that is not refused as singular."""
    for _ in range(50):
        try:
            return from_mjcf(path, ee="tip", axes=axes, q0=rng.uniform(-1.2, 1.2, n))
        except SingularConfigurationError:
            continue
    raise AssertionError("no well-posed start in 50 draws")


@pytest.mark.parametrize(("n", "axes"), [(n, a) for n in range(2, 8) for a in ("xy", "xyz")
                                          if not (a == "xyz" and n < 3)])
def test_random_serial_arm_predicts_the_engines_task_acceleration(
        tmp_path: Path, n: int, axes: str) -> None:
    rng = np.random.default_rng(100 * n + len(axes))
    p = _write(tmp_path, random_arm(rng, n))
    model = load_model(p)
    robot = well_posed(p, rng, n, axes)
    assert robot is not None
    d = mujoco.MjData(model)
    ax = list(parse_axes(axes))
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tip")
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    jpd = np.zeros((3, model.nv))
    for _ in range(5):
        d.qpos[robot.qpos_adr] = robot.q_start + rng.normal(0, 0.05, n)
        d.qvel[:] = rng.normal(0, 1.0, model.nv)
        st = robot.state(d)
        u = rng.uniform(-1, 1, robot.k)
        d.ctrl[robot.actuators] = robot.ctrl_for(d, u)
        mujoco.mj_forward(model, d)
        mujoco.mj_jacSite(model, d, jp, jr, sid)
        mujoco.mj_jacDot(model, d, jpd, jr, d.site_xpos[sid], int(model.site_bodyid[sid]))
        np.testing.assert_allclose(st.x, d.site_xpos[sid][ax], rtol=0, atol=1e-15)
        np.testing.assert_allclose(st.xd, (jp @ d.qvel)[ax], rtol=0, atol=1e-12)
        # the task acceleration of the engine's step (Euler: damping implicit)
        qv0 = d.qvel.copy()
        mujoco.mj_step(model, d)
        xdd_engine = (jp @ (d.qvel - qv0) / model.opt.timestep + jpd @ qv0)[ax]
        xdd_pred = np.linalg.solve(st.M, st.J.T @ u - st.bias)
        scale = max(1.0, float(np.abs(xdd_engine).max()))
        np.testing.assert_allclose(xdd_pred, xdd_engine, rtol=0, atol=1e-9 * scale)


def test_engine_jacobian_matches_finite_differences(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    p = _write(tmp_path, random_arm(rng, 5))
    robot = well_posed(p, rng, 5)
    assert robot is not None
    d = robot.data
    robot.set_start(d)
    st = robot.state(d)
    h = 1e-6
    for j, adr in enumerate(robot.qpos_adr):
        dp = []
        for sgn in (1, -1):
            d.qpos[robot.qpos_adr] = robot.q_start
            d.qpos[adr] += sgn * h
            mujoco.mj_kinematics(robot.model, d)
            dp.append(robot.ee_point(d).copy())
        np.testing.assert_allclose((dp[0] - dp[1]) / (2 * h), st.Jx[:, robot.dofs[j]],
                                   atol=1e-8)


@pytest.mark.parametrize("integrator", ["implicit", "implicitfast"])
def test_implicit_integrator_velocity_step_is_predicted(tmp_path: Path, integrator: str) -> None:
    """Under an implicit integrator the engine steps qvel with (M + dt D)^-1, D the damping and
    the servos' kv; the readout (with M + dt D) predicts that step:
    Jx (qvel+ - qvel) = dt (Lambda_dt^-1 (J^T u - bias) - Jdot qd), to rounding. ``implicit``
    also differentiates the Coriolis force, which is quadratic in qd: exact at qd = 0."""
    rng = np.random.default_rng(11)
    p = _write(tmp_path, random_arm(rng, 4, integrator=integrator, actuator="position",
                                    act_extra='kp="30" kv="3" forcerange="-20 20"',
                                    ctrlrange="-100 100"))
    robot = well_posed(p, rng, 4)
    assert robot is not None
    model = robot.model
    d = mujoco.MjData(model)
    robot.set_start(d)
    if integrator == "implicitfast":
        d.qvel[:] = rng.normal(0, 0.5, model.nv)
    st = robot.state(d)
    u = rng.uniform(-1, 1, robot.k)
    d.ctrl[robot.actuators] = robot.ctrl_for(d, u)
    Jx, jdq = robot.jacobians(d)
    qv0 = d.qvel.copy()
    mujoco.mj_step(model, d)
    dv = Jx @ (d.qvel - qv0)
    dv_pred = model.opt.timestep * (np.linalg.solve(st.M, st.J.T @ u - st.bias) - jdq)
    np.testing.assert_allclose(dv_pred, dv, rtol=0, atol=1e-10 * max(1.0, np.abs(dv).max()))


@pytest.mark.parametrize("friction", ["engine", "model"])
def test_closed_chain_equals_the_planar_manipulators_view(friction: str) -> None:
    """The generic reduction of the planar manipulator's connect loops is ManipulatorView's
    S^T M S, S[active] and bias to 1e-12 (norm-wise, relative): with ``friction="engine"``
    on the model without damping (the view leaves damping to its friction model), with
    ``"model"`` on the shipped model, damping and friction on. Both are exact reductions of
    the same loops (Jbar = S, Lambda = S^T M S when the loops leave m freedoms; the
    centripetal term of any particular solution of J_c qdd = -Jdot_c qd gives the same task
    bias), so they differ by rounding only: measured <= 8e-15 at these poses, whose
    cond(M) and cond(J) are <= 1.8 (the 1e-10 and 1e-8 this test had were loose constants,
    not a property of the formulas)."""
    robot = from_mjcf(ROOT / "models" / "planar_pm" / "scene.xml", ee="ee", axes="xy",
                      friction=friction)
    assert robot.k == 3 and len(robot.loops) == 3 and robot.friction == friction
    m = load_model(PLANAR_PM_XML)
    if friction == "engine":
        for mm in (robot.model, m):
            mm.dof_damping[:] = 0.0
            mm.dof_frictionloss[:] = 0.0
    else:
        assert np.all(robot.model.dof_damping[robot.friction_dofs()] > 0.0)
    view = PPM.ManipulatorView(m, mujoco.MjData(m), cond_max=math.inf)
    rng = np.random.default_rng(2)

    def rel(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.linalg.norm(a - b) / np.linalg.norm(b))

    for pos in [(0.0, 0.0), (0.05, -0.02), (0.10, 0.05), (-0.08, -0.10)]:
        view.set_task_state(pos, rng.normal(0, 0.3, 2))
        ref = view.state()
        d = mujoco.MjData(robot.model)
        d.qpos[:] = view.data.qpos
        d.qvel[:] = view.data.qvel
        st = robot.state(d)
        assert rel(st.M, ref.M) <= 1e-12
        assert rel(st.J, ref.J) <= 1e-12
        assert rel(st.bias, ref.bias) <= 1e-12
        np.testing.assert_allclose(st.x - robot.ee_point(d)[:2], 0.0, atol=0)


def test_friction_model_of_the_planar_manipulator() -> None:
    """``friction="model"``: the friction dofs are the three motors' joints, their
    coefficients the dedicated view's FrictionParams, and the readout leaves damping out of
    the bias and of M (the engine's own readout keeps both)."""
    path = ROOT / "models" / "planar_pm" / "scene.xml"
    mod, eng = (from_mjcf(path, ee="ee", axes="xy", friction=f) for f in ("model", "engine"))
    m = load_model(PLANAR_PM_XML)
    view = PPM.ManipulatorView(m, mujoco.MjData(m))
    fp = view.friction_params()
    fm = mod.friction_model(0.01)
    assert fm is not None and fm.v_eps == 0.01
    np.testing.assert_array_equal(fm.coulomb, fp.coulomb)
    np.testing.assert_array_equal(fm.viscous, fp.viscous)
    assert sorted(mod.friction_dofs().tolist()) == sorted(view.active_dofs)
    view.set_task_state((0.03, 0.01), (0.2, -0.1))
    d1, d2 = mujoco.MjData(mod.model), mujoco.MjData(eng.model)
    for d in (d1, d2):
        d.qpos[:] = view.data.qpos
        d.qvel[:] = view.data.qvel
    s1, s2 = mod.state(d1), eng.state(d2)
    dq = mod.model.dof_damping * d1.qvel
    np.testing.assert_allclose(s2.bq - s1.bq, dq, rtol=1e-12, atol=1e-15)
    assert not np.allclose(s1.M, s2.M, rtol=1e-9)  # the engine's M_q + dt D
    with pytest.raises(ConfigurationError, match="friction must be one of"):
        from_mjcf(path, ee="ee", axes="xy", friction="law")


def test_friction_model_refuses_tendon_friction(tmp_path: Path) -> None:
    """A tendon's damping is in qfrc_damper but not among the dofs' friction: with
    ``friction="model"`` it would be lost from both; refused (and read with "engine")."""
    import shutil

    from clfadapt.robots.paper_plant import PAPER_PLANT_XML

    d = tmp_path / "pp"
    shutil.copytree(PAPER_PLANT_XML.parent, d)
    f = d / "paper_plant.xml"
    default = '<tendon frictionloss="0" damping="0"/>'
    assert default in f.read_text()
    f.write_text(f.read_text().replace(default, '<tendon frictionloss="0" damping="0.5"/>'))
    xml = d / PAPER_PLANT_XML.name
    assert np.all(load_model(xml).tendon_damping == 0.5)
    with pytest.raises(ModelError, match="tendons have their own"):
        from_mjcf(xml, ee="ee", axes="xy", friction="model")
    assert from_mjcf(xml, ee="ee", axes="xy").friction == "engine"


def test_gear_and_ctrlrange_do_not_change_the_run(tmp_path: Path) -> None:
    """gear x 8 and ctrlrange / 8 (powers of two: exact): the same normalised plant, bit for
    bit; x 10 / 10: to rounding."""
    from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
    rng = np.random.default_rng(21)
    xml = random_arm(rng, 4)
    q0 = well_posed(_write(tmp_path, xml), rng, 4).q_start

    def scaled(f: float) -> str:
        import re

        def g(mt: re.Match) -> str:
            return f'gear="{float(mt.group(1)) * f!r}"'

        def c(mt: re.Match) -> str:
            return f'ctrlrange="{float(mt.group(1)) / f!r} {float(mt.group(2)) / f!r}"'
        out = re.sub(r'gear="([-0-9.e]+)"', g, xml)
        return re.sub(r'ctrlrange="([-0-9.e]+) ([-0-9.e]+)"', c, out)

    s = ArmSettings(duration=0.3, posture=5.0)
    runs = {}
    for f in (1.0, 8.0, 10.0):
        r = from_mjcf(_write(tmp_path, scaled(f), f"arm{f}.xml"), ee="tip", q0=q0)
        runs[f] = simulate_arm(r, s)
    assert runs[1.0].status == "completed"
    np.testing.assert_array_equal(runs[8.0].x, runs[1.0].x)
    np.testing.assert_array_equal(runs[8.0].tau, runs[1.0].tau)
    np.testing.assert_allclose(runs[10.0].x, runs[1.0].x, rtol=0, atol=1e-9)


@pytest.mark.parametrize("friction", [False, True])
def test_metres_to_millimetres_gives_the_same_trajectory(tmp_path: Path, friction: bool) -> None:
    """Every length x 1000 (geometry, gravity, the offset; masses kept, so inertias and
    torques x 1e6): the same run in scaled units, to 1e-9 of each signal's range. With the
    joints' frictionloss on, to 5e-6: MuJoCo's soft friction constraint is regularised by
    an impedance that is not unit-free (measured: 1.2e-6 with the solver run to rounding)."""
    from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
    xml_m = (ROOT / "models" / "arm7" / "arm7.xml").read_text()
    robot_m = from_mjcf(ARM7, ee="ee", axes="xyz")
    # the joints' frictionloss is solved iteratively: solve it to rounding in both units
    robot_m.model.opt.tolerance = 0.0
    robot_m.model.opt.iterations = 200
    if not friction:
        robot_m.model.dof_frictionloss[:] = 0.0
    mm = _millimetre_model(robot_m.model)
    p = tmp_path / "arm7_mm.mjb"
    mujoco.mj_saveModel(mm, str(p))
    assert xml_m  # the source exists
    robot_mm = from_mjcf(p, ee="ee", axes="xyz")
    s_m = ArmSettings(duration=0.5, target_offset=(0.05, -0.02, 0.0))
    s_mm = ArmSettings(duration=0.5, target_offset=(50.0, -20.0, 0.0), stop_error=1000.0)
    a, b = simulate_arm(robot_m, s_m), simulate_arm(robot_mm, s_mm)
    assert a.status == b.status == "completed"
    err = np.abs(b.x / 1000.0 - a.x) / np.abs(a.x).max(axis=0)
    assert err.max() <= (5e-6 if friction else 1e-9), err.max()
    np.testing.assert_allclose(b.tau, a.tau, rtol=0, atol=2e-5)
    assert b.meta["sigma"] == pytest.approx(a.meta["sigma"] * 1e-6, rel=1e-9)


def _millimetre_model(m: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of ``m`` with every length x 1000 (an mjModel edit: what a model written in
    millimetres compiles to)."""
    mm = copy_model(m)
    s = 1000.0
    mm.body_pos[:] *= s
    mm.body_ipos[:] *= s
    mm.body_inertia[:] *= s * s
    mm.geom_pos[:] *= s
    mm.geom_size[:] *= s
    mm.geom_rbound[:] *= s
    mm.geom_aabb[:] *= s
    mm.site_pos[:] *= s
    mm.site_size[:] *= s
    mm.jnt_pos[:] *= s
    mm.opt.gravity[:] *= s
    # torques [N mm] = 1000 [N m]; armature [kg mm^2]; damping [N mm s]
    mm.dof_armature[:] *= s * s
    mm.dof_damping[:] *= s * s
    mm.dof_frictionloss[:] *= s * s
    mm.jnt_stiffness[:] *= s * s
    mm.actuator_gear[:, 0] *= s * s  # moment of a joint motor: N mm per unit force
    mm.eq_data[:, :6] *= s
    mujoco.mj_setConst(mm, mujoco.MjData(mm))  # invweight0 etc. of the scaled model
    return mm


def copy_model(m: mujoco.MjModel) -> mujoco.MjModel:
    import copy
    return copy.copy(m)


# ----- refusals: one line, a package error -----------------------------------------------
def _arm_with(tmp_path: Path, **kw) -> Path:
    rng = np.random.default_rng(1)
    return _write(tmp_path, random_arm(rng, 3, **kw))


def test_refuses_a_free_joint_on_the_chain(tmp_path: Path) -> None:
    xml = random_arm(np.random.default_rng(1), 3).replace(
        '<body name="b0" pos="0 0 0.1">', '<body name="base"><freejoint/><geom size="0.05" '
        'mass="1"/><body name="b0" pos="0 0 0.1">').replace("</worldbody>", "</body></worldbody>")
    with pytest.raises(ModelError, match="free joint"):
        from_mjcf(_write(tmp_path, xml), ee="tip")


def test_refuses_a_ball_joint_on_the_chain(tmp_path: Path) -> None:
    xml = random_arm(np.random.default_rng(1), 3).replace(
        'type="hinge"', 'type="ball"', 1)
    with pytest.raises(ModelError, match="ball joint"):
        from_mjcf(_write(tmp_path, xml), ee="tip")


def test_refuses_undriven_dofs(tmp_path: Path) -> None:
    xml = random_arm(np.random.default_rng(1), 3)
    import re
    xml = re.sub(r'<motor name="a1"[^>]*/>', "", xml)
    with pytest.raises(ModelError, match="not driven"):
        from_mjcf(_write(tmp_path, xml), ee="tip", q0=[0.3, 0.5, -0.4])


def test_refuses_activation_dynamics(tmp_path: Path) -> None:
    xml = random_arm(np.random.default_rng(1), 3, actuator="general",
                     act_extra='dyntype="filter" dynprm="0.05"')
    with pytest.raises(ModelError, match="activation dynamics"):
        from_mjcf(_write(tmp_path, xml), ee="tip")


def test_refuses_an_equality_other_than_connect(tmp_path: Path) -> None:
    xml = random_arm(np.random.default_rng(1), 3).replace(
        "</mujoco>", '<equality><joint joint1="j0" joint2="j1"/></equality></mujoco>')
    with pytest.raises(ModelError, match="only connect"):
        from_mjcf(_write(tmp_path, xml), ee="tip")


def test_rk4_runs_with_a_held_command(tmp_path: Path) -> None:
    """RK4 (gymnasium's arms use it): the loop calls mj_forward then mj_step; the command is
    held over the step and the readout has no implicit damping."""
    from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
    rng = np.random.default_rng(8)
    p = _write(tmp_path, random_arm(rng, 3, integrator="RK4"))
    robot = well_posed(p, rng, 3)
    assert robot is not None and robot.rk4 and not robot.implicit_damping
    res = simulate_arm(robot, ArmSettings(duration=6.0))
    e = np.linalg.norm(res.x[:, :3], axis=1)
    assert res.status == "completed" and e[-1] < 0.02 * e[0]


def test_refuses_a_singular_start(tmp_path: Path) -> None:
    # qpos0 of a straight chain of z-capsules with parallel hinge axes: stretched
    xml = random_arm(np.random.default_rng(1), 3)
    import re
    xml = re.sub(r'axis="[^"]*"', 'axis="0 1 0"', xml)
    with pytest.raises(SingularConfigurationError, match="singular"):
        from_mjcf(_write(tmp_path, xml), ee="tip", axes="xz")


def test_refuses_a_start_on_a_joint_limit(tmp_path: Path) -> None:
    xml = random_arm(np.random.default_rng(1), 3, joint_extra='range="-0.5 0.5" limited="true"')
    with pytest.raises(SingularConfigurationError, match="presses the limit"):
        from_mjcf(_write(tmp_path, xml), ee="tip", q0=[0.5, 0.2, -0.3])


def test_refuses_unknown_names_and_bad_q0(tmp_path: Path) -> None:
    p = _arm_with(tmp_path)
    with pytest.raises(ModelError, match="no site or body named 'hand'"):
        from_mjcf(p, ee="hand")
    with pytest.raises(ConfigurationError, match="needs 3 finite joint positions"):
        from_mjcf(p, ee="tip", q0=[0.1, 0.2])
    with pytest.raises(ConfigurationError, match="task axes"):
        from_mjcf(p, ee="tip", axes="xw")
    with pytest.raises(ModelError, match="no actuator named"):
        from_mjcf(p, ee="tip", actuators=["nope"])


def test_refuses_more_axes_than_freedoms(tmp_path: Path) -> None:
    xml = random_arm(np.random.default_rng(1), 2)
    with pytest.raises(ModelError, match="fewer than"):
        from_mjcf(_write(tmp_path, xml), ee="tip", axes="xyz", q0=[0.4, 0.7])


def test_refuses_a_malformed_file(tmp_path: Path) -> None:
    with pytest.raises(ModelError):
        from_mjcf(_write(tmp_path, "<mujoco><worldbody><body>"), ee="tip")


def test_the_papers_reduced_plant_through_the_generic_path() -> None:
    """models/paper_plant (two tendon motors on the EE slides): from_mjcf reads the printed
    J = [[0.5, 0.2], [0.3, 0.5]] and M = I, as its dedicated view does, exactly."""
    from clfadapt.robots.paper_plant import PAPER_PLANT_XML, PaperPlantView
    robot = from_mjcf(PAPER_PLANT_XML, ee="ee", axes="xy", q0=[5.0, -2.0])
    d = mujoco.MjData(robot.model)
    robot.set_start(d)
    d.qvel[:] = [0.3, -0.1]
    st = robot.state(d)
    m = load_model(PAPER_PLANT_XML)
    view = PaperPlantView(m, mujoco.MjData(m))
    view.set_task_state((5.0, -2.0), (0.3, -0.1))
    mujoco.mj_step1(m, view.data)
    ref = view.state()
    np.testing.assert_array_equal(st.J, ref.J)
    np.testing.assert_array_equal(st.J, [[0.5, 0.2], [0.3, 0.5]])
    np.testing.assert_allclose(st.M, ref.M, atol=1e-15)
    np.testing.assert_allclose(st.bias, ref.bias, atol=1e-15)
    np.testing.assert_allclose(st.x, [5.0, -2.0], atol=1e-15)


def test_the_paper_plant_is_an_instance_of_the_generic_path() -> None:
    """Issue 23: the paper's reduced plant (a point mass on two slides, driven through two
    tendons) read by from_mjcf is PaperPlantView's M, J and bias to 1e-12 at random states,
    and its end-effector point is the view's x."""
    from clfadapt.robots.paper_plant import PAPER_PLANT_XML, PaperPlantView

    robot = from_mjcf(PAPER_PLANT_XML, ee="ee", axes="xy")
    assert (robot.m, robot.k, robot.loops) == (2, 2, [])
    m = load_model(PAPER_PLANT_XML)
    view = PaperPlantView(m, mujoco.MjData(m), cond_max=math.inf)
    rng = np.random.default_rng(4)
    for _ in range(6):
        view.set_task_state(rng.uniform(-0.4, 0.4, 2), rng.normal(0, 1.0, 2))
        ref = view.state()
        d = mujoco.MjData(robot.model)
        d.qpos[:] = view.data.qpos
        d.qvel[:] = view.data.qvel
        st = robot.state(d)
        np.testing.assert_allclose(st.M, ref.M, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(st.J, ref.J, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(st.bias, ref.bias, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(robot.ee_point(d)[:2], view.data.site_xpos[
            m.site("ee").id, :2], rtol=0, atol=1e-15)
