"""The arm path's fault detector on a closed chain: refused (docs/own-robot.md, "A closed
chain").

The planar manipulator read by the generic path (three connect loops, 8 dofs, mobility 2,
3 motors) raised false alarms in healthy runs, in the Python loop and the compiled step
alike (the same events, one of them 8 ms apart; measured): with its dry friction all three
motors isolated one after the other from 0.127 s regulating (after a change of 1230
thresholds at 0.024 s that no motor explained) and from 0.062 s on the circle; frictionless
motor 3 isolated at 2.63 s on the circle (with round 40's declaration rules the same motors
at 0.133-0.289 s and 0.062-0.287 s, and motor 3 at 2.63 s). The residual M_q d^ is mostly
the loops' constraint acceleration, which the rigid model does not predict (the first test
here), and its free part, where alone the motors act, has 2 dimensions that the 3 motors
span: there the hidden force's smooth change passes for a motor's loss (the projection onto
it made the regulating run isolate motors 2 and 3 at 0.024 and 0.074 s). So
``fault_mode="detect"`` is refused on a closed chain, with and without the probe, in both
loops; a told fault keeps working.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.base import MODELS_DIR
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_faults
from clfadapt.sim.references import parse_reference
from tests.test_arm_compiled import _both
from tests.test_arm_compiled_guards import assert_same

PM_XML = MODELS_DIR / "planar_pm" / "scene.xml"
CIRCLE = "circle:0.02,0.5"
WHY = (r"--fault-mode detect on a closed chain \(3 connect loops\): .* span only the "
       r"2-dimensional free motions \(the mobility, 3 motors\); the rest is the loops' "
       r"constraint acceleration.*--fault-mode known works.*--plant manipulator "
       r"--fault-mode detect\)$")


def _pm(friction: bool) -> Any:
    robot = from_mjcf(PM_XML, ee="ee", axes="xy")
    if not friction:
        robot.model.dof_frictionloss[:] = 0.0
    return robot


def test_the_residual_of_a_closed_chain_is_mostly_its_loops() -> None:
    """The reason, measured on the engine: along the frictionless planar manipulator's
    motion under random commands, the residual torque M_q (qdd - qdd_model) of the detector's
    rigid model (qdd_model = Minv_c (B^T f - b_q)) is the loops' alone: its part on the free
    motions (P = M_q Minv_c, where every motor's h_j lies) is rounding, the rest (what the
    constraint accelerates: Jdot_c qd, the soft loops' compliance) is large and says nothing
    of a motor."""
    pm = _pm(False)
    m, d = pm.model, mujoco.MjData(pm.model)
    pm.set_start(d)
    rng = np.random.default_rng(3)
    loop_part = []
    for _ in range(60):
        d.ctrl[:] = rng.uniform(-0.3, 0.3, m.nu)
        st = pm.state(d)
        qd0 = d.qvel.copy()
        mujoco.mj_step(m, d)
        r = st.Mq @ ((d.qvel - qd0) / m.opt.timestep - st.Minv @ (st.B.T @ d.ctrl - st.bq))
        P = st.Mq @ st.Minv
        for h in (P @ st.B.T).T:  # every motor's joint torque lies on the free motions
            assert np.linalg.norm(h - P @ h) <= 1e-12 * np.linalg.norm(h)
        scale = float(np.linalg.norm(st.B.T @ d.ctrl))
        assert np.linalg.norm(P @ r) <= 1e-9 * scale
        loop_part.append(float(np.linalg.norm(r - P @ r)) / scale)
    assert max(loop_part) > 1e-3  # the loops' part: far above the free part's rounding


@pytest.mark.parametrize("friction", [True, False])
@pytest.mark.parametrize("probe", [None, (0.05, 10.0)])
@pytest.mark.parametrize("compiled", [False, True])
def test_the_detector_is_refused_on_a_closed_chain(friction: bool, probe: Any,
                                                   compiled: bool) -> None:
    """With and without the probe (and its leak allowance at 20 % model error), regulating
    and along the circle, in the Python loop and the compiled step: one line, before a
    sample."""
    pm = _pm(friction)
    extra = {} if probe is None else {"detect_probe": probe, "model_error": 0.2}
    for ref in (None, CIRCLE):
        s = ArmSettings(duration=0.5, fault_mode="detect", reference=parse_reference(ref),
                        **extra)
        with pytest.raises(ConfigurationError, match=WHY):
            simulate_arm(pm, s, compiled=compiled)


def test_a_told_fault_on_a_closed_chain_keeps_working() -> None:
    """Motor 2 off at 0.5 s on the circle, told (``known``): both loops the same run, and the
    two motors left track as a healthy run does (the 3 motors drive 2 freedoms)."""
    pm = _pm(False)
    s = ArmSettings(duration=1.5, fault_mode="known", reference=parse_reference(CIRCLE),
                    faults=parse_faults(["motor2:off@0.5"], 3))
    py, cc = _both(pm, s)
    assert py.status == "completed", py.message
    assert_same(py, cc)
    healthy = simulate_arm(pm, ArmSettings(duration=1.5, reference=parse_reference(CIRCLE)))
    after = py.t >= 1.0
    rms = float(np.sqrt(np.mean(np.sum(py.x[after, :2] ** 2, axis=1))))
    rms0 = float(np.sqrt(np.mean(np.sum(healthy.x[after, :2] ** 2, axis=1))))
    assert rms <= 3.0 * rms0, (rms, rms0)
    assert np.all(py.tau[py.t >= 0.501, 1] == 0.0)  # the law leaves the dead motor alone


def test_a_serial_arm_keeps_its_detector() -> None:
    """No loop, no refusal: arm7 runs the detector (its healthy start isolates nothing)."""
    res = simulate_arm(from_mjcf(ARM7_XML, ee="ee"),
                       ArmSettings(duration=0.2, fault_mode="detect",
                                   reference=parse_reference("circle:0.03,0.5")))
    assert res.status == "completed" and "residual" in res.extras
    assert [e for e in res.meta["events"] if e[1] == "detected"] == []
