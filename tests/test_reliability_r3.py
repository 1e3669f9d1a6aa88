"""Issue 27, "nothing lost, round 3": one test per defect found; each failed on the code
before its fix.

Refusals are one line ``prog: error: ...`` with exit status 2 and nothing written; an option
that does nothing gets a note; an early Ctrl-C is one line and exit status 130.
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "sims" / "paper.py"
SWEEP = ROOT / "scripts" / "sweep.py"
PLOT = ROOT / "scripts" / "plot_paper.py"
COMPARE = ROOT / "scripts" / "compare_controllers.py"


def _load(path: Path, name: str) -> types.ModuleType:
    """A script as a module, for in-process runs."""
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


paper_cli = _load(PAPER, "paper_cli_r3")
sweep_cli = _load(SWEEP, "sweep_cli_r3")


def _call(main: object, argv: list[str]) -> int:
    try:
        return int(main(argv))  # type: ignore[operator]
    except SystemExit as exc:
        return int(exc.code or 0)


def _paper(argv: list[str]) -> int:
    return _call(paper_cli.main, argv)


def _sweep(argv: list[str]) -> int:
    return _call(sweep_cli.main, argv)


def _one_error_line(err: str, prog: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1, err
    assert "Traceback" not in err and "Warning" not in err, err
    assert lines[0].startswith(f"{prog}: error: "), err
    return lines[0]


# ================================================================== item 6
# A sweep of cases that cannot run exited 0, every case reported as an error.

@pytest.mark.parametrize(("args", "match"), [
    (["--plant", "manipulator", "--reference", "circle:5,1"], "leaves the workspace"),
    (["--plant", "manipulator", "--reference", "minjerk:0.02,0.01,1e-300"], "too fast"),
    (["--reference", "minjerk:0.02,0.01,1e-300"], "too fast"),
    (["--plant", "manipulator", "--x0-radius", "10"], "none of the 3 cases can start"),
    (["--plant", "manipulator", "--x0-radius", "10", "--n", "100"],
     "none of the first 64 of 100 cases can start"),
    (["--plant", "manipulator", "--x0-radius", "10", "--replay", "5"],
     "case seed 5 cannot start"),
])
def test_a_sweep_whose_every_case_cannot_run_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], match: str
) -> None:
    """``--reference circle:5,1`` on the manipulator: a ConfigurationError per case, exit 0;
    sims/paper.py refused the same spec with exit 2."""
    out = tmp_path / "r.json"
    assert _sweep(["--n", "3", "--duration", "1", "--no-progress", *args,
                   "--json", str(out)]) == 2
    line = _one_error_line(capsys.readouterr().err, "sweep.py")
    assert match in line
    assert list(tmp_path.iterdir()) == []


def test_the_sweep_refuses_with_the_message_of_paper_py(
        capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--plant", "manipulator", "--reference", "circle:5,1", "--duration", "1"]
    assert _paper([*argv, "--no-record"]) == 2
    paper = capsys.readouterr().err.split("error: ", 1)[1]
    assert _sweep([*argv, "--n", "2", "--no-progress"]) == 2
    assert capsys.readouterr().err.split("error: ", 1)[1] == paper


def test_a_sweep_with_some_cases_out_of_reach_still_runs(
        capsys: pytest.CaptureFixture[str]) -> None:
    """The preflight refuses only when no case can start: the others are still errors."""
    assert _sweep(["--plant", "manipulator", "--x0-radius", "0.3", "--n", "6",
                   "--duration", "0.2", "--no-progress", "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "error" in out and "SingularConfigurationError" in out


# ================================================================== item 9
# Tracebacks or internal errors on numbers that were accepted.

def _script(path: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(path), *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})


@pytest.mark.parametrize(("args", "match"), [
    (["--plant", "manipulator", "--seed", "-1", "--noise", "1e-5,1e-3"], "--seed"),
    (["--plant", "manipulator", "--seed", "-1", "--model-error", "5"], "--seed"),
    (["--reference", "minjerk:0.02,0.01,1e-300"], "too fast to compute"),
    (["--plant", "manipulator", "--reference", "minjerk:0.02,0.01,1e-300"], "too fast"),
    (["--reference", "circle:1,1e200"], "too fast to compute"),
    (["--plant", "manipulator", "--chat-bound", "1e-300", "--adapt-guard", "projection"],
     "--chat-bound 1e-300 is too small"),
    (["--gamma", "inf"], "gamma must be positive and finite"),
    (["--plant", "manipulator", "--gamma", "inf"], "gamma must be positive and finite"),
])
def test_paper_numbers_that_cannot_run_are_one_line(tmp_path: Path, args: list[str],
                                                    match: str) -> None:
    """ValueError (numpy's seed), ZeroDivisionError (minjerk T, the projection's
    <Chat, Gamma Chat>), a RuntimeWarning before the error line (Gamma inf)."""
    p = _script(PAPER, *args, "--duration", "0.2", "--out", str(tmp_path / "r.rrd"))
    assert p.returncode == 2, p.stderr
    assert match in _one_error_line(p.stderr, "paper.py")
    assert list(tmp_path.iterdir()) == []


def test_a_projection_bound_that_still_computes_runs() -> None:
    p = _script(PAPER, "--plant", "manipulator", "--chat-bound", "1e-150", "--adapt-guard",
                "projection", "--duration", "0.05", "--no-record")
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr


def test_seed_refused_on_an_arm_of_ones_own(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    arm = ROOT / "models" / "arm7" / "arm7.xml"
    assert _paper(["--model", str(arm), "--ee", "ee", "--seed", "-1", "--model-error", "5",
                   "--duration", "0.1", "--out", str(tmp_path / "a.rrd")]) == 2
    assert "--seed" in _one_error_line(capsys.readouterr().err, "paper.py")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("extra", [[], ["--reference", "circle:1,1"]])
def test_compare_refuses_a_duration_it_cannot_count(tmp_path: Path, extra: list[str]) -> None:
    """``compare_controllers.py --duration 1e308``: OverflowError; with --reference every
    run was an error row after the whole tuning."""
    p = _script(COMPARE, "--duration", "1e308", "--gains", str(tmp_path / "g.json"),
                "--json", str(tmp_path / "r.json"), *extra)
    assert p.returncode == 2, p.stderr
    assert "steps" in _one_error_line(p.stderr, "compare_controllers.py")
    assert p.stdout == "" and list(tmp_path.iterdir()) == []


def test_sweep_refuses_a_c_range_numpy_cannot_draw(capsys: pytest.CaptureFixture[str]) -> None:
    """``sweep.py --c-range 1e308``: OverflowError "high - low range exceeds valid bounds"."""
    assert _sweep(["--c-range", "1e308", "--n", "2", "--duration", "0.1",
                   "--no-progress"]) == 2
    assert "--c-range" in _one_error_line(capsys.readouterr().err, "sweep.py")


# ================================================================== item 11
# Ctrl-C in the first 0.3 s printed a 16-82 line KeyboardInterrupt traceback (the imports).
# The signal is sent 0.1-0.3 s after the script's imports start (numpy mapped), not after
# the process starts: under load the interpreter's own start-up took longer than 0.1 s.

def _big_npz(path: Path) -> Path:
    import numpy as np

    n = 20_001
    t = np.linspace(0.0, 20.0, n)
    x = np.zeros((n, 4))
    x[:, 0] = np.exp(-t)
    np.savez(path, t=t, x=x, c_hat=np.zeros((n, 2, 2)), c_true=np.eye(2))
    return path


@pytest.mark.parametrize("delay", [0.1, 0.2, 0.3])
@pytest.mark.parametrize("script", ["paper", "sweep", "compare", "plot"])
def test_an_early_ctrl_c_is_one_line(tmp_path: Path, script: str, delay: float) -> None:
    prog, args = {
        "paper": (PAPER, ["--duration", "60", "--no-record"]),
        "sweep": (SWEEP, ["--n", "500", "--no-progress"]),
        "compare": (COMPARE, ["--gains", str(tmp_path / "g.json")]),
        "plot": (PLOT, [str(_big_npz(tmp_path / "in.npz")), "--out", str(tmp_path / "o")]),
    }[script]
    p = subprocess.Popen([sys.executable, str(prog), *args], cwd=ROOT, text=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    # From the moment the script's own imports run (numpy's extension mapped): a signal
    # before that, in the interpreter's start-up on a loaded machine, is CPython's own
    # one-line "KeyboardInterrupt" with exit 1, before any line of the script exists.
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and p.poll() is None:
        with contextlib.suppress(OSError):
            if "_multiarray_umath" in Path(f"/proc/{p.pid}/maps").read_text():
                break
        time.sleep(0.005)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    try:
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, err
    lines = [ln for ln in err.splitlines() if ln and "no true C" not in ln]
    assert len(lines) == 1 and "interrupted" in lines[0] and "Traceback" not in err, err


@pytest.mark.parametrize("script", ["sweep", "compare", "plot"])
def test_a_ctrl_c_before_the_handlers_is_one_line(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], script: str
) -> None:
    """After the imports and before the run's handlers (the parsing, the preflight)."""

    def interrupted() -> int:
        raise KeyboardInterrupt

    _assert_one_line_130(monkeypatch, capsys, script, interrupted)


