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

    def capture(sc: Any, sink: Any = None) -> Any:
        seen.append(sc)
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
