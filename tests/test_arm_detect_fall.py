"""The arm detector while the arm falls (:mod:`clfadapt.taskspace.fault_detect_nd`, "A loss
is a step", and "A joint at its limit"): a change that one lag fits along a motor and another
lag does not is no motor's loss; a row held at a joint limit returns to the test only once
its own change has settled; a stop's torque changing restarts the test. Each on synthetic
residuals against ``ArmDetector.check`` and the arm kernel's fit
(``tests/test_arm_compiled._kernel_fit``), and on the shipped arm7 with motor 2 off on the
circle (before: motor 6 declared too, at +356 ms and, once that was answered, at +1008 ms),
in the Python loop and the compiled step."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim import arm_compiled
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_faults
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.fault_detect_nd import ArmDetector
from tests.test_arm_compiled import _kernel_fit

N = 4
H = np.eye(N) * np.array([2.0, 1.0, 3.0, 0.5])  # a serial arm: motor j on joint j
MQ = np.eye(N)  # (the kernel's h_j = (Minv B_j^T) M_q with B = H: H itself)


def _det(limits: bool = False) -> ArmDetector:
    """lags 8 and 25 samples (16 and 50 ms at 2 ms); the noise term negligible, so each
    lag's threshold is the drift bound scaled with the lag."""
    return ArmDetector(
        0.002,
        np.full(N, 1e-9),
        1e-3,
        hold_s=0.025,
        lag_s=0.015,
        long_lag_s=0.05,
        confirm_s=0.025,
        limits=(np.full(N, -1.0), np.full(N, 1.0)) if limits else None,
    )


def _run(
    det: ArmDetector, rs: np.ndarray, qs: np.ndarray | None = None
) -> tuple[list[tuple[int, int]], list[str]]:
    """Every sample through ``check`` and, before it, the kernel's fit on the same state:
    handed to Python exactly where the check declares, reports or restarts."""
    ex = np.zeros(N, dtype=bool)
    got, notes = [], []
    for i, r in enumerate(rs):
        q = None if qs is None else qs[i]
        want = _kernel_fit(det, r, H, ex, MQ, MQ, H, q)
        j, _, note = det.check(r, H, ex, q=q)
        restart = j is None and note is None and det._quiet == det.hold and not det._hist
        if want is None:
            assert j is None and note is None, i
        else:
            assert want[0] == (j is not None or note is not None or restart), i
        if j is not None:
            got.append((i, j))
        if note:
            notes.append(note)
    return got, notes


def test_a_change_the_long_lag_does_not_fit_along_the_motor_is_not_declared() -> None:
    """Joints 2 and 3 move together by 2.8 long-lag thresholds (no single motor: reported
    once), then, within the long lag, joint 1 swings out by 4 short-lag thresholds and back:
    the short lag fits motor 1 alone (rest 0), the long lag sees the swing with the joints
    2-3 move (rest 2.8 of 3.1 thresholds). Not declared (the note says which lags
    disagree); with the rule off (the earlier detector) motor 1 was. A step along motor 1
    alone, both lags fitting it, is declared as before."""
    det = _det()
    th_s, th_l = det.thrs
    rs = np.zeros((520, N))
    rs[300:, 1:3] += 2.0 * th_l[1:3] * np.clip((np.arange(300, 520) - 300) / 5, 0, 1)[:, None]
    up = np.clip((np.arange(520) - 306) / 8, 0, 1) - np.clip((np.arange(520) - 314) / 8, 0, 1)
    rs[:, 0] += 4.0 * th_s[0] * up
    rs[450:, 0] += 4.0 * th_s[0]  # a loss along motor 1: a step
    got, notes = _run(det, rs)
    assert got == [(450 + det.P - 1, 0)], got
    assert any("motor 1 explains it over 16 ms, not over 50 ms (no step)" in s for s in notes)
    old = _det()
    old._step_off = lambda *a: None  # type: ignore[method-assign]  # the rule off
    ex = np.zeros(N, dtype=bool)
    first = next(i for i, r in enumerate(rs) if old.check(r, H, ex)[0] is not None)
    assert 306 < first < 330


