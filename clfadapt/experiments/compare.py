"""A fair comparison of the paper's controller (prop1) with its peers
(:mod:`clfadapt.taskspace.baselines`): tuning every peer to prop1's torque budget, running the
comparison, its tables and the cache of tuned gains. ``scripts/compare_controllers.py`` is the
command line over this module.

Fairness rule (tuning, not a common torque bound): every peer has one scalar gain scale with
fixed gain shapes (``SCALE_RULES``). The scale is set by geometric bisection so that the peer's
peak |tau| (``metrics().peak_tau``, the Euclidean norm over time) on the C1 seed scenario
(delta = 0, the plant's default x0, 20 s) equals prop1's there: to 1% at dt = 2e-3 during the
bisection, then verified at dt = 1e-3 and refined there if it is off by more than 5%
(:class:`TuneSettings`). prop1 itself is not tuned (it is the reference, at its defaults).
prop1 and paper-B run as the scenario's own controller (``Scenario.controller()``); the other
peers get the scenario's adaptation gain (the robot's ``gamma``: 1e4 on the manipulator, which
works in metres) and the plant's nominal friction model
(:func:`clfadapt.run.scenarios.friction_model` of the view the run uses), as prop1 does. The
oracle computed torque uses the true C: it is a known-model bound, not a competitor.

On the engine plants (the registered robots, :func:`clfadapt.run.scenarios.plants`) the seed is
the same case on that plant (its default x0); with ``tune_on="each"`` each plant gets its own
tuning (the manipulator works in metres and real masses, so ode gains mean nothing there), with
``"ode"`` the ode gains are used everywhere. A plant that ``scenarios.run`` cannot run
(ConfigurationError) is skipped with a one-line note, as is a delta a plant does not support.

The tuned scales are cached (:func:`tuned_gains`) with a fingerprint of the source files they
depend on (:func:`fingerprint_files`); a mismatch, a missing entry or ``retune`` recomputes them.
The cache is a file of the user's (:func:`default_gains_path`: ``$XDG_CACHE_HOME/clfadapt``, else
``~/.cache/clfadapt``, named after the fingerprint and the tuning rule), never a tracked file of
the repository; it is written atomically, and only when something was tuned.

Every request is checked before a process starts (:func:`check_request`): an unknown plant,
case, controller or delta, a bad duration or dt, or fewer than one worker is a
ConfigurationError (exit 2 in the script), and cannot wipe the cache with an empty tuning. The
pool's workers end with the parent (:mod:`clfadapt.experiments.workers`).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from clfadapt import robots
from clfadapt.errors import ClfadaptError, ConfigurationError
from clfadapt.io.summary import fmt, markdown_table
from clfadapt.run.scenarios import Scenario, friction_model, plants, prepare_view, run
from clfadapt.taskspace.baselines import PEERS, SCALE_RULES, UNTUNED, gains_text, make_peer

__all__ = [
    "DEFAULT_DELTAS", "METRICS", "TUNED", "Comparison", "Skip", "TuneSettings",
    "cache_problem", "check_request", "compare", "default_gains_path", "fingerprint",
    "gains_file_problem", "json_rows", "losses", "report", "simulate", "tune", "tuned_gains",
]

DEFAULT_DELTAS = ("0,0", "0.5,1", "adversarial")
TUNED = tuple(p for p in PEERS if p not in UNTUNED)
METRICS = ("settle_2pct_s", "iae", "effort", "peak_tau", "final_norm")
JSON_KEYS = ("controller", "case", "plant", "delta", *METRICS, "max_w_rise", "status", "scale")
LOSS_MARGIN = 0.01  # a ratio within 1% of 1 is a tie (peak |tau| is matched to 5% anyway)

Mapper = Callable[[Callable[[Any], Any], Iterable[Any]], Iterator[Any]]


@dataclass(frozen=True)
class TuneSettings:
    """The seed scenario of the torque matching and its tolerances."""

    case: str = "C1"
    delta: str = "0,0"
    duration: float = 20.0  # [s]
    dt_coarse: float = 2e-3  # [s] step of the bisection
    dt_fine: float = 1e-3  # [s] step of the verification (and of the comparison runs)
    rtol_coarse: float = 0.01  # bisection target: |peak / target - 1| <= this
    rtol_fine: float = 0.05  # verification: refine at dt_fine if off by more than this


DEFAULT_TUNING = TuneSettings()


class Skip(Exception):
    """This (plant, delta) cannot be run (yet); the message is the one-line note."""


# -- running one scenario ----------------------------------------------------------------------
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
            sc.validate()
            kwargs: dict[str, Any] = {}
            friction = None
            if sc.robot() is not None:  # an engine plant: compensate the model's friction
                view = prepare_view(sc)
                friction = friction_model(sc, view)
                kwargs["view"] = view
            ctrl = make_peer(name, scale, c_true=sc.c_true(), friction=friction,
                             gamma=sc.adaptation_gain())
            res = run(sc, controller=ctrl, **kwargs)
    except (ConfigurationError, ImportError) as exc:
        raise Skip(f"{plant}: {exc}") from None
    if res.status == "interrupted":  # Ctrl-C or SIGTERM stopped the run: stop the comparison
        raise KeyboardInterrupt(res.message)
    m = res.metrics()._asdict()
    row = {k: float(m[k]) for k in METRICS}
    if hasattr(ctrl, "W"):
        row["max_w_rise"] = float(m["max_w_rise"])
    row["status"] = res.status
    row["message"] = res.message
    row["saturated_fraction"] = float(m["saturated_fraction"])
    return row


def run_task(args: tuple[Any, ...]) -> dict[str, Any]:
    """One comparison row: (name, scale, plant, case, delta, duration, dt) -> its metrics, or
    a ``skip`` note, or status "error" (a picklable top-level function, for process pools)."""
    name, scale, plant, case, delta, duration, dt = args
    base = {"controller": name, "case": case, "plant": plant, "delta": delta, "scale": scale}
    try:
        return {**base, **simulate(name, scale, plant, case, delta, duration, dt)}
    except Skip as exc:
        return {**base, "skip": str(exc)}
    except ClfadaptError as exc:
        return {**base, "status": "error", "message": str(exc)}


# -- tuning ------------------------------------------------------------------------------------
def seed_peak(name: str, scale: float | None, plant: str, dt: float,
              settings: TuneSettings = DEFAULT_TUNING) -> float:
    """Peak |tau| of ``name`` at ``scale`` on the seed scenario; inf if the run failed."""
    row = simulate(name, scale, plant, settings.case, settings.delta, settings.duration, dt)
    p = row["peak_tau"]
    return p if row["status"] == "completed" and math.isfinite(p) else math.inf


def tune(name: str, plant: str, target: float,
         settings: TuneSettings = DEFAULT_TUNING,
         seed: Callable[[float, float], float] | None = None) -> dict[str, Any]:
    """Geometric bisection of the gain scale so that peak |tau| on the seed = target.

    Assumes the peak grows with the scale (it does pointwise in tau for every peer); the
    history of (scale, dt, peak) is kept so that this can be checked. Returns scale, peak (at
    ``dt_fine``), ratio (peak / target), gains (in words) and history. ``seed(scale, dt)``
    replaces the seed run's peak (:func:`seed_peak`), e.g. for a tracking comparison.
    """
    history: list[list[float]] = []  # (scale, dt, peak)

    def peak(s: float, dt: float) -> float:
        p = seed_peak(name, s, plant, dt, settings) if seed is None else seed(s, dt)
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
    scale, _ = search(s0, settings.dt_coarse, settings.rtol_coarse)
    fine = peak(scale, settings.dt_fine)
    if off(fine) > settings.rtol_fine:  # the coarse step misled: search again at the fine step
        scale, fine = search(scale, settings.dt_fine, settings.rtol_coarse)
    gamma = Scenario(plant=plant).adaptation_gain()
    return {"scale": scale, "peak": fine, "ratio": fine / target,
            "gains": gains_text(name, scale, gamma), "history": history}


def _tune_task(args: tuple[str, str, float, TuneSettings]) -> tuple[str, str, dict[str, Any] | str]:
    name, plant, target, settings = args
    try:
        return name, plant, tune(name, plant, target, settings)
    except Skip as exc:
        return name, plant, str(exc)


def fingerprint_files() -> list[Path]:
    """The files the tuned gains depend on: the controllers, plants, loops and metrics, and
    every registered robot's model."""
    import clfadapt.control.controller as m_controller
    import clfadapt.io.result as m_result
    import clfadapt.paper.ode_plant as m_ode_plant
    import clfadapt.robots.base as m_base
    import clfadapt.run.scenarios as m_scenarios
    import clfadapt.sim.engine_loop as m_engine_loop
    import clfadapt.sim.ode_loop as m_ode_loop
    import clfadapt.taskspace.baselines as m_baselines
    import clfadapt.taskspace.controller as m_ts_controller

    mods = (m_baselines, m_ts_controller, m_controller, m_ode_loop, m_ode_plant, m_result,
            m_scenarios, m_base, m_engine_loop)
    files = [Path(m.__file__) for m in mods if m.__file__]
    for name in robots.names():
        spec = robots.get(name)
        files += [Path(sys.modules[spec.view.__module__].__file__ or ""), Path(spec.xml)]
    return files


