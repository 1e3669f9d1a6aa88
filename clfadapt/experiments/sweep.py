"""Monte-Carlo robustness sweep: the CLF robust adaptive law on N random uncertain plants.

``scripts/sweep.py`` is the command line over this module; tests call it directly.

What a case is (drawn from ``numpy.random.default_rng(case_seed)``, in this order):

- C (the hidden damping, 2 x 2): each entry uniform in [-c_range, c_range] (default 20), so
  many plants are open-loop unstable (negative damping) and C need not be symmetric.
- delta(t) = diag(d(t)) inside the box |d_i| <= N_i, N = (0.5, 1) (``PAPER_N``):
  ``mix`` (default): with probability 1/2 a constant d, d_i uniform in [-N_i, N_i]; otherwise a
  sinusoid d_i = A_i sin(w_i t + phi_i) with A_i uniform in [0, N_i], w_i log-uniform in
  [0.1, 10] rad/s and phi_i uniform in [0, 2 pi). ``sin`` / ``const`` draw only that kind;
  ``adversarial`` uses the state-dependent worst case d_i = N_i sign(w_i X2_i) for every case.
- x0 = (r cos th, r sin th, 0, 0): a position error at rest (as in the paper's (5, -2, 0, 0)),
  direction th uniform in [0, 2 pi), radius r uniform over the annulus area between R/10 and R
  (r = R sqrt(u), u uniform in [0.01, 1]). R defaults to the plant's
  :func:`default_radius`: 10 on ``ode``, else the robot's ``sweep_radius`` (10 on ``mujoco``,
  0.08 m on ``manipulator``, relative to home; its reachable workspace there is >= 11 cm with
  cond(J) <= 2). The same seed gives the same C, delta and direction on every plant.

The controller is the default of :class:`clfadapt.run.scenarios.Scenario`: law ``prop1``,
robust term ``worst-case``, Gamma = the robot's ``gamma`` (1; 1e4 on the manipulator, whose
lengths are in metres rather than the paper's centimetres; ``Config.gamma`` overrides it),
C_hat(0) = 0, no torque bound.

Determinism: case i of master seed S has the seed ``SeedSequence([S, i]).generate_state(1)[0]``
(a uint32, printed with each worst case); its parameters depend on nothing else, and results are
collected by index, so the report does not depend on the number of workers. The only keys of
the report that do are ``RUN_KEYS`` (``workers``, ``chunksize``, ``wall_s``, ``cpu_s``).

Realism (``Config.realism``, ``--realism``; opt-in, manipulator only): per case, from its own
stream ``default_rng(SeedSequence([case_seed, REALISM_STREAM]))`` (so C, delta and x0 are those
of the plain sweep), in this order, every number drawn whatever is used:

- a motor fault with probability 1/2: motor K off (K uniform in 1..3) at a time uniform in
  [2, T/2] s (``min(2, T/2)`` for the lower end when T < 4), the controller not told
  (fault mode none);
- sensor noise with probability 1/2: std ``REALISM_NOISE`` (1e-5 m, 1e-3 m/s), seeded from the
  case seed;
- a payload with probability 1/3: uniform in [0, 1] kg, picked up at a time uniform in [0, T];
- a model error with probability 1/3: uniform in [0, 20] %, seeded from the case seed.

Each record then has ``realism`` (the knobs drawn), and the report ``realism`` (per knob, the
cases with it and without it: n, settled, success rate). Off (the default), the report is that
of the sweep before the flag, key for key (``config`` has no ``realism`` key then).

Success = the run completed and |x(t)| stayed below 2% of |x(0)| from some t <= T on
(``SimulationResult.metrics().settle_2pct_s``). Failures are ``not_settled`` (completed, still
above 2% at T), ``diverged`` (|x| ran away or became non-finite) or ``error`` (e.g. the
manipulator reached a singular configuration).
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import time
import traceback
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from clfadapt import robots
from clfadapt.io.progress import ProgressBar
from clfadapt.io.result import SimulationResult
from clfadapt.io.summary import fmt
from clfadapt.paper.constants import PAPER_N
from clfadapt.paper.deltas import AdversarialDelta, ConstantDelta, DeltaProfile, SinusoidDelta
from clfadapt.run import scenarios

__all__ = [
    "CATEGORIES",
    "DELTA_MODES",
    "PERCENTILES",
    "RUN_KEYS",
    "Config",
    "adaptation_gain",
    "apply_realism",
    "bench_workers",
    "case_seed",
    "case_seeds",
    "category",
    "check_size",
    "config_dict",
    "default_radius",
    "default_workers",
    "deterministic_part",
    "draw_params",
    "draw_realism",
    "format_replay",
    "format_summary",
    "make_config",
    "parsed_model",
    "plants",
    "preflight",
    "print_summary",
    "realism_rates",
    "replay",
    "replay_command",
    "replay_report",
    "run_cases",
    "run_sweep",
    "save_replay",
    "scenario",
    "simulate_case",
    "summarize",
    "write_json",
]

DELTA_MODES = ("mix", "sin", "const", "adversarial")
PERCENTILES = (5, 25, 50, 75, 95)
CATEGORIES = ("settled", "not_settled", "diverged", "error")
RUN_KEYS = ("workers", "chunksize", "wall_s", "cpu_s")  # the only keys that depend on the run
OMEGA_RANGE = (0.1, 10.0)  # [rad/s] log-uniform range of the sinusoid frequencies
RADIUS_MIN_FRACTION = 0.1  # r in [R/10, R]: the 2% criterion is relative to |x0| > 0
ODE_RADIUS = 10.0  # default radius on the exact ODE plant (the paper's units)
REALISM_STREAM = 0x7265616C  # "real": the realism draws' stream of a case seed
REALISM_NOISE = (1e-5, 1e-3)  # (P [m], V [m/s]) std of the drawn noise
REALISM_KNOBS = ("fault", "noise", "payload", "model_error")
METRIC_KEYS = ("settled", "settle_2pct_s", "t_end_s", "final_norm", "final_ratio", "iae",
               "effort", "peak_tau", "max_w_rise", "saturated_fraction")


def plants() -> tuple[str, ...]:
    """The plants a sweep runs on: ``ode``, then every registered robot."""
    return scenarios.plants()


def default_radius(plant: str) -> float:
    """The default largest |x0| on ``plant``: 10 on ``ode``, 5 cm on your own robot
    (``model``), else the robot's ``sweep_radius``."""
    if plant == "model":
        from clfadapt.experiments.sweep_arm import ARM_RADIUS

        return ARM_RADIUS
    return ODE_RADIUS if plant == "ode" else float(robots.get(plant).sweep_radius)


