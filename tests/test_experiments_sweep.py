"""clfadapt.experiments.sweep as a library: case generation, a tiny sweep against single runs,
replay, and the aggregation of hand-made records."""

from __future__ import annotations

import dataclasses
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clfadapt import robots
from clfadapt.experiments import sweep as S
from clfadapt.io.result import settling_time
from clfadapt.run import scenarios

# dt = 10 ms and T = 13 s cost what 1.3 s at 1 ms would, and cases 0..3 of seed 0 then end
# both ways: 0 and 3 settle, 1 and 2 do not
TINY = S.make_config("ode", duration=13.0, dt=0.01)


@pytest.fixture(scope="module")
def tiny() -> dict[str, Any]:
    return S.run_sweep(TINY, n=4, seed=0, workers=1, progress=False)


def test_plants_and_radii_come_from_the_registry() -> None:
    assert S.plants() == ("ode", *robots.names()) == scenarios.plants()
    assert S.default_radius("ode") == 10.0
    for name in robots.names():
        assert S.default_radius(name) == robots.get(name).sweep_radius
    assert S.default_radius("manipulator") == 0.08
    assert S.make_config("manipulator").x0_radius == 0.08
    assert S.make_config("manipulator", x0_radius=0.05).x0_radius == 0.05


def test_same_seed_same_cases() -> None:
    # the seeds of seed 0 printed by every sweep since the first: SeedSequence([0, i])
    assert S.case_seeds(0, 4) == [2968811710, 3964924996, 3141116543, 2613022947]
    assert S.case_seeds(5, 6) == S.case_seeds(5, 6)
    assert len(set(S.case_seeds(5, 50))) == 50
    cfg = S.Config()
    for seed in S.case_seeds(3, 5):
        assert S.draw_params(seed, cfg) == S.draw_params(seed, cfg)
    assert S.draw_params(1, cfg) != S.draw_params(2, cfg)


def test_a_seed_is_the_same_plant_on_every_plant_and_mode() -> None:
    seed = 3964924996
    ode = S.draw_params(seed, S.make_config("ode"))
    pm = S.draw_params(seed, S.make_config("manipulator"))
    assert ode["C"] == pm["C"] and ode["delta"] == pm["delta"]
    np.testing.assert_allclose(np.array(pm["x0"]) * (10.0 / 0.08), ode["x0"], rtol=1e-12)
    assert ode["delta"]["kind"] == "sin"
    const = S.draw_params(seed, S.make_config("ode", delta="const"))
    assert const["C"] == ode["C"] and const["x0"] == ode["x0"]
    assert const["delta"]["kind"] == "const"
    assert S.draw_params(seed, S.make_config("ode", delta="adversarial"))["delta"] == {
        "kind": "adversarial"}


def test_parameters_inside_the_box() -> None:
    cfg = S.make_config("ode", c_range=3.0, x0_radius=2.0)
    for seed in S.case_seeds(11, 40):
        p = S.draw_params(seed, cfg)
        assert np.all(np.abs(p["C"]) <= 3.0)
        assert 0.2 - 1e-12 <= np.linalg.norm(p["x0"]) <= 2.0 and p["x0"][2:] == [0.0, 0.0]
        d = p["delta"]
        bound = np.abs(d["d"] if d["kind"] == "const" else d["amplitude"])
        assert bound[0] <= 0.5 and bound[1] <= 1.0


def test_tiny_sweep_counts_and_settled_flags(tiny: dict[str, Any]) -> None:
    assert tiny["n"] == 4 and [c["index"] for c in tiny["cases"]] == [0, 1, 2, 3]
    assert [c["seed"] for c in tiny["cases"]] == S.case_seeds(0, 4)
    assert tiny["counts"] == {"settled": 2, "not_settled": 2, "diverged": 0, "error": 0}
    assert sum(tiny["counts"].values()) == tiny["n"]
    assert tiny["failed"] == 2 and tiny["success_rate"] == 0.5
    assert [c["settled"] for c in tiny["cases"]] == [True, False, False, True]
    times = [c["settle_2pct_s"] for c in tiny["cases"] if c["settled"]]
    assert tiny["settle_2pct_s_max"] == max(times)
    assert tiny["settle_2pct_s_percentiles"]["50"] == pytest.approx(np.mean(times))
    assert [r["index"] for r in tiny["worst_cases"]["slowest"]] == [0, 3]
    ratios = [r["final_ratio"] for r in tiny["worst_cases"]["not_settled"]]
    assert ratios == sorted(ratios, reverse=True)
    assert tiny["config"]["x0_radius"] == 10.0 and tiny["controller"]["gamma"] == 1.0


