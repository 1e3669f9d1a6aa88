"""Sweeps on your own robot (``scripts/sweep.py --model PATH --ee NAME``, issue 23): each case
is one run of ``simulate_arm`` with the drawn C and target, the pool gives the in-process
records, the table holds the 3-D cases and gives them back, the replay records the case, and
the command line refuses what does not go with an arm in one line."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clfadapt.experiments import sweep as S
from clfadapt.experiments import sweep_arm as SA
from clfadapt.experiments import sweep_table as ST
from clfadapt.io.recording import rerun_cli
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm

ROOT = Path(__file__).resolve().parents[1]
ARM7 = str(ROOT / "models" / "arm7" / "scene.xml")
CFG = S.make_config("model", model=ARM7, ee="ee", axes="xyz", duration=1.0)
SEED = 5


def _sweep(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "sweep.py"), *args],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT)


@pytest.fixture(scope="module")
def report() -> dict:
    return S.run_sweep(CFG, 3, SEED, workers=1, progress=False)


def test_the_draws_by_hand() -> None:
    """The target is within [R/10, R] of the start in a uniform direction, x0 = (start -
    target, 0), C has entries in [-c, c]; the same seed draws the same case."""
    robot = SA.load_robot(ARM7, "ee", "xyz")
    radii = []
    for seed in S.case_seeds(SEED, 200):
        p = SA.draw_arm_params(seed, CFG, robot.m)
        off = np.array(p["offset"])
        r = float(np.linalg.norm(off))
        radii.append(r)
        assert 0.1 * CFG.x0_radius - 1e-12 <= r <= CFG.x0_radius + 1e-12
        assert p["x0"] == [*(-off).tolist(), 0.0, 0.0, 0.0]
        C = np.array(p["C"])
        assert C.shape == (3, 3) and np.all(np.abs(C) <= CFG.c_range)
        assert p == SA.draw_arm_params(seed, CFG, robot.m)
    # r = R sqrt(u), u ~ U[0.01, 1]: P(r <= R/sqrt 2) = (0.5 - 0.01) / 0.99
    share = np.mean(np.array(radii) <= CFG.x0_radius / math.sqrt(2.0))
    assert abs(share - 0.49 / 0.99) < 0.1


def test_a_case_is_the_run_of_its_drawn_settings(report: dict) -> None:
    """The record of a case = simulate_arm on the C and target the seed draws, built here
    by hand; its 2% settling of |X1| read off the run."""
    rec = report["cases"][1]
    robot = SA.load_robot(ARM7, "ee", "xyz")
    p = SA.draw_arm_params(rec["seed"], CFG, robot.m)
    res = simulate_arm(robot, ArmSettings(duration=1.0, c_true=np.array(p["C"]),
                                          target_offset=np.array(p["offset"]),
                                          seed=rec["seed"]))
    assert rec["status"] == res.status == "completed"
    x = res.x
    assert rec["final_norm"] == pytest.approx(float(np.linalg.norm(x[-1])), rel=1e-12)
    x0 = float(np.linalg.norm(p["x0"]))
    assert rec["final_ratio"] == pytest.approx(float(np.linalg.norm(x[-1])) / x0, rel=1e-12)
    x1 = np.linalg.norm(x[:, :3], axis=1)
    band = 0.02 * float(np.linalg.norm(p["offset"]))
    outside = [i for i in range(len(x1)) if x1[i] > band]
    expect = None if outside and outside[-1] == len(x1) - 1 else (
        0.0 if not outside else float(res.t[outside[-1] + 1]))
    assert rec["settle_x1_2pct_s"] == expect
    assert rec["params"]["x0"] == p["x0"] and rec["params"]["C"] == p["C"]


def test_the_report_counts_its_cases_and_names_the_model(report: dict) -> None:
    assert report["n"] == 3 and sum(report["counts"].values()) == 3
    assert report["config"]["model"] == ARM7 and report["config"]["axes"] == "xyz"
    text = S.format_summary(report)
    assert text.startswith(f"model {ARM7} (ee ee, axes xyz), T = 1 s")
    assert "|X1| settled (2% of |X1(0)|)" in text
    assert S.replay_command(report["cases"][0]["seed"], CFG).startswith(
        f"python scripts/sweep.py --model {ARM7} --ee ee --duration 1 --replay")


def test_the_pool_gives_the_in_process_records(report: dict) -> None:
    pooled = S.run_sweep(CFG, 3, SEED, workers=2, progress=False)
    assert pooled["cases"] == report["cases"]


def test_the_table_holds_the_3d_cases_and_gives_them_back(report: dict, tmp_path: Path
                                                         ) -> None:
    meta = ST.settings(CFG, 3, SEED, "single")
    path = tmp_path / "t.parquet"
    ST.write_table(path, report["cases"], meta)
    got_meta, table = ST.read_table(path)
    assert got_meta == meta
    names = table.column_names
    assert [c for c in names if c.startswith("C")] == [f"C{i}{j}" for i in (1, 2, 3)
                                                      for j in (1, 2, 3)]
    assert {"x0_z", "x0_vz", "settle_x1_2pct_s"} <= set(names)
    back = ST.from_table(table)
    for a, b in zip(back, report["cases"], strict=True):
        assert a["params"]["C"] == b["params"]["C"] and a["params"]["x0"] == b["params"]["x0"]
        assert a["final_norm"] == b["final_norm"]
        assert a["settle_x1_2pct_s"] == b["settle_x1_2pct_s"]


def test_realism_draws_a_fault_among_the_arms_actuators() -> None:
    cfg = S.make_config("model", model=ARM7, ee="ee", duration=10.0, realism=True,
                        remedies=True)
    motors = set()
    for seed in S.case_seeds(1, 300):
        k = SA.draw_arm_realism(seed, cfg, 7)
        if k["fault"] is not None:
            motor, t = k["fault"][5:].split(":off@")
            motors.add(int(motor))
            assert 2.0 <= float(t) <= 5.0
        s = SA.settings(SA.draw_arm_params(seed, cfg, 3), cfg, k, seed, 7)
        assert (s.fault_mode == "detect") == (k["fault"] is not None)
        assert s.estimator == (k["noise"] is not None)
        assert s.chat_bound is not None
    assert motors == set(range(1, 8))


@pytest.mark.parametrize(("args", "match"), [
    (["--model", ARM7], "--model PATH and --ee NAME go together"),
    (["--model", ARM7, "--ee", "ee", "--plant", "ode"], "leave out --plant"),
    (["--model", ARM7, "--ee", "ee", "--axes", "xz", "--reference", "circle:0.03,0.5"],
     "horizontal (x, y) plane"),
    (["--model", ARM7, "--ee", "ee", "--axes", "xy", "--reference", "circle3:0.03,0.5,30"],
     "needs --axes xyz"),
    (["--model", ARM7, "--ee", "ee", "--reference", "circle:-1,0.5"], "circle"),
    (["--model", ARM7, "--ee", "nosuch"], "nosuch"),
    (["--model", str(ROOT / "README.md"), "--ee", "ee"], "README.md"),
])
def test_the_command_line_refuses_in_one_line(args: list[str], match: str) -> None:
    p = _sweep(*args, "--n", "2", "--duration", "0.5", "--no-progress")
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr and match in lines[0], p.stderr


def test_the_replay_records_the_case(tmp_path: Path) -> None:
    seed = S.case_seed(SEED, 0)
    out = tmp_path / "c.rrd"
    p = _sweep("--model", ARM7, "--ee", "ee", "--duration", "0.5", "--replay", str(seed),
               "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert f"case seed {seed}: plant {ARM7}" in p.stdout and out.stat().st_size > 10_000
    cli = rerun_cli()
    assert cli is not None, "the rerun CLI comes with rerun-sdk"
    v = subprocess.run([str(cli), "rrd", "verify", str(out)], capture_output=True, text=True,
                       timeout=120)
    assert v.returncode == 0, v.stderr


def test_a_tracking_case_follows_the_path_moved_by_its_offset() -> None:
    """--reference on an arm: the case's settings track start + offset + p(t) (p the spec's
    path, here a tilted 3-D circle), so X1(0) = -offset as in regulation; its record is
    simulate_arm on that, with the planar sweep's tracking figures over the second half."""
    cfg = S.make_config("model", model=ARM7, ee="ee", axes="xyz", duration=1.0,
                        reference="circle3:0.03,0.5,30")
    seed = S.case_seed(SEED, 1)
    rec, res = SA.simulate_arm_case(1, seed, cfg)
    robot = SA.load_robot(ARM7, "ee", "xyz")
    p = SA.draw_arm_params(seed, cfg, robot.m)
    off = np.array(p["offset"])
    s = SA.settings(p, cfg, None, seed, robot.k)
    from clfadapt.sim.references_3d import Circle3

    path = Circle3(0.03, 0.5, 30.0)
    for t in (0.0, 0.37, 1.0):
        x, v, a = s.reference.full_nd(t)
        x0, v0, a0 = path.full_nd(t)
        np.testing.assert_allclose(x, x0 + off, rtol=0, atol=1e-15)
        assert np.array_equal(v, v0) and np.array_equal(a, a0)
    assert res is not None and rec["status"] == res.status == "completed"
    np.testing.assert_allclose(res.x[0, :3], -off, atol=1e-12)
    direct = simulate_arm(robot, s)
    assert np.array_equal(direct.x, res.x)
    e = np.linalg.norm(res.x[res.t >= 0.5 * res.t[-1], :3], axis=1)
    assert rec["rms_x1_mm"] == pytest.approx(1e3 * float(np.sqrt(np.mean(e * e))), rel=1e-12)
    assert rec["max_x1_mm"] == pytest.approx(1e3 * float(e.max()), rel=1e-12)


