"""The real robot, all at once: the measurements of the real-robot issue's target table, on the
manipulator at dt = 1 ms, each row a set of runs of the one law (``scripts/real_robot.py``
prints the table; ``--quick`` shortens every run for a smoke test).

Rows (:func:`rows`): tracking with a motor that dies and is detected; the whole robot (the
same plus encoders, the Kalman filter, model error, a payload, a torque limit and the
projection guard) with the peers beside it (computed torque with the true C, PD+ and
Slotine-Li, the same sensors and filter, not told of the fault); noise and encoders with the
filter; each motor off at 5 s; a stuck motor while tracking; healthy runs over 20 seeds;
what Chat learns on the circle through the estimator, with the gradient and the composite
adaptation (``--composite``, :mod:`clfadapt.taskspace.law`).
Each figure comes from the run's own figures over every sample
(:mod:`clfadapt.io.metrics`, :mod:`clfadapt.io.fault_summary`).
"""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from typing import Any, NamedTuple

import numpy as np

__all__ = ["BASE_TRACK", "CHAT_CIRCLE", "CHAT_KAPPAS", "END", "INFEASIBLE", "PROBE_REST",
           "PROBE_STUCK", "PROBE_WHOLE", "START", "STRAIGHT", "TOLD_C_BOUND", "WHOLE", "Row",
           "measure", "probe_rows", "rows", "table", "write_page"]

START, END = "<!-- real-robot:start -->", "<!-- real-robot:end -->"

BASE_TRACK: dict[str, Any] = {"reference": "circle:0.03,0.5", "x0": (0.0, 0.0, 0.0, 0.0),
                              "faults": ("motor1:off@5",), "fault_mode": "detect",
                              "duration": 20.0, "rms_window": (6.0, 20.0)}
WHOLE: dict[str, Any] = {**BASE_TRACK, "encoder": 65536, "estimator": "kalman",
                         "model_error": 20.0, "seed": 3, "payload": (0.5, 3.0),
                         "torque_limit": 0.5, "adapt_guard": "projection"}
INFEASIBLE: dict[str, Any] = {**WHOLE, "case": "C2", "faults": ("motor2:off@5",)}
"""Issue 24's path the torque cannot follow: the whole robot with C2, motor 2 off at 5 s."""
EVERY_PATH: tuple[str, ...] = ("circle:0.03,0.5", "lissajous:0.02,0.02,0.5,1",
                               "minjerk:0.03,0.02,8")
"""Issue 24's "every motor, every path": the circle, the Lissajous figure and a minimum-jerk
move of 8 s (the fault at 5 s comes while it moves)."""
STRAIGHT: str = EVERY_PATH[2]
"""The minimum-jerk move: a straight line, along which the detector's identification of C
never sees C's component across it (``taskspace/fault_detect.py``, "What holds a loss
back"): its every-path rows are measured told the robot's |C|_F bound as well."""
CHAT_CIRCLE: dict[str, Any] = {"reference": "circle:0.03,0.5", "x0": (0.0, 0.0, 0.0, 0.0),
                               "duration": 20.0, "rms_window": (10.0, 20.0)}
"""Issue 24's "Chat learns nothing once the estimator is on": C1 on the 3 cm circle (it excites
every direction of C), 20 s, healthy; the RMS over the second half."""
CHAT_KAPPAS = (0.003, 0.03)
"""The composite adaptation's kappa beside the default (the rate rule, :data:`~clfadapt.
taskspace.law.COMPOSITE_RATE`: kappa 0.0113 on this circle) in the table: about a third of it
and three times it."""
PROBE_WHOLE: tuple[float, float] = (0.4, 10.0)
"""[N m, Hz] the detector's probe on the whole robot (``--detect-probe 0.4``,
:mod:`clfadapt.taskspace.preload`): the loss a |n_i| |J_i| clears the 0.55-0.65 N thresholds
of the other rows while tracking, under the 0.5 N m limit (the probe takes only the headroom)."""
PROBE_REST: tuple[float, float] = (0.5, 10.0)
"""The probe through encoders in regulation (no torque limit): at rest the friction's vertex
sets thresholds of 0.6-1.0 N."""
PROBE_STUCK: tuple[float, float] = (0.2, 10.0)
"""The probe for a stuck motor through encoders: a stuck motor holds the probe's level of the
fault's sample too, so the smaller amplitude that finds it costs less after it."""
PEERS = ("computed-torque", "pd", "slotine-li")
TOLD_C_BOUND: float = 10.0
"""[N s/m] the |C|_F bound of the extra whole-robot row: C1's 5.5 with a margin of 1.8 (the
default 50 holds any C the sweeps draw)."""