def _entry(script: str) -> tuple[Any, Any]:
    """(the module whose run_as_script is the script's entry point, the one whose main it
    calls)."""
    from clfadapt.run import cli as paper_cli

    mod = {"paper": paper_cli, "sweep": sweep_cli,
           "compare": _load(COMPARE, f"compare_{script}"),
           "plot": _load(PLOT, f"plot_{script}")}[script]
    target = {"sweep": sys.modules.get("clfadapt.experiments.sweep_cli"),
              "compare": sys.modules.get("clfadapt.experiments.compare_cli")}.get(script) or mod
    return mod, target


def _assert_one_line_130(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
                         script: str, main: Any) -> None:
    """``main`` as the script's main: its entry point ends with one line and exit 130."""
    mod, target = _entry(script)
    monkeypatch.setattr(target, "main", main)
    # with Dask imported (another test module's, in this process) sweep's entry point ends
    # with os._exit, which would end the test process itself: it is not imported here
    monkeypatch.delitem(sys.modules, "distributed", raising=False)
    with pytest.raises(SystemExit) as exc:
        mod.run_as_script()
    assert exc.value.code == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "interrupted" in err


# ================================================================== item 4
# ``sweep.py --n 1000000000000`` was accepted: 8.7 MB/s more memory, nothing printed.

