"""A path the torque cannot follow (issue 24): the adaptation's anti-windup, and the summary's
row and the .rrd's event that say where the path became infeasible under the torque limit.

The issue's case: C2 on the 3 cm circle through the whole robot (encoders and the Kalman
filter, 20% model error, a 0.5 kg payload at 3 s, the projection guard), motor 2 off at 5 s
and found by the detector, a 0.5 N m limit per motor. Adapting through the clipped torque ran
Chat to the projection's bound (|Chat|_F = 50; |C2|_F = 27.4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.io.fault_summary import fault_rows
from clfadapt.run.scenarios import Scenario, run
from clfadapt.sim.faults import INFEASIBLE_SHARE, MotorStage, infeasible_spans
from clfadapt.taskspace.law import TaskSpaceLaw

ISSUE = {"case": "C2", "reference": "circle:0.03,0.5", "x0": np.zeros(4),
         "faults": ("motor2:off@5",), "fault_mode": "detect", "duration": 20.0,
         "rms_window": (6.0, 20.0), "encoder": 65536, "estimator": "kalman",
         "model_error": 20.0, "seed": 3, "payload": (0.5, 3.0), "torque_limit": 0.5,
         "adapt_guard": "projection"}


def _chat_error(res) -> tuple[float, float]:
    """(|Chat - C|_F at the end, the largest |Chat|_F over the run)."""
    ch = res.c_hat.reshape(-1, 4)
    return (float(np.linalg.norm(ch[-1] - res.c_true.reshape(-1))),
            float(np.max(np.linalg.norm(ch, axis=1))))


@pytest.fixture(scope="module")
def issue_runs():
    return {aw: run(Scenario(plant="manipulator", anti_windup=aw, **ISSUE))
            for aw in (True, False)}


def test_the_issue_case_winds_up_without_it_and_not_with_it(issue_runs) -> None:
    """Without anti-windup Chat reaches the projection's bound (50) and ends 25.5 N s/m from
    C2 (93%); frozen while the command is clipped, it stays below 21 and ends 21.3 from C2
    (78%): closer, and bounded away from the guard's bound."""
    err_on, peak_on = _chat_error(issue_runs[True])
    err_off, peak_off = _chat_error(issue_runs[False])
    assert peak_off == pytest.approx(50.0, rel=1e-6)  # the windup the issue saw
    assert peak_on < 0.5 * 50.0
    assert err_on < err_off - 3.0
    assert err_on < 0.8 * float(np.linalg.norm(issue_runs[True].c_true))
    for res in issue_runs.values():
        assert res.status == "completed"
        assert res.meta["anti_windup"] is (res is issue_runs[True])


def test_the_issue_case_says_where_the_path_became_infeasible(issue_runs) -> None:
    for aw, res in issue_runs.items():
        spans = res.meta["infeasible"]
        assert len(spans) == 1
        t0, t1, peak, to_end = spans[0]
        assert t0 == 5.0 and t1 == 20.0 and to_end and 0.5 < peak < 0.8
        start, frac = res.meta["over_after"]
        assert start == 5.0 and 0.5 < frac < 0.75
        rows = dict(fault_rows(res))
        assert rows["path feasibility"].startswith(
            "infeasible under the torque limit from t = 5.000 s on (commanded beyond it on "
            "more than 33% of each 1 s window)")
        assert ("the adaptation frozen there (anti-windup)" in rows["path feasibility"]) is aw
        ev = [e for e in res.meta["fault_events"] if e[1] == "infeasible"]
        assert len(ev) == 1 and ev[0][0] == 5.0
        assert "path infeasible under the 0.5 N m limit from t = 5.000 s on" in ev[0][3]
        times = [e[0] for e in res.meta["fault_events"]]
        assert times == sorted(times)  # in time order among the supervisor's


def test_the_event_reaches_the_recording(issue_runs, tmp_path) -> None:
    """The .rrd's events panel gets it, as a warning."""
    from clfadapt.io import fault_recording

    logged = []

    class _Rec:
        def log_event(self, t, text, level):
            logged.append((t, text, level))

        def add_series_panel(self, *a, **k):
            pass

        def log_static(self, *a, **k):
            pass

        def send_columns(self, *a, **k):
            pass

    fault_recording.log_faults(_Rec(), issue_runs[True])
    hits = [e for e in logged if "path infeasible" in e[1]]
    assert len(hits) == 1 and hits[0][0] == 5.0 and hits[0][2] == "warn"


def test_a_run_whose_limit_never_binds_is_the_same_bit_for_bit() -> None:
    """The whole robot's own row (C1, motor 1 off at 5 s), shortened to 7 s: the limit never
    binds, so freezing changes nothing, and no feasibility row is printed."""
    base = {**ISSUE, "case": "C1", "faults": ("motor1:off@5",), "duration": 7.0}
    on, off = (run(Scenario(plant="manipulator", anti_windup=aw, **base))
               for aw in (True, False))
    assert on.meta["commanded_over_limit"] == 0.0
    for name in ("x", "c_hat", "tau", "W"):
        assert np.array_equal(getattr(on, name), getattr(off, name)), name
    assert on.meta["infeasible"] == [] and "path feasibility" not in dict(fault_rows(on))


