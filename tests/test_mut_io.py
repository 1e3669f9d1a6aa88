"""Outputs and signals pinned (issue 19): an atomically written file gets the mode a plain
open() would (0o666 & ~umask) and leaves the umask as it was, the distinct-outputs check counts
each output's .lock and .partial files, and a signal the caller ignored (nohup, a background
job) stays ignored while the handlers are installed."""

from __future__ import annotations

import os
import signal
import stat
from collections.abc import Iterator
from pathlib import Path

import pytest

from clfadapt.io import outputs as O
from clfadapt.io import signals as SG


@pytest.fixture
def umask() -> Iterator[None]:
    old = os.umask(0o022)
    os.umask(old)
    yield
    os.umask(old)


@pytest.mark.parametrize("mask", [0o027, 0o002, 0o077])
def test_an_atomic_write_has_the_mode_of_a_plain_open(mask: int, tmp_path: Path,
                                                      umask: None) -> None:
    os.umask(mask)
    with O.atomic_write(tmp_path / "a.bin") as f:
        f.write(b"x")
    with open(tmp_path / "plain.bin", "wb") as f:  # what open() gives under this umask
        f.write(b"x")
    got = stat.S_IMODE(os.stat(tmp_path / "a.bin").st_mode)
    assert got == 0o666 & ~mask == stat.S_IMODE(os.stat(tmp_path / "plain.bin").st_mode)
    assert os.umask(mask) == mask  # the umask is unchanged by the write
    O.write_text(tmp_path / "t.txt", "hello")
    assert stat.S_IMODE(os.stat(tmp_path / "t.txt").st_mode) == 0o666 & ~mask
    assert (tmp_path / "t.txt").read_text() == "hello"


def test_a_failed_atomic_write_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "a.bin"
    path.write_bytes(b"old")
    with pytest.raises(RuntimeError), O.atomic_write(path) as f:
        f.write(b"new")
        raise RuntimeError
    assert path.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["a.bin"]


@pytest.mark.parametrize("other", [".lock", ".partial", ""])
@pytest.mark.parametrize("first", [True, False])
def test_distinct_outputs_count_the_lock_and_partial_files(other: str, first: bool,
                                                           tmp_path: Path) -> None:
    p = tmp_path / "run.rrd"
    q = tmp_path / ("run.rrd" + other)
    pairs = [("--rrd", p), ("--json", q)] if first else [("--json", q), ("--rrd", p)]
    with pytest.raises(O.OutputError):
        O.check_distinct(pairs)
    O.check_distinct([("--rrd", p), ("--json", tmp_path / "run.json"), ("--npz", None)])


def test_distinct_outputs_see_through_a_symlink(tmp_path: Path) -> None:
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    with pytest.raises(O.OutputError, match="same file"):
        O.check_distinct({"a": tmp_path / "real" / "x.json", "b": tmp_path / "link" / "x.json"})


def test_the_lock_file_is_beside_the_output_and_blocks_a_second_writer(tmp_path: Path) -> None:
    p = tmp_path / "out.json"
    with O.PathLock(p) as lock:
        assert lock.lock_path == tmp_path / "out.json.lock" and lock.lock_path.exists()
        with pytest.raises(O.OutputInUse, match=f"in use by pid {os.getpid()} "):
            O.PathLock(p).acquire()
    assert not (tmp_path / "out.json.lock").exists()


def test_an_ignored_signal_stays_ignored() -> None:
    before = {s: signal.getsignal(s) for s in SG.HANDLED}
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with SG.handling():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is SG._handler
            assert signal.getsignal(signal.SIGINT) is SG._handler
            os.kill(os.getpid(), signal.SIGHUP)  # ignored: nothing is raised nor recorded
            assert SG.received() is None
            with pytest.raises(SG.Interrupted):
                os.kill(os.getpid(), signal.SIGTERM)
                signal.pthread_sigmask(signal.SIG_SETMASK, [])  # let it be delivered here
            assert SG.received() == signal.SIGTERM
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) is before[signal.SIGTERM]
        assert signal.getsignal(signal.SIGINT) is before[signal.SIGINT]
    finally:
        for s, h in before.items():
            signal.signal(s, h)