class Row(NamedTuple):
    """One row of the table: its label, the issue's target, and the runs to make."""

    label: str
    target: str
    runs: list[dict[str, Any]]  # Scenario keyword arguments (+ "peer")
    seeded: bool = False  # runs[0] is the row's own run, the rest the same over other seeds


SEEDS = range(10)
"""The seeds every row with a random input is measured over (issue 24: "seeds, not a seed")."""


def random_input(kw: dict[str, Any]) -> bool:
    """Whether a run's outcome depends on its seed: measurement noise or a drawn model error.
    Exact sensing, encoders (a deterministic quantization), payloads, faults and references
    are not random: every seed gives the same run (``tests/test_real_robot.py`` checks one)."""
    return kw.get("noise") is not None or float(kw.get("model_error", 0.0)) > 0.0


def seeded(r: Row, seeds: Any = SEEDS) -> Row:
    """A one-run row with a random input, measured over ``seeds`` too (its own seed first,
    kept: the row's figures stay the ones of its own run); any other row as it is."""
    if len(r.runs) != 1 or not random_input(r.runs[0]):
        return r
    kw = r.runs[0]
    own = kw.get("seed", 0)
    return Row(r.label, r.target, [kw] + [{**kw, "seed": s} for s in seeds if s != own], True)


def rows(quick: bool = False) -> list[Row]:
    """The table's rows; ``quick`` divides every duration (and the seeds) for a smoke test."""
    f = 0.1 if quick else 1.0

    def d(kw: dict[str, Any], T: float | None = None) -> dict[str, Any]:
        T = kw.get("duration", 20.0) if T is None else T
        out = {**kw, "duration": round(T * f, 3)}
        if "rms_window" in kw:
            out["rms_window"] = (kw["rms_window"][0] * f, kw["rms_window"][1] * f)
        if "faults" in kw and quick:
            out["faults"] = tuple(s.replace("@5", f"@{5 * f:g}") for s in kw["faults"])
        if "payload" in kw and quick:
            out["payload"] = (kw["payload"][0], kw["payload"][1] * f)
        return out

    seeds = range(2 if quick else 20)
    noise_seeds = range(2 if quick else 10)
    return [seeded(r, range(2) if quick else SEEDS) for r in [
        Row("tracking, motor 1 off at 5 s, detect: RMS |X1| 6-20 s", "<= 0.3 mm",
            [d(BASE_TRACK)]),
        Row("the whole robot: RMS |X1| 6-20 s; detection", "<= 0.3 mm; motor 1 within 50 ms",
            [d(WHOLE)]),
        *[Row(f"  peer {p}, same sensors and filter, not told", "-",
              [d({**WHOLE, "fault_mode": "none", "adapt_guard": "none", "peer": p})])
          for p in PEERS],
        Row("  the same, the detector's ball alone (--detect-identify off)", "-",
            [d({**WHOLE, "detect_identify": False})]),
        Row(f"  the same, the ball alone, told |C|_F <= {TOLD_C_BOUND:g} N s/m (--chat-bound; "
            "|C1|_F = 5.5)", "-",
            [d({**WHOLE, "detect_identify": False, "chat_bound": TOLD_C_BOUND})]),
        Row("  the same on lissajous:0.02,0.02,0.5,1 (issue 24: a wrong isolation taken back)",
            "the faulty motor isolated in the end",
            [d({**WHOLE, "reference": "lissajous:0.02,0.02,0.5,1"})]),
        Row("  the same, the detector told of a rated payload of 1 kg (--detect-payload 1)",
            "the right motor first, no false alarm",
            [d({**WHOLE, "reference": "lissajous:0.02,0.02,0.5,1", "detect_payload": 1.0})]),
        Row("C2, motor 2 off at 5 s (issue 24: a path the 0.5 N m cannot follow): "
            "feasibility; |Chat - C| at 20 s; RMS |X1| 6-20 s",
            "said in the summary; Chat away from the guard's bound (50)",
            [d(INFEASIBLE)]),
        Row("  the same, adapting through the clipped torque (--anti-windup off)", "-",
            [d({**INFEASIBLE, "anti_windup": False})]),
        Row("  the same, the path slowed while clipped (--governor): max |X1| 6-20 s from the "
            "path it is given; lag at 20 s",
            "<= 2 mm; Chat within 20% of |C|_F",
            [d({**INFEASIBLE, "governor": True})]),
        Row("  the same, the path slowed, and Chat through the estimator too (--governor "
            "--composite)", "<= 2 mm; Chat within 20% of |C|_F",
            [d({**INFEASIBLE, "governor": True, "composite": "auto"})]),
        *[Row(f"every motor, every path (--governor): motor {k} off at 5 s on {path}",
              "the right motor within 100 ms, no wrong isolation; <= 0.5 mm RMS 6-20 s",
              [d({**WHOLE, "reference": path, "faults": (f"motor{k}:off@5",),
                  "governor": True})])
          for path in EVERY_PATH for k in (1, 2, 3)],
        *[Row(f"  the same, the detector told of a 1 kg rated payload (--detect-payload 1): "
              f"motor {k} on {path}",
              "the right motor within 100 ms, no wrong isolation; <= 0.5 mm RMS 6-20 s",
              [d({**WHOLE, "reference": path, "faults": (f"motor{k}:off@5",),
                  "governor": True, "detect_payload": 1.0})])
          for path in EVERY_PATH for k in (1, 2, 3)],
        *[Row(f"  the same, and told |C|_F <= {TOLD_C_BOUND:g} N s/m (--chat-bound "
              f"{TOLD_C_BOUND:g}: the straight path never excites C across it): motor {k} on "
              f"{STRAIGHT}",
              "the right motor within 100 ms, no wrong isolation; <= 0.5 mm RMS 6-20 s",
              [d({**WHOLE, "reference": STRAIGHT, "faults": (f"motor{k}:off@5",),
                  "governor": True, "detect_payload": 1.0, "chat_bound": TOLD_C_BOUND})])
          for k in (1, 2, 3)],
        Row("Chat on circle:0.03,0.5, C1, 20 s (issue 24): |Chat - C| at 20 s; RMS |X1| "
            "10-20 s; W at 20 s; exact sensing, gradient law", "-", [d(CHAT_CIRCLE)]),
        Row("  Chat, encoder 65536 + kalman, gradient law", "-",
            [d({**CHAT_CIRCLE, **_ENC})]),
        Row("  Chat, encoder + kalman, --composite (the default rate, 1/s)",
            "|Chat - C| <= 20% of |C|; RMS no worse",
            [d({**CHAT_CIRCLE, **_ENC, "composite": "auto"})]),
        *[Row(f"  Chat, encoder + kalman, --composite {k:g}", "-",
              [d({**CHAT_CIRCLE, **_ENC, "composite": k})]) for k in CHAT_KAPPAS],
        Row("  Chat, the whole robot (RMS 6-20 s), gradient law; detection", "-", [d(WHOLE)]),
        Row("  Chat, the whole robot, --composite; detection",
            "|Chat - C| <= 20% of |C|; <= 0.3 mm; motor 1 within 100 ms",
            [d({**WHOLE, "composite": "auto"})]),
        Row("  Chat, the same without the payload (the circle cannot tell 0.5 kg from a skew "
            "C of 1.57 N s/m)", "-",
            [d({k: v for k, v in {**WHOLE, "composite": "auto"}.items()
                if k != "payload"})]),
        Row("  Chat, the whole robot on lissajous:0.02,0.02,0.5,1, --composite", "-",
            [d({**WHOLE, "reference": "lissajous:0.02,0.02,0.5,1", "composite": "auto"})]),
        Row(f"the whole robot over model-error seeds 0-{len(noise_seeds) - 1}: RMS |X1| 6-20 s; "
            "detection (worst / median)", "<= 0.3 mm; motor 1 within 50 ms, for the worst",
            [d({**WHOLE, "seed": s}) for s in noise_seeds]),
        Row("healthy whole robot (no fault), C identified, model-error seeds",
            "no false alarm",
            [d({**WHOLE, "faults": (), "seed": s}) for s in range(2 if quick else 10)]),
        Row(f"noise 1e-5,1e-3 + kalman, 30 s, seeds 0-{len(noise_seeds) - 1}: |X1| at the end "
            "(worst / median); 2% settling (worst)", "<= 0.02 mm for the worst; <= 20 s",
            [d({"noise": (1e-5, 1e-3), "estimator": "kalman", "seed": s}, 30.0)
             for s in noise_seeds]),
        Row("encoder 65536 + kalman, 30 s: mean |X1| over the last 5 s; torque TV",
            "<= 0.02 mm; <= 200 N m/s, for the worst",
            [d({"encoder": 65536, "estimator": "kalman", "rms_window": (25.0, 30.0)}, 30.0)]
            + [d({"encoder": 65536, "estimator": "kalman", "rms_window": (25.0, 30.0),
                  "x0": _x0(s)}, 30.0) for s in noise_seeds]),
        *[Row(f"encoder + kalman, motor {k} off at 5 s, detect", "motor right, within 50 ms",
              [d({"encoder": 65536, "estimator": "kalman", "faults": (f"motor{k}:off@5",),
                  "fault_mode": "detect"}, 8.0)]) for k in (1, 2, 3)],
        Row("encoder + kalman, tracking, motor 1 stuck at 5 s, detect", "within 0.5 s",
            [d({"encoder": 65536, "estimator": "kalman", "reference": "circle:0.03,0.5",
                "x0": (0.0, 0.0, 0.0, 0.0), "faults": ("motor1:stuck@5",),
                "fault_mode": "detect"}, 8.0)]),
        *probe_rows(d, seeds, noise_seeds),
        Row(f"healthy, noise and encoder, kalman, detect, seeds 0-{len(seeds) - 1}, 30 s",
            "no false alarm",
            [d({"noise": (1e-5, 1e-3), "estimator": "kalman", "fault_mode": "detect",
                "seed": s}, 30.0) for s in seeds]
            + [d({"encoder": 65536, "estimator": "kalman", "fault_mode": "detect", "seed": s,
                  "x0": _x0(s)}, 30.0) for s in seeds]),
    ]]


