"""The robot registry: plants are found by name, and a new robot needs one registration and
no edit to the loop, the recorder, the runner or the scenarios."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from clfadapt import robots
from clfadapt.errors import ConfigurationError
from clfadapt.io.recording import read_recording
from clfadapt.run.runner import Outputs, run_case
from clfadapt.run.scenarios import Scenario, default_x0, plants, run


@pytest.fixture
def twin() -> Iterator[robots.RobotSpec]:
    """The reduced plant registered again under another name, with its own defaults."""
    spec = robots.register(robots.RobotSpec(
        name="twin", xml=robots.PAPER_PLANT_XML, view=robots.PaperPlantView,
        x0=(2.0, 1.0, 0.0, 0.0), gamma=3.0, paper_b_bound=7.0, position_unit="cm"))
    yield spec
    robots.unregister("twin")


def test_the_shipped_robots_are_registered() -> None:
    assert plants() == ("ode", "mujoco", "manipulator")
    pm = robots.get("manipulator")
    assert pm.view is robots.ManipulatorView and pm.xml.name == "scene.xml" and pm.xml.is_file()
    assert pm.gamma == 1e4 and pm.mechanism and pm.position_unit == "m"


def test_unknown_and_duplicate_names_are_one_line_errors() -> None:
    with pytest.raises(ConfigurationError, match=r"unknown robot 'foo' \(choose from"):
        robots.get("foo")
    with pytest.raises(ConfigurationError, match="already registered"):
        robots.register(robots.get("mujoco"))
    with pytest.raises(ConfigurationError, match="unknown plant 'foo'"):
        Scenario(plant="foo").validate()


def test_a_new_robot_runs_with_its_own_defaults(twin: robots.RobotSpec,
                                                tmp_path: Path) -> None:
    assert "twin" in plants()
    sc = Scenario(plant="twin", duration=1.0)
    assert sc.adaptation_gain() == 3.0
    assert sc.controller().torque_bound is None
    assert Scenario(plant="twin", law="paper-B").controller().torque_bound == 7.0
    np.testing.assert_array_equal(default_x0("twin"), [2.0, 1.0, 0.0, 0.0])
    res = run(sc)
    np.testing.assert_array_equal(res.x[0], [2.0, 1.0, 0.0, 0.0])
    # same plant, same physics: the twin gives the shipped plant's numbers from the same start
    ref = run(Scenario(plant="mujoco", duration=1.0, gamma=3.0, x0=np.array([2.0, 1, 0, 0])))
    np.testing.assert_array_equal(res.x, ref.x)
    rrd = tmp_path / "twin.rrd"
    res2, code = run_case(sc, Outputs(rrd=rrd))
    assert code == 0
    rec = read_recording(rrd)
    np.testing.assert_array_equal(rec["state/position/x"][1], res2.x[:, 0])
    assert set(rec) >= {"tau/tau1", "tau/tau2"} and "tau/tau3" not in rec
