"""Issue 25: the real robot's sweeps at engine speed. The realism sweep (``--realism
--remedies``: faults detected, noise with the Kalman filter, payloads, model errors, the
projection guard) and a tracking sweep with drawn faults run batched (compiled, case by case
on the process pool) and on Dask, with the table of the Python loop, exactly; each case on a
copy of the plant's model parsed once per process (:func:`sweep.parsed_model`), with the
records of a freshly parsed one; and the bench's row for the realism sweep against the bare
engine (``realism_batched_over_bare``)."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clfadapt.experiments import sweep, sweep_batch, sweep_scale

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {
    "realism+remedies": {"realism": True, "remedies": True},
    "circle+realism (faults not told)": {"realism": True, "reference": "circle:0.02,0.5"},
}


def _cfg(name: str, duration: float = 0.3) -> sweep.Config:
    return sweep.make_config("manipulator", duration=duration, **CONFIGS[name])


def _table(rep: dict) -> dict:
    return sweep.deterministic_part(rep)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_batched_and_dask_tables_are_the_python_loops(name: str) -> None:
    """Six 0.3-s cases (faults at 0.15 s, noise, payloads, model errors drawn): the Python
    loop in this process, the batched sweep on a pool of 2 and on a Dask LocalCluster of 2
    give the same report, key for key, apart from the run's own keys."""
    pytest.importorskip("distributed")
    cfg = _cfg(name)
    py = sweep_scale.run(cfg, 6, 11, sweep_scale.Plan(workers=1), progress=False)
    drawn = [{k for k, v in r["realism"].items() if v} for r in py["cases"]]
    assert {"noise", "payload", "model_error", "fault"} <= set().union(*drawn)
    batch = sweep_scale.run(cfg, 6, 11, sweep_scale.Plan(workers=2, batch=True),
                            progress=False)
    dask = sweep_scale.run(cfg, 6, 11, sweep_scale.Plan(workers=2, batch=True,
                                                        scheduler="local"), progress=False)
    assert _table(batch) == _table(py)
    assert _table(dask) == _table(py)
    loops = {sweep.simulate_case(i, s, cfg, compiled="wait")[1].meta["loop"]
             for i, s in enumerate(sweep.case_seeds(11, 6))}
    assert loops == {"compiled"}, loops


def _model_arrays(model: object) -> dict[str, np.ndarray]:
    names = ("body_mass", "body_inertia", "body_ipos", "actuator_ctrlrange",
             "actuator_gear", "dof_frictionloss", "dof_damping", "qpos0")
    return {k: np.array(getattr(model, k)) for k in names}


