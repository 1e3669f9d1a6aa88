"""bench_sweep as a library, tiny: the JSON keys, the ratio, and the errors against the
reference (the two RK4 loops give the same numbers, python-control its own)."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from benchlib import bench_sweep as B
from scipy.integrate import solve_ivp

from clfadapt.experiments import sweep as S


def test_the_closed_loop_field_is_the_single_runs() -> None:
    """Integrated tightly, the vector field ends where the RK4 loop ends (to its error)."""
    cfg = S.make_config("ode", duration=2.0, dt=1e-3)
    f, z0 = B.closed_loop(B.PAPER_C1, cfg)
    ref = solve_ivp(f, (0.0, 2.0), z0, method="DOP853", rtol=1e-11, atol=1e-11)
    res = S.scenarios.run(S.scenario(B.PAPER_C1, cfg))
    end = np.concatenate((res.x[-1], res.c_hat[-1].reshape(-1)))
    assert np.max(np.abs(ref.y[:, -1] - end)) < 1e-7
    assert np.max(np.abs(ref.y[:, -1] - z0)) > 1.0  # it moved


def test_bench_report() -> None:
    pytest.importorskip("control")
    out = io.StringIO()
    rep = B.run_bench(n_batch=6, n_single=2, n_peer=1, workers=1, duration=0.3, dt=1e-3,
                      out=out)
    for key in ("batched_runs_per_min", "single_runs_per_min", "ratio",
                "python_control_runs_per_min"):
        assert rep[key] > 0, key
    assert rep["ratio"] == pytest.approx(rep["batched_runs_per_min"]
                                         / rep["single_runs_per_min"])
    assert rep["batch_vs_single_max_rel_diff"] <= 1e-12
    rows = rep["errors_vs_reference"]
    assert [r["case"] for r in rows] == ["C1", "sweep"]
    for r in rows:
        assert r["err_batched"] == r["err_single"] < 1e-5  # the same numbers
        assert 0 < r["err_python_control_tight"] < 1e-3 and math.isfinite(
            r["err_python_control"])
    shares = dict(rep["batched_time_shares"])
    assert 0 < shares.pop("of_which_hypot") < shares["law"]
    assert sum(shares.values()) == pytest.approx(1.0)
    text = B.format_report(rep)
    assert "ratio batched / single" in text and "python-control" in text


def test_tracking_bench_slopes_and_report(monkeypatch: pytest.MonkeyPatch) -> None:
    """The per-step costs are slopes of whole-process CPU (startup cancels): with children
    whose CPU is startup + steps x a known cost, the ratios are those costs' ratios; the two
    loops' runs over check_s are compared sample by sample."""
    from benchlib import bench_manipulator as BM

    cost = {"compiled": 8e-6, "python": 40e-6, "point": 6e-6, "bare": 5e-6}  # [s per step]

    def cpu_of(code: str, first: str, *rest: str, env: object = None) -> float:
        if code == BM._BARE:
            return 0.3 + int(first) * cost["bare"]
        ref, how = rest
        kind = "point" if ref == "point" else how
        return 0.9 + round(float(first) / 1e-3) * cost[kind]

    monkeypatch.setattr(BM, "_cpu_of", cpu_of)
    rep = BM.run_tracking("circle:0.02,1", duration=0.5, rounds=2, long_factor=3, check_s=0.05)
    assert rep["over_bare_step"]["compiled"] == pytest.approx(8 / 5)
    assert rep["over_bare_step"]["python"] == pytest.approx(40 / 5)
    assert rep["over_bare_step"]["regulation_compiled"] == pytest.approx(6 / 5)
    assert rep["compiled_over_python"] == pytest.approx(5.0)
    assert rep["max_x1_error_m"] == 0.0 and rep["same_bits"] is True
    text = BM.format_tracking(rep)
    assert "| compiled | 8.00 | 1.60x |" in text and "compiled over Python: 5.0x" in text


