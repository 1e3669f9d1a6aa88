"""The dedicated planar paths are instances of the generic one: along a real run of the
paper's example on the manipulator or on the paper's reduced plant (the dedicated view and
law drive it), the generic path
(:func:`~clfadapt.robots.mjcf.from_mjcf` + :class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND`
with the dedicated law's settings, :mod:`clfadapt.robots.oracle`) gives at every sample the
same plant, tau and Chat' to 1e-12 relative."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import from_mjcf
from clfadapt.robots.oracle import GenericOracle, generic_law, planar_robot
from clfadapt.robots.paper_plant import PAPER_PLANT_XML
from clfadapt.robots.planar_pm import PLANAR_PM_XML
from clfadapt.run.scenarios import Scenario, friction_model, prepare_view, run_engine
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.law import TaskSpaceLaw


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    nb = float(np.linalg.norm(b))
    na = float(np.linalg.norm(a - b))
    return 0.0 if na == 0.0 else na / nb


def _oracle_run(reference: str, duration: float, plant: str = "manipulator",
                **kw: object) -> tuple[GenericOracle, object]:
    sc = Scenario(plant=plant, case="C1", duration=duration, reference=reference, **kw)
    view = prepare_view(sc)
    law = sc.controller(friction=friction_model(sc, view))
    robot = (planar_robot() if plant == "manipulator"
             else from_mjcf(PAPER_PLANT_XML, ee="ee", axes="xy", friction="model"))
    orc = GenericOracle(law, view, robot, sc.reference_profile(), sc.dt)
    return orc, run_engine(sc, controller=orc, view=view)


@pytest.mark.parametrize(("plant", "reference"), [
    ("manipulator", "point"), ("manipulator", "circle:0.03,0.5"),
    ("mujoco", "point"), ("mujoco", "circle:0.5,0.2")])
def test_generic_path_equals_the_dedicated_one_along_a_run(plant: str, reference: str) -> None:
    """C1 from the paper's (5, -2, 0, 0) (cm on the manipulator, the paper's units on its
    reduced plant) under Proposition 1, and a circle under the feedforward form; on the
    manipulator friction on and compensated: 2 s, every sample. Measured over 20 s on the
    manipulator: tau <= 5.0e-14 (C1) and 9.0e-14 (circle) relative, Chat' <= 9.7e-15 and
    8.4e-15; on the reduced plant over 1 s of C1, tau 9.5e-16, M, J, bias and Chat' equal."""
    orc, res = _oracle_run(reference, 2.0, plant)
    assert res.status == "completed"
    rows = orc.rows
    assert len(rows) == res.t.size == 2001
    # the wrapper did not change the run: its tau are the run's own
    np.testing.assert_array_equal(np.array([r["tau_d"] for r in rows]), res.tau)
    moved = 0
    for r in rows:
        for g, d in (("M_g", "M_d"), ("J_g", "J_d"), ("bias_g", "bias_d"),
                     ("tau_g", "tau_d"), ("cdot_g", "cdot_d")):
            assert _rel(r[g], r[d]) <= 1e-12, (r["t"], g)
        assert abs(r["V_g"] - r["V_d"]) <= 1e-12 * r["V_d"]
        moved += bool(np.any(r["cdot_d"] != 0.0))
    assert moved >= len(rows) - 1  # Chat' = 0 only at rest (t = 0, xdot = 0)


def test_generic_law_takes_every_setting_of_the_dedicated_one() -> None:
    """What :func:`generic_law` carries over; a friction model that does not fit the
    robot's friction dofs is refused."""
    sc = Scenario(plant="manipulator", reference="circle:0.03,0.5")
    view = prepare_view(sc)
    law = sc.controller(friction=friction_model(sc, view))
    g = generic_law(law, planar_robot())
    np.testing.assert_array_equal(g.P, law.P)
    np.testing.assert_array_equal(g.N, law.N)
    np.testing.assert_array_equal(g.gamma_matrix, law.gamma_matrix)
    assert g.robust is law.robust and g.feedforward and g.friction_model is law.friction
    robot = planar_robot()
    robot.model.dof_damping[robot.friction_dofs()[0]] = 0.0
    robot.model.dof_frictionloss[robot.friction_dofs()[0]] = 0.0
    with pytest.raises(ConfigurationError, match="friction dofs"):
        generic_law(law, robot)
    for kw, what in (({"law": "paper-B", "torque_bound": 1.0}, "paper-B"),
                     ({"composite": 0.01}, "composite")):
        with pytest.raises(ConfigurationError, match=what):
            generic_law(TaskSpaceLaw(**kw), planar_robot())
    g = generic_law(TaskSpaceLaw(boundary_layer=1e-3, anti_windup=0.5), planar_robot())
    assert g.boundary_layer == 1e-3 and g.anti_windup == 0.5
    # health and Lin-Sontag's ball carry over
    g = generic_law(TaskSpaceLaw(effectiveness=[1.0, 0.0, 1.0], stuck=[0.0, 0.2, 0.0],
                                 bound=0.7), planar_robot())
    np.testing.assert_array_equal(g.effectiveness, [1.0, 0.0, 1.0])
    np.testing.assert_array_equal(g.stuck, [0.0, 0.2, 0.0])
    assert g.bound == 0.7