def fingerprint() -> str:
    """A hash of :func:`fingerprint_files` (names relative to the package's parent)."""
    import clfadapt

    root = Path(clfadapt.__file__).resolve().parents[1]
    h = hashlib.sha256()
    for p in fingerprint_files():
        p = p.resolve()
        h.update((p.relative_to(root).as_posix() if p.is_relative_to(root) else p.name).encode())
        h.update(p.read_bytes() if p.exists() else b"-")
    return h.hexdigest()[:16]


def tuning_rule(settings: TuneSettings = DEFAULT_TUNING) -> str:
    """The rule in words, as the cache records it."""
    fine = "1e-3" if settings.dt_fine == 1e-3 else f"{settings.dt_fine:g}"
    return ("peak |tau| (Euclidean, max over t) of each peer on the C1 seed "
            "(delta 0, default x0, 20 s) equal to prop1's, by bisection on one scalar "
            f"scale: {settings.rtol_coarse:.0%} at dt {settings.dt_coarse}, verified within "
            f"{settings.rtol_fine:.0%} at dt {fine}")


def cache_dir() -> Path:
    """``$XDG_CACHE_HOME/clfadapt``, else ``~/.cache/clfadapt``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "clfadapt"


def default_gains_path(settings: TuneSettings = DEFAULT_TUNING) -> Path:
    """The user's cache file for the tuned gains of these sources and this tuning rule."""
    rule = hashlib.sha256(repr(settings).encode()).hexdigest()[:8]  # all of the rule
    return cache_dir() / f"tuned_gains-{fingerprint()}-{rule}.json"


