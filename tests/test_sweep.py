"""The sweep: determinism across worker counts, the report's keys, replay, the manipulator in
metres (through clfadapt.experiments.sweep), and scripts/sweep.py's command line (bad arguments
in process, one end-to-end run in a subprocess)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from clfadapt.experiments import sweep as S

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "sweep.py"
CFG = S.make_config("ode", duration=3.0)
SEED = 7
# the case seeds of master seed 7: SeedSequence([7, i]).generate_state(1)[0]
SEEDS_7 = [2083679832, 369571992, 1009178997, 3466196061]


@pytest.fixture(scope="module")
def sweeps() -> tuple[dict[str, Any], dict[str, Any]]:
    return tuple(S.run_sweep(CFG, 4, SEED, workers=k, progress=False)  # type: ignore[return-value]
                 for k in (1, 2))


def test_identical_across_worker_counts(sweeps: tuple[dict[str, Any], dict[str, Any]]) -> None:
    one, two = sweeps
    assert (one["workers"], two["workers"]) == (1, 2)
    assert S.deterministic_part(one) == S.deterministic_part(two)
    assert set(one) - set(S.deterministic_part(one)) == set(S.RUN_KEYS)
    assert [c["index"] for c in two["cases"]] == [0, 1, 2, 3]
    assert [c["seed"] for c in two["cases"]] == SEEDS_7


def test_report_keys(sweeps: tuple[dict[str, Any], dict[str, Any]]) -> None:
    rep = sweeps[1]
    for key in ("n", "success_rate", "settle_2pct_s_percentiles", "worst_cases", "workers",
                "wall_s", "counts", "failed", "cases"):
        assert key in rep
    assert rep["n"] == 4
    # 3 s is far too short to settle within 2% (the random plants take 10 s and more)
    assert rep["counts"] == {"settled": 0, "not_settled": 4, "diverged": 0, "error": 0}
    assert rep["success_rate"] == 0.0 and rep["failed"] == 4
    assert rep["settle_2pct_s_percentiles"] == {"5": None, "25": None, "50": None, "75": None,
                                                "95": None}
    worst = [r for rows in rep["worst_cases"].values() for r in rows]
    assert sorted(r["index"] for r in worst) == [0, 1, 2, 3], "n <= worst: all are listed"
    for r in worst:
        assert {"seed", "params", "status", "replay"} <= set(r)
        assert set(r["params"]) == {"C", "delta", "x0"}
        assert r["replay"] == (
            f"python scripts/sweep.py --plant ode --duration 3 --replay {r['seed']}")
    # Theorem 1: W does not rise (up to the integration error)
    assert rep["max_w_rise"] == max(c["max_w_rise"] for c in rep["cases"]) < 1e-6


# Seed 7, 3 s at 1 ms: the outcomes computed once and pinned (none settles in 3 s; each case
# has fallen to 36-66% of |x0|). A change means the law, the plant, the integrator or the
# case draw changed.
FINAL_RATIO_7 = [0.36384, 0.58560, 0.51045, 0.65512]
PEAK_TAU_7 = [55.677, 76.280, 86.933, 42.517]
IAE_7 = [4.0608, 17.649, 21.885, 12.686]


def test_outcomes_have_their_values(sweeps: tuple[dict[str, Any], dict[str, Any]]) -> None:
    cases = sweeps[1]["cases"]
    assert [c["final_ratio"] for c in cases] == pytest.approx(FINAL_RATIO_7, rel=1e-4)
    assert [c["peak_tau"] for c in cases] == pytest.approx(PEAK_TAU_7, rel=1e-4)
    assert [c["iae"] for c in cases] == pytest.approx(IAE_7, rel=1e-4)
    assert all(c["max_w_rise"] < 0 for c in cases)  # W fell on every step
    assert [c["params"]["delta"]["kind"] for c in cases] == ["const", "const", "sin", "const"]
    worst = [r["index"] for r in sweeps[1]["worst_cases"]["not_settled"]]
    assert worst == [3, 1, 2, 0]  # largest |x(T)| / |x0| first


def test_parameters_inside_the_box(sweeps: tuple[dict[str, Any], dict[str, Any]]) -> None:
    for c in sweeps[0]["cases"]:
        p = c["params"]
        assert all(abs(v) <= 20 for row in p["C"] for v in row)
        r = sum(v * v for v in p["x0"]) ** 0.5
        assert 1.0 - 1e-12 <= r <= 10.0 and p["x0"][2:] == [0.0, 0.0]
        d = p["delta"]
        bound = d["d"] if d["kind"] == "const" else d["amplitude"]
        assert abs(bound[0]) <= 0.5 and abs(bound[1]) <= 1.0


def test_replay_reproduces_the_sweep(sweeps: tuple[dict[str, Any], dict[str, Any]]) -> None:
    case = sweeps[1]["cases"][2]  # run in a worker process; replayed here
    rec, _, _ = S.replay(case["seed"], CFG)
    for key in ("params", "status", "settled", "settle_2pct_s", "final_norm", "iae", "effort",
                "peak_tau", "max_w_rise"):
        assert rec[key] == case[key], key


def test_manipulator_cases_in_metres() -> None:
    cfg = S.make_config("manipulator", duration=0.5)
    assert cfg.x0_radius == 0.08
    rep = S.run_sweep(cfg, 2, 0, workers=1, progress=False)
    assert rep["counts"]["error"] == 0, rep["worst_cases"]["error"]
    assert rep["controller"]["gamma"] == 1e4
    for c in rep["cases"]:
        r = sum(v * v for v in c["params"]["x0"]) ** 0.5
        assert 0.008 - 1e-12 <= r <= 0.08


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("sweep_script", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize(
    "args",
    [("--n", "0"), ("--n", "-3"), ("--workers", "0"), ("--plant", "pendulum"),
     ("--duration", "0"), ("--dt", "nan"), ("--seed", "-1"), ("--n", "two"),
     ("--dt", "2", "--duration", "1"), ("--npz", "x.npz"),
     ("--replay", "1", "--bench-workers", "1")],
)
def test_bad_arguments(args: tuple[str, ...], capsys: pytest.CaptureFixture[str]) -> None:
    assert _script().main(list(args)) == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sweep.py: error:"), err


def test_plant_choices_are_the_registry() -> None:
    action = next(a for a in _script().build_parser()._actions if a.dest == "plant")
    assert tuple(action.choices) == S.plants()


def test_cli_end_to_end(sweeps: tuple[dict[str, Any], dict[str, Any]], tmp_path: Path) -> None:
    """The script in a subprocess writes what the library reports, and prints its summary."""
    out = tmp_path / "s.json"
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--n", "2", "--duration", "3", "--seed", str(SEED),
         "--workers", "1", "--no-progress", "--json", str(out)],
        capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    rep = json.loads(out.read_text())
    assert [c["seed"] for c in rep["cases"]] == SEEDS_7[:2]
    assert rep["counts"] == {"settled": 0, "not_settled": 2, "diverged": 0, "error": 0}
    assert rep["workers"] == 1 and rep["chunksize"] == 1
    assert rep["cases"] == sweeps[0]["cases"][:2]  # case i does not depend on n
    lib = S.summarize(sweeps[0]["cases"][:2], CFG, SEED, worst=5)
    assert S.deterministic_part(rep) == lib
    lines = proc.stdout.splitlines()
    assert lines[0] == ("plant ode, T = 3 s, dt = 0.001 s, delta mix, |x0| <= 10, "
                        "|C_ij| <= 20, Gamma 1, seed 7")
    assert lines[1] == ("n = 2: settled within 2% by T: 0 (0.0%); failed 2 "
                        "(not settled 2, diverged 0, error 0)")
    assert lines[:-1] == S.format_summary(lib).splitlines()  # and the wall time
    assert lines[-1].startswith("wall ") and lines[-1].endswith("with 1 worker(s), chunksize 1")
