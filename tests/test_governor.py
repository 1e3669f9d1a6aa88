"""The governor (``--governor``, issue 24 "paths the robot cannot follow"): the same path,
slowed while the command is clipped, caught up after.

References: the chain rule checked by finite differences of the governed path itself; the
given path's own samples (the geometric path is unchanged); a run that never clips against
the ungoverned run, bit for bit; the issue's case against its measured failure without the
governor (27.5 mm RMS, 48 mm off the path at 20 s)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.run.scenarios import Scenario, parse_case, run
from clfadapt.sim import governor as G
from clfadapt.sim.governor import TimeScaled
from clfadapt.sim.references import parse_reference

ROOT = Path(__file__).resolve().parents[1]
DT = 1e-3


def _drive(base, flags, dt=DT):
    """The governed path's rows (n, 6) for a clip flag per sample."""
    flags = list(flags)
    state = {"i": 0}

    def clipped() -> bool:  # the flag of the previous sample's command
        j = state["i"] - 1
        return 0 <= j < len(flags) and flags[j]

    g = TimeScaled(base, clipped, dt)
    rows = []
    for i in range(len(flags)):
        state["i"] = i
        rows.append(g.full(i * dt))
    return g, np.array(rows)


@pytest.mark.parametrize("spec", ["circle:0.03,0.5", "lissajous:0.02,0.02,0.5,1",
                                  "minjerk:0.02,-0.01,2"])
def test_the_governed_path_is_the_given_path_with_consistent_derivatives(spec: str) -> None:
    """Clipped for 1.5 s then free: every position lies on the given path at the path time s,
    the velocity and acceleration are the finite differences of the positions and
    velocities (the chain rule, checked independently), s never passes t, and the lag is
    caught up again."""
    base = parse_reference(spec)
    n = 12000
    flags = [0.5 <= i * DT < 2.0 for i in range(n)]
    g, rows = _drive(base, flags)
    s, r = np.asarray(g.history).T
    t = np.arange(n) * DT
    assert np.all(s <= t + 1e-15) and np.all(np.diff(s) >= 0)
    assert np.allclose(rows[:, :2], base.sample(s)[:, :2], atol=1e-15, rtol=0)
    def integral(rate: np.ndarray) -> np.ndarray:  # the trapezoid rule from 0 (a jump in
        return np.vstack([np.zeros((1, 2)),  # the rate's derivative is no impulse)
                          np.cumsum(0.5 * DT * (rate[1:] + rate[:-1]), axis=0)])

    pos, vel, acc = rows[:, :2], rows[:, 2:4], rows[:, 4:6]
    assert np.abs(pos - pos[0] - integral(vel)).max() < 1e-3 * np.abs(pos).max()
    assert np.abs(vel - vel[0] - integral(acc)).max() < 1e-2 * np.abs(vel).max()
    assert r.min() < 0.7  # it slowed while clipped ...
    lag = t - s
    assert lag.max() > 0.2
    assert lag[-1] < 1e-3  # ... and caught up once free
    assert len(g.events) == 2
    assert g.events[0][3].startswith("time scaling: the path slowed")
    assert 0.5 < g.events[0][0] < 0.6  # 10 ms behind soon after the clipping starts
    assert "back on the given timing" in g.events[1][3] and g.events[1][0] > 2.0


def test_never_clipped_is_the_given_path_bit_for_bit() -> None:
    base = parse_reference("circle:0.03,0.5")
    g, rows = _drive(base, [False] * 3000)
    assert np.array_equal(rows, np.array([base.full(i * DT) for i in range(3000)]))
    assert g.events == [] and g.summary()["slowed"] is False


def test_always_clipped_slows_at_the_gain_to_the_slowest_rate() -> None:
    """With every command clipped the share c -> 1 (an exponential mean, tau_c) and the rate
    falls at GOV_GAIN (GOV_C_TARGET - c) until GOV_R_MIN: integrated here by hand."""
    base = parse_reference("circle:0.03,0.5")
    g, _ = _drive(base, [True] * 2000)
    c, r = 0.0, 1.0
    for _ in range(1999):
        c += DT / G.GOV_TAU_C * (1.0 - c)
        r = max(G.GOV_R_MIN, min(1.0, r + DT * G.GOV_GAIN * (G.GOV_C_TARGET - c)))
    assert g.r == pytest.approx(r, abs=1e-12)
    assert g.r == G.GOV_R_MIN


ISSUE = {"case": "C2", "reference": "circle:0.03,0.5", "x0": np.zeros(4),
         "faults": ("motor2:off@5",), "fault_mode": "detect", "duration": 20.0,
         "rms_window": (6.0, 20.0), "encoder": 65536, "estimator": "kalman",
         "model_error": 20.0, "seed": 3, "payload": (0.5, 3.0), "torque_limit": 0.5,
         "adapt_guard": "projection"}


def test_the_issue_case_stays_within_2_mm_of_the_path_it_is_given() -> None:
    """C2 on the circle, motor 2 off at 5 s, 0.5 N m: within 2 mm of the governed reference
    over 6-20 s (without the governor 27.5 mm RMS), on the same geometric path, and the
    summary and the events say so."""
    from clfadapt.io.summary import summary

    res = run(Scenario(plant="manipulator", governor=True, **ISSUE), compiled=True)
    assert res.status == "completed"
    x1 = np.linalg.norm(res.x[:, :2], axis=1)
    w = res.t >= 6.0
    assert x1[w].max() < 2e-3
    base = parse_reference(ISSUE["reference"])
    ref = res.extras["x_ref"]
    on_path = np.hypot(ref[:, 0] + 0.03, ref[:, 1])  # the circle's centre is (-R, 0)
    assert np.abs(on_path - 0.03).max() < 1e-12
    assert not np.allclose(ref[-1], base.full(res.t[-1])[:4])  # it is behind, not there
    g = res.meta["governor"]
    assert g["slowed"] and g["lag_end_s"] > 1.0 and G.GOV_R_MIN <= g["r_min"] < 0.8
    text = summary(res)
    row = next(ln for ln in text.splitlines() if ln.strip().startswith("time scaling"))
    assert "the path slowed while clipped" in row and "behind the given timing" in row
    loop = next(ln for ln in text.splitlines() if ln.strip().startswith("loop"))
    assert "governed reference" not in loop  # the compiled step takes the governor now
    assert any(e[1] == "governor" for e in res.meta["fault_events"])
    assert np.linalg.norm(res.c_hat, axis=(1, 2)).max() < 0.5 * 50  # far from the bound