def _limited() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (8 << 30, 8 << 30))


@pytest.mark.parametrize("extra", [[], ["--parquet", "t.parquet"], ["--bench-workers", "1,2"]])
def test_a_sweep_too_big_for_memory_is_refused_before_allocating(
        tmp_path: Path, extra: list[str]) -> None:
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, str(SWEEP), "--n", "1000000000000",
                            "--no-progress", *extra], capture_output=True, text=True,
                           timeout=60, cwd=tmp_path, preexec_fn=_limited,
                           env={**os.environ, "PYTHONPATH": str(ROOT)})
    except subprocess.TimeoutExpired:
        pytest.fail("still running after 60 s")
    assert p.returncode == 2, p.stderr[-2000:]
    line = _one_error_line(p.stderr, "sweep.py")
    assert "--n 1000000000000" in line and "memory" in line and "use --n" in line
    assert time.perf_counter() - t0 < 30 and list(tmp_path.iterdir()) == []


def test_the_size_check_uses_the_available_memory(monkeypatch: pytest.MonkeyPatch) -> None:
    import clfadapt.io.memory as memory
    from clfadapt.errors import ConfigurationError
    from clfadapt.experiments import sweep as S

    monkeypatch.setattr(memory, "available_bytes", lambda: 1e9)
    S.check_size(100_000)  # 600 MB of 1 GB
    with pytest.raises(ConfigurationError, match=r"use --n 150000 or less"):
        S.check_size(200_000)


