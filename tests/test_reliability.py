"""Issue 9, "nothing lost, nothing hung": one test per defect found.

Outputs checked before the run, atomic outputs and locks, full disks and write errors, signals,
bounded memory, garbage flagged, bad input anywhere. Full-disk tests mount a small tmpfs (root
only, as on CI) and skip with the reason where mounting is not permitted.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import types
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clfadapt.io.recording import read_recording, rerun_cli

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "sims" / "paper.py"
SWEEP = ROOT / "scripts" / "sweep.py"
PLOT = ROOT / "scripts" / "plot_paper.py"


def _load(path: Path, name: str) -> types.ModuleType:
    """A script as a module, for in-process runs."""
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


paper_cli = _load(PAPER, "paper_cli")


def _main(argv: list[str]) -> int:
    """sims/paper.py in this process (argparse errors raise SystemExit(2))."""
    try:
        return paper_cli.main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _paper(*args: str, env: dict[str, str] | None = None, **kw: object
           ) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(PAPER), *args], capture_output=True, text=True,
                          timeout=120, cwd=ROOT, env={**os.environ, **(env or {})}, **kw)


def _verify(path: Path) -> subprocess.CompletedProcess[str]:
    cli = rerun_cli()
    if cli is None:
        pytest.skip("the rerun CLI is not installed next to this Python")
    return subprocess.run([str(cli), "rrd", "verify", str(path)], capture_output=True,
                          text=True, timeout=120)


def _wait_for(path: Path, size: int, proc: subprocess.Popen[str], timeout: float = 60) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if path.exists() and path.stat().st_size >= size:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} did not reach {size} bytes (rc {proc.poll()})")


def _times(path: Path) -> np.ndarray:
    return read_recording(path, repair=False)["state/position/x"][0]


@pytest.fixture
def tmpfs(tmp_path: Path) -> Iterator[object]:
    """``mount(size, ro=False)`` -> a fresh tmpfs folder, unmounted afterwards."""
    mounted: list[Path] = []

    def mount(size: str = "2m", ro: bool = False) -> Path:
        d = tmp_path / f"mnt{len(mounted)}"
        d.mkdir()
        opts = f"size={size}" + (",ro" if ro else "")
        p = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(d)],
                           capture_output=True, text=True, check=False)
        if p.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here ({p.stderr.strip() or 'not root'})")
        mounted.append(d)
        return d

    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root and mount(8)")
    try:
        yield mount
    finally:
        for d in mounted:
            subprocess.run(["umount", "-l", str(d)], check=False, capture_output=True)


def _one_error_line(err: str) -> None:
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1, err
    assert "Traceback" not in err


# ------------------------------------------------------------------ bad paths and input

@pytest.mark.parametrize(("args", "match"), [
    (["--npz", "{plain}/x.npz"], "is not a directory"),
    (["--out", "{plain}/x.rrd"], "is not a directory"),
    (["--out", "/proc/clfadapt-x.rrd"], "cannot write in /proc"),
    (["--npz", "/proc/clfadapt-x.npz"], "cannot write in /proc"),
    (["--out", "{dir}"], "is a directory"),
    (["--npz", "/dev/full"], "not a regular file"),
    (["--out", "{tmp}/x.txt"], "must end in .rrd"),
    (["--out", "{tmp}/a.npz", "--npz", "{tmp}/a.npz"], "must end in .rrd"),
    (["--plant", "ode,ode", "--out", "{tmp}/q.rrd"], "are the same file"),
    (["--case", "all", "--out", "{tmp}/r.rrd", "--npz", "{plain}/x"], "is not a directory"),
    (["--plant", "ode", "--model", "X.xml"], "--model is for the MuJoCo plants"),
    (["--dt", "0.4", "--duration", "1"], "not a whole number of steps"),
    (["--dt", "1e-9", "--duration", "1", "--no-record", "--npz", "{tmp}/m"], "of memory"),
    (["--duration", "1e7", "--out", "{tmp}/big.rrd"], "free"),
    (["--plant", "mujoco", "--x0", "1e308,0,0,0"], "mjMAXVAL"),
    (["--log-every", "0"], "expected an integer >= 1"),
])
def test_bad_input_fails_before_anything_is_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], match: str) -> None:
    (tmp_path / "plain").write_text("a plain file\n")
    (tmp_path / "d.rrd").mkdir()
    argv = [a.format(plain=tmp_path / "plain", tmp=tmp_path, dir=tmp_path / "d.rrd")
            for a in args]
    before = sorted(tmp_path.rglob("*"))
    t0 = time.perf_counter()
    assert _main(argv) == 2
    assert time.perf_counter() - t0 < 10
    err = capsys.readouterr().err
    _one_error_line(err)
    assert match in err
    assert sorted(tmp_path.rglob("*")) == before  # nothing written


def test_read_only_filesystem_is_refused(tmpfs, capsys: pytest.CaptureFixture[str]) -> None:
    ro = tmpfs("1m", ro=True)
    assert _main(["--out", str(ro / "x.rrd")]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert "Read-only file system" in err


def test_negative_values_need_no_equals_sign(capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["--delta", "-0.5,-1", "--x0", "-5,2,0,0", "--duration", "0.2",
                           "--no-record"]) == 0
    out = capsys.readouterr().out
    assert "-0.5,-1" in out


def test_npz_without_suffix_prints_the_file_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _main(["--duration", "0.2", "--no-record", "--npz",
                           str(tmp_path / "noext")]) == 0
    assert (tmp_path / "noext.npz").is_file() and not (tmp_path / "noext").exists()
    assert f"{tmp_path / 'noext.npz'}" in capsys.readouterr().out


def test_model_on_ode_among_engine_plants_is_a_note(capsys: pytest.CaptureFixture[str],
                                                    tmp_path: Path) -> None:
    model = ROOT / "models" / "paper_plant" / "paper_plant.xml"
    assert _main(["--plant", "ode,mujoco", "--model", str(model), "--duration", "0.1",
                           "--no-record"]) == 0
    assert "--model is not used on the ode plant" in capsys.readouterr().err


def test_sweep_refuses_a_bad_json_path_and_caps_workers(tmp_path: Path) -> None:
    (tmp_path / "plain").write_text("x")
    p = subprocess.run([sys.executable, str(SWEEP), "--json", str(tmp_path / "plain" / "r.json"),
                        "--n", "2"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    _one_error_line(p.stderr)
    p = subprocess.run([sys.executable, str(SWEEP), "--n", "2", "--workers", "1000",
                        "--duration", "0.2", "--no-progress", "--json", str(tmp_path / "r.json")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "capped at" in p.stderr and "worker(s)" in p.stdout
    assert (tmp_path / "r.json").is_file()


def test_plot_paper_refuses_an_output_folder_that_is_a_file(tmp_path: Path) -> None:
    npz = tmp_path / "r.npz"
    assert _main(["--duration", "0.2", "--no-record", "--npz", str(npz)]) == 0
    (tmp_path / "plain").write_text("x")
    p = subprocess.run([sys.executable, str(PLOT), str(npz), "--out", str(tmp_path / "plain")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    _one_error_line(p.stderr)


# ------------------------------------------------------------------ atomic outputs, locks

def test_a_failed_run_leaves_an_existing_recording_byte_identical(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = tmp_path / "c.rrd"
    assert _main(["--duration", "0.2", "--out", str(good)]) == 0
    data = good.read_bytes()
    for bad in (["--plant", "manipulator", "--x0", "0.2,0,0,0"], ["--dt", "1e-9"]):
        assert _main([*bad, "--out", str(good)]) == 2
        assert good.read_bytes() == data
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.rrd"]  # no .partial, no .lock
    # the library: a run that raises before it starts removes its partial file
    from clfadapt.run.runner import Outputs, run_case
    from clfadapt.run.scenarios import Scenario

    with pytest.raises(ValueError, match="unreachable"):
        run_case(Scenario(plant="manipulator", x0=np.array([0.2, 0, 0, 0]), duration=0.1),
                 Outputs(rrd=good))
    assert good.read_bytes() == data and not (tmp_path / "c.rrd.partial").exists()
    capsys.readouterr()


def test_npz_is_written_atomically(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from clfadapt.run.scenarios import Scenario, run

    res = run(Scenario(duration=0.05))
    path = tmp_path / "r.npz"
    res.save_npz(path)
    data = path.read_bytes()

    def broken(f: object, **arrays: object) -> None:
        f.write(b"PK\x03\x04 half a zip")  # type: ignore[attr-defined]
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez", broken)
    with pytest.raises(OSError):
        res.save_npz(path)
    assert path.read_bytes() == data
    assert [p.name for p in tmp_path.iterdir()] == ["r.npz"]


def test_a_second_writer_is_refused_and_the_first_file_verifies(tmp_path: Path) -> None:
    rrd = tmp_path / "shared.rrd"
    first = subprocess.Popen([sys.executable, str(PAPER), "--plant", "manipulator",
                              "--duration", "60", "--out", str(rrd)], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env={**os.environ, "CLFADAPT_COMPILED": "0"})  # a slow writer
    try:
        _wait_for(tmp_path / "shared.rrd.partial", 100_000, first)
        second = _paper("--case", "C2", "--duration", "1", "--out", str(rrd))
        assert second.returncode == 2
        _one_error_line(second.stderr)
        assert f"in use by pid {first.pid}" in second.stderr
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=60)
    assert first.returncode == 143
    assert _verify(rrd).returncode == 0
    assert not (tmp_path / "shared.rrd.lock").exists()


def test_a_stale_lock_is_taken_over(tmp_path: Path) -> None:
    from clfadapt.io.outputs import OutputInUse, PathLock

    target = tmp_path / "r.npz"
    (tmp_path / "r.npz.lock").write_text("999999999\n")  # its process is gone
    with PathLock(target):
        assert (tmp_path / "r.npz.lock").read_text().strip() == str(os.getpid())
        holder = subprocess.run(
            [sys.executable, "-c", "import sys; from clfadapt.io.outputs import PathLock;"
             f"PathLock({str(target)!r}).acquire()"], capture_output=True, text=True, timeout=60)
        assert holder.returncode != 0 and OutputInUse.__name__ in holder.stderr
        assert f"in use by pid {os.getpid()}" in holder.stderr
    assert not (tmp_path / "r.npz.lock").exists()


# ------------------------------------------------------------------ full disks, write errors

def test_full_disk_stops_the_run_within_seconds(tmpfs, tmp_path: Path) -> None:
    disk = tmpfs("16m")
    rrd, npz = disk / "full.rrd", tmp_path / "full.npz"
    proc = subprocess.Popen([sys.executable, str(PAPER), "--duration", "30", "--out", str(rrd),
                             "--npz", str(npz)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    # past the layouts and static data (several blueprints, ~0.5 MB): a data chunk is in
    _wait_for(disk / "full.rrd.partial", 2_000_000, proc)
    with open(disk / "filler", "wb") as f, contextlib.suppress(OSError):  # the disk fills up
        while True:
            f.write(b"\0" * (1 << 16))
    t_full = time.perf_counter()
    out, err = proc.communicate(timeout=60)
    took = time.perf_counter() - t_full
    assert proc.returncode == 1, err
    assert "ENOSPC" in err and "t = " in err and "Traceback" not in err
    assert took < 5, took
    t = _times(rrd)  # readable as it is, without repair
    assert t.size >= 5000 and np.all(np.diff(t) > 0)
    with np.load(npz) as z:  # the npz (on another disk) holds the run up to the stop
        assert z["t"][-1] >= t[-1]
    assert re.search(r"^  status +error: write error", out, re.M)


_WRITER_DIES = """
import json, os, sys, time
import numpy as np
from clfadapt.io import recording
from clfadapt.io.recording import Recorder, RecordingWriteError, read_recording
Recorder._check_space = lambda self, t: None  # let Rerun's own writer hit the full disk
rng = np.random.default_rng(0)
rec = Recorder(sys.argv[1], recording_name="x", c_true=np.eye(2), n_act=3)
n, out, t0 = 2000, {}, time.perf_counter()
try:
    for c in range(40):
        t = (np.arange(n) + c * n) * 1e-3
        rec.log_columns(t, rng.standard_normal((n, 4)), rng.standard_normal((n, 2, 2)),
                        rng.standard_normal((n, 3)), *(rng.random(n) for _ in range(4)))
