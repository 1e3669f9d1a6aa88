"""``sweep --realism``: faults, noise, payloads and model errors drawn per case from its seed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.experiments import sweep

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "scripts" / "sweep.py"


@pytest.fixture(scope="module")
def four() -> tuple[dict, dict]:
    cfg = sweep.make_config("manipulator", duration=3.0, realism=True)
    a = sweep.run_sweep(cfg, 4, seed=3, workers=1, progress=False)
    b = sweep.run_sweep(cfg, 4, seed=3, workers=2, progress=False)
    return a, b


def test_four_case_realism_sweep_counts_add_up_and_reproduce(four: tuple[dict, dict]) -> None:
    a, b = four
    assert sweep.deterministic_part(a) == sweep.deterministic_part(b)
    assert a["config"]["realism"] is True
    assert set(a["realism"]) == set(sweep.REALISM_KNOBS)
    for knob, g in a["realism"].items():
        assert g["with"]["n"] + g["without"]["n"] == 4, knob
        assert g["with"]["settled"] + g["without"]["settled"] == a["counts"]["settled"]
        assert g["with"]["n"] == sum(c["realism"][knob] is not None for c in a["cases"])
    for c in a["cases"]:
        assert c["realism"] == sweep.draw_realism(c["seed"], sweep.Config(**a["config"]))
        assert c["status"] == "completed"
    text = sweep.format_summary(a)
    assert text.count("realism ") == 4 and "realism fault: with it" in text
    json.dumps(a, allow_nan=False)


def test_realism_changes_the_runs_not_the_plants(four: tuple[dict, dict]) -> None:
    a, _ = four
    plain = sweep.run_sweep(sweep.make_config("manipulator", duration=3.0), 4, seed=3,
                            workers=1, progress=False)
    assert "realism" not in plain and "realism" not in plain["config"]
    assert all("realism" not in c for c in plain["cases"])
    assert [c["params"] for c in plain["cases"]] == [c["params"] for c in a["cases"]]
    touched = [i for i, c in enumerate(a["cases"]) if any(v is not None
                                                          for v in c["realism"].values())]
    assert touched  # seed 3 draws something; those runs end elsewhere
    assert any(a["cases"][i]["final_norm"] != plain["cases"][i]["final_norm"] for i in touched)


def test_draws_follow_their_distribution() -> None:
    cfg = sweep.Config(plant="manipulator", duration=20.0, realism=True)
    draws = [sweep.draw_realism(sweep.case_seed(0, i), cfg) for i in range(1200)]
    freq = {k: sum(d[k] is not None for d in draws) / len(draws) for k in sweep.REALISM_KNOBS}
    assert abs(freq["fault"] - 1 / 2) < 0.05 and abs(freq["noise"] - 1 / 2) < 0.05
    assert abs(freq["payload"] - 1 / 3) < 0.05 and abs(freq["model_error"] - 1 / 3) < 0.05
    motors = set()
    for d in draws:
        if d["fault"] is not None:
            spec, t = d["fault"].split("@")
            assert spec.endswith(":off") and 2.0 <= float(t) <= 10.0
            motors.add(spec[:6])
        if d["payload"] is not None:
            assert 0 <= d["payload"][0] <= 1 and 0 <= d["payload"][1] <= 20
        if d["model_error"] is not None:
            assert 0 <= d["model_error"] <= 20
    assert motors == {"motor1", "motor2", "motor3"}
    assert draws[5] == sweep.draw_realism(sweep.case_seed(0, 5), cfg)


def test_realism_is_manipulator_only() -> None:
    with pytest.raises(ConfigurationError, match="manipulator only"):
        sweep.make_config("ode", realism=True)


@pytest.mark.parametrize("args", [["--plant", "ode", "--realism"],
                                  ["--plant", "mujoco", "--realism"]])
def test_cli_refuses_with_one_line(args: list[str], tmp_path: Path) -> None:
    p = subprocess.run([sys.executable, str(SWEEP), "--n", "2", *args], capture_output=True,
                       text=True, timeout=120, cwd=tmp_path)
    assert p.returncode == 2 and p.stdout == ""
    assert len(p.stderr.strip().splitlines()) == 1 and "--realism" in p.stderr


def test_cli_replay_of_a_realism_case(four: tuple[dict, dict], tmp_path: Path) -> None:
    case = four[0]["cases"][1]
    cfg = sweep.Config(**four[0]["config"])
    cmd = sweep.replay_command(case["seed"], cfg)
    assert cmd.endswith(f"--realism --replay {case['seed']}")
    out = tmp_path / "r.json"
    p = subprocess.run([sys.executable, str(SWEEP), "--plant", "manipulator", "--duration", "3",
                        "--realism", "--replay", str(case["seed"]), "--json", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    js = json.loads(out.read_text())
    assert js["realism"] == case["realism"] and js["final_norm"] == case["final_norm"]
    assert "realism = " in p.stdout


def test_sweep_reference_and_remedies_records() -> None:
    """--reference adds the position's figures to each record (RMS and max of |X1| over the
    second half, from every sample), --remedies turns on what answers the drawn
    imperfections; the records equal a plain-numpy computation over the kept run."""
    import numpy as np

    from clfadapt.experiments import sweep
    from clfadapt.run import scenarios

    cfg = sweep.make_config("manipulator", duration=1.0, reference="circle:0.01,0.5",
                            realism=True, remedies=True)
    seed = sweep.case_seed(0, 1)
    rec, res = sweep.simulate_case(1, seed, cfg)
    assert res is not None and rec["status"] == "completed"
    e = np.hypot(res.x[:, 0], res.x[:, 1])
    sel = res.t >= 0.5
    assert rec["rms_x1_mm"] == pytest.approx(1e3 * np.sqrt(np.mean(e[sel] ** 2)), rel=1e-12)
    assert rec["max_x1_mm"] == pytest.approx(1e3 * e[sel].max(), rel=1e-12)
    knobs = rec["realism"]
    sc = sweep.scenario(rec["params"], cfg)
    sweep.apply_realism(sc, knobs, seed, remedies=True)
    assert sc.adapt_guard == "projection"
    assert sc.estimator == ("kalman" if knobs["noise"] is not None else "none")
    assert sc.fault_mode == ("detect" if knobs["fault"] is not None else "none")
    assert isinstance(sc, scenarios.Scenario)
    with pytest.raises(Exception, match="give --realism"):
        sweep.make_config("manipulator", remedies=True)


def test_the_table_holds_the_drawn_knobs_and_gives_them_back(four: tuple[dict, dict]) -> None:
    """--realism --parquet: one column per knob (NaN: off), read back into the same records,
    key for key (the fault's time to the last bit: its repr is the record's)."""
    from clfadapt.experiments import sweep_table as ST

    rep = four[0]
    cfg = sweep.Config(**rep["config"])
    meta = ST.settings(cfg, 4, 3, "single")
    table = ST.to_table(rep["cases"], meta)
    assert set(ST.REALISM) <= set(table.column_names)
    cols = table.to_pydict()
    for i, c in enumerate(rep["cases"]):
        k = c["realism"]
        assert (cols["fault_motor"][i] == int(k["fault"][5])) if k["fault"] else (
            cols["fault_motor"][i] != cols["fault_motor"][i])
        assert (cols["model_error_pct"][i] == k["model_error"]) if k["model_error"] else (
            cols["model_error_pct"][i] != cols["model_error_pct"][i])
    back = ST.from_table(table)
    for a, b in zip(back, rep["cases"], strict=True):
        assert a["realism"] == b["realism"]
        assert {k: a[k] for k in a} == {k: b[k] for k in a}


def test_a_realism_sweep_resumes_from_its_table(tmp_path: Path) -> None:
    pq = tmp_path / "r.pq"
    base = [sys.executable, str(SWEEP), "--plant", "manipulator", "--realism", "--n", "3",
            "--duration", "0.5", "--no-progress", "--parquet", str(pq)]
    p = subprocess.run([*base, "--json", str(tmp_path / "a.json")], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    q = subprocess.run([*base, "--resume", "--json", str(tmp_path / "b.json")],
                       capture_output=True, text=True, timeout=300)
    assert q.returncode == 0, q.stderr
    a, b = (json.loads((tmp_path / f).read_text()) for f in ("a.json", "b.json"))
    assert [c["realism"] for c in a["cases"]] == [c["realism"] for c in b["cases"]]
    assert a["realism"] == b["realism"]
