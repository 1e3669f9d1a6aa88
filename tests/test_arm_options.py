"""The planar example's options on a ``--model`` arm (docs/own-robot.md, "Options on an
arm"): the anti-windup in the Python arm loop and in the compiled step, and the command
line's ``--anti-windup``, ``--rms-window``, ``--log-every``, ``--fault-nan-at``,
``--boundary-layer``; what stays refused says why."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.references import parse_reference

FIELDS = ("x", "tau", "c_hat", "V", "W", "a", "beta", "saturated")


@pytest.fixture(scope="module")
def arm7_smooth() -> Any:
    r = from_mjcf(ARM7_XML, ee="ee")
    r.model.dof_frictionloss[:] = 0.0
    return r


def _circle(share: float, **kw: Any) -> ArmSettings:
    """arm7 on an 8 cm circle at 2 Hz: at a 0.225 share the command asks beyond the limit on
    about 5% of the samples (from 0.63 s on)."""
    return ArmSettings(duration=1.0, torque_share=share,
                       reference=parse_reference("circle:0.08,2"), **kw)


def _same(a: Any, b: Any) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in FIELDS)


def test_anti_windup_changes_nothing_on_a_run_that_never_saturates(arm7_smooth: Any) -> None:
    off = simulate_arm(arm7_smooth, _circle(0.3))
    on = simulate_arm(arm7_smooth, _circle(0.3, anti_windup=True))
    assert not off.saturated.any()
    assert _same(off, on)
    assert on.meta["anti_windup"] is True and off.meta["anti_windup"] is False


def test_anti_windup_holds_chat_exactly_on_the_saturated_samples(arm7_smooth: Any) -> None:
    off = simulate_arm(arm7_smooth, _circle(0.225))
    on = simulate_arm(arm7_smooth, _circle(0.225, anti_windup=True))
    assert on.status == "completed" and on.saturated.sum() >= 20
    ch = on.c_hat.reshape(on.t.size, -1)
    moved = np.any(ch[1:] != ch[:-1], axis=1)  # Chat of sample i + 1 against sample i
    sat = on.saturated[:-1]
    assert not moved[sat].any()  # held on every clipped sample
    assert moved[1:][~sat[1:]].all()  # and adapting on every other one (at t = 0 the
    # path starts on the reference: X = 0, w = 0, Chat' = 0)
    # up to the first clipped sample the two runs are one; Chat differs right after it
    i0 = int(np.argmax(off.saturated))
    assert off.saturated[i0] and on.saturated[i0]
    for f in FIELDS:
        assert np.array_equal(getattr(off, f)[: i0 + 1], getattr(on, f)[: i0 + 1]), f
    assert not np.array_equal(off.c_hat[i0 + 1], on.c_hat[i0 + 1])
    assert np.array_equal(on.c_hat[i0 + 1], on.c_hat[i0])


def test_the_compiled_step_takes_the_anti_windup(arm7_smooth: Any) -> None:
    """The same decisions as the Python loop on every sample, the rows to the compiled
    step's tolerance (tests/test_arm_compiled.py)."""
    from tests.test_arm_compiled import assert_same_run

    s = _circle(0.225, anti_windup=True)
    py = simulate_arm(arm7_smooth, s)
    cc = simulate_arm(arm7_smooth, s, compiled="wait")
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    assert py.saturated.sum() >= 20
    assert_same_run(py, cc)
    ch = cc.c_hat.reshape(cc.t.size, -1)
    assert not np.any(ch[1:] != ch[:-1], axis=1)[cc.saturated[:-1]].any()
    off = simulate_arm(arm7_smooth, _circle(0.225), compiled="wait")
    assert float(np.max(np.abs(off.c_hat - cc.c_hat))) > 1e-6  # the kernel's flag acts
