"""The planar example's options on a ``--model`` arm (docs/own-robot.md, "Options on an
arm"): the anti-windup in the Python arm loop and in the compiled step, and the command
line's ``--anti-windup``, ``--rms-window``, ``--log-every``, ``--fault-nan-at``,
``--boundary-layer``; what stays refused says why."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.references import parse_reference

FIELDS = ("x", "tau", "c_hat", "V", "W", "a", "beta", "saturated")


def _circle(share: float, **kw: Any) -> ArmSettings:
    """arm7 on an 8 cm circle at 2 Hz: at a 0.225 share the command asks beyond the limit on
    about 5% of the samples (from 0.63 s on)."""
    return ArmSettings(duration=1.0, torque_share=share,
                       reference=parse_reference("circle:0.08,2"), **kw)


def _same(a: Any, b: Any) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in FIELDS)


def test_anti_windup_changes_nothing_on_a_run_that_never_saturates(arm7_smooth: Any) -> None:
    off = simulate_arm(arm7_smooth, _circle(0.3))
    on = simulate_arm(arm7_smooth, _circle(0.3, anti_windup=True))
    assert not off.saturated.any()
    assert _same(off, on)
    assert on.meta["anti_windup"] is True and off.meta["anti_windup"] is False


def test_anti_windup_holds_chat_exactly_on_the_saturated_samples(arm7_smooth: Any) -> None:
    off = simulate_arm(arm7_smooth, _circle(0.225))
    on = simulate_arm(arm7_smooth, _circle(0.225, anti_windup=True))
    assert on.status == "completed" and on.saturated.sum() >= 20
    ch = on.c_hat.reshape(on.t.size, -1)
    moved = np.any(ch[1:] != ch[:-1], axis=1)  # Chat of sample i + 1 against sample i
    sat = on.saturated[:-1]
    assert not moved[sat].any()  # held on every clipped sample
    assert moved[1:][~sat[1:]].all()  # and adapting on every other one (at t = 0 the
    # path starts on the reference: X = 0, w = 0, Chat' = 0)
    # up to the first clipped sample the two runs are one; Chat differs right after it
    i0 = int(np.argmax(off.saturated))
    assert off.saturated[i0] and on.saturated[i0]
    for f in FIELDS:
        assert np.array_equal(getattr(off, f)[: i0 + 1], getattr(on, f)[: i0 + 1]), f
    assert not np.array_equal(off.c_hat[i0 + 1], on.c_hat[i0 + 1])
    assert np.array_equal(on.c_hat[i0 + 1], on.c_hat[i0])


def test_the_compiled_step_takes_the_anti_windup(arm7_smooth: Any) -> None:
    """The same decisions as the Python loop on every sample, the rows to the compiled
    step's tolerance (tests/test_arm_compiled.py)."""
    from tests.test_arm_compiled import assert_same_run

    s = _circle(0.225, anti_windup=True)
    py = simulate_arm(arm7_smooth, s)
    cc = simulate_arm(arm7_smooth, s, compiled="wait")
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    assert py.saturated.sum() >= 20
    assert_same_run(py, cc)
    ch = cc.c_hat.reshape(cc.t.size, -1)
    assert not np.any(ch[1:] != ch[:-1], axis=1)[cc.saturated[:-1]].any()
    off = simulate_arm(arm7_smooth, _circle(0.225), compiled="wait")
    assert float(np.max(np.abs(off.c_hat - cc.c_hat))) > 1e-6  # the kernel's flag acts


# --- the command line ------------------------------------------------------------------

ARM = ["--model", str(ARM7_XML), "--ee", "ee", "--no-record"]
CIRCLE = [*ARM, "--duration", "1", "--no-friction", "--reference", "circle:0.08,2"]


def _cli(argv: list[str], capsys: Any) -> tuple[int, str, str]:
    from clfadapt.run.cli import main

    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _npz(argv: list[str], path: Path, capsys: Any) -> tuple[Any, str]:
    code, out, err = _cli([*argv, "--npz", str(path)], capsys)
    assert code == 0, err
    return np.load(path), out


