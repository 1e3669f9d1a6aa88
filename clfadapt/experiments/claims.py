"""The paper's claims about its section-4 example, measured, each with a verdict.

Claims (from the paper's prose about Fig. 1-3 and its section-4 text):

1. All states converge to 0 for C1 and C2 (prop1; also paper-B).
2. Chat stays bounded but does not converge to the true C.
3. C1 converges faster than C2.
4. The proposed law converges faster than the controller of reference [10].
5. V = X^T P X is a CLF for the printed a (condition (8)).

Every verdict is ``holds``, ``fails`` or ``depends`` (on the law, delta, reading or torque
budget), with the numbers behind it. All runs are on the exact ODE plant (eq. (31)) from the
paper's x0 = (5, -2, 0, 0), dt = 1e-3, 20 s unless stated.

The runs are keyed by ``(spec, case, delta, duration)`` where a spec names a controller:
``("prop1",)``, ``("paper-B", b)`` or ``("ref10", lambdas, bound)`` (:func:`build`). The
measurements (:func:`measure_all`) and the verdicts (:func:`claims`, :func:`report`) are
separate, so that the verdicts can be checked on hand-made measurements.
``scripts/check_paper_claims.py`` is the command line over this module.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from clfadapt.control.synthesis import check_clf_conditions
from clfadapt.io.summary import fmt, markdown_table
from clfadapt.paper.constants import PAPER_J, PAPER_X0
from clfadapt.run.scenarios import DEFAULT_PAPER_B_BOUND, Scenario, run_ode
from clfadapt.taskspace.baselines import (
    REF10_LAMBDAS,
    REF10_LAMBDAS_LYAP_Q10,
    Ref10,
    make_peer,
    ref10_torque_floor,
)

__all__ = [
    "CASES", "DELTAS", "PAPER_B", "PROP1", "REF10_RAW", "Claim", "budget", "build", "claims",
    "first_jobs", "label", "measure", "measure_all", "norm_bars", "report", "second_jobs",
    "update_readme",
]

Spec = tuple[Any, ...]
Key = tuple[Spec, str, str, float]  # (spec, case, delta, duration)
Results = dict[Key, dict[str, Any]]
Mapper = Callable[[Callable[[Any], Any], Iterable[Any]], Iterator[Any]]

DELTAS = ("0,0", "0.5,1", "-0.5,-1", "adversarial")
CASES = ("C1", "C2")
TIE = 0.02  # settling times within 2% of each other are a tie (the 2% tail decays slowly)
REF10_GRID = (REF10_LAMBDAS, (-0.1, 2.0, 3.0), (-0.5, 3.0, 4.0), (-0.1, 5.0, 5.0),
              (0.0, 0.6, 3.0), (0.0, 1.0, 3.0), (0.0, 10.0, 6.7))  # all satisfy (5), (8) <= 0
PROP1: Spec = ("prop1",)
PAPER_B: Spec = ("paper-B", DEFAULT_PAPER_B_BOUND)
REF10_RAW: Spec = ("ref10", REF10_LAMBDAS, None)
REF10_Q10: Spec = ("ref10", REF10_LAMBDAS_LYAP_Q10, DEFAULT_PAPER_B_BOUND)


def build(spec: Spec) -> Any:
    """The controller a spec names (the peers of :func:`make_peer` at the paper's gains)."""
    kind = spec[0]
    if kind == "prop1":
        return make_peer("prop1")
    if kind == "paper-B":
        return make_peer("paper-B", spec[1])
    if kind == "ref10":
        lambdas, bound = tuple(spec[1]), spec[2]
        if lambdas == REF10_LAMBDAS:
            return make_peer("ref10-raw") if bound is None else make_peer("ref10", bound)
        return Ref10(lambdas=lambdas, torque_bound=bound)  # make_peer has no Lambdas argument
    raise ValueError(kind)


def label(spec: Spec) -> str:
    if spec[0] == "prop1":
        return "prop1"
    if spec[0] == "paper-B":
        return f"paper-B (b = {spec[1]:.4g})"
    bound = "no bound" if spec[2] is None else f"b = {spec[2]:.4g}"
    return f"ref10 L = {tuple(float(v) for v in spec[1])} ({bound})"


def measure(args: tuple[Spec, str, str, float]) -> dict[str, Any]:
    """One run on the exact ODE: (spec, case, delta, duration) -> the numbers the claims use."""
    spec, case, delta, duration = args
    sc = Scenario(case=case, delta=delta, duration=duration)
    res = run_ode(sc, controller=build(spec))
    m = res.metrics()
    C = res.c_true
    err = np.linalg.norm(res.c_hat - C, axis=(1, 2))
    n = max(2, res.t.size // 20)  # the last 5% of the run
    return {
        "spec": spec, "case": case, "delta": delta, "duration": duration,
        "status": res.status, "message": res.message,
        "settle": m.settle_2pct_s, "final": m.final_norm, "peak": m.peak_tau,
        "iae": m.iae, "w_rise": m.max_w_rise, "sat": m.saturated_fraction,
        "x0": float(np.linalg.norm(res.x[0])), "W0": float(res.W[0]),
        "chat_max": float(np.max(np.linalg.norm(res.c_hat, axis=(1, 2)))),
        "chat_err_final": float(err[-1]), "chat_err0": float(err[0]),
        "chat_err_max": float(np.max(err)),
        "chat_drift_tail": float(np.linalg.norm(res.c_hat[-1] - res.c_hat[-n])),
        "c_norm": float(np.linalg.norm(C)),
        "c_hat_final": res.c_hat[-1].round(3).tolist(),
    }


def settled(r: dict[str, Any]) -> bool:
    return r["status"] == "completed" and not math.isnan(r["settle"])


def first_jobs() -> list[Key]:
    """The runs that do not depend on other runs."""
    jobs = [(s, c, d, 20.0) for s in (PROP1, PAPER_B) for c in CASES for d in DELTAS]
    jobs += [(PROP1, c, "0,0", 60.0) for c in CASES]
    jobs += [(REF10_RAW, c, d, 20.0) for c in CASES for d in DELTAS]
    jobs += [(("ref10", lam, None), "C1", "0,0", 20.0) for lam in REF10_GRID
             if lam != REF10_LAMBDAS]
    jobs += [(REF10_Q10, "C1", "0,0", 20.0)]
    return jobs


def budget(results: Results) -> tuple[float, float, list[Spec]]:
    """prop1's C1 peak |tau|, the per-actuator bound with that budget (b = peak / sqrt(2):
    max-abs bound, k = 2) and the torque-matched bounded specs (paper-B, ref10)."""
    peak1 = results[(PROP1, "C1", "0,0", 20.0)]["peak"]
    b_match = peak1 / math.sqrt(2.0)
    return peak1, b_match, [("paper-B", b_match), ("ref10", REF10_LAMBDAS, b_match)]


def second_jobs(results: Results) -> list[Key]:
    """The runs that depend on the first ones: the torque-matched variants, and 60 s runs of
    the prop1 runs that do not reach 2% in 20 s."""
    _, _, matched = budget(results)
    more = [(s, c, d, 20.0) for s in matched for c in CASES for d in ("0,0", "0.5,1")]
    more += [(PROP1, c, d, 60.0) for c in CASES for d in DELTAS
             if d != "0,0" and not settled(results[(PROP1, c, d, 20.0)])]
    return more


def measure_all(workers: int = 2, mapper: Mapper | None = None) -> Results:
    """Every run the claims need (in a process pool of ``workers``, or with ``mapper``)."""
    def go(m: Mapper) -> Results:
        results = {(r["spec"], r["case"], r["delta"], r["duration"]): r
                   for r in m(measure, first_jobs())}
        for r in m(measure, second_jobs(results)):
            results[(r["spec"], r["case"], r["delta"], r["duration"])] = r
        return results

    if mapper is not None:
        return go(mapper)
    from clfadapt.experiments.workers import end_with_parent, stop_workers

    with ProcessPoolExecutor(max_workers=workers, initializer=end_with_parent,
                             initargs=(None,)) as pool:
        try:
            return go(pool.map)
        except BaseException:  # Ctrl-C, SIGTERM: the workers go too, at once
            stop_workers(pool)
            pool.shutdown(wait=False, cancel_futures=True)
            raise


# -- the verdicts ------------------------------------------------------------------------------
@dataclass
class Claim:
    """One claim: its summary name, verdict, the numbers behind it and its report section."""

    name: str
    verdict: str
    numbers: str
    section: list[str]


def _table(headers: tuple[str, ...], rows: Iterable[tuple[str, ...]]) -> list[str]:
    return markdown_table(headers, rows).split("\n")


def claim_converge(results: Results) -> Claim:
    """1. All states converge for C1 and C2."""
    def R(spec: Spec, case: str, delta: str = "0,0", T: float = 20.0) -> dict[str, Any]:
        return results[(spec, case, delta, T)]

    _, b_match, matched = budget(results)
    rows = []
    for spec in (PROP1, PAPER_B, matched[0]):
        for c in CASES:
            for d in (DELTAS if spec != matched[0] else ("0,0", "0.5,1")):
                r = R(spec, c, d)
                rows.append((label(spec), c, d, fmt(r["settle"]), fmt(r["final"]),
                             fmt(r["final"] / r["x0"]), fmt(r["w_rise"]), f"{r['sat']:.0%}",
                             r["status"]))
    for _, c, d, _ in sorted(k for k in results if k[0] == PROP1 and k[3] == 60.0):
        r = R(PROP1, c, d, 60.0)
        rows.append(("prop1 (60 s)", c, d, fmt(r["settle"]), fmt(r["final"]),
                     fmt(r["final"] / r["x0"]), fmt(r["w_rise"]), "0%", r["status"]))
    lines = _table(("controller", "case", "delta", "settle 2% [s]", "final |x|", "final / |x0|",
                    "max W rise", "saturated", "status"), rows)
    slow = [f"{c}/{d}" for c in CASES for d in DELTAS if not settled(R(PROP1, c, d))]
    p1_ok = all(settled(R(PROP1, c, d)) or settled(R(PROP1, c, d, 60.0))
                for c in CASES for d in DELTAS)
    pb_ok = all(settled(R(PAPER_B, c, d)) for c in CASES for d in DELTAS)
    pbm_ok = all(settled(R(matched[0], c, d)) for c in CASES for d in ("0,0", "0.5,1"))
    p1_w = max(r["w_rise"] for k, r in results.items() if k[0] == PROP1)
    pb_w = max(R(PAPER_B, c, d)["w_rise"] for c in CASES for d in DELTAS)
    if p1_ok and pb_ok and pbm_ok:
        v = "holds"
    elif p1_ok and pb_ok:
        v = "holds for prop1; depends on the torque bound for paper-B"
    else:
        v = "fails"
    slow_txt = (f"; {', '.join(slow)} need(s) more than 20 s (reached within 60 s: "
                f"{'yes' if p1_ok else 'no'})") if slow else ""
    w_txt = (f"W never rose (largest step {fmt(p1_w)})" if p1_w <= 0
             else f"W rose by up to {fmt(p1_w)}")
    n = (f"prop1 reaches 2% in every (case, delta) run{slow_txt}, and {w_txt}; "
         f"paper-B at b = {DEFAULT_PAPER_B_BOUND:g}: "
         f"{'all reach 2% within 20 s' if pb_ok else 'not all reach 2%'} (max W rise "
         f"{fmt(pb_w)}, saturated {R(PAPER_B, 'C1')['sat']:.0%} of the time on C1); "
         f"paper-B with the torque budget of prop1 (b = {b_match:.3g}): "
         f"{'converges' if pbm_ok else 'diverges on C2'}")
    section = ["## 1. All states converge for C1 and C2", "", f"**{v}**: {n}.", "", *lines]
    section += ["", "Convergence is asymptotic and slow at the end: |x| is still about 1% of |x0| "
                "at 20 s and keeps falling (60 s rows). paper-B's convergence needs torque: "
                "bounded by prop1's peak it cannot hold C2, whose -C has an eigenvalue +1.86 "
                "(anti-damping) and asks prop1 itself for a peak of "
                f"{fmt(R(PROP1, 'C2')['peak'])} N m.", ""]
    return Claim("1. all states converge (C1, C2)", v, n, section)


def claim_chat(results: Results) -> Claim:
    """2. Chat stays bounded but does not converge to C."""
    bounded, unconverged = True, True
    sel = [(PROP1, c, d, 20.0) for c in CASES for d in DELTAS]
    sel += [(PROP1, c, "0,0", 60.0) for c in CASES] + [(PAPER_B, c, "0,0", 20.0) for c in CASES]
    rows = []
    for spec, c, d, T in sel:
        r = results[(spec, c, d, T)]
        bound = math.sqrt(2 * r["W0"])
        if spec == PROP1:
            bounded &= r["chat_err_max"] <= bound * (1 + 1e-6)
            unconverged &= r["chat_err_final"] > 0.1 * r["c_norm"]
        rows.append((label(spec), c, d, f"{T:g}", fmt(r["chat_max"]), fmt(r["chat_err0"]),
                     fmt(r["chat_err_max"]), fmt(bound), fmt(r["chat_err_final"]),
                     f"{r['chat_err_final'] / r['c_norm']:.0%}", fmt(r["chat_drift_tail"]),
                     str(r["c_hat_final"])))
    lines = _table(("controller", "case", "delta", "T [s]", "max |Chat|", "|Chat(0) - C|",
                    "max |Chat - C|", "bound sqrt(2 W(0))", "|Chat(T) - C|",
                    "|Chat(T) - C| / |C|", "drift, last 5%", "Chat(T)"), rows)
    v = "holds" if bounded and unconverged else "fails"
    n = ("for prop1, |Chat - C|_F stays below sqrt(2 W(0)) (W is non-increasing, Gamma = I) "
         f"in every run ({'yes' if bounded else 'no'}), and |Chat(T) - C| stays above 10% of "
         f"|C| in every run ({'yes' if unconverged else 'no'}): Chat settles to a constant "
         "that is not C")
    section = ["## 2. Chat stays bounded but does not converge to C", "", f"**{v}**: {n}.", "",
               *lines]
    section += ["", "Why: regulation gives no persistent excitation. Chat' = -2 Gamma M^-1 s "
                "X2^T vanishes with X2, so Chat freezes once the state has converged, at "
                "whatever value the transient left it; only the component of Chat - C along the "
                "few directions X2 visited is learned.", ""]
    return Claim("2. Chat bounded, not converging to C", v, n, section)


def claim_order(results: Results) -> Claim:
    """3. C1 converges faster than C2."""
    rows = []
    outcome: list[str] = []
    for spec in (PROP1, PAPER_B, REF10_RAW):
        for d in DELTAS:
            r1, r2 = results[(spec, "C1", d, 20.0)], results[(spec, "C2", d, 20.0)]
            s1 = r1["settle"] if settled(r1) else math.inf
            s2 = r2["settle"] if settled(r2) else math.inf
            ratio = s2 / s1 if math.isfinite(s1) else 0.0
            o = "tie" if abs(ratio - 1.0) <= TIE else ("yes" if ratio > 1.0 else "no")
            outcome.append(o)
            rows.append((label(spec), d, fmt(r1["settle"]), fmt(r2["settle"]), fmt(ratio),
                         fmt(r1["iae"]), fmt(r2["iae"]), o))
    lines = _table(("controller", "delta", "C1 settle [s]", "C2 settle [s]", "C2 / C1",
                    "C1 IAE", "C2 IAE", "C1 faster?"), rows)
    p1 = [results[(PROP1, c, "0,0", 20.0)]["settle"] for c in CASES]
    n_yes, n_no, n_tie = (outcome.count(o) for o in ("yes", "no", "tie"))
    v = "holds" if n_yes == len(outcome) else ("fails" if n_yes == 0 else "depends")
    n = (f"C1 settles first (by more than {TIE:.0%}) in {n_yes}/{len(outcome)} (law, delta) "
         f"pairs, C2 first in {n_no}, ties in {n_tie}; with prop1 at delta = 0, C1 takes "
         f"{fmt(p1[0])} s and C2 {fmt(p1[1])} s")
    section = ["## 3. C1 converges faster than C2", "", f"**{v}**: {n}.", "", *lines]
    section += ["", "The paper's reason (C1's initial estimation error |Chat(0) - C| = 5.5 is "
                "smaller than C2's 27.4) does not show: the settling time hardly depends on C. "
                "Chat never gets near either C (claim 2), so the size of the initial error is "
                "not what limits the speed; the Sontag law dominates whatever a is, and C2's "
                "larger entries mostly add damping (sym(C2) has eigenvalues -2.07 and 27.07) "
                "that prop1 pays for in torque (peak 47.8 vs 14.4) rather than in time.", ""]
    return Claim("3. C1 converges faster than C2", v, n, section)


def claim_ref10(results: Results) -> Claim:
    """4. The proposed law converges faster than the controller of [10]."""
    def R(spec: Spec, case: str, delta: str = "0,0") -> dict[str, Any]:
        return results[(spec, case, delta, 20.0)]

    peak1, b_match, matched = budget(results)
    keys = [(PROP1, "C1", "0,0"), (PROP1, "C1", "0.5,1"), (REF10_RAW, "C1", "0,0"),
            (REF10_RAW, "C1", "0.5,1"), (matched[1], "C1", "0,0"), (matched[1], "C1", "0.5,1"),
            (matched[1], "C2", "0,0")]
    keys += [(("ref10", lam, None), "C1", "0,0") for lam in REF10_GRID if lam != REF10_LAMBDAS]
    keys += [(REF10_Q10, "C1", "0,0")]
    rows = []
    for spec, c, d in keys:
        r = R(spec, c, d)
        st = r["status"] if r["status"] == "completed" else f"{r['status']}: {r['message']}"
        rows.append((label(spec), c, d, fmt(r["settle"]), fmt(r["iae"]), fmt(r["peak"]),
                     fmt(r["w_rise"]), st))
    lines = _table(("controller", "case", "delta", "settle 2% [s]", "IAE", "peak |tau|",
                    "max W rise", "status"), rows)
    s_p1 = R(PROP1, "C1")["settle"]
    raw = [R(("ref10", lam, None), "C1")["settle"] for lam in REF10_GRID]
    raw_peak = [R(("ref10", lam, None), "C1")["peak"] for lam in REF10_GRID]
    rm = R(matched[1], "C1")
    matched_slower = (not settled(rm)) or rm["settle"] > s_p1
    raw_faster = all(s < s_p1 for s in raw)
    v = "depends" if raw_faster and matched_slower else ("fails" if raw_faster else "holds")
    floor = ref10_torque_floor(PAPER_X0, PAPER_J)
    n = (f"as specified (printed P, no bound) ref10 settles in {fmt(min(raw))}-{fmt(max(raw))} s "
         f"for every feasible Lambda tried vs prop1's {fmt(s_p1)} s on C1, but with a peak "
         f"|tau| of {fmt(min(raw_peak), 0)}-{fmt(max(raw_peak), 0)} vs prop1's {fmt(peak1)}; "
         f"limited to prop1's peak (b = {b_match:.3g}) it settles in {fmt(rm['settle'])} s on "
         "C1 and diverges with delta = +N and on C2. No scale of its P can match the torque "
         f"instead: |tau(0)| >= {fmt(floor)} for every scale")
    section = ["## 4. The proposed law converges faster than the controller of [10]", "",
               f"**{v}** (on the torque budget and the reading): {n}.", "", *lines]
    conds = {lam: Ref10(lambdas=lam).conditions() for lam in (*REF10_GRID, REF10_LAMBDAS_LYAP_Q10)}
    section += ["", "Assumption 1 for each Lambda (sigma_5 > 0: (5) holds over the whole delta "
                "box; a on {L_g V = 0} per |X1|^2: < 0 for (8), 0 on its boundary):", ""]
    section += _table(("Lambdas", "sigma_5", "a on {L_g V = 0}"),
                      [(str(lam), f"{c['sigma_5']:.3f}", f"{c['schur_a8']:.3f}")
                       for lam, c in conds.items()])
    section += ["", "The Q = 10 I reading (the Lambdas for which the printed P solves the "
                "Lyapunov equation with the Q of the paper's first example) violates (8) as "
                "paper-B does, so it needs a torque bound and then W rises while saturated.", ""]
    return Claim("4. proposed faster than ref. [10]", v, n, section)


def claim_clf(n_samples: int = 300) -> Claim:
    """5. The printed example's V is a CLF for the printed a (no runs: sampled condition (8))."""
    checks = {}
    for name, ctrl in (("prop1", make_peer("prop1")),
                       ("paper-B", make_peer("paper-B", 1e9)),
                       (f"ref10 {REF10_LAMBDAS}", make_peer("ref10-raw")),
                       ("ref10 (0, 1, 3)", Ref10(lambdas=(0.0, 1.0, 3.0))),
                       ("ref10 Q = 10 I", Ref10(lambdas=REF10_LAMBDAS_LYAP_Q10))):
        checks[name] = check_clf_conditions(
            lambda x, c=ctrl: c.terms(x, np.eye(2), PAPER_J), 4, n_samples=n_samples)
    lines = _table(("law", "samples on {L_g V = 0}", "worst a", "(8) satisfied",
                    "sigma_max = min(-a/V)"),
                   [(name, str(chk.n_samples), f"{chk.worst_a:.4g}",
                     "yes" if chk.satisfied else "no", f"{chk.sigma_max:.4f}")
                    for name, chk in checks.items()])
    ok5 = checks["prop1"].satisfied and abs(checks["prop1"].sigma_max - 2 / 3) < 1e-6
    bad5 = not checks["paper-B"].satisfied
    v = "depends" if ok5 and bad5 else ("holds" if ok5 else "fails")
    n = (f"for prop1's a (no B term) (8) holds with sigma = {checks['prop1'].sigma_max:.4f} "
         f"(2/3 predicted); for the printed a with f* = f + e n + B X, a reaches "
         f"{checks['paper-B'].worst_a:.3g} > 0 on {{L_g V = 0}} at |x| = 1 (10 |X1|^2 "
         "predicted), so (8) fails")
    section = ["## 5. The printed example's V is a CLF for the printed a", "",
               f"**{v}** (on which a): {n}.", "", *lines]
    section += ["", "V = X^T P X is a CLF of the plant (on s = X1 + 3 X2 = 0 the drift gives "
                "-(10/9)|X1|^2); the printed a adds V_x B X = 10 |X|^2 and is then positive "
                "there, so the Sontag formula of eq. (11) commands unbounded torque near that "
                "set.", ""]
    return Claim("5. V is a CLF for the printed a", v, n, section)


def claims(results: Results, clf: Claim | None = None) -> list[Claim]:
    """The five claims on ``results`` (claim 5 needs no runs: pass it to reuse one)."""
    return [claim_converge(results), claim_chat(results), claim_order(results),
            claim_ref10(results), claim_clf() if clf is None else clf]


# -- the report --------------------------------------------------------------------------------
INTRO = ("Generated by `python scripts/check_paper_claims.py`. Exact ODE plant (eq. (31)), "
         "x0 = (5, -2, 0, 0), Chat(0) = 0, Gamma = I, RK4 at dt = 1e-3, 20 s unless "
         "stated. Settling: first time after which |x| < 2% |x0| for good ('never' = "
         "not within the run). prop1 = Proposition 1 with the worst-case robust term "
         f"(the default); paper-B = the printed law with its B margin and a per-actuator "
         f"torque bound (b = {DEFAULT_PAPER_B_BOUND:g} N m unless stated); ref10 = "
         "`clfadapt.taskspace.baselines.Ref10`, the closest well-defined reading of reference "
         "[10] (see its docstring), Lambdas = (-I/4, 2I, 3I) unless stated.")


def summary_table(found: list[Claim]) -> list[str]:
    """The verdicts as a markdown table (the block of docs/paper-findings.md)."""
    return _table(("claim", "verdict", "numbers"),
                  [(c.name, f"**{c.verdict}**", norm_bars(c.numbers)) for c in found])


def report(found: list[Claim], wall_s: float | None = None, workers: int = 2) -> str:
    """The markdown document: the summary table, then one section per claim."""
    out = ["# The paper's claims, measured", "", "## Summary", "", *summary_table(found), "",
           INTRO, ""]
    for c in found:
        out += c.section
    if wall_s is not None:
        out.append(f"_Wall time {wall_s:.0f} s with {workers} workers._")
    return "\n".join(norm_bars(line) if line.startswith("|") else line for line in out) + "\n"


def run_report(workers: int = 2) -> tuple[str, list[str]]:
    """Measure everything and judge: (the document, the table of docs/paper-findings.md)."""
    t0 = time.time()
    found = claims(measure_all(workers))
    return report(found, time.time() - t0, workers), summary_table(found)


_BARS = re.compile(r"\|([A-Za-z](?:[^|\n]*?[A-Za-z0-9)])?)\|")


def norm_bars(text: str) -> str:
    """|x| -> ‖x‖, so that norms do not split markdown table cells."""
    return _BARS.sub(lambda m: f"\u2016{m.group(1)}\u2016", text)


START, END = "<!-- paper-claims:start -->", "<!-- paper-claims:end -->"


def update_readme(path: Path, table: list[str]) -> bool:
    """Replace the text between the paper-claims markers of ``path`` with the summary table;
    False (file untouched) if it has no markers."""
    text = path.read_text()
    if START not in text or END not in text:
        return False
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    body = ["", "Generated by `python scripts/check_paper_claims.py` (details: "
            "[paper_claims.md](paper_claims.md)).", "", *table, ""]
    from clfadapt.io.outputs import write_text

    write_text(path, head + START + "\n".join(body) + END + tail)  # atomically
    return True
