"""clfadapt.experiments.tracking: the torque-matched tracking comparison (short ODE runs)."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.experiments.compare import TuneSettings
from clfadapt.experiments.tracking import compare_tracking, simulate_tracking, tune_tracking

SHORT = TuneSettings(duration=2.0)
REF = "circle:2,0.5"


def test_tuning_matches_prop1s_peak_on_the_reference() -> None:
    target = simulate_tracking("prop1", None, "ode", "C1", REF, 2.0)["peak_tau"]
    out = tune_tracking("pd", "ode", REF, target, SHORT)
    row = simulate_tracking("pd", out["scale"], "ode", "C1", REF, 2.0)
    assert row["status"] == "completed"
    assert abs(row["peak_tau"] / target - 1.0) <= SHORT.rtol_fine
    assert row["peak_tau"] == out["peak"]


def test_the_comparison_runs_from_the_reference_and_reports(tmp_path: object) -> None:
    c = compare_tracking([REF], ["ode"], ["C1"], ["prop1", "computed-torque"], workers=1,
                         duration=2.0, settings=SHORT)
    assert {r["controller"] for r in c.rows} == {"prop1", "computed-torque"}
    assert all(r["status"] == "completed" for r in c.rows)
    ct = next(r for r in c.rows if r["controller"] == "computed-torque")
    # from x0 = 0 the oracle's error stays tiny; its peak |tau| is the feedforward's
    assert ct["rms_x1"] < 1e-3 and ct["c_err_rel"] == 1.0
    text = c.report()
    assert "# Tracking comparison" in text and "RMS abs(X1) / peak abs(tau)" in text
    assert "start from x0 = [0.0, 0.0, 0.0, 0.0]" in text
    rows = c.json_rows()
    assert rows[0].keys() >= {"controller", "rms_x1", "peak_tau", "reference", "scale"}


def test_bad_inputs() -> None:
    with pytest.raises(ConfigurationError, match="references other than point"):
        compare_tracking(["point"], ["ode"], ["C1"])
    with pytest.raises(ConfigurationError, match="'ref10' has no tracking form"):
        compare_tracking([REF], ["ode"], ["C1"], ["ref10"])
    with pytest.raises(ConfigurationError, match="leaves the workspace"):
        compare_tracking(["circle:0.3,0.5"], ["manipulator"], ["C1"])
    assert np.isfinite(simulate_tracking("prop1", None, "ode", "C1", REF, 0.5)["rms_x1"])