@dataclass(frozen=True)
class Config:
    """What every case of a sweep shares."""

    plant: str = "ode"
    duration: float = 20.0  # [s]
    dt: float = 1e-3  # [s]
    delta: str = "mix"
    x0_radius: float = ODE_RADIUS  # [m] (or [m] relative to home on the robots in metres)
    c_range: float = 20.0
    gamma: float | None = None  # adaptation gain; None = the Scenario's default for the plant
    realism: bool = False  # draw faults, noise, payloads and model errors (manipulator only)
    reference: str = "point"  # x_d(t) every case tracks (x0 is then the error at t = 0)
    remedies: bool = False  # with realism: the estimator, detection, the projection guard
    model: str | None = None  # your own robot (plant "model"): its MJCF path
    ee: str | None = None  # its end-effector site or body
    axes: str = "xyz"  # its task axes
    adapt_offset: float | str | None = None  # your own robot: the offset's rate (None: off)


def config_dict(cfg: Config) -> dict[str, Any]:
    """``asdict(cfg)``, without ``realism``, ``reference`` and ``remedies`` when they are off
    (the reports of before the flags, key for key)."""
    d = asdict(cfg)
    if not cfg.realism:
        del d["realism"]
    if cfg.reference == "point":
        del d["reference"]
    if not cfg.remedies:
        del d["remedies"]
    if cfg.model is None:
        for k in ("model", "ee", "axes"):
            del d[k]
    if cfg.adapt_offset is None:
        del d["adapt_offset"]
    return d


def make_config(plant: str = "ode", *, x0_radius: float | None = None,
                **kwargs: Any) -> Config:
    """A Config whose radius defaults to the plant's (:func:`default_radius`)."""
    from clfadapt.errors import ConfigurationError

    radius = default_radius(plant) if x0_radius is None else x0_radius
    if kwargs.get("remedies") and not kwargs.get("realism"):
        raise ConfigurationError("--remedies answers the drawn imperfections: give --realism")
    if (kwargs.get("model") is None) != (plant != "model"):
        raise ConfigurationError("plant 'model' is your own robot: it needs its MJCF path")
    if kwargs.get("adapt_offset") is not None and plant != "model":
        raise ConfigurationError("--adapt-offset is for a --model arm: the paper's plants have "
                                 "no constant force for it to learn")
    if kwargs.get("realism") and plant not in ("manipulator", "model"):
        raise ConfigurationError(f"--realism draws motor faults, noise, payloads and model "
                                 f"errors on the manipulator only, not {plant!r}")
    return Config(plant=plant, x0_radius=radius, **kwargs)


def case_seed(master: int, index: int) -> int:
    """The seed of case ``index`` of the sweep with master seed ``master`` (a uint32)."""
    return int(np.random.SeedSequence([master, index]).generate_state(1)[0])


def case_seeds(master: int, n: int) -> list[int]:
    """The seeds of cases 0..n-1."""
    return [case_seed(master, i) for i in range(n)]


def draw_params(seed: int, cfg: Config) -> dict[str, Any]:
    """C, delta and x0 of the case with this seed (JSON-ready lists)."""
    rng = np.random.default_rng(seed)
    C = rng.uniform(-cfg.c_range, cfg.c_range, size=(2, 2))
    kind_draw = rng.uniform()
    d_const = rng.uniform(-PAPER_N, PAPER_N)
    amplitude = rng.uniform(0.0, PAPER_N)
    omega = np.exp(rng.uniform(np.log(OMEGA_RANGE[0]), np.log(OMEGA_RANGE[1]), size=2))
    phase = rng.uniform(0.0, 2.0 * np.pi, size=2)
    theta = rng.uniform(0.0, 2.0 * np.pi)
    r = cfg.x0_radius * math.sqrt(rng.uniform(RADIUS_MIN_FRACTION**2, 1.0))
    # every draw above happens whatever the mode, so a seed means the same plant in each mode
    kind = {"mix": "const" if kind_draw < 0.5 else "sin"}.get(cfg.delta, cfg.delta)
    delta: dict[str, Any]
    if kind == "const":
        delta = {"kind": "const", "d": d_const.tolist()}
    elif kind == "sin":
        delta = {"kind": "sin", "amplitude": amplitude.tolist(), "omega": omega.tolist(),
                 "phase": phase.tolist()}
    else:
        delta = {"kind": "adversarial"}
    x0 = [r * math.cos(theta), r * math.sin(theta), 0.0, 0.0]
    return {"C": C.tolist(), "delta": delta, "x0": x0}


