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