# Seed 0, TINY: the outcomes computed once (issue 13, on the code of c0306c7) and pinned to
# a few digits. Each number is also recomputed from a single run of its case in
# test_each_case_is_its_own_run, so a change here means the law, the plant, the integrator,
# the metric or the case draw changed, not the sweep's bookkeeping. (At dt = 10 ms the RK4
# error is large: W rises by 128 on case 0; the pins are about the pipeline, not accuracy.)
TINY_SETTLE = [12.45, None, None, 11.6]  # on the 10 ms grid
TINY_FINAL_RATIO = [0.016681, 0.46482, 0.021539, 0.011466]
TINY_PEAK_TAU = [2279.89, 60.480, 78.153, 454.62]
TINY_IAE = [23.316, 50.274, 31.873, 20.554]


def test_tiny_sweep_outcomes_have_their_values(tiny: dict[str, Any]) -> None:
    cases = tiny["cases"]
    assert [c["settle_2pct_s"] for c in cases] == [
        None if v is None else pytest.approx(v, abs=1e-9) for v in TINY_SETTLE]
    assert [c["final_ratio"] for c in cases] == pytest.approx(TINY_FINAL_RATIO, rel=1e-4)
    assert [c["peak_tau"] for c in cases] == pytest.approx(TINY_PEAK_TAU, rel=1e-4)
    assert [c["iae"] for c in cases] == pytest.approx(TINY_IAE, rel=1e-4)
    # case 2 ends at 2.15% of |x0|: just outside the 2% band (not settled, but close)
    assert 0.02 < cases[2]["final_ratio"] < 0.022
    assert [c["params"]["delta"]["kind"] for c in cases] == ["const", "sin", "sin", "const"]
    assert tiny["settle_2pct_s_percentiles"] == pytest.approx(
        {"5": 11.6425, "25": 11.8125, "50": 12.025, "75": 12.2375, "95": 12.4075})
    assert tiny["settle_2pct_s_max"] == pytest.approx(12.45)


def test_each_case_is_its_own_run(tiny: dict[str, Any]) -> None:
    """The records are what scenarios.run gives on the case alone, and the settled flag is the
    2% settling time of |x| recomputed from that run."""
    for c in tiny["cases"]:
        sc = S.scenario(c["params"], TINY)
        assert sc.plant == "ode" and sc.duration == 13.0 and sc.dt == 0.01
        np.testing.assert_array_equal(sc.c_true(), c["params"]["C"])
        res = scenarios.run(sc)
        norm = np.linalg.norm(res.x, axis=1)
        ts = settling_time(res.t, norm)
        assert c["status"] == res.status == "completed"
        assert c["settled"] == math.isfinite(ts)
        if c["settled"]:
            assert c["settle_2pct_s"] == ts
            after = res.t >= ts
            assert np.all(norm[after] < 0.02 * norm[0]) and norm[~after][-1] >= 0.02 * norm[0]
        else:
            assert c["settle_2pct_s"] is None and norm[-2:].max() >= 0.02 * norm[0]
        assert c["final_norm"] == norm[-1]
        assert c["final_ratio"] == norm[-1] / np.linalg.norm(c["params"]["x0"])
        assert c["t_end_s"] == pytest.approx(13.0)
        m = res.metrics()
        assert (c["iae"], c["effort"], c["peak_tau"]) == (m.iae, m.effort, m.peak_tau)


def test_replay_reproduces_the_case_exactly(tiny: dict[str, Any]) -> None:
    case = tiny["cases"][1]
    rec, res, wall = S.replay(case["seed"], TINY)
    assert res is not None and wall > 0
    assert rec["index"] == -1
    assert {k: v for k, v in rec.items() if k != "index"} == {
        k: v for k, v in case.items() if k != "index"}
    text = S.format_replay(case["seed"], TINY, rec, wall)
    assert text.splitlines()[0] == (f"case seed {case['seed']}: plant ode, T = 13 s, "
                                    "dt = 0.01 s, Gamma 1")
    assert f"  final_ratio = {case['final_ratio']}" in text.splitlines()
    js = S.replay_report(TINY, rec, wall)
    assert js["config"]["dt"] == 0.01 and js["final_norm"] == case["final_norm"]


def test_save_replay(tmp_path: Path) -> None:
    cfg = S.make_config("ode", duration=0.5)
    rec, res, wall = S.replay(S.case_seed(0, 1), cfg)
    assert res is not None
    S.save_replay(cfg, rec, res, wall, json_path=tmp_path / "a" / "r.json",
                  npz_path=tmp_path / "b" / "r.npz")
    js = json.loads((tmp_path / "a" / "r.json").read_text())
    assert js == {"config": dataclasses.asdict(cfg), **rec, "wall_s": wall}
    assert js["seed"] == 3964924996 and js["t_end_s"] == 0.5
    with np.load(tmp_path / "b" / "r.npz") as z:
        np.testing.assert_array_equal(z["x"], res.x)
        assert np.linalg.norm(z["x"][-1]) == rec["final_norm"]


