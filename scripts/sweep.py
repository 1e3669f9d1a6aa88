"""Monte-Carlo robustness sweep: the CLF robust adaptive law on N random uncertain plants.

Usage::

    python scripts/sweep.py [--n 100] [--seed 0] [--workers K] [--plant {ode,mujoco,manipulator}]
                            [--duration 20] [--dt 1e-3] [--delta {mix,sin,const,adversarial}]
                            [--x0-radius R] [--c-range 20] [--gamma G] [--worst 5]
                            [--json PATH]
    python scripts/sweep.py --replay SEED [the sweep's --plant/--duration/--dt/--delta/...]
                            [--json PATH] [--npz PATH]
    python scripts/sweep.py --bench-workers 1,2 [--n 40 ...]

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
  (r = R sqrt(u), u uniform in [0.01, 1]). R is 10 for ``ode`` and ``mujoco`` and 0.08 m for
  ``manipulator`` (relative to home; its reachable workspace there is >= 11 cm with
  cond(J) <= 2). The same seed gives the same C, delta and direction on every plant.

The controller is the default of :class:`clfadapt.paper.scenarios.Scenario`: law ``prop1``, robust
term ``worst-case``, Gamma = 1 (1e4 on the manipulator, whose lengths are in metres rather than
the paper's centimetres; ``--gamma`` overrides it), C_hat(0) = 0, no torque bound.

Determinism: case i of master seed S has the seed ``SeedSequence([S, i]).generate_state(1)[0]``
(a uint32, printed with each worst case); its parameters depend on nothing else, and results are
collected by index, so the output does not depend on ``--workers``. The only keys of the JSON
that do are ``workers``, ``chunksize``, ``wall_s`` and ``cpu_s``.

Success = the run completed and |x(t)| stayed below 2% of |x(0)| from some t <= T on
(``SimulationResult.metrics().settle_2pct_s``). Failures are ``not_settled`` (completed, still
above 2% at T), ``diverged`` (|x| ran away or became non-finite) or ``error`` (e.g. the
manipulator reached a singular configuration).

Exit status: 0 on success (whatever the success rate), 2 on bad arguments (one line on stderr),
130 when interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, NoReturn

# Each case is a long loop of scalar Python and tiny numpy calls: BLAS threads only compete
# with the other workers. Set before numpy is first imported (here and in every worker).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

PLANTS = ("ode", "mujoco", "manipulator")
DELTA_MODES = ("mix", "sin", "const", "adversarial")
DEFAULT_RADIUS = {"ode": 10.0, "mujoco": 10.0, "manipulator": 0.08}
PERCENTILES = (5, 25, 50, 75, 95)
RUN_KEYS = ("workers", "chunksize", "wall_s", "cpu_s")  # the only keys that depend on the run
OMEGA_RANGE = (0.1, 10.0)  # [rad/s] log-uniform range of the sinusoid frequencies
RADIUS_MIN_FRACTION = 0.1  # r in [R/10, R]: the 2% criterion is relative to |x0| > 0


@dataclass(frozen=True)
class Config:
    """What every case of a sweep shares."""

    plant: str = "ode"
    duration: float = 20.0  # [s]
    dt: float = 1e-3  # [s]
    delta: str = "mix"
    x0_radius: float = 10.0  # [m] (or [m] relative to home on the manipulator)
    c_range: float = 20.0
    gamma: float | None = None  # adaptation gain; None = the Scenario's default for the plant


def case_seed(master: int, index: int) -> int:
    """The seed of case ``index`` of the sweep with master seed ``master`` (a uint32)."""
    return int(np.random.SeedSequence([master, index]).generate_state(1)[0])


def draw_params(seed: int, cfg: Config) -> dict[str, Any]:
    """C, delta and x0 of the case with this seed (JSON-ready lists)."""
    from clfadapt.paper.constants import PAPER_N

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


def delta_profile(spec: dict[str, Any]) -> Any:
    """The DeltaProfile of a case's ``delta`` parameters."""
    from clfadapt.paper.constants import PAPER_N
    from clfadapt.paper.deltas import AdversarialDelta, ConstantDelta, SinusoidDelta

    if spec["kind"] == "const":
        return ConstantDelta(np.array(spec["d"]))
    if spec["kind"] == "sin":
        return SinusoidDelta(np.array(spec["amplitude"]), np.array(spec["omega"]),
                             np.array(spec["phase"]))
    return AdversarialDelta(PAPER_N.copy())


