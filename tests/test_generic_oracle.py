"""The dedicated planar path is an instance of the generic one: along a real run of the
paper's example on the manipulator (the dedicated view and law drive it), the generic path
(:func:`~clfadapt.robots.mjcf.from_mjcf` + :class:`~clfadapt.taskspace.law_nd.TaskSpaceLawND`
with the dedicated law's settings, :mod:`clfadapt.robots.oracle`) gives at every sample the
same plant, tau and Chat' to 1e-12 relative."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.oracle import GenericOracle, generic_law, planar_robot
from clfadapt.run.scenarios import Scenario, friction_model, prepare_view, run_engine


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    nb = float(np.linalg.norm(b))
    na = float(np.linalg.norm(a - b))
    return 0.0 if na == 0.0 else na / nb


def _oracle_run(reference: str, duration: float) -> tuple[GenericOracle, object]:
    sc = Scenario(plant="manipulator", case="C1", duration=duration, reference=reference)
    view = prepare_view(sc)
    law = sc.controller(friction=friction_model(sc, view))
    orc = GenericOracle(law, view, planar_robot(), sc.reference_profile(), sc.dt)
    return orc, run_engine(sc, controller=orc, view=view)


@pytest.mark.parametrize("reference", ["point", "circle:0.03,0.5"])
def test_generic_path_equals_the_dedicated_one_along_a_run(reference: str) -> None:
    """C1 from (5, -2, 0, 0) cm (Proposition 1) and a 3 cm circle at 0.5 Hz (the
    feedforward form), friction on and compensated: 2 s, every sample."""
    orc, res = _oracle_run(reference, 2.0)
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
