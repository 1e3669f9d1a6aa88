"""The engine in the loop: the reduced MuJoCo plant against the exact ODE, and the manipulator."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clfadapt.io.result import SimulationResult
from clfadapt.run.scenarios import Scenario, run

ROOT = Path(__file__).resolve().parents[1]
_cache: dict[tuple, SimulationResult] = {}


def _run(**kw) -> SimulationResult:
    key = tuple(sorted(kw.items()))
    if key not in _cache:
        _cache[key] = run(Scenario(**kw))
    return _cache[key]


@pytest.mark.parametrize("case", ["C1", "C2"])
def test_mujoco_plant_agrees_with_ode_to_first_order(case: str) -> None:
    """MuJoCo (Euler, torque held over a step) vs RK4: the gap is O(dt), so it halves with
    dt. Measured at dt = 1e-3: |dx| <= 1.9e-3 (C1) and 8.2e-3 (C2) against |x0| = 5.39."""
    errs = []
    for dt in (1e-3, 5e-4):
        a = _run(case=case, plant="ode", dt=dt)
        b = _run(case=case, plant="mujoco", dt=dt)
        assert a.t.shape == b.t.shape
        np.testing.assert_allclose(a.t, b.t, atol=1e-12)
        errs.append(float(np.max(np.linalg.norm(a.x - b.x, axis=1))))
    assert errs[0] < 2e-3 * np.linalg.norm(a.x[0])
    assert 1.8 < errs[0] / errs[1] < 2.2  # first order in dt


@pytest.mark.parametrize("case", ["C1", "C2"])
def test_mujoco_plant_converges_and_W_non_increasing(case: str) -> None:
    res = _run(case=case, plant="mujoco")
    assert res.completed, res.message
    assert res.metrics().settle_2pct_s <= 20.0
    # Euler with a held torque: W decreases by ~dt*sqrt(a^2+beta^2) per step, its O(dt^2)
    # one-step error is far smaller; W must never rise.
    assert np.max(np.diff(res.W)) <= 0.0


@pytest.mark.parametrize("case", ["C1", "C2"])
def test_manipulator_converges_with_friction_and_loop_stays_closed(case: str) -> None:
    res = _run(case=case, plant="manipulator")
    assert res.completed, res.message
    m = res.metrics()
    assert m.settle_2pct_s <= 20.0, f"2% time {m.settle_2pct_s}"
    assert res.extras["loop_residual"].max() < 1e-6  # [m]; the model README justifies it
    np.testing.assert_allclose(res.x[0], [0.05, -0.02, 0.0, 0.0], atol=1e-9)
    assert res.tau.shape[1] == 3


def test_friction_compensation_removes_the_residual() -> None:
    """Without compensation Coulomb friction leaves ~1 cm; with it (and the robust term on
    its mismatch) the error goes below 2% of |x0| (1.08 mm)."""
    on = _run(case="C1", plant="manipulator")
    off = _run(case="C1", plant="manipulator", compensate=False)
    assert off.metrics().final_norm > 5e-3
    assert np.isnan(off.metrics().settle_2pct_s)
    assert on.metrics().final_norm < 0.02 * np.linalg.norm(on.x[0])


def test_nan_fault_stops_cleanly_with_time() -> None:
    res = run(Scenario(case="C1", plant="mujoco", duration=3.0, fault_nan_at=1.0))
    assert res.status == "diverged"
    assert "t = 1.00" in res.message
    assert res.t[-1] == pytest.approx(1.0)
    assert np.all(np.isfinite(res.x))


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(ROOT / "sims" / "paper.py"), *args],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)


@pytest.mark.parametrize(
    ("xml", "match"),
    [
        (None, "not found"),
        ("<mujoco><worldbody><body></mujoco>", "xml parse error"),
        ("<mujoco><worldbody><body><joint name='ee_x' type='slide'/><geom size='1'/>"
         "</body></worldbody></mujoco>", "lacks joint 'ee_y'"),
    ],
)
def test_bad_mjcf_gets_one_line(tmp_path: Path, xml: str | None, match: str) -> None:
    path = tmp_path / "bad.xml"
    if xml is not None:
        path.write_text(xml)
    p = _cli("--plant", "mujoco", "--model", str(path), "--duration", "1", "--no-record")
    assert p.returncode == 2
    assert match in p.stderr.lower()
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