def scenario(params: dict[str, Any], cfg: Config) -> Any:
    """The Scenario of a case (the controller is the Scenario's default)."""
    from clfadapt.paper.scenarios import Scenario

    return Scenario(plant=cfg.plant, duration=cfg.duration, dt=cfg.dt, gamma=cfg.gamma,
                    C=np.array(params["C"]), delta=delta_profile(params["delta"]),
                    x0=np.array(params["x0"]))


def adaptation_gain(cfg: Config) -> float:
    """The Gamma the cases run with."""
    from clfadapt.paper.scenarios import Scenario

    return float(Scenario(plant=cfg.plant, gamma=cfg.gamma).adaptation_gain())


def error_message(exc: BaseException) -> str:
    """``Type: message (at file:line)`` of the innermost frame, on one line."""
    import traceback

    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}{where}"


def _num(v: float) -> float | None:
    """JSON has no NaN: None stands for it."""
    return float(v) if math.isfinite(v) else None


def simulate_case(index: int, seed: int, cfg: Config) -> tuple[dict[str, Any], Any]:
    """Run one case; (its record, the SimulationResult or None if it raised)."""
    from clfadapt.paper.scenarios import run

    params = draw_params(seed, cfg)
    rec: dict[str, Any] = {"index": index, "seed": seed, "params": params}
    sc = scenario(params, cfg)
    try:
        res = run(sc)
    except Exception as exc:  # one bad case must not end the sweep
        rec.update(status="error", message=error_message(exc), settled=False,
                   settle_2pct_s=None, t_end_s=None, final_norm=None, final_ratio=None,
                   iae=None, effort=None, peak_tau=None, max_w_rise=None,
                   saturated_fraction=None)
        return rec, None
    m = res.metrics()
    x0_norm = float(np.linalg.norm(params["x0"]))
    settled = res.status == "completed" and math.isfinite(m.settle_2pct_s)
    rec.update(
        status=res.status, message=res.message, settled=settled,
        settle_2pct_s=_num(m.settle_2pct_s) if settled else None,
        t_end_s=_num(float(res.t[-1])) if res.t.size else None,
        final_norm=_num(m.final_norm), final_ratio=_num(m.final_norm / x0_norm),
        iae=_num(m.iae), effort=_num(m.effort), peak_tau=_num(m.peak_tau),
        max_w_rise=_num(m.max_w_rise), saturated_fraction=_num(m.saturated_fraction),
    )
    return rec, res


def category(rec: dict[str, Any]) -> str:
    """settled, not_settled, diverged, error or interrupted."""
    if rec["settled"]:
        return "settled"
    return {"completed": "not_settled"}.get(rec["status"], rec["status"])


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


class Progress:
    """A carriage-return progress line on stderr, only when stderr is a terminal."""

    def __init__(self, total: int, enabled: bool | None = None) -> None:
        self.total = total
        self.done = 0
        self.t0 = time.perf_counter()
        self.enabled = sys.stderr.isatty() if enabled is None else enabled

    def update(self, k: int) -> None:
        self.done += k
        if not self.enabled:
            return
        el = time.perf_counter() - self.t0
        frac = self.done / self.total
        eta = el / frac - el if frac > 0 else float("nan")
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r{self.done:>{len(str(self.total))}}/{self.total} [{bar:<30}] "
                         f"{100 * frac:3.0f}%  {el:6.1f} s  eta {eta:6.1f} s ")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _chunks(items: list[tuple[int, int]], size: int) -> Iterator[list[tuple[int, int]]]:
    for i in range(0, len(items), size):
        yield items[i:i + size]


