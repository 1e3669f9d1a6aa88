"""clfadapt.experiments.compare: torque matching, the gains cache, the tables."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from clfadapt.experiments import compare
from clfadapt.experiments.compare import TuneSettings
from clfadapt.taskspace.baselines import gains_text

ROOT = Path(__file__).resolve().parents[1]
SHORT = TuneSettings(duration=2.0)  # a 2 s seed: the same bisection, a tenth of the time


@pytest.fixture(scope="module")
def target() -> float:
    """prop1's peak |tau| on the short seed: the torque budget."""
    return compare.seed_peak("prop1", None, "ode", SHORT.dt_fine, SHORT)


@pytest.mark.parametrize("name", ["pd", "paper-B"])
def test_tune_matches_the_budget(name: str, target: float) -> None:
    out = compare.tune(name, "ode", target, SHORT)
    # run the peer again at the returned scale: its peak is the budget, within the tolerance
    row = compare.simulate(name, out["scale"], "ode", SHORT.case, SHORT.delta, SHORT.duration,
                           SHORT.dt_fine)
    assert row["status"] == "completed"
    assert abs(row["peak_tau"] / target - 1.0) <= SHORT.rtol_fine
    assert row["peak_tau"] == out["peak"] and out["ratio"] == pytest.approx(out["peak"] / target)
    # the bisection assumes the peak grows with the scale: the history shows it
    coarse = sorted((s, p) for s, dt, p in out["history"] if dt == SHORT.dt_coarse)
    assert all(p0 <= p1 for (_, p0), (_, p1) in itertools.pairwise(coarse))
    assert out["gains"] == gains_text(name, out["scale"])


def test_tuned_gains_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(compare, "TUNED", ("pd",))
    path = tmp_path / "gains.json"
    notes: list[str] = []
    gains = compare.tuned_gains(["ode"], path, notes=notes, settings=SHORT)
    cache = json.loads(path.read_text())
    assert cache["fingerprint"] == compare.fingerprint() and notes == []
    assert set(gains["ode"]["peers"]) == {"pd"}
    scale = gains["ode"]["peers"]["pd"]["scale"]

    def no_tuning(fn: Any, jobs: Any) -> Any:
        assert list(jobs) == [], "the cache should have been used"
        return iter(())

    assert compare.tuned_gains(["ode"], path, mapper=no_tuning, settings=SHORT) == gains
    cache["plants"]["ode"]["peers"]["pd"]["scale"] = 123.0  # a recomputation would undo this
    path.write_text(json.dumps(cache))
    assert compare.tuned_gains(["ode"], path, mapper=no_tuning,
                               settings=SHORT)["ode"]["peers"]["pd"]["scale"] == 123.0
    assert compare.tuned_gains(["ode"], path, retune=True,
                               settings=SHORT)["ode"]["peers"]["pd"]["scale"] == scale
    cache = json.loads(path.read_text())
    cache["fingerprint"] = "stale"
    cache["plants"]["ode"]["peers"]["pd"]["scale"] = 123.0
    path.write_text(json.dumps(cache))
    fresh = compare.tuned_gains(["ode"], path, settings=SHORT)
    assert fresh["ode"]["peers"]["pd"]["scale"] == scale


def test_fingerprint_covers_the_registered_robots() -> None:
    from clfadapt import robots

    files = compare.fingerprint_files()
    assert all(p.is_file() for p in files)
    for name in robots.names():
        assert Path(robots.get(name).xml) in files


def test_engine_peers_get_the_library_friction(monkeypatch: pytest.MonkeyPatch) -> None:
    """On the manipulator a peer compensates friction_model(sc, view) of the view it runs on."""
    seen: dict[str, Any] = {}
    real_friction, real_make_peer = compare.friction_model, compare.make_peer

    def friction_model(sc: Any, view: Any) -> Any:
        seen["view"], seen["model"] = view, real_friction(sc, view)
        return seen["model"]

    def make_peer(*args: Any, **kwargs: Any) -> Any:
        seen["friction"], seen["gamma"] = kwargs["friction"], kwargs["gamma"]
        return real_make_peer(*args, **kwargs)

    monkeypatch.setattr(compare, "friction_model", friction_model)
    monkeypatch.setattr(compare, "make_peer", make_peer)
    row = compare.simulate("pd", 1.0, "manipulator", "C1", "0,0", 0.05, 1e-3)
    assert row["status"] == "completed" and "max_w_rise" not in row  # PD has no W
    assert seen["model"] is not None and seen["friction"] is seen["model"]
    from clfadapt import robots

    assert seen["gamma"] == robots.get("manipulator").gamma
    seen.clear()
    compare.simulate("pd", 1.0, "ode", "C1", "0,0", 0.05, 1e-3)
    assert "view" not in seen and seen["friction"] is None  # the exact ODE has no friction