def check_request(plants_: list[str], cases: list[str], deltas: list[str], names: list[str],
                  duration: float, dt: float, workers: int) -> None:
    """ConfigurationError (one line) for anything :func:`compare` cannot run."""
    from clfadapt.run.scenarios import count_steps, parse_case, parse_delta

    for what, given in (("plants", plants_), ("cases", cases), ("deltas", deltas),
                        ("controllers", names)):
        if not given:
            raise ConfigurationError(f"no {what} given")
    for p in plants_:
        if p not in plants():
            raise ConfigurationError(f"unknown plant {p!r} (choose from {', '.join(plants())})")
    for c in cases:
        parse_case(c)
    for d in deltas:
        parse_delta(d)
    for n in names:
        if n not in PEERS:
            raise ConfigurationError(f"unknown controller {n!r} (choose from {', '.join(PEERS)})")
    count_steps(duration, dt)  # --duration 1e308: OverflowError before
    if type(workers) is not int or workers < 1:
        raise ConfigurationError(f"workers must be an integer >= 1, got {workers!r}")


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def cache_problem(cache: Any) -> str | None:
    """What makes ``cache`` (a parsed ``--gains`` file) not the shape :func:`tuned_gains`
    writes, in a few words; None when it is that shape. A JSON list, ``plants.ode = []`` or a
    string scale were tracebacks."""
    if not isinstance(cache, dict):
        return f"a JSON {type(cache).__name__}, not an object"
    plants_ = cache.get("plants", {})
    if not isinstance(plants_, dict):
        return "its plants is not an object"
    for plant, g in plants_.items():
        where = f"plants.{plant}"
        if not isinstance(g, dict):
            return f"{where} is not an object"
        if not _number(g.get("target_peak")):
            return f"{where}.target_peak is not a number"
        peers = g.get("peers", {})
        if not isinstance(peers, dict):
            return f"{where}.peers is not an object"
        for name, t in peers.items():
            if not isinstance(t, dict):
                return f"{where}.peers.{name} is not an object"
            for key in ("scale", "peak", "ratio"):
                if not _number(t.get(key)):
                    return f"{where}.peers.{name}.{key} is not a number"
            if not isinstance(t.get("gains"), str):
                return f"{where}.peers.{name}.gains is not a string"
    return None