def _generic_run(reference: str, duration: float, **kw: object) -> tuple[object, object]:
    """The dedicated run of C1 from (5, -2, 0, 0) cm and the generic arm loop with the
    paper's law started at the same pose, regulating to the same target (``target_offset``
    -x0) or following the same path (``reference_origin`` -x0)."""
    x0 = np.array([0.05, -0.02, 0.0, 0.0])
    sc = Scenario(plant="manipulator", case="C1", duration=duration, reference=reference,
                  x0=x0)
    res = run_engine(sc)
    view = prepare_view(sc)
    view.set_task_state(view.target + x0[:2], x0[2:])
    probe = planar_robot()
    robot = from_mjcf(PLANAR_PM_XML, ee="ee", axes="xy", friction="model",
                      q0=view.data.qpos[probe.qpos_adr].copy())
    track = reference != "point"
    s = ArmSettings(duration=duration, clf="paper", gamma=1e4,
                    target_offset=None if track else -x0[:2],
                    reference=parse_reference(reference) if track else None,
                    reference_origin=-x0[:2] if track else None, **kw)
    return res, simulate_arm(robot, s)


@pytest.mark.parametrize("reference", ["point", "circle:0.03,0.5"])
def test_the_arm_loop_with_the_papers_law_follows_the_dedicated_run(reference: str) -> None:
    """``ArmSettings(clf="paper")`` on the manipulator read with ``friction="model"`` runs
    the dedicated run, to rounding: over 2 s measured max |X1 - X1_d| 7e-17 m (regulation)
    and 2.0e-16 m (circle), max |tau - tau_d| 2.5e-12 and 7.8e-13 N m (|tau| <= 0.45). Not bit
    for bit: the readouts differ by rounding (test above). Not for ever either: MuJoCo's
    dry friction (frictionloss, a soft constraint solved to a tolerance) amplifies rounding
    where a joint stops; the dedicated run against itself started 1 ulp away departs the
    same way (2.9e-7 m, from t = 4.91 s; 1.8e-16 m with friction off)."""
    res, ra = _generic_run(reference, 2.0)
    assert ra.status == "completed" and ra.meta["clf"] == "paper"
    assert ra.t.size == res.t.size
    np.testing.assert_array_equal(ra.t, res.t)
    assert float(np.abs(ra.x[:, :2] - res.x[:, :2]).max()) <= 1e-14
    assert float(np.abs(ra.x[:, 2:] - res.x[:, 2:]).max()) <= 1e-11
    tau_max = float(np.abs(res.tau).max())
    assert float(np.abs(ra.tau - res.tau).max()) <= 1e-10 * tau_max
    assert float(np.abs(ra.c_hat - res.c_hat).max()) <= 1e-10 * float(np.abs(res.c_hat).max())


def test_papers_law_refusals() -> None:
    robot = planar_robot()
    with pytest.raises(ConfigurationError, match="CLF must be one of"):
        simulate_arm(robot, ArmSettings(duration=0.01, clf="sontag"))
    with pytest.raises(ConfigurationError, match="reference origin needs a reference"):
        simulate_arm(robot, ArmSettings(duration=0.01, reference_origin=(0.0, 0.0)))
    with pytest.raises(ConfigurationError, match="reference origin needs"):
        simulate_arm(robot, ArmSettings(duration=0.01, reference=parse_reference(
            "circle:0.03,0.5"), reference_origin=(0.0, 0.0, 0.0)))


@pytest.mark.parametrize(("reference", "kw"), [
    ("point", {"boundary_layer": 1e-4}),
    ("circle:0.03,0.5", {"torque_limit": 0.2})])
def test_the_layer_and_the_anti_windup_are_the_generic_ones_too(reference: str,
                                                               kw: dict) -> None:
    """The smooth friction cover (regulation, where it acts at rest) and the anti-windup
    (a circle under a 0.2 N m limit that the command exceeds): the generic law's tau and
    Chat' at every sample of the dedicated run, to 1e-12; Chat' held on the same samples."""
    orc, res = _oracle_run(reference, 2.0, **kw)
    assert res.status == "completed"
    held = 0
    for r in orc.rows:
        assert _rel(r["tau_g"], r["tau_d"]) <= 1e-12, r["t"]
        assert _rel(r["cdot_g"], r["cdot_d"]) <= 1e-12, r["t"]
        assert (not np.any(r["cdot_g"])) == (not np.any(r["cdot_d"]))
        held += not np.any(r["cdot_d"])
    if "torque_limit" in kw:
        assert held > 10  # the anti-windup acted