_ENC: dict[str, Any] = {"encoder": 65536, "estimator": "kalman"}


def probe_rows(d: Any, seeds: Any, model_seeds: Any) -> list[Row]:
    """The rows of the detector's probe (``--detect-probe``, :mod:`clfadapt.taskspace.
    preload`): every motor on every path on the whole robot (governed; and with the 1 kg
    payload bound), through encoders at rest and for a stuck motor while tracking, and the
    healthy runs (no false alarm). ``d``, ``seeds`` and ``model_seeds``: :func:`rows`'
    duration rule, its sensor seeds and its model-error seeds."""
    a, f = PROBE_WHOLE
    spec = f"--detect-probe {a:g},{f:g}"
    every = {**WHOLE, "governor": True, "detect_probe": PROBE_WHOLE}
    return [
        *[Row(f"probed ({spec}, the path governed): motor {k} off at 5 s on {path}",
              "the right motor within 100 ms, no wrong isolation; <= 0.5 mm RMS 6-20 s",
              [d({**every, "reference": path, "faults": (f"motor{k}:off@5",)})])
          for path in EVERY_PATH for k in (1, 2, 3)],
        *[Row(f"probed, the detector told of a 1 kg rated payload (--detect-payload 1): "
              f"motor {k} on {path}",
              "the right motor within 100 ms, no wrong isolation; <= 0.5 mm RMS 6-20 s",
              [d({**every, "reference": path, "faults": (f"motor{k}:off@5",),
                  "detect_payload": 1.0})])
          for path in EVERY_PATH for k in (1, 2, 3)],
        *[Row(f"probed encoder + kalman (--detect-probe {PROBE_REST[0]:g},{PROBE_REST[1]:g}), "
              f"motor {k} off at 5 s, detect", "motor right, within 50 ms",
              [d({**_ENC, "faults": (f"motor{k}:off@5",), "fault_mode": "detect",
                  "detect_probe": PROBE_REST}, 8.0)]) for k in (1, 2, 3)],
        *[Row(f"probed encoder + kalman (--detect-probe {PROBE_STUCK[0]:g},"
              f"{PROBE_STUCK[1]:g}), tracking, motor {k} stuck at 5 s, detect", "within 0.5 s",
              [d({**_ENC, "reference": "circle:0.03,0.5", "x0": (0.0, 0.0, 0.0, 0.0),
                  "faults": (f"motor{k}:stuck@5",), "fault_mode": "detect",
                  "detect_probe": PROBE_STUCK}, 8.0)]) for k in (1, 2, 3)],
        Row(f"healthy, probed ({spec}): the whole robot on each path (governed, the 1 kg "
            "bound) and at rest, model-error seeds", "no false alarm",
            [d({**every, "reference": path, "faults": (), "detect_payload": 1.0, "seed": s})
             for path in EVERY_PATH for s in model_seeds]
            + [d({**{k: v for k, v in WHOLE.items() if k not in ("reference", "x0")},
                  "faults": (), "detect_probe": PROBE_WHOLE, "seed": s})
               for s in model_seeds]),
        Row(f"healthy, probed (--detect-probe {PROBE_REST[0]:g},{PROBE_REST[1]:g}), noise and "
            f"encoder, kalman, detect, seeds 0-{len(seeds) - 1}, 30 s", "no false alarm",
            [d({"noise": (1e-5, 1e-3), "estimator": "kalman", "fault_mode": "detect",
                "seed": s, "detect_probe": PROBE_REST}, 30.0) for s in seeds]
            + [d({**_ENC, "fault_mode": "detect", "seed": s, "x0": _x0(s),
                  "detect_probe": PROBE_REST}, 30.0) for s in seeds]),
    ]