def test_errors_are_recorded_not_raised() -> None:
    # 0.3 m from home is outside the manipulator's workspace: the view refuses the start
    cfg = S.make_config("manipulator", duration=0.2, x0_radius=0.3)
    rec, res = S.simulate_case(0, S.case_seed(0, 0), cfg)
    assert res is None and rec["status"] == "error" and S.category(rec) == "error"
    assert rec["message"].startswith("SingularConfigurationError: ")
    assert rec["settled"] is False and rec["final_norm"] is None


def _rec(index: int, status: str, settle: float | None = None, ratio: float | None = None,
         w_rise: float | None = None) -> dict[str, Any]:
    return {"index": index, "seed": 1000 + index, "status": status, "message": "",
            "settled": settle is not None, "settle_2pct_s": settle, "t_end_s": 5.0,
            "final_norm": None, "final_ratio": ratio, "peak_tau": 1.0, "max_w_rise": w_rise,
            "params": {"C": [[1.0, 0.0], [0.0, 2.0]], "delta": {"kind": "const", "d": [0.1, 0.2]},
                       "x0": [3.0, 4.0, 0.0, 0.0]}}


def test_summarize_hand_made_records() -> None:
    records = [
        _rec(0, "completed", settle=4.0, w_rise=-1e-3),
        _rec(1, "completed", ratio=0.5, w_rise=2e-9),
        _rec(2, "completed", settle=1.0),
        _rec(3, "diverged", w_rise=7e-9),
        _rec(4, "completed", settle=2.0, w_rise=-5.0),
        _rec(5, "completed", ratio=0.03),
        _rec(6, "error"),
        _rec(7, "completed", ratio=None),  # no ratio sorts first (as if infinite)
    ]
    records[6]["message"] = "SingularConfigurationError: boom"
    cfg = S.Config(duration=5.0)
    rep = S.summarize(records, cfg, seed=9, worst=2)
    assert rep["counts"] == {"settled": 3, "not_settled": 3, "diverged": 1, "error": 1}
    assert rep["failed"] == 5 and rep["success_rate"] == 3 / 8 and rep["n"] == 8
    # settle times 1, 2, 4: linear interpolation between order statistics
    assert rep["settle_2pct_s_percentiles"] == pytest.approx(
        {"5": 1.1, "25": 1.5, "50": 2.0, "75": 3.0, "95": 3.8})
    assert rep["settle_2pct_s_max"] == 4.0
    assert rep["max_w_rise"] == 7e-9
    w = rep["worst_cases"]
    assert [r["index"] for r in w["slowest"]] == [0, 4]
    assert [r["index"] for r in w["not_settled"]] == [7, 1]
    assert [r["index"] for r in w["diverged"]] == [3] and [r["index"] for r in w["error"]] == [6]
    assert w["slowest"][0]["replay"] == (
        "python scripts/sweep.py --plant ode --duration 5 --replay 1000")
    assert rep["cases"] is records and rep["seed"] == 9

    text = S.format_summary(rep).splitlines()
    assert text[1] == ("n = 8: settled within 2% by T: 3 (37.5%); failed 5 "
                       "(not settled 3, diverged 1, error 1)")
    assert text[2] == ("settle_2pct_s percentiles over the settled runs: p5 1.100, p25 1.500, "
                       "p50 2.000, p75 3.000, p95 3.800; max 4.000 [s]")
    assert text[3] == "largest one-step rise of W over all cases: 7e-09"
    assert "  seed       1000 (case 0): settle 4.000 s; |x0| 5, C=[[1.0, 0.0], [0.0, 2.0]] " \
           "(min eig sym(C) 1.0), const d=[0.1, 0.2]" in text
    assert any("(case 1): |x(T)|/|x0| 0.5;" in t for t in text)
    assert any("(case 6): SingularConfigurationError: boom;" in t for t in text)
    out = io.StringIO()
    S.print_summary(rep, out)
    assert out.getvalue() == "\n".join(text) + "\n"


def test_summarize_with_nothing_settled() -> None:
    rep = S.summarize([_rec(0, "completed", ratio=0.9)], S.Config(), seed=0, worst=5)
    assert rep["settle_2pct_s_percentiles"] == {str(p): None for p in S.PERCENTILES}
    assert rep["settle_2pct_s_max"] is None and rep["max_w_rise"] is None
    assert "p5 -, p25 -, p50 -, p75 -, p95 -; max - [s]" in S.format_summary(rep)


def test_replay_command_lists_only_what_differs() -> None:
    assert S.replay_command(5, S.make_config("manipulator")) == (
        "python scripts/sweep.py --plant manipulator --replay 5")
    cfg = S.make_config("mujoco", duration=3.0, dt=2e-3, delta="sin", x0_radius=4.0,
                        c_range=7.0, gamma=2.0)
    assert S.replay_command(5, cfg) == (
        "python scripts/sweep.py --plant mujoco --duration 3 --dt 0.002 --delta sin "
        "--x0-radius 4 --c-range 7 --gamma 2 --replay 5")