def test_a_held_row_returns_only_once_its_change_has_settled() -> None:
    """Joint 3 leaves its limit at sample 200 after a stop's torque of 100 thresholds,
    whose tail in the residual decays with a 12-sample time constant (a filter's response
    to a large step): at the end of the row's memory (lag + settling) it still changes by
    more than a threshold, and the earlier detector declared motor 3 there; now the row
    stays held until its change is within the test over the filter's settling time, and a
    loss of motor 3 after that is declared."""
    det = _det(limits=True)
    th_s = det.thrs[0]
    t = np.arange(700)
    rs = np.zeros((700, N))
    rs[:, 2] = 100.0 * th_s[2] * np.where(t < 200, 1.0, np.exp(-(t - 200) / 12.0))
    rs[600:, 2] += -3.0 * th_s[2]  # motor 3 loses its torque later
    qs = np.zeros((700, N))
    qs[:200, 2] = 1.0
    got, _ = _run(det, rs, qs)
    assert got == [(600 + det.P - 1, 2)], got
    assert det.limit_memory == 37
    old = _det(limits=True)
    old._unsettle = lambda *a: None  # type: ignore[method-assign]  # released at the memory
    ex = np.zeros(N, dtype=bool)
    first = next(i for i in range(700) if old.check(rs[i], H, ex, q=qs[i])[0] is not None)
    assert 200 + old.limit_memory < first < 300


def test_a_stop_torque_changing_restarts_the_test() -> None:
    """Joint 4 rests on its limit; from sample 200 its stop's torque pulses (3 thresholds
    for 8 samples in every 25: a long lag apart it is the same, and its change over the
    short lag is 0 for 9 samples of each 25) while a leak of 2.5 thresholds per lag builds
    up along joint 1 (the stop's knock-on: velocities, and what the model misses with them,
    jump with it). The earlier detector, held only on the samples the stop changed,
    declared motor 1 in each quiet stretch (first at 216); now the failing test restarts on
    each sample the stop changes (held for the filter's settling, the history forgotten),
    and nothing is declared while the stop pulses."""
    det = _det(limits=True)
    th_s = det.thrs[0]
    t = np.arange(400)
    rs = np.zeros((400, N))
    rs[:, 3] = 3.0 * th_s[3] * ((t >= 200) & ((t - 200) % 25 < 8))
    rs[:, 0] = 2.5 * th_s[0] * np.maximum(t - 200, 0) / 8
    qs = np.zeros((400, N))
    qs[:, 3] = 1.0
    got, _ = _run(det, rs, qs)
    assert got == []
    old = _det(limits=True)

    def held() -> None:  # the earlier rule: held on the failing sample only
        old._run = 0

    old._stop_changed = held  # type: ignore[method-assign]
    ex = np.zeros(N, dtype=bool)
    first = next(i for i in range(400) if old.check(rs[i], H, ex, q=qs[i])[0] is not None)
    assert first == 216


@pytest.fixture(scope="module")
def arm7():
    return from_mjcf(ARM7_XML, ee="ee")


@pytest.mark.parametrize("layer", [None, "auto"])
def test_arm7_motor_2_off_on_the_circle_declares_motor_2_alone(arm7, layer) -> None:
    """The shipped arm7's circle, motor 2 off at 3 s, exact sensing: motor 2 is declared at
    +12 ms and no motor after it while the arm falls onto joint 2's limit (before: motor 6 at
    +356 ms, a false alarm, the hidden C's change along joint 6 in the fall; with the exact
    friction cover the +356-ms change is reported as "not over 50 ms (no step)"). Under the
    boundary layer, to 4.1 s (before, with the lags' rule alone, motor 6 at +1008 ms as the
    arm bounced on joint 2's stop). The Python loop and the compiled step alike."""
    kw = {} if layer is None else {"boundary_layer": layer}
    s = ArmSettings(
        duration=3.5 if layer is None else 4.1,
        reference=parse_reference("circle:0.03,0.5"),
        fault_mode="detect",
        faults=parse_faults(["motor2:off@3"], 7),
        **kw,
    )
    loops = [False] + (["wait"] if arm_compiled.cache.available() is None else [])
    for loop in loops:
        res = simulate_arm(arm7, s, compiled=loop)
        ev = res.meta["events"]
        det = [(round(t, 3), txt[:7]) for t, kind, txt in ev if kind == "detected"]
        assert det == [(3.012, "motor2 ")], (loop, det)
        if layer is None:
            assert any(
                kind == "not-isolated" and round(t, 3) == 3.356 and "no step" in txt
                for t, kind, txt in ev
            ), (loop, ev)
