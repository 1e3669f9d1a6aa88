"""sims/paper.py: its contract and its errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from independent import GeneralLaw
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from clfadapt.paper.constants import PAPER_C, PAPER_J, PAPER_P, PAPER_X0
from clfadapt.taskspace.controller import TaskSpaceController
from clfadapt.taskspace.state import TaskSpaceState

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "sims" / "paper.py"


def _run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=600,
        cwd=cwd or ROOT,
    )


def test_runs_and_writes_npz(tmp_path: Path) -> None:
    out = tmp_path / "r.npz"
    p = _run("--case", "C2", "--duration", "2", "--dt", "2e-3", "--npz", str(out),
             "--delta", "0.5,1", "--no-record")
    assert p.returncode == 0, p.stderr
    assert "2% settling time" in p.stdout and "C2" in p.stdout
    with np.load(out) as z:
        n = z["t"].shape[0]
        assert n == 1001
        assert z["x"].shape == (n, 4)
        assert z["c_hat"].shape == (n, 2, 2)
        assert z["tau"].shape == (n, 2)
        assert z["V"].shape == (n,) and z["W"].shape == (n,)
        np.testing.assert_allclose(z["x"][0], [5, -2, 0, 0])
        t, x, c_hat, tau, V, W = (z[k] for k in ("t", "x", "c_hat", "tau", "V", "W"))
        C2 = z["c_true"]
    # what the file holds, against independent formulas (not against another run's arrays)
    np.testing.assert_array_equal(C2, PAPER_C["C2"])
    np.testing.assert_allclose(t, np.arange(n) * 2e-3, rtol=0, atol=1e-12)
    np.testing.assert_allclose(V, np.einsum("ni,ij,nj->n", x, PAPER_P, x), rtol=1e-12)
    np.testing.assert_allclose(W, V + 0.5 * np.sum((c_hat - C2) ** 2, axis=(1, 2)), rtol=1e-12)
    np.testing.assert_allclose(tau[0], -PAPER_J @ np.array([10.0, -4.0]), rtol=1e-12)
    assert np.all(np.diff(W) < 0)  # Theorem 1, also with delta at the corner (0.5, 1)
    # the closed loop of C2 and delta = (0.5, 1), integrated by scipy's DOP853 with the
    # general Theorem-1 controller and the plant written out here
    law = GeneralLaw(TaskSpaceController(), PAPER_J)
    d = np.array([0.5, 1.0])

    def f(_t: float, z: np.ndarray) -> np.ndarray:
        xx, cc = z[:4], z[4:].reshape(2, 2)
        out = law(TaskSpaceState(xx[:2], xx[2:], np.eye(2), PAPER_J, np.zeros(2)), cc)
        acc = -C2 @ xx[2:] + d * xx[2:] + PAPER_J.T @ out.tau
        return np.concatenate((xx[2:], acc, out.c_hat_dot.ravel()))

    sol = solve_ivp(f, (0.0, 2.0), np.concatenate((x[0], np.zeros(4))), method="DOP853",
                    rtol=1e-10, atol=1e-10, t_eval=t[::250])
    np.testing.assert_allclose(x[::250], sol.y[:4].T, atol=2e-6)
    np.testing.assert_allclose(c_hat[::250].reshape(-1, 4), sol.y[4:].T, atol=2e-6)
    lines = dict(line.strip().split("  ", 1) for line in p.stdout.splitlines()[1:]
                 if "  " in line.strip())
    assert lines["delta"].strip() == "0.5,1" and lines["dt / duration"].strip() == "0.002 s / 2 s"
    assert lines["2% settling time"].strip() == "not reached"
    assert float(lines["final |x|"]) == pytest.approx(np.linalg.norm(x[-1]), rel=1e-3)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--case", "C3"], "unknown case 'C3'"),
        (["--dt", "0"], "time step dt must be positive"),
        (["--dt=-1e-3"], "time step dt must be positive"),
        (["--dt", "abc"], "malformed number 'abc'"),
        (["--delta", "0.6,0"], "outside the bounds"),
        (["--delta", "1,2,3"], "malformed delta"),
        (["--delta", "x,y"], "malformed delta"),
        (["--plant", "foo"], "unknown plant 'foo'"),
        (["--law", "paper-C"], "invalid choice"),
        (["--duration=-5"], "duration must be positive"),
        (["--peer", "foo"], "unknown peer 'foo'"),
        (["--x0", "1,2,3"], "malformed --x0"),
        (["--gamma=-1"], "gamma must be positive"),
    ],
)
def test_bad_arguments_get_one_line_and_exit_2(args: list[str], match: str) -> None:
    p = _run(*args)
    assert p.returncode == 2
    assert match in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert "Traceback" not in p.stderr


def test_peer_runs(tmp_path: Path) -> None:
    out = tmp_path / "pd.npz"
    p = _run("--peer", "pd", "--duration", "1", "--no-record", "--npz", str(out))
    assert p.returncode == 0, p.stderr
    assert "peer pd" in p.stdout
    with np.load(out) as z:
        assert np.all(np.isnan(z["W"]))  # PD has no Lyapunov function W
        t, x, tau = z["t"], z["x"], z["tau"]
    # PD on the ode plant (M = I, square J) is linear: X' = A X with
    # A = [[0, I], [-Kp I, -(Kd I + C1)]], Kp = 1, Kd = 2 (scale 1): X(t) = expm(A t) X(0)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.eye(2), -(2 * np.eye(2) + PAPER_C["C1"])]])
    for i in range(0, t.size, 100):
        np.testing.assert_allclose(x[i], expm(A * t[i]) @ PAPER_X0, atol=1e-9)
    # tau solves J^T tau = -Kp X1 - Kd X2
    np.testing.assert_allclose(tau @ PAPER_J, -x[:, :2] - 2 * x[:, 2:], atol=1e-12)
