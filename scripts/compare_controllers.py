#!/usr/bin/env python
"""A fair comparison of the paper's controller (prop1) with its peers (clfadapt.taskspace.baselines).

    python scripts/compare_controllers.py [--plants ode,mujoco,manipulator] [--cases C1,C2]
        [--deltas "0,0;0.5,1;adversarial"] [--json PATH] [--retune] [--gains PATH]
        [--workers 2] [--duration 20] [--dt 1e-3] [--tune-on {each,ode}]

Fairness rule (tuning, not a common torque bound): every peer has one scalar gain scale with
fixed gain shapes (``clfadapt.taskspace.baselines.SCALE_RULES``): omega for PD and computed torque
(Kp = omega^2 I, Kd = 2 omega I: zeta = 1 at every omega), omega for Slotine-Li
(Lambda = K_D = omega I, Gamma = I), the factor k of V for ref-[10] (P = k P10, Gamma = I/k),
and the torque bound b for paper-B. The scale is set by geometric bisection so that the
peer's peak |tau| (``metrics().peak_tau``, the Euclidean norm over time) on the C1 seed
scenario (delta = 0, x0 = (5, -2, 0, 0), 20 s) equals prop1's there: to 1% at dt = 2e-3 during
the bisection, then verified at dt = 1e-3 and refined there if it is off by more than 5%.
prop1 itself is not tuned (it is the reference, at its defaults). The oracle computed torque
uses the true C: it is a known-model bound, not a competitor. prop1 and paper-B are run as the
scenario's own controller (``Scenario.controller()``, what sims/paper.py runs); the other peers
get the scenario's adaptation gain (``Scenario.adaptation_gain()``: 1 on ode and mujoco, 1e4 on
the manipulator, which works in metres) and the plant's nominal friction model, as prop1 does.

On the engine plants the seed is the same case on that plant (its default x0); with
``--tune-on each`` (default) each plant gets its own tuning (the manipulator works in
centimetres and real masses, so ode gains mean nothing there), with ``--tune-on ode`` the ode
gains are used everywhere. A plant that ``scenarios.run`` cannot run yet (ConfigurationError
"not available yet") is skipped with a one-line note, as is a delta a plant does not support.

The tuned scales are cached in ``scripts/tuned_gains.json`` (``--gains``) with a fingerprint of
the source files they depend on; a mismatch, a missing entry or ``--retune`` recomputes them.

Output: the tuning table and one markdown table per plant on stdout, then where prop1 loses
and by how much (ratios prop1 / peer of each metric, > 1 = prop1 worse). ``--json PATH``
writes a list of rows with keys controller, case, plant, delta, settle_2pct_s, iae, effort,
peak_tau, final_norm, max_w_rise (only for controllers with a W), status, scale (NaN -> null;
settle_2pct_s null = never settled within the run).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

from clfadapt.errors import ClfadaptError, ConfigurationError  # noqa: E402
from clfadapt.paper.scenarios import Scenario, run  # noqa: E402
from clfadapt.taskspace.baselines import PEERS, SCALE_RULES, UNTUNED, gains_text, make_peer  # noqa: E402

DEFAULT_GAINS = ROOT / "scripts" / "tuned_gains.json"
DEFAULT_DELTAS = ("0,0", "0.5,1", "adversarial")
TUNED = tuple(p for p in PEERS if p not in UNTUNED)
METRICS = ("settle_2pct_s", "iae", "effort", "peak_tau", "final_norm")
FINGERPRINT_FILES = (
    "clfadapt/peers.py", "clfadapt/taskspace.py", "clfadapt/feedback.py", "clfadapt/loop.py",
    "clfadapt/plants/paper_ode.py", "clfadapt/result.py", "clfadapt/scenarios.py",
    "clfadapt/engine.py", "clfadapt/engine_loop.py", "models/paper_plant/paper_plant.xml",
    "models/planar_pm/planar_pm.xml",
)
RTOL_COARSE, RTOL_FINE = 0.01, 0.05
DT_COARSE = 2e-3


class Skip(Exception):
    """This (plant, delta) cannot be run (yet); the message is the one-line note."""


# -- running one scenario (in a worker) ------------------------------------------------------
_FRICTION: dict[str, Any] = {}


def plant_friction(plant: str) -> Any:
    """The nominal friction model that scenarios.run_engine gives its own controller."""
    if plant != "manipulator":
        return None
    if plant not in _FRICTION:
        from clfadapt.paper.scenarios import make_view
        from clfadapt.taskspace.friction import FrictionModel

        sc = Scenario(plant=plant)
        fp = make_view(plant).friction_params()
        model = None
        if sc.compensate and (any(fp.coulomb > 0) or any(fp.viscous > 0)):
            model = FrictionModel(fp.coulomb, fp.viscous, sc.v_eps)
        _FRICTION[plant] = model
    return _FRICTION[plant]


def simulate(name: str, scale: float | None, plant: str, case: str, delta: str,
             duration: float, dt: float) -> dict[str, Any]:
    """Metrics of one run as a dict (NaN for undefined); raises Skip for unsupported ones."""
    sc = Scenario(case=case, plant=plant, delta=delta, duration=duration, dt=dt)
    try:
        if name in ("prop1", "paper-B"):  # the scenario's own controller, as sims/paper.py runs
            if name == "paper-B":
                sc = replace(sc, law="paper-B", torque_bound=scale)
            ctrl = sc.controller()
            res = run(sc)
        else:
            gamma = sc.adaptation_gain() if hasattr(sc, "adaptation_gain") else 1.0
            ctrl = make_peer(name, scale, c_true=sc.c_true(), friction=plant_friction(plant),
                             gamma=gamma)
            res = run(sc, controller=ctrl)
    except ConfigurationError as exc:
        raise Skip(f"{plant}: {exc}") from None
    except ImportError as exc:
        raise Skip(f"{plant}: {exc}") from None
    m = res.metrics()._asdict()
    row = {k: float(m[k]) for k in METRICS}
    if hasattr(ctrl, "W"):
        row["max_w_rise"] = float(m["max_w_rise"])
    row["status"] = res.status
    row["message"] = res.message
    row["saturated_fraction"] = float(m["saturated_fraction"])
    return row


def _task(args: tuple[Any, ...]) -> dict[str, Any]:
    name, scale, plant, case, delta, duration, dt = args
    base = {"controller": name, "case": case, "plant": plant, "delta": delta, "scale": scale}
    try:
        return {**base, **simulate(name, scale, plant, case, delta, duration, dt)}
    except Skip as exc:
        return {**base, "skip": str(exc)}
    except ClfadaptError as exc:
        return {**base, "status": "error", "message": str(exc)}


# -- tuning ----------------------------------------------------------------------------------
def _peak(name: str, scale: float, plant: str, dt: float) -> float:
    row = simulate(name, scale, plant, "C1", "0,0", 20.0, dt)
    p = row["peak_tau"]
    return p if row["status"] == "completed" and math.isfinite(p) else math.inf


def tune(name: str, plant: str, target: float) -> dict[str, Any]:
    """Geometric bisection of the gain scale so that peak |tau| on the C1 seed = target.

    Assumes the peak grows with the scale (it does pointwise in tau for every peer); the
    history of (scale, dt, peak) is kept so that this can be checked.
    """
    history: list[list[float]] = []  # (scale, dt, peak)

    def peak(s: float, dt: float) -> float:
        p = _peak(name, s, plant, dt)
        history.append([s, dt, p])
        return p

    def off(p: float) -> float:
        return abs(p / target - 1.0)

    def search(s0: float, dt: float, rtol: float) -> tuple[float, float]:
        p0 = peak(s0, dt)
        best = (s0, p0)
        lo = hi = s0
        for _ in range(30):  # bracket by factors of 4
            if off(best[1]) <= rtol:
                return best
            if p0 < target:
                lo, hi = hi, hi * 4.0
                p = peak(hi, dt)
            else:
                hi, lo = lo, lo / 4.0
                p = peak(lo, dt)
            if off(p) < off(best[1]):
                best = (hi if p0 < target else lo, p)
            if (p >= target) == (p0 < target):
                break
        for _ in range(40):
            if off(best[1]) <= rtol:
                break
            mid = math.sqrt(lo * hi)
            pm = peak(mid, dt)
            if pm < target:
                lo = mid
            else:
                hi = mid
            if off(pm) < off(best[1]):
                best = (mid, pm)
        return best

    s0 = target / math.sqrt(2.0) if name in ("paper-B", "ref10") else 1.0
    scale, _ = search(s0, DT_COARSE, RTOL_COARSE)
    fine = peak(scale, 1e-3)
    if off(fine) > RTOL_FINE:  # the coarse step misled: search again at the fine step
        scale, fine = search(scale, 1e-3, RTOL_COARSE)
    sc = Scenario(plant=plant)
    gamma = sc.adaptation_gain() if hasattr(sc, "adaptation_gain") else 1.0
    return {"scale": scale, "peak": fine, "ratio": fine / target,
            "gains": gains_text(name, scale, gamma), "history": history}


def _tune_task(args: tuple[str, str, float]) -> tuple[str, str, dict[str, Any] | str]:
    name, plant, target = args
    try:
        return name, plant, tune(name, plant, target)
    except Skip as exc:
        return name, plant, str(exc)


def fingerprint() -> str:
    h = hashlib.sha256()
    for rel in FINGERPRINT_FILES:
        p = ROOT / rel
        h.update(rel.encode())
        h.update(p.read_bytes() if p.exists() else b"-")
    return h.hexdigest()[:16]


def tuned_gains(plants: list[str], pool: ProcessPoolExecutor, path: Path, retune: bool,
                notes: list[str]) -> dict[str, dict[str, Any]]:
    """{plant: {"target_peak": ..., "peers": {name: {...}}}} from the cache or recomputed."""
    fp = fingerprint()
    cache: dict[str, Any] = {}
    if path.exists() and not retune:
        try:
            cache = json.loads(path.read_text())
        except (OSError, ValueError):
            cache = {}
    if cache.get("fingerprint") != fp:
        cache = {"fingerprint": fp, "plants": {}}
    cache["rule"] = ("peak |tau| (Euclidean, max over t) of each peer on the C1 seed "
                     "(delta 0, default x0, 20 s) equal to prop1's, by bisection on one scalar "
                     f"scale: {RTOL_COARSE:.0%} at dt {DT_COARSE}, verified within "
                     f"{RTOL_FINE:.0%} at dt 1e-3")
    cache["scale_rules"] = SCALE_RULES
    todo = [p for p in plants if p not in cache["plants"]
            or set(cache["plants"][p].get("peers", {})) != set(TUNED)]
    targets: dict[str, float] = {}
    for plant in todo:
        try:
            targets[plant] = simulate("prop1", None, plant, "C1", "0,0", 20.0, 1e-3)["peak_tau"]
        except Skip as exc:
            notes.append(f"skipped plant {plant} (tuning): {exc}")
    jobs = [(name, plant, targets[plant]) for plant in targets for name in TUNED]
    for plant in targets:
        cache["plants"][plant] = {"target_peak": targets[plant], "peers": {}}
    for name, plant, out in pool.map(_tune_task, jobs):
        if isinstance(out, str):
            notes.append(f"tuning {name} on {plant} skipped: {out}")
            continue
        cache["plants"][plant]["peers"][name] = out
    if todo:
        path.write_text(json.dumps(cache, indent=1) + "\n")
    return cache["plants"]


# -- reporting -------------------------------------------------------------------------------
def _fmt(v: Any, nd: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    if not math.isfinite(v):
        return "never" if math.isnan(v) else "inf"
    if v != 0 and (abs(v) >= 1e4 or abs(v) < 1e-3):
        return f"{v:.2e}"
    return f"{v:.{nd}f}"


def _better(x: float) -> float:
    """Metric value for comparison: NaN (never settled) counts as infinitely bad."""
    return math.inf if math.isnan(x) else x


def report(rows: list[dict[str, Any]], gains: dict[str, dict[str, Any]], gain_plant: dict[str, str],
           notes: list[str]) -> str:
    out: list[str] = ["# Controller comparison", ""]
    out.append("## Tuning (fairness rule)")
    out.append("")
    out.append("Each peer's scalar gain scale is bisected so that its peak |tau| on the C1 seed "
               "(delta 0, default x0, 20 s) equals prop1's. Gain shapes:")
    out.append("")
    for name in PEERS:
        out.append(f"- `{name}`: {SCALE_RULES[name]}")
    out.append("")
    for plant, g in gains.items():
        out.append(f"### {plant}: prop1's peak |tau| = {g['target_peak']:.4f}")
        out.append("")
        out.append("| controller | scale | gains | peak at dt 1e-3 | peak / prop1's |")
        out.append("|---|---|---|---|---|")
        for name, t in g["peers"].items():
            out.append(f"| {name} | {t['scale']:.5g} | {t['gains']} | {t['peak']:.4f} | "
                       f"{t['ratio']:.4f} |")
        out.append("")
    plants = sorted({r["plant"] for r in rows if "skip" not in r},
                    key=lambda p: ("ode", "mujoco", "manipulator").index(p)
                    if p in ("ode", "mujoco", "manipulator") else 9)
    for plant in plants:
        src = gain_plant.get(plant, plant)
        out.append(f"## Results: plant `{plant}` (gains tuned on `{src}`)")
        out.append("")
        out.append("| controller | case | delta | settle 2% [s] | IAE | effort | peak tau | "
                   "final |x| | max W rise | status |")
        out.append("|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            if r["plant"] != plant or "skip" in r:
                continue
            if "iae" not in r:
                out.append(f"| {r['controller']} | {r['case']} | {r['delta']} | - | - | - | - | "
                           f"- | - | {r.get('status')}: {r.get('message', '')} |")
                continue
            st = r["status"] if r["status"] == "completed" else f"{r['status']}: {r['message']}"
            out.append(
                f"| {r['controller']} | {r['case']} | {r['delta']} | {_fmt(r['settle_2pct_s'])} "
                f"| {_fmt(r['iae'])} | {_fmt(r['effort'], 1)} | {_fmt(r['peak_tau'])} | "
                f"{_fmt(r['final_norm'])} | {_fmt(r.get('max_w_rise'))} | {st} |")
        out.append("")
    out.extend(losses(rows))
    if notes:
        out.append("## Notes")
        out.append("")
        out.extend(f"- {n}" for n in notes)
        out.append("")
    return "\n".join(out)


LOSS_MARGIN = 0.01  # a ratio within 1% of 1 is a tie (peak |tau| is matched to 5% anyway)


def _ratio(a: float, b: float) -> float:
    """prop1 / peer of a lower-is-better metric; inf/NaN (never settled) is infinitely bad."""
    a, b = _better(a), _better(b)
    if a == b:
        return 1.0
    if math.isinf(a):
        return math.inf
    if math.isinf(b):
        return 0.0
    return math.inf if b == 0 else a / b


def losses(rows: list[dict[str, Any]]) -> list[str]:
    """Where prop1 loses: ratio prop1 / peer > 1 + LOSS_MARGIN of a lower-is-better metric.

    A peer run that did not complete (diverged, error) wins nothing: its metrics cover only
    the part of the run before it stopped.
    """
    out = ["## Where prop1 loses (ratio prop1 / peer; > 1 means prop1 is worse)", "",
           f"Only ratios above {1 + LOSS_MARGIN:g} count; a peer run that did not complete wins "
           "nothing; `ref10-raw` is not torque-matched (ref10 as specified: see its peak |tau|).",
           ""]
    ok = [r for r in rows if "iae" in r]
    ref = {(r["plant"], r["case"], r["delta"]): r for r in ok if r["controller"] == "prop1"}
    summary: dict[tuple[str, str, str], list[tuple[float, str]]] = {}
    out.append("| plant | case | delta | peer | " + " | ".join(METRICS) + " |")
    out.append("|---|---|---|---|" + "---|" * len(METRICS))
    for r in ok:
        key = (r["plant"], r["case"], r["delta"])
        if r["controller"] == "prop1" or key not in ref or r["status"] != "completed":
            continue
        p = ref[key]
        cells, lost = [], False
        for m in METRICS:
            ratio = _ratio(p[m], r[m])
            if ratio > 1.0 + LOSS_MARGIN:
                lost = True
                summary.setdefault((r["plant"], r["controller"], m), []).append(
                    (ratio, f"{r['case']}/{r['delta']}"))
                cells.append(f"**{_fmt(ratio, 2)}**")
            else:
                cells.append(_fmt(ratio, 2))
        if lost:
            out.append(f"| {key[0]} | {key[1]} | {key[2]} | {r['controller']} | "
                       + " | ".join(cells) + " |")
    out.append("")
    out.append("Summary (over the scenarios of each plant):")
    out.append("")
    for (plant, peer, m), lst in sorted(summary.items()):
        n = sum(1 for r in ok if r["plant"] == plant and r["controller"] == peer)
        worst = max(lst)
        best = min(lst)
        out.append(f"- {plant}: prop1 loses to {peer} on {m} in {len(lst)}/{n} scenarios; "
                   f"ratio {_fmt(best[0], 2)} ({best[1]}) to {_fmt(worst[0], 2)} ({worst[1]})")
    failed = sorted({(r["plant"], r["controller"]) for r in ok if r["status"] != "completed"})
    for plant, peer in failed:
        bad = [f"{r['case']}/{r['delta']}" for r in ok if r["plant"] == plant
               and r["controller"] == peer and r["status"] != "completed"]
        out.append(f"- {plant}: {peer} did not complete in {', '.join(bad)}")
    unsettled = sorted({(r["plant"], r["controller"]) for r in ok
                        if r["status"] == "completed" and math.isnan(r["settle_2pct_s"])})
    for plant, peer in unsettled:
        bad = [f"{r['case']}/{r['delta']}" for r in ok if r["plant"] == plant
               and r["controller"] == peer and r["status"] == "completed"
               and math.isnan(r["settle_2pct_s"])]
        out.append(f"- {plant}: {peer} completed but never reached 2% in {', '.join(bad)}")
    out.append("")
    return out


def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plants", default="ode")
    ap.add_argument("--cases", default="C1,C2")
    ap.add_argument("--deltas", default=";".join(DEFAULT_DELTAS),
                    help="';'-separated delta specs (d1,d2 | adversarial | sin)")
    ap.add_argument("--controllers", default=",".join(PEERS))
    ap.add_argument("--json", type=Path)
    ap.add_argument("--gains", type=Path, default=DEFAULT_GAINS)
    ap.add_argument("--retune", action="store_true")
    ap.add_argument("--tune-on", choices=("each", "ode"), default="each")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    args = ap.parse_args(argv)
    plants = [p for p in args.plants.split(",") if p]
    cases = [c for c in args.cases.split(",") if c]
    deltas = [d for d in args.deltas.split(";") if d]
    names = [n for n in args.controllers.split(",") if n]
    for n in names:
        if n not in PEERS:
            ap.error(f"unknown controller {n!r} (choose from {', '.join(PEERS)})")
    notes: list[str] = []
    t0 = time.time()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        tune_plants = ["ode"] if args.tune_on == "ode" else plants
        gains = tuned_gains(tune_plants, pool, args.gains, args.retune, notes)
        gain_plant = {p: ("ode" if args.tune_on == "ode" else p) for p in plants}
        tasks = []
        for plant in plants:
            g = gains.get(gain_plant[plant])
            if g is None:
                continue
            for name in names:
                scale = None if name in UNTUNED else g["peers"].get(name, {}).get("scale")
                if name not in UNTUNED and scale is None:
                    continue
                for case in cases:
                    for delta in deltas:
                        tasks.append((name, scale, plant, case, delta, args.duration, args.dt))
        rows = list(pool.map(_task, tasks))
    skipped = sorted({r["skip"] for r in rows if "skip" in r})
    notes.extend(f"skipped: {s}" for s in skipped)
    for g_plant, g in gains.items():  # the cached gains must still meet the rule
        for name in g["peers"]:
            seed = [r for r in rows if r["plant"] == g_plant and r["controller"] == name
                    and r["case"] == "C1" and r["delta"] == "0,0" and "iae" in r]
            if seed and args.duration == 20.0 and args.dt == 1e-3:
                ratio = seed[0]["peak_tau"] / g["target_peak"]
                if abs(ratio - 1.0) > RTOL_FINE:
                    notes.append(f"{name} on {g_plant}: seed peak / prop1's = {ratio:.3f}, "
                                 "outside 5%: rerun with --retune")
    notes.append(f"wall time {time.time() - t0:.1f} s with {args.workers} workers")
    print(report(rows, {p: gains[p] for p in gains}, gain_plant, notes))
    if args.json:
        keep = ("controller", "case", "plant", "delta", *METRICS, "max_w_rise", "status",
                "scale")
        out = [{k: _jsonable(r[k]) for k in keep if k in r} for r in rows if "skip" not in r]
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
