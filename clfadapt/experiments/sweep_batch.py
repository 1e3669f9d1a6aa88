"""The sweep's cases on the batched ODE loop (:mod:`clfadapt.sim.batch_ode`): the same records
as :func:`clfadapt.experiments.sweep.simulate_case`, many cases per numpy operation. On the
manipulator, ``--batch`` runs the cases one by one on the compiled step
(:mod:`clfadapt.sim.compiled`) on the same process pool: faster there than MuJoCo's own
batch (``docs/compiled.md``), and the same records as the Python loop, case by case. On your
own robot (``--model``) likewise, on the compiled arm step (:mod:`clfadapt.sim.arm_compiled`;
the records are the Python arm loop's where that step is bit for bit with it, and agree to
the rounding MuJoCo's dry friction amplifies otherwise: ``docs/compiled.md``).

A case here is the Scenario that :func:`clfadapt.experiments.sweep.scenario` builds (law
``prop1``, robust term ``worst-case``, no torque bound, the plant's Gamma), handed to the batch
directly. Its figures agree with the single-run loop to rounding (about 1e-15 relative; see
:mod:`clfadapt.sim.batch_ode`), not bit for bit, so a sweep's report says which loop made it
only through its numbers; ``tests/test_sweep_scale.py`` compares the two case by case.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.experiments import sweep
from clfadapt.sim.batch_ode import BatchCase, BatchOutcome, simulate_batch

__all__ = ["DEFAULT_BATCH", "batch_case", "check_plant", "record_of", "run_batch_chunk"]

DEFAULT_BATCH = 4096  # cases per batch: numpy's per-call cost is amortised, arrays stay in cache


BATCH_PLANTS = ("ode", "manipulator", "model")
COMPILED_MODULES = ("clfadapt.sim.governor_compiled", "clfadapt.taskspace.detect_compiled",
                    "clfadapt.taskspace.law_compiled")


def check_plant(cfg: sweep.Config) -> None:
    """ConfigurationError unless the batched loop can run this sweep (``BATCH_PLANTS``)."""
    if cfg.plant not in BATCH_PLANTS:
        raise ConfigurationError(
            f"--batch runs the ode plant (the batched loop), the manipulator or a --model arm "
            f"(the compiled step), not {cfg.plant!r}")


def prepare(cfg: sweep.Config) -> None:
    """Before the workers start: build the compiled step once, for the manipulator or an arm
    (the workers then load it)."""
    if cfg.plant == "manipulator":
        import importlib

        from clfadapt.sim import compiled

        compiled.ready(wait=True)
        for name in COMPILED_MODULES:  # the kernel's Python side, imported at a case's start
            importlib.import_module(name)
    elif cfg.plant == "model":
        from clfadapt.sim import arm_compiled

        arm_compiled.ready(wait=True)


def batch_case(params: dict[str, Any], cfg: sweep.Config, gamma: float) -> BatchCase:
    """The case of ``params`` (:func:`sweep.draw_params`) as the single run would run it."""
    return BatchCase(C=np.array(params["C"]), delta=sweep.delta_profile(params["delta"]),
                     x0=np.array(params["x0"]), gamma=gamma)


def record_of(index: int, seed: int, params: dict[str, Any],
              outcome: BatchOutcome) -> dict[str, Any]:
    """The sweep record of one batched case, key for key as :func:`sweep.simulate_case`."""
    m = outcome.metrics
    num = sweep._num
    x0_norm = float(np.linalg.norm(params["x0"]))
    settled = outcome.status == "completed" and math.isfinite(m.settle_2pct_s)
    return {
        "index": index, "seed": seed, "params": params,
        "status": outcome.status, "message": outcome.message, "settled": settled,
        "settle_2pct_s": num(m.settle_2pct_s) if settled else None,
        "t_end_s": num(outcome.t_end) if outcome.samples else None,
        "final_norm": num(m.final_norm), "final_ratio": num(m.final_norm / x0_norm),
        "iae": num(m.iae), "effort": num(m.effort), "peak_tau": num(m.peak_tau),
        "max_w_rise": num(m.max_w_rise), "saturated_fraction": num(m.saturated_fraction),
    }


def run_batch_chunk(cfg: sweep.Config, items: Sequence[tuple[int, int]]) -> list[dict[str, Any]]:
    """Worker entry (like :func:`sweep.run_chunk`): the records of the (index, seed) cases in
    ``items``, in order, run as one batch."""
    check_plant(cfg)
    if cfg.plant in ("manipulator", "model"):  # compiled single runs
        return [sweep.simulate_case(i, s, cfg, compiled="wait")[0] for i, s in items]
    gamma = sweep.adaptation_gain(cfg)
    params = [sweep.draw_params(seed, cfg) for _, seed in items]
    cases = [batch_case(p, cfg, gamma) for p in params]
    outcomes, _ = simulate_batch(cases, duration=cfg.duration, dt=cfg.dt)
    return [record_of(i, s, p, o)
            for (i, s), p, o in zip(items, params, outcomes, strict=True)]
