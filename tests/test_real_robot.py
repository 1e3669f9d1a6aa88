"""The real-robot table's library (scripts/real_robot.py is a thin wrapper): its rows are the
issue's scenarios, unchanged in quick mode but for the times, and its page writer replaces
exactly its own block."""

from __future__ import annotations

from pathlib import Path

import pytest

from clfadapt.experiments import real_robot as rr


def test_rows_are_the_issues_scenarios() -> None:
    full, quick = rr.rows(), rr.rows(quick=True)
    assert [r.label for r in full] == [r.label.replace("0-1,", "0-19,").replace("0-1:", "0-9:")
                                       for r in quick]
    noise = next(r.runs for r in full if r.label.startswith("noise"))
    assert [kw["seed"] for kw in noise] == list(range(10))  # seeds, not a seed
    assert all(kw == {"noise": (1e-5, 1e-3), "estimator": "kalman", "seed": kw["seed"],
                      "duration": 30.0} for kw in noise)
    whole = full[1].runs[0]
    assert whole["encoder"] == 65536 and whole["estimator"] == "kalman"
    assert whole["model_error"] == 20.0 and whole["payload"] == (0.5, 3.0)
    assert whole["torque_limit"] == 0.5 and whole["adapt_guard"] == "projection"
    assert whole["faults"] == ("motor1:off@5",) and whole["fault_mode"] == "detect"
    assert whole["rms_window"] == (6.0, 20.0) and whole["duration"] == 20.0
    q = quick[1].runs[0]
    assert q["duration"] == 2.0 and q["faults"] == ("motor1:off@0.5",)
    assert q["rms_window"] == pytest.approx((0.6, 2.0))
    assert q["payload"] == pytest.approx((0.5, 0.3))
    peers = [r.runs[0] for r in full if r.label.startswith("  peer")]
    assert [p["peer"] for p in peers] == list(rr.PEERS)
    assert all(p["fault_mode"] == "none" and p["adapt_guard"] == "none" for p in peers)
    assert len(full[-1].runs) == 40  # 20 seeds x 2 sensors
    ball = [r.runs[:1] for r in full if "ball alone" in r.label]
    assert ball == [[{**whole, "detect_identify": False}],
                    [{**whole, "detect_identify": False, "chat_bound": rr.TOLD_C_BOUND}]]
    liss = [r.runs[:1] for r in full if "lissajous" in r.label and "Chat" not in r.label
            and not r.label.startswith(("every", "probed")) and "rated payload" not in r.label]
    told = [r.runs[0] for r in full if r.label.startswith("  the same, the detector told of a 1")]
    assert [(kw["reference"], kw["faults"]) for kw in told] == [
        (p, (f"motor{k}:off@5",)) for p in rr.EVERY_PATH for k in (1, 2, 3)]
    assert all(kw["detect_payload"] == 1.0 and kw["governor"] for kw in told)
    # the straight path's rows told |C|_F <= 10 too (fault_detect, "What holds a loss back")
    bound = [r.runs[0] for r in full if r.label.startswith("  the same, and told |C|_F")]
    assert bound == [{**told[6 + k], "chat_bound": rr.TOLD_C_BOUND} for k in range(3)]
    assert all(kw["reference"] == rr.STRAIGHT == "minjerk:0.03,0.02,8" for kw in bound)
    assert liss == [[{**whole, "reference": "lissajous:0.02,0.02,0.5,1"}]]
    # issue 24's "Chat learns nothing once the estimator is on": gradient and composite
    chat = [r.runs[0] for r in full if r.label.startswith(("Chat on", "  Chat"))]
    circle, enc = rr.CHAT_CIRCLE, {"encoder": 65536, "estimator": "kalman"}
    assert circle["reference"] == "circle:0.03,0.5" and circle["duration"] == 20.0
    assert chat == [circle, {**circle, **enc}, {**circle, **enc, "composite": "auto"},
                    *[{**circle, **enc, "composite": k} for k in rr.CHAT_KAPPAS], whole,
                    {**whole, "composite": "auto"},
                    {k: v for k, v in {**whole, "composite": "auto"}.items() if k != "payload"},
                    {**whole, "reference": "lissajous:0.02,0.02,0.5,1", "composite": "auto"}]
    infeasible = [r.runs[:1] for r in full
                  if r.label.startswith(("C2, motor 2", "  the same, adapt"))]
    assert infeasible == [[{**whole, "case": "C2", "faults": ("motor2:off@5",)}],
                          [{**whole, "case": "C2", "faults": ("motor2:off@5",),
                            "anti_windup": False}]]
    every = [r.runs[0] for r in full if r.label.startswith("every motor")]
    assert [(kw["reference"], kw["faults"]) for kw in every] == [
        (p, (f"motor{k}:off@5",)) for p in rr.EVERY_PATH for k in (1, 2, 3)]
    assert all(kw == {**whole, "reference": kw["reference"], "faults": kw["faults"],
                      "governor": True} for kw in every)
    governed = [r.runs[:1] for r in full if "--governor" in r.label
                and not r.label.startswith("every motor")]
    assert governed == [[{**whole, "case": "C2", "faults": ("motor2:off@5",),
                          "governor": True}],
                        [{**whole, "case": "C2", "faults": ("motor2:off@5",),
                          "governor": True, "composite": "auto"}]]
    # the detector's probe (taskspace/preload.py): each the unprobed row's run plus the probe
    probed = [r.runs[0] for r in full if r.label.startswith("probed (")]
    assert probed == [{**kw, "detect_probe": rr.PROBE_WHOLE} for kw in every]
    probed_pb = [r.runs[0] for r in full if r.label.startswith("probed, the detector")]
    assert probed_pb == [{**kw, "detect_probe": rr.PROBE_WHOLE} for kw in told]
    rest = [r.runs[0] for r in full if r.label.startswith("probed encoder")]
    assert [kw["detect_probe"] for kw in rest] == [rr.PROBE_REST] * 3 + [rr.PROBE_STUCK] * 3
    assert [kw["faults"] for kw in rest] == [(f"motor{k}:{w}@5",) for w in ("off", "stuck")
                                             for k in (1, 2, 3)]
    calm = [r.runs for r in full if r.label.startswith("healthy, probed")]
    assert [len(c) for c in calm] == [40, 40]
    assert all(kw.get("faults", ()) == () and kw["detect_probe"] for c in calm for kw in c)
    healthy = next(r.runs for r in full if r.label.startswith("healthy whole robot"))
    assert [kw["seed"] for kw in healthy] == list(range(10))
    assert all(kw == {**whole, "faults": (), "seed": kw["seed"]} for kw in healthy)


