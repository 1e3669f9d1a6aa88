"""Issue 28, the sweeps: which remedies the noisy cases get (``--realism --remedies``), and
the units of the tracking columns (``rms_x1_mm``, ``max_x1_mm``) on each plant.

References:

- the remedies: the run itself says what it ran with (its ``meta``: the estimator's line, the
  guard's, the fault mode) and the rules of ``docs/sweeps.md``: the Kalman filter for drawn
  noise (and only for it), detection for a drawn motor fault, the projection guard on every
  case; without ``--remedies`` none of them. The cases are chosen so that each of the four
  (noise, fault) combinations occurs (their draws are checked first, so a change of the draws
  fails here loudly rather than testing less);
- the tracking columns: a single run of the case's Scenario, built directly from its drawn
  parameters (not through the sweep), and plain numpy on its kept samples: the RMS and max of
  |X1| over the second half, in millimetres on the manipulator (its lengths are metres) and in
  the plant's own units on the ODE and the point-mass robot (the paper's units: no factor).
"""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.experiments import sweep
from clfadapt.run import scenarios

# case index -> (noise drawn, fault drawn) for master seed 0 (checked in _knobs)
CASES = {0: (True, True), 2: (True, False), 3: (False, True), 4: (False, False)}
T = 0.3  # [s] the drawn fault falls at T / 2


def _knobs(cfg: sweep.Config, i: int) -> dict:
    knobs = sweep.draw_realism(sweep.case_seed(0, i), cfg)
    assert ((knobs["noise"] is not None), (knobs["fault"] is not None)) == CASES[i], \
        "the realism draws changed: pick cases that cover the four combinations again"
    return knobs


def _ran(monkeypatch: pytest.MonkeyPatch) -> list:
    """The Scenarios the sweep hands to scenarios.run, in order."""
    seen: list = []
    orig = scenarios.run

    def spy(sc, **kw):  # type: ignore[no-untyped-def]
        seen.append(sc)
        return orig(sc, **kw)

    monkeypatch.setattr(sweep.scenarios, "run", spy)
    return seen


@pytest.mark.parametrize("remedies", [True, False])
def test_each_drawn_imperfection_gets_its_remedy_and_no_other(
        remedies: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = sweep.make_config("manipulator", duration=T, realism=True, remedies=remedies)
    seen = _ran(monkeypatch)
    for i, (noisy, faulty) in CASES.items():
        knobs = _knobs(cfg, i)
        seed = sweep.case_seed(0, i)
        rec, res = sweep.simulate_case(i, seed, cfg)
        assert res is not None and rec["status"] == "completed", (i, rec.get("message"))
        meta, sc = res.meta, seen[-1]
        # the imperfections themselves, remedies or not
        if noisy:
            assert meta["noise_level"] == pytest.approx((1e-5, 1e-3), rel=0, abs=0)
            assert f"seed {seed}" in meta["sensor"]
        else:
            assert "sensor" not in meta and sc.noise is None
        assert list(meta.get("faults", [])) == ([knobs["fault"]] if faulty else [])
        # the remedies: the filter only where there is noise to filter
        assert ("estimator" in meta) == (remedies and noisy), (i, meta.get("estimator"))
        assert sc.estimator == ("kalman" if remedies and noisy else "none")
        if remedies and noisy:
            assert meta["estimator"].startswith("kalman on p, v measured (1e-05 m, 0.001 m/s)")
        # detection only where a fault is drawn (the controller not told otherwise)
        assert sc.fault_mode == ("detect" if remedies and faulty else "none")
        if faulty:
            assert meta["fault_mode"] == sc.fault_mode
        # the projection guard on every case with remedies, none without
        want = "projection, ||Chat||_F <= 50" if remedies else "none"
        assert meta.get("adapt_guard", "none") == want
        assert sc.adapt_guard == ("projection" if remedies else "none")
        # a noisy detecting case tests the estimator's residual (its identified C)
        assert ("detector_ident_emptied" in meta) == (remedies and noisy and faulty)


def _direct(plant: str, i: int, ref: str, duration: float):
    """The case's run, built from its drawn parameters without the sweep's record code."""
    cfg = sweep.make_config(plant, duration=duration, reference=ref)
    params = sweep.draw_params(sweep.case_seed(0, i), cfg)
    sc = scenarios.Scenario(plant=plant, duration=duration, C=np.array(params["C"]),
                            delta=sweep.delta_profile(params["delta"]),
                            x0=np.array(params["x0"]), reference=ref)
    res = scenarios.run(sc)
    e = np.hypot(res.x[:, 0], res.x[:, 1])
    sel = res.t >= duration / 2.0 - 1e-12
    return cfg, float(np.sqrt(np.mean(e[sel] ** 2))), float(e[sel].max())


@pytest.mark.parametrize(("plant", "ref", "unit"), [
    ("ode", "circle:1,0.5", 1.0),  # the paper's units: no factor
    ("mujoco", "circle:1,0.5", 1.0),  # the point mass, in the paper's units too
    ("manipulator", "circle:0.01,0.5", 1e3),  # metres: millimetres in the column
])
def test_tracking_columns_are_a_single_run_in_the_plants_units(plant: str, ref: str,
                                                               unit: float) -> None:
    cfg, rms, peak = _direct(plant, 1, ref, 1.0)
    rec, res = sweep.simulate_case(1, sweep.case_seed(0, 1), cfg)
    assert res is not None and rec["status"] == "completed"
    assert rms > 0.0 and peak >= rms
    assert rec["rms_x1_mm"] == pytest.approx(unit * rms, rel=1e-9)
    assert rec["max_x1_mm"] == pytest.approx(unit * peak, rel=1e-9)


def test_ode_sweep_report_percentiles_are_of_the_single_runs() -> None:
    """Three ODE cases through run_sweep: each record's columns are its single run's (no
    factor), and the report's RMS percentiles are numpy's over those runs."""
    n = 3
    rep = sweep.run_sweep(sweep.make_config("ode", duration=1.0, reference="circle:1,0.5"), n,
                          seed=0, progress=False)
    rms = []
    for i, rec in enumerate(rep["cases"]):
        _, r, peak = _direct("ode", i, "circle:1,0.5", 1.0)
        assert rec["rms_x1_mm"] == pytest.approx(r, rel=1e-9)
        assert rec["max_x1_mm"] == pytest.approx(peak, rel=1e-9)
        rms.append(r)
    want = np.percentile(rms, sweep.PERCENTILES)
    got = [rep["rms_x1_mm_percentiles"][str(p)] for p in sweep.PERCENTILES]
    assert got == pytest.approx(list(want), rel=1e-9)
    text = sweep.format_summary(rep)
    assert "RMS |X1| over the 2nd half [the plant's length unit]" in text  # not [mm]
    assert "[mm]" not in text
