"""Faults, fault modes, the torque limit and the bounded law in a scenario: validation, the
controller, the motors stage, and what a run adds to its result.

:class:`~clfadapt.run.scenarios.Scenario` calls these (``faults``, ``fault_mode``,
``torque_limit`` and the law ``prop1-bounded``); with none of them set they do nothing and
the run is today's, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.io.result import SimulationResult
from clfadapt.sim.faults import (
    FaultKind,
    FaultMode,
    MotorFault,
    MotorStage,
    health_series,
    parse_fault_mode,
    parse_faults,
    parse_torque_limit,
)

if TYPE_CHECKING:
    from clfadapt.run.scenarios import Scenario

__all__ = [
    "BOUNDED_LAW",
    "TorqueLimitedODE",
    "annotate",
    "controller",
    "motor_stage",
    "motors_of",
    "set_torque_limit",
    "validate",
]

BOUNDED_LAW = "prop1-bounded"


def motors_of(plant: str) -> int:
    """Number of motors of a plant (2 on the ode and the reduced plant, 3 on the manipulator)."""
    if plant == "ode":
        return 2
    from clfadapt import robots

    return int(robots.get(plant).view.k)


def _faults(sc: Scenario) -> tuple[MotorFault, ...]:
    f = sc.faults
    if f and isinstance(f[0], MotorFault):
        return tuple(f)  # type: ignore[arg-type]
    return parse_faults(list(f), motors_of(sc.plant)) if f else ()


def active(sc: Scenario) -> bool:
    """Any of this module's features is on."""
    return bool(sc.faults) or sc.torque_limit is not None or sc.law == BOUNDED_LAW or \
        sc.fault_mode != "none"


def validate(sc: Scenario) -> None:
    """ConfigurationError for a bad spec, mode or limit, or one the plant cannot take."""
    if not active(sc):
        return
    k = motors_of(sc.plant)
    faults = _faults(sc)
    mode = parse_fault_mode(sc.fault_mode)
    parse_torque_limit(sc.torque_limit)
    if faults and sc.plant == "ode":
        raise ConfigurationError("faults need an engine plant (mujoco or manipulator), not ode")
    if mode is not FaultMode.NONE:
        if not faults and mode is FaultMode.KNOWN:
            raise ConfigurationError("fault mode known needs at least one --fault to be told of")
        if sc.plant == "ode":
            raise ConfigurationError(
                f"fault mode {mode.value} is a sampled-data supervisor (its detector differences "
                "the sampled velocity, once per control sample); the ode plant integrates the "
                "continuous law by RK4: use an engine plant")
    # in every mode (README, "Combinations that are refused"): fault mode none ran two or
    # three motors off to exit 0
    dead = {f.motor for f in faults if f.kind is not FaultKind.GAIN or f.gain == 0.0}
    if k - len(dead) < 2:
        raise ConfigurationError(
            f"fault mode {mode.value}: {len(dead)} of the {k} motors fail, the law needs "
            "two healthy ones (condition (8))")
    if sc.law == BOUNDED_LAW and sc.torque_limit is None:
        raise ConfigurationError("law prop1-bounded needs --torque-limit B [N m]")


def controller(sc: Scenario, common: dict[str, Any]) -> Any:
    """The fault-aware supervisor of the one law (``--fault-mode known|detect``), with the
    scenario's law settings ``common``; None for any other run (the plain law)."""
    mode = parse_fault_mode(sc.fault_mode)
    if mode is FaultMode.NONE:
        return None
    from clfadapt.taskspace.fault_aware import FaultAwareController

    return FaultAwareController(dt=sc.dt, mode=mode, faults=_faults(sc), limit=sc.torque_limit,
                                c_bound=sc.chat_bound, payload_bound=sc.detect_payload,
                                **_probe(sc),
                                **common)


def _probe(sc: Scenario) -> dict[str, float]:
    """The supervisor's probe arguments of ``--detect-probe`` (none without it)."""
    if sc.detect_probe is None:
        return {}
    from clfadapt.taskspace.preload import parse_probe

    a, f = parse_probe(sc.detect_probe, sc.dt)
    return {"probe_amp": a, "probe_freq": f}


def motor_stage(sc: Scenario, k: int, log_every: int = 1) -> MotorStage | None:
    """The actuators stage for faults and a limit; None when there are neither. It keeps the
    commands of the samples a log of every ``log_every``-th sample holds."""
    faults = _faults(sc)
    if not faults and sc.torque_limit is None:
        return None
    return MotorStage(k, faults, sc.torque_limit, keep_every=int(log_every))