def test_the_whole_robot_and_arm7_ratios() -> None:
    """Issue 25's keys: each a loop over a bare mj_step of its own model, side by side."""
    from benchlib import bench_manipulator as BM

    w = BM.whole_robot_over_bare(duration=3.0, short=1.0, rounds=2, python_duration=1.0)
    r = w["whole_robot_over_bare_step_rounds"]
    assert len(r) == len(w["whole_robot_load_avg_rounds"]) == w["whole_robot_rounds"] == 2
    assert w["whole_robot_over_bare_step"] == pytest.approx(float(np.median(r)))
    assert r == pytest.approx([a / b for a, b in zip(w["whole_robot_step_us_rounds"],
                                                      w["whole_robot_bare_step_us_rounds"],
                                                      strict=True)])
    assert math.isfinite(w["whole_robot_over_bare_step"])  # (short rounds on a loaded
    # machine: a slope, not a ratio above 1, is what holds every time)
    # the compiled step against the Python loop's one run with its set-up (30x and more
    # quiet; a size, the benchmark's to report: a short round under load is not behaviour)
    assert math.isfinite(w["whole_robot_python_step_us"])
    assert w["whole_robot_python_over_bare_step"] == pytest.approx(
        w["whole_robot_python_step_us"] / w["whole_robot_python_bare_step_us"])
    a = BM.arm7_over_bare(duration=4.0, rounds=1, short=1.0)
    # the ratios themselves are the benchmark's measurements (scripts/bench_sweep.py reports
    # them), not behaviour: one short round on a loaded machine put tracking at 0.74x in
    # .ci/run (2.07x on a quiet one); the test holds the keys and how they are formed
    assert a["arm7_over_bare_step"] == a["arm7_tracking_over_bare_step"]
    for name in ("regulation", "tracking"):  # the defaults: the rest rule, the width rule
        assert a[f"arm7_exact_{name}_over_bare_step"] == pytest.approx(
            a[f"arm7_exact_{name}_step_us"] / a["arm7_bare_step_us"])  # the exact cover's
        assert len(a[f"arm7_exact_{name}_over_bare_step_rounds"]) == 1
    assert a["arm7_layer_tracking_m"] == pytest.approx(LAYER_RULE_ARM7, rel=1e-6)
    assert a["arm7_layer_regulation_m"] == pytest.approx(REST_RULE_ARM7, rel=1e-6)
    assert math.isfinite(a["arm7_tracking_over_bare_step"])
    assert a["arm7_tracking_over_bare_step"] > 0.0
    assert a["arm7_regulation_over_bare_step"] == pytest.approx(
        a["arm7_regulation_step_us"] / a["arm7_bare_step_us"])
    # the Python loop's cost beside the compiled step's: both slopes, formed alike (their
    # sizes are the benchmark's; .ci/run's load once put the Python slope at 1.4 us)
    assert math.isfinite(a["arm7_python_tracking_step_us"])
    assert a["arm7_tracking_over_replay_step"] == pytest.approx(
        a["arm7_tracking_step_us"] / a["arm7_replay_step_us"])
    assert a["arm7_regulation_over_its_replay_step"] == pytest.approx(
        a["arm7_regulation_step_us"] / a["arm7_replay_regulation_step_us"])
    assert math.isfinite(a["arm7_regulation_over_its_replay_step"])
    # the exact replay (the Python loop's ctrl and qfrc_applied, the same states): the held
    # arm's engine work above the falling bare arm's (1.68-1.78x at 20 s), and the compiled
    # step's over it with the rollout's own overhead out
    assert a["arm7_regulation_exact_replay_over_bare_rollout"] == pytest.approx(
        a["arm7_exact_replay_regulation_step_us"] / a["arm7_rollout_bare_step_us"])
    assert math.isfinite(a["arm7_regulation_exact_replay_over_bare_rollout"])
    assert a["arm7_tracking_over_exact_replay_step"] == pytest.approx(
        a["arm7_tracking_step_us"] / (a["arm7_exact_replay_tracking_step_us"]
                                      - a["arm7_rollout_overhead_step_us"]))
    # the compiled run's own inputs replayed (its motion, not the Python loop's): the step
    # over it, and what the controller adds in bare steps, from the same medians
    for name in ("regulation", "tracking"):
        own = a[f"arm7_own_replay_{name}_step_us"] - a["arm7_rollout_overhead_step_us"]
        assert a[f"arm7_{name}_over_own_replay_step"] == pytest.approx(
            a[f"arm7_{name}_step_us"] / own)
        assert a[f"arm7_{name}_controller_over_bare_step"] == pytest.approx(
            (a[f"arm7_{name}_step_us"] - own) / a["arm7_bare_step_us"])
        assert a[f"arm7_{name}_own_replay_over_bare_rollout"] == pytest.approx(
            a[f"arm7_own_replay_{name}_step_us"] / a["arm7_rollout_bare_step_us"])
    assert len(a["arm7_load_avg_rounds"]) == 1