def test_a_limit_that_binds_changes_the_run_only_through_the_frozen_samples() -> None:
    """Regulation from the default start under 0.1 N m (clipped at the start): with
    anti-windup Chat does not move on a clipped sample, and does on the others."""
    sc = Scenario(plant="manipulator", duration=0.6, torque_limit=0.1)
    res = run(sc)
    over = np.any(np.abs(res.extras["tau_cmd"]) > 0.1, axis=1)
    assert 0.1 < over.mean() < 1.0
    step = np.abs(np.diff(res.c_hat.reshape(-1, 4), axis=0)).max(axis=1)
    assert np.all(step[over[:-1]] == 0.0)
    assert np.all(step[~over[:-1]][1:] > 0.0)


def _law(aw: float | None) -> TaskSpaceLaw:
    return TaskSpaceLaw(gamma=1e4, feedforward=True, anti_windup=aw)


J3 = [[1.0, 0.0], [0.5, math.sqrt(3) / 2], [-0.5, math.sqrt(3) / 2]]
M2 = [[1.0, 0.1], [0.1, 2.0]]


@pytest.mark.parametrize("x1", [1e-4, 0.05])
def test_the_kernel_freezes_exactly_where_a_command_is_beyond_the_limit(x1: float) -> None:
    args = (x1, -x1, 0.01, 0.0, 0.02, 0.0, 0.0, 0.0, M2, J3, [0.0, 0.0], 1.0, 2.0, 3.0, 4.0)
    free = _law(None).track_floats(*args)
    big = max(abs(v) for v in free[0])
    for lim in (0.5 * big, 2.0 * big, big):
        got = _law(lim).track_floats(*args)
        assert got[0] == free[0] and got[5:] == free[5:]  # tau, V, a, beta: untouched
        frozen = lim < big
        assert (got[1:5] == (0.0, 0.0, 0.0, 0.0)) is frozen
        if not frozen:
            assert got[1:5] == free[1:5] and any(v != 0.0 for v in free[1:5])


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan])
def test_the_limit_must_be_positive(bad: float) -> None:
    with pytest.raises(ConfigurationError, match="anti-windup"):
        _law(bad)


def test_infeasible_spans() -> None:
    dt = 0.1  # 10 samples a 1 s window
    third = INFEASIBLE_SHARE
    assert 0.3 < third < 0.34
    w = [0, 4, 3, 5, 10, 2, 4, 4]  # clipped samples per window: > 3.33 is infeasible
    over = np.concatenate([np.arange(10) < k for k in w] + [np.ones(7, bool)])
    got = infeasible_spans(over, dt)
    assert got == [(1.0, 2.0, 0.4, False), (3.0, 5.0, 1.0, False), (6.0, 8.0, 0.4, True)]
    # aligned at a fault: the windows start there; before it nothing counts
    got = infeasible_spans(over, dt, start=3.0)
    assert got == [(3.0, 5.0, 1.0, False), (6.0, 8.0, 0.4, True)]
    got = infeasible_spans(over, dt, start=1.5)  # windows [1.5, 2.5), ...: 3, 5, 5, 7, 4, 4, 5
    assert got == [(2.5, 8.5, 0.7, True)]
    assert infeasible_spans(np.ones(9, bool), dt) == []  # no whole window
    assert infeasible_spans(np.zeros(40, bool), dt) == []
    with pytest.raises(ConfigurationError):
        infeasible_spans(over, dt, window=0.01)


def test_the_motors_keep_a_flag_per_command() -> None:
    st = MotorStage(3, (), limit=1.0)
    for tau in ([0.5, 0.0, 0.0], [1.5, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.01]):
        st.deliver(0.0, tau)
    assert st.over_flags().tolist() == [False, True, False, True]
    assert st.over_fraction() == 0.5
    assert MotorStage(3, ()).over_flags().size == 0


def test_the_windows_are_aligned_at_the_first_fault() -> None:
    """Clipped from the fault at 0.5 s on: one span from 0.5 s (aligned at 0 it would start
    at 0, before the fault), and the share after the fault is 1."""
    from clfadapt.run.fault_runs import _feasibility
    from clfadapt.sim.faults import parse_faults

    faults = tuple(parse_faults(["motor2:off@0.5", "motor3:off@0.9"], 3))
    st = MotorStage(3, faults, limit=1.0)
    for i in range(2500):
        st.deliver(i * 1e-3, [2.0 if i >= 500 else 0.0, 0.0, 0.0])
    meta: dict = {}
    ev = _feasibility(meta, st, faults, 1e-3, 1.0)
    assert meta["infeasible"] == [[0.5, 2.5, 1.0, True]]
    assert meta["over_after"] == (0.5, 1.0)
    assert [e[:3] for e in ev] == [(0.5, "infeasible", 0)]