except RecordingWriteError as exc:
    out.update(errno=exc.errno, text=str(exc), t_saved=exc.t_saved)
out["raised_s"] = time.perf_counter() - t0
rec.log_columns(np.array([1e3]), np.zeros((1, 4)), np.zeros((1, 2, 2)), np.zeros((1, 3)),
                *(np.zeros(1) for _ in range(4)))  # ignored: no raise, no hang
rec.close()
out["closed_s"] = time.perf_counter() - t0
t = read_recording(sys.argv[1], repair=False)["state/position/x"][0]
out.update(n=int(t.size), last=float(t[-1]), stuck=recording.stuck())
print(json.dumps(out), flush=True)
os._exit(0)  # as sims/paper.py does when a close was left behind
"""


def test_rerun_writer_failure_does_not_hang(tmpfs) -> None:
    """Without the free-space check, Rerun's own writer hits ENOSPC: a flush with a timeout
    raises at once (without one it waited for ever), and closing is bounded. In a process of
    its own: a Rerun stream whose writer died can block any later one in the same process."""
    import json

    disk = tmpfs("2m")
    p = subprocess.run([sys.executable, "-c", _WRITER_DIES, str(disk / "r.rrd")],
                       capture_output=True, text=True, timeout=60,
                       env={**os.environ, "RUST_LOG": "off"})
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["errno"] == 28 and "ENOSPC" in out["text"]
    assert out["raised_s"] < 5 and out["closed_s"] < 10  # measured 0.02-2.0 s and 0.02-4.0 s
    assert out["n"] >= 2000 and out["last"] == pytest.approx(out["t_saved"])


@pytest.mark.parametrize("code", ["ENOSPC", "EIO"])
def test_write_error_hook_stops_the_run(tmp_path: Path, code: str) -> None:
    rrd, npz = tmp_path / "f.rrd", tmp_path / "f.npz"
    t0 = time.perf_counter()
    p = _paper("--plant", "manipulator", "--duration", "40", "--out", str(rrd), "--npz",
               str(npz), env={"CLFADAPT_FAULT_WRITE": f"{code}@2"})
    assert time.perf_counter() - t0 < 30
    assert p.returncode == 1, p.stderr
    _one_error_line(p.stderr)
    assert code in p.stderr and "at t = 19.9990 s" in p.stderr
    assert "holds the run up to t = 9.9990 s" in p.stderr
    t = _times(rrd)
    assert t[-1] == pytest.approx(9.999) and np.unique(t).size == t.size
    with np.load(npz) as z:
        assert z["t"].size == 20_000


# ------------------------------------------------------------------ signals

@pytest.mark.parametrize(("sig", "rc"), [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_stop_cleanly(tmp_path: Path, sig: int, rc: int) -> None:
    rrd, npz = tmp_path / "s.rrd", tmp_path / "s.npz"
    proc = subprocess.Popen([sys.executable, str(PAPER), "--plant", "manipulator",
                             "--duration", "60", "--out", str(rrd), "--npz", str(npz)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "CLFADAPT_COMPILED": "0"})
    # a slow writer (the Python loop), as in the second-writer test above
    _wait_for(tmp_path / "s.rrd.partial", 1_000_000, proc)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == rc, err
    _one_error_line(err)
    assert f"interrupted by {signal.Signals(sig).name}" in err
    assert "2% settling time" in out  # the summary
    assert _verify(rrd).returncode == 0
    t = _times(rrd)
    with np.load(npz) as z:
        np.testing.assert_allclose(z["t"], t, atol=1e-9)  # everything up to the stop, once


def _group(pgid: int) -> list[int]:
    alive = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[2]) == pgid and fields[0] != "Z":  # zombies are dead, not yet reaped
            alive.append(int(d))
    return alive


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_killed_sweep_leaves_no_process(sig: int) -> None:
    proc = subprocess.Popen([sys.executable, str(SWEEP), "--n", "40", "--workers", "2",
                             "--plant", "manipulator", "--no-progress"], cwd=ROOT,
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while len(_group(proc.pid)) < 3 and time.time() < deadline:
        time.sleep(0.1)
    assert len(_group(proc.pid)) >= 3, "the workers did not start"
    time.sleep(1.0)  # cases are running
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    if sig == signal.SIGTERM:
        assert proc.returncode == 143 and "interrupted by SIGTERM" in err, err
    deadline = time.time() + 10
    while _group(proc.pid) and time.time() < deadline:
        time.sleep(0.05)
    assert _group(proc.pid) == []


@pytest.mark.parametrize("cli_handlers", [False, True])
def test_ctrl_c_during_a_chunk_write_duplicates_nothing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, cli_handlers: bool) -> None:
    """SIGINT in the middle of a chunk (after 30 of its entities were sent): the chunk is
    written whole, once; the run stops after it (issue: 40,000 rows, 30,000 unique times)."""
    import clfadapt.io.recording as recording
    from clfadapt.io import signals
    from clfadapt.run.runner import Outputs, run_case
    from clfadapt.run.scenarios import Scenario

    calls = [0]
    real = recording._scalar_column

    def column(values: np.ndarray) -> list[object]:
        calls[0] += 1
        if calls[0] == 28:  # second chunk, mid-way (20 scalar entities per chunk)
            os.kill(os.getpid(), signal.SIGINT)
        return real(values)

    monkeypatch.setattr(recording, "_scalar_column", column)
    rrd = tmp_path / "i.rrd"
    with signals.handling(defer=True) if cli_handlers else contextlib.nullcontext():
        res, code = run_case(Scenario(plant="mujoco", duration=40.0), Outputs(rrd=rrd),
                             stdout=open(os.devnull, "w"), stderr=open(os.devnull, "w"))
    assert res.status == "interrupted" and code == 130
    rec = read_recording(rrd, repair=False)
    for name in ("state/position/x", "tau/tau2", "sontag/symlog/beta"):
        t = rec[name][0]
        assert t.size == 20_000 and np.unique(t).size == t.size, name
    np.testing.assert_array_equal(rec["state/position/x"][1], res.x[:, 0])


def test_signals_are_held_in_critical_sections() -> None:
    from clfadapt.io import signals

    with pytest.raises(KeyboardInterrupt):  # Python's default handler, held then raised
        with signals.critical():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)
            done = True
    assert done
    with signals.handling(defer=True):  # outside a loop: recorded, not raised
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
        assert signals.received() == signal.SIGTERM
        with pytest.raises(signals.Interrupted):  # a loop raises it at its first checkpoint
            with signals.armed():
                signals.checkpoint()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


# ------------------------------------------------------------------ memory, garbage

def test_streamed_runs_match_kept_runs_and_decimate() -> None:
    from clfadapt.run.scenarios import Scenario, run

    sc = Scenario(plant="mujoco", duration=20.0)
    full = run(sc)
    streamed = run(sc, keep=False)
    assert streamed.t.size == 1 and streamed.t[-1] == full.t[-1]
    np.testing.assert_allclose(np.array(streamed.metrics()), np.array(full.metrics()),
                               rtol=1e-9, equal_nan=True)
    every = run(sc, keep=True, log_every=7)
    assert every.t.size == 20_001 // 7 + 2  # 0, 7, ..., 19999 and the last, 20000
    np.testing.assert_array_equal(every.x[:-1], full.x[::7])
    np.testing.assert_array_equal(every.x[-1], full.x[-1])
    assert every.metrics().settle_2pct_s == full.metrics().settle_2pct_s


def test_log_every_thins_the_recording_and_the_npz(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    rrd, npz = tmp_path / "e.rrd", tmp_path / "e.npz"
    assert _main(["--duration", "2", "--log-every", "10", "--out", str(rrd), "--npz",
                           str(npz)]) == 0
    with np.load(npz) as z:
        assert z["t"].size == 201
        np.testing.assert_allclose(_times(rrd), z["t"], atol=1e-9)
    capsys.readouterr()


def test_a_streamed_run_holds_bounded_memory() -> None:
    code = """
