#!/usr/bin/env python
"""Measure the paper's claims about its section-4 example and give each a verdict.

    python scripts/check_paper_claims.py [--out docs/paper_claims.md] [--workers 2]

Claims (from the paper's prose about Fig. 1-3 and its section-4 text):

1. All states converge to 0 for C1 and C2 (prop1; also paper-B).
2. Chat stays bounded but does not converge to the true C.
3. C1 converges faster than C2.
4. The proposed law converges faster than the controller of reference [10].
5. V = X^T P X is a CLF for the printed a (condition (8)).

Every verdict is ``holds``, ``fails`` or ``depends`` (on the law, delta, reading or torque
budget), with the numbers behind it. All runs are on the exact ODE plant (eq. (31)) from the
paper's x0 = (5, -2, 0, 0), dt = 1e-3, 20 s unless stated. Prints the markdown report and
writes it to ``--out`` (default docs/paper_claims.md).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

from clfadapt.control.synthesis import check_clf_conditions  # noqa: E402
from clfadapt.paper.constants import PAPER_J, PAPER_X0  # noqa: E402
from clfadapt.paper.scenarios import DEFAULT_PAPER_B_BOUND, Scenario, run_ode  # noqa: E402
from clfadapt.taskspace.baselines import (
    REF10_LAMBDAS,
    REF10_LAMBDAS_LYAP_Q10,
    Ref10,
    ref10_torque_floor,
)
from clfadapt.taskspace.controller import TaskSpaceController  # noqa: E402

DELTAS = ("0,0", "0.5,1", "-0.5,-1", "adversarial")
CASES = ("C1", "C2")
TIE = 0.02  # settling times within 2% of each other are a tie (the 2% tail decays slowly)
REF10_GRID = (REF10_LAMBDAS, (-0.1, 2.0, 3.0), (-0.5, 3.0, 4.0), (-0.1, 5.0, 5.0),
              (0.0, 0.6, 3.0), (0.0, 1.0, 3.0), (0.0, 10.0, 6.7))  # all satisfy (5), (8) <= 0


def build(spec: tuple[Any, ...]) -> Any:
    kind = spec[0]
    if kind == "prop1":
        return TaskSpaceController()
    if kind == "paper-B":
        return TaskSpaceController(law="paper-B", torque_bound=spec[1])
    if kind == "ref10":
        return Ref10(lambdas=spec[1], torque_bound=spec[2])
    raise ValueError(kind)


def label(spec: tuple[Any, ...]) -> str:
    if spec[0] == "prop1":
        return "prop1"
    if spec[0] == "paper-B":
        return f"paper-B (b = {spec[1]:.4g})"
    bound = "no bound" if spec[2] is None else f"b = {spec[2]:.4g}"
    return f"ref10 L = {tuple(float(v) for v in spec[1])} ({bound})"


def job(args: tuple[tuple[Any, ...], str, str, float]) -> dict[str, Any]:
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


def fmt(v: float, nd: int = 3) -> str:
    if isinstance(v, float) and math.isnan(v):
        return "never"
    if v != 0 and (abs(v) >= 1e4 or abs(v) < 1e-3):
        return f"{v:.2e}"
    return f"{v:.{nd}f}"


def settled(r: dict[str, Any]) -> bool:
    return r["status"] == "completed" and not math.isnan(r["settle"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "paper_claims.md")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--readme", type=Path, default=ROOT / "README.md",
                    help="rewrite this file's 'What we found about the paper' section "
                         "(between its paper-claims markers); --readme '' to skip")
    args = ap.parse_args(argv)
    from clfadapt.io.outputs import check_cli, write_text

    if not check_cli("check_paper_claims.py", [("--out", args.out),
                                               ("--readme", args.readme if str(args.readme)
                                                else None)]):
        return 2
    t0 = time.time()

    prop1 = ("prop1",)
    paper_b = ("paper-B", DEFAULT_PAPER_B_BOUND)
    ref10_raw = ("ref10", REF10_LAMBDAS, None)
    jobs = [(s, c, d, 20.0) for s in (prop1, paper_b) for c in CASES for d in DELTAS]
    jobs += [(prop1, c, "0,0", 60.0) for c in CASES]
    jobs += [(ref10_raw, c, d, 20.0) for c in CASES for d in DELTAS]
    jobs += [(("ref10", lam, None), "C1", "0,0", 20.0) for lam in REF10_GRID
             if lam != REF10_LAMBDAS]
    jobs += [(("ref10", REF10_LAMBDAS_LYAP_Q10, DEFAULT_PAPER_B_BOUND), "C1", "0,0", 20.0)]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(job, jobs))
        get = {(r["spec"], r["case"], r["delta"], r["duration"]): r for r in rows}
        # torque-matched bounded variants: b = prop1's C1 peak / sqrt(2) (max-abs bound, k = 2)
        peak1 = get[(prop1, "C1", "0,0", 20.0)]["peak"]
        b_match = peak1 / math.sqrt(2.0)
        matched = [("paper-B", b_match), ("ref10", REF10_LAMBDAS, b_match)]
        more = [(s, c, d, 20.0) for s in matched for c in CASES for d in ("0,0", "0.5,1")]
        # prop1 runs that do not reach 2% in 20 s: do they within 60 s?
        more += [(prop1, c, d, 60.0) for c in CASES for d in DELTAS
                 if d != "0,0" and not settled(get[(prop1, c, d, 20.0)])]
        rows2 = list(pool.map(job, more))
    for r in rows2:
        get[(r["spec"], r["case"], r["delta"], r["duration"])] = r

    def R(spec: tuple[Any, ...], case: str, delta: str = "0,0", T: float = 20.0) -> dict:
        return get[(spec, case, delta, T)]

    out: list[str] = ["# The paper's claims, measured", ""]
    out.append("Generated by `python scripts/check_paper_claims.py`. Exact ODE plant (eq. (31)), "
               "x0 = (5, -2, 0, 0), Chat(0) = 0, Gamma = I, RK4 at dt = 1e-3, 20 s unless "
               "stated. Settling: first time after which |x| < 2% |x0| for good ('never' = "
               "not within the run). prop1 = Proposition 1 with the worst-case robust term "
               f"(the default); paper-B = the printed law with its B margin and a per-actuator "
               f"torque bound (b = {DEFAULT_PAPER_B_BOUND:g} N m unless stated); ref10 = "
               "`clfadapt.taskspace.baselines.Ref10`, the closest well-defined reading of reference [10] "
               "(see its docstring), Lambdas = (-I/4, 2I, 3I) unless stated.")
    out.append("")
    verdicts: list[tuple[str, str, str]] = []

    # -- claim 1 --------------------------------------------------------------------------
    lines = ["| controller | case | delta | settle 2% [s] | final |x| | final / |x0| | "
             "max W rise | saturated | status |", "|---|---|---|---|---|---|---|---|---|"]
    for spec in (prop1, paper_b, matched[0]):
        for c in CASES:
            for d in (DELTAS if spec != matched[0] else ("0,0", "0.5,1")):
                r = R(spec, c, d)
                lines.append(f"| {label(spec)} | {c} | {d} | {fmt(r['settle'])} | "
                             f"{fmt(r['final'])} | {fmt(r['final'] / r['x0'])} | "
                             f"{fmt(r['w_rise'])} | {r['sat']:.0%} | {r['status']} |")
    long = sorted(k for k in get if k[0] == prop1 and k[3] == 60.0)
    for _, c, d, _ in long:
        r = R(prop1, c, d, 60.0)
        lines.append(f"| prop1 (60 s) | {c} | {d} | {fmt(r['settle'])} | {fmt(r['final'])} | "
                     f"{fmt(r['final'] / r['x0'])} | {fmt(r['w_rise'])} | 0% | {r['status']} |")
    slow = [f"{c}/{d}" for c in CASES for d in DELTAS if not settled(R(prop1, c, d))]
    p1_ok = all(settled(R(prop1, c, d)) or settled(R(prop1, c, d, 60.0))
                for c in CASES for d in DELTAS)
    pb_ok = all(settled(R(paper_b, c, d)) for c in CASES for d in DELTAS)
    pbm_ok = all(settled(R(matched[0], c, d)) for c in CASES for d in ("0,0", "0.5,1"))
    p1_w = max(r["w_rise"] for k, r in get.items() if k[0] == prop1)
    pb_w = max(R(paper_b, c, d)["w_rise"] for c in CASES for d in DELTAS)
    if p1_ok and pb_ok and pbm_ok:
        v1 = "holds"
    elif p1_ok and pb_ok:
        v1 = "holds for prop1; depends on the torque bound for paper-B"
    else:
        v1 = "fails"
    slow_txt = (f"; {', '.join(slow)} need(s) more than 20 s (reached within 60 s: "
                f"{'yes' if p1_ok else 'no'})") if slow else ""
    w_txt = (f"W never rose (largest step {fmt(p1_w)})" if p1_w <= 0
             else f"W rose by up to {fmt(p1_w)}")
    n1 = (f"prop1 reaches 2% in every (case, delta) run{slow_txt}, and {w_txt}; "
          f"paper-B at b = {DEFAULT_PAPER_B_BOUND:g}: "
          f"{'all reach 2% within 20 s' if pb_ok else 'not all reach 2%'} (max W rise "
          f"{fmt(pb_w)}, saturated {R(paper_b, 'C1')['sat']:.0%} of the time on C1); "
          f"paper-B with the torque budget of prop1 (b = {b_match:.3g}): "
          f"{'converges' if pbm_ok else 'diverges on C2'}")
    verdicts.append(("1. all states converge (C1, C2)", v1, n1))
    out += ["## 1. All states converge for C1 and C2", "", f"**{v1}**: {n1}.", ""]
    out += lines
    out += ["", "Convergence is asymptotic and slow at the end: |x| is still about 1% of |x0| at "
            "20 s and keeps falling (60 s rows). paper-B's convergence needs torque: bounded by "
            "prop1's peak it cannot hold C2, whose -C has an eigenvalue +1.86 (anti-damping) "
            "and asks prop1 itself for a peak of "
            f"{fmt(R(prop1, 'C2')['peak'])} N m.", ""]

    # -- claim 2 --------------------------------------------------------------------------
    lines = ["| controller | case | delta | T [s] | max |Chat| | |Chat(0) - C| | max |Chat - C| "
             "| bound sqrt(2 W(0)) | |Chat(T) - C| | |Chat(T) - C| / |C| | drift, last 5% | "
             "Chat(T) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    bounded, unconverged = True, True
    sel = [(prop1, c, d, 20.0) for c in CASES for d in DELTAS]
    sel += [(prop1, c, "0,0", 60.0) for c in CASES] + [(paper_b, c, "0,0", 20.0) for c in CASES]
    for spec, c, d, T in sel:
        r = get[(spec, c, d, T)]
        bound = math.sqrt(2 * r["W0"])
        if spec == prop1:
            bounded &= r["chat_err_max"] <= bound * (1 + 1e-6)
            unconverged &= r["chat_err_final"] > 0.1 * r["c_norm"]
        lines.append(f"| {label(spec)} | {c} | {d} | {T:g} | {fmt(r['chat_max'])} | "
                     f"{fmt(r['chat_err0'])} | {fmt(r['chat_err_max'])} | {fmt(bound)} | "
                     f"{fmt(r['chat_err_final'])} | {r['chat_err_final'] / r['c_norm']:.0%} | "
                     f"{fmt(r['chat_drift_tail'])} | {r['c_hat_final']} |")
    v2 = "holds" if bounded and unconverged else "fails"
    n2 = ("for prop1, |Chat - C|_F stays below sqrt(2 W(0)) (W is non-increasing, Gamma = I) "
          f"in every run ({'yes' if bounded else 'no'}), and |Chat(T) - C| stays above 10% of "
          f"|C| in every run ({'yes' if unconverged else 'no'}): Chat settles to a constant "
          "that is not C")
    verdicts.append(("2. Chat bounded, not converging to C", v2, n2))
    out += ["## 2. Chat stays bounded but does not converge to C", "", f"**{v2}**: {n2}.", ""]
    out += lines
    out += ["", "Why: regulation gives no persistent excitation. Chat' = -2 Gamma M^-1 s X2^T "
            "vanishes with X2, so Chat freezes once the state has converged, at whatever value "
            "the transient left it; only the component of Chat - C along the few directions "
            "X2 visited is learned.", ""]

    # -- claim 3 --------------------------------------------------------------------------
    lines = ["| controller | delta | C1 settle [s] | C2 settle [s] | C2 / C1 | C1 IAE | C2 IAE "
             "| C1 faster? |", "|---|---|---|---|---|---|---|---|"]
    outcome: list[str] = []
    for spec in (prop1, paper_b, ref10_raw):
        for d in DELTAS:
            r1, r2 = R(spec, "C1", d), R(spec, "C2", d)
            s1 = r1["settle"] if settled(r1) else math.inf
            s2 = r2["settle"] if settled(r2) else math.inf
            ratio = s2 / s1 if math.isfinite(s1) else 0.0
            o = "tie" if abs(ratio - 1.0) <= TIE else ("yes" if ratio > 1.0 else "no")
            outcome.append(o)
            lines.append(f"| {label(spec)} | {d} | {fmt(r1['settle'])} | {fmt(r2['settle'])} | "
                         f"{fmt(ratio)} | {fmt(r1['iae'])} | {fmt(r2['iae'])} | {o} |")
    p1 = [R(prop1, c)["settle"] for c in CASES]
    n_yes, n_no, n_tie = (outcome.count(o) for o in ("yes", "no", "tie"))
    v3 = "holds" if n_yes == len(outcome) else ("fails" if n_yes == 0 else "depends")
    n3 = (f"C1 settles first (by more than {TIE:.0%}) in {n_yes}/{len(outcome)} (law, delta) "
          f"pairs, C2 first in {n_no}, ties in {n_tie}; with prop1 at delta = 0, C1 takes "
          f"{fmt(p1[0])} s and C2 {fmt(p1[1])} s")
    verdicts.append(("3. C1 converges faster than C2", v3, n3))
    out += ["## 3. C1 converges faster than C2", "", f"**{v3}**: {n3}.", ""]
    out += lines
    out += ["", "The paper's reason (C1's initial estimation error |Chat(0) - C| = 5.5 is smaller "
            "than C2's 27.4) does not show: the settling time hardly depends on C. Chat never "
            "gets near either C (claim 2), so the size of the initial error is not what limits "
            "the speed; the Sontag law dominates whatever a is, and C2's larger entries mostly "
            "add damping (sym(C2) has eigenvalues -2.07 and 27.07) that prop1 pays for in "
            "torque (peak 47.8 vs 14.4) rather than in time.", ""]

    # -- claim 4 --------------------------------------------------------------------------
    lines = ["| controller | case | delta | settle 2% [s] | IAE | peak |tau| | max W rise | "
             "status |", "|---|---|---|---|---|---|---|---|"]
    rows4 = [(prop1, "C1", "0,0"), (prop1, "C1", "0.5,1"), (ref10_raw, "C1", "0,0"),
             (ref10_raw, "C1", "0.5,1"), (matched[1], "C1", "0,0"), (matched[1], "C1", "0.5,1"),
             (matched[1], "C2", "0,0")]
    rows4 += [(("ref10", lam, None), "C1", "0,0") for lam in REF10_GRID if lam != REF10_LAMBDAS]
    rows4 += [(("ref10", REF10_LAMBDAS_LYAP_Q10, DEFAULT_PAPER_B_BOUND), "C1", "0,0")]
    for spec, c, d in rows4:
        r = R(spec, c, d)
        st = r["status"] if r["status"] == "completed" else f"{r['status']}: {r['message']}"
        lines.append(f"| {label(spec)} | {c} | {d} | {fmt(r['settle'])} | {fmt(r['iae'])} | "
                     f"{fmt(r['peak'])} | {fmt(r['w_rise'])} | {st} |")
    s_p1 = R(prop1, "C1")["settle"]
    raw = [R(("ref10", lam, None), "C1", "0,0")["settle"] for lam in REF10_GRID]
    raw_peak = [R(("ref10", lam, None), "C1", "0,0")["peak"] for lam in REF10_GRID]
    rm = R(matched[1], "C1")
    matched_slower = (not settled(rm)) or rm["settle"] > s_p1
    raw_faster = all(s < s_p1 for s in raw)
    v4 = "depends" if raw_faster and matched_slower else ("fails" if raw_faster else "holds")
    floor = ref10_torque_floor(PAPER_X0, PAPER_J)
    n4 = (f"as specified (printed P, no bound) ref10 settles in {fmt(min(raw))}-{fmt(max(raw))} s "
          f"for every feasible Lambda tried vs prop1's {fmt(s_p1)} s on C1, but with a peak "
          f"|tau| of {fmt(min(raw_peak), 0)}-{fmt(max(raw_peak), 0)} vs prop1's {fmt(peak1)}; "
          f"limited to prop1's peak (b = {b_match:.3g}) it settles in {fmt(rm['settle'])} s on "
          "C1 and diverges with delta = +N and on C2. No scale of its P can match the torque "
          f"instead: |tau(0)| >= {fmt(floor)} for every scale")
    verdicts.append(("4. proposed faster than ref. [10]", v4, n4))
    out += ["## 4. The proposed law converges faster than the controller of [10]", "",
            f"**{v4}** (on the torque budget and the reading): {n4}.", ""]
    out += lines
    conds = {lam: Ref10(lambdas=lam).conditions() for lam in (*REF10_GRID, REF10_LAMBDAS_LYAP_Q10)}
    out += ["", "Assumption 1 for each Lambda (sigma_5 > 0: (5) holds over the whole delta box; "
            "a on {L_g V = 0} per |X1|^2: < 0 for (8), 0 on its boundary):", ""]
    out += ["| Lambdas | sigma_5 | a on {L_g V = 0} |", "|---|---|---|"]
    out += [f"| {lam} | {c['sigma_5']:.3f} | {c['schur_a8']:.3f} |" for lam, c in conds.items()]
    out += ["", "The Q = 10 I reading (the Lambdas for which the printed P solves the Lyapunov "
            "equation with the Q of the paper's first example) violates (8) as paper-B does, so "
            "it needs a torque bound and then W rises while saturated.", ""]

    # -- claim 5 --------------------------------------------------------------------------
    checks = {}
    for name, ctrl in (("prop1", TaskSpaceController()),
                       ("paper-B", TaskSpaceController(law="paper-B", torque_bound=1e9)),
                       (f"ref10 {REF10_LAMBDAS}", Ref10()),
                       ("ref10 (0, 1, 3)", Ref10(lambdas=(0.0, 1.0, 3.0))),
                       ("ref10 Q = 10 I", Ref10(lambdas=REF10_LAMBDAS_LYAP_Q10))):
        checks[name] = check_clf_conditions(
            lambda x, c=ctrl: c.terms(x, np.eye(2), PAPER_J), 4, n_samples=300)
    lines = ["| law | samples on {L_g V = 0} | worst a | (8) satisfied | sigma_max = min(-a/V) |",
             "|---|---|---|---|---|"]
    for name, chk in checks.items():
        lines.append(f"| {name} | {chk.n_samples} | {chk.worst_a:.4g} | "
                     f"{'yes' if chk.satisfied else 'no'} | {chk.sigma_max:.4f} |")
    ok5 = checks["prop1"].satisfied and abs(checks["prop1"].sigma_max - 2 / 3) < 1e-6
    bad5 = not checks["paper-B"].satisfied
    v5 = "depends" if ok5 and bad5 else ("holds" if ok5 else "fails")
    n5 = (f"for prop1's a (no B term) (8) holds with sigma = {checks['prop1'].sigma_max:.4f} "
          f"(2/3 predicted); for the printed a with f* = f + e n + B X, a reaches "
          f"{checks['paper-B'].worst_a:.3g} > 0 on {{L_g V = 0}} at |x| = 1 (10 |X1|^2 "
          "predicted), so (8) fails")
    verdicts.append(("5. V is a CLF for the printed a", v5, n5))
    out += ["## 5. The printed example's V is a CLF for the printed a", "",
            f"**{v5}** (on which a): {n5}.", ""]
    out += lines
    out += ["", "V = X^T P X is a CLF of the plant (on s = X1 + 3 X2 = 0 the drift gives "
            "-(10/9)|X1|^2); the printed a adds V_x B X = 10 |X|^2 and is then positive there, "
            "so the Sontag formula of eq. (11) commands unbounded torque near that set.", ""]

    summary = ["## Summary", "", "| claim | verdict | numbers |", "|---|---|---|"]
    summary += [f"| {c} | **{v}** | {norm_bars(n)} |" for c, v, n in verdicts]
    out[2:2] = [*summary, ""]
    out.append(f"_Wall time {time.time() - t0:.0f} s with {args.workers} workers._")
    text = "\n".join(norm_bars(line) if line.startswith("|") else line for line in out) + "\n"
    print(text)
    write_text(args.out, text)
    if str(args.readme):
        update_readme(args.readme, summary[2:])
    return 0


_BARS = re.compile(r"\|([A-Za-z](?:[^|\n]*?[A-Za-z0-9)])?)\|")


def norm_bars(text: str) -> str:
    """|x| -> ‖x‖, so that norms do not split markdown table cells."""
    return _BARS.sub(lambda m: f"\u2016{m.group(1)}\u2016", text)


START, END = "<!-- paper-claims:start -->", "<!-- paper-claims:end -->"


def update_readme(path: Path, table: list[str]) -> None:
    """Replace the README's text between the paper-claims markers with the summary table."""
    text = path.read_text()
    if START not in text or END not in text:
        print(f"check_paper_claims.py: {path} has no paper-claims markers; left alone")
        return
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    body = ["", "Generated by `python scripts/check_paper_claims.py` (details: "
            "`docs/paper_claims.md`).", "", *table, ""]
    path.write_text(head + START + "\n".join(body) + END + tail)


if __name__ == "__main__":
    sys.exit(main())
