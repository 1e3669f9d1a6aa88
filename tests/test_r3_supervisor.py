"""Issue 28, the supervisor: an isolation must leave two healthy motors (condition (8) of
:mod:`clfadapt.taskspace.fault_tolerant` needs two rows of D J that span the plane).

The detector is a script here (it declares the motors it is told to, at the samples it is
told to), so what is tested is the supervisor's rule alone, against a count by hand: with k
motors, declarations of distinct motors are accepted while at least three motors are healthy
(one isolation then leaves two) and refused, with one ``not-isolated`` event per motor,
once only two are (then a declaration swaps the last isolation, or is refused: issue 24).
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

    def restart(self) -> None:  # after a swap (issue 24): nothing to forget in a script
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
    """Every motor declared in turn (samples 1, 3, 5, ...): the first k - 2 are isolated
    plainly; every later declaration either swaps (the last isolation taken back, issue 24)
    or is refused, so that two motors stay healthy at every sample."""
    script = {1 + 2 * j: j for j in range(k)}
    ctrl, det = _run(k, script)
    ev = [(e.kind, e.motor) for e in ctrl.events
          if e.kind in ("detected", "reversed", "not-isolated")]
    assert ev[:accepted] == [("detected", m) for m in range(1, accepted + 1)]
    later = ev[accepted:]
    for i, (kind, _) in enumerate(later):  # a later isolation only with a take-back
        if kind == "detected":
            assert i > 0 and later[i - 1][0] == "reversed", ev
    eff = [1.0] * k if ctrl.effectiveness is None else list(ctrl.effectiveness)
    assert sum(e > 0.0 for e in eff) == 2
    if k == 2:  # nothing to take back: every declaration refused, once
        assert ev == [("not-isolated", 1), ("not-isolated", 2)]
    # the detector is told which motors are out: after the last check, those believed off
    assert det.excluded[-1] == [e == 0.0 for e in eff]
    # isolation times: the clock of the supervisor, n dt at the n-th call
    assert [t for t, _ in ctrl.detections()][:accepted] == pytest.approx(
        [1e-3 * (1 + 2 * j) for j in range(accepted)])


def test_a_refused_motor_is_reported_once_and_the_law_keeps_running() -> None:
    """Three motors: motor 2 isolated at sample 2, swapped for motor 3 at sample 4, then
    motor 2 declared again at samples 6..9: the data have contradicted every belief, so the
    belief is kept: one not-isolated event (at its first declaration), motor 2 driven."""
    script = {2: 1, 4: 2, **{n: 1 for n in range(6, 10)}}
    ctrl, _ = _run(3, script)
    assert [m for _, m in ctrl.detections()] == [2, 3]
    ev = [(e.kind, e.motor, e.t) for e in ctrl.events if e.kind == "not-isolated"]
    assert ev == [("not-isolated", 2, pytest.approx(6e-3))]
    tau = ctrl.law_floats(0.01, -0.005, 0.02, 0.01, [[1.0, 0.1], [0.1, 1.2]], J4[:3],
                          [0.0, 0.0], 0.0, 0.0, 0.0, 0.0)[0]
    assert tau[2] == 0.0 and tau[0] != 0.0 and tau[1] != 0.0
    assert np.all(np.isfinite(tau))