from clfadapt.run.scenarios import Scenario, run
def hwm():
    for line in open('/proc/self/status'):
        if line.startswith('VmHWM'):
            return int(line.split()[1]) * 1024
run(Scenario(plant='mujoco', duration=1.0), keep=False)
a = hwm(); run(Scenario(plant='mujoco', duration=100.0), keep=False); b = hwm()
run(Scenario(plant='mujoco', duration=100.0)); c = hwm()
print(b - a, c - b)
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    streamed, kept = (int(v) for v in p.stdout.split())
    assert streamed < 10e6  # measured 2-4 MB, whatever the duration
    assert kept > 18e6  # 100,001 samples kept: 2 x 13.6 MB (table + result)


def test_a_broken_loop_stops_the_run_and_drops_the_garbage(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    npz = tmp_path / "d.npz"
    assert _main(["--plant", "manipulator", "--x0", "0.05,-0.02,5,5", "--duration",
                           "1", "--no-record", "--npz", str(npz)]) == 1
    err = capsys.readouterr().err
    assert "diverged: the loop constraint broke" in err
    with np.load(npz) as z:
        assert z["loop_residual"].max() <= 1e-3  # before: 0.2-6.9 m on the last two samples


@pytest.mark.filterwarnings("ignore:overflow encountered")
def test_a_reset_state_is_not_reported_as_data() -> None:
    from clfadapt.run.scenarios import Scenario, run

    res = run(Scenario(plant="mujoco", x0=np.array([1e308, 0, 0, 0]), duration=1.0))
    assert res.status == "diverged" and res.t.size == 0  # MuJoCo's reset state is not x(0)
    assert np.isnan(res.metrics().settle_2pct_s)  # before: "settling 0.000 s"
    from clfadapt.io.summary import summary

    assert "- (no sample)" in summary(res)



# ------------------------------------------------------------------ the comparison

COMPARE = ROOT / "scripts" / "compare_controllers.py"
compare_cli = _load(COMPARE, "compare_cli")


@pytest.mark.parametrize(("args", "match"), [
    (["--plants", "foo"], "unknown plant 'foo'"),
    (["--cases", "C9"], "unknown case 'C9'"),
    (["--duration", "-1"], "duration must be positive"),
    (["--workers", "0"], "workers must be an integer >= 1"),
    (["--deltas", "-0.6,-1"], "outside the bounds"),
    (["--json", "{plain}/x.json"], "is not a directory"),
])
def test_compare_bad_input_is_refused_and_keeps_the_cache(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        args: list[str], match: str) -> None:
    from clfadapt.experiments import compare

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    cache = compare.default_gains_path()
    cache.parent.mkdir(parents=True)
    cache.write_text('{"fingerprint": "x", "plants": {"ode": {}}}\n')
    (tmp_path / "plain").write_text("x")
    argv = [a.format(plain=tmp_path / "plain") for a in args]
    try:
        code = compare_cli.main(argv)
    except SystemExit as exc:
        code = int(exc.code or 0)
    assert code == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert match in err
    assert cache.read_text() == '{"fingerprint": "x", "plants": {"ode": {}}}\n'


def test_tuned_gains_go_to_the_user_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                          ) -> None:
    from clfadapt.experiments import compare
    from clfadapt.experiments.compare import TuneSettings

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setattr(compare, "TUNED", ("pd",))
    short = TuneSettings(duration=2.0)
    path = compare.default_gains_path(short)
    assert path.parent == tmp_path / "cache" / "clfadapt"
    assert compare.fingerprint() in path.name  # keyed on the sources it depends on
    assert compare.default_gains_path() != path  # and on the tuning rule
    compare.tuned_gains(["ode"], path, settings=short)
    assert path.is_file() and not (ROOT / "scripts" / "tuned_gains.json").exists()
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert compare.cache_dir() == tmp_path / "home" / ".cache" / "clfadapt"