def _x0(seed: int) -> tuple[float, float, float, float]:
    """A start for the encoder's seeds (the encoder itself has no randomness): up to 5 cm."""
    r = np.random.default_rng(seed).uniform(-0.05, 0.05, 2)
    return (float(r[0]), float(r[1]), 0.0, 0.0)


def measure(kw: dict[str, Any]) -> dict[str, float]:
    """One run's figures: rms / max / final / mean-window |X1| [mm], the 2% settling [s], TV,
    the detection (time after the fault [ms], motor; whether it was the wrong motor, and when
    the faulty one was isolated), the false alarms, |Chat - C| at the end [% of |C|], the
    largest |Chat|_F, and where the path became infeasible under the torque limit."""
    from clfadapt.io.fault_summary import fault_figures
    from clfadapt.io.metrics import figures_of
    from clfadapt.run.runner import make_peer_for
    from clfadapt.run.scenarios import Scenario, run

    kw = dict(kw)
    peer_name = kw.pop("peer", None)
    if "x0" in kw:
        kw["x0"] = np.asarray(kw["x0"], dtype=float)
    sc = Scenario(plant="manipulator", **kw)
    sc.validate()
    peer = None if peer_name is None else make_peer_for(peer_name, sc)
    res = run(sc, controller=peer) if peer is not None else run(sc)
    f = figures_of(res)
    ff = fault_figures(res)
    win = sc.rms_window or (0.5 * sc.duration, sc.duration)
    e = np.hypot(res.x[:, 0], res.x[:, 1])
    sel = (res.t >= win[0]) & (res.t <= win[1])
    ch = res.c_hat.reshape(-1, 4)
    spans = res.meta.get("infeasible") or []
    faults = list(kw.get("faults") or ())
    return {"status": res.status, "rms_mm": 1e3 * f.rms_x1, "max_mm": 1e3 * f.max_x1,
            "seed": sc.seed, "detect": sc.fault_mode == "detect",
            "faulty": int(faults[0].split(":")[0][5:]) if faults else None,
            "chat_err_pct": 100.0 * float(np.linalg.norm(ch[-1] - res.c_true.reshape(-1))
                                          / np.linalg.norm(res.c_true)),
            "chat_peak": float(np.max(np.linalg.norm(ch, axis=1))),
            "infeasible_from": spans[0][0] if spans else math.nan,
            "lag_s": res.meta.get("governor", {}).get("lag_end_s", math.nan),
            "over_after_pct": 100.0 * res.meta.get("over_after", (0.0, math.nan))[1],
            "mean_mm": 1e3 * float(np.mean(e[sel])) if sel.any() else math.nan,
            "w_end": float(res.W[-1]), "kappa": sc.composite_kappa(),
            "final_mm": 1e3 * f.x1_final, "settle_s": f.settle_x1_s, "tv": f.torque_tv,
            "det_ms": 1e3 * (ff.detection_time - ff.fault_time), "det_motor": ff.detected_motor,
            "false_alarms": ff.false_alarms, "wrong": ff.wrong_isolation,
            "correct_ms": 1e3 * (ff.correct_time - ff.fault_time)}


