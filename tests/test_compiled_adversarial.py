"""Issue 25, the adversarial delta in the planar compiled step (helper planar25): a pairwise
covering of the adversarial delta (``AdversarialDelta``, state-dependent; the kernel's
:mod:`clfadapt.sim.hidden_compiled`) with the stages (case, sensing, reference, model error
and payload, limit and faults, told or detected), each run compiled and equal to the Python
loop bit for bit; the delta changes the run; the whole robot under it, told of its fault or
detecting it with the identification of C. Its source against numpy and ``AdversarialDelta``
is in tests/test_compiled_more.py."""

from __future__ import annotations

import dataclasses
from typing import Any

import compiled_compare
import numpy as np
import pairwise
import pytest

from clfadapt.run.scenarios import Scenario, run_engine

pytestmark = pytest.mark.usefixtures("built")  # the kernel (tests/conftest.py)


def _valid(c: dict[str, str]) -> bool:
    return True


# == the adversarial delta in the kernel, against the Python loop ==============================

FACTORS: dict[str, list[str]] = {
    "case": ["C1", "C2"],
    "sensor": ["none", "noise", "encoder+kalman"],
    "reference": ["point", "circle:0.03,0.5"],
    "model": ["none", "error+payload"],
    "fault": ["none", "limit", "known", "detect"],
}


ROWS = pairwise.covering(FACTORS, _valid, seed=25, tries=40)


def adversarial_scenario(c: dict[str, str], duration: float = 0.5) -> Scenario:
    kw: dict[str, Any] = {"plant": "manipulator", "duration": duration, "seed": 3,
                          "case": c["case"], "delta": "adversarial"}
    if c["sensor"] == "noise":
        kw["noise"] = (1e-5, 1e-3)
    elif c["sensor"] == "encoder+kalman":
        kw.update(encoder=65536, estimator="kalman")
    if c["reference"] != "point":
        kw.update(reference=c["reference"], x0=np.zeros(4))
    else:
        kw["x0"] = np.array([0.004, -0.003, 0.01, 0.0])
    if c["model"] != "none":
        kw.update(model_error=20.0, payload=(0.5, 0.2))
    if c["fault"] == "limit":
        kw["torque_limit"] = 0.3
    elif c["fault"] == "known":
        kw.update(torque_limit=0.5, faults=("motor2:stuck@0.25",), fault_mode="known")
    elif c["fault"] == "detect":
        kw.update(torque_limit=0.5, faults=("motor1:off@0.25",), fault_mode="detect")
        if c["sensor"] != "encoder+kalman":
            kw.pop("noise", None)  # the detector's pairs: exact, or through the estimator
        if c["sensor"] == "encoder+kalman":
            kw["detect_identify"] = False
    return Scenario(**kw)


DETECT_META = (*compiled_compare.META_BASE, "detections", "detector_max_ratio")


def test_the_covering_holds_every_pair() -> None:
    covered = set().union(*(pairwise.pairs(c) for c in ROWS))
    assert covered == pairwise.feasible(FACTORS, _valid)
    assert len(ROWS) < 14


@pytest.mark.parametrize("row", ROWS, ids=lambda c: ",".join(
    f"{k}={v}" for k, v in c.items() if v not in ("none", "point")))
def test_the_adversarial_delta_runs_alike(row: dict[str, str]) -> None:
    py, cc = compiled_compare.pair(adversarial_scenario(row), chunk=97)
    compiled_compare.same(py, cc, DETECT_META)
    assert py.status == "completed"


def test_the_adversarial_delta_changes_the_run() -> None:
    """Against a zero delta the run differs (a kernel that dropped d would be seen)."""
    row = {"case": "C1", "sensor": "none", "reference": "circle:0.03,0.5", "model": "none",
           "fault": "none"}
    sc = adversarial_scenario(row)
    cc = run_engine(sc, compiled="wait")
    zero = run_engine(dataclasses.replace(sc, delta="0,0"), compiled="wait")
    assert cc.meta["loop"] == zero.meta["loop"] == "compiled"
    assert not np.array_equal(cc.x, zero.x)


@pytest.mark.parametrize("mode", ["known", "detect"])
def test_the_whole_robot_against_the_adversarial_delta_alike(mode: str) -> None:
    """docs/real-robot.md's whole robot (encoders, the Kalman filters, 20 % model error, a
    payload, a limit, the projection guard; told of its fault, or detecting it with the
    identification of C) under the adversarial delta, 1 s: the same bits."""
    kw: dict[str, Any] = {"adapt_guard": "projection"} if mode == "known" else {
        "detect_identify": True}
    sc = Scenario(plant="manipulator", duration=1.0, case="C2", delta="adversarial", seed=5,
                  reference="circle:0.03,0.5", x0=np.zeros(4), encoder=65536,
                  estimator="kalman", model_error=20.0, payload=(0.5, 0.3), torque_limit=0.5,
                  faults=("motor1:off@0.5",), fault_mode=mode, **kw)
    py, cc = compiled_compare.pair(sc, chunk=211)
    compiled_compare.same(py, cc, DETECT_META)
    assert py.status == "completed"
