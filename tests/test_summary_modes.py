"""One set of numbers for every mode: the summary of a run is the same line for line whether
the run is kept for ``--npz``, streamed (no ``--npz``, the README's first command) or logged
every N-th sample; and each figure equals a plain-numpy computation over all the samples.

The plain-numpy references below are written from the definitions in
:mod:`clfadapt.io.metrics` (not from its code): settling as "the sample after the last one at
or above the band", total variation as the summed absolute change of each motor's torque over
the time span, the RMS over the samples inside the window.
"""

from __future__ import annotations

import contextlib
import io
import math

import numpy as np
import pytest

from clfadapt.io.metrics import FigureSpec, RunningFigures, figures_of
from clfadapt.run import cli

RUNS = {
    "regulation-ode": ["--case", "C1", "--duration", "12"],
    "regulation-manip": ["--plant", "manipulator", "--duration", "3"],
    "tracking": ["--plant", "manipulator", "--reference", "circle:0.03,0.5", "--x0", "0,0,0,0",
                 "--duration", "2"],
    "fault-detect": ["--plant", "manipulator", "--fault", "motor1:off@1", "--fault-mode",
                     "detect", "--duration", "2"],
    "fault-known-stuck-limit": ["--plant", "manipulator", "--fault", "motor2:stuck@0.5",
                                "--fault-mode", "known", "--torque-limit", "0.1",
                                "--duration", "2"],
    "fault-detect-kalman": ["--plant", "manipulator", "--encoder", "65536", "--estimator",
                            "kalman", "--fault", "motor1:off@0.5", "--fault-mode", "detect",
                            "--reference", "circle:0.03,0.5", "--x0", "0,0,0,0",
                            "--duration", "1.5"],
    "bounded-law": ["--plant", "manipulator", "--law", "prop1-bounded", "--torque-limit", "0.2",
                    "--duration", "1"],
    "noise-projection": ["--plant", "manipulator", "--noise", "1e-5,1e-3", "--adapt-guard",
                         "projection", "--duration", "2"],
    "noise-sigma": ["--plant", "manipulator", "--noise", "1e-5,1e-3", "--adapt-guard",
                    "sigma", "--duration", "2"],
    "noise-deadzone": ["--plant", "manipulator", "--noise", "1e-5,1e-3", "--adapt-guard",
                       "deadzone", "--duration", "2"],
}


def _summary(argv: list[str], tmp_path, tag: str) -> list[str]:
    out = io.StringIO()
    import contextlib

    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        rc = cli.main([*argv, "--no-record", *(["--npz", str(tmp_path / f"{tag}.npz")]
                                               if tag == "npz" else [])])
    assert rc == 0, out.getvalue()
    return [ln for ln in out.getvalue().splitlines() if not ln.lstrip().startswith("npz")]


@pytest.mark.parametrize("kind", sorted(RUNS))
def test_summary_same_with_and_without_npz(kind: str, tmp_path) -> None:
    argv = RUNS[kind]
    kept = _summary(argv, tmp_path, "npz")
    streamed = _summary(argv, tmp_path, "stream")
    assert streamed == kept
    text = "\n".join(kept)
    assert "nan per s" not in text
    every = _summary([*argv, "--log-every", "10"], tmp_path, "stream")
    assert every == kept


def test_a_thinned_fault_log_keeps_its_samples_commands(tmp_path) -> None:
    """--log-every 10 on a faulted run: the npz's tau_cmd, health and believed health are the
    full run's at the kept samples (every 10th and the last)."""
    argv = [*RUNS["fault-known-stuck-limit"], "--duration", "1.995"]  # the last is no 10th
    full, thin = tmp_path / "full.npz", tmp_path / "thin.npz"
    for extra, path in (([], full), (["--log-every", "10"], thin)):
        with contextlib.redirect_stdout(io.StringIO()):
            assert cli.main([*argv, *extra, "--no-record", "--npz", str(path)]) == 0
    a, b = np.load(full, allow_pickle=True), np.load(thin, allow_pickle=True)
    n = a["t"].size
    idx = np.r_[np.arange(0, n - 1, 10), n - 1]
    assert (n - 1) % 10 != 0
    np.testing.assert_array_equal(b["t"], a["t"][idx])
    for key in ("tau_cmd", "health", "health_believed", "tau"):
        np.testing.assert_array_equal(b[key], a[key][idx], err_msg=key)
    assert not np.array_equal(a["tau_cmd"], a["tau"])  # stuck and clamped: they differ


def test_log_every_keeps_the_settling_time(tmp_path) -> None:
    """The issue's case: --log-every 10 moved the position settling time (11.051 -> 11.060)."""
    base = _summary(["--case", "C1", "--duration", "20"], tmp_path, "stream")
    every = _summary(["--case", "C1", "--duration", "20", "--log-every", "10"], tmp_path,
                     "stream")
    row = next(ln for ln in base if "settling |X1|" in ln)
    assert row in every
    assert "11.051 s" in row


# -- the figures against plain numpy over all the samples ---------------------------------

def _ref_settle(t: np.ndarray, e: np.ndarray) -> float:
    band = 0.02 * e[0]
    if e[0] == 0.0:
        return float("nan")
    last = None
    for i in range(len(e)):
        if e[i] >= band:
            last = i
    if last is None:
        return float(t[0])
    if last >= len(e) - 2:
        return float("nan")
    return float(t[last + 1])


def _ref_tv(t: np.ndarray, tau: np.ndarray) -> float:
    total = 0.0
    for i in range(1, len(t)):
        for j in range(tau.shape[1]):
            total += abs(tau[i, j] - tau[i - 1, j])
    return total / (t[-1] - t[0])