def draw_realism(seed: int, cfg: Config) -> dict[str, Any]:
    """The realism knobs of the case with this seed (module docstring; JSON-ready, None = off)."""
    return realism_knobs(np.random.SeedSequence([seed, REALISM_STREAM]), cfg.duration, 3,
                         REALISM_NOISE)


def realism_knobs(stream: np.random.SeedSequence, T: float, k: int,
                  noise: Sequence[float]) -> dict[str, Any]:
    """The knobs drawn from ``stream`` for a run of ``T`` [s] on ``k`` motors: a fault
    ``motorK:off@T`` (p 1/2, K uniform in 1..k, T in [min(2, T/2), T/2]), ``noise`` (1/2), a
    payload [kg, t_on] (1/3), a model error [%] (1/3); None = off."""
    rng = np.random.default_rng(stream)
    u = rng.uniform(size=4)
    motor = int(rng.integers(1, k + 1))
    t_fault = float(rng.uniform(min(2.0, T / 2.0), T / 2.0))
    kg, t_payload = float(rng.uniform(0.0, 1.0)), float(rng.uniform(0.0, T))
    percent = float(rng.uniform(0.0, 20.0))
    return {
        "fault": f"motor{motor}:off@{t_fault!r}" if u[0] < 1 / 2 else None,
        "noise": list(noise) if u[1] < 1 / 2 else None,
        "payload": [kg, t_payload] if u[2] < 1 / 3 else None,
        "model_error": percent if u[3] < 1 / 3 else None,
    }


def apply_realism(sc: scenarios.Scenario, knobs: dict[str, Any], seed: int,
                  remedies: bool = False) -> None:
    """Set the drawn knobs on the case's Scenario (noise and model error seeded by ``seed``);
    with ``remedies`` also what answers them: the Kalman filter for the noise, detection for
    a fault, the projection guard on the adaptation (always)."""
    sc.seed = seed
    if knobs["fault"] is not None:
        sc.faults = (knobs["fault"],)
        if remedies:
            sc.fault_mode = "detect"
    if knobs["noise"] is not None:
        sc.noise = (float(knobs["noise"][0]), float(knobs["noise"][1]))
        if remedies:
            sc.estimator = "kalman"
    if remedies:
        sc.adapt_guard = "projection"
    if knobs["payload"] is not None:
        sc.payload = (float(knobs["payload"][0]), float(knobs["payload"][1]))
    if knobs["model_error"] is not None:
        sc.model_error = float(knobs["model_error"])


def realism_rates(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Per knob: the cases with it and without it (n, settled, success rate)."""
    out: dict[str, Any] = {}
    for knob in REALISM_KNOBS:
        groups: dict[str, list[dict[str, Any]]] = {"with": [], "without": []}
        for r in records:
            groups["with" if r["realism"][knob] is not None else "without"].append(r)
        out[knob] = {k: {"n": len(g), "settled": sum(bool(r["settled"]) for r in g),
                         "success_rate": (sum(bool(r["settled"]) for r in g) / len(g)
                                          if g else None)}
                     for k, g in groups.items()}
    return out


def delta_profile(spec: dict[str, Any]) -> DeltaProfile:
    """The DeltaProfile of a case's ``delta`` parameters."""
    if spec["kind"] == "const":
        return ConstantDelta(np.array(spec["d"]))
    if spec["kind"] == "sin":
        return SinusoidDelta(np.array(spec["amplitude"]), np.array(spec["omega"]),
                             np.array(spec["phase"]))
    return AdversarialDelta(PAPER_N.copy())


def scenario(params: dict[str, Any], cfg: Config) -> scenarios.Scenario:
    """The Scenario of a case (the controller is the Scenario's default)."""
    return scenarios.Scenario(plant=cfg.plant, duration=cfg.duration, dt=cfg.dt,
                              gamma=cfg.gamma, C=np.array(params["C"]),
                              delta=delta_profile(params["delta"]), x0=np.array(params["x0"]),
                              reference=cfg.reference)


def adaptation_gain(cfg: Config) -> float:
    """The Gamma the cases run with (on your own robot: the rate g of Gamma = g J_u^T J_u,
    :func:`clfadapt.sim.arm_loop.gamma_rule`, 1 by default)."""
    if cfg.model is not None:
        return 1.0 if cfg.gamma is None else float(cfg.gamma)
    return float(scenarios.Scenario(plant=cfg.plant, gamma=cfg.gamma).adaptation_gain())


def error_message(exc: BaseException) -> str:
    """``Type: message (at file:line)`` of the innermost frame, on one line."""
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}{where}"


def _num(v: float) -> float | None:
    """JSON has no NaN: None stands for it."""
    return float(v) if math.isfinite(v) else None


def simulate_case(index: int, seed: int, cfg: Config, sink: Any = None,
                  compiled: bool | str = False,
                  ) -> tuple[dict[str, Any], SimulationResult | None]:
    """Run one case; (its record, the SimulationResult or None if it raised). ``sink``
    (e.g. a Recorder) receives the run as it goes; ``compiled``: the engine loop's
    (:func:`clfadapt.sim.engine_loop.simulate_engine`), for an engine plant."""
    if cfg.model is not None:  # your own robot
        from clfadapt.experiments.sweep_arm import simulate_arm_case

        return simulate_arm_case(index, seed, cfg, compiled=compiled)
    params = draw_params(seed, cfg)
    rec: dict[str, Any] = {"index": index, "seed": seed, "params": params}
    sc = scenario(params, cfg)
    if cfg.realism:
        rec["realism"] = draw_realism(seed, cfg)
        apply_realism(sc, rec["realism"], seed, cfg.remedies)
    try:
        kw: dict[str, Any] = {"compiled": compiled} if compiled else {}
        if cfg.plant != "ode":
            kw["view"] = scenarios.prepare_view(sc, model=parsed_model(cfg.plant))
        res = scenarios.run(sc, sink=sink, **kw)
    except Exception as exc:  # one bad case must not end the sweep
        rec.update(status="error", message=error_message(exc), settled=False,
                   **{k: None for k in METRIC_KEYS[1:]})
        return rec, None
    rec.update(result_figures(res, params["x0"]))
    if cfg.realism or cfg.reference != "point":  # the position's own figures (every sample)
        from clfadapt.io.metrics import figures_of

        f = figures_of(res)
        scale = 1e3 if cfg.plant == "manipulator" else 1.0  # mm on the robot in metres
        rec["settle_x1_2pct_s"] = _num(f.settle_x1_s) if res.completed else None
        if cfg.reference != "point":
            rec["rms_x1_mm"] = _num(scale * f.rms_x1)
            rec["max_x1_mm"] = _num(scale * f.max_x1)
    return rec, res