def test_a_killed_comparison_leaves_no_process(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, str(COMPARE), "--workers", "2"], cwd=ROOT,
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "XDG_CACHE_HOME": str(tmp_path)})
    deadline = time.time() + 60
    while len(_group(proc.pid)) < 3 and time.time() < deadline:
        time.sleep(0.1)
    assert len(_group(proc.pid)) >= 3, "the workers did not start"
    time.sleep(0.5)
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and "interrupted by SIGTERM" in err, err
    assert "Traceback" not in err
    deadline = time.time() + 10
    while _group(proc.pid) and time.time() < deadline:
        time.sleep(0.05)
    assert _group(proc.pid) == []
    assert time.perf_counter() - t0 < 10


def test_a_close_that_hangs_is_bounded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Rerun's disconnect can wait for ever on a dead file writer: close gives up after the
    flush timeout and says so (the command line then ends with os._exit)."""
    import rerun as rr

    import clfadapt.io.recording as recording

    rec = recording.Recorder(tmp_path / "h.rrd", recording_name="x", c_true=np.eye(2), n_act=2,
                             flush_timeout_s=0.5)
    real, release = rec._rec, threading.Event()

    class Stuck:
        def flush(self, timeout_sec: float = 0.0) -> None:
            pass

        def disconnect(self) -> None:
            release.wait(30)

    monkeypatch.setattr(rr, "unregister_shutdown", lambda: None)
    monkeypatch.setattr(recording, "_STUCK", [])
    rec._rec = Stuck()  # type: ignore[assignment]
    t0 = time.perf_counter()
    rec.close()
    assert time.perf_counter() - t0 < 3 and recording.stuck()
    release.set()
    real.disconnect()


def test_a_stalled_writer_is_an_error(tmp_path: Path) -> None:
    """A writer that writes nothing for the flush timeout (a stuck disk) stops the run with
    ETIMEDOUT; a dead one raises at once (above)."""
    import clfadapt.io.recording as recording

    rec = recording.Recorder(tmp_path / "s.rrd", recording_name="x", c_true=np.eye(2),
                             n_act=2, flush_timeout_s=0.2)
    real = rec._rec

    class Stalled:
        def __getattr__(self, name: str) -> object:
            return getattr(real, name)

        def flush(self, timeout_sec: float = 0.0) -> None:
            if timeout_sec > 0:
                time.sleep(timeout_sec)
                raise RuntimeError("Flush timed out - not all log messages were sent")

    rec._rec = Stalled()  # type: ignore[assignment]
    n = 10
    with pytest.raises(recording.RecordingWriteError, match="ETIMEDOUT"):
        rec.log_columns(np.arange(n) * 1e-3, np.zeros((n, 4)), np.zeros((n, 2, 2)),
                        np.zeros((n, 2)), *(np.zeros(n) for _ in range(4)))
    rec._rec = real
    rec.close()


# ================================================================== issue 18
# "Nothing lost, round 2": links, shared tables, silent schedulers and the last tracebacks.
# One test per defect; each failed on the code before the fix.

sweep_cli = _load(SWEEP, "sweep_cli_script")
plot_cli = _load(PLOT, "plot_cli")


def _sweep(argv: list[str]) -> int:
    try:
        return int(sweep_cli.main(argv))
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.mark.parametrize("aux", [".lock", ".partial"])
def test_a_link_beside_the_output_is_never_followed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], aux: str) -> None:
    """``ln -s README.md O/x.rrd.lock``: README.md was truncated to a pid (or replaced by
    the recording), exit 0. Now the preflight refuses, and the lock opens with O_NOFOLLOW."""
    from clfadapt.io.outputs import OutputError, PathLock

    tracked = tmp_path / "README.md"
    tracked.write_text("tracked\n")
    link = tmp_path / f"x.rrd{aux}"
    link.symlink_to(tracked)
    assert _main(["--duration", "0.1", "--out", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert "symbolic link" in err
    if aux == ".lock":  # the lock itself, past the preflight (a link made meanwhile)
        with pytest.raises(OutputError, match="symbolic link"):
            PathLock(tmp_path / "x.rrd").acquire()
    assert tracked.read_text() == "tracked\n" and not (tmp_path / "x.rrd").exists()


def test_a_second_sweep_on_one_parquet_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two sweeps on one --parquet both exited 0 and the last one's table won."""
    from clfadapt.io.outputs import PathLock

    table = tmp_path / "t.parquet"
    with PathLock(table):  # the first sweep, still running
        code = _sweep(["--n", "2", "--duration", "0.1", "--workers", "1", "--no-progress",
                       "--parquet", str(table)])
    assert code == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert "in use by pid" in err and not table.exists()