def _rows(t, x, chat, tau):
    n, k = len(t), tau.shape[1]
    rows = np.zeros((n, 14 + k))
    rows[:, 0], rows[:, 1:5], rows[:, 5:9], rows[:, 9:9 + k] = t, x, chat.reshape(n, 4), tau
    return rows


@pytest.mark.parametrize("chunk", [1, 7, 64, 10_000])
def test_running_figures_equal_plain_numpy(chunk: int) -> None:
    rng = np.random.default_rng(4)
    n = 500
    t = np.arange(n) * 0.01
    x = np.exp(-4 * t)[:, None] * rng.normal(size=(n, 4))
    x[:, :2] += 0.3 * np.exp(-2 * t)[:, None] + 1.0
    x[0, :2] = 1.5, 1.5  # |X1(0)| well above the rest
    x[:, :2] -= np.where(t < 1.0, 0.0, 1.0)[:, None]  # settles near 1 s ...
    x[300:305, :2] += 0.2  # ... but a late bump at 3 s: the settling comes after it
    chat = rng.normal(size=(n, 2, 2))
    tau = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    T_fault = 1.234
    acc = RunningFigures(3, FigureSpec((2.0, 4.0), T_fault))
    rows = _rows(t, x, chat, tau)
    for lo in range(0, n, chunk):
        acc.add(rows[lo:lo + chunk])
    f = acc.figures()
    e = np.hypot(x[:, 0], x[:, 1])
    assert f.settle_x1_s == _ref_settle(t, e)
    assert f.settle_x1_s == pytest.approx(3.05)
    assert f.torque_tv == pytest.approx(_ref_tv(t, tau), rel=1e-12)
    inw = [i for i in range(n) if 2.0 <= t[i] <= 4.0]
    assert f.rms_x1 == pytest.approx(np.sqrt(sum(e[i] ** 2 for i in inw) / len(inw)), rel=1e-12)
    assert f.max_x1 == max(e[i] for i in inw)
    assert f.max_chat_fro == pytest.approx(max(np.sqrt(np.sum(c * c)) for c in chat), rel=1e-14)
    after = [i for i in range(n) if t[i] >= T_fault]
    assert f.peak_x1_after == max(e[i] for i in after)
    last = max(i for i in after if e[i] >= 0.02 * e[0])
    assert f.resettle_s == pytest.approx(t[last + 1] - T_fault, rel=1e-12)
    assert f.x1_final == e[-1]


def test_figures_edge_cases() -> None:
    """No sample, one sample, X1(0) = 0, a window with no sample, a fault after the end."""
    acc = RunningFigures(2, FigureSpec((5.0, 6.0), 9.0))
    f = acc.figures()
    assert np.isnan(f.torque_tv) and np.isnan(f.settle_x1_s) and np.isnan(f.rms_x1)
    t = np.linspace(0.0, 1.0, 11)
    x = np.zeros((11, 4))
    x[:, 2] = 1.0  # X1 = 0 throughout, X2 not
    tau = np.ones((11, 2))
    acc.add(_rows(t, x, np.zeros((11, 2, 2)), tau))
    f = acc.figures()
    assert np.isnan(f.settle_x1_s)  # no band to define
    assert f.torque_tv == 0.0
    assert np.isnan(f.rms_x1) and np.isnan(f.max_x1)  # nothing in [5, 6]
    assert np.isnan(f.peak_x1_after) and np.isnan(f.resettle_s)  # the fault never came


def test_kept_result_figures_equal_arrays(tmp_path) -> None:
    """A kept run's loop figures equal the figures of its arrays fed as one chunk."""
    from clfadapt.io.result import load_npz

    out = io.StringIO()
    import contextlib

    with contextlib.redirect_stdout(out):
        assert cli.main(["--plant", "manipulator", "--reference", "circle:0.03,0.5",
                         "--x0", "0,0,0,0", "--duration", "1", "--no-record",
                         "--npz", str(tmp_path / "r.npz")]) == 0
    res = load_npz(tmp_path / "r.npz")
    assert res.figures is None
    f = figures_of(res)
    e = np.hypot(res.x[:, 0], res.x[:, 1])
    sel = res.t >= 0.5
    assert f.rms_x1 == pytest.approx(float(np.sqrt(np.mean(e[sel] ** 2))), rel=1e-12)
    assert f"{f.rms_x1:.3e}" in out.getvalue()


def _ref_resettle(t: np.ndarray, e: np.ndarray, T: float) -> float:
    """The settling rule on the samples from T on: the time after the last one at or above
    2% |X1(0)|, nan when that is the last sample or the one before it; 0 if none is."""
    after = [i for i in range(len(t)) if t[i] >= T]
    above = [i for i in after if e[i] >= 0.02 * e[0]]
    if not above:
        return 0.0
    if above[-1] >= len(t) - 2:
        return float("nan")
    return float(t[above[-1] + 1] - T)


@pytest.mark.parametrize("inside", [1, 2, 3])
def test_resettle_needs_more_than_the_final_sample_inside(inside: int) -> None:
    """After the fault |X1| stays above the band until only the last ``inside`` samples."""
    n, T = 20, 0.55
    t = np.arange(n) * 0.1
    x = np.zeros((n, 4))
    x[:, 0] = 1.0
    x[n - inside:, 0] = 0.0
    acc = RunningFigures(2, FigureSpec((0.0, 2.0), T))
    acc.add(_rows(t, x, np.zeros((n, 2, 2)), np.zeros((n, 2))))
    ref = _ref_resettle(t, np.abs(x[:, 0]), T)
    got = acc.figures().resettle_s
    assert (math.isnan(got) and math.isnan(ref)) or got == pytest.approx(ref, rel=1e-12)
    assert math.isnan(ref) == (inside == 1)
