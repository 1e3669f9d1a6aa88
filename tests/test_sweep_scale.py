"""Sweeps at scale: the batched loop inside a sweep, the Parquet table (round trip, atomic
writes, resume after an interruption, in process and through the command line), Dask (the same
table as the process pool on a 2-worker LocalCluster; a killed worker loses nothing), the
replay to .rrd, the pictures, and the command line's bad input."""

from __future__ import annotations

import importlib.util
import logging
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.experiments import sweep as S
from clfadapt.experiments import sweep_scale as SS
from clfadapt.experiments import sweep_table as ST

pq = pytest.importorskip("pyarrow.parquet")

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "sweep.py"
CFG = S.make_config("ode", duration=2.0, dt=0.01)  # 200 RK4 steps a case
SEED = 11


@pytest.fixture(scope="module")
def reference() -> dict[str, Any]:
    """Today's sweep (run_sweep, in process) of 24 cases: what every engine must give."""
    return S.run_sweep(CFG, 24, SEED, workers=1, progress=False)


def _same_table(a_path: Path, b_path: Path) -> bool:
    """Two Parquet files hold the same table: schema with metadata, and every value (NaN
    equal to NaN, which pyarrow's Table.equals does not grant)."""
    a, b = pq.read_table(a_path), pq.read_table(b_path)

    def norm(t: Any) -> dict[str, list[Any]]:
        return {k: [None if isinstance(v, float) and math.isnan(v) else v for v in col]
                for k, col in t.to_pydict().items()}

    return a.schema.equals(b.schema, check_metadata=True) and norm(a) == norm(b)


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("sweep_script_scale", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ------------------------------------------------------------------ the batched loop

def test_batched_sweep_matches_the_single_runs(reference: dict[str, Any],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = S.make_config("ode", duration=13.0, dt=0.01)  # long enough for some to settle
    single = S.run_sweep(cfg, 8, 0, workers=1, progress=False)
    small = SS.run(cfg, 8, 0, SS.Plan(workers=2, batch=True), progress=False)
    assert small["workers"] == 1  # 8 cases: a second worker would only repeat the fixed cost
    monkeypatch.setattr(SS, "MIN_BATCH_PER_WORKER", 4)  # the pool's path, on 8 cases
    batch = SS.run(cfg, 8, 0, SS.Plan(workers=2, batch=True), progress=False)
    assert batch["workers"] == 2 and small["cases"] == batch["cases"]
    assert batch["counts"] == single["counts"] and single["counts"]["settled"] > 0
    for a, b in zip(single["cases"], batch["cases"], strict=True):
        assert set(a) == set(b)
        for k, v in a.items():
            if isinstance(v, float):
                assert abs(b[k] - v) <= 1e-12 * max(1.0, abs(v)), (a["index"], k)
            else:
                assert b[k] == v, (a["index"], k)


def test_a_small_batched_manipulator_sweep_keeps_every_worker(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The manipulator's (and an arm's) batched loop is one compiled run per case, whose cost
    grows with every case: a 40-case batched sweep on 2 workers keeps both (issue 25's
    realism bench ran on one: 0.35 of the bare engine's cases a minute, 0.59 on two); the ODE
    plant's numpy batch keeps the one-worker floor below MIN_BATCH_PER_WORKER."""
    assert not SS.vectorized(S.make_config("manipulator"))
    assert SS.vectorized(S.make_config("ode"))
    seen: list[int] = []
    real = SS.engines.make_engine

    def spy(workers: int, *a: Any, **kw: Any) -> Any:
        seen.append(workers)
        return real(workers, *a, **kw)

    monkeypatch.setattr(SS.engines, "make_engine", spy)
    monkeypatch.setattr(SS.sweep_batch, "run_batch_chunk", _records_only)
    for plant, want in (("manipulator", 2), ("ode", 1)):
        cfg = S.make_config(plant, duration=0.05)
        with pytest.raises(_Stop):
            SS.run(cfg, 40, 0, SS.Plan(workers=2, batch=True), progress=False)
        assert seen[-1] == want, plant


class _Stop(Exception):
    pass


def _records_only(cfg: Any, items: Any) -> list[dict[str, Any]]:
    raise _Stop  # the engine was made: the worker count is what the test reads


def test_batch_splits_into_tasks() -> None:
    items = list(enumerate(range(10_000)))
    tasks, size = SS.split_tasks(items, SS.Plan(batch=True), workers=2)
    assert size == 2500 and [len(t) for t in tasks] == [2500] * 4  # <= 4096, all busy
    tasks, size = SS.split_tasks(items[:300], SS.Plan(batch=True), workers=2)
    assert [len(t) for t in tasks] == [150, 150]
    assert [item for t in tasks for item in t] == items[:300]


# ------------------------------------------------------------------ Parquet

def _mixed_records(reference: dict[str, Any]) -> list[dict[str, Any]]:
    """Real records, with one made settled, one an error and one diverged."""
    recs = [dict(r) for r in reference["cases"][:5]]
    recs[1].update(settled=True, settle_2pct_s=1.5)
    recs[2].update(status="error", message="SingularConfigurationError: near (at x.py:1)",
                   settled=False, **{k: None for k in S.METRIC_KEYS[1:]})
    recs[3].update(status="diverged", message="state diverged at t = 1.2 s", final_norm=None)
    return recs


def test_the_table_round_trips(reference: dict[str, Any], tmp_path: Path) -> None:
    recs = _mixed_records(reference)
    meta = ST.settings(CFG, 5, SEED, "single")
    path = tmp_path / "sub" / "t.parquet"
    ST.write_table(path, reversed(recs), meta)
    assert sorted(p.name for p in path.parent.iterdir()) == ["t.parquet"]  # no temp file left
    got_meta, table = ST.read_table(path)
    assert got_meta == meta
    assert ST.from_table(table) == recs
    cols = table.to_pydict()
    assert cols["index"] == [0, 1, 2, 3, 4]
    assert cols["seed"] == S.case_seeds(SEED, 5)
    assert cols["settle_2pct_s"][1] == 1.5
    assert all(math.isnan(v) for i, v in enumerate(cols["settle_2pct_s"]) if i != 1)
    assert cols["status"] == ["completed", "completed", "error", "diverged", "completed"]
    for i, r in enumerate(recs):
        C = np.array(r["params"]["C"])
        eig = min(np.linalg.eigvals((C + C.T) / 2).real)  # independent of eigvalsh
        assert cols["min_eig_sym_C"][i] == pytest.approx(eig, abs=1e-12)
        assert cols["x0_norm"][i] == pytest.approx(math.hypot(*r["params"]["x0"]), rel=1e-15)
        kind = r["params"]["delta"]["kind"]
        assert cols["delta_kind"][i] == kind
        assert math.isnan(cols["d1"][i]) == (kind != "const")
        assert math.isnan(cols["omega1"][i]) == (kind != "sin")


def test_a_failed_write_keeps_the_old_table(reference: dict[str, Any], tmp_path: Path) -> None:
    path = tmp_path / "t.parquet"
    meta = ST.settings(CFG, 5, SEED, "single")
    ST.write_table(path, reference["cases"][:2], meta)
    before = path.read_bytes()
    bad = dict(reference["cases"][2], iae="not a number")
    with pytest.raises(ValueError):
        ST.write_table(path, [*reference["cases"][:2], bad], meta)
    assert path.read_bytes() == before and len(list(tmp_path.iterdir())) == 1


def test_resume_after_an_interruption_ends_with_the_same_table(
        reference: dict[str, Any], tmp_path: Path) -> None:
    full, part = tmp_path / "full.parquet", tmp_path / "part.parquet"
    rep = SS.run(CFG, 24, SEED, SS.Plan(workers=1, chunksize=3, parquet=full), progress=False)
    assert S.deterministic_part(rep) == S.deterministic_part(reference)
    seen: list[int] = []

    def ctrl_c(recs: list[dict[str, Any]], engine: object) -> None:
        seen.extend(r["index"] for r in recs)
        if len(seen) == 9:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        SS.run(CFG, 24, SEED, SS.Plan(workers=1, chunksize=3, parquet=part,
                                      checkpoint_s=1e9), progress=False, on_task=ctrl_c)
    assert pq.read_table(part).column("index").to_pylist() == list(range(9))
    seen.clear()
    again = SS.run(CFG, 24, SEED, SS.Plan(workers=2, chunksize=3, parquet=part, resume=True),
                   progress=False, on_task=lambda recs, e: seen.extend(r["index"] for r in recs))
    assert sorted(seen) == list(range(9, 24))  # the done cases were skipped
    assert _same_table(part, full)
    assert S.deterministic_part(again) == S.deterministic_part(reference)
    with pytest.raises(ConfigurationError, match=r"other settings: config.duration 2.0"):
        SS.run(S.make_config("ode", duration=3.0, dt=0.01), 24, SEED,
               SS.Plan(parquet=part, resume=True), progress=False)
    with pytest.raises(ConfigurationError, match=r"other settings: loop 'single'"):
        SS.run(CFG, 24, SEED, SS.Plan(parquet=part, resume=True, batch=True), progress=False)


def test_ctrl_c_then_resume_on_the_command_line(reference: dict[str, Any],
                                                tmp_path: Path) -> None:
    table = tmp_path / "cli.parquet"
    args = [sys.executable, str(SCRIPT), "--n", "24", "--seed", str(SEED), "--duration", "2",
            "--dt", "0.01", "--workers", "1", "--chunksize", "1", "--no-progress",
            "--parquet", str(table), "--checkpoint-s", "0"]
    slow = [*args[:3], "400", *args[4:]]  # the same first cases; n differs, so not resumable
    proc = subprocess.Popen(slow, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT)
    deadline = time.monotonic() + 60
    while not table.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    rows = pq.read_table(table).column("index").to_pylist()
    assert 0 < len(rows) < 400 and rows == list(range(len(rows)))
    done = subprocess.run([*slow, "--resume", "--n", "24"], capture_output=True, text=True,
                          cwd=ROOT, timeout=60)
    assert done.returncode == 2 and "other settings: n 400 (now 24)" in done.stderr
    first = ST.from_table(pq.read_table(table))[:24]  # n is not in a case: the same cases
    assert first == reference["cases"][:len(first)]
    table.unlink()
    ok = subprocess.run([*args, "--resume"], capture_output=True, text=True, cwd=ROOT,
                        timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert ST.from_table(pq.read_table(table)) == reference["cases"]


# ------------------------------------------------------------------ Dask

def test_dask_local_cluster_gives_the_same_table(reference: dict[str, Any],
                                                 tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    pool, dask = tmp_path / "pool.parquet", tmp_path / "dask.parquet"
    a = SS.run(CFG, 24, SEED, SS.Plan(workers=2, parquet=pool), progress=False)
    b = SS.run(CFG, 24, SEED, SS.Plan(workers=2, scheduler="local", parquet=dask),
               progress=False)
    assert b["workers"] == 2
    assert S.deterministic_part(a) == S.deterministic_part(b) == S.deterministic_part(reference)
    assert _same_table(pool, dask)


def test_a_killed_dask_worker_loses_nothing(reference: dict[str, Any]) -> None:
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.CRITICAL)
    killed: list[int] = []

    def kill_one(recs: list[dict[str, Any]], engine: Any) -> None:
        if killed:
            return
        pids = engine.worker_pids()
        busy = [a for a, keys in engine.client.processing().items() if keys and a in pids]
        victim = pids[busy[0] if busy else next(iter(pids))]
        os.kill(victim, signal.SIGKILL)
        killed.append(victim)

    try:
        rep = SS.run(CFG, 24, SEED, SS.Plan(workers=2, scheduler=cluster.scheduler_address,
                                            chunksize=1), progress=False, on_task=kill_one)
    finally:
        cluster.close()
    assert killed
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    assert [c["index"] for c in rep["cases"]] == list(range(24))
    assert S.deterministic_part(rep) == S.deterministic_part(reference)


# ------------------------------------------------------------------ replay, pictures

def test_replay_records_one_case(reference: dict[str, Any], tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    from clfadapt.io.recording import read_recording

    case = reference["cases"][4]
    out = tmp_path / "case.rrd"
    assert _script().main(["--replay", str(case["seed"]), "--duration", "2", "--dt", "0.01",
                           "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"recording {out}" in text and f"peak_tau = {case['peak_tau']}" in text
    chans = read_recording(out)
    t, x = chans["state/position/x"]
    assert t.size == 201 and x[0] == pytest.approx(case["params"]["x0"][0])


def test_plot_sweep_draws_the_pictures(reference: dict[str, Any], tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    table = tmp_path / "t.parquet"
    recs = _mixed_records(reference) + reference["cases"][5:]
    ST.write_table(table, recs, ST.settings(CFG, 24, SEED, "single"))
    spec = importlib.util.spec_from_file_location("plot_sweep", ROOT / "scripts" /
                                                  "plot_sweep.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main([str(table), "--out", str(tmp_path / "figs"), "--bins", "4x3"]) == 0
    for name in ("settle_hist.png", "robustness_map.png", "worst_cases.md"):
        assert (tmp_path / "figs" / name).stat().st_size > 500, name
    md = (tmp_path / "figs" / "worst_cases.md").read_text()
    assert f"| slowest | {recs[1]['seed']} | 1 | settles in 1.500 s |" in md
    assert f"--replay {recs[2]['seed']} --out" in md and "diverged" in md
    from clfadapt.experiments.sweep_plots import bin_map

    m = bin_map(pq.read_table(table), bins=(4, 3))
    assert m.count.sum() == 24 and np.nansum(m.success * m.count) == 1  # one settled
    assert mod.main([str(table), "--out", str(tmp_path), "--x", "nope"]) == 2


# ------------------------------------------------------------------ bad input

@pytest.mark.parametrize("args", [
    ("--n", "0"), ("--n", "-1"), ("--workers", "0"), ("--resume",),
    ("--batch", "--plant", "mujoco"), ("--scheduler", "nowhere"),
    ("--scheduler", "tcp://127.0.0.1:99999"), ("--out", "x.rrd"),
    ("--batch", "--replay", "3"),
])
def test_bad_input_exits_2_with_one_line(args: tuple[str, ...],
                                         capsys: pytest.CaptureFixture[str]) -> None:
    assert _script().main([*args, "--duration", "1"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith("sweep.py: error:")


def test_bad_places_and_schedulers_exit_2_fast(tmp_path: Path, reference: dict[str, Any],
                                               capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    plain = tmp_path / "plain"
    plain.write_text("x")
    other = tmp_path / "other.parquet"
    ST.write_table(other, reference["cases"][:2], ST.settings(CFG, 24, SEED + 1, "single"))
    monkeypatch.delenv("DASK_SCHEDULER_ADDRESS", raising=False)
    cases = [
        (["--parquet", str(plain / "t.parquet")], "is not a directory"),
        (["--parquet", str(tmp_path)], "is a directory"),
        (["--parquet", str(other), "--resume", "--n", "24", "--seed", str(SEED), "--dt",
          "0.01", "--duration", "2"], "other settings: seed 12 (now 11)"),
        (["--scheduler"], "needs $DASK_SCHEDULER_ADDRESS"),
    ]
    if importlib.util.find_spec("distributed") is not None:
        cases.append((["--scheduler", "tcp://127.0.0.1:1"], "cannot reach the Dask scheduler"))
    for args, what in cases:
        t0 = time.monotonic()
        assert _script().main([*args, "--no-progress"]) == 2, args
        assert time.monotonic() - t0 < 10.0, args
        out, err = capsys.readouterr()
        assert out == "" and len(err.strip().splitlines()) == 1 and what in err, (args, err)
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:1")
    from clfadapt.experiments.engines import check_scheduler

    assert check_scheduler("") == "tcp://127.0.0.1:1"


def test_a_full_disk_during_a_sweep_loses_nothing_and_says_so_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
        ) -> None:
    """Issue 27 item 3: a checkpoint that hits ENOSPC stopped the sweep with a traceback
    (and could hang the pool's exit); now the sweep goes on, says so once, and a final
    write that fails too is a one-line table_error with the previous table unchanged."""
    import errno

    table = tmp_path / "t.parquet"
    real = ST.write_table
    calls = {"n": 0}

    def full_after_one(path: Any, records: Any, meta: Any) -> None:
        calls["n"] += 1
        if calls["n"] > 1:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        real(path, records, meta)

    monkeypatch.setattr(SS.sweep_table, "write_table", full_after_one)
    rep = SS.run(CFG, 12, SEED, SS.Plan(workers=1, chunksize=2, parquet=table,
                                        checkpoint_s=0.0), progress=False)
    err = capsys.readouterr().err
    assert err.count("checkpoint of") == 1 and "No space left on device" in err
    assert "the previous table is unchanged" in rep["table_error"]
    assert calls["n"] >= 3  # checkpoints kept trying, then the final write
    _, kept = ST.read_table(table)
    assert 0 < kept.num_rows < 12  # the one checkpoint that made it
    monkeypatch.setattr(SS.sweep_table, "write_table", real)
    done = SS.run(CFG, 12, SEED, SS.Plan(workers=1, chunksize=2, parquet=table, resume=True),
                  progress=False)
    assert "table_error" not in done and ST.read_table(table)[1].num_rows == 12


def test_a_table_replaced_by_a_folder_mid_sweep_is_named_as_such(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
        ) -> None:
    """Issue 27 item 3, its second case: the table replaced by a directory mid-sweep. The
    final error says what is in its place and does not tell the user to free space."""
    table = tmp_path / "t.parquet"
    real = ST.write_table
    calls = {"n": 0}

    def folder_after_one(path: Any, records: Any, meta: Any) -> None:
        calls["n"] += 1
        if calls["n"] == 2:
            os.remove(path)
            os.mkdir(path)
        real(path, records, meta)

    monkeypatch.setattr(SS.sweep_table, "write_table", folder_after_one)
    rep = SS.run(CFG, 8, SEED, SS.Plan(workers=1, chunksize=2, parquet=table,
                                       checkpoint_s=0.0), progress=False)
    err = capsys.readouterr().err
    assert err.count("checkpoint of") == 1
    assert "something that is not a table is in its place" in rep["table_error"]
    assert "make the path writable" in rep["table_error"]
    assert "free space" not in rep["table_error"]
    assert table.is_dir()