def test_cli_anti_windup_acts_with_a_torque_limit(tmp_path: Path, capsys: Any) -> None:
    """As on the planar manipulator: on (the default) with --torque-limit, off without it
    (every earlier arm run) and with --anti-windup off."""
    on, text = _npz([*CIRCLE, "--torque-limit", "0.225"], tmp_path / "on.npz", capsys)
    off, _ = _npz([*CIRCLE, "--torque-limit", "0.225", "--anti-windup", "off"],
                  tmp_path / "off.npz", capsys)
    plain, ptext = _npz(CIRCLE, tmp_path / "plain.npz", capsys)  # the actuators' own range
    assert "Chat held there (anti-windup)" in text
    assert "anti-windup" not in ptext  # without --torque-limit: off, as before
    sat = np.abs(on["u"]).max(axis=1) >= 0.225 * (1 - 1e-12)
    assert sat.sum() >= 20
    ch = on["c_hat"].reshape(len(on["t"]), -1)
    assert not np.any(ch[1:] != ch[:-1], axis=1)[sat[:-1]].any()
    assert np.max(np.abs(on["c_hat"] - off["c_hat"])) > 1e-6
    ref = simulate_arm(_smooth(), _circle(0.225))  # the off run is the earlier one
    np.testing.assert_allclose(off["c_hat"], ref.c_hat, rtol=0, atol=1e-9 * np.abs(
        ref.c_hat).max())
    assert np.abs(plain["u"]).max() < 1.0  # no clipping at the full range: nothing held


def _smooth() -> Any:
    r = from_mjcf(ARM7_XML, ee="ee")
    r.model.dof_frictionloss[:] = 0.0
    return r


def test_cli_rms_window_and_log_every(tmp_path: Path, capsys: Any) -> None:
    full, _ = _npz(CIRCLE, tmp_path / "full.npz", capsys)
    cut, text = _npz([*CIRCLE, "--rms-window", "0.3,0.6", "--log-every", "7"],
                     tmp_path / "cut.npz", capsys)
    t = full["t"]
    keep = np.unique(np.append(np.arange(0, t.size, 7), t.size - 1))
    assert np.array_equal(cut["t"], t[keep]) and cut["t"][-1] == t[-1]
    for k in ("x", "u", "c_hat", "W", "ee", "qpos", "force"):
        assert np.array_equal(cut[k], full[k][keep]), k
    e = np.linalg.norm(full["x"][:, :3], axis=1)
    win = (t >= 0.3) & (t <= 0.6)
    rms = 1e3 * float(np.sqrt(np.mean(e[win] ** 2)))  # over every sample, not the kept ones
    assert f"| RMS ‖X1‖, 0.3-0.6 s | {rms:.4g} mm |" in text
    assert f"| max ‖X1‖, 0.3-0.6 s | {1e3 * float(e[win].max()):.4g} mm |" in text


def test_cli_fault_nan_at_stops_cleanly_with_its_time(tmp_path: Path, capsys: Any) -> None:
    rrd, npz = tmp_path / "n.rrd", tmp_path / "n.npz"
    argv = ["--model", str(ARM7_XML), "--ee", "ee", "--duration", "1",
            "--fault-nan-at", "0.3", "--out", str(rrd), "--npz", str(npz)]
    code, _, err = _cli(argv, capsys)
    assert code == 1 and rrd.exists()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "bad state" in lines[0] and "t = 0.3000 s" in lines[0], err
    z = np.load(npz)
    assert z["t"][-1] == pytest.approx(0.3) and np.all(np.isfinite(z["x"]))
    ref = simulate_arm(from_mjcf(ARM7_XML, ee="ee"),  # the CLI's default at a point
                       ArmSettings(duration=1.0, boundary_layer="rest"))
    n = z["t"].size
    np.testing.assert_allclose(z["x"], ref.x[:n], rtol=0, atol=1e-12)  # the run until then


def test_a_nan_fault_at_the_first_sample_stops_there(capsys: Any) -> None:
    res = simulate_arm(from_mjcf(ARM7_XML, ee="ee"), ArmSettings(duration=0.1,
                                                                 fault_nan_at=0.0))
    assert res.status == "diverged" and "t = 0.0000 s" in res.message and res.t.size == 1


REFUSED = [
    (["--deadzone", "1e-4"], "--adapt-guard deadzone"),
    (["--detect-identify", "off"], "no C to identify"),
    (["--composite", "0.01"], "it needs --estimator kalman"),
    (["--composite", "--encoder", "65536", "--estimator", "kalman"], "give a moving --reference"),
    (["--no-compensation"], "no nominal friction model"),
    (["--rms-window", "0.5"], "malformed --rms-window"),
    (["--rms-window", "0.5,0.2"], "0 <= T0 < T1"),
    (["--rms-window", "3,4"], "after the run's end"),
    (["--fault-nan-at", "inf"], "finite time"),
    (["--boundary-layer", "0"], "positive width"),
]