LAYER_RULE_ARM7 = 3.014425043853093e-4
REST_RULE_ARM7 = 7.315858578274987e-5
"""The width rule's boundary layer on arm7 at home [m] (layer_width: 3/4 K, K = 4.019e-4 m)."""


def test_compiled_inputs_replay_the_compiled_run() -> None:
    """The compiled arm run's own engine inputs (recorded at the kernel's mj_step2): a
    rollout of them reproduces its joint positions bit for bit, and a change of one command
    by 1e-6 of itself moves them (the check can fail)."""
    import mujoco
    from benchlib import bench_manipulator as BM
    from mujoco import rollout

    from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
    from clfadapt.sim.arm_loop import ArmSettings, simulate_arm

    robot = from_mjcf(ARM7_XML, ee="ee")
    spec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
    s = ArmSettings(duration=0.4)
    n = 150
    inputs = BM._compiled_inputs(robot, s, n, spec)
    m = robot.model
    assert inputs.shape == (1, n, m.nu + m.nv)
    res = simulate_arm(robot, s, compiled="wait")
    assert res.meta["loop"] == "compiled"
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS

    def replay(x: np.ndarray) -> np.ndarray:
        d = mujoco.MjData(m)
        robot.set_start(d)
        s0 = np.zeros((1, mujoco.mj_stateSize(m, full)))
        mujoco.mj_getState(m, d, s0[0], full)
        states, _ = rollout.rollout(m, d, s0, x, control_spec=spec)
        return states[0, :, 1:1 + m.nq][:, robot.qpos_adr]

    assert np.array_equal(replay(inputs), res.extras["qpos"][1:n + 1])
    bent = inputs.copy()
    bent[0, 10, robot.actuators[0]] *= 1.0 + 1e-6
    assert not np.array_equal(replay(bent), res.extras["qpos"][1:n + 1])


def test_the_solver_walk_counts_what_it_says() -> None:
    """benchlib.bench_solver.solver_walk (scripts/bench_arm7_solver.py's tables) on arm7:
    a command that alternates every step reverses on every step with the |du| it was given,
    a constant one never does, zero torque has no command to count; the solver's counts are
    per-step means within their ranges, with warm2 too."""
    import types

    from benchlib import bench_solver as BS

    from clfadapt.robots.mjcf import ARM7_XML, from_mjcf

    robot = from_mjcf(ARM7_XML, ee="ee")
    m = robot.model
    n = 60
    inp = np.zeros((1, n, m.nu + m.nv))
    inp[0, :, :m.nu] = 0.01 * (-1.0) ** np.arange(n)[:, None]  # +-0.01 every step
    alt = BS.solver_walk(robot, inp, n)
    assert alt["flips"] == 1.0 and alt["du"] == pytest.approx(0.02)
    const = inp.copy()
    const[0, :, :m.nu] = 0.01
    assert BS.solver_walk(robot, const, n)["flips"] == 0.0
    bare = BS.solver_walk(robot, None, n)
    assert math.isnan(bare["du"]) and math.isnan(bare["flips"])
    for w in (alt, bare, BS.solver_walk(robot, inp, n, warm2=True)):
        assert 0.0 <= w["ge5"] <= 1.0 and 0.0 <= w["stick"] <= w["nefc"]
        assert 0.0 <= w["limits"] <= w["nefc"] and w["newton"] >= 0.0
    ee = np.zeros((5, 3))
    res = types.SimpleNamespace(extras={"ee": ee, "x_ref": ee + np.array([3e-6, 4e-6, 0.0])})
    assert BS.error_rms_um(res, 0.004, 0.002) == pytest.approx(5.0)