def test_every_row_with_a_random_input_is_measured_over_ten_seeds() -> None:
    """Issue 24's "seeds, not a seed": a one-run row whose outcome depends on the seed (noise,
    a drawn model error) runs over seeds 0-9, its own run first; the others are one run."""
    for r in rr.rows():
        if r.seeded:
            own = r.runs[0]
            assert rr.random_input(own) and len(r.runs) == len(rr.SEEDS)
            assert sorted(kw.get("seed", 0) for kw in r.runs) == list(rr.SEEDS)
            assert all({**kw, "seed": own.get("seed", 0)} == own for kw in r.runs)
        elif len(r.runs) == 1:
            assert not rr.random_input(r.runs[0]), r.label
    assert sum(r.seeded for r in rr.rows()) >= 25
    enc = next(r for r in rr.rows() if r.label.startswith("encoder 65536"))
    assert len(enc.runs) == 11 and "x0" not in enc.runs[0]  # home, then 10 other starts
    assert len({tuple(kw["x0"]) for kw in enc.runs[1:]}) == 10


def test_a_row_without_a_random_input_is_the_same_run_on_every_seed() -> None:
    """Encoders (a deterministic quantization), a payload and a fault: seeds 0 and 7 give
    the same figures, to the digit (so one run is every seed's)."""
    kw = {"encoder": 65536, "estimator": "kalman", "faults": ("motor1:off@0.3",),
          "fault_mode": "detect", "payload": (0.5, 0.1), "duration": 0.5}
    assert not rr.random_input(kw)
    a, b = rr.measure({**kw, "seed": 0}), rr.measure({**kw, "seed": 7})
    same = [k for k in a if k != "seed" and (a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]))]
    assert sorted(same) == sorted(k for k in a if k != "seed")  # NaN == NaN here
    assert rr.random_input({**kw, "model_error": 20.0}) and rr.random_input(
        {"noise": (1e-5, 1e-3)})


