"""Motor faults, their detection and torque limits on the manipulator (issue 10, part A)."""

from __future__ import annotations

import math
import runpy
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.io.fault_summary import fault_figures
from clfadapt.io.summary import summary
from clfadapt.paper.constants import PAPER_N
from clfadapt.paper.deltas import ConstantDelta, SinusoidDelta
from clfadapt.run.bounded_region import estimate_region
from clfadapt.run.scenarios import Scenario, prepare_view, run
from clfadapt.sim.faults import FaultKind, MotorStage, parse_fault, parse_faults

ROOT = Path(__file__).resolve().parents[1]


def _x1(res: Any) -> np.ndarray:
    return np.linalg.norm(res.x[:, :2], axis=1)


def _fault_run(case: str, k: int, mode: str, duration: float = 30.0, **kw: Any) -> Any:
    return run(Scenario(case=case, plant="manipulator", duration=duration,
                        faults=(f"motor{k}:off@2",), fault_mode=mode, **kw))


# -- the specs -----------------------------------------------------------------------------
def test_specs_parse() -> None:
    assert parse_fault("motor2:off@1.5") == parse_fault(" motor2:off@1.5 ")
    f = parse_fault("motor3:gain=0.25@4")
    assert (f.motor, f.kind, f.t, f.gain, f.index) == (3, FaultKind.GAIN, 4.0, 0.25, 2)
    assert parse_fault("motor1:stuck@0").kind is FaultKind.STUCK
    assert [f.motor for f in parse_faults(["motor3:off@2", "motor1:off@1"])] == [1, 3]
    assert parse_fault("motor1:gain=0.5@2").spec() == "motor1:gain=0.5@2"


@pytest.mark.parametrize(
    ("specs", "match"),
    [
        (["motor4:off@2"], "no motor 4"),
        (["motor0:off@2"], "no motor 0"),
        (["motor1:off@-1"], r"time must be >= 0"),
        (["motor1:off@inf"], r"time must be >= 0"),
        (["motor1:gain=2@1"], r"gain must be in \[0, 1\], got 2"),
        (["motor1:gain=-0.1@1"], r"gain must be in \[0, 1\], got -0.1"),
        (["motor1:gain=x@1"], "malformed gain"),
        (["motor1:off"], "malformed fault"),
        (["motor1:of@2"], "malformed fault"),
        (["m1:off@2"], "malformed fault"),
        (["motor1:off@x"], "malformed time"),
        (["motor1:off@1", "motor1:stuck@2"], "two faults"),
    ],
)
def test_bad_specs_are_rejected(specs: list[str], match: str) -> None:
    with pytest.raises(ConfigurationError, match=match):
        parse_faults(specs, 3)


