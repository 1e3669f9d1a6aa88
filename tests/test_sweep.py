"""scripts/sweep.py: determinism across worker counts, the report's keys, replay, bad arguments."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "sweep.py"
SHORT = ("--n", "4", "--duration", "3", "--seed", "7", "--no-progress")


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)


def _sweep(tmp_path: Path, workers: int) -> dict[str, Any]:
    out = tmp_path / f"w{workers}.json"
    proc = _run(*SHORT, "--workers", str(workers), "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], dict[str, Any]]:
    tmp = tmp_path_factory.mktemp("sweep")
    return _sweep(tmp, 1), _sweep(tmp, 2)


def test_identical_across_worker_counts(sweeps: tuple[dict[str, Any], dict[str, Any]]) -> None:
    one, two = sweeps
    assert (one["workers"], two["workers"]) == (1, 2)
    strip = ("workers", "chunksize", "wall_s", "cpu_s")
    assert {k: v for k, v in one.items() if k not in strip} == {
        k: v for k, v in two.items() if k not in strip
    }
    assert [c["index"] for c in two["cases"]] == [0, 1, 2, 3]
    assert len({c["seed"] for c in two["cases"]}) == 4


def test_report_keys(sweeps: tuple[dict[str, Any], dict[str, Any]]) -> None:
    rep = sweeps[1]
    for key in ("n", "success_rate", "settle_2pct_s_percentiles", "worst_cases", "workers",
                "wall_s", "counts", "failed", "cases"):
        assert key in rep
    assert rep["n"] == 4
    assert 0.0 <= rep["success_rate"] <= 1.0
    assert set(rep["settle_2pct_s_percentiles"]) == {"5", "25", "50", "75", "95"}
    assert sum(rep["counts"].values()) == 4
    assert rep["failed"] == 4 - rep["counts"]["settled"]
    assert rep["counts"]["error"] == 0, rep["worst_cases"]["error"]
    worst = [r for rows in rep["worst_cases"].values() for r in rows]
    assert worst, "every case is listed in some category when n <= --worst"
    for r in worst:
        assert {"seed", "params", "status", "replay"} <= set(r)
        assert set(r["params"]) == {"C", "delta", "x0"}


def test_parameters_inside_the_box(sweeps: tuple[dict[str, Any], dict[str, Any]]) -> None:
    for c in sweeps[0]["cases"]:
        p = c["params"]
        assert all(abs(v) <= 20 for row in p["C"] for v in row)
        r = sum(v * v for v in p["x0"]) ** 0.5
        assert 1.0 - 1e-12 <= r <= 10.0 and p["x0"][2:] == [0.0, 0.0]
        d = p["delta"]
        bound = d["d"] if d["kind"] == "const" else d["amplitude"]
        assert abs(bound[0]) <= 0.5 and abs(bound[1]) <= 1.0


def test_replay_reproduces_the_sweep(sweeps: tuple[dict[str, Any], dict[str, Any]],
                                     tmp_path: Path) -> None:
    case = sweeps[1]["cases"][2]
    out = tmp_path / "replay.json"
    proc = _run("--duration", "3", "--replay", str(case["seed"]), "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    assert str(case["seed"]) in proc.stdout and "settle_2pct_s" in proc.stdout
    rep = json.loads(out.read_text())
    for key in ("params", "status", "settled", "settle_2pct_s", "final_norm", "iae", "effort",
                "peak_tau", "max_w_rise"):
        assert rep[key] == case[key], key


def test_manipulator_cases_in_metres(tmp_path: Path) -> None:
    out = tmp_path / "m.json"
    proc = _run("--plant", "manipulator", "--n", "2", "--duration", "0.5", "--workers", "2",
                "--no-progress", "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    rep = json.loads(out.read_text())
    assert rep["counts"]["error"] == 0, rep["worst_cases"]["error"]
    assert rep["controller"]["gamma"] == 1e4
    for c in rep["cases"]:
        r = sum(v * v for v in c["params"]["x0"]) ** 0.5
        assert 0.008 - 1e-12 <= r <= 0.08


@pytest.mark.parametrize(
    "args",
    [("--n", "0"), ("--n", "-3"), ("--workers", "0"), ("--plant", "pendulum"),
     ("--duration", "0"), ("--dt", "nan"), ("--seed", "-1"), ("--n", "two")],
)
def test_bad_arguments(args: tuple[str, ...]) -> None:
    proc = _run(*args)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sweep.py: error:"), proc.stderr
    assert "Traceback" not in proc.stderr
