"""Sweep tables pinned (issue 19): the Parquet table is written atomically (a crash inside the
writer leaves the old table and no stray file), a resume accepts exactly the sweep's (index,
seed) pairs, a periodic checkpoint holds every case done so far, and the realism knobs are
drawn from and seeded by each case's own seed (the documented stream, by hand)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.experiments import sweep as S
from clfadapt.experiments import sweep_scale as SS
from clfadapt.experiments import sweep_table as ST

pq = pytest.importorskip("pyarrow.parquet")

CFG = S.make_config("ode", duration=0.05, dt=5e-3)  # 10 RK4 steps a case
SEED = 7
_recs: list[dict[str, Any]] = []


def _records(n: int = 4) -> list[dict[str, Any]]:
    if len(_recs) < n:
        _recs[:] = [S.simulate_case(i, s, CFG)[0] for i, s in enumerate(S.case_seeds(SEED, n))]
    return [dict(r) for r in _recs[:n]]


def test_a_crash_inside_the_writer_keeps_the_old_table(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "t.parquet"
    meta = ST.settings(CFG, 4, SEED, "single")
    ST.write_table(path, _records(2), meta)
    before = path.read_bytes()
    seen: list[Path] = []
    real = pq.write_table

    def crash(table: Any, where: Any, *a: Any, **kw: Any) -> None:
        # the writer hands pyarrow a path or an open file (io/outputs.atomic_write's)
        if hasattr(where, "write"):
            seen.extend(p for p in tmp_path.iterdir() if p.name != "t.parquet")
            where.write(b"half a table")
            where.flush()
        else:
            seen.append(Path(where))
            Path(where).write_bytes(b"half a table")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pq, "write_table", crash)
    with pytest.raises(OSError):
        ST.write_table(path, _records(4), meta)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.parquet"]
    assert seen[0] != path and seen[0].parent == path.parent  # a temporary file beside it
    monkeypatch.setattr(pq, "write_table", real)
    ST.write_table(path, _records(4), meta)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.parquet"]
    assert [r["index"] for r in ST.resume_records(path, meta)] == [0, 1, 2, 3]


@pytest.mark.parametrize("change", ["index-n", "index-neg", "seed", "duplicate", "none",
                                    "last"])
def test_resume_accepts_only_the_sweeps_cases(change: str, tmp_path: Path) -> None:
    """Rows must be (i, case_seed(S, i)) with 0 <= i < n, each once."""
    n = 4
    recs = _records(n)
    meta = ST.settings(CFG, n, SEED, "single")
    seeds = S.case_seeds(SEED, n)
    rows = recs[:3]
    if change == "index-n":
        rows[2] = dict(rows[2], index=n, seed=S.case_seed(SEED, n))
    elif change == "index-neg":
        rows[2] = dict(rows[2], index=-1)
    elif change == "seed":
        rows[2] = dict(rows[2], seed=seeds[2] ^ 1)
    elif change == "duplicate":
        rows[2] = dict(rows[1])
    elif change == "last":
        rows = [recs[n - 1]]  # the last case alone is fine
    path = tmp_path / "t.parquet"
    ST.write_table(path, rows, meta)
    if change in ("none", "last"):
        got = ST.resume_records(path, meta)
        assert [(r["index"], r["seed"]) for r in got] == [(r["index"], r["seed"]) for r in rows]
        return
    with pytest.raises(ConfigurationError, match="not a case of this sweep"):
        ST.resume_records(path, meta)


def test_resume_refuses_other_settings(tmp_path: Path) -> None:
    path = tmp_path / "t.parquet"
    ST.write_table(path, _records(2), ST.settings(CFG, 4, SEED, "single"))
    with pytest.raises(ConfigurationError, match=r"seed 7 \(now 8\)"):
        ST.resume_records(path, ST.settings(CFG, 4, 8, "single"))
    assert ST.resume_records(tmp_path / "none.parquet", ST.settings(CFG, 4, 8, "single")) == []


def test_a_periodic_checkpoint_holds_every_case_done_so_far(tmp_path: Path) -> None:
    """checkpoint_s = 0, one case a task: when task k ends, the table on disk holds the
    cases of tasks 1..k-1 (on_task runs before the checkpoint of its task), all of them."""
    path = tmp_path / "t.parquet"
    n = 4
    on_disk: list[list[int]] = []

    def look(recs: list[dict[str, Any]], engine: Any) -> None:
        on_disk.append(sorted(r["index"] for r in ST.from_table(pq.read_table(path)))
                       if path.exists() else [])

    plan = SS.Plan(workers=1, chunksize=1, parquet=path, checkpoint_s=0.0)
    rep = SS.run(CFG, n, SEED, plan, progress=False, on_task=look)
    assert on_disk == [[], [0], [0, 1], [0, 1, 2]]
    final = ST.from_table(pq.read_table(path))
    assert [r["index"] for r in final] == list(range(n))
    assert [r["seed"] for r in final] == S.case_seeds(SEED, n)
    assert len(rep["cases"]) == n
    # a long interval: no checkpoint before the end
    on_disk.clear()
    path.unlink()
    SS.run(CFG, n, SEED, SS.Plan(workers=1, chunksize=1, parquet=path, checkpoint_s=1e6),
           progress=False, on_task=look)
    assert on_disk == [[], [], [], []]


# -- realism: each case's seed ---------------------------------------------------------------
def _by_hand(seed: int, T: float) -> dict[str, Any]:
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7265616C]))
    u = rng.uniform(size=4)
    motor = int(rng.integers(1, 4))
    t_fault = float(rng.uniform(min(2.0, T / 2.0), T / 2.0))
    kg, t_pay = float(rng.uniform(0.0, 1.0)), float(rng.uniform(0.0, T))
    pct = float(rng.uniform(0.0, 20.0))
    return {"fault": f"motor{motor}:off@{t_fault!r}" if u[0] < 0.5 else None,
            "noise": [1e-5, 1e-3] if u[1] < 0.5 else None,
            "payload": [kg, t_pay] if u[2] < 1 / 3 else None,
            "model_error": pct if u[3] < 1 / 3 else None}


def test_realism_draws_and_seeds_come_from_the_case_seed(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    cfg = S.make_config("manipulator", duration=6.0, realism=True)
    seen: list[Any] = []

    def capture(sc: Any, sink: Any = None, **kw: Any) -> Any:
        seen.append(sc)  # the view: a fresh copy of the model parsed once (issue 25)
        assert kw["view"].model is not S.parsed_model("manipulator")
        raise RuntimeError("not run")

    monkeypatch.setattr(S.scenarios, "run", capture)
    seeds = S.case_seeds(5, 10)
    kinds = set()
    for i, s in enumerate(seeds):
        rec, res = S.simulate_case(i, s, cfg)
        assert res is None and rec["status"] == "error"
        assert rec["realism"] == _by_hand(s, 6.0)
        sc = seen[-1]
        assert sc.seed == s
        k = rec["realism"]
        assert sc.faults == ((k["fault"],) if k["fault"] else ())
        assert sc.noise == (None if k["noise"] is None else tuple(k["noise"]))
        assert sc.payload == (None if k["payload"] is None else tuple(k["payload"]))
        assert sc.model_error == (k["model_error"] or 0.0)
        kinds.update(name for name, v in k.items() if v is not None)
    assert kinds == {"fault", "noise", "payload", "model_error"}  # every knob was exercised


# -- tasks, the batched records, the table's derived columns, the map ------------------------
def test_tasks_by_hand() -> None:
    items = [(i, 100 + i) for i in range(10)]
    tasks, size = SS.split_tasks(items, SS.Plan(batch=True), 3)
    assert size == 4 and [len(t) for t in tasks] == [4, 4, 2]  # ceil(10 / 3) = 4 per worker
    tasks, size = SS.split_tasks(items, SS.Plan(), 1)
    assert size == 1 and len(tasks) == 10  # max(1, 10 // 16)
    assert S.default_chunksize(640, 2) == 20
    tasks, size = SS.split_tasks(items, SS.Plan(chunksize=3), 2)
    assert [t[0][0] for t in tasks] == [0, 3, 6, 9] and size == 3
    assert SS.split_tasks([], SS.Plan(), 2) == ([], 1)


def test_batched_records_are_the_single_runs_with_the_sweeps_gamma() -> None:
    from clfadapt.experiments import sweep_batch as SB

    cfg = S.make_config("ode", duration=0.05, dt=5e-3, gamma=3.0)
    items = list(enumerate(S.case_seeds(4, 3)))
    got = SB.run_batch_chunk(cfg, items)
    for rec, (i, s) in zip(got, items, strict=True):
        ref = S.simulate_case(i, s, cfg)[0]
        assert rec.keys() == ref.keys()
        for k, v in ref.items():
            if k in ("iae", "effort"):
                assert rec[k] == pytest.approx(v, rel=1e-12)
            else:
                assert rec[k] == v, k
    with pytest.raises(ConfigurationError, match=r"runs the ode plant .* not 'mujoco'"):
        SB.check_plant(S.make_config("mujoco"))


def test_the_tables_derived_columns_by_hand(tmp_path: Path) -> None:
    rec = dict(_records(1)[0])
    rec["params"] = dict(rec["params"], C=[[1.0, 4.0], [0.0, 3.0]], x0=[3.0, 4.0, 0.0, 0.0])
    table = ST.to_table([rec], ST.settings(CFG, 1, SEED, "single"))
    row = {k: v[0] for k, v in table.to_pydict().items()}
    # sym(C) = [[1, 2], [2, 3]]: eigenvalues 2 -+ sqrt(5)
    assert row["min_eig_sym_C"] == pytest.approx(2.0 - 5.0**0.5, rel=1e-12)
    assert row["x0_norm"] == 5.0
    assert (row["C12"], row["C21"]) == (4.0, 0.0)
    back = ST.from_table(table)[0]
    assert back["params"]["C"] == [[1.0, 4.0], [0.0, 3.0]]
    assert back["params"]["x0"] == [3.0, 4.0, 0.0, 0.0]
    assert back["params"]["delta"] == rec["params"]["delta"]


def test_bin_map_by_hand() -> None:
    """x in [0, 2], y in [0, 1], 2 x 2 bins with edges 0, 1, 2 and 0, 0.5, 1; a point on an
    inner edge goes to the upper bin, the maxima to the last."""
    import pyarrow as pa

    from clfadapt.experiments import sweep_plots as SP

    t = pa.table({"min_eig_sym_C": [0.0, 1.0, 2.0, 0.5, 1.5],
                  "x0_norm": [0.0, 0.5, 1.0, 0.2, 0.1],
                  "settled": [True, False, True, True, True],
                  "settle_2pct_s": [1.0, float("nan"), 3.0, 2.0, 5.0]})
    m = SP.bin_map(t, bins=(2, 2))
    np.testing.assert_array_equal(m.x_edges, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(m.y_edges, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(m.count, [[2, 1], [0, 2]])  # rows y, columns x
    np.testing.assert_array_equal(m.success[0], [1.0, 1.0])
    assert m.success[1, 1] == 0.5 and np.isnan(m.success[1, 0])
    assert m.median_settle[0, 0] == 1.5 and m.median_settle[0, 1] == 5.0
    assert m.median_settle[1, 1] == 3.0  # the unsettled case is left out of the median
    with pytest.raises(ConfigurationError, match="bins must be positive"):
        SP.bin_map(t, bins=(0, 2))


# -- the command line's checks, and the recorded replay --------------------------------------
def test_sweep_cli_checks(tmp_path: Path) -> None:
    from clfadapt.experiments import sweep_cli as CLI

    args, cfg = CLI.parse_args(["--seed", "0", "--dt", "1", "--duration", "1"])
    assert args.seed == 0 and cfg.dt == cfg.duration == 1.0
    for argv, words in [(["--dt", "2", "--duration", "1"], "longer than"),
                        (["--resume"], "--resume needs --parquet"),
                        (["--seed", "-1"], "must be >= 0"), (["--n", "0"], "must be positive"),
                        (["--json", str(tmp_path / "a"), "--parquet", str(tmp_path / "a")],
                         "same file"),
                        (["--batch", "--plant", "mujoco"], "runs the ode plant")]:
        with pytest.raises(CLI.ArgError, match=words):
            CLI.parse_args(argv)


@pytest.mark.parametrize("status", ["completed", "diverged"])
def test_replay_recorded_logs_the_case_and_its_end(status: str, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    from clfadapt.experiments import sweep_replay as SR
    from clfadapt.io import recording

    made: list[Any] = []

    class FakeRecorder:
        def __init__(self, path: Path, **kw: Any) -> None:
            self.path, self.kw, self.events, self.closed = path, kw, [], False
            made.append(self)

        def log_event(self, t: float, text: str, level: str = "info") -> None:
            self.events.append((t, text, level))

        def close(self) -> None:
            self.closed = True

    class Res:
        completed = status == "completed"
        t = np.array([0.0, 0.5])
        message = "state diverged"

    Res.status = status
    monkeypatch.setattr(recording, "Recorder", FakeRecorder)
    monkeypatch.setattr(S, "replay", lambda seed, cfg, sink=None: ({"seed": seed}, Res(), 0.1))
    cfg = S.make_config("ode", duration=1.0)
    seed = S.case_seed(3, 2)
    rec, _, _ = SR.replay_recorded(seed, cfg, tmp_path / "r.rrd")
    r = made[0]
    assert rec == {"seed": seed} and r.closed
    np.testing.assert_array_equal(r.kw["c_true"], S.draw_params(seed, cfg)["C"])
    assert r.kw["n_act"] == 2 and f"sweep case {seed} on ode" == r.kw["recording_name"]
    expect = [] if status == "completed" else [(0.5, "diverged: state diverged", "error")]
    assert r.events == expect


def test_a_resume_runs_only_the_missing_cases(tmp_path: Path) -> None:
    path = tmp_path / "t.parquet"
    n = 4
    ST.write_table(path, _records(2), ST.settings(CFG, n, SEED, "single"))
    ran: list[int] = []
    plan = SS.Plan(workers=1, chunksize=1, parquet=path, resume=True)
    SS.run(CFG, n, SEED, plan, progress=False,
           on_task=lambda recs, engine: ran.extend(r["index"] for r in recs))
    assert ran == [2, 3]
    assert [r["index"] for r in ST.from_table(pq.read_table(path))] == [0, 1, 2, 3]


def test_a_diverged_batched_case_is_not_settled() -> None:
    from clfadapt.experiments import sweep_batch as SB
    from clfadapt.io.result import Metrics
    from clfadapt.sim.batch_ode import BatchOutcome

    params = S.draw_params(S.case_seed(1, 0), CFG)
    m = Metrics(0.5, 1.0, 2.0, 3.0, 0.25, -1.0, 0.0)
    x0 = float(np.linalg.norm(params["x0"]))
    for status, settled in (("diverged", False), ("completed", True)):
        rec = SB.record_of(0, 1, params, BatchOutcome(status, "", 10, 0.9, m, (0.0,) * 8))
        assert rec["settled"] is settled
        assert rec["settle_2pct_s"] == (0.5 if settled else None)
        assert rec["final_ratio"] == pytest.approx(0.25 / x0, rel=1e-15)
        assert rec["t_end_s"] == 0.9