@pytest.mark.parametrize(("extra", "needle"), REFUSED, ids=[r[1][:20] for r in REFUSED])
def test_what_stays_refused_says_why(extra: list[str], needle: str, tmp_path: Path,
                                     capsys: Any) -> None:
    out_path = tmp_path / "never.rrd"
    code, _, err = _cli(["--model", str(ARM7_XML), "--ee", "ee", "--duration", "1", *extra,
                         "--out", str(out_path)], capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert not out_path.exists()


def test_boundary_layer_ends_the_chatter_at_rest_on_arm7() -> None:
    """arm7 with its dry friction, regulation, 4 s: the exact cover's switching command
    (measured: mean |u(t + dt) - u(t)| 0.074 per step over the second half) is gone with a
    0.1 mm layer (3.4e-6), at the price of a larger rest error (0.046 -> 0.070 mm); the
    compiled step takes the layer (tests/test_arm_compiled_peers.py compares it with the
    Python loop)."""
    robot = from_mjcf(ARM7_XML, ee="ee")

    def chatter(res: Any) -> float:
        late = res.t >= 2.0
        return float(np.abs(np.diff(res.tau[late], axis=0)).sum(axis=1).mean())

    exact = simulate_arm(robot, ArmSettings(duration=4.0))
    layer = simulate_arm(robot, ArmSettings(duration=4.0, boundary_layer=1e-4),
                         compiled="wait")
    assert layer.meta["loop"] == "compiled"
    assert exact.status == layer.status == "completed"
    assert chatter(layer) < 1e-3 * chatter(exact)
    e = np.linalg.norm(layer.x[-1, :3])
    assert e < 2e-4  # within about the layer's width
    import mujoco

    if mujoco.__version__ == "4.1.0":  # measured there; the exact cover's rest error is where
        # a stick-slip left it (mujoco 4.0.1: 0.074 mm, above the layer's 0.070)
        assert np.linalg.norm(exact.x[-1, :3]) < e
    assert int((np.diff(layer.W) > 0).sum()) < int((np.diff(exact.W) > 0).sum())


def test_a_nan_fault_under_rk4_stops_in_the_same_step() -> None:
    """gymnasium's reacher (RK4: one mj_step, which checks and resets in the same call): the
    run stops at the sample whose step took the NaN, with its time."""
    gym = pytest.importorskip("gymnasium")
    xml = Path(gym.__file__).parent / "envs" / "mujoco" / "assets" / "reacher.xml"
    robot = from_mjcf(xml, ee="fingertip", axes="xy", q0=np.array([0.3, 1.5]))
    res = simulate_arm(robot, ArmSettings(duration=0.5, fault_nan_at=0.2))
    assert res.status == "diverged", res.message
    assert "bad state" in res.message and "t = 0.2000 s" in res.message
    assert res.t[-1] == pytest.approx(0.2) and np.all(np.isfinite(res.x))


def _spawned_run(tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch,
                 viewer: bool) -> tuple[Path, list[Any], list[str]]:
    """An arm run with --spawn and the viewer faked: ``rr.spawn`` records its call, and the
    sinks are recorded and the file sink alone kept (no viewer listens here)."""
    import rerun as rr

    from clfadapt.io import recording

    calls: list[Any] = []
    sinks: list[str] = []

    def spawn(**kw: Any) -> None:
        calls.append(kw)
        if not viewer:
            raise RuntimeError("no display")

    real = rr.RecordingStream.set_sinks

    def set_sinks(self: Any, *s: Any) -> None:
        sinks.extend(type(x).__name__ for x in s)
        real(self, *[x for x in s if isinstance(x, rr.FileSink)])

    monkeypatch.setattr(recording.rr, "spawn", spawn)
    monkeypatch.setattr(recording, "_port_open", lambda port, timeout_s=1.0: viewer)
    monkeypatch.setattr(rr.RecordingStream, "set_sinks", set_sinks)
    out = tmp_path / "arm.rrd"
    code, _, err = _cli(["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.2",
                         "--spawn", "--out", str(out)], capsys)
    assert code == 0, err
    return out, calls, sinks


def test_spawn_sends_the_arms_recording_to_a_viewer_and_the_file(
        tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """--spawn on an arm (refused before): the whole recording goes to a spawned viewer and to
    the file, and the file holds what a run without --spawn writes."""
    from clfadapt.io.recording import read_recording

    out, calls, sinks = _spawned_run(tmp_path, capsys, monkeypatch, viewer=True)
    assert len(calls) == 1 and calls[0]["connect"] is False
    assert sinks == ["FileSink", "GrpcSink"]
    plain = tmp_path / "plain.rrd"
    code, _, err = _cli(["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.2",
                         "--out", str(plain)], capsys)
    assert code == 0, err
    a, b = read_recording(out), read_recording(plain)
    assert a.keys() == b.keys() and "error/norm" in a
    for k in a:
        np.testing.assert_array_equal(a[k][1], b[k][1])


def test_spawn_without_a_viewer_warns_and_writes_the_file(
        tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from clfadapt.io.recording import read_recording

    with pytest.warns(RuntimeWarning, match="could not spawn a Rerun viewer"):
        out, calls, sinks = _spawned_run(tmp_path, capsys, monkeypatch, viewer=False)
    assert len(calls) == 1 and sinks == []
    assert read_recording(out)["error/norm"][1].size > 0
