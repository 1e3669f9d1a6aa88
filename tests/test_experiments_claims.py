"""clfadapt.experiments.claims: verdicts on hand-made measurements, the report, the README."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from clfadapt.experiments import claims
from clfadapt.experiments.claims import CASES, DELTAS, PAPER_B, PROP1, REF10_RAW, Claim
from clfadapt.paper.constants import PAPER_C
from clfadapt.taskspace.baselines import REF10_LAMBDAS, Ref10
from clfadapt.taskspace.controller import TaskSpaceController

ROOT = Path(__file__).resolve().parents[1]
CLF_STUB = Claim("5. V is a CLF for the printed a", "depends", "stub", ["## 5.", ""])


def _row(key: claims.Key, settle: float) -> dict[str, Any]:
    spec, case, delta, T = key
    return {"spec": spec, "case": case, "delta": delta, "duration": T, "status": "completed",
            "message": "", "settle": settle, "final": 0.05, "peak": 14.0, "iae": 5.0,
            "w_rise": -1e-6, "sat": 0.0, "x0": 5.385, "W0": 40.0, "chat_max": 3.0,
            "chat_err_final": 4.0, "chat_err0": 5.5, "chat_err_max": 5.6,
            "chat_drift_tail": 1e-4, "c_norm": 5.5, "c_hat_final": [[0.1, 0.2], [0.3, 0.4]]}


def _settle(key: claims.Key) -> float:
    """The base story: C1 before C2 for every law; ref10 as specified faster than prop1."""
    spec = key[0]
    base = 2.8 if spec[0] == "ref10" and spec[2] is None else 3.0
    return base if key[1] == "C1" else base + 1.0


def results(settle: Any = _settle, second: Any = None) -> claims.Results:
    """A full set of measurements: ``settle(key)`` gives each settling time (NaN: never)."""
    res = {k: _row(k, settle(k)) for k in claims.first_jobs()}
    more = claims.second_jobs(res)
    for k in more:
        res[k] = _row(k, (second or settle)(k))
    return res


def verdicts(res: claims.Results) -> list[str]:
    return [c.verdict for c in claims.claims(res, clf=CLF_STUB)[:4]]


def test_base_story() -> None:
    res = results()
    matched = claims.budget(res)[2]
    # the torque-matched ref10 settles later than prop1 on C1: ref10 "depends"
    for d in ("0,0", "0.5,1"):
        res[(matched[1], "C1", d, 20.0)]["settle"] = 5.0
    assert verdicts(res) == ["holds", "holds", "holds", "depends"]
    peak1, b, _ = claims.budget(res)
    assert b == pytest.approx(peak1 / math.sqrt(2)) and matched[0] == ("paper-B", b)
    # no prop1 run missed 2% in 20 s: the only 60 s runs are the two at delta 0
    assert sorted(k[1:] for k in res if k[3] == 60.0) == [("C1", "0,0", 60.0),
                                                          ("C2", "0,0", 60.0)]


def test_ref10_faster_even_when_matched_fails_claim_4() -> None:
    assert verdicts(results())[3] == "fails"  # matched ref10 (3.0 s on C1) is not slower


def test_ref10_slower_holds_claim_4() -> None:
    def settle(k: claims.Key) -> float:
        return 9.0 if k[0][0] == "ref10" else _settle(k)

    assert verdicts(results(settle))[3] == "holds"


def test_convergence_needs_paper_b_budget() -> None:
    res = results()
    matched = claims.budget(res)[2]
    res[(matched[0], "C2", "0,0", 20.0)]["settle"] = math.nan
    c1 = claims.claim_converge(res)
    assert c1.verdict == "holds for prop1; depends on the torque bound for paper-B"
    assert c1.numbers.endswith("diverges on C2")


def test_slow_prop1_runs_get_60_s() -> None:
    slow = (PROP1, "C2", "adversarial", 20.0)

    def settle(k: claims.Key) -> float:
        return math.nan if k == slow else _settle(k)

    res = results(settle)
    assert (PROP1, "C2", "adversarial", 60.0) in res  # second_jobs asked for it
    c1 = claims.claim_converge(res)
    assert c1.verdict == "holds"
    assert "C2/adversarial need(s) more than 20 s (reached within 60 s: yes)" in c1.numbers
    res[(PROP1, "C2", "adversarial", 60.0)]["settle"] = math.nan
    assert claims.claim_converge(res).verdict == "fails"


def test_rising_w_is_reported() -> None:
    res = results()
    res[(PROP1, "C1", "0,0", 60.0)]["w_rise"] = 0.25
    assert "W rose by up to 0.250" in claims.claim_converge(res).numbers


def test_chat_claim() -> None:
    res = results()
    assert claims.claim_chat(res).verdict == "holds"
    res[(PROP1, "C1", "0.5,1", 20.0)]["chat_err_final"] = 0.1  # converged to C
    assert claims.claim_chat(res).verdict == "fails"
    res = results()
    res[(PROP1, "C2", "0,0", 60.0)]["chat_err_max"] = 10.0  # above sqrt(2 W(0)) = 8.94
    assert "(no)" in claims.claim_chat(res).numbers and claims.claim_chat(res).verdict == "fails"
    res = results()
    res[(PAPER_B, "C1", "0,0", 20.0)]["chat_err_max"] = 10.0  # paper-B is not judged
    assert claims.claim_chat(res).verdict == "holds"


@pytest.mark.parametrize(("c2_offset", "verdict"), [(1.0, "holds"), (0.0, "fails"),
                                                      (-1.0, "fails")])
def test_order_claim(c2_offset: float, verdict: str) -> None:
    def settle(k: claims.Key) -> float:
        return 3.0 if k[1] == "C1" else 3.0 + c2_offset

    c3 = claims.claim_order(results(settle))
    assert c3.verdict == verdict
    n = len(DELTAS) * 3
    expect = {1.0: f"in {n}/{n}", 0.0: f"ties in {n}", -1.0: f"C2 first in {n}"}[c2_offset]
    assert expect in c3.numbers


def test_order_claim_depends() -> None:
    def settle(k: claims.Key) -> float:
        if k[0] == REF10_RAW and k[1] == "C2":
            return math.nan  # never: C1 first
        return 3.0

    res = results(settle)
    assert claims.claim_order(res).verdict == "depends"


def test_build_uses_the_peers() -> None:
    p = claims.build(PROP1)
    assert isinstance(p, TaskSpaceController) and p.torque_bound is None
    b = claims.build(("paper-B", 7.0))
    assert b.torque_bound == 7.0 and b.law.value == "paper-B"
    raw = claims.build(REF10_RAW)
    assert isinstance(raw, Ref10) and raw.torque_bound is None
    assert claims.build(("ref10", REF10_LAMBDAS, 3.0)).torque_bound == 3.0
    other = claims.build(("ref10", (0.0, 1.0, 3.0), None))
    assert other.lambdas == (0.0, 1.0, 3.0)
    with pytest.raises(ValueError):
        claims.build(("lqr",))
    assert claims.label(("ref10", (0, 1, 3), 2.5)) == "ref10 L = (0.0, 1.0, 3.0) (b = 2.5)"


def test_measure_one_run() -> None:
    r = claims.measure((PROP1, "C1", "0,0", 0.3))
    assert r["status"] == "completed" and r["x0"] == pytest.approx(math.hypot(5, 2))
    assert r["chat_err0"] == pytest.approx(np.linalg.norm(PAPER_C["C1"]))
    assert r["chat_err_max"] <= math.sqrt(2 * r["W0"]) * (1 + 1e-6)


def test_clf_claim() -> None:
    c5 = claims.claim_clf()
    assert c5.verdict == "depends" and "sigma = 0.6667" in c5.numbers


def test_report_and_readme(tmp_path: Path) -> None:
    found = claims.claims(results(), clf=CLF_STUB)
    text = claims.report(found, wall_s=12.3, workers=2)
    lines = text.splitlines()
    assert lines[:5] == ["# The paper's claims, measured", "", "## Summary", "",
                         "| claim | verdict | numbers |"]
    assert lines[6].startswith("| 1. all states converge (C1, C2) | **holds** |")
    assert text.endswith("_Wall time 12 s with 2 workers._\n")
    table_rows = [ln for ln in lines if ln.startswith("|")]
    assert table_rows and all("|x|" not in ln for ln in table_rows)  # norms are ‖x‖ in tables
    assert "| controller | case | delta | settle 2% [s] | final ‖x‖ |" in text
    assert claims.norm_bars("a |x| b | c |") == "a ‖x‖ b | c |"

    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{claims.START}\nOLD BLOCK\n{claims.END}\nrest\n")
    table = claims.summary_table(found)
    assert claims.update_readme(readme, table)
    new = readme.read_text()
    assert "OLD BLOCK" not in new and new.startswith("intro\n")
    assert new.endswith(f"{claims.END}\nrest\n")
    assert "\n".join(table) in new
    plain = tmp_path / "plain.md"
    plain.write_text("no markers\n")
    assert not claims.update_readme(plain, table) and plain.read_text() == "no markers\n"


def test_cli_writes_doc_and_readme(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    """The script in process, with the measurements replaced by the hand-made ones."""
    monkeypatch.setattr(claims, "measure_all", lambda workers: results())
    monkeypatch.setattr(claims, "claim_clf", lambda: CLF_STUB)
    spec = importlib.util.spec_from_file_location(
        "check_paper_claims", ROOT / "scripts" / "check_paper_claims.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    readme = tmp_path / "README.md"
    readme.write_text(f"{claims.START}{claims.END}\n")
    out = tmp_path / "docs" / "claims.md"
    assert mod.main(["--out", str(out), "--readme", str(readme)]) == 0
    assert out.read_text().startswith("# The paper's claims, measured")
    assert "| 4. proposed faster than ref. [10] | **fails** |" in readme.read_text()
    assert "## 3. C1 converges faster than C2" in capsys.readouterr().out
    assert mod.main(["--out", str(out), "--readme", ""]) == 0  # '' skips the README


def test_cases_and_deltas_cover_the_jobs() -> None:
    jobs = claims.first_jobs()
    assert len(set(jobs)) == len(jobs)
    assert {(c, d) for s, c, d, T in jobs if s == PROP1 and T == 20.0} == \
        {(c, d) for c in CASES for d in DELTAS}