_PARSED: dict[tuple[str, int, str, int], Any] = {}  # this process's parsed plant models


def parsed_model(plant: str) -> Any:
    """The registered robot ``plant``'s ``mujoco.MjModel``, parsed once in this process (per
    spec and MJCF file version), for :func:`clfadapt.run.scenarios.prepare_view` to copy:
    each case still runs on a fresh model, without parsing the MJCF again (20 ms, a tenth of
    a 20-s manipulator case; a copy takes 2 ms)."""
    spec = robots.get(plant)
    path = str(spec.xml)
    try:
        version = os.stat(path).st_mtime_ns
    except OSError:  # make_view says what is wrong with it
        version = -1
    key = (plant, id(spec), path, version)
    model = _PARSED.get(key)
    if model is None:
        _PARSED.clear()  # one model at a time: a sweep runs one plant
        model = _PARSED[key] = spec.make_view(None).model
    return model


def result_figures(res: SimulationResult, x0: Sequence[float]) -> dict[str, Any]:
    """A completed or stopped run's part of its record: the status and :data:`METRIC_KEYS`
    (JSON-ready; settled: completed and within the 2% band of |x0| by the end)."""
    m = res.metrics()
    x0_norm = float(np.linalg.norm(x0))
    settled = res.status == "completed" and math.isfinite(m.settle_2pct_s)
    return dict(
        status=res.status, message=res.message, settled=settled,
        settle_2pct_s=_num(m.settle_2pct_s) if settled else None,
        t_end_s=_num(float(res.t[-1])) if res.t.size else None,
        final_norm=_num(m.final_norm), final_ratio=_num(m.final_norm / x0_norm),
        iae=_num(m.iae), effort=_num(m.effort), peak_tau=_num(m.peak_tau),
        max_w_rise=_num(m.max_w_rise), saturated_fraction=_num(m.saturated_fraction),
    )


CASE_BYTES = 6000.0  # [B] kept per case: its record (measured 3.0-3.7 kB with the realism
# knobs), its seed and its share of the summary, the table and the queued tasks
MEMORY_MARGIN = 0.9  # a sweep may plan on this share of the available memory


