"""The arm's peers through imperfect sensing and the Kalman estimator (``--peer NAME
--encoder 65536 --estimator kalman`` or ``--noise``).

What a peer reads (the choice, ``ArmSettings.peer``): the estimator's (X1, X2), as the law
does, and not its disturbance estimate d^. The peers stay the textbook laws (their proofs
have no disturbance observer), and d^ would double what they model already: the filter
predicts the error's acceleration with the model the peer believes (computed torque's C,
Slotine-Li's Chat), so d^ holds the rest, which Slotine-Li's Chat' is driven by; fed
forward it would cancel the very error s the adaptation learns from."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim import arm_loop
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.taskspace import tracking_peers
from tests.test_arm_peers import ARM3, Q3

SENSORS = {"encoder": {"encoder": (65536, None)}, "noise": {"noise": (1e-4, 1e-3)}}


def _recorded(monkeypatch: pytest.MonkeyPatch) -> dict[str, list]:
    """Record what each peer is given (X1, X2) and returns (F), and the task force the loop
    allocates (the least-norm command's F)."""
    rec: dict[str, list] = {"X1": [], "X2": [], "F": [], "alloc": []}
    for cls, meth in ((tracking_peers.ComputedTorqueND, "force"),
                      (tracking_peers.PDPlusND, "step"), (tracking_peers.SlotineLiND, "step")):
        real = getattr(cls, meth)

        def wrap(self, X1, X2, *a, _real=real, **k):
            out = _real(self, X1, X2, *a, **k)
            rec["X1"].append(np.array(X1))
            rec["X2"].append(np.array(X2))
            rec["F"].append(np.array(out if isinstance(out, np.ndarray) else out[0]))
            return out

        monkeypatch.setattr(cls, meth, wrap)
    real_lnc = tracking_peers.least_norm_command

    def lnc(F, *a, **k):
        rec["alloc"].append(np.array(F))
        return real_lnc(F, *a, **k)

    monkeypatch.setattr(tracking_peers, "least_norm_command", lnc)
    monkeypatch.setattr(arm_loop, "least_norm_command", lnc)
    return rec


@pytest.mark.parametrize(("robot", "peer", "sensor"), [
    ("arm7", "computed-torque", "encoder"), ("arm3", "computed-torque", "noise"),
    ("arm3", "pd", "encoder"), ("arm3", "slotine-li", "noise"),
    ("arm3", "slotine-li-x2", "encoder")])
def test_a_peer_composes_with_the_estimator(robot: str, peer: str, sensor: str,
                                            tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """1 s from 54 mm: the run completes and converges as with exact sensing (within 10 %
    of its error at 1 s: measured over 2 s on arm7's computed torque 1.428 vs 1.425 mm with
    encoders, on the 3-dof arm 0.598 vs 0.598 mm), the peer is given the estimate (not the
    sensed error, which differs), and the force it returns is the force allocated: no d^
    added."""
    if robot == "arm7":
        def make():
            return from_mjcf(ARM7_XML, ee="ee")
    else:
        p = tmp_path / "arm3.xml"
        p.write_text(ARM3)

        def make():
            return from_mjcf(p, ee="tip", q0=Q3)
    exact = simulate_arm(make(), ArmSettings(duration=1.0, peer=peer))
    rec = _recorded(monkeypatch)
    res = simulate_arm(make(), ArmSettings(duration=1.0, peer=peer, estimator=True,
                                           **SENSORS[sensor]))
    assert res.status == exact.status == "completed", res.message
    assert res.meta["peer"] == peer and res.meta["estimator"].startswith("kalman")
    m = res.meta["m"]
    e, e0 = (np.linalg.norm(r.x[:, :m], axis=1) for r in (res, exact))
    assert e[-1] < 0.5 * e[0] and abs(e[-1] - e0[-1]) <= 0.1 * e0[-1], (e[-1], e0[-1])
    n = res.t.size
    X1, X2 = np.array(rec["X1"]), np.array(rec["X2"])
    assert X1.shape == (n, m)
    est, meas = res.extras["x_est"], res.extras["x_meas"]
    np.testing.assert_array_equal(X1, est[:, :m])
    np.testing.assert_array_equal(X2, est[:, m:])
    assert np.abs(meas[:, m:] - est[:, m:]).max() > 1e-6  # the estimate is not the reading
    np.testing.assert_array_equal(np.array(rec["alloc"]), np.array(rec["F"]))
    if peer.startswith("slotine-li"):
        assert np.any(res.c_hat[-1] != 0.0)
