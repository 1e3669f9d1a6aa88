"""``sims/paper.py --model PATH --ee NAME``: a run, its outputs, and one line and exit 2 for
every refusal (before anything is written)."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clfadapt.robots.mjcf import ARM7_XML
from clfadapt.run.arm_cli import arm_recording_name
from clfadapt.run.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_a_run_prints_its_summary_and_writes_its_outputs(tmp_path: Path, capsys) -> None:
    rrd, npz = tmp_path / "a.rrd", tmp_path / "a.npz"
    code, out, err = _run(["--model", str(ARM7_XML), "--ee", "ee", "--duration", "1",
                           "--out", str(rrd), "--npz", str(npz)], capsys)
    assert code == 0, err
    assert "2% settling time" in out and "motor7" in out and "home" in out
    assert rrd.stat().st_size > 10_000 and not Path(str(rrd) + ".partial").exists()
    z = np.load(npz)
    assert z["x"].shape == (501, 6) and z["u"].shape == (501, 7)
    assert np.linalg.norm(z["x"][-1, :3]) < np.linalg.norm(z["x"][0, :3])
    viewer = shutil.which("rerun") or str(Path(sys.executable).parent / "rerun")
    if os.path.exists(viewer):
        r = subprocess.run([viewer, "rrd", "verify", str(rrd)], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 0, r.stderr


def test_target_offset_q0_and_axes(tmp_path: Path, capsys) -> None:
    npz = tmp_path / "b.npz"
    q0 = "0,0.4,0,-1.5,0,1.3,0.785"
    code, _, err = _run(["--model", str(ARM7_XML), "--ee", "ee", "--axes", "xy",
                           "--q0", q0, "--target-offset", "0.02,0.01", "--duration", "0.5",
                           "--no-record", "--npz", str(npz)], capsys)
    assert code == 0, err
    z = np.load(npz)
    np.testing.assert_allclose(z["x"][0, :2], [-0.02, -0.01], atol=1e-12)
    np.testing.assert_allclose(z["qpos"][0], [float(v) for v in q0.split(",")])


def test_a_runaway_exits_1_and_keeps_its_recording(tmp_path: Path, capsys) -> None:
    rrd = tmp_path / "c.rrd"
    code, _, err = _run(["--model", str(ARM7_XML), "--ee", "ee", "--duration", "3",
                           "--fault", "motor4:off@0.2", "--fault-mode", "known",
                           "--out", str(rrd)], capsys)
    assert code == 1
    assert "runaway" in err and "t = " in err
    assert rrd.exists()


def test_the_default_name_follows_the_model_content(tmp_path: Path) -> None:
    """An edited --model file gets a new default recording name (not the path's hash)."""
    p = tmp_path / "arm.xml"
    text = (ARM7_XML.parent / "arm7.xml").read_text()
    p.write_text(text)
    from clfadapt.robots.mjcf import from_mjcf

    args = build_parser().parse_args(["--model", str(p), "--ee", "ee"])
    a = arm_recording_name(args, from_mjcf(p, ee="ee"), "C1", False)
    p.write_text(text.replace('damping="1.0"', 'damping="1.1"'))
    b = arm_recording_name(args, from_mjcf(p, ee="ee"), "C1", False)
    assert a != b and a.parent == Path("runs") and len(a.name) < 60
    args2 = build_parser().parse_args(["--model", str(p), "--ee", "ee", "--case", "C1",
                                       "--reference", "circle:0.02,0.5"])
    assert arm_recording_name(args2, from_mjcf(p, ee="ee"), "C1", False) != b


BAD = [
    (["--ee", "ee"], "give --model PATH"),
    (["--model", "nope.xml", "--ee", "ee"], "MJCF file not found"),
    (["--model", str(ARM7_XML), "--ee", "hand"], "no site or body named 'hand'"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--estimator", "kalman", "--noise", "0,0"],
     "nothing to filter"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--estimator", "kalman"], "nothing to filter"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--fault-mode", "guess"], "none, known or"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--peer", "pd"],
     "depends on the null-space configuration"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--plant", "manipulator"], "--plant does not"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--q0", "0,1"], "needs 7 finite joint"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--torque-limit", "2"], "share of each"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--duration", "-1"], "--duration must be"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--dt", "0"], "--dt must be positive"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--fault", "motor9:off@1"], "no motor 9"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--reference", "circle:5"], "reference"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--target-offset", "1,2,3,4"], "expected 2 or 3"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--case", "C7"], "unknown case"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--q0", "0,0,0,-0.08,0,0,0"], "singular"),
    (["--model", str(ARM7_XML), "--ee", "ee", "--q0", "0,0.3,0,-3.0718,0,1.25,0.785"],
     "presses the limit"),
]