def test_a_tracking_sweep_reports_its_rms(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    p = _sweep("--model", ARM7, "--ee", "ee", "--reference", "circle:0.03,0.5", "--n", "2",
               "--duration", "1", "--no-progress", "--json", str(out))
    assert p.returncode == 0, p.stderr
    assert "RMS |X1| over the 2nd half [mm of a model in metres" in p.stdout
    import json

    rep = json.loads(out.read_text())
    assert rep["config"]["reference"] == "circle:0.03,0.5"
    assert all(r["rms_x1_mm"] is not None and r["rms_x1_mm"] > 0 for r in rep["cases"])


def test_batch_runs_the_cases_on_the_compiled_arm_step(tmp_path: Path) -> None:
    """--batch on an arm: every case on the compiled arm step, the records those of the
    Python loop to rounding (0.4 s: before arm7's first stick-slip at 0.65 s, where MuJoCo's
    dry-friction solve amplifies rounding; docs/compiled.md)."""
    from clfadapt.sim import arm_compiled

    out = tmp_path / "b.json"
    p = _sweep("--model", ARM7, "--ee", "ee", "--batch", "--n", "3", "--duration", "0.4",
               "--no-progress", "--json", str(out), "--seed", str(SEED))
    assert p.returncode == 0, p.stderr
    import json

    got = json.loads(out.read_text())["cases"]
    cfg = S.make_config("model", model=ARM7, ee="ee", axes="xyz", duration=0.4)
    ref = S.run_sweep(cfg, 3, SEED, workers=1, progress=False)["cases"]
    for a, b in zip(got, ref, strict=True):  # the kernel's sums round differently (1e-15)
        assert (a["seed"], a["status"], a["settle_x1_2pct_s"]) == (
            b["seed"], b["status"], b["settle_x1_2pct_s"])
        for k in ("final_norm", "iae", "effort", "peak_tau", "max_w_rise"):
            assert a[k] == pytest.approx(b[k], rel=1e-9, abs=1e-15), k
    _, res = SA.simulate_arm_case(0, got[0]["seed"], cfg, compiled="wait")
    if arm_compiled.ready(False) is None:  # the kernel is built: it ran the case
        assert res.meta["loop"].startswith("compiled"), res.meta["loop"]