def _cell(label: str, ms: list[dict[str, Any]]) -> str:
    m = ms[0]
    det = ("not detected" if m["det_motor"] is None else
           f"motor {m['det_motor']} at +{m['det_ms']:.0f} ms")
    if m.get("wrong"):  # the first isolation named the wrong motor (fault_summary)
        det += (" (WRONG; the faulty motor never isolated)" if math.isnan(m["correct_ms"])
                else f" (WRONG; the faulty motor at +{m['correct_ms']:.0f} ms)")
    if label.startswith("the whole robot over"):
        rms = sorted(x["rms_mm"] for x in ms)
        det_s = _first_isolations([{**x, "faulty": 1} for x in ms], "motor 1")
        return (f"{rms[-1]:.3f} / {float(np.median(rms)):.3f} mm; {det_s}; "
                f"{sum(x['status'] == 'completed' for x in ms)} of {len(ms)} completed")
    if label.startswith(("every motor", "  the same, the detector told of a 1 kg",
                         "  the same, and told |C|_F", "probed (", "probed, ")):
        lag = "" if not m.get("lag_s", 0.0) > 1e-3 else f"; {m['lag_s']:.1f} s behind"
        fa = m.get("false_alarms", 0)  # declarations of a motor without a fault, or before it
        fa_s = "" if not fa else f"; {fa} false alarm{'s' if fa > 1 else ''}"
        return f"{m['rms_mm']:.3f} mm; {det}{lag}{fa_s}; {m['status']}"
    if label.startswith("  the same, the path slowed"):
        return (f"max {m['max_mm']:.2f} mm, RMS {m['rms_mm']:.2f} mm; {m['lag_s']:.1f} s "
                f"behind the given timing; |Chat - C| {m['chat_err_pct']:.0f}% of |C|, largest "
                f"|Chat|_F {m['chat_peak']:.1f}; {m['status']}")
    if label.startswith(("Chat on", "  Chat")):
        out = (f"{m['chat_err_pct']:.1f}% of |C|; {m['rms_mm']:.4f} mm; W {m['w_end']:.3g}; "
               f"{m['status']}")
        if m.get("kappa") is not None:
            out = f"kappa {m['kappa']:.3g}: " + out
        return out if "whole" not in label else out.replace("; W", f"; {det}; W")
    if label.startswith(("C2, motor 2", "  the same, adapting")):
        feas = ("feasible" if math.isnan(m["infeasible_from"]) else
                f"infeasible from {m['infeasible_from']:.1f} s ({m['over_after_pct']:.0f}% of "
                "the samples clipped after the fault)")
        return (f"{feas}; |Chat - C| {m['chat_err_pct']:.0f}% of |C|, largest |Chat|_F "
                f"{m['chat_peak']:.1f}; {m['rms_mm']:.1f} mm; {m['status']}")
    if label.startswith(("the whole", "tracking", "  the same")):
        return f"{m['rms_mm']:.3f} mm; {det}; {m['status']}"
    if label.startswith("  peer"):
        return f"{m['rms_mm']:.3f} mm; {m['status']}"
    if label.startswith("noise"):
        ends = sorted(x["final_mm"] for x in ms)
        return (f"{ends[-1]:.4f} / {float(np.median(ends)):.4f} mm; "
                f"{max(x['settle_s'] for x in ms):.2f} s")
    if label.startswith("encoder 65536"):  # home, then starts up to 5 cm away (_x0)
        out = f"{m['mean_mm']:.4f} mm; {m['tv']:.0f} N m/s"
        if len(ms) > 1:
            mm = sorted(x["mean_mm"] for x in ms)
            tv = sorted(x["tv"] for x in ms)
            out += (f" [home and {len(ms) - 1} starts within 5 cm, worst / median: "
                    f"{mm[-1]:.4f} / {float(np.median(mm)):.4f} mm; {tv[-1]:.0f} / "
                    f"{float(np.median(tv)):.0f} N m/s]")
        return out
    if label.startswith("healthy"):
        alarms = sum(x["false_alarms"] for x in ms)
        return f"{alarms} false alarms in {len(ms)} runs"
    return det