def test_run_task_skips_and_errors() -> None:
    out = compare.run_task(("pd", 1.0, "no-such-plant", "C1", "0,0", 0.1, 1e-3))
    assert "unknown plant" in out["skip"] and out["controller"] == "pd"
    out = compare.run_task(("prop1", None, "ode", "C1", "0,0", 0.1, 1e-3))
    assert out["status"] == "completed" and math.isfinite(out["max_w_rise"])


def _row(name: str, **m: Any) -> dict[str, Any]:
    base = {"controller": name, "case": "C1", "plant": "ode", "delta": "0,0", "scale": 1.0,
            "settle_2pct_s": 3.0, "iae": 2.0, "effort": 100.0, "peak_tau": 14.0,
            "final_norm": 0.05, "status": "completed", "message": ""}
    return {**base, **m}


def test_ratio_and_losses() -> None:
    assert compare.ratio(2.0, 1.0) == 2.0
    assert compare.ratio(math.nan, 1.0) == math.inf and compare.ratio(1.0, math.nan) == 0.0
    assert compare.ratio(math.nan, math.nan) == 1.0 and compare.ratio(1.0, 0.0) == math.inf
    rows = [_row("prop1", max_w_rise=-1e-9),
            _row("pd", iae=1.0),  # prop1's IAE is twice pd's: a loss
            _row("slotine-li", iae=2.01, max_w_rise=0.5),  # within the 1% tie margin
            _row("computed-torque", iae=0.5, status="diverged", message="blew up"),  # wins nothing
            _row("ref10", settle_2pct_s=math.nan)]
    text = "\n".join(compare.losses(rows))
    assert "| ode | C1 | 0,0 | pd | 1.00 | **2.00** | 1.00 | 1.00 | 1.00 |" in text
    assert "| slotine-li |" not in text and "computed-torque |" not in text
    assert "- ode: prop1 loses to pd on iae in 1/1 scenarios; ratio 2.00 (C1/0,0)" in text
    assert "- ode: computed-torque did not complete in C1/0,0" in text
    assert "- ode: ref10 completed but never reached 2% in C1/0,0" in text
    gains = {"ode": {"target_peak": 14.0, "peers": {"pd": {
        "scale": 0.5, "peak": 14.1, "ratio": 14.1 / 14.0, "gains": "Kp = 0.25 I, Kd = 1 I"}}}}
    rep = compare.report([*rows, {**_row("pd"), "plant": "mujoco", "skip": "mujoco: no"}],
                         gains, {"ode": "ode"}, ["a note"])
    assert "| pd | 0.5 | Kp = 0.25 I, Kd = 1 I | 14.1000 | 1.0071 |" in rep
    assert "| prop1 | C1 | 0,0 | 3.000 | 2.000 | 100.0 | 14.000 | 0.050 | -1.00e-09 | completed |" \
        in rep
    assert "| ref10 | C1 | 0,0 | never |" in rep and "diverged: blew up |" in rep
    assert "plant `mujoco`" not in rep and rep.endswith("- a note\n")
    js = compare.json_rows(rows)
    assert js[4]["settle_2pct_s"] is None and "message" not in js[0]
    assert js[0]["max_w_rise"] == -1e-9 and "max_w_rise" not in js[1]


def test_check_gains_flags_a_stale_scale() -> None:
    gains = {"ode": {"target_peak": 10.0, "peers": {"pd": {}, "ref10": {}}}}
    rows = [_row("pd", peak_tau=10.2), _row("ref10", peak_tau=11.0)]
    notes = compare.check_gains(rows, gains, 20.0, 1e-3)
    assert notes == ["ref10 on ode: seed peak / prop1's = 1.100, outside 5%: rerun with --retune"]
    assert compare.check_gains(rows, gains, 5.0, 1e-3) == []  # not the seed's duration


def test_cli_smoke(tmp_path: Path) -> None:
    """The script over a cache that holds every peer: no tuning, two short runs."""
    gains = tmp_path / "gains.json"
    peers = {n: {"scale": 1.0, "peak": 1.0, "ratio": 1.0, "gains": "-"} for n in compare.TUNED}
    gains.write_text(json.dumps({"fingerprint": compare.fingerprint(),
                                 "plants": {"ode": {"target_peak": 1.0, "peers": peers}}}))
    out = tmp_path / "rows.json"
    p = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "compare_controllers.py"), "--plants", "ode",
         "--cases", "C1", "--deltas", "0,0", "--controllers", "prop1,pd", "--duration", "0.5",
         "--workers", "1", "--gains", str(gains), "--json", str(out)],
        capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "## Results: plant `ode` (gains tuned on `ode`)" in p.stdout
    rows = json.loads(out.read_text())
    assert [r["controller"] for r in rows] == ["prop1", "pd"] and rows[1]["scale"] == 1.0
