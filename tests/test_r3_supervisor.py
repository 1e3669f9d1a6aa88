"""Issue 28, the supervisor: an isolation must leave two healthy motors (condition (8) of
:mod:`clfadapt.taskspace.fault_tolerant` needs two rows of D J that span the plane).

The detector is a script here (it declares the motors it is told to, at the samples it is
told to), so what is tested is the supervisor's rule alone, against a count by hand: with k
motors, declarations of distinct motors are accepted while at least three motors are healthy
(one isolation then leaves two) and refused, with one ``not-isolated`` event per motor,
once only two are.
"""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.taskspace.fault_aware import FaultAwareController

J4 = [[1.0, 0.2], [-0.3, 1.0], [-0.8, -0.6], [0.6, -0.9]]


class ScriptedDetector:
    """Declares ``script[n]`` (0-based motor) at the n-th check; records what it was told."""

    def __init__(self, script: dict[int, int]) -> None:
        self.script = script
        self.n = 0
        self.excluded: list[list[bool]] = []

    def fresh(self) -> ScriptedDetector:
        return self

    def check(self, t: float, x2x: float, x2y: float, excluded: list[bool]) -> int | None:
        self.excluded.append(list(excluded))
        j = self.script.get(self.n)
        self.n += 1
        return j

    def store(self, *args, **kwargs) -> None:
        pass


def _run(k: int, script: dict[int, int], n: int = 12) -> tuple[FaultAwareController,
                                                               ScriptedDetector]:
    det = ScriptedDetector(script)
    ctrl = FaultAwareController(mode="detect", detector=det, dt=1e-3)
    J = J4[:k]
    for _ in range(n):
        ctrl.law_floats(0.01, -0.005, 0.02, 0.01, [[1.0, 0.1], [0.1, 1.2]], J, [0.0, 0.0],
                        0.0, 0.0, 0.0, 0.0)
    return ctrl, det


@pytest.mark.parametrize(("k", "accepted"), [(2, 0), (3, 1), (4, 2)])
def test_isolations_stop_when_two_healthy_motors_are_left(k: int, accepted: int) -> None:
    """Every motor declared in turn (samples 1, 3, 5, ...): the first k - 2 are isolated,
    the rest refused; the refused ones stay healthy."""
    script = {1 + 2 * j: j for j in range(k)}
    ctrl, det = _run(k, script)
    detected = [m for _, m in ctrl.detections()]
    assert detected == list(range(1, accepted + 1))
    refused = [e.motor for e in ctrl.events if e.kind == "not-isolated"]
    assert refused == list(range(accepted + 1, k + 1))
    eff = [1.0] * k if ctrl.effectiveness is None else list(ctrl.effectiveness)
    assert eff == [0.0] * accepted + [1.0] * (k - accepted)
    assert sum(e > 0.0 for e in eff) == (2 if k >= 2 else k)
    # the detector is told which motors are already out: after the last check, those isolated
    assert det.excluded[-1] == [True] * accepted + [False] * (k - accepted)
    # isolation times: the clock of the supervisor, n dt at the n-th call
    assert [t for t, _ in ctrl.detections()] == pytest.approx(
        [1e-3 * (1 + 2 * j) for j in range(accepted)])


def test_a_refused_motor_is_reported_once_and_the_law_keeps_running() -> None:
    """Three motors: motor 2 isolated at sample 2, then motor 3 declared at samples 4..9: one
    not-isolated event (at its first declaration), motor 3 still driven."""
    script = {2: 1, **{n: 2 for n in range(4, 10)}}
    ctrl, _ = _run(3, script)
    assert ctrl.detections() == [(pytest.approx(2e-3), 2)]
    ev = [(e.kind, e.motor, e.t) for e in ctrl.events if e.kind == "not-isolated"]
    assert ev == [("not-isolated", 3, pytest.approx(4e-3))]
    tau = ctrl.law_floats(0.01, -0.005, 0.02, 0.01, [[1.0, 0.1], [0.1, 1.2]], J4[:3],
                          [0.0, 0.0], 0.0, 0.0, 0.0, 0.0)[0]
    assert tau[1] == 0.0 and tau[0] != 0.0 and tau[2] != 0.0
    assert np.all(np.isfinite(tau))