def check_size(n: int) -> None:
    """ConfigurationError (one line) when the records of ``n`` cases, all kept until the
    report, cannot fit in the available memory: checked before anything is allocated
    (``--n 1000000000000`` grew by 8.7 MB/s, to 5 GB in 10 minutes, before any case ran)."""
    from clfadapt.errors import ConfigurationError
    from clfadapt.io.memory import available_bytes
    from clfadapt.io.outputs import fmt_bytes

    avail = available_bytes()
    need = n * CASE_BYTES
    if avail is not None and need > MEMORY_MARGIN * avail:
        most = int(MEMORY_MARGIN * avail // CASE_BYTES)
        raise ConfigurationError(f"--n {n}: the sweep keeps every case's record, about "
                                 f"{fmt_bytes(need)} of memory, and {fmt_bytes(avail)} is "
                                 f"available; use --n {most} or less (several sweeps of "
                                 "other --seed values for more cases)")


PREFLIGHT_CASES = 64  # the cases checked before a sweep starts (:func:`preflight`)


def preflight(cfg: Config, seeds: Sequence[int], total: int | None = None) -> None:
    """What ``sims/paper.py`` checks before a run, on the sweep: the reference path against
    the workspace (once: every case shares it), then each case's scenario and start (x0
    reachable, within what MuJoCo keeps), for the cases with these seeds (the first
    :data:`PREFLIGHT_CASES` of a sweep of ``total`` cases). Returns as soon as one case can
    start.

    Raises:
        ConfigurationError: one line, when the shared reference cannot be run, or when none
            of the cases checked can start (the message of the first one's failure).
    """
    from clfadapt.errors import ClfadaptError, ConfigurationError
    from clfadapt.run.preflight import check_x0

    if not seeds:
        return
    if cfg.model is not None:  # the arm loads (its refusals) and each case's target
        _preflight_arm(cfg, seeds, total)
        return
    view: Any = None
    if cfg.plant != "ode":  # the reference path is every case's: checked once
        sc0 = scenario(draw_params(seeds[0], cfg), cfg)
        view = scenarios.prepare_view(sc0)
        sc0.check_reference(view=view)
    first: tuple[int, int, BaseException] | None = None
    for i, seed in enumerate(seeds):
        sc = scenario(draw_params(seed, cfg), cfg)
        if cfg.realism:
            apply_realism(sc, draw_realism(seed, cfg), seed, cfg.remedies)
        try:
            sc.validate()
            if view is not None:
                check_x0(sc, view)
        except ClfadaptError as exc:
            first = first or (i, seed, exc)
            continue
        return
    assert first is not None
    i, seed, exc = first
    text = " ".join(str(exc).split())
    if len(seeds) == 1:
        raise ConfigurationError(f"case seed {seed} cannot start: {text}")
    which = (f"the {len(seeds)} cases" if total in (None, len(seeds))
             else f"the first {len(seeds)} of {total} cases")
    raise ConfigurationError(f"none of {which} can start; case {i} (seed {seed}): {text}")


def _preflight_arm(cfg: Config, seeds: Sequence[int], total: int | None) -> None:
    """The arm's load (one line for each of its refusals) and the first case's settings."""
    from clfadapt.experiments import sweep_arm
    from clfadapt.sim.arm_loop import check_run

    robot = sweep_arm.load_robot(cfg.model, cfg.ee, cfg.axes)
    knobs = sweep_arm.draw_arm_realism(seeds[0], cfg, robot.k) if cfg.realism else None
    # what the sampled law cannot do on this arm (its settling, dry friction, the hidden C,
    # the actuators' range), on the first case's settings: a warning line each, as on
    # paper.py; the sweep runs
    import sys

    params = sweep_arm.draw_arm_params(seeds[0], cfg, robot.m)
    for w in check_run(robot, sweep_arm.settings(params, cfg, knobs, seeds[0],
                                                 robot.k)).warnings:
        sys.stderr.write(f"sweep.py: warning: the first case: {w}\n")


def category(rec: dict[str, Any]) -> str:
    """settled, not_settled, diverged, error or interrupted."""
    if rec["settled"]:
        return "settled"
    return {"completed": "not_settled"}.get(rec["status"], rec["status"])


# ------------------------------------------------------------------ running cases

_STOP: Any = None  # in a worker: the pool's stop event (set by the parent on Ctrl-C)
_IN_CASE = False  # in a worker: a case is running


def _on_sigint(signum: int, frame: Any) -> None:
    """Worker SIGINT: interrupt a running case (it stops cleanly); idle, wait for _STOP."""
    if _IN_CASE:
        raise KeyboardInterrupt


def _init_worker(stop: Any) -> None:
    global _STOP
    _STOP = stop
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:  # e.g. started with nohup, &
        signal.signal(signal.SIGINT, _on_sigint)
    from clfadapt.experiments.workers import end_with_parent

    end_with_parent(lambda: _IN_CASE)  # SIGTERM: stop the case; parent gone: exit


def run_chunk(cfg: Config, items: Sequence[tuple[int, int]]) -> list[dict[str, Any]]:
    """Worker entry: the records of the (index, seed) cases in ``items``, in order."""
    global _IN_CASE
    out = []
    for index, seed in items:
        if _STOP is not None and _STOP.is_set():
            break
        _IN_CASE = True
        try:
            rec, _ = simulate_case(index, seed, cfg)
        finally:
            _IN_CASE = False
        out.append(rec)
        if rec["status"] == "interrupted":  # Ctrl-C: hand back what is done
            break
    return out


def _chunks(items: list[tuple[int, int]], size: int) -> Iterator[list[tuple[int, int]]]:
    for i in range(0, len(items), size):
        yield items[i:i + size]


def default_chunksize(n: int, workers: int) -> int:
    """About 16 chunks per worker: little IPC, and the tail stays short when run times vary."""
    return max(1, n // (16 * workers))


def default_workers() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def run_cases(cfg: Config, n: int, seed: int, workers: int, chunksize: int | None = None,
              progress: bool | None = None) -> tuple[list[dict[str, Any]], int]:
    """The records of cases 0..n-1 (by index) and the chunk size used.

    ``workers == 1`` runs in this process; more fork a process pool. ``progress``: draw a bar
    on stderr (None: when it is a terminal). Raises KeyboardInterrupt if a case was interrupted.
    """
    items = list(enumerate(case_seeds(seed, n)))
    records: list[dict[str, Any] | None] = [None] * n
    bar = ProgressBar(n, "sweep", " cases", progress)
    size = chunksize or default_chunksize(n, workers)
    try:
        if workers == 1:  # in-process: the honest 1-worker baseline
            for chunk in _chunks(items, size):
                recs = run_chunk(cfg, chunk)
                for rec in recs:
                    records[rec["index"]] = rec
                bar.add(len(recs))
                if recs[-1]["status"] == "interrupted":
                    break
        else:
            import multiprocessing as mp

            ctx = mp.get_context("fork" if sys.platform == "linux" else None)
            stop = ctx.Event()
            with ProcessPoolExecutor(min(workers, n), mp_context=ctx, initializer=_init_worker,
                                     initargs=(stop,)) as ex:
                pending: set[Future[list[dict[str, Any]]]] = set()
                try:  # the submissions too: a signal among them (the workers forking)
                    for chunk in _chunks(items, size):  # must not leave the pool's exit
                        pending.add(ex.submit(run_chunk, cfg, chunk))  # to run them all
                    while pending:
                        done, pending = wait(pending, return_when=FIRST_COMPLETED)
                        for fut in done:
                            recs = fut.result()
                            for rec in recs:
                                records[rec["index"]] = rec
                            bar.add(len(recs))
                except BaseException:  # Ctrl-C, SIGTERM: queued chunks return at once
                    stop.set()
                    from clfadapt.experiments.workers import stop_workers

                    stop_workers(ex)  # running cases stop too (SIGTERM reaches the parent only)
                    ex.shutdown(wait=False, cancel_futures=True)
                    raise
    finally:
        bar.close()
    missing = [i for i, r in enumerate(records) if r is None]
    if missing or any(r["status"] == "interrupted" for r in records if r is not None):
        raise KeyboardInterrupt
    return [r for r in records if r is not None], size


# ------------------------------------------------------------------ the report

def replay_command(seed: int, cfg: Config) -> str:
    """The command line that reruns the case with this seed."""
    default = Config()
    flags = ([f"--model {cfg.model} --ee {cfg.ee}"] if cfg.model is not None
             else [f"--plant {cfg.plant}"])
    if cfg.model is not None and cfg.axes != default.axes:
        flags.append(f"--axes {cfg.axes}")
    if cfg.duration != default.duration:
        flags.append(f"--duration {cfg.duration:g}")
    if cfg.dt != default.dt:
        flags.append(f"--dt {cfg.dt:g}")
    if cfg.delta != default.delta:
        flags.append(f"--delta {cfg.delta}")
    if cfg.x0_radius != default_radius(cfg.plant):
        flags.append(f"--x0-radius {cfg.x0_radius:g}")
    if cfg.c_range != default.c_range:
        flags.append(f"--c-range {cfg.c_range:g}")
    if cfg.gamma is not None:
        flags.append(f"--gamma {cfg.gamma:g}")
    if cfg.realism:
        flags.append("--realism")
    if cfg.remedies:
        flags.append("--remedies")
    return f"python scripts/sweep.py {' '.join(flags)} --replay {seed}"


def _brief(rec: dict[str, Any], cfg: Config) -> dict[str, Any]:
    keys = ("index", "seed", "status", "message", "settle_2pct_s", "t_end_s", "final_norm",
            "final_ratio", "peak_tau", "params")
    out = {k: rec[k] for k in keys}
    if "realism" in rec:
        out["realism"] = rec["realism"]
    out["replay"] = replay_command(rec["seed"], cfg)
    return out


_DELTA_TEXT = {
    "mix": "p=1/2 constant d_i ~ U[-N_i, N_i], else A_i sin(w_i t + phi_i), "
           "A_i ~ U[0, N_i], w_i log-uniform in [0.1, 10] rad/s, phi_i ~ U[0, 2pi)",
    "sin": "A_i sin(w_i t + phi_i), A_i ~ U[0, N_i], w_i log-uniform in "
           "[0.1, 10] rad/s, phi_i ~ U[0, 2pi)",
    "const": "constant d_i ~ U[-N_i, N_i]",
    "adversarial": "d_i = N_i sign(w_i X2_i)",
}


def summarize(records: list[dict[str, Any]], cfg: Config, seed: int,
              worst: int) -> dict[str, Any]:
    """The report (deterministic given the records): counts per category, percentiles of the
    settling times of the settled cases, the ``worst`` worst cases per category, every record."""
    n = len(records)
    cats = [category(r) for r in records]
    times = np.array([r["settle_2pct_s"] for r, c in zip(records, cats, strict=True)
                      if c == "settled"], dtype=float)
    counts = {c: cats.count(c) for c in CATEGORIES}
    pct = ({str(p): float(v) for p, v in zip(PERCENTILES, np.percentile(times, PERCENTILES),
                                             strict=True)}
           if times.size else {str(p): None for p in PERCENTILES})
    by_cat = {c: [r for r, k in zip(records, cats, strict=True) if k == c] for c in CATEGORIES}
    slowest = sorted(by_cat["settled"], key=lambda r: (-r["settle_2pct_s"], r["index"]))
    not_settled = sorted(by_cat["not_settled"],
                         key=lambda r: (-(r["final_ratio"] or math.inf), r["index"]))
    rep = {
        "n": n,
        "seed": seed,
        "config": config_dict(cfg),
        "controller": ({"law": "feedforward (any robot)", "robust": "worst-case",
                        "gamma": adaptation_gain(cfg), "c_hat0": 0.0, "torque_bound": "actuators"}
                       if cfg.model is not None else
                       {"law": "prop1", "robust": "worst-case", "gamma": adaptation_gain(cfg),
                        "c_hat0": 0.0, "torque_bound": None}),
        "sampling": {
            "C": f"entries uniform in [-{cfg.c_range:g}, {cfg.c_range:g}]",
            "delta": "none (the hidden force is C xdot)" if cfg.model is not None
            else _DELTA_TEXT[cfg.delta],
            "N": None if cfg.model is not None else [0.5, 1.0],
            "x0": (f"(start - target, 0): the target at r = R sqrt(u), u ~ U[0.01, 1], "
                   f"R = {cfg.x0_radius:g}, in a uniform direction" if cfg.model is not None
                   else f"(r cos th, r sin th, 0, 0), th ~ U[0, 2pi), r = R sqrt(u), "
                   f"u ~ U[0.01, 1], R = {cfg.x0_radius:g}"),
            "case_seed": "SeedSequence([seed, index]).generate_state(1)[0]",
        },
        "success_rate": counts["settled"] / n,
        "counts": counts,
        "failed": n - counts["settled"],
        "settle_2pct_s_percentiles": pct,
        "settle_2pct_s_max": float(times.max()) if times.size else None,
        # Theorem 1: W never rises (up to the integration error); the largest rise of any case
        "max_w_rise": max((r["max_w_rise"] for r in records if r["max_w_rise"] is not None),
                          default=None),
        "worst_cases": {
            "slowest": [_brief(r, cfg) for r in slowest[:worst]],
            "not_settled": [_brief(r, cfg) for r in not_settled[:worst]],
            "diverged": [_brief(r, cfg) for r in by_cat["diverged"][:worst]],
            "error": [_brief(r, cfg) for r in by_cat["error"][:worst]],
        },
        "cases": records,
    }
    if cfg.realism:
        rep["realism"] = realism_rates(records)
    if cfg.realism or cfg.reference != "point" or cfg.model is not None:
        # the share whose |X1| settles (2 %)
        ok = [r for r in records if r.get("settle_x1_2pct_s") is not None]
        rep["settled_x1"] = {"n": n, "settled": len(ok), "share": len(ok) / n if n else None}
    if cfg.reference != "point":
        rms = [r["rms_x1_mm"] for r in records if r.get("rms_x1_mm") is not None]
        rep["rms_x1_mm_percentiles"] = (
            {str(p): float(v) for p, v in zip(PERCENTILES, np.percentile(rms, PERCENTILES),
                                              strict=True)} if rms else None)
    return rep


def _g3(v: float | None) -> str:
    """Three significant digits (``-`` for None): ratios and W rises, not fixed decimals."""
    return "-" if v is None else format(v, ".3g")


def _delta_text(d: dict[str, Any]) -> str:
    if d["kind"] == "const":
        return f"const d={np.round(d['d'], 3).tolist()}"
    if d["kind"] == "sin":
        return (f"sin A={np.round(d['amplitude'], 3).tolist()} "
                f"w={np.round(d['omega'], 3).tolist()}")
    return "no delta" if d["kind"] == "none" else "adversarial"


def format_summary(rep: dict[str, Any]) -> str:
    """The report for people: the setting, the counts, the percentiles, the worst cases."""
    cfg, c = rep["config"], rep["counts"]
    lines = [
        (f"model {cfg['model']} (ee {cfg['ee']}, axes {cfg['axes']}), T = "
         f"{cfg['duration']:g} s, dt: the model's, no delta, "
         if cfg.get("model") else
         f"plant {cfg['plant']}, T = {cfg['duration']:g} s, dt = {cfg['dt']:g} s, "
         f"delta {cfg['delta']}, ")
        + f"|x0| <= {cfg['x0_radius']:g}, |C_ij| <= {cfg['c_range']:g}, "
        f"Gamma {rep['controller']['gamma']:g}, seed {rep['seed']}",
        f"n = {rep['n']}: settled within 2% by T: {c['settled']} "
        f"({100 * rep['success_rate']:.1f}%); failed {rep['failed']} "
        f"(not settled {c['not_settled']}, diverged {c['diverged']}, error {c['error']})",
    ]
    pct = rep["settle_2pct_s_percentiles"]
    lines.append("settle_2pct_s percentiles over the settled runs: "
                 + ", ".join(f"p{p} {fmt(pct[str(p)])}" for p in PERCENTILES)
                 + f"; max {fmt(rep['settle_2pct_s_max'])} [s]")
    lines.append(f"largest one-step rise of W over all cases: {_g3(rep['max_w_rise'])}")
    sx = rep.get("settled_x1")
    if sx is not None:
        lines.append(f"|X1| settled (2% of |X1(0)|): {sx['settled']}/{sx['n']} "
                     f"({_pct(sx['share'])})")
    rp = rep.get("rms_x1_mm_percentiles")
    if rp:
        unit = {"manipulator": "mm", "model": "mm of a model in metres: 1e-3 of its length "
                "unit"}.get(cfg.get("plant"), "the plant's length unit")
        lines.append(f"RMS |X1| over the 2nd half [{unit}], percentiles 5/25/50/75/95: "
                     + " / ".join(f"{rp[str(p)]:.4g}" for p in PERCENTILES))
    for knob, g in (rep.get("realism") or {}).items():
        w, wo = g["with"], g["without"]
        lines.append(f"realism {knob}: with it {w['settled']}/{w['n']} settled "
                     f"({_pct(w['success_rate'])}), without {wo['settled']}/{wo['n']} "
                     f"({_pct(wo['success_rate'])})")
    labels = {"slowest": "slowest settled", "not_settled": "not settled (largest |x(T)|/|x0|)",
              "diverged": "diverged", "error": "error"}
    for key, label in labels.items():
        rows = rep["worst_cases"][key]
        if rows:
            lines.append(f"{label}:")
        for r in rows:
            p = r["params"]
            C = np.array(p["C"])
            if r["status"] != "completed":
                extra = r["message"]
            elif r["settle_2pct_s"] is not None:
                extra = f"settle {fmt(r['settle_2pct_s'])} s"
            else:
                extra = f"|x(T)|/|x0| {_g3(r['final_ratio'])}"
            eig = np.linalg.eigvals(0.5 * (C + C.T)).min()
            lines.append(f"  seed {r['seed']:>10} (case {r['index']}): {extra}; "
                         f"|x0| {np.linalg.norm(p['x0']):.3g}, C={np.round(C, 2).tolist()} "
                         f"(min eig sym(C) {eig:.1f}), {_delta_text(p['delta'])}")
    if "wall_s" in rep:
        lines.append(f"wall {rep['wall_s']:.2f} s (cpu {rep['cpu_s']:.2f} s) with "
                     f"{rep['workers']} worker(s), chunksize {rep['chunksize']}")
    return "\n".join(lines)


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f}%"


def print_summary(rep: dict[str, Any], out: TextIO | None = None) -> None:
    print(format_summary(rep), file=sys.stdout if out is None else out)


def write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` as JSON (no NaN: they are None already), making the folder; atomically
    (a temporary file renamed onto ``path``)."""
    from clfadapt.io.outputs import atomic_write

    text = json.dumps(obj, indent=1, allow_nan=False) + "\n"
    with atomic_write(path, "w") as f:
        f.write(text)


# ------------------------------------------------------------------ whole sweeps

def _cpu_s() -> float:
    """CPU time of this process and its reaped children [s]."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


REALISM_MODULES = (
    "clfadapt.sim.controller_model", "clfadapt.sim.estimator_stage", "clfadapt.sim.payload",
    "clfadapt.sim.sensors", "clfadapt.taskspace.c_ident", "clfadapt.taskspace.estimator",
    "clfadapt.taskspace.fault_aware", "clfadapt.taskspace.fault_detect",
    "clfadapt.taskspace.fault_tolerant", "clfadapt.taskspace.guard", "scipy.integrate",
    "scipy.linalg", "scipy.optimize")
"""What a realism case imports beyond a plain one (0.3 s the first time, in each worker)."""


def preload(cfg: Config) -> None:
    """Import what a case needs once in the parent, and parse the plant's model
    (:func:`parsed_model`): forked workers inherit both, and the timings leave them out."""
    if cfg.model is not None:
        import clfadapt.sim.arm_loop
    elif scenarios.Scenario(plant=cfg.plant).robot() is not None:
        import importlib

        import clfadapt.sim.engine_loop  # noqa: F401

        for name in REALISM_MODULES if cfg.realism else ():
            importlib.import_module(name)
        parsed_model(cfg.plant)


def run_sweep(cfg: Config, n: int, seed: int = 0, workers: int = 1,
              chunksize: int | None = None, worst: int = 5,
              progress: bool | None = None) -> dict[str, Any]:
    """Run cases 0..n-1 of master seed ``seed``; the report of :func:`summarize` plus the
    ``RUN_KEYS`` (workers, chunksize, wall and CPU time)."""
    preload(cfg)
    t0, c0 = time.perf_counter(), _cpu_s()
    records, size = run_cases(cfg, n, seed, workers, chunksize, progress)
    wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
    rep = summarize(records, cfg, seed, worst)
    rep.update(workers=workers, chunksize=size, wall_s=wall, cpu_s=cpu)
    return rep


def deterministic_part(rep: dict[str, Any]) -> dict[str, Any]:
    """The report without the keys that depend on how it was run."""
    return {k: v for k, v in rep.items() if k not in RUN_KEYS}


def bench_workers(cfg: Config, n: int, seed: int, worker_counts: Sequence[int],
                  chunksize: int | None = None, worst: int = 5, progress: bool | None = None,
                  out: TextIO | None = None) -> tuple[dict[str, Any], bool]:
    """One sweep per entry of ``worker_counts`` (repeat entries, e.g. 1,2,1,2, against noise),
    printing times and speedups to ``out``; (the first report with the bench figures, whether
    every report is identical apart from ``RUN_KEYS``)."""
    out = sys.stdout if out is None else out
    reps = []
    for k in worker_counts:
        rep = run_sweep(cfg, n, seed, k, chunksize, worst, progress)
        reps.append(rep)
        print(f"workers {k}: wall {rep['wall_s']:.2f} s, cpu {rep['cpu_s']:.2f} s, "
              f"cores used {rep['cpu_s'] / rep['wall_s']:.2f} (chunksize {rep['chunksize']})",
              file=out, flush=True)
    base = reps[0]
    same = all(deterministic_part(r) == deterministic_part(base) for r in reps[1:])
    best = {k: min(r["wall_s"] for r in reps if r["workers"] == k)
            for k in dict.fromkeys(worker_counts)}
    k0 = next(iter(best))
    for k, wall in best.items():
        if k != k0:
            print(f"speedup {k0} -> {k} workers (best walls {best[k0]:.2f} s / {wall:.2f} s): "
                  f"{best[k0] / wall:.2f}x", file=out)
    print(f"results identical across all runs: {same}", file=out)
    report = {**base, "bench": [{k: r[k] for k in RUN_KEYS} for r in reps],
              "bench_best_wall_s": {str(k): v for k, v in best.items()},
              "bench_identical": same}
    return report, same


# ------------------------------------------------------------------ one case again

def replay(seed: int, cfg: Config,
           sink: Any = None) -> tuple[dict[str, Any], SimulationResult | None, float]:
    """Run the one case with this case seed: (its record, its result or None, wall [s])."""
    t0 = time.perf_counter()
    rec, res = simulate_case(-1, seed, cfg, sink)
    return rec, res, time.perf_counter() - t0


def format_replay(seed: int, cfg: Config, rec: dict[str, Any], wall: float) -> str:
    p = rec["params"]
    lines = [
        f"case seed {seed}: plant {cfg.model or cfg.plant}, T = {cfg.duration:g} s, "
        f"dt = {cfg.dt:g} s, Gamma {adaptation_gain(cfg):g}",
        f"  C = {p['C']}",
        f"  delta = {p['delta']}",
        f"  x0 = {p['x0']}  (|x0| = {np.linalg.norm(p['x0']):.6g})",
        *([f"  realism = {rec['realism']}"] if "realism" in rec else []),
        f"  status {rec['status']}{': ' + rec['message'] if rec['message'] else ''}",
    ]
    lines += [f"  {k} = {rec[k]}" for k in METRIC_KEYS]
    lines.append(f"  wall {wall:.2f} s")
    return "\n".join(lines)


def replay_report(cfg: Config, rec: dict[str, Any], wall: float) -> dict[str, Any]:
    """The JSON of a replay: the config, the case's record and the wall time."""
    return {"config": asdict(cfg), **rec, "wall_s": wall}


def save_replay(cfg: Config, rec: dict[str, Any], res: SimulationResult | None, wall: float,
                json_path: Path | None = None, npz_path: Path | None = None) -> None:
    """Write a replay's :func:`replay_report` as JSON and its run as npz (which
    ``scripts/plot_paper.py`` reads; none when the case raised), where a path is given."""
    if json_path is not None:
        write_json(json_path, replay_report(cfg, rec, wall))
    if npz_path is not None and res is not None:
        res.save_npz(npz_path, exact=True)  # the path the command line resolved