@pytest.mark.parametrize(("argv", "needle"), BAD, ids=[b[1][:24] for b in BAD])
def test_refusals_are_one_line_and_exit_2(argv: list[str], needle: str, tmp_path: Path,
                                          capsys) -> None:
    out_path = tmp_path / "never.rrd"
    code, _out, err = _run([*argv, "--out", str(out_path)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert "Traceback" not in err and not out_path.exists()


def test_refused_model_features_exit_2(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='b'><freejoint/><geom size='0.1'/>"
                   "<site name='s'/></body></worldbody></mujoco>")
    code, out, err = _run(["--model", str(bad), "--ee", "s", "--no-record"], capsys)
    assert code == 2 and "free joint" in err and len(err.strip().splitlines()) == 1
    assert out == ""  # refused before anything is printed
    bad.write_text("<mujoco><worldbody><body")
    code, out, err = _run(["--model", str(bad), "--ee", "s", "--no-record"], capsys)
    assert out == ""
    assert code == 2 and "cannot load MJCF" in err and len(err.strip().splitlines()) == 1


def test_an_unwritable_output_is_refused_before_the_run(tmp_path: Path, capsys) -> None:
    d = tmp_path / "dir.rrd"
    d.mkdir()
    code, out, err = _run(["--model", str(ARM7_XML), "--ee", "ee", "--out", str(d)], capsys)
    assert code == 2 and "is a directory" in err and out == ""


def test_script_entry_point(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, str(ROOT / "sims" / "paper.py"), "--model",
                        str(ARM7_XML), "--ee", "nope", "--no-record"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "nope" in r.stderr


def test_parser_keeps_the_planar_default_dt() -> None:
    args = build_parser().parse_args([])
    assert isinstance(args, argparse.Namespace) and args.dt is None


def test_dt_replaces_the_models_timestep(tmp_path: Path, capsys) -> None:
    npz = tmp_path / "d.npz"
    code, out, err = _run(["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.1",
                           "--dt", "0.001", "--no-record", "--npz", str(npz)], capsys)
    assert code == 0, err
    t = np.load(npz)["t"]
    assert t.size == 101 and t[1] == pytest.approx(0.001)
    assert "0.001 s / 0.1 s" in out


def test_the_memory_estimate_covers_what_a_run_holds() -> None:
    from clfadapt.robots.mjcf import from_mjcf
    from clfadapt.run.arm_cli import estimate_bytes
    from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
    robot = from_mjcf(ARM7_XML, ee="ee")
    res = simulate_arm(robot, ArmSettings(duration=0.2, estimator=True,
                                          encoder=(2 ** 16, 0.005)))
    held = sum(getattr(res, k).nbytes for k in ("t", "x", "tau", "c_hat", "V", "W", "a",
                                                "beta", "saturated"))
    held += sum(v.nbytes for v in res.extras.values() if isinstance(v, np.ndarray))
    est = estimate_bytes(robot, 0.2, robot.model.opt.timestep)
    assert held <= est <= 1.3 * held, (held, est)
