"""The sweep's cases on your own robot (``scripts/sweep.py --model PATH --ee NAME``): N random
hidden C and targets on any MJCF arm, run by :func:`clfadapt.sim.arm_loop.simulate_arm`.

A case, from its seed (the same streams as the planar sweep's, so a seed names the same
draws): C  # (m, m) [N s/m] with entries uniform in [-c, c]; a target at distance
r = R sqrt(u), u ~ U[0.01, 1], from the start, in a direction uniform on the circle (m = 2,
in the plane of ``--axes``) or the sphere (m = 3); the arm starts at rest at its start pose
(``home``), so x0 = (start - target, 0) is the error at t = 0. There is no delta on an arm
(the hidden force is C xdot alone). With ``--reference SPEC`` every case tracks the same path
(:mod:`clfadapt.sim.references_3d`; a 2-D spec in the horizontal plane through the start),
moved by the case's offset: x_d(t) = start + offset + p(t), so the arm starts on the path's
start less the offset, at rest (x0 is the same error at t = 0 as in regulation), and the
record has the tracking figures of the
planar sweep (``rms_x1_mm``, ``max_x1_mm``: |X1| over the second half, in mm of a model in
metres). With ``--realism`` each case also draws, from its seed,
a motor fault among the arm's actuators (p 1/2), joint noise (1/2), a payload at the end
effector (1/3) and a model error (1/3), as on the manipulator; ``--remedies`` adds the
Kalman filter for the noise, detection for the fault and the projection guard.

The records are the planar sweep's (:func:`clfadapt.experiments.sweep.simulate_case`), key
for key, with C (m, m) and x0 (2m,): the report, the table and ``--replay`` take them as
they are.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["ARM_RADIUS", "REALISM_NOISE_ARM", "Shifted", "draw_arm_params", "draw_arm_realism",
           "load_robot", "settings", "simulate_arm_case"]

ARM_RADIUS = 0.05  # [m] the default largest distance of the target from the start
REALISM_NOISE_ARM = (1e-4, 1e-2)  # [rad, rad/s] joint noise of a noisy case
REALISM_STREAM_ARM = 2  # the realism knobs' stream, beside the case's own


@functools.lru_cache(maxsize=4)
def load_robot(model: str, ee: str, axes: str) -> Any:
    """The arm (:func:`clfadapt.robots.from_mjcf`), once per process."""
    from clfadapt.robots.mjcf import from_mjcf

    return from_mjcf(model, ee=ee, axes=axes)


@dataclass(frozen=True)
class Shifted:
    """A reference path moved by ``offset`` (m,) [model length unit]: ``full_nd(t)`` is the
    path's (x_d + offset, xdot_d, xddot_d), relative to the start."""

    ref: Any  # a 2-D Trajectory or an m-D reference with full_nd
    offset: tuple[float, ...]

    def __post_init__(self) -> None:  # the path's m-D form and the offset, once
        from clfadapt.sim.arm_loop import _reference_nd

        full = _reference_nd(self.ref, len(self.offset))
        assert full is not None
        object.__setattr__(self, "_full", full)
        object.__setattr__(self, "_off", np.asarray(self.offset, dtype=float))

    @property
    def spec(self) -> str:
        return f"{self.ref.spec} + offset ({', '.join(f'{v:.4g}' for v in self.offset)})"

    def full_nd(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x, v, a = self._full(t)  # type: ignore[attr-defined]
        return x + self._off, v, a  # type: ignore[attr-defined]


def draw_arm_params(seed: int, cfg: Any, m: int) -> dict[str, Any]:
    """C  # (m, m), the target offset  # (m,) and x0  # (2m,) of the case (JSON-ready)."""
    rng = np.random.default_rng(seed)
    C = rng.uniform(-cfg.c_range, cfg.c_range, size=(m, m))
    r = cfg.x0_radius * math.sqrt(rng.uniform(0.01, 1.0))
    d = rng.normal(size=m)
    n = float(np.linalg.norm(d))
    offset = r * (d / n if n > 0.0 else np.eye(m)[0])
    x0 = [*(-offset).tolist(), *([0.0] * m)]
    return {"C": C.tolist(), "delta": {"kind": "none"}, "x0": x0, "offset": offset.tolist()}


def draw_arm_realism(seed: int, cfg: Any, k: int) -> dict[str, Any]:
    """The realism knobs of the case (None = off): a fault ``motorK:off@T`` (K among the
    arm's k actuators, T in [min(2, T/2), T/2]), joint noise, a payload [kg, t_on], a model
    error [%]."""
    from clfadapt.experiments.sweep import realism_knobs

    return realism_knobs(np.random.SeedSequence([seed, REALISM_STREAM_ARM]), cfg.duration, k,
                         REALISM_NOISE_ARM)


def settings(params: dict[str, Any], cfg: Any, knobs: dict[str, Any] | None,
             seed: int, k: int) -> Any:
    """The :class:`~clfadapt.sim.arm_loop.ArmSettings` of a case."""
    from clfadapt.sim.arm_loop import ArmSettings
    from clfadapt.sim.faults import parse_faults

    s = ArmSettings(duration=cfg.duration, c_true=np.array(params["C"]),
                    target_offset=np.array(params["offset"]), seed=seed)
    if getattr(cfg, "reference", "point") != "point":
        from clfadapt.sim.references_3d import parse_reference_nd

        m = len(params["offset"])
        s.reference = Shifted(parse_reference_nd(cfg.reference, m),
                              tuple(float(v) for v in params["offset"]))
    if cfg.gamma is not None:
        s.gamma_rate = float(cfg.gamma)
    if getattr(cfg, "adapt_offset", None) is not None:
        s.adapt_offset = cfg.adapt_offset
    if knobs is None:
        return s
    if knobs["fault"] is not None:
        s.faults = parse_faults([knobs["fault"]], k)
        s.fault_mode = "detect" if cfg.remedies else "none"
    if knobs["noise"] is not None:
        s.noise = (float(knobs["noise"][0]), float(knobs["noise"][1]))
        s.estimator = bool(cfg.remedies)
    if knobs["payload"] is not None:
        s.payload = (float(knobs["payload"][0]), float(knobs["payload"][1]))
    if knobs["model_error"] is not None:
        s.model_error = float(knobs["model_error"]) / 100.0
    if cfg.remedies:
        s.chat_bound = 2.0 * math.sqrt(s.c_true.size) * cfg.c_range  # |C|_F <= this
    return s


def simulate_arm_case(index: int, seed: int, cfg: Any, compiled: bool | str = False,
                      ) -> tuple[dict[str, Any], Any]:
    """One case on the arm of ``cfg.model``; (its record, the result or None if it raised),
    as :func:`clfadapt.experiments.sweep.simulate_case`; ``compiled``: simulate_arm's (the
    compiled arm step where it takes the case: ``--batch``)."""
    from clfadapt.experiments import sweep
    from clfadapt.sim.arm_loop import simulate_arm

    robot = load_robot(cfg.model, cfg.ee, cfg.axes)
    params = draw_arm_params(seed, cfg, robot.m)
    rec: dict[str, Any] = {"index": index, "seed": seed,
                           "params": {k: v for k, v in params.items() if k != "offset"}}
    knobs = None
    if cfg.realism:
        knobs = rec["realism"] = draw_arm_realism(seed, cfg, robot.k)
    try:
        res = simulate_arm(robot, settings(params, cfg, knobs, seed, robot.k),
                           compiled=compiled)
    except Exception as exc:  # one bad case must not end the sweep
        rec.update(status="error", message=sweep.error_message(exc), settled=False,
                   **{k: None for k in sweep.METRIC_KEYS[1:]})
        return rec, None
    rec.update(sweep.result_figures(res, params["x0"]))
    # the position's own 2% settling, always (on an arm the sampled law's velocity chatter,
    # ~1 mm/s with |C_ij| up to 20, sits at the edge of the full state's 2% band)
    x1 = np.linalg.norm(res.x[:, :robot.m], axis=1)
    band = 0.02 * float(np.linalg.norm(params["offset"]))
    out = np.flatnonzero(x1 > band)
    t_settle = 0.0 if out.size == 0 else (
        float(res.t[out[-1] + 1]) if out[-1] + 1 < res.t.size else math.nan)
    rec["settle_x1_2pct_s"] = sweep._num(t_settle) if res.completed else None
    if getattr(cfg, "reference", "point") != "point":  # the tracking figures, second half
        half = res.t >= 0.5 * float(res.t[-1]) if res.t.size else res.t > 0
        e = x1[half]
        rec["rms_x1_mm"] = sweep._num(1e3 * float(np.sqrt(np.mean(e * e)))) if e.size else None
        rec["max_x1_mm"] = sweep._num(1e3 * float(np.max(e))) if e.size else None
    return rec, res