def set_torque_limit(view: Any, B: float) -> None:
    """|tau_j| <= B [N m] on every motor of ``view``'s model, enforced by MuJoCo: ctrlrange and
    forcerange [-B, B] with ctrllimited and forcelimited on."""
    m = view.model
    for aid in view._actuator_ids:
        m.actuator_ctrlrange[aid] = (-B, B)
        m.actuator_ctrllimited[aid] = True
        m.actuator_forcerange[aid] = (-B, B)
        m.actuator_forcelimited[aid] = True


@dataclass
class TorqueLimitedODE:
    """The ODE plant with its torques clamped to [-B, B] per motor (what MuJoCo's ctrlrange
    does on the engine plants)."""

    plant: Any
    B: float

    def state(self, x: np.ndarray) -> Any:
        return self.plant.state(x)

    def rhs(self, t: float, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return self.plant.rhs(t, x, np.clip(tau, -self.B, self.B))


def _feasibility(meta: dict[str, Any], stage: MotorStage, faults: tuple[MotorFault, ...],
                 dt: float, limit: float) -> list[tuple[float, str, int, str]]:
    """The share of the samples after the first fault (from 0 without one) whose command asked
    a motor beyond the limit, the spans where the path was infeasible under it
    (:func:`~clfadapt.sim.faults.infeasible_spans`) into ``meta``; returns an event
    (t, "infeasible", 0, message) where each begins."""
    from clfadapt.sim.faults import INFEASIBLE_SHARE, INFEASIBLE_WINDOW, infeasible_spans

    over = stage.over_flags()
    start = min((f.t for f in faults), default=0.0)
    i0 = int(np.ceil(start / dt - 1e-9))
    after = over[i0:]
    meta["over_after"] = (float(start), float(np.mean(after)) if after.size else float("nan"))
    spans = infeasible_spans(over, dt, start)
    meta["infeasible"] = [list(s) for s in spans]
    return [
        (t0, "infeasible", 0, f"path infeasible under the {limit:g} N m limit from t = "
         f"{t0:.3f} s" + (" on" if end else f" to {t1:.3f} s") + f": the command asks a "
         f"motor beyond it on up to {100 * peak:.0f}% of the samples of each "
         f"{INFEASIBLE_WINDOW:g} s window (threshold {100 * INFEASIBLE_SHARE:.0f}%)")
        for t0, t1, peak, end in spans]


def annotate(res: SimulationResult, sc: Scenario, stage: MotorStage | None, ctrl: Any) -> None:
    """Add the commanded torque, the motors' health, the events and the detector's figures."""
    if not active(sc):
        return
    faults = _faults(sc)
    n = res.t.size
    meta = res.meta
    meta["faults"] = [f.spec() for f in faults]
    meta["fault_mode"] = parse_fault_mode(sc.fault_mode).value
    meta["torque_limit"] = sc.torque_limit
    if sc.torque_limit is not None:
        meta["anti_windup"] = bool(sc.anti_windup)
    infeasible: list[tuple[float, str, int, str]] = []  # events: where the path was
    if stage is not None:  # a log of every N-th sample (--log-every) keeps their commands
        res.extras["tau_cmd"] = (stage.commanded(n) if stage.keep_every == 1 else
                                 stage.commanded(at=np.rint(res.t / sc.dt).astype(int)))
        if stage.limit is not None:
            meta["commanded_over_limit"] = stage.over_fraction()
            infeasible = _feasibility(meta, stage, faults, sc.dt, sc.torque_limit)
    if faults:
        res.extras["health"] = health_series(res.t, faults, stage.k if stage else 3)
    events = list(getattr(ctrl, "events", []) or [])
    meta["fault_events"] = sorted([tuple(e) for e in events] + infeasible, key=lambda e: e[0])
    det = getattr(ctrl, "detector", None)
    if det is not None:
        meta["detections"] = [(t, j + 1) for t, j in det.declared]
        meta["detectability"] = [tuple(d) for d in getattr(ctrl, "detectability", [])]
        meta["loss_crossing"] = [tuple(c) for c in getattr(ctrl, "loss_crossing", [])]
        meta["detector_max_ratio"] = det.max_ratio
        meta["detector_inconsistent"] = det.inconsistent
        meta["detector_c_bound"] = det.c_bound
        if getattr(det, "ident_emptied", None) is not None:  # C identified (c_ident)
            meta["detector_ident_emptied"] = det.ident_emptied
    if faults:
        believed = np.ones((n, stage.k if stage else 3))
        for e in events:  # in time order; a motor taken back is believed healthy again
            if e.kind == "reversed" and e.motor > 0:
                believed[res.t >= e.t, e.motor - 1] = 1.0
            elif e.kind in ("told", "detected") and e.motor > 0:
                f = next((f for f in faults if f.motor == e.motor), None)
                g = f.gain if (f is not None and f.kind is FaultKind.GAIN
                               and e.kind == "told") else 0.0
                believed[res.t >= e.t, e.motor - 1] = g
        res.extras["health_believed"] = believed