def test_gains_that_are_not_json_are_not_overwritten(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``compare_controllers.py --gains notes.txt`` overwrote the notes with the gains."""
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes, not JSON\n")
    try:
        code = compare_cli.main(["--gains", str(notes), "--plants", "ode", "--duration", "0.1"])
    except SystemExit as exc:
        code = int(exc.code or 0)
    assert code == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert "not JSON" in err and "--force" in err
    assert notes.read_text() == "my notes, not JSON\n"


def _server(kind: str) -> tuple[int, threading.Thread, Any]:
    """A server on 127.0.0.1 that accepts and says nothing (``silent``) or answers any bytes
    with an HTTP 400 (``http``); it takes at most 8 connections and 20 s."""
    import socket

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(20)
    conns = []

    def serve() -> None:
        with contextlib.suppress(OSError):
            for _ in range(8):
                conn, _ = srv.accept()
                conns.append(conn)
                if kind == "http":
                    conn.settimeout(5)
                    with contextlib.suppress(OSError):
                        if conn.recv(65536):
                            conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")

    th = threading.Thread(target=serve, daemon=True)
    th.start()

    def close() -> None:
        srv.close()
        for c in conns:
            c.close()
    return srv.getsockname()[1], th, close


@pytest.mark.parametrize("kind", ["silent", "http"])
def test_a_scheduler_that_does_not_answer_is_one_line(
        capsys: pytest.CaptureFixture[str], kind: str) -> None:
    """A scheduler that accepts and never answers hung for > 90 s; an HTTP server raised a
    MemoryError (a 3.07 EiB allocation). Now: one line, exit 2, within the deadline."""
    pytest.importorskip("distributed")
    port, th, close = _server(kind)
    try:
        t0 = time.perf_counter()
        code = _sweep(["--n", "2", "--duration", "0.1", "--no-progress", "--scheduler",
                       f"tcp://127.0.0.1:{port}", "--scheduler-timeout", "0.5"])
        took = time.perf_counter() - t0
    finally:
        close()
        th.join(5)
    assert code == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert f"127.0.0.1:{port}" in err and "0.5 s" in err
    assert took < 5, took


def test_enospc_keeps_the_whole_chunks_and_the_footer(tmp_path: Path) -> None:
    """ENOSPC@3 on a 7 s run: the file read but failed ``rerun rrd verify``, and a 7 s run
    was one chunk. Now it is 4 chunks, 2 of which are kept, with the footer."""
    rrd = tmp_path / "f.rrd"
    p = _paper("--duration", "7", "--out", str(rrd), env={"CLFADAPT_FAULT_WRITE": "ENOSPC@3"})
    assert p.returncode == 1, p.stderr
    _one_error_line(p.stderr)
    assert "ENOSPC" in p.stderr and "holds the run up to t = 3.4990 s" in p.stderr
    v = _verify(rrd)
    assert v.returncode == 0, v.stderr
    t = _times(rrd)
    assert t[-1] == pytest.approx(3.499) and t.size == 3500  # two chunks of 1750 steps


_FILL_BETWEEN_CHUNKS = """
import json, os, sys
import numpy as np
from clfadapt.io.recording import Recorder, RecordingWriteError
folder, n = sys.argv[1], 2000
rec = Recorder(os.path.join(folder, "r.rrd"), recording_name="x", c_true=np.eye(2), n_act=3)
out = {}
for c in range(4):
    t = (np.arange(n) + c * n) * 1e-3
    try:
        rec.log_columns(t, np.ones((n, 4)), np.ones((n, 2, 2)), np.ones((n, 3)),
                        *(np.ones(n) for _ in range(4)))
    except RecordingWriteError as exc:
        out.update(errno=exc.errno, t_saved=exc.t_saved, chunk=c)
        break
    if c == 1:  # another process fills the disk
        fd = os.open(os.path.join(folder, "filler"), os.O_WRONLY | os.O_CREAT)
        try:
            while True:
                os.write(fd, b"\\0" * (1 << 16))
        except OSError:
            os.close(fd)
rec.close()
print(json.dumps(out))
"""


def test_a_disk_filled_by_another_process_keeps_the_footer(tmpfs) -> None:
    """The disk fills between two chunks: the next one stops the recording before it is
    written, and the room reserved at the start takes the footer."""
    import json

    disk = tmpfs("4m")
    p = subprocess.run([sys.executable, "-c", _FILL_BETWEEN_CHUNKS, str(disk)],
                       capture_output=True, text=True, timeout=60,
                       env={**os.environ, "RUST_LOG": "off"})
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["errno"] == 28 and out["chunk"] == 2 and out["t_saved"] == pytest.approx(3.999)
    assert _verify(disk / "r.rrd").returncode == 0
    assert _times(disk / "r.rrd").size == 4000


def test_sweep_checks_the_time_grid_on_the_process_pool(
        capsys: pytest.CaptureFixture[str]) -> None:
    """``--duration 2 --dt 0.3`` exited 0 with every case "error: ConfigurationError"."""
    assert _sweep(["--n", "2", "--duration", "2", "--dt", "0.3", "--workers", "2",
                   "--no-progress"]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert "not a whole number of steps" in err


@pytest.mark.parametrize("args", [["--duration", "1e308"],
                                  ["--duration", "1e17", "--no-record"]])
def test_huge_durations_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     args: list[str]) -> None:
    """OverflowError tracebacks before."""
    assert _main([*args, "--out", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert "steps" in err and list(tmp_path.iterdir()) == []


def test_a_name_that_is_not_utf8_is_refused(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """``--out $'O/\\xff\\xfe.rrd'`` passed the preflight, then raised UnicodeEncodeError."""
    name = os.fsdecode(bytes(tmp_path) + b"/\xff\xfe.rrd")
    assert _main(["--duration", "0.1", "--out", name]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert "not valid UTF-8" in err and "\\xff\\xfe" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("length", [250, 260])
def test_a_name_too_long_for_the_file_system_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], length: int) -> None:
    """250 characters failed on ``.partial`` ("File name too long"), 260 in the preflight."""
    assert _main(["--duration", "0.1", "--out",
                  str(tmp_path / ("a" * (length - 4) + ".rrd"))]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert f"has {length} bytes" in err and list(tmp_path.iterdir()) == []


def test_a_lock_that_is_a_directory_is_refused(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """``PATH.lock`` a directory: IsADirectoryError before."""
    (tmp_path / "x.rrd.lock").mkdir()
    assert _main(["--duration", "0.1", "--out", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert "is a directory" in err
    assert [p.name for p in tmp_path.iterdir()] == ["x.rrd.lock"]


def test_resume_on_a_table_that_lost_columns(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """A table that kept its metadata but lost columns: KeyError 'delta_kind' before."""
    pq = pytest.importorskip("pyarrow.parquet")
    table = tmp_path / "t.parquet"
    args = ["--n", "2", "--duration", "0.1", "--workers", "1", "--no-progress",
            "--parquet", str(table)]
    assert _sweep(args) == 0
    full = pq.read_table(table)
    pq.write_table(full.drop(["delta_kind"]).replace_schema_metadata(full.schema.metadata),
                   table)
    before = table.read_bytes()
    capsys.readouterr()
    assert _sweep([*args, "--resume"]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert "delta_kind" in err and table.read_bytes() == before


@pytest.mark.parametrize("dpi", ["0", "100000"])
def test_plot_paper_refuses_a_dpi_out_of_bounds(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], dpi: str) -> None:
    """``--dpi 0``: ValueError, ``--dpi 100000``: MemoryError, and an empty folder left."""
    npz = tmp_path / "r.npz"
    assert _main(["--duration", "0.1", "--no-record", "--npz", str(npz)]) == 0
    capsys.readouterr()
    try:
        code = plot_cli.main([str(npz), "--out", str(tmp_path / "figs"), "--dpi", dpi])
    except SystemExit as exc:
        code = int(exc.code or 0)
    assert code == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert "--dpi" in err and not (tmp_path / "figs").exists()


def test_stopping_a_pool_leaves_no_thread_traceback() -> None:
    """SIGTERM to ``compare_controllers.py --workers 2``: an InvalidStateError traceback from
    the pool's manager thread (it marked the tasks that ``map`` had cancelled failed)."""
    from concurrent.futures import ProcessPoolExecutor

    from clfadapt.experiments.workers import stop_workers

    caught: list[BaseException] = []
    old = threading.excepthook
    threading.excepthook = lambda a: caught.append(a.exc_value)  # type: ignore[assignment]
    try:
        pool = ProcessPoolExecutor(2)
        it = pool.map(time.sleep, [0.3] * 12)
        next(it)  # the first is done: the others are running or queued
        it.close()  # as a KeyboardInterrupt in map does: the queued ones are cancelled
        stop_workers(pool)
        pool.shutdown(wait=True)
    finally:
        threading.excepthook = old
    assert caught == []


def test_npz_through_a_link_writes_the_file_it_names(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--npz O/link.npz`` -> real.dat printed real.dat and wrote real.dat.npz."""
    real = tmp_path / "real.dat"
    with open(real, "wb") as f:
        np.savez(f, old=np.zeros(1))
    (tmp_path / "link.npz").symlink_to(real)
    assert _main(["--duration", "0.1", "--no-record", "--npz", str(tmp_path / "link.npz")]) == 0
    assert re.search(rf"^  npz +{re.escape(str(real))}$", capsys.readouterr().out,
                     re.M)
    assert not (tmp_path / "real.dat.npz").exists() and (tmp_path / "link.npz").is_symlink()
    with np.load(real) as z:
        assert z["t"][-1] == pytest.approx(0.1) and "old" not in z


def test_a_payload_after_the_end_of_the_run_is_a_note(
        capsys: pytest.CaptureFixture[str]) -> None:
    """``--payload 1@99`` on a short run silently did nothing."""
    assert _main(["--plant", "mujoco", "--duration", "0.1", "--no-record",
                  "--payload", "1@99"]) == 0
    err = capsys.readouterr().err
    assert "note: --payload 1@99" in err and "never attached" in err


@pytest.mark.parametrize("extra, noted", [
    ([], True), (["--fault-mode", "detect", "--fault", "motor1:off@1"], True),
    (["--encoder", "65536", "--estimator", "kalman", "--fault-mode", "detect"], False)])
def test_detect_identify_off_where_it_does_nothing_is_a_note(
        extra: list[str], noted: bool, capsys: pytest.CaptureFixture[str]) -> None:
    """``--detect-identify off`` acts only on the detector seen through the estimator."""
    assert _main(["--plant", "manipulator", "--duration", "0.05", "--no-record",
                  "--detect-identify", "off", *extra]) == 0
    err = capsys.readouterr().err
    assert ("note: --detect-identify off changes nothing" in err) is noted


def test_an_existing_file_that_is_not_an_output_needs_force(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A file that exists and is not what the command writes is refused unless --force."""
    rrd = tmp_path / "x.rrd"
    rrd.write_text("not a recording\n")
    assert _main(["--duration", "0.1", "--out", str(rrd)]) == 2
    err = capsys.readouterr().err
    _one_error_line(err)
    assert "--force" in err and rrd.read_text() == "not a recording\n"
    assert _main(["--duration", "0.1", "--out", str(rrd), "--force"]) == 0
    assert rrd.read_bytes()[:3] == b"RRF"


def test_scheduler_local_stops_at_once_on_sigterm(tmp_path: Path) -> None:
    """``--scheduler local`` took 2.3-3.4 s to stop on SIGTERM (and a SIGTERM while the
    cluster started left its workers behind)."""
    pytest.importorskip("distributed")
    table = tmp_path / "t.parquet"
    proc = subprocess.Popen([sys.executable, str(SWEEP), "--n", "400", "--duration", "2",
                             "--scheduler", "local", "--workers", "2", "--no-progress",
                             "--parquet", str(table), "--checkpoint-s", "0"],
                            cwd=ROOT, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not table.exists() and time.time() < deadline:  # the first task is done
        time.sleep(0.05)
    assert table.exists(), "the cluster did not start"
    time.sleep(0.5)  # cases are running
    t0 = time.perf_counter()
    os.kill(proc.pid, signal.SIGTERM)
    while _group(proc.pid) and time.perf_counter() - t0 < 20:
        time.sleep(0.01)
    took = time.perf_counter() - t0
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143 and err.strip() == "sweep.py: interrupted by SIGTERM", err
    assert took < 1.0, took  # measured 0.34-0.6 s on 2 busy cores


def test_a_run_that_diverges_replaces_the_recording_of_the_same_name(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """What docs/reliability.md states: a run that starts and then stops early (here a NaN at
    0.1 s) replaces an existing recording of the same name with what it recorded."""
    rrd = tmp_path / "c.rrd"
    assert _main(["--duration", "0.4", "--out", str(rrd)]) == 0
    assert _times(rrd)[-1] == pytest.approx(0.4)
    assert _main(["--duration", "0.4", "--fault-nan-at", "0.1", "--out", str(rrd)]) == 1
    assert _times(rrd)[-1] < 0.11 and sorted(p.name for p in tmp_path.iterdir()) == ["c.rrd"]
    capsys.readouterr()