def _main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    mod = runpy.run_path(str(ROOT / "sims" / "paper.py"), run_name="paper_cli")
    try:
        rc = mod["main"](argv)
    except SystemExit as exc:  # argparse's own errors
        rc = int(exc.code)
    return rc, capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--fault", "motor4:off@2"], "no motor 4"),
        (["--fault", "motor1:off@-2"], "time must be >= 0"),
        (["--fault", "motor1:gain=2@1"], "gain must be in [0, 1]"),
        (["--fault", "motor1:gain=-0.1@1"], "gain must be in [0, 1]"),
        (["--fault", "motor1:broken@1"], "malformed fault"),
        (["--fault", "motor1:off@2", "--fault-mode", "psychic"], "unknown fault mode"),
        (["--torque-limit", "0"], "torque limit must be positive"),
        (["--torque-limit=-0.5"], "torque limit must be positive"),
        (["--law", "prop1-bounded"], "needs --torque-limit"),
        (["--fault-mode", "known"], "needs at least one --fault"),
        (["--fault", "motor1:off@2", "--fault", "motor2:off@2", "--fault-mode", "detect"],
         "two healthy ones"),
    ],
)
def test_cli_rejects_bad_specs_with_one_line_and_exit_2(
    args: list[str], match: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    rc, err = _main(["--plant", "manipulator", "--duration", "0.01", *args], capsys)
    assert rc == 2
    assert err.startswith("paper.py: error: ") and err.count("\n") == 1
    assert match in err
    assert not any(tmp_path.iterdir())  # nothing written


def test_faults_need_an_engine_plant() -> None:
    with pytest.raises(ConfigurationError, match="need an engine plant"):
        Scenario(plant="ode", faults=("motor1:off@1",)).validate()


# -- the motors stage ----------------------------------------------------------------------
def test_stage_delivers_off_stuck_and_gain() -> None:
    st = MotorStage(3, parse_faults(["motor1:off@0.002", "motor2:stuck@0.002",
                                     "motor3:gain=0.5@0.003"]), limit=0.8)
    out = [st.deliver(i * 1e-3, [0.1 * (i + 1), -0.2 * (i + 1), 1.0 + i]) for i in range(5)]
    assert out[0] == [0.1, -0.2, 0.8]  # the limit clamps motor 3
    assert out[1] == [0.2, -0.4, 0.8]
    assert out[2] == [0.0, -0.4, 0.8]  # t = 2 ms: motor 1 off, motor 2 holds its last torque
    assert out[3] == [0.0, -0.4, 0.8] and out[4] == [0.0, -0.4, 0.8]  # 0.5 * 4, 0.5 * 5, clamped
    np.testing.assert_allclose(st.commanded()[:, 2], [1.0, 2.0, 3.0, 4.0, 5.0])


def test_run_logs_delivered_and_commanded_tau_and_health(tmp_path: Path) -> None:
    res = run(Scenario(case="C1", plant="manipulator", duration=0.5,
                       faults=("motor2:off@0.2", "motor3:gain=0.5@0.3")))
    t = res.t
    cmd = res.extras["tau_cmd"]
    assert cmd.shape == res.tau.shape == (t.size, 3)
    np.testing.assert_array_equal(res.tau[t < 0.2], cmd[t < 0.2])
    assert np.all(res.tau[t >= 0.2, 1] == 0.0) and np.all(cmd[t >= 0.2, 1] != 0.0)
    np.testing.assert_array_equal(res.tau[t >= 0.3, 2], 0.5 * cmd[t >= 0.3, 2])
    h = res.extras["health"]
    assert h[-1].tolist() == [1.0, 0.0, 0.5] and h[0].tolist() == [1.0, 1.0, 1.0]
    res.save_npz(tmp_path / "f.npz")
    with np.load(tmp_path / "f.npz") as z:
        assert z["tau_cmd"].shape == (t.size, 3)


# -- the fault-aware controller on the manipulator ------------------------------------------
@pytest.mark.parametrize("case", ["C1", "C2"])
@pytest.mark.parametrize("k", [1, 2, 3])
def test_known_dead_motor_converges_below_a_tenth_of_a_mm(case: str, k: int) -> None:
    res = _fault_run(case, k, "known")
    assert res.completed
    assert _x1(res)[-1] < 1e-4  # [m], at 30 s
    assert np.all(res.tau[res.t >= 2.0, k - 1] == 0.0)
    assert [(e[0], e[1], e[2]) for e in res.meta["fault_events"]] == [(2.0, "told", k)]


@pytest.mark.parametrize("case", ["C1", "C2"])
@pytest.mark.parametrize("k", [1, 2, 3])
def test_detected_dead_motor_is_named_and_converges_below_half_a_mm(case: str, k: int) -> None:
    res = _fault_run(case, k, "detect")
    assert res.completed
    f = fault_figures(res)
    assert f.detected_motor == k and f.false_alarms == 0
    assert 2.0 < f.detection_time < 2.1  # the change test sees the jump at once
    assert res.meta["detections"] == [(f.detection_time, k)]
    assert _x1(res)[-1] < 5e-4  # [m], at 30 s
    assert np.all(res.extras["tau_cmd"][res.t > f.detection_time, k - 1] == 0.0)


def test_a_controller_not_told_stalls() -> None:
    """The measured failure the modes fix (motor 1 off, mode none: ~28 mm)."""
    res = _fault_run("C1", 1, "none")
    assert _x1(res)[-1] > 0.02


def _healthy_cases() -> list[tuple[str, Any, Any]]:
    cases: list[tuple[str, Any, Any]] = [(c, d, None) for c in ("C1", "C2")
                                         for d in ("0,0", "0.5,1", "sin")]
    rng = np.random.default_rng(2024)
    for _ in range(3):  # random plants as the sweep draws them
        C = rng.uniform(-20, 20, (2, 2))
        delta = (ConstantDelta(rng.uniform(-PAPER_N, PAPER_N)) if rng.uniform() < 0.5 else
                 SinusoidDelta(rng.uniform(0, PAPER_N), np.exp(rng.uniform(-2.3, 2.3, 2)),
                               rng.uniform(0, 2 * np.pi, 2)))
        th, r = rng.uniform(0, 2 * np.pi), 0.08 * math.sqrt(rng.uniform(0.01, 1))
        cases.append(("C1", delta, (C, np.array([r * math.cos(th), r * math.sin(th), 0, 0]))))
    return cases


@pytest.mark.parametrize(("case", "delta", "random"), _healthy_cases())
def test_detector_never_fires_on_healthy_runs(case: str, delta: Any, random: Any) -> None:
    """No alarm, and more: the residual stayed inside its bound at every sample."""
    kw: dict[str, Any] = {} if random is None else {"C": random[0], "x0": random[1]}
    res = run(Scenario(case=case, plant="manipulator", delta=delta, fault_mode="detect",
                       duration=20.0 if random is None else 8.0, **kw))
    assert res.completed
    assert res.meta["detections"] == []
    assert res.meta["detector_inconsistent"] == 0
    assert res.meta["detector_max_ratio"] < 1.0


def test_summary_reports_the_fault() -> None:
    res = _fault_run("C1", 1, "detect", duration=3.0)
    text = summary(res)
    rows = {ln[2:].split("  ", 1)[0]: ln[2:].split("  ", 1)[1].strip()
            for ln in text.splitlines() if "  " in ln[2:]}
    assert rows["detection time"] == "2.010 s (motor 1, 10 ms after the fault)"
    assert rows["false alarms"].startswith("0 ") and "largest |Chat|_F" in rows
    assert "peak |X1| after it" in text and "re-settle time" in text


# -- torque limits and the bounded law ---------------------------------------------------------
def test_torque_limit_is_enforced_by_mujoco() -> None:
    view = prepare_view(Scenario(plant="manipulator", torque_limit=0.05))
    m, d = view.model, view.data
    d.ctrl[:] = (1.0, -1.0, 0.01)
    mujoco.mj_step(m, d)
    np.testing.assert_allclose(d.actuator_force, (0.05, -0.05, 0.01))


def test_bounded_law_keeps_every_torque_within_the_limit_and_converges() -> None:
    B = 0.2
    sc = Scenario(case="C1", plant="manipulator", law="prop1-bounded", torque_limit=B)
    region = estimate_region(sc, n=150)
    assert region.inside  # the default start is certified ...
    sc.duration = 30.0
    res = run(sc)
    assert res.completed
    cmd = res.extras["tau_cmd"]
    assert np.max(np.abs(cmd)) <= B  # ... the law's own command stays within the limit,
    assert not np.any(res.saturated)  # never saturating (it is inside the certified set)
    assert np.max(np.diff(res.W)) < 1e-8  # W non-increasing (a smooth law: tiny hold error)
    x1 = _x1(res)
    assert x1[-1] < 0.02 * x1[0]  # and it converges: in the 2% band at 30 s (0.36 mm)
    assert x1[-1] < 0.7 * x1[20000]  # still approaching at the end
    plain = run(Scenario(case="C1", plant="manipulator", torque_limit=B, duration=1.0))
    assert np.max(np.abs(plain.extras["tau_cmd"])) > B  # prop1 alone would ask for more
    assert np.max(np.abs(plain.tau)) <= B  # (what the motors deliver is clamped)


# -- the recording -------------------------------------------------------------------------
def test_recording_has_fault_events_health_and_the_dead_chain(tmp_path: Path) -> None:
    import io

    from clfadapt.io.recording import motor_color_light, read_component, read_recording
    from clfadapt.run.runner import Outputs, run_case

    sc = Scenario(case="C1", plant="manipulator", duration=1.0, faults=("motor2:off@0.5",),
                  fault_mode="known")
    out = tmp_path / "f.rrd"
    res, rc = run_case(sc, Outputs(rrd=out), stdout=io.StringIO(), stderr=io.StringIO())
    assert rc == 0
    t_ev, texts = read_component(out, "events", "TextLog:text")
    rise = res.metrics().max_w_rise  # every run ends with Theorem 1's check
    assert [str(x[0]) for x in texts] == [
        "fault: motor2:off@0.5 (injected)", "controller told: motor 2 off",
        f"largest rise of W over the run: {rise:.3e}"
        + (" (W fell on every step)" if rise < 0 else " (W rose: see the summary for why)")]
    np.testing.assert_allclose(t_ev, [0.5, 0.5, 1.0])
    series = read_recording(out)
    t, h = series["health/motor2"]
    np.testing.assert_array_equal(h.ravel(), (t < 0.5).astype(float))
    assert np.all(series["health/motor1"][1] == 1.0)
    t_dead, strips = read_component(out, "mechanism/world/dead_chains", "LineStrips2D:strips")
    assert t_dead[0] == 0.5 and t_dead[-1] == 1.0
    np.testing.assert_allclose(strips[0][0], res.extras["chains"][500, 1])  # chain 2 at 0.5 s
    _, marks = read_component(out, "mechanism/world/dead_motors", "Points2D:positions")
    np.testing.assert_allclose(marks[0][0], res.extras["chains"][0, 1, 0])  # its base A_2
    # motor j's health in the colour of tau_j and chain j; believed merged into one entry
    import rerun as rr

    static, static_w = {}, {}
    for chunk in rr.chunk.RrdReader(out).stream().collect().stream():
        b = chunk.to_record_batch()
        if chunk.is_static and "SeriesLines:widths" in b.schema.names:
            static_w[chunk.entity_path.lstrip("/")] = b.column("SeriesLines:widths").to_pylist(
            )[-1][0]
        if chunk.is_static:
            for comp in ("SeriesLines:colors", "SeriesLines:names", "LineStrips2D:colors",
                         "SeriesPoints:colors", "SeriesPoints:names"):
                if comp in b.schema.names:
                    static[(chunk.entity_path.lstrip("/"), comp)] = b.column(comp).to_pylist()[-1]
    chains = static[("mechanism/world/chains", "LineStrips2D:colors")]
    for j in (1, 2, 3):
        color = static[(f"health/motor{j}", "SeriesLines:colors")]
        assert color == static[(f"tau/tau{j}", "SeriesLines:colors")] == [chains[j - 1]]
        # believed: markers over the true line (never hidden under it), the same name, a
        # lighter colour of the motor's (seen on its own line)
        light = [motor_color_light(j - 1)]
        assert static[(f"health/believed/motor{j}", "SeriesPoints:colors")] == [
            rr.components.ColorBatch(light).as_arrow_array().to_pylist()[0]]
        assert static[(f"health/believed/motor{j}", "SeriesPoints:names")] == [f"motor {j}"]
        assert (f"health/believed/motor{j}", "SeriesLines:colors") not in static
    # the true lines nest: motor 1 widest, so equal health shows every motor's colour
    widths = [static_w[f"health/motor{j}"] for j in (1, 2, 3)]
    assert widths[0] > widths[1] > widths[2]
    # the believed health at its markers is what the run believed, and it has its change
    tb, hb = series["health/believed/motor2"]
    bel = res.extras["health_believed"][:, 1]
    np.testing.assert_array_equal(hb.ravel(), bel[np.searchsorted(res.t, tb)])
    assert 0 < tb.size < res.t.size / 10 and {0.0, 1.0} <= set(hb.ravel().tolist())


@pytest.mark.parametrize("mode", ["known", "detect"])
def test_fault_aware_kernel_and_call_paths_give_the_same_bits(mode: str) -> None:
    """The loop through the float kernel and through __call__ (a wrapper without law_floats)."""
    from clfadapt.run.scenarios import friction_model, run_engine

    sc = Scenario(case="C2", plant="manipulator", duration=1.0, delta="sin",
                  faults=("motor3:off@0.4",), fault_mode=mode)
    fast = run(sc)
    view = prepare_view(sc)
    ctrl = sc.controller(friction=friction_model(sc, view))
    slow = run_engine(sc, view=view, controller=lambda st, c: ctrl(st, c),
                      W_fn=lambda V, c: ctrl.W(V, c, sc.c_true()))
    for name in ("x", "tau", "c_hat", "V", "W", "a", "beta"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    assert fast.meta["fault_events"] == [tuple(e) for e in ctrl.events]
