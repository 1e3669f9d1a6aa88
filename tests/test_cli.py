"""sims/paper.py: its contract and its errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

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