def test_a_case_on_the_parsed_model_is_a_freshly_parsed_ones(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The cases a payload and a model error change (mj_setConst on the plant's masses, a
    perturbed nominal copy) leave the parsed model as it was parsed, and every case's
    record is the one of a run on a model parsed for it alone."""
    from clfadapt import robots

    cfg = _cfg("realism+remedies")
    items = list(enumerate(sweep.case_seeds(11, 6)))
    shared = [sweep.simulate_case(i, s, cfg)[0] for i, s in items]
    assert any(r["realism"]["payload"] for r in shared)
    assert any(r["realism"]["model_error"] for r in shared)
    parsed = sweep.parsed_model("manipulator")
    assert sweep.parsed_model("manipulator") is parsed  # parsed once
    fresh = robots.get("manipulator").make_view(None).model
    for k, v in _model_arrays(fresh).items():
        assert np.array_equal(_model_arrays(parsed)[k], v), k
    monkeypatch.setattr(sweep, "parsed_model", lambda plant: None)  # parse per case
    assert [sweep.simulate_case(i, s, cfg)[0] for i, s in items] == shared


def test_the_parsed_model_follows_its_spec(monkeypatch: pytest.MonkeyPatch) -> None:
    """A robot registered anew under the same name (a plug-in, a test) is parsed anew: its
    cases do not run on the model of the one it replaced."""
    from dataclasses import replace

    from clfadapt import robots

    first = sweep.parsed_model("manipulator")
    spec = robots.get("manipulator")
    other = replace(spec)
    monkeypatch.setitem(robots._REGISTRY, "manipulator", other)
    again = sweep.parsed_model("manipulator")
    assert again is not first
    assert sweep.parsed_model("manipulator") is again


def test_preload_imports_what_a_realism_case_needs() -> None:
    """The parent imports the realism stages before the workers fork (each worker spent
    0.3 s importing them on its first case), and the names it imports exist."""
    import importlib

    for name in sweep.REALISM_MODULES + sweep_batch.COMPILED_MODULES:
        importlib.import_module(name)
    probe = (
        "import sys; from clfadapt.experiments import sweep; "
        "cfg = sweep.make_config('manipulator', realism=True, remedies=True); "
        "sweep.preload(cfg); "
        "missing = [m for m in sweep.REALISM_MODULES if m not in sys.modules]; "
        "print(missing, 'clfadapt.taskspace.fault_detect' in sys.modules, "
        "len(sweep._PARSED))")
    import subprocess

    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                       timeout=120, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[] True 1", p.stdout


def test_the_bench_row_of_the_realism_sweep() -> None:
    """``realism_batched_over_bare`` and its Dask twin: the bare engine's time over the
    batched realism sweep's, side by side; every case compiled; both tables the Python
    pool's."""
    pytest.importorskip("distributed")
    from benchlib import bench_manipulator as BM

    rep = BM.realism_batched(n_batch=4, n_single=2, seed=0, workers=2, duration=0.3,
                             rounds=1, dask=True)
    assert rep["realism_all_compiled"] is True and rep["realism_loops"] == ["compiled"] * 2
    assert rep["realism_batch_table_same"] is True and rep["realism_dask_table_same"] is True
    (bare,), (batch,) = rep["realism_bare_wall_s_rounds"], rep["realism_batched_wall_s_rounds"]
    assert rep["realism_batched_over_bare"] == pytest.approx(bare / batch)
    assert rep["realism_batched_over_bare_rounds"] == [pytest.approx(bare / batch)]
    assert 0.0 < rep["realism_batched_over_bare_cpu"] < math.inf
    assert len(rep["realism_batched_over_bare_cpu_rounds"]) == 1
    assert math.isfinite(rep["realism_dask_batched_over_bare"])
    assert rep["realism_dask_batched_over_bare"] > 0.0
    assert rep["realism_batched_runs_per_min"] == pytest.approx(4 / batch * 60.0)


def test_the_bench_compares_every_key_of_the_records() -> None:
    """The tables' comparison is of whole records: one changed key anywhere is a
    difference."""
    from benchlib import bench_manipulator as BM

    a = [{"index": 0, "iae": 1.0, "realism": {"fault": None}}, {"index": 1, "iae": 2.0}]
    b = [dict(r) for r in a]
    assert BM._same_cases(a, b)
    b[1]["iae"] = 2.0 + 1e-15
    assert not BM._same_cases(a, b)
    assert not BM._same_cases(a, a[:1])


# == the overhead of a realism case (misc25): the same numbers, less Python ==================


def test_the_noise_taken_as_an_array_is_the_measured_one() -> None:
    """GaussianNoise.take (the compiled step's rows, no list per block) gives the rows its
    measure calls give, in order, across block edges and mixed with measure calls: the
    same bits and the stream left where measure would leave it."""
    from clfadapt.sim.sensors import GaussianNoise

    rng = np.random.default_rng(3)
    for trial in range(20):
        a, b = GaussianNoise(1e-5, 1e-3, seed=trial, block=64), \
            GaussianNoise(1e-5, 1e-3, seed=trial, block=64)
        want, got = [], []
        for _ in range(12):
            n = int(rng.integers(0, 150))
            if rng.uniform() < 0.5:
                rows = b.take(n)
                assert rows.shape == (n, 4) and rows.dtype == np.float64
                got.extend(rows.tolist())
            else:
                got.extend(list(b.measure(0.0, 0.0, 0.0, 0.0, 0.0)) for _ in range(n))
            want.extend(list(a.measure(0.0, 0.0, 0.0, 0.0, 0.0)) for _ in range(n))
        assert got == want
        assert a.measure(0.0, 1.0, 2.0, 3.0, 4.0) == b.measure(0.0, 1.0, 2.0, 3.0, 4.0)


def _crossing_of(exact: np.ndarray, calls: list[int], persist: int) -> tuple:
    """The supervisor's crossing count (fault_aware._crossing, one fault) called at the
    samples ``calls``: (the first sample of the first ``persist`` true samples in a row, or
    None; the count left)."""
    start, run = None, 0
    for i in calls:
        if exact[i]:
            if run == 0:
                start = i
            run += 1
            if run >= persist:
                return start, run
        else:
            run = 0
    return None, run


def test_the_crossing_replay_skips_only_runs_that_cannot_cross() -> None:
    """compiled._need_runs / _need_resets: the supervisor's loss crossing seen only at the
    needed samples is the one seen at every sample, on random logs where the exact test is
    true on a subset of the relaxed one (``over``) and some samples are needed anyway (a
    fault's own); and short runs are skipped (fewer calls)."""
    from clfadapt.sim import compiled

    rng = np.random.default_rng(25)
    skipped = 0
    for _ in range(3000):
        n, persist, a0 = int(rng.integers(5, 80)), int(rng.integers(2, 8)), \
            int(rng.integers(0, 4))
        over = rng.uniform(size=n - a0) < rng.uniform(0.2, 0.9)
        exact = np.zeros(n, dtype=bool)
        exact[a0:] = over & (rng.uniform(size=n - a0) < 0.9)
        need = np.zeros(n, dtype=bool)
        need[rng.integers(0, n, size=int(rng.integers(0, 4)))] = True
        short: list[np.ndarray] = []
        compiled._need_runs(need, over, a0, persist, short)
        compiled._need_resets(need, short)
        calls = np.flatnonzero(need).tolist()
        every = list(range(n))
        got, want = _crossing_of(exact, calls, persist), _crossing_of(exact, every, persist)
        assert got[0] == want[0]
        if want[0] is None:
            assert got[1] == want[1]  # the count left at the log's end is the loop's
        skipped += len(calls) < n
    assert skipped > 1000


def test_an_intermittent_crossing_is_replayed_in_few_calls(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Case 20 of master seed 0 (a motor off at 4.16 s whose loss crosses the other rows'
    thresholds on and off for 14 s, never 10 samples in a row): the compiled run's loss
    crossing and record are the Python loop's, replayed in a handful of the supervisor's
    calls (the Python loop: one a sample, 18,534)."""
    from clfadapt.taskspace import fault_aware as fa

    cfg = sweep.make_config("manipulator", duration=20.0, realism=True, remedies=True)
    seed = sweep.case_seeds(0, 21)[20]
    calls = [0]
    real = fa.FaultAwareController._crossing

    def count(self: Any, *a: Any) -> None:
        calls[0] += 1
        real(self, *a)

    monkeypatch.setattr(fa.FaultAwareController, "_crossing", count)
    rc, cc = sweep.simulate_case(20, seed, cfg, compiled="wait")
    n_compiled, calls[0] = calls[0], 0
    rp, pp = sweep.simulate_case(20, seed, cfg)
    assert cc.meta["loop"] == "compiled" and rc == rp
    assert repr(cc.meta["loss_crossing"]) == repr(pp.meta["loss_crossing"])
    assert calls[0] > 10000 and n_compiled < 50, (calls[0], n_compiled)


def test_a_case_by_case_batch_is_split_into_small_tasks(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A batched manipulator sweep runs its cases one after another, whose times vary (a
    realism case 0.13-0.32 s): it is split as the single-run loop, about 16 tasks per
    worker, so no worker is left with the slow half; the ODE's numpy batch keeps its few
    large tasks."""
    items = list(enumerate(range(640)))
    tasks, size = sweep_scale.split_tasks(items, sweep_scale.Plan(batch=True), 2, False)
    assert size == 20 and len(tasks) == 32
    assert [it for t in tasks for it in t] == items
    tasks, size = sweep_scale.split_tasks(items, sweep_scale.Plan(batch=True), 2)
    assert size == 320 and len(tasks) == 2
    seen: list[int] = []
    real = sweep_scale.split_tasks

    def spy(todo: Any, plan: Any, workers: int, *a: Any) -> Any:
        out = real(todo, plan, workers, *a)
        seen.append(len(out[0]))
        return out

    monkeypatch.setattr(sweep_scale, "split_tasks", spy)
    cfg = sweep.make_config("manipulator", duration=0.01)
    sweep_scale.run(cfg, 40, 0, sweep_scale.Plan(workers=1, batch=True), progress=False)
    assert seen == [20]  # two cases a task (40 // 16), not one task of 40