def test_the_whole_robot_split_replays_its_own_run() -> None:
    """benchlib.bench_whole (scripts/bench_whole_split.py): the compiled whole robot's inputs,
    recorded at the kernel's mj_step2, replay its joint positions bit for bit from its first
    state with the payload's model from the step the run switched to it (3 s: step 3000), and
    not with an input bent by 1e-6 or the switch a step late; the walk's counts are per-step
    means within their ranges; the documented figures come from the run's own result."""
    from benchlib import bench_whole as BW

    rec = BW.recorded_run(3.05)
    m0, m1 = rec["models"]
    n = rec["inputs"].shape[0]
    assert n == 3050 and rec["inputs"].shape[1] == m0.nu + m0.nv
    assert rec["qpos"].shape == (n, m0.nq) and rec["states"].shape[0] == n
    assert rec["switch"] == 3000
    assert m1.body_mass.sum() == pytest.approx(m0.body_mass.sum() + 0.5)
    walk = BW.replay_walk(rec, 1000)
    assert walk["nefc"] == 12.0 and 0.0 <= walk["flips"] <= 1.0 and walk["du"] > 0.0
    assert 0.0 <= walk["stick"] <= walk["nefc"] and 0.0 <= walk["ge5"] <= 1.0
    bent = {**rec, "inputs": rec["inputs"].copy()}
    bent["inputs"][2000, 1] *= 1.0 + 1e-6
    with pytest.raises(RuntimeError, match="leaves the run's motion at step 2000"):
        BW.replay_walk(bent)
    with pytest.raises(RuntimeError, match="leaves the run's motion"):
        BW.replay_walk({**rec, "switch": 3001})
    assert BW.bare_walk(50)["nefc"] == 12.0 and math.isnan(BW.bare_walk(5)["flips"])
    out = BW.outcome(rec)
    assert out["status"] == "completed" and out["detections"] == []
    assert out["rms_x1_mm"] == pytest.approx(1e3 * rec["result"].figures.rms_x1)
    with pytest.raises(ValueError, match="fewer than 4000"):
        BW.timed_split({"whole robot": ({}, rec)}, 1.0, 4.0, 1)
    with pytest.raises(ValueError, match="crosses the payload's step 3000"):
        BW._rollout_own(rec, 2000, 3050)


def test_the_whole_robot_split_counts_and_subtracts() -> None:
    """benchlib.bench_whole's summary and table: a command alternating every step reverses
    on every step with its |du|, a constant one never; the engine is the own replay less the
    rollout's overhead (its zero-input rollout less the bare step), the controller the step
    less the engine, its compiled share the kernel's calls less the engine and Python's the
    step less the kernel's calls, each ratio over the bare step (or, the engine's, over the
    zero-input rollout)."""
    from benchlib import bench_whole as BW

    n = 40
    it, rows = np.arange(n) % 3, np.full(n, 12)
    alt = np.zeros((n, 3))
    alt[:, 1] = 0.01 * (-1.0) ** np.arange(n)
    s = BW._summary(it, rows, np.zeros(n), alt)
    assert s["flips"] == 1.0 and s["du"] == pytest.approx(0.02 / 3)
    assert s["newton"] == pytest.approx(it.mean()) and s["ge5"] == 0.0
    assert BW._summary(it, rows, np.zeros(n), np.full((n, 3), 0.01))["flips"] == 0.0
    timed = {"per": {"bare": [4e-6, 5e-6], "rollout_bare": [4.5e-6, 5.5e-6],
                     "c": {"step": [8e-6, 9e-6], "own": [5e-6, 6e-6],
                           "kernel": [7e-6, 7.5e-6]}}, "loads": [1.0, 1.0]}
    row = BW.split_table(timed)["c"]
    assert row["engine"] == pytest.approx(5.0) and row["controller"] == pytest.approx(3.5)
    assert row["in_kernel"] == pytest.approx(2.25) and row["python"] == pytest.approx(1.25)
    assert row["step"] == pytest.approx(8.5) and row["bare"] == pytest.approx(4.5)
    assert row["over_bare"] == pytest.approx(0.5 * (2.0 + 1.8))
    assert row["engine_over_bare"] == pytest.approx(0.5 * (5 / 4.5 + 6 / 5.5))
    assert row["controller_over_bare"] == pytest.approx(0.5 * (3.5 / 4 + 3.5 / 5))
    with pytest.raises(ValueError, match="no cases"):
        BW.timed_split({}, 1.0, 2.0, 1)


