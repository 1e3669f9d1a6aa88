"""benchlib.bench and .bench_recording: tiny runs give the expected rows and keys
(no timing assertions), and the tables print hand-made figures as expected."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from benchlib import bench, bench_recording

from clfadapt import robots
from clfadapt.run.scenarios import Scenario, plants

ENGINE_ITEMS = ("mj_step", "mj_step1+mj_step2", "view.state()", "controller()",
                "controller.law_floats()", "hand-written step", "hand-written step, float core",
                "simulate_engine", "simulate_engine setup", "simulate_engine, 20 s run",
                "simulate_engine + Recorder, 20 s run")


@pytest.fixture(scope="module")
def speed() -> dict[str, Any]:
    return bench.run_speed(steps=20, block=10, loop_block=20, clock="cpu", rec_steps=101)


def test_engine_plants_are_the_registry_key_plant_first() -> None:
    assert bench.engine_plants()[0] == bench.KEY_PLANT == "manipulator"
    assert sorted(bench.engine_plants()) == sorted(robots.names())


def test_speed_rows_and_keys(speed: dict[str, Any]) -> None:
    assert list(speed["plants"]) == [*bench.engine_plants(), "ode"]
    assert (speed["steps"], speed["block"], speed["loop_block"], speed["clock"]) == (
        20, 10, 20, "cpu")
    for plant in bench.engine_plants():
        rows = speed["plants"][plant]
        assert [k for k in rows if isinstance(rows[k], dict)] == list(ENGINE_ITEMS)
        setup = rows["simulate_engine setup"]
        assert "median_us" not in setup and setup["per_call_us"] > 0
        assert setup["min_per_call_us"] <= setup["per_call_us"]
        assert rows["mj_step"]["over_bare_step"] == 1.0  # itself, round by round
        for name in ENGINE_ITEMS:
            r = rows[name]
            assert r["blocks"] >= 1 and len(r["samples"]) == r["blocks"]
            if name != "simulate_engine setup":
                assert 0 < r["min_us"] <= r["median_us"]
                assert r["over_bare_step"] > 0
        assert math.isfinite(rows["recording_overhead_pct"])
        assert rows["recording_overhead_pct"] > -100.0  # a positive ratio
    # the micro items run blocks of `block` calls until `steps`: 2 blocks each
    assert speed["plants"]["manipulator"]["mj_step"]["blocks"] == 2
    ode = speed["plants"]["ode"]
    assert list(ode) == ["simulate_ode (RK4)"] and ode["simulate_ode (RK4)"]["median_us"] > 0
    assert "over_bare_step" not in ode["simulate_ode (RK4)"]
    assert speed["closed_loop_over_bare_step"] == (
        speed["plants"]["manipulator"]["simulate_engine, 20 s run"]["over_bare_step"]) > 0
    assert speed["closed_loop_over_bare_step_blocks"] > 0


def test_speed_table_has_a_row_per_item(speed: dict[str, Any]) -> None:
    lines = bench.table(speed).splitlines()
    assert lines[0].startswith("closed_loop_over_bare_step (manipulator, ")
    head = lines.index("| plant | item | us/step | min | x mj_step |")
    assert lines[head + 1] == "|---|---|---:|---:|---:|"
    body = lines[head + 2:]
    n_engine = len(bench.engine_plants())
    assert len(body) == n_engine * (len(ENGINE_ITEMS) + 1) + 1  # + overhead rows, + ode
    assert "| manipulator | simulate_engine setup (per call) | " in "\n".join(body)
    assert body[-1].startswith("| ode | simulate_ode (RK4) | ") and body[-1].endswith(" |  |")


def test_speed_table_of_hand_made_figures() -> None:
    out = {"closed_loop_over_bare_step": 4.666, "closed_loop_over_bare_step_blocks": 3.781,
           "loop_block": 2000, "steps": 10000, "clock": "cpu", "python": "3.11.7",
           "mujoco": "9.9", "cpu_count": 2,
           "plants": {"manipulator": {
               "mj_step": {"median_us": 4.961, "min_us": 4.79, "over_bare_step": 1.0},
               "simulate_engine setup": {"per_call_us": 458.64, "min_per_call_us": 365.81},
               "x": {"median_us": 0.5, "min_us": 0.25, "over_bare_step": float("nan")},
               "recording_overhead_pct": 20.04},
               "ode": {"simulate_ode (RK4)": {"median_us": 38.754, "min_us": 29.96}}}}
    assert bench.table(out).splitlines() == [
        "closed_loop_over_bare_step (manipulator, simulate_engine per step on a 20 s run / "
        "mj_step): **4.67** (3.78 in blocks of 2000)",
        "",
        "medians over interleaved blocks, 10000 steps per item, clock cpu, Python 3.11.7, "
        "MuJoCo 9.9, 2 CPUs",
        "",
        "| plant | item | us/step | min | x mj_step |",
        "|---|---|---:|---:|---:|",
        "| manipulator | mj_step | 4.96 | 4.79 | 1.00 |",
        "| manipulator | simulate_engine setup (per call) | 458.6 | 365.8 |  |",
        "| manipulator | x | 0.50 | 0.25 |  |",
        "| manipulator | recording overhead (in the loop, 20 s run) | 20.0% |  |  |",
        "| ode | simulate_ode (RK4) | 38.75 | 29.96 |  |",
    ]


def test_paired_ratio_pairs_rounds() -> None:
    ref = [(0, 2.0), (1, 4.0), (2, 1.0)]
    assert bench.paired_ratio([(0, 4.0), (1, 4.0), (3, 100.0)], ref) == 1.5  # median(2, 1)


def test_recording_overhead_rows_and_keys(tmp_path: Path) -> None:
    out = bench_recording.run_overhead(repeats=2, duration=0.05)
    assert list(out["plants"]) == list(plants())
    assert (out["repeats"], out["duration"], out["case"], out["chunk"]) == (2, 0.05, "C1", None)
    for pl, r in out["plants"].items():
        assert set(r) == {"plain", "recorded", "overhead_pct", "cpu_overhead_pct", "samples"}
        assert r["plain"]["wall_s"] > 0 and r["recorded"]["wall_s"] > 0
        assert set(r["recorded"]) == {"wall_s", "cpu_s", "close_s", "file_mb"}
        assert r["recorded"]["file_mb"] > 0
        assert len(r["samples"]["plain"]) == len(r["samples"]["recorded"]) == 2
        assert r["overhead_pct"] > -100.0, pl  # recorded / plain > 0
    assert out["max_overhead_pct"] == max(0.0, *(r["overhead_pct"]
                                                 for r in out["plants"].values()))
    lines = bench_recording.table(out).splitlines()
    assert lines[0].startswith("recording overhead, C1, 0.05 s at dt = 0.001, chunk default, "
                               "medians of 2 interleaved repeats")
    assert lines[3] == "|---|---:|---:|---:|---:|---:|---:|"
    assert [ln.split(" | ")[0] for ln in lines[4:4 + len(plants())]] == [
        f"| {pl}" for pl in plants()]
    assert lines[-1].startswith(f"max overhead {out['max_overhead_pct']:.1f}% (target <= 15%): ")


def test_recorder_follows_the_registry(tmp_path: Path) -> None:
    for name in plants():
        sc = Scenario(plant=name, duration=0.01)
        rec = bench_recording.recorder_for(sc, tmp_path / f"{name}.rrd")
        try:
            spec = sc.robot()
            assert rec.path == tmp_path / f"{name}.rrd"
            if spec is None:
                assert (rec.n_act, rec.position_unit, rec.mechanism) == (2, "", False)
            else:
                assert (rec.n_act, rec.position_unit, rec.mechanism) == (
                    spec.view.k, spec.position_unit, spec.mechanism)
        finally:
            rec.close()
    # what sims/paper.py draws on the manipulator: three motors, metres, the chains
    rec = bench_recording.recorder_for(Scenario(plant="manipulator"), tmp_path / "pm.rrd")
    rec.close()
    assert (rec.n_act, rec.position_unit, rec.mechanism) == (3, "m", True)


def test_a_run_that_does_not_complete_is_an_error() -> None:
    sc = Scenario(plant="ode", duration=0.1, fault_nan_at=0.02)
    with pytest.raises(bench_recording.BenchError, match="bench_recording: ode: "):
        bench_recording.plain(sc)