# ================================================================== items 5 and 10
# ``--resume`` dropped columns; a resumed table with a null seed was a traceback.

def _reference_table(tmp_path: Path) -> tuple[Path, list[str]]:
    table = tmp_path / "t.parquet"
    args = ["--n", "3", "--duration", "1", "--workers", "1", "--no-progress",
            "--reference", "circle:1,1", "--parquet", str(table)]
    assert _sweep(args) == 0
    return table, args


def test_resume_refuses_a_table_that_lost_the_reference_columns(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The resumed table lacked rms_x1_mm, max_x1_mm and settle_x1_2pct_s for every row, the
    new ones included (36 columns became 33), with exit 0."""
    pq = pytest.importorskip("pyarrow.parquet")
    table, args = _reference_table(tmp_path)
    full = pq.read_table(table)
    assert full.num_columns == 36
    lost = ["rms_x1_mm", "max_x1_mm", "settle_x1_2pct_s"]
    part = full.drop(lost).slice(0, 2).replace_schema_metadata(full.schema.metadata)
    pq.write_table(part, table)
    before = table.read_bytes()
    capsys.readouterr()
    assert _sweep([*args, "--resume"]) == 2
    line = _one_error_line(capsys.readouterr().err, "sweep.py")
    assert all(c in line for c in lost) and table.read_bytes() == before


def test_resume_keeps_every_column(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    table, args = _reference_table(tmp_path)
    full = pq.read_table(table)
    pq.write_table(full.slice(0, 1).replace_schema_metadata(full.schema.metadata), table)
    assert _sweep([*args, "--resume"]) == 0
    again = pq.read_table(table)
    assert again.schema == full.schema and str(again.to_pydict()) == str(full.to_pydict())


def test_a_first_case_that_raised_keeps_the_reference_columns() -> None:
    """The optional columns came from the first row: a case that raised (no figures of the
    position) dropped them for every row."""
    pytest.importorskip("pyarrow")
    from clfadapt.experiments import sweep as S
    from clfadapt.experiments import sweep_table as ST

    cfg = S.make_config("ode", duration=0.2, reference="circle:1,1")
    good, _ = S.simulate_case(1, S.case_seed(0, 1), cfg)
    bad = {**good, "index": 0, "seed": S.case_seed(0, 0), "status": "error",
           "message": "boom", "settled": False}
    for k in ("rms_x1_mm", "max_x1_mm", "settle_x1_2pct_s"):
        del bad[k]
    table = ST.to_table([good, bad], ST.settings(cfg, 2, 0, "single"))
    cols = table.to_pydict()
    assert cols["rms_x1_mm"][1] == good["rms_x1_mm"]
    assert math.isnan(cols["rms_x1_mm"][0])  # the case that raised


@pytest.mark.parametrize("col", ["seed", "index", "status"])
def test_resume_refuses_a_table_with_a_null_key(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], col: str) -> None:
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    table = tmp_path / "t.parquet"
    args = ["--n", "2", "--duration", "0.1", "--workers", "1", "--no-progress",
            "--parquet", str(table)]
    assert _sweep(args) == 0
    full = pq.read_table(table)
    i = full.schema.get_field_index(col)
    values = full.column(col).to_pylist()
    values[0] = None
    pq.write_table(full.set_column(i, full.schema.field(col),
                                   pa.array(values, full.schema.field(col).type)), table)
    before = table.read_bytes()
    capsys.readouterr()
    assert _sweep([*args, "--resume"]) == 2
    line = _one_error_line(capsys.readouterr().err, "sweep.py")
    assert f"without a {col}" in line and table.read_bytes() == before


# ================================================================== item 13
# Silent no-ops and misleading lines.

@pytest.mark.parametrize(("args", "what"), [
    (["--plant", "manipulator", "--fault", "motor1:off@99"], "--fault motor1:off@99"),
    (["--fault-nan-at", "99"], "--fault-nan-at 99"),
    (["--plant", "manipulator", "--fault", "motor2:gain=0.5@1"], "--fault motor2:gain=0.5@1"),
])
def test_a_fault_after_the_end_of_the_run_is_a_note(
        capsys: pytest.CaptureFixture[str], args: list[str], what: str) -> None:
    assert _paper([*args, "--duration", "1", "--no-record"]) == 0
    err = capsys.readouterr().err
    notes = [ln for ln in err.splitlines() if ln.startswith("paper.py: note: ")]
    assert len(notes) == 1 and what in notes[0] and "never acts" in notes[0], err


def test_a_fault_within_the_run_has_no_note(capsys: pytest.CaptureFixture[str]) -> None:
    assert _paper(["--plant", "manipulator", "--fault", "motor1:off@0.05",
                   "--duration", "0.1", "--no-record"]) == 0
    assert "note" not in capsys.readouterr().err


@pytest.mark.parametrize(("args", "match"), [
    (["--rms-window", "0.0001,0.0002"], "holds no sample"),
    (["--plant", "manipulator", "--fault", "motor1:off@0.5", "--fault", "motor2:off@0.6"],
     "2 of the 3 motors fail"),
    (["--plant", "manipulator", "--fault", "motor1:off@0.5", "--fault", "motor2:stuck@0.1",
      "--fault", "motor3:off@0.2"], "3 of the 3 motors fail"),
    (["--plant", "mujoco", "--fault", "motor1:off@0.5"], "1 of the 2 motors fail"),
    (["--plant", "manipulator", "--encoder", "9223372036854775807"], "at most 2**53"),
])
def test_runs_that_would_mislead_are_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], match: str
) -> None:
    """A nan RMS; faults leaving fewer than two healthy motors under --fault-mode none ran
    to exit 0 (the README refuses them); 2**63 - 1 counts were "malformed"."""
    assert _paper([*args, "--duration", "1", "--out", str(tmp_path / "r.rrd")]) == 2
    assert match in _one_error_line(capsys.readouterr().err, "paper.py")
    assert list(tmp_path.iterdir()) == []


def test_a_window_with_one_sample_runs(capsys: pytest.CaptureFixture[str]) -> None:
    assert _paper(["--rms-window", "0.0005,0.001", "--duration", "0.1", "--no-record"]) == 0
    assert "nan" not in capsys.readouterr().out


@pytest.mark.parametrize("plant", ["manipulator", "mujoco"])
def test_an_rk4_model_on_a_registered_plant_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], plant: str) -> None:
    """It ran as Euler (mj_step1/mj_step2), without a note: the same final |x| as Euler."""
    name = {"manipulator": "planar_pm", "mujoco": "paper_plant"}[plant]
    xml = (ROOT / "models" / name / f"{name}.xml").read_text()
    assert 'integrator="Euler"' in xml
    model = tmp_path / f"{name}.xml"
    model.write_text(xml.replace('integrator="Euler"', 'integrator="RK4"'))
    assert _paper(["--plant", plant, "--model", str(model), "--duration", "0.1",
                   "--out", str(tmp_path / "r.rrd")]) == 2
    line = _one_error_line(capsys.readouterr().err, "paper.py")
    assert "integrator RK4" in line and "Euler" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == [model.name]


@pytest.mark.parametrize("c_true", ["nan,1,2,3", "1,inf,2,3"])
def test_plot_paper_refuses_a_true_c_that_is_not_finite(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], c_true: str) -> None:
    plot = _load(PLOT, "plot_r3_c")
    src = _big_npz(tmp_path / "in.npz")
    assert _call(plot.main, [str(src), "--out", str(tmp_path / "o"), "--c-true", c_true]) == 2
    assert "finite" in _one_error_line(capsys.readouterr().err, "plot_paper.py")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.npz"]


# ================================================================== item 10: --gains files
# A --gains file that is JSON of the wrong shape was a traceback.

def _gains_with(fix: dict[str, object]) -> dict[str, object]:
    from clfadapt.experiments import compare as CMP

    peer = {"scale": 1.0, "peak": 1.0, "ratio": 1.0, "gains": "g", **fix}
    return {"fingerprint": CMP.fingerprint(),
            "plants": {"ode": {"target_peak": 1.0, "peers": {n: peer for n in CMP.TUNED}}}}


@pytest.mark.parametrize(("content", "match"), [
    ([1, 2], "a JSON list"),
    ({"plants": {"ode": []}}, "plants.ode is not an object"),
    ("scale", "a JSON str"),
    (None, ".scale is not a number"),
])
def test_compare_refuses_gains_of_the_wrong_shape(tmp_path: Path, content: object,
                                                  match: str) -> None:
    import json

    gains = tmp_path / "g.json"
    text = json.dumps(_gains_with({"scale": "big"}) if content is None else content)
    gains.write_text(text)
    p = _script(COMPARE, "--plants", "ode", "--cases", "C1", "--deltas", "0,0",
                "--duration", "0.1", "--gains", str(gains), timeout=300)
    assert p.returncode == 2, p.stderr[-3000:]
    line = _one_error_line(p.stderr, "compare_controllers.py")
    assert match in line and "--force" in line
    assert gains.read_text() == text and sorted(tmp_path.iterdir()) == [gains]


def test_gains_of_the_wrong_shape_are_retuned_when_read(tmp_path: Path) -> None:
    import json

    from clfadapt.experiments import compare as CMP

    gains = tmp_path / "g.json"
    gains.write_text(json.dumps({"plants": {"ode": []}}))
    notes: list[str] = []
    assert CMP.tuned_gains([], gains, notes=notes) == {}
    assert any("was not one" in n for n in notes)
    assert CMP.cache_problem(_gains_with({})) is None


def _set_name_interrupted() -> None:
    """What CPython 3.11 raises when a Ctrl-C lands in a class's ``__set_name__`` during an
    import (matplotlib's, seen in CI): a RuntimeError caused by the KeyboardInterrupt."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as ki:
        raise RuntimeError("Error calling __set_name__") from ki


@pytest.mark.parametrize("script", ["paper", "sweep", "compare", "plot"])
def test_a_ctrl_c_wrapped_by_an_import_is_one_line(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], script: str
) -> None:
    """A Ctrl-C that an import turned into a RuntimeError is an interrupt too (one line, 130);
    any other error still propagates."""
    from clfadapt.io.cli import from_ctrl_c

    _assert_one_line_130(monkeypatch, capsys, script, _set_name_interrupted)
    mod, target = _entry(script)

    def broken() -> int:
        raise RuntimeError("not a Ctrl-C")

    monkeypatch.setattr(target, "main", broken)
    with pytest.raises(RuntimeError, match="not a Ctrl-C"):
        mod.run_as_script()
    assert not from_ctrl_c(ValueError()) and from_ctrl_c(KeyboardInterrupt())


def test_a_ctrl_c_among_the_submissions_does_not_run_the_rest(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A signal while the pool's tasks are submitted (its workers forking: CI's early Ctrl-C
    of sweep.py hung 60 s there) cancels what was queued: the sweep raises at once instead of
    leaving the pool's exit to run every case."""
    import concurrent.futures as cf
    import time as _time

    from clfadapt.experiments import sweep as sw

    real = cf.ProcessPoolExecutor.submit
    calls = {"n": 0}

    def submit(self: object, *a: object, **k: object) -> object:
        calls["n"] += 1
        if calls["n"] == 200:  # the last of the 200 chunks: 199 queued before it
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(cf.ProcessPoolExecutor, "submit", submit)
    cfg = sw.make_config("ode", duration=20.0)
    t0 = _time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        sw.run_cases(cfg, 400, 0, workers=2, chunksize=2, progress=False)
    assert _time.perf_counter() - t0 < 10.0  # 400 cases of 20 s would take minutes