def test_the_whole_robot_split_script_refuses_bad_input() -> None:
    """scripts/bench_whole_split.py: a long run not past the short one, or a layer that is
    not a positive number, or an infinite run, is refused in one line with a non-zero exit,
    before any run."""
    import pathlib
    import subprocess
    import sys

    script = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "bench_whole_split.py"
    for args, words in ((["--duration", "5", "--short", "10"], "must exceed --short"),
                        (["--layers", "1e-4,-1"], "must be positive and finite: -1"),
                        (["--duration", "inf"], "must be positive and finite: inf")):
        p = subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True,
                           timeout=120)
        assert p.returncode == 2 and words in p.stderr.splitlines()[-1]


def test_the_benchmarks_share_one_positive_argument_type() -> None:
    """scripts/bench_sweep.py, robustness.py and bench_arm_probe_leak.py take their counts and
    lengths through benchlib.args.positive (no copies with other messages): each refuses 0,
    inf and a word in the same one line, with exit 2, before any run."""
    import pathlib
    import subprocess
    import sys

    scripts = pathlib.Path(__file__).resolve().parents[1] / "scripts"
    for script, flag in (("bench_sweep.py", "--duration"), ("robustness.py", "--duration"),
                         ("bench_arm_probe_leak.py", "--long")):
        for value, words in (("0", "must be positive and finite: 0"),
                             ("inf", "must be positive and finite: inf"),
                             ("x", "not a number: 'x'")):
            p = subprocess.run([sys.executable, str(scripts / script), f"{flag}={value}"],
                               capture_output=True, text=True, timeout=120)
            last = p.stderr.strip().splitlines()[-1]
            assert p.returncode == 2 and words in last and script in last, (script, value, last)


def test_the_cheaper_leak_bounds_are_upper_bounds() -> None:
    """benchlib.bench_leak.bound_looseness (scripts/bench_arm_probe_leak.py --bounds) on a
    0.2-s probed arm7 circle with 20 % model error: Gershgorin's and Frobenius' bounds on
    |A Q|_2 (G = A Minv A^T) are never below it, nor rho with them below the exact rho; on
    this arm Frobenius is the looser of the two (measured 1.95x against at most 1.10x)."""
    from benchlib import bench_leak as BL

    from clfadapt.robots.mjcf import ARM7_XML, from_mjcf

    out = BL.bound_looseness(from_mjcf(ARM7_XML, ee="ee"), 0.2)
    for name, (b, r, n) in out.items():
        assert n > 100, name
        assert b[0] >= 1.0 and r[0] >= 1.0, (name, b, r)
    assert out["frobenius"][0][0] > out["gershgorin"][0][1]


def test_the_arm7_solver_script_takes_the_rules_and_refuses_bad_widths() -> None:
    """benchlib.args.layer (scripts/bench_arm7_solver.py's --eps-reg, --eps-trk, --widths):
    ``auto``, ``rest`` or a positive width; anything else refused in one line, exit 2, before
    any run."""
    import argparse
    import pathlib
    import subprocess
    import sys

    from benchlib.args import layer

    assert layer("auto") == "auto" and layer("rest") == "rest" and layer("7e-5") == 7e-5
    for bad in ("0", "-1e-4", "exact", "wide"):
        with pytest.raises(argparse.ArgumentTypeError):
            layer(bad)
    script = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "bench_arm7_solver.py"
    for args, words in ((["--eps-reg", "0"], "must be positive and finite: 0"),
                        (["--widths", "rest,x"], "not a number: 'x'")):
        p = subprocess.run([sys.executable, str(script), *args], capture_output=True,
                           text=True, timeout=120)
        assert p.returncode == 2 and words in p.stderr.splitlines()[-1], p.stderr