def gains_file_problem(path: Path) -> str | None:
    """:func:`cache_problem` of the JSON file at ``path``; None when there is no such file or
    it is not JSON (that is :func:`clfadapt.io.outputs.check_cli`'s to say)."""
    try:
        cache = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return cache_problem(cache)


def _write_cache(path: Path, cache: dict[str, Any], notes: list[str]) -> None:
    from clfadapt.io.outputs import write_text

    try:
        write_text(path, json.dumps(cache, indent=1) + "\n")
    except OSError as exc:  # the gains are still used; only the cache is lost
        notes.append(f"could not write the gains cache {path}: {exc.strerror or exc}")


def tuned_gains(plants_: list[str], path: Path | None, retune: bool = False,
                notes: list[str] | None = None, mapper: Mapper = map,
                settings: TuneSettings = DEFAULT_TUNING) -> dict[str, dict[str, Any]]:
    """{plant: {"target_peak": ..., "peers": {name: {...}}}} from the cache or recomputed.

    The cache at ``path`` (None: no cache) holds the fingerprint of the sources; a mismatch, a
    missing plant or peer, or ``retune`` recomputes, and then the cache is rewritten. Notes on
    skipped plants and peers are appended to ``notes``; ``mapper`` runs the tuning jobs
    (``map``, or a process pool's ``map``).
    """
    notes = [] if notes is None else notes
    fp = fingerprint()
    cache: dict[str, Any] = {}
    if path is not None and path.exists() and not retune:
        try:
            cache = json.loads(path.read_text())
        except (OSError, ValueError):
            cache = {}
        problem = cache_problem(cache)
        if problem is not None:  # replaced (the command line refuses it without --force)
            notes.append(f"the gains cache {path} was not one ({problem}): retuned")
            cache = {}
    if cache.get("fingerprint") != fp:
        cache = {"fingerprint": fp, "plants": {}}
    cache["rule"] = tuning_rule(settings)
    cache["scale_rules"] = SCALE_RULES
    todo = [p for p in plants_ if p not in cache["plants"]
            or set(cache["plants"][p].get("peers", {})) != set(TUNED)]
    targets: dict[str, float] = {}
    for plant in todo:
        try:
            targets[plant] = simulate("prop1", None, plant, settings.case, settings.delta,
                                      settings.duration, settings.dt_fine)["peak_tau"]
        except Skip as exc:
            notes.append(f"skipped plant {plant} (tuning): {exc}")
    jobs = [(name, plant, targets[plant], settings) for plant in targets for name in TUNED]
    for plant in targets:
        cache["plants"][plant] = {"target_peak": targets[plant], "peers": {}}
    for name, plant, out in mapper(_tune_task, jobs):
        if isinstance(out, str):
            notes.append(f"tuning {name} on {plant} skipped: {out}")
            continue
        cache["plants"][plant]["peers"][name] = out
    if targets and path is not None:
        _write_cache(path, cache, notes)
    return cache["plants"]