def _first_isolations(ms: list[dict[str, Any]], who: str) -> str:
    """How the runs' first isolations (at or after the fault) went: the faulty motor (N), a
    wrong one (W: a motor without a fault, or the wrong-isolation flag), none (Z), N + W + Z
    = the runs; then the worst / median detection time of the N right ones [ms], and how many
    runs had a false alarm (a declaration of a motor without a fault, or before its fault:
    e.g. an isolation before the fault, which the first isolation at or after it hides)."""
    right = [x for x in ms if x["det_motor"] == x["faulty"] and not x.get("wrong")]
    none = [x for x in ms if x["det_motor"] is None]
    dets = sorted(x["det_ms"] for x in right)
    alarmed = sum(1 for x in ms if x.get("false_alarms", 0))
    return (f"{who} first in {len(right)}, wrong first in {len(ms) - len(right) - len(none)}, "
            f"none in {len(none)} of {len(ms)}" + (
                f", +{dets[-1]:.0f} / +{float(np.median(dets)):.0f} ms" if dets else "")
            + (f" (false alarms in {alarmed})" if alarmed else ""))


def _over_seeds(label: str, ms: list[dict[str, Any]]) -> str:
    """A seeded row's figures over its seeds: worst / median of the RMS (the max for the
    governed rows, |Chat - C| for the Chat rows), the detection, and how many completed."""
    lo, hi = min(x["seed"] for x in ms), max(x["seed"] for x in ms)
    key, what, fmt = (("max_mm", "max", ".2f") if label.startswith("  the same, the path slowed")
                      else ("rms_mm", "RMS", ".3f"))
    vals = sorted(x[key] for x in ms)
    parts = [f"{what} {vals[-1]:{fmt}} / {float(np.median(vals)):{fmt}} mm"]
    if label.startswith(("Chat on", "  Chat")):
        ch = sorted(x["chat_err_pct"] for x in ms)
        parts.append(f"|Chat - C| {ch[-1]:.1f} / {float(np.median(ch)):.1f}%")
    if ms[0].get("faulty") is not None and ms[0].get("detect"):
        parts.append(_first_isolations(ms, "the faulty motor"))
    done = sum(x["status"] == "completed" for x in ms)
    return (f" [seeds {lo}-{hi}, worst / median: {'; '.join(parts)}; {done} of {len(ms)} "
            "completed]")


