"""Recordings made by sims/paper.py: round trip, verification, clean stops."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from clfadapt.io.recording import read_component, read_recording, rerun_cli

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "sims" / "paper.py"


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)


def _check_round_trip(rrd: Path, npz: Path, k: int) -> None:
    rec = read_recording(rrd)
    with np.load(npz) as z:
        t, x, c_hat, tau = z["t"], z["x"], z["c_hat"], z["tau"]
        V, W = z["V"], z["W"]
    names = ["state/position/x", "state/position/y", "state/velocity/x", "state/velocity/y"]
    for j, name in enumerate(names):
        times, values = rec[name]
        np.testing.assert_allclose(times, t, atol=1e-9)
        np.testing.assert_array_equal(values, x[:, j])
    for i in range(2):
        for j in range(2):
            np.testing.assert_array_equal(rec[f"c_hat/c{i + 1}{j + 1}"][1], c_hat[:, i, j])
    for j in range(k):
        np.testing.assert_array_equal(rec[f"tau/tau{j + 1}"][1], tau[:, j])
    np.testing.assert_array_equal(rec["lyapunov/V"][1], V)
    np.testing.assert_array_equal(rec["lyapunov/W"][1], W)


@pytest.mark.parametrize(("plant", "k"), [("ode", 2), ("manipulator", 3)])
def test_recording_equals_the_simulated_arrays(tmp_path: Path, plant: str, k: int) -> None:
    rrd, npz = tmp_path / "run.rrd", tmp_path / "run.npz"
    p = _cli("--plant", plant, "--duration", "3", "--out", str(rrd), "--npz", str(npz))
    assert p.returncode == 0, p.stderr
    _check_round_trip(rrd, npz, k)
    if plant == "manipulator":
        times, strips = read_component(rrd, "mechanism/world/chains", "LineStrips2D:strips")
        assert len(times) == 301  # every 10th of 3001 samples
        assert len(strips[0]) == 3  # three chains
        _check_mechanism(rrd, times, np.stack(strips))


def _check_mechanism(rrd: Path, times: np.ndarray, strips: np.ndarray) -> None:
    """The drawn chains against the geometry, not against the run's own arrays: A_i are the
    bases, each tip is the EE at target + X1 (X1 from the state channels at the same sim
    time, so a drawing shifted by a sample shows), B_i = A_i + l1 (cos theta_i, sin theta_i)
    with theta_i from the analytic IK of that EE position."""
    from clfadapt.robots.planar_pm import planar_pm_ik
    from clfadapt.run.scenarios import make_view

    view = make_view("manipulator")
    rec = read_recording(rrd)
    t_state = rec["state/position/x"][0]
    rows = np.searchsorted(t_state, times - 1e-9)
    np.testing.assert_allclose(t_state[rows], times, atol=1e-9)
    x1 = np.column_stack((rec["state/position/x"][1][rows], rec["state/position/y"][1][rows]))
    ee = view.target + x1
    assert np.ptp(ee, axis=0).max() > 0.01  # the EE moved (over 1 cm): the check has teeth
    for k in range(len(times)):
        np.testing.assert_allclose(strips[k, :, 0], view.bases, atol=1e-7)
        np.testing.assert_allclose(strips[k, :, 2], np.tile(ee[k], (3, 1)), atol=1e-7)
        th, _ = planar_pm_ik(ee[k], view.bases, view.l1, view.l2, view.branch)
        elbow = view.bases + np.asarray(view.l1).reshape(-1, 1) * np.column_stack(
            (np.cos(th), np.sin(th)))
        np.testing.assert_allclose(strips[k, :, 1], elbow, atol=1e-6)


def test_rerun_verify_accepts_the_file(tmp_path: Path) -> None:
    cli = rerun_cli()
    if cli is None:
        pytest.skip("the rerun CLI is not installed next to this Python")
    rrd = tmp_path / "v.rrd"
    assert _cli("--duration", "2", "--out", str(rrd)).returncode == 0
    p = subprocess.run([str(cli), "rrd", "verify", str(rrd)], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr + p.stdout


@pytest.mark.parametrize(("plant", "t_last"), [("ode", 0.999), ("mujoco", 1.0),
                                               ("manipulator", 1.0)])
def test_nan_at_one_second_stops_cleanly(tmp_path: Path, plant: str, t_last: float) -> None:
    rrd, npz = tmp_path / "nan.rrd", tmp_path / "nan.npz"
    p = _cli("--plant", plant, "--duration", "5", "--fault-nan-at", "1", "--out", str(rrd),
             "--npz", str(npz))
    assert p.returncode == 1
    assert "t = 1.0000 s" in p.stderr.splitlines()[-1]
    assert "Traceback" not in p.stderr
    rec = read_recording(rrd)
    times, values = rec["state/position/x"]
    assert times[-1] == pytest.approx(t_last, abs=1e-9)
    assert times.size == round(t_last * 1000) + 1  # everything up to 1 s, nothing after
    assert np.all(np.isfinite(values))
    _check_round_trip(rrd, npz, 3 if plant == "manipulator" else 2)
    _, events = read_component(rrd, "events", "TextLog:text")
    assert any("diverged" in str(e) for e in events)


def _default_sigint() -> None:
    """In the child, before exec: SIGINT back to its default (Python then raises
    KeyboardInterrupt on it), whatever the test process inherited."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_keeps_the_recording(tmp_path: Path) -> None:
    rrd = tmp_path / "int.rrd"
    # A process started with SIGINT ignored (a background job, nohup) passes that on to its
    # children, and a child that ignores SIGINT would never see the Ctrl-C: restore the default.
    proc = subprocess.Popen([sys.executable, str(SCRIPT), "--duration", "600", "--out",
                             str(rrd)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)
    partial = tmp_path / "int.rrd.partial"  # where the recording goes until the run ends
    deadline = time.time() + 60
    while time.time() < deadline and (not partial.exists() or partial.stat().st_size < 200_000):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    times, values = read_recording(rrd)["state/position/x"]
    assert np.all(np.isfinite(values))
    grid = np.unique(times)  # what was recorded is a prefix of the run, sample by sample
    assert grid.size > 1000
    np.testing.assert_allclose(grid, np.arange(grid.size) * 1e-3, rtol=0, atol=1e-9)
    dup = times.size - grid.size
    # a Ctrl-C that lands while a chunk is written must not send that chunk twice (the sink
    # takes each chunk at most once: Buffers.flush marks it before the sink call returns)
    assert dup == 0, f"Ctrl-C during a chunk write duplicated {dup} rows"
    assert np.all(np.diff(times) > 0)
