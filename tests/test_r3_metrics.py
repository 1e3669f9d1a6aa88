"""Issue 28, metrics and summary rows: the chunked accumulators of :mod:`clfadapt.io.metrics`
against references written here from the definitions (a loop over the samples, not the
accumulators' code), on series built so that the cases the issue names occur: the last
excursion at one of the final samples, a fault that falls exactly on a sample, a run that
never leaves the band after the fault, several faults, and the printed saturated share.

Each property is checked over random chunkings too: the loop feeds the accumulators in
chunks whose boundaries fall anywhere.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clfadapt.io.metrics import FigureSpec, RunningFigures, RunningMetrics, spec_from_meta
from clfadapt.io.result import SimulationResult

K = 2
PROP = settings(max_examples=60, deadline=None, derandomize=True)


def _rows(t: np.ndarray, x: np.ndarray, sat: np.ndarray | None = None,
          W: np.ndarray | None = None) -> np.ndarray:
    n = len(t)
    rows = np.zeros((n, 14 + K))
    rows[:, 0], rows[:, 1:5] = t, x
    if W is not None:
        rows[:, 10 + K] = W
    if sat is not None:
        rows[:, 13 + K] = sat
    return rows


def _feed(acc, rows: np.ndarray, cuts: list[int]) -> None:
    lo = 0
    for c in [*sorted(set(cuts)), len(rows)]:
        if lo < c <= len(rows):
            acc.add(rows[lo:c])
            lo = c
    if lo < len(rows):
        acc.add(rows[lo:])


def _ref_settle(t, e) -> float:
    """The time of the sample after the last one at or above 2% e[0]; nan when that is the
    final sample or the one before it (or the series ends above); t[0] when none is above
    after the start (e[0] itself is always at or above its band unless e[0] = 0)."""
    band = 0.02 * e[0]
    above = [i for i in range(len(e)) if e[i] >= band]
    n = len(e)
    if not above:
        return float(t[0])
    last = above[-1]
    if last == n - 1 or last == n - 2:
        return float("nan")
    return float(t[last + 1])


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-12, abs=1e-15)


@st.composite
def _series(draw):
    """n samples, |X1(0)| = 1 and the rest below the band except at drawn indices, which are
    biased towards the end of the run (the near-end cases)."""
    n = draw(st.integers(3, 40))
    near_end = draw(st.lists(st.integers(max(1, n - 4), n - 1), max_size=2))
    anywhere = draw(st.lists(st.integers(1, n - 1), max_size=3))
    cuts = draw(st.lists(st.integers(1, n - 1), max_size=4))
    return n, sorted(set(near_end + anywhere)), cuts


@PROP
@given(_series())
def test_settling_of_x1_and_of_the_state_near_the_end(case) -> None:
    n, above, cuts = case
    t = 0.1 * np.arange(n)
    x = np.zeros((n, 4))
    x[:, 0] = 0.001  # below 2% of 1: inside the band
    x[0, 0] = 1.0
    x[above, 0] = 0.5
    rows = _rows(t, x)
    fig, met = RunningFigures(K, FigureSpec((0.0, t[-1]))), RunningMetrics(K)
    _feed(fig, rows, cuts)
    _feed(met, rows, cuts)
    e = np.abs(x[:, 0])
    ref = _ref_settle(t, e)
    assert _same(fig.figures().settle_x1_s, ref), (above, cuts)
    assert _same(met.metrics().settle_2pct_s, ref), (above, cuts)
    # and the same rule over the kept arrays (SimulationResult.metrics)
    res = _result(n, np.zeros(n, dtype=bool), None, x=x)
    assert _same(res.metrics().settle_2pct_s, ref), (above, cuts)


def test_settling_at_the_last_three_samples_by_hand() -> None:
    """n = 10, dt = 0.1: the last sample above at index 7 settles at t[8] = 0.8 s; at 8 or 9
    (only the final sample or none inside) it is not settled."""
    t = 0.1 * np.arange(10)
    for last, want in ((7, 0.8), (8, float("nan")), (9, float("nan")), (6, 0.7)):
        x = np.zeros((10, 4))
        x[0, 0] = 1.0
        x[last, 0] = 0.5
        for chunk in (1, 3, 10):
            fig, met = RunningFigures(K, FigureSpec((0.0, 1.0))), RunningMetrics(K)
            _feed(fig, _rows(t, x), list(range(chunk, 10, chunk)))
            _feed(met, _rows(t, x), list(range(chunk, 10, chunk)))
            assert _same(fig.figures().settle_x1_s, want), (last, chunk)
            assert _same(met.metrics().settle_2pct_s, want), (last, chunk)


# -- after the fault -------------------------------------------------------------------------

def _ref_after(t, e, T):
    """(peak of e from T on, resettle): resettle 0 when no sample from T on is at or above
    2% e[0], nan when the last such is the final sample or the one before, else the time of
    the sample after it minus T; (nan, nan) when no sample reaches T."""
    after = [i for i in range(len(t)) if t[i] >= T]
    if not after:
        return float("nan"), float("nan")
    peak = max(e[i] for i in after)
    above = [i for i in after if e[i] >= 0.02 * e[0]]
    if not above:
        return peak, 0.0
    if above[-1] >= len(t) - 2:
        return peak, float("nan")
    return peak, float(t[above[-1] + 1] - T)


@PROP
@given(_series(), st.integers(0, 45), st.booleans())
def test_figures_after_the_fault_equal_the_reference(case, k_fault, on_sample) -> None:
    n, above, cuts = case
    t = 0.1 * np.arange(n)
    T = 0.1 * k_fault if on_sample else 0.1 * k_fault + 0.05
    x = np.zeros((n, 4))
    x[:, 0] = 0.001 * (1.0 + np.arange(n) / n)  # distinct values: the peak tells the sample
    x[0, 0] = 1.0
    x[above, 0] = 0.5 + 0.01 * np.asarray(above, dtype=float)
    acc = RunningFigures(K, FigureSpec((0.0, t[-1]), T))
    _feed(acc, _rows(t, x), cuts)
    f = acc.figures()
    peak, resettle = _ref_after(t, np.abs(x[:, 0]), T)
    assert _same(f.peak_x1_after, peak), (T, above, cuts)
    assert _same(f.resettle_s, resettle), (T, above, cuts)


def test_the_sample_at_the_fault_time_counts_as_after() -> None:
    """A fault at t = 0.5 exactly: the sample at 0.5 is the first of the figures after it (its
    |X1| is the peak), the one at 0.4 is not."""
    t = 0.1 * np.arange(11)
    t[5] = 0.5  # exactly
    x = np.zeros((11, 4))
    x[:, 0] = 0.001
    x[0, 0] = 1.0
    x[4, 0] = 0.9  # before the fault
    x[5, 0] = 0.3  # at the fault: peak after, and the last sample above the band
    acc = RunningFigures(K, FigureSpec((0.0, 1.0), 0.5))
    acc.add(_rows(t, x))
    f = acc.figures()
    assert f.peak_x1_after == 0.3
    assert f.resettle_s == pytest.approx(0.1)  # inside from t = 0.6 on


def test_a_run_that_never_leaves_the_band_after_the_fault_resettles_at_once() -> None:
    t = 0.01 * np.arange(100)
    x = np.zeros((100, 4))
    x[:, 0] = 0.005
    x[0, 0] = 1.0
    for chunk in (1, 7, 100):
        acc = RunningFigures(K, FigureSpec((0.0, 1.0), 0.3))
        _feed(acc, _rows(t, x), list(range(chunk, 100, chunk)))
        f = acc.figures()
        assert f.resettle_s == 0.0
        assert f.peak_x1_after == 0.005
    # a fault after the last sample: nothing after it, no figures
    acc = RunningFigures(K, FigureSpec((0.0, 1.0), 5.0))
    acc.add(_rows(t, x))
    assert math.isnan(acc.figures().resettle_s) and math.isnan(acc.figures().peak_x1_after)


def test_several_faults_start_the_figures_at_the_first() -> None:
    meta = {"duration": 4.0, "faults": ["motor2:off@3", "motor1:stuck@1.5", "motor3:off@2"]}
    spec = spec_from_meta(meta)
    assert spec.fault_time == 1.5
    assert spec.window == (2.0, 4.0)
    assert math.isnan(spec_from_meta({"duration": 4.0}).fault_time)
    assert spec_from_meta({"duration": 4.0, "rms_window": [1, 3]}).window == (1.0, 3.0)
    assert spec_from_meta({"duration": 4.0}, duration=6.0).window == (3.0, 6.0)


# -- the saturated share -----------------------------------------------------------------

@PROP
@given(st.lists(st.booleans(), min_size=1, max_size=50), st.lists(st.integers(1, 49),
                                                                   max_size=4))
def test_saturated_share_is_the_mean_over_every_sample(sat, cuts) -> None:
    n = len(sat)
    t = 0.1 * np.arange(n)
    x = np.ones((n, 4))
    acc = RunningMetrics(K)
    _feed(acc, _rows(t, x, np.asarray(sat, dtype=float)), cuts)
    assert acc.metrics().saturated_fraction == pytest.approx(sum(sat) / n, rel=1e-15)


def _result(n: int, sat: np.ndarray, bound, precomputed=None,
            x: np.ndarray | None = None) -> SimulationResult:
    t = 0.1 * np.arange(n)
    return SimulationResult(
        t=t, x=np.ones((n, 4)) if x is None else x, tau=np.zeros((n, K)), c_hat=np.zeros((n, 2, 2)),
        V=np.zeros(n), W=np.zeros(n), a=np.zeros(n), beta=np.zeros(n), saturated=sat,
        c_true=np.zeros((2, 2)), precomputed=precomputed,
        meta={"case": "C1", "plant": "ode", "law": "prop1", "robust": "on", "dt": 0.1,
              "duration": 0.1 * (n - 1), "gamma": 1.0, "torque_bound": bound})


def test_printed_saturated_share() -> None:
    """3 of 8 samples saturated: 37.5% (printed with one decimal), whether the share comes from
    the arrays or from the streamed accumulator; the bound printed is the largest entry."""
    from clfadapt.io.summary import summary

    sat = np.array([1, 0, 0, 1, 0, 0, 1, 0], dtype=bool)
    text = summary(_result(8, sat, [2.0, 5.0]))
    row = next(ln for ln in text.splitlines() if "torque bound" in ln)
    assert row.split("torque bound", 1)[1].strip() == "5 (saturated 37.5% of samples)"
    acc = RunningMetrics(K)
    acc.add(_rows(0.1 * np.arange(8), np.ones((8, 4)), sat.astype(float)))
    text2 = summary(_result(8, np.zeros(0, dtype=bool), [2.0, 5.0], acc.metrics()))
    assert "5 (saturated 37.5% of samples)" in text2
    # 1 of 3: 33.3%; none: 0.0%
    assert "(saturated 33.3% of samples)" in summary(_result(3, np.array([0, 1, 0], bool), 1.0))
    assert "(saturated 0.0% of samples)" in summary(_result(3, np.zeros(3, bool), 1.0))
    # no bound: no row (issue 26: "torque bound none" beside a plant's "torque limit" misled)
    assert "bound" not in summary(_result(3, np.zeros(3, bool), None))


def test_metrics_of_a_streamed_run_equal_the_arrays() -> None:
    """IAE, effort, peak, final, largest rise of W over random chunks against numpy over the
    whole run (the trapezoid across chunk boundaries included)."""
    rng = np.random.default_rng(7)
    n = 200
    t = np.cumsum(rng.uniform(0.005, 0.02, n))
    x = rng.normal(size=(n, 4))
    W = np.cumsum(rng.normal(size=n))
    rows = _rows(t, x, rng.random(n) < 0.3, W)
    rows[:, 9:9 + K] = rng.normal(size=(n, K))
    for cuts in ([], [1], [50, 51, 150], list(range(3, n, 3))):
        acc = RunningMetrics(K)
        _feed(acc, rows, cuts)
        m = acc.metrics()
        norm = np.sqrt(np.sum(x * x, axis=1))
        tn2 = np.sum(rows[:, 9:9 + K] ** 2, axis=1)
        iae = sum(0.5 * (norm[i] + norm[i + 1]) * (t[i + 1] - t[i]) for i in range(n - 1))
        eff = sum(0.5 * (tn2[i] + tn2[i + 1]) * (t[i + 1] - t[i]) for i in range(n - 1))
        assert m.iae == pytest.approx(iae, rel=1e-10)
        assert m.effort == pytest.approx(eff, rel=1e-10)
        assert m.peak_tau == pytest.approx(math.sqrt(max(tn2)), rel=1e-14)
        assert m.final_norm == pytest.approx(norm[-1], rel=1e-14)
        assert m.max_w_rise == pytest.approx(max(W[i + 1] - W[i] for i in range(n - 1)))


def test_fault_rows_print_the_shares_and_the_first_fault() -> None:
    """The rows a faulty, bounded, torque-limited run adds, by hand: 3 of 8 samples saturated
    (37.5%); commanded beyond the 1 N m limit by some motor at 2 of 8 samples (25.0%, from the
    commands kept, one motor over at each); two faults, the first at 0.2 s; the run never
    leaves the band after it: re-settled at once (0.000 s)."""
    from clfadapt.io.fault_summary import fault_rows

    n = 8
    sat = np.array([0, 1, 1, 0, 0, 1, 0, 0], dtype=bool)
    x = np.zeros((n, 4))
    x[:, 0] = 0.001
    x[0, 0] = 1.0
    x[1, 0] = 0.5  # before the first fault (t = 0.1)
    res = _result(n, sat, 5.0, x=x)
    cmd = np.zeros((n, K))
    cmd[2, 0], cmd[6, 1], cmd[4, 0] = 1.5, -2.0, 1.0  # 1.0 is at the limit, not beyond
    res.extras["tau_cmd"] = cmd
    res.meta.update(law="prop1-bounded", torque_limit=1.0, fault_mode="known",
                    faults=["motor2:off@0.5", "motor1:off@0.2"])
    rows = dict(fault_rows(res))
    assert rows["bounded law"].endswith("saturated (outside the certified set) 37.5% of samples")
    assert rows["torque limit"] == ("1 N m per motor, enforced by the plant (commanded beyond "
                                    "it 25.0% of samples)")
    assert rows["fault time"] == "0.2 s"
    assert rows["detection time"] == "told at 0.2 s"
    assert rows["peak |X1| after it"] == "0.001"
    assert rows["re-settle time"].startswith("0.000 s after the fault")