def test_a_deferred_signal_is_raised_at_the_armed_checkpoint() -> None:
    before = {s: signal.getsignal(s) for s in SG.HANDLED}
    try:
        with SG.handling(defer=True):
            os.kill(os.getpid(), signal.SIGTERM)
            signal.pthread_sigmask(signal.SIG_SETMASK, [])
            assert SG.received() == signal.SIGTERM  # recorded, not raised (not armed)
            os.kill(os.getpid(), signal.SIGINT)  # a second one: the first is what counts
            signal.pthread_sigmask(signal.SIG_SETMASK, [])
            assert SG.received() == signal.SIGTERM
            SG.checkpoint()
            with pytest.raises(SG.Interrupted) as exc, SG.armed():
                SG.checkpoint()
            assert exc.value.signum == signal.SIGTERM
            assert SG.exit_code(signal.SIGTERM) == 128 + signal.SIGTERM
    finally:
        for s, h in before.items():
            signal.signal(s, h)


# -- the summary's numbers and the tracking metrics ------------------------------------------
def test_fmt_and_markdown_table_by_hand() -> None:
    from clfadapt.io.summary import fmt, markdown_table

    assert [fmt(v) for v in (1e4, 9999.0, 1e-3, 9.99e-4, 0.0, None, "x", float("nan"),
                             float("inf"), -float("inf"))] == [
        "1.00e+04", "9999.000", "0.001", "9.99e-04", "0.000", "-", "x", "never", "inf", "-inf"]
    assert fmt(float("nan"), nan="nan") == "nan" and fmt(2.0, nd=1) == "2.0"
    assert markdown_table(["a", "b"], [(1.5, "s")]) == "| a | b |\n|---|---|\n| 1.500 | s |"


def _result(t: list[float], x1: list[tuple[float, float]], c_hat_end: list[list[float]],
            c_true: list[list[float]], reference: str | None = "circle:1,1") -> object:
    import numpy as np

    from clfadapt.io.result import SimulationResult

    n = len(t)
    x = np.zeros((n, 4))
    x[:, :2] = x1
    c_hat = np.zeros((n, 2, 2))
    c_hat[-1] = c_hat_end
    z = np.zeros(n)
    return SimulationResult(np.array(t), x, np.zeros((n, 2)), c_hat, z, z, z, z,
                            np.zeros(n, dtype=bool), np.array(c_true),
                            meta={"reference": reference} if reference else {})


def test_tracking_metrics_by_hand() -> None:
    """Second half t >= 3 of t = 0, 1, 2, 3, 4, 6: |X1| = 5, 0, 1 -> RMS sqrt(26 / 3),
    max 5; |Chat - C|_F = |(3, 4)| = 5, |C|_F = 10."""
    import math

    from clfadapt.io.tracking_metrics import summary_rows, tracking_metrics

    res = _result([0.0, 1.0, 2.0, 3.0, 4.0, 6.0],
                  [(9.0, 9.0), (9.0, 9.0), (9.0, 9.0), (3.0, 4.0), (0.0, 0.0), (1.0, 0.0)],
                  [[3.0, 0.0], [0.0, 4.0]], [[0.0, 0.0], [0.0, 0.0]])
    res.c_true[:] = [[6.0, 8.0], [0.0, 0.0]]
    res.c_hat[-1] = [[9.0, 12.0], [0.0, 0.0]]
    m = tracking_metrics(res)
    assert m.rms_x1 == pytest.approx(math.sqrt(26.0 / 3.0), rel=1e-15)
    assert m.max_x1 == 5.0 and m.c_err == 5.0 and m.c_err_rel == 0.5
    assert tracking_metrics(res, since=4.0).rms_x1 == pytest.approx(math.sqrt(0.5))
    rows = dict(summary_rows(res))
    assert rows["reference"] == "circle:1,1" and "(t >= 3 s)" in rows["RMS |X1| 2nd half"]
    assert "50.00% of |C|" in rows["|Chat - C| at end"]
    assert summary_rows(_result([0.0], [(1.0, 0.0)], [[0, 0], [0, 0]], [[0, 0], [0, 0]],
                                reference=None)) == []