# -- the comparison ----------------------------------------------------------------------------
@dataclass
class Comparison:
    """Rows of a comparison, the gains they used and the notes for the report."""

    rows: list[dict[str, Any]]
    gains: dict[str, dict[str, Any]]
    gain_plant: dict[str, str]  # plant -> the plant its gains were tuned on
    notes: list[str] = field(default_factory=list)

    def report(self) -> str:
        return report(self.rows, self.gains, self.gain_plant, self.notes)

    def json_rows(self) -> list[dict[str, Any]]:
        return json_rows(self.rows)


def tasks(plants_: list[str], names: list[str], cases: list[str], deltas: list[str],
          gains: dict[str, dict[str, Any]], gain_plant: dict[str, str], duration: float,
          dt: float) -> list[tuple[Any, ...]]:
    """The comparison runs (arguments of :func:`run_task`); peers without gains are left out."""
    out = []
    for plant in plants_:
        g = gains.get(gain_plant[plant])
        if g is None:
            continue
        for name in names:
            scale = None if name in UNTUNED else g["peers"].get(name, {}).get("scale")
            if name not in UNTUNED and scale is None:
                continue
            for case in cases:
                for delta in deltas:
                    out.append((name, scale, plant, case, delta, duration, dt))
    return out


def compare(plants_: list[str], cases: list[str], deltas: list[str], names: list[str], *,
            gains_path: Path | None, retune: bool = False, tune_on: str = "each",
            workers: int = 2, duration: float = 20.0, dt: float = 1e-3,
            settings: TuneSettings = DEFAULT_TUNING) -> Comparison:
    """Tune (or read the cached gains), run every (plant, peer, case, delta), check the cached
    gains still meet the rule. ``tune_on``: "each" (every plant its own gains) or "ode".
    Everything is checked first (:func:`check_request`)."""
    check_request(plants_, cases, deltas, names, duration, dt, workers)
    if tune_on not in ("each", "ode"):
        raise ConfigurationError(f"tune_on must be 'each' or 'ode', got {tune_on!r}")
    from clfadapt.experiments.workers import end_with_parent, stop_workers

    notes: list[str] = []
    t0 = time.time()
    with ProcessPoolExecutor(max_workers=workers, initializer=end_with_parent,
                             initargs=(None,)) as pool:
        try:
            tune_plants = ["ode"] if tune_on == "ode" else plants_
            gains = tuned_gains(tune_plants, gains_path, retune, notes, pool.map, settings)
            gain_plant = {p: ("ode" if tune_on == "ode" else p) for p in plants_}
            rows = list(pool.map(run_task, tasks(plants_, names, cases, deltas, gains,
                                                 gain_plant, duration, dt)))
        except BaseException:  # Ctrl-C, SIGTERM: the workers go too, at once
            stop_workers(pool)  # before shutdown, which forgets the processes
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    skipped = sorted({r["skip"] for r in rows if "skip" in r})
    notes.extend(f"skipped: {s}" for s in skipped)
    notes.extend(check_gains(rows, gains, duration, dt, settings))
    notes.append(f"wall time {time.time() - t0:.1f} s with {workers} workers")
    return Comparison(rows, gains, gain_plant, notes)


def check_gains(rows: list[dict[str, Any]], gains: dict[str, dict[str, Any]], duration: float,
                dt: float, settings: TuneSettings = DEFAULT_TUNING) -> list[str]:
    """Notes for the (cached) gains whose seed run in ``rows`` misses the rule (only when the
    rows ran the seed's duration and fine step)."""
    notes = []
    for g_plant, g in gains.items():
        for name in g["peers"]:
            seed = [r for r in rows if r["plant"] == g_plant and r["controller"] == name
                    and r["case"] == settings.case and r["delta"] == settings.delta
                    and "iae" in r]
            if seed and duration == settings.duration and dt == settings.dt_fine:
                ratio = seed[0]["peak_tau"] / g["target_peak"]
                if abs(ratio - 1.0) > settings.rtol_fine:
                    notes.append(f"{name} on {g_plant}: seed peak / prop1's = {ratio:.3f}, "
                                 f"outside {settings.rtol_fine:.0%}: rerun with --retune")
    return notes


