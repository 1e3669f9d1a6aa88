"""The torque-matched comparison of the tracking law with its peers on a reference
(``scripts/compare_controllers.py --reference SPEC``).

The controllers are the tracking forms of :mod:`clfadapt.taskspace.tracking_peers`: prop1
(:class:`~clfadapt.taskspace.tracking.TrackingController`, at its defaults, not tuned),
Slotine-Li (regressor qr' and xdot), PD+ (augmented PD) and computed torque with the true C.
The fairness rule is the regulation comparison's (:mod:`clfadapt.experiments.compare`): each
peer's one scalar gain scale is bisected so that its peak |tau| on the seed run equals
prop1's, where the seed is C1, delta 0, the plant's default x0 (today's initial error: the
peak then measures how hard each controller pulls onto the path), 20 s, on the SAME
reference. Each reference gets its own tuning. A peer whose peak stays above prop1's at
every gain (Slotine-Li at 1 Hz: with Gamma = 1e4 its adaptation transient alone exceeds the
budget) is reported as not matched and left out.

The comparison runs then start ON the reference (``x0`` = 0 by default: what "how well does it
track" asks; the seed's initial error would dominate the second half of a 20 s run, prop1's
CLF feedback being slow). The metrics are those of
:func:`~clfadapt.io.tracking_metrics.tracking_metrics` over the second half of the run: the
RMS and max of |X1| and ||Chat - C||_F / ||C||_F at the end, with the peak |tau|.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clfadapt import robots
from clfadapt.errors import ClfadaptError, ConfigurationError
from clfadapt.experiments.compare import DEFAULT_TUNING, TuneSettings, tune
from clfadapt.experiments.workers import WorkerPool
from clfadapt.io.summary import fmt, markdown_table
from clfadapt.io.tracking_metrics import tracking_metrics
from clfadapt.run.scenarios import Scenario, count_steps, friction_model, prepare_view, run
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.baselines import SCALE_RULES
from clfadapt.taskspace.tracking_peers import TRACKING_PEERS, make_tracking_peer

__all__ = ["TRACKING_TUNED", "TrackingComparison", "compare_tracking", "simulate_tracking",
           "tune_tracking"]

TRACKING_TUNED = tuple(p for p in TRACKING_PEERS if p != "prop1")
METRICS = ("rms_x1", "max_x1", "peak_tau", "c_err_rel")
MIN_SCALE = 1e-4  # below this gain scale the bisection gives up (the peak is the feedforward's)


def simulate_tracking(name: str, scale: float | None, plant: str, case: str, reference: str,
                      duration: float = 20.0, dt: float = 1e-3, delta: str = "0,0",
                      x0: np.ndarray | None = None) -> dict[str, Any]:
    """One run of controller ``name`` (prop1 or a tracking peer at ``scale``) on
    ``reference``: its tracking metrics as a dict (NaN where undefined)."""
    sc = Scenario(case=case, plant=plant, delta=delta, duration=duration, dt=dt,
                  reference=reference, x0=x0)
    sc.validate()
    if parse_reference(reference) is None:
        raise ConfigurationError("the tracking comparison needs a reference other than point")
    if name == "prop1":
        res = run(sc)
    else:
        kwargs: dict[str, Any] = {}
        friction = None
        if sc.robot() is not None:
            view = prepare_view(sc)
            friction = friction_model(sc, view)
            kwargs["view"] = view
        ctrl = make_tracking_peer(name, scale, c_true=sc.c_true(), friction=friction,
                                  gamma=sc.adaptation_gain())
        res = run(sc, controller=ctrl, **kwargs)
    m = tracking_metrics(res)
    return {"rms_x1": m.rms_x1, "max_x1": m.max_x1, "c_err_rel": m.c_err_rel,
            "peak_tau": float(res.metrics().peak_tau), "status": res.status,
            "message": res.message}


def _row(args: tuple[Any, ...]) -> dict[str, Any]:
    name, scale, plant, case, reference, duration, dt, *x0 = args
    base = {"controller": name, "case": case, "plant": plant, "reference": reference,
            "scale": scale}
    try:
        return {**base, **simulate_tracking(name, scale, plant, case, reference, duration, dt,
                                            x0=x0[0] if x0 else None)}
    except ClfadaptError as exc:
        return {**base, "status": "error", "message": str(exc)}


def tune_tracking(name: str, plant: str, reference: str, target: float,
                  settings: TuneSettings = DEFAULT_TUNING) -> dict[str, Any]:
    """The scale of ``name`` whose peak |tau| on the seed run of ``reference`` is ``target``
    (:func:`clfadapt.experiments.compare.tune` with this seed)."""

    def seed(scale: float, dt: float) -> float:
        if scale < MIN_SCALE:
            raise ConfigurationError(
                f"{name} cannot match prop1's peak |tau| = {target:.4g}: its peak stays above "
                f"it down to a gain scale of {MIN_SCALE:g}")
        r = simulate_tracking(name, scale, plant, settings.case, reference, settings.duration,
                              dt, settings.delta)
        p = r["peak_tau"]
        return p if r["status"] == "completed" and math.isfinite(p) else math.inf

    return tune(name, plant, target, settings, seed=seed)


def _tune_job(args: tuple[Any, ...]) -> tuple[str, str, str, dict[str, Any] | str]:
    name, plant, reference, target, settings = args
    try:
        return name, plant, reference, tune_tracking(name, plant, reference, target, settings)
    except ClfadaptError as exc:
        return name, plant, reference, str(exc)


@dataclass
class TrackingComparison:
    """Rows (one per controller, case, plant, reference), the tuned gains and notes."""

    rows: list[dict[str, Any]]
    gains: dict[tuple[str, str], dict[str, Any]]  # (plant, reference) -> target, peers
    notes: list[str] = field(default_factory=list)

    def report(self) -> str:
        return report(self)

    def json_rows(self) -> list[dict[str, Any]]:
        keys = ("controller", "case", "plant", "reference", *METRICS, "status", "scale")
        return [{k: (None if isinstance(r.get(k), float) and not math.isfinite(r[k])
                     else r.get(k)) for k in keys} for r in self.rows]


def compare_tracking(references: list[str], plants_: list[str], cases: list[str],
                     names: list[str] | None = None, *, workers: int = 2,
                     duration: float = 20.0, dt: float = 1e-3,
                     x0: np.ndarray | None = np.zeros(4),  # noqa: B008 (read only)
                     settings: TuneSettings = DEFAULT_TUNING) -> TrackingComparison:
    """Tune every peer on every (plant, reference), then run every controller on every case
    from ``x0`` (the error at t = 0; default 0, on the reference; None: the plant's default)."""
    names = list(TRACKING_PEERS) if names is None else names
    for n in names:
        if n not in TRACKING_PEERS:
            raise ConfigurationError(
                f"controller {n!r} has no tracking form (choose from {', '.join(TRACKING_PEERS)})")
    count_steps(duration, dt)  # --duration 1e308: every run an error, after the tuning
    for ref in references:
        if parse_reference(ref) is None:
            raise ConfigurationError("the tracking comparison needs references other than point")
        for plant in plants_:
            Scenario(plant=plant, reference=ref, duration=duration, dt=dt).check_reference()
    t0 = time.time()
    notes: list[str] = []
    gains: dict[tuple[str, str], dict[str, Any]] = {}
    with WorkerPool(max_workers=workers) as pool:  # its workers end with this process
        seeds = [("prop1", None, plant, settings.case, ref, settings.duration, settings.dt_fine)
                 for plant in plants_ for ref in references]
        for (_, _, plant, _, ref, _, _), r in zip(seeds, pool.map(_row, seeds), strict=True):
            gains[(plant, ref)] = {"target_peak": r["peak_tau"], "peers": {}}
        jobs = [(n, plant, ref, gains[(plant, ref)]["target_peak"], settings)
                for (plant, ref) in gains for n in names if n != "prop1"]
        for n, plant, ref, out in pool.map(_tune_job, jobs):
            if isinstance(out, str):
                notes.append(f"tuning {n} on {plant}, {ref} failed: {out}")
                continue
            gains[(plant, ref)]["peers"][n] = out
        runs = []
        for (plant, ref), g in gains.items():
            for n in names:
                if n != "prop1" and n not in g["peers"]:
                    continue
                scale = None if n == "prop1" else g["peers"][n]["scale"]
                runs += [(n, scale, plant, case, ref, duration, dt, x0) for case in cases]
        rows = list(pool.map(_row, runs))
    start = "the plant's default x0" if x0 is None else f"x0 = {np.asarray(x0).tolist()}"
    notes.append(f"the comparison runs start from {start} (the tuning seed from the default x0)")
    notes.append(f"wall time {time.time() - t0:.1f} s with {workers} workers")
    return TrackingComparison(rows, gains, notes)


def _unit(plant: str) -> tuple[float, str]:
    """(factor, unit) for lengths in the report: mm on a robot in metres, else as is."""
    spec = None if plant == "ode" else robots.get(plant)
    return (1e3, "mm") if spec is not None and spec.position_unit == "m" else (1.0, "")


def report(c: TrackingComparison) -> str:
    """The markdown report: tuning, one results table per plant, one compact table."""
    out = ["# Tracking comparison", "",
           "Each peer's scalar gain scale is bisected so that its peak |tau| on the seed "
           f"({DEFAULT_TUNING.case}, delta 0, default x0, 20 s, the same reference) equals "
           "prop1's. The runs below start on the reference (see the notes). RMS and max of "
           "|X1| over the second half of each run; ||Chat - C|| / ||C|| (Frobenius) at the end. "
           "Gain shapes:", ""]
    out += [f"- `{n}`: {SCALE_RULES[n]}" for n in TRACKING_TUNED if n in SCALE_RULES]
    out.append("")
    for (plant, ref), g in c.gains.items():
        out.append(f"### {plant}, `{ref}`: prop1's peak |tau| = {g['target_peak']:.4f}")
        out.append("")
        out.append(markdown_table(
            ("controller", "scale", "gains", "peak at dt 1e-3", "peak / prop1's"),
            [(n, f"{t['scale']:.5g}", t["gains"], f"{t['peak']:.4f}", f"{t['ratio']:.4f}")
             for n, t in g["peers"].items()]))
        out.append("")
    for plant in dict.fromkeys(r["plant"] for r in c.rows):
        k, unit = _unit(plant)
        u = f" [{unit}]" if unit else ""
        out.append(f"## Results: plant `{plant}`")
        out.append("")
        table = []
        for r in c.rows:
            if r["plant"] != plant:
                continue
            if "rms_x1" not in r:
                table.append((r["reference"], r["case"], r["controller"], "-", "-", "-", "-",
                              f"{r['status']}: {r['message']}"))
                continue
            st = r["status"] if r["status"] == "completed" else f"{r['status']}: {r['message']}"
            table.append((r["reference"], r["case"], r["controller"], fmt(k * r["rms_x1"], 4),
                          fmt(k * r["max_x1"], 4), fmt(r["peak_tau"], 4),
                          fmt(r["c_err_rel"], 3), st))
        out.append(markdown_table(("reference", "case", "controller", f"RMS abs(X1){u}",
                                   f"max abs(X1){u}", "peak abs(tau)", "Chat error", "status"),
                                  table))
        out.append("")
        out.append(compact_table(c.rows, plant))
        out.append("")
    if c.notes:
        out += ["## Notes", ""] + [f"- {n}" for n in c.notes] + [""]
    return "\n".join(out)


def compact_table(rows: list[dict[str, Any]], plant: str) -> str:
    """Rows (case, reference), columns the controllers: 'RMS / peak' in each cell."""
    k, unit = _unit(plant)
    names = list(dict.fromkeys(r["controller"] for r in rows if r["plant"] == plant))
    keys = list(dict.fromkeys((r["case"], r["reference"]) for r in rows if r["plant"] == plant))
    keys.sort(key=lambda cr: cr[0])
    cell = {(r["case"], r["reference"], r["controller"]): r for r in rows if r["plant"] == plant}
    table = []
    for case, ref in keys:
        line: list[str] = [case, f"`{ref}`"]
        for n in names:
            r = cell.get((case, ref, n))
            if r is None:
                line.append("not matched")
            elif "rms_x1" not in r:
                line.append("-")
            elif r["status"] != "completed":
                line.append(r["status"])
            else:
                line.append(f"{fmt(k * r['rms_x1'], 3)} / {fmt(r['peak_tau'], 3)}")
        table.append(line)
    what = f"RMS abs(X1) [{unit}] / peak abs(tau)" if unit else "RMS abs(X1) / peak abs(tau)"
    return f"{what}, plant `{plant}`:\n\n" + markdown_table(("case", "reference", *names), table)