def table(quick: bool = False, workers: int = 2) -> str:
    """The markdown table: row, target, measured."""
    rs = rows(quick)
    jobs = [kw for r in rs for kw in r.runs]
    keys = [repr(sorted(kw.items())) for kw in jobs]  # a run two rows share is made once
    unique = {k: kw for k, kw in zip(keys, jobs, strict=True)}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        done = dict(zip(unique, pool.map(measure, unique.values()), strict=True))
    got = [done[k] for k in keys]
    lines = ["| scenario | target | measured |", "|---|---|---|"]
    i = 0
    for r in rs:
        ms = got[i:i + len(r.runs)]
        i += len(r.runs)
        cell = _cell(r.label, ms[:1] if r.seeded else ms)
        if r.seeded:
            cell += _over_seeds(r.label, ms)
        lines.append(f"| {r.label} | {r.target} | {cell} |")
    return "\n".join(lines)


def write_page(path: Any, text: str) -> None:
    """Put the table ``text`` between :data:`START` and :data:`END` of the page at ``path``
    (atomically); ValueError if the page has no such markers."""
    from pathlib import Path

    from clfadapt.io.outputs import write_text

    page = Path(path).read_text()
    if START not in page or END not in page:
        raise ValueError(f"{path} has no {START} ... {END} block")
    head, rest = page.split(START, 1)
    _, tail = rest.split(END, 1)
    body = "\n<!-- generated by `python scripts/real_robot.py --write`: do not edit -->\n"
    write_text(path, head + START + body + text.strip() + "\n" + END + tail)