def test_a_run_that_never_clips_is_the_ungoverned_run_bit_for_bit() -> None:
    kw = dict(plant="manipulator", case="C1", reference="circle:0.03,0.5", duration=3.0,
              x0=np.zeros(4), torque_limit=5.0)
    a = run(Scenario(governor=True, **kw))
    b = run(Scenario(governor=False, **kw))
    assert np.array_equal(a.x, b.x) and np.array_equal(a.c_hat, b.c_hat)
    assert np.array_equal(a.extras["x_ref"], b.extras["x_ref"])
    assert a.meta["governor"]["slowed"] is False


@pytest.mark.parametrize(("kw", "match"), [
    ({"plant": "manipulator", "torque_limit": 0.5}, "needs --reference"),
    ({"plant": "manipulator", "reference": "circle:0.03,0.5"}, "needs --torque-limit"),
    ({"plant": "ode", "reference": "circle:0.5,0.5", "torque_limit": 5.0},
     "needs an engine plant"),
])
def test_each_refusal_names_its_reason(kw: dict, match: str) -> None:
    with pytest.raises(ConfigurationError, match=match):
        Scenario(governor=True, **kw).validate()


@pytest.mark.parametrize("argv", [
    ["--plant", "manipulator", "--governor", "--torque-limit", "0.5"],
    ["--model", "models/arm7/scene.xml", "--ee", "ee", "--governor"],
])
def test_the_command_line_refuses_with_one_line_and_exit_2(argv: list[str],
                                                            tmp_path: Path) -> None:
    p = subprocess.run([sys.executable, str(ROOT / "sims" / "paper.py"), *argv,
                        "--duration", "0.1", "--no-record"], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.strip().count("\n") == 0 and "--governor" in p.stderr, p.stderr


def test_the_governor_needs_a_positive_dt() -> None:
    with pytest.raises(ConfigurationError, match="positive dt"):
        TimeScaled(parse_reference("circle:0.03,0.5"), lambda: False, 0.0)


def test_on_an_arm_the_governor_clips_less_and_tracks_no_worse() -> None:
    """arm7 on a fast 8 cm circle at 22.5% of each actuator's range (the shoulder needs 23.4%
    at its peak): the governed run clips on fewer samples and tracks at least as well; the
    compiled arm step takes it (tests/test_arm_compiled_breadth.py compares the two)."""
    from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
    from clfadapt.sim.arm_compiled import unsupported
    from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
    from clfadapt.sim.references_3d import parse_reference_nd

    robot = from_mjcf(ARM7_XML, ee="ee")
    ref = parse_reference_nd("circle:0.08,2", robot.m)
    out = {}
    for gov in (False, True):
        s = ArmSettings(duration=4.0, reference=ref, torque_share=0.225, governor=gov)
        out[gov] = simulate_arm(robot, s, compiled=False)
        if gov:
            assert unsupported(robot, s) is None
    off, on = out[False], out[True]
    assert on.status == off.status == "completed"
    assert np.mean(on.saturated) < 0.5 * np.mean(off.saturated)
    rms = {g: float(np.sqrt(np.mean(np.sum(r.x[r.t >= 2.0, :3] ** 2, axis=1))))
           for g, r in out.items()}
    assert rms[True] <= rms[False]
    g = on.meta["governor"]
    assert g["slowed"] and 0.0 < g["lag_end_s"] < 1.0
    assert any(kind == "governor" for _, kind, _ in on.meta["events"])
    assert off.meta["governor"] is None


def test_on_an_arm_the_refusals_name_what_is_missing() -> None:
    from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
    from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
    from clfadapt.sim.references_3d import parse_reference_nd

    robot = from_mjcf(ARM7_XML, ee="ee")
    with pytest.raises(ConfigurationError, match="needs --reference"):
        simulate_arm(robot, ArmSettings(duration=0.1, governor=True), compiled=False)
    ref = parse_reference_nd("circle:0.03,0.5", robot.m)
    with pytest.raises(ConfigurationError, match="nothing clips"):
        simulate_arm(robot, ArmSettings(duration=0.1, reference=ref, governor=True,
                                        torque_limit=False), compiled=False)


def test_governed_and_composite_the_issue_case_meets_both_targets() -> None:
    """Issue 24's targets for the path the torque cannot follow: within 2 mm of the path it
    is given, and Chat within 20% of |C|_F: the governor keeps the command mostly unclipped,
    and the composite adaptation lets Chat learn through the estimator (with the governor
    alone Chat stays 90% off; measured 0.35 mm and 5.9% here)."""
    res = run(Scenario(plant="manipulator", governor=True, composite="auto", **ISSUE))
    assert res.status == "completed"
    x1 = np.linalg.norm(res.x[:, :2], axis=1)
    assert x1[res.t >= 6.0].max() < 2e-3
    C = parse_case("C2")
    assert np.linalg.norm(res.c_hat[-1] - C) < 0.2 * np.linalg.norm(C)
