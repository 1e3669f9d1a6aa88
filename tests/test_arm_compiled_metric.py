"""The compiled arm step with the acceleration metric of the Sontag feedback (issue 25 on
issue 23's light wrists: ``feedback_metric``, :class:`~clfadapt.taskspace.law_nd.
TaskSpaceLawND` ``acceleration_gain``) and the friction cover's gain cap, against the Python
arm loop within tests/test_arm_compiled.py's tolerances (RTOL = 1e-12 on the trajectory,
RTOL_LAW = 1e-9 on the law's quantities, the same samples, statuses, messages and events).

The arm is tests/test_unseen_arms.py's light wrist (a heavy yaw-pitch-pitch shoulder and a
1 kg two-link wrist: cond(G) = 145 at the start, above the cap 16, so the default ``auto``
takes the acceleration metric) with its self-collision off: its capsules touch each other
intermittently near the target (a contact on and off every few samples, measured), and a
contact's activation amplifies a rounding difference of 1e-16 into 1e-3 within a sample, so
no two implementations that round differently agree sample by sample there.

The configurations are tests/test_arm_compiled_guards.py's pairwise covering (guard x sensing
x estimator x fault, told and detected x adaptive offset x reference x actuator limit) on
this arm, the computed-torque rows left out (a peer has no Sontag feedback to take the
metric: arm_loop refuses it). The circle's rows run 0.6 s: on the circle the two loops'
difference grows by about 1.3 a sample from 0.87 s on (measured on the row
projection-exact-off-none-on-circle-off: x within 1e-13 of each other at 0.87 s, 1.1e-3 of
its largest value at 1 s, the error itself a few micrometres and bounded), an amplification
of rounding by the sampled loop near the path, as the projection's sphere does in
tests/test_arm_compiled_guards.py; at 0.6 s every row agrees within the tolerances.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clfadapt.robots.mjcf import from_mjcf
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_fault
from tests.test_arm_compiled import _rel
from tests.test_arm_compiled_guards import ROWS, assert_same, settings
from tests.test_unseen_arms import Q0, light_wrist

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def wrist(tmp: Path, wrist_mass: float = 1.0, fl: float = 0.0, dt: float = 0.002) -> Any:
    """The light wrist without self-collision (module docstring)."""
    p = tmp / f"wrist-{wrist_mass}-{fl}-{dt}.xml"
    p.write_text(light_wrist(wrist_mass=wrist_mass, fl=fl, dt=dt).replace(
        '<geom type="capsule"', '<geom contype="0" conaffinity="0" type="capsule"'))
    return from_mjcf(p, ee="tip", q0=Q0)


@pytest.fixture(scope="module")
def arm(tmp_path_factory: pytest.TempPathFactory) -> Any:
    return wrist(tmp_path_factory.mktemp("wrist"))


def _both(robot: Any, s: ArmSettings) -> tuple[Any, Any]:
    py = simulate_arm(robot, s)
    cc = simulate_arm(robot, s, compiled="wait")
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    return py, cc


def test_auto_takes_the_acceleration_metric_here_and_the_kernel_acts_on_it(arm: Any) -> None:
    """Regulation, 1 s: the default (auto) and the explicit acceleration metric give the
    same compiled run, the input metric another one (beyond the tolerance); each equals the
    Python loop. The metric settles (2% of the start error within the run), the input
    metric does not (its slowest mode, tests/test_arm_metric.py)."""
    auto = ArmSettings(duration=1.0)
    py, cc = _both(arm, auto)
    assert py.meta["metric_auto"]["chose"] == "acceleration"
    assert py.meta["metric_auto"]["cond_G"] > 100.0
    assert_same(py, cc)
    acc = simulate_arm(arm, replace(auto, feedback_metric="acceleration"), compiled="wait")
    assert np.array_equal(acc.x, cc.x) and np.array_equal(acc.tau, cc.tau)
    py_in, cc_in = _both(arm, replace(auto, feedback_metric="input"))
    assert_same(py_in, cc_in)
    assert _rel(cc_in.tau, cc.tau) > 1e-3
    e, e_in = (np.linalg.norm(r.x[:, :3], axis=1) for r in (cc, cc_in))
    assert e[-1] < 0.02 * e[0] < e_in[-1]
    # beta' = c |v2|^2 in the rows: c from the meta, v2 = (2 P X)_2 from the run's X
    c = cc.meta["acceleration_gain"]
    P = np.asarray(simulate_arm.__globals__["TaskSpaceLawND"](
        m=3, scale=cc.meta["sigma"], omega=cc.meta["omega"], gamma=np.eye(3)).P)
    v2 = 2.0 * cc.x @ P[3:].T
    assert _rel(cc.beta, c * np.sum(v2 * v2, axis=1)) <= 1e-9


ACC_ROWS = [c for c in ROWS if c["control"] != "computed-torque"]


@pytest.mark.parametrize("c", ACC_ROWS, ids=lambda c: "-".join(c.values()))
def test_the_pairwise_covering_in_the_acceleration_metric(arm: Any, c: dict[str, str]) -> None:
    """Each non-peer row of the guards' covering (the estimator, sensors, a fault told or
    detected, the offset, the circle, the actuator limit with and without the anti-windup),
    1 s (the circle 0.6 s: module docstring) on the light wrist under the default metric
    (auto: acceleration): compiled, within the tolerances of the Python loop, the same
    status (one row diverges in both, the same sample and message)."""
    s = settings(c, duration=0.6 if c["reference"] == "circle" else 1.0)
    if s.faults:  # motor 5 of 5 here (the wrist's last joint), as motor 5 of arm7's 7
        s = replace(s, faults=(parse_fault("motor5:off@0.5", 5),))
    py, cc = _both(arm, s)
    assert py.meta["feedback_metric"] == "acceleration"
    assert py.status == cc.status
    assert_same(py, cc)


def test_the_gain_cap_in_the_kernel(tmp_path: Path) -> None:
    """A 20 g wrist with 0.01 N m of frictionloss (cond(G) in the thousands: the friction
    cover's gain cap 1 / kappa) in the input metric, 0.3 s before its first stick-slip:
    compiled (the cap once sent it to the Python loop) and within the tolerances."""
    robot = wrist(tmp_path, wrist_mass=0.02, fl=0.01)
    s = ArmSettings(duration=0.3, feedback_metric="input")
    py, cc = _both(robot, s)
    assert_same(py, cc)


@pytest.mark.parametrize("which", ["arm7", "planar", "reacher"])
def test_auto_keeps_the_input_metric_bit_for_bit_at_or_below_the_cap(which: str) -> None:
    """The shipped arm7 (cond(G) 2.81 at the start), the planar manipulator through the
    generic path (1.00) and gymnasium's reacher (8.49): the default (auto) is the input
    metric, the same bits as ``feedback_metric="input"``, and the meta says why."""
    from clfadapt.robots.mjcf import ARM7_XML
    from tests.test_arm_compiled import _gym

    root = Path(__file__).resolve().parents[1]
    robot = {"arm7": lambda: from_mjcf(ARM7_XML, ee="ee"),
             "planar": lambda: from_mjcf(root / "models" / "planar_pm" / "scene.xml", ee="ee",
                                         axes="xy"),
             "reacher": lambda: from_mjcf(_gym("reacher.xml"), ee="fingertip", axes="xy",
                                          q0=[0.3, 1.5])}[which]()
    a = simulate_arm(robot, ArmSettings(duration=0.2))
    b = simulate_arm(robot, ArmSettings(duration=0.2, feedback_metric="input"))
    auto = a.meta["metric_auto"]
    assert auto["chose"] == "input" and 1.0 - 1e-9 <= auto["cond_G"] <= auto["cap"]
    assert "feedback_metric" not in a.meta and "metric_auto" not in b.meta
    for f in ("x", "tau", "c_hat", "W", "a", "beta"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