def default_chunksize(n: int, workers: int) -> int:
    """About 16 chunks per worker: little IPC, and the tail stays short when run times vary."""
    return max(1, n // (16 * workers))


def run_cases(cfg: Config, n: int, seed: int, workers: int, chunksize: int | None = None,
              progress: bool | None = None) -> tuple[list[dict[str, Any]], int]:
    """The records of cases 0..n-1 (by index) and the chunk size used."""
    items = [(i, case_seed(seed, i)) for i in range(n)]
    records: list[dict[str, Any] | None] = [None] * n
    bar = Progress(n, progress)
    size = chunksize or default_chunksize(n, workers)
    try:
        if workers == 1:  # in-process: the honest 1-worker baseline
            for chunk in _chunks(items, size):
                recs = run_chunk(cfg, chunk)
                for rec in recs:
                    records[rec["index"]] = rec
                bar.update(len(recs))
                if recs[-1]["status"] == "interrupted":
                    break
        else:
            import multiprocessing as mp

            ctx = mp.get_context("fork" if sys.platform == "linux" else None)
            stop = ctx.Event()
            with ProcessPoolExecutor(min(workers, n), mp_context=ctx, initializer=_init_worker,
                                     initargs=(stop,)) as ex:
                pending: set[Future[list[dict[str, Any]]]] = {
                    ex.submit(run_chunk, cfg, chunk) for chunk in _chunks(items, size)
                }
                try:
                    while pending:
                        done, pending = wait(pending, return_when=FIRST_COMPLETED)
                        for fut in done:
                            recs = fut.result()
                            for rec in recs:
                                records[rec["index"]] = rec
                            bar.update(len(recs))
                except BaseException:  # Ctrl-C: queued chunks return at once
                    stop.set()
                    ex.shutdown(wait=False, cancel_futures=True)
                    raise
    finally:
        bar.close()
    missing = [i for i, r in enumerate(records) if r is None]
    if missing or any(r["status"] == "interrupted" for r in records if r is not None):
        raise KeyboardInterrupt
    return [r for r in records if r is not None], size


def _brief(rec: dict[str, Any], cfg: Config) -> dict[str, Any]:
    keys = ("index", "seed", "status", "message", "settle_2pct_s", "t_end_s", "final_norm",
            "final_ratio", "peak_tau", "params")
    out = {k: rec[k] for k in keys}
    out["replay"] = replay_command(rec["seed"], cfg)
    return out


def replay_command(seed: int, cfg: Config) -> str:
    default = Config()
    flags = [f"--plant {cfg.plant}"]
    if cfg.duration != default.duration:
        flags.append(f"--duration {cfg.duration:g}")
    if cfg.dt != default.dt:
        flags.append(f"--dt {cfg.dt:g}")
    if cfg.delta != default.delta:
        flags.append(f"--delta {cfg.delta}")
    if cfg.x0_radius != DEFAULT_RADIUS[cfg.plant]:
        flags.append(f"--x0-radius {cfg.x0_radius:g}")
    if cfg.c_range != default.c_range:
        flags.append(f"--c-range {cfg.c_range:g}")
    if cfg.gamma is not None:
        flags.append(f"--gamma {cfg.gamma:g}")
    return f"python scripts/sweep.py {' '.join(flags)} --replay {seed}"


def summarize(records: list[dict[str, Any]], cfg: Config, seed: int,
              worst: int) -> dict[str, Any]:
    """The report (deterministic given the records)."""
    n = len(records)
    cats = [category(r) for r in records]
    times = np.array([r["settle_2pct_s"] for r, c in zip(records, cats, strict=True)
                      if c == "settled"], dtype=float)
    counts = {c: cats.count(c) for c in ("settled", "not_settled", "diverged", "error")}
    pct = ({str(p): float(v) for p, v in zip(PERCENTILES, np.percentile(times, PERCENTILES),
                                             strict=True)}
           if times.size else {str(p): None for p in PERCENTILES})
    by_cat = {c: [r for r, k in zip(records, cats, strict=True) if k == c]
              for c in ("settled", "not_settled", "diverged", "error")}
    slowest = sorted(by_cat["settled"], key=lambda r: (-r["settle_2pct_s"], r["index"]))
    not_settled = sorted(by_cat["not_settled"],
                         key=lambda r: (-(r["final_ratio"] or math.inf), r["index"]))
    return {
        "n": n,
        "seed": seed,
        "config": asdict(cfg),
        "controller": {"law": "prop1", "robust": "worst-case", "gamma": adaptation_gain(cfg),
                       "c_hat0": 0.0, "torque_bound": None},
        "sampling": {
            "C": f"entries uniform in [-{cfg.c_range:g}, {cfg.c_range:g}]",
            "delta": {"mix": "p=1/2 constant d_i ~ U[-N_i, N_i], else A_i sin(w_i t + phi_i), "
                             "A_i ~ U[0, N_i], w_i log-uniform in [0.1, 10] rad/s, "
                             "phi_i ~ U[0, 2pi)",
                      "sin": "A_i sin(w_i t + phi_i), A_i ~ U[0, N_i], w_i log-uniform in "
                             "[0.1, 10] rad/s, phi_i ~ U[0, 2pi)",
                      "const": "constant d_i ~ U[-N_i, N_i]",
                      "adversarial": "d_i = N_i sign(w_i X2_i)"}[cfg.delta],
            "N": [0.5, 1.0],
            "x0": f"(r cos th, r sin th, 0, 0), th ~ U[0, 2pi), r = R sqrt(u), "
                  f"u ~ U[0.01, 1], R = {cfg.x0_radius:g}",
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


def _fmt(v: float | None, spec: str = ".3f") -> str:
    return "-" if v is None else format(v, spec)


def print_summary(rep: dict[str, Any], out: Any = sys.stdout) -> None:
    cfg, c = rep["config"], rep["counts"]
    print(f"plant {cfg['plant']}, T = {cfg['duration']:g} s, dt = {cfg['dt']:g} s, "
          f"delta {cfg['delta']}, |x0| <= {cfg['x0_radius']:g}, |C_ij| <= {cfg['c_range']:g}, "
          f"Gamma {rep['controller']['gamma']:g}, seed {rep['seed']}", file=out)
    print(f"n = {rep['n']}: settled within 2% by T: {c['settled']} "
          f"({100 * rep['success_rate']:.1f}%); failed {rep['failed']} "
          f"(not settled {c['not_settled']}, diverged {c['diverged']}, error {c['error']})",
          file=out)
    pct = rep["settle_2pct_s_percentiles"]
    print("settle_2pct_s percentiles over the settled runs: "
          + ", ".join(f"p{p} {_fmt(pct[str(p)])}" for p in PERCENTILES)
          + f"; max {_fmt(rep['settle_2pct_s_max'])} [s]", file=out)
    print(f"largest one-step rise of W over all cases: {_fmt(rep['max_w_rise'], '.3g')}", file=out)
    labels = {"slowest": "slowest settled", "not_settled": "not settled (largest |x(T)|/|x0|)",
              "diverged": "diverged", "error": "error"}
    for key, label in labels.items():
        rows = rep["worst_cases"][key]
        if not rows:
            continue
        print(f"{label}:", file=out)
        for r in rows:
            p = r["params"]
            C = np.array(p["C"])
            d = p["delta"]
            dtxt = {"const": lambda d: f"const d={np.round(d['d'], 3).tolist()}",
                    "sin": lambda d: f"sin A={np.round(d['amplitude'], 3).tolist()} "
                                     f"w={np.round(d['omega'], 3).tolist()}",
                    "adversarial": lambda d: "adversarial"}[d["kind"]](d)
            extra = (f"settle {_fmt(r['settle_2pct_s'])} s" if r["status"] == "completed"
                     and r["settle_2pct_s"] is not None
                     else f"|x(T)|/|x0| {_fmt(r['final_ratio'], '.3g')}"
                     if r["status"] == "completed" else r["message"])
            eig = np.linalg.eigvals(0.5 * (C + C.T)).min()
            print(f"  seed {r['seed']:>10} (case {r['index']}): {extra}; "
                  f"|x0| {np.linalg.norm(p['x0']):.3g}, C={np.round(C, 2).tolist()} "
                  f"(min eig sym(C) {eig:.1f}), {dtxt}", file=out)
    if "wall_s" in rep:
        print(f"wall {rep['wall_s']:.2f} s (cpu {rep['cpu_s']:.2f} s) with "
              f"{rep['workers']} worker(s), chunksize {rep['chunksize']}", file=out)


class ArgError(Exception):
    """A bad command-line argument (one line)."""


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise ArgError(message)


def _positive_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {s!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {v}")
    return v


def _nonneg_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {s!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


def _positive_float(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {s!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {s}")
    return v


def _worker_list(s: str) -> list[int]:
    return [_positive_int(p) for p in s.split(",")]


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def build_parser() -> Parser:
    p = Parser(prog="sweep.py", description="Monte-Carlo robustness sweep of the CLF adaptive "
               "law over random C, delta(t) and x0 (see the module docstring).")
    p.add_argument("--n", type=_positive_int, default=100, help="number of cases (100)")
    p.add_argument("--seed", type=_nonneg_int, default=0, help="master seed (0)")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="worker processes (default: the CPUs available)")
    p.add_argument("--chunksize", type=_positive_int, default=None,
                   help="cases per submitted task (default n // (16 workers), >= 1)")
    p.add_argument("--plant", choices=PLANTS, default="ode")
    p.add_argument("--duration", type=_positive_float, default=20.0, help="horizon T [s] (20)")
    p.add_argument("--dt", type=_positive_float, default=1e-3, help="step [s] (1e-3)")
    p.add_argument("--delta", choices=DELTA_MODES, default="mix",
                   help="how delta(t) is drawn (mix)")
    p.add_argument("--x0-radius", type=_positive_float, default=None,
                   help="largest |x0| (10; 0.08 m on the manipulator)")
    p.add_argument("--c-range", type=_positive_float, default=20.0,
                   help="C entries uniform in [-c, c] (20)")
    p.add_argument("--gamma", type=_positive_float, default=None,
                   help="adaptation gain Gamma (default: 1, or 1e4 on the manipulator: "
                        "Scenario.adaptation_gain)")
    p.add_argument("--worst", type=_nonneg_int, default=5,
                   help="worst cases listed per category (5)")
    p.add_argument("--json", type=Path, default=None, metavar="PATH", help="write the report")
    p.add_argument("--replay", type=_nonneg_int, default=None, metavar="SEED",
                   help="run the one case with this case seed and print it")
    p.add_argument("--npz", type=Path, default=None, metavar="PATH",
                   help="with --replay: save the run (scripts/plot_paper.py reads it)")
    p.add_argument("--bench-workers", type=_worker_list, default=None, metavar="K1,K2,...",
                   help="run the sweep once per worker count, report times, speedups and "
                        "whether the results are identical")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    return p


def parse_args(argv: Sequence[str] | None) -> tuple[argparse.Namespace, Config]:
    args = build_parser().parse_args(argv)
    radius = DEFAULT_RADIUS[args.plant] if args.x0_radius is None else args.x0_radius
    if args.dt > args.duration:
        raise ArgError(f"--dt {args.dt:g} is longer than --duration {args.duration:g}")
    if args.npz is not None and args.replay is None:
        raise ArgError("--npz needs --replay SEED")
    if args.replay is not None and args.bench_workers is not None:
        raise ArgError("--replay and --bench-workers do not go together")
    cfg = Config(plant=args.plant, duration=args.duration, dt=args.dt, delta=args.delta,
                 x0_radius=radius, c_range=args.c_range, gamma=args.gamma)
    return args, cfg


def write_json(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=1, allow_nan=False) + "\n")


def do_replay(args: argparse.Namespace, cfg: Config) -> int:
    t0 = time.perf_counter()
    rec, res = simulate_case(-1, args.replay, cfg)
    wall = time.perf_counter() - t0
    p = rec["params"]
    print(f"case seed {args.replay}: plant {cfg.plant}, T = {cfg.duration:g} s, "
          f"dt = {cfg.dt:g} s, Gamma {adaptation_gain(cfg):g}")
    print(f"  C = {p['C']}")
    print(f"  delta = {p['delta']}")
    print(f"  x0 = {p['x0']}  (|x0| = {np.linalg.norm(p['x0']):.6g})")
    print(f"  status {rec['status']}{': ' + rec['message'] if rec['message'] else ''}")
    for k in ("settled", "settle_2pct_s", "t_end_s", "final_norm", "final_ratio", "iae",
              "effort", "peak_tau", "max_w_rise", "saturated_fraction"):
        print(f"  {k} = {rec[k]}")
    print(f"  wall {wall:.2f} s")
    if args.json is not None:
        write_json(args.json, {"config": asdict(cfg), **rec, "wall_s": wall})
    if args.npz is not None and res is not None:
        args.npz.parent.mkdir(parents=True, exist_ok=True)
        res.save_npz(args.npz)
    return 0


def _cpu_s() -> float:
    """CPU time of this process and its reaped children [s]."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def preload(cfg: Config) -> None:
    """Import what a case needs once in the parent: forked workers inherit it, and the timings
    leave the imports out."""
    import clfadapt.paper.scenarios

    if cfg.plant != "ode":
        import clfadapt.sim.engine_loop  # noqa: F401


def do_sweep(args: argparse.Namespace, cfg: Config, workers: int) -> dict[str, Any]:
    preload(cfg)
    t0, c0 = time.perf_counter(), _cpu_s()
    records, size = run_cases(cfg, args.n, args.seed, workers, args.chunksize,
                              False if args.no_progress else None)
    wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
    rep = summarize(records, cfg, args.seed, args.worst)
    rep.update(workers=workers, chunksize=size, wall_s=wall, cpu_s=cpu)
    return rep


def deterministic_part(rep: dict[str, Any]) -> dict[str, Any]:
    """The report without the keys that depend on how it was run."""
    return {k: v for k, v in rep.items() if k not in RUN_KEYS}


def do_bench(args: argparse.Namespace, cfg: Config) -> int:
    """One sweep per entry of --bench-workers (repeat entries, e.g. 1,2,1,2, against noise)."""
    reps = []
    for k in args.bench_workers:
        rep = do_sweep(args, cfg, k)
        reps.append(rep)
        print(f"workers {k}: wall {rep['wall_s']:.2f} s, cpu {rep['cpu_s']:.2f} s, "
              f"cores used {rep['cpu_s'] / rep['wall_s']:.2f} (chunksize {rep['chunksize']})",
              flush=True)
    base = reps[0]
    same = all(deterministic_part(r) == deterministic_part(base) for r in reps[1:])
    best = {k: min(r["wall_s"] for r in reps if r["workers"] == k)
            for k in dict.fromkeys(args.bench_workers)}
    k0 = next(iter(best))
    for k, wall in best.items():
        if k != k0:
            print(f"speedup {k0} -> {k} workers (best walls {best[k0]:.2f} s / {wall:.2f} s): "
                  f"{best[k0] / wall:.2f}x")
    print(f"results identical across all runs: {same}")
    print_summary(base)
    if args.json is not None:
        write_json(args.json, {**base, "bench": [{k: r[k] for k in RUN_KEYS} for r in reps],
                               "bench_best_wall_s": {str(k): v for k, v in best.items()},
                               "bench_identical": same})
    return 0 if same else 1


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; returns the exit status."""
    try:
        args, cfg = parse_args(argv)
    except ArgError as exc:
        print(f"sweep.py: error: {exc}", file=sys.stderr)
        return 2
    try:
        if args.replay is not None:
            return do_replay(args, cfg)
        if args.bench_workers is not None:
            return do_bench(args, cfg)
        rep = do_sweep(args, cfg, args.workers or _default_workers())
        print_summary(rep)
        if args.json is not None:
            write_json(args.json, rep)
        return 0
    except KeyboardInterrupt:
        print("sweep.py: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. piped into head: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