def test_a_seeded_cell_states_the_worst_and_the_median() -> None:
    ms = [{"seed": s, "rms_mm": r, "status": "completed", "faulty": 1, "detect": True,
           "det_motor": m, "wrong": m != 1, "det_ms": d, "chat_err_pct": 5.0}
          for s, r, m, d in [(3, 0.1, 1, 40.0), (0, 0.3, 1, 60.0), (1, 0.2, 2, 10.0)]]
    cell = rr._over_seeds("the whole robot: RMS", ms)
    assert "seeds 0-3" in cell and "RMS 0.300 / 0.200 mm" in cell
    assert ("the faulty motor first in 2, wrong first in 1, none in 0 of 3, +60 / +50 ms"
            in cell and "3 of 3 completed" in cell)


def test_a_wrong_first_isolation_is_told_apart_from_none() -> None:
    """Issue 24: "the faulty motor first in N of 10" hid what the other runs did. Hand-made
    runs of motor 3 off: right (twice), the wrong motor first (motor 2; and motor 3 flagged
    wrong: isolated before its fault), none; the times are those of the right ones only."""
    def m(seed: int, motor: int | None, ms: float, wrong: bool) -> dict:
        return {"seed": seed, "rms_mm": 0.1, "status": "completed", "faulty": 3,
                "detect": True, "det_motor": motor, "det_ms": ms, "wrong": wrong}

    ms = [m(0, 3, 72.0, False), m(1, 2, 10.0, True), m(2, None, float("nan"), False),
          m(3, 3, 90.0, False), m(4, 3, 5.0, True)]
    cell = rr._over_seeds("every motor, every path (--governor): motor 3", ms)
    assert "the faulty motor first in 2, wrong first in 2, none in 1 of 5, +90 / +81 ms" in cell
    assert rr._first_isolations(ms[2:3], "motor 3") == (
        "motor 3 first in 0, wrong first in 0, none in 1 of 1")  # no time without a right one
    assert rr._first_isolations(ms[1:2], "x") == "x first in 0, wrong first in 1, none in 0 of 1"
    ms[0]["false_alarms"], ms[3]["false_alarms"] = 188, 0  # an isolation before the fault
    assert rr._first_isolations(ms, "m").endswith("+90 / +81 ms (false alarms in 1)")
    one = {"status": "completed", "rms_mm": 0.1411, "det_motor": 1, "det_ms": 41.0,
           "wrong": False, "lag_s": 0.0}
    label = "every motor, every path (--governor): motor 1 off at 5 s on lissajous"
    assert rr._cell(label, [{**one, "false_alarms": 188}]) == (
        "0.141 mm; motor 1 at +41 ms; 188 false alarms; completed")
    assert rr._cell(label, [{**one, "false_alarms": 0}]) == "0.141 mm; motor 1 at +41 ms; completed"


def test_write_page_replaces_its_block_only(tmp_path: Path) -> None:
    page = tmp_path / "p.md"
    page.write_text(f"head\n{rr.START}\nold\n{rr.END}\ntail\n")
    rr.write_page(page, "| a |\n|---|\n| 1 |\n")
    text = page.read_text()
    assert text.startswith("head\n") and text.endswith("tail\n") and "old" not in text
    assert "| 1 |" in text and text.count(rr.START) == 1
    (tmp_path / "q.md").write_text("no markers\n")
    with pytest.raises(ValueError, match="no"):
        rr.write_page(tmp_path / "q.md", "x")