# -- reporting ---------------------------------------------------------------------------------
def _better(x: float) -> float:
    """Metric value for comparison: NaN (never settled) counts as infinitely bad."""
    return math.inf if math.isnan(x) else x


def _plant_order(plant: str) -> int:
    order = plants()
    return order.index(plant) if plant in order else len(order)


def report(rows: list[dict[str, Any]], gains: dict[str, dict[str, Any]],
           gain_plant: dict[str, str], notes: list[str]) -> str:
    """The markdown report: tuning tables, one results table per plant, losses, notes."""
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
        out.append(markdown_table(
            ("controller", "scale", "gains", "peak at dt 1e-3", "peak / prop1's"),
            [(name, f"{t['scale']:.5g}", t["gains"], f"{t['peak']:.4f}", f"{t['ratio']:.4f}")
             for name, t in g["peers"].items()]))
        out.append("")
    for plant in sorted({r["plant"] for r in rows if "skip" not in r}, key=_plant_order):
        src = gain_plant.get(plant, plant)
        out.append(f"## Results: plant `{plant}` (gains tuned on `{src}`)")
        out.append("")
        table = []
        for r in rows:
            if r["plant"] != plant or "skip" in r:
                continue
            if "iae" not in r:
                table.append((r["controller"], r["case"], r["delta"], *["-"] * 6,
                              f"{r.get('status')}: {r.get('message', '')}"))
                continue
            st = r["status"] if r["status"] == "completed" else f"{r['status']}: {r['message']}"
            table.append((r["controller"], r["case"], r["delta"], fmt(r["settle_2pct_s"]),
                          fmt(r["iae"]), fmt(r["effort"], 1), fmt(r["peak_tau"]),
                          fmt(r["final_norm"]), fmt(r.get("max_w_rise")), st))
        out.append(markdown_table(
            ("controller", "case", "delta", "settle 2% [s]", "IAE", "effort", "peak tau",
             "final |x|", "max W rise", "status"), table))
        out.append("")
    out.extend(losses(rows))
    if notes:
        out.append("## Notes")
        out.append("")
        out.extend(f"- {n}" for n in notes)
        out.append("")
    return "\n".join(out)


def ratio(a: float, b: float) -> float:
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
    table = []
    for r in ok:
        key = (r["plant"], r["case"], r["delta"])
        if r["controller"] == "prop1" or key not in ref or r["status"] != "completed":
            continue
        p = ref[key]
        cells, lost = [], False
        for m in METRICS:
            q = ratio(p[m], r[m])
            if q > 1.0 + LOSS_MARGIN:
                lost = True
                summary.setdefault((r["plant"], r["controller"], m), []).append(
                    (q, f"{r['case']}/{r['delta']}"))
                cells.append(f"**{fmt(q, 2)}**")
            else:
                cells.append(fmt(q, 2))
        if lost:
            table.append((*key, r["controller"], *cells))
    out.append(markdown_table(("plant", "case", "delta", "peer", *METRICS), table))
    out.append("")
    out.append("Summary (over the scenarios of each plant):")
    out.append("")
    for (plant, peer, m), lst in sorted(summary.items()):
        n = sum(1 for r in ok if r["plant"] == plant and r["controller"] == peer)
        worst = max(lst)
        best = min(lst)
        out.append(f"- {plant}: prop1 loses to {peer} on {m} in {len(lst)}/{n} scenarios; "
                   f"ratio {fmt(best[0], 2)} ({best[1]}) to {fmt(worst[0], 2)} ({worst[1]})")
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


def json_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows as ``--json`` writes them: ``JSON_KEYS`` only, NaN/inf -> None, no skips."""
    return [{k: _jsonable(r[k]) for k in JSON_KEYS if k in r} for r in rows if "skip" not in r]