def test_a_wrong_isolation_is_flagged_in_its_cell() -> None:
    m = {"status": "completed", "rms_mm": 0.1441, "det_motor": 2, "det_ms": 130.0,
         "wrong": True, "correct_ms": 149.0}
    label = "  the same on lissajous"
    assert rr._cell(label, [m]) == ("0.144 mm; motor 2 at +130 ms (WRONG; the faulty motor "
                                    "at +149 ms); completed")
    assert rr._cell(label, [{**m, "correct_ms": float("nan")}]) == (
        "0.144 mm; motor 2 at +130 ms (WRONG; the faulty motor never isolated); completed")
    assert rr._cell(label, [{**m, "wrong": False, "det_motor": 1}]) == (
        "0.144 mm; motor 1 at +130 ms; completed")


def test_the_whole_robot_over_seeds_in_its_cell() -> None:
    full = rr.rows()
    seeded = next(r for r in full if r.label.startswith("the whole robot over"))
    assert [kw["seed"] for kw in seeded.runs] == list(range(10))
    assert all(kw == {**rr.WHOLE, "seed": kw["seed"]} for kw in seeded.runs)
    ms = [{"rms_mm": v, "det_motor": 1, "det_ms": d, "wrong": False, "status": "completed"}
          for v, d in ((0.11, 44.0), (0.13, 48.0), (0.12, 46.0))]
    ms.append({"rms_mm": 0.2, "det_motor": 2, "det_ms": 30.0, "wrong": True,
               "status": "completed"})
    assert rr._cell(seeded.label, ms) == (
        "0.200 / 0.125 mm; motor 1 first in 3, wrong first in 1, none in 0 of 4, +48 / +46 ms; "
        "4 of 4 completed")


def test_the_governed_path_in_its_cell() -> None:
    m = {"status": "completed", "rms_mm": 0.4374, "max_mm": 0.7629, "lag_s": 5.916,
         "chat_err_pct": 90.05, "chat_peak": 8.744, "det_motor": 2, "det_ms": 29.0}
    assert rr._cell("  the same, the path slowed while clipped (--governor)", [m]) == (
        "max 0.76 mm, RMS 0.44 mm; 5.9 s behind the given timing; |Chat - C| 90% of |C|, "
        "largest |Chat|_F 8.7; completed")


def test_the_infeasible_path_and_the_noise_seeds_in_their_cells() -> None:
    m = {"status": "completed", "rms_mm": 27.48, "infeasible_from": 5.0, "over_after_pct": 64.7,
         "chat_err_pct": 77.66, "chat_peak": 20.48, "det_motor": 2, "det_ms": 27.0}
    assert rr._cell("C2, motor 2 off at 5 s (issue 24)", [m]) == (
        "infeasible from 5.0 s (65% of the samples clipped after the fault); |Chat - C| 78% of "
        "|C|, largest |Chat|_F 20.5; 27.5 mm; completed")
    assert rr._cell("  the same, adapting through", [{**m, "infeasible_from": float("nan")}]
                    ).startswith("feasible; |Chat - C| 78%")
    runs = [{"final_mm": v, "settle_s": s, "det_motor": None}
            for v, s in ((0.004, 13.7), (0.0126, 13.8), (0.008, 13.6))]
    assert rr._cell("noise 1e-5,1e-3 + kalman", runs) == "0.0126 / 0.0080 mm; 13.80 s"


def test_the_chat_rows_cells() -> None:
    m = {"status": "completed", "rms_mm": 0.04631, "chat_err_pct": 44.21, "w_end": 2.93e-4,
         "det_motor": 1, "det_ms": 46.0, "wrong": False, "correct_ms": 46.0}
    assert rr._cell("  Chat, encoder + kalman, --composite 0.03", [m]) == (
        "44.2% of |C|; 0.0463 mm; W 0.000293; completed")
    assert rr._cell("  Chat, the whole robot, --composite; detection", [{**m, "kappa": 0.0113}]
                    ) == ("kappa 0.0113: 44.2% of |C|; 0.0463 mm; motor 1 at +46 ms; W 0.000293; "
                          "completed")
