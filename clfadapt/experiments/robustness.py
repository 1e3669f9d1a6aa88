"""The robustness table of docs/robustness.md: the manipulator, C1, one row per situation,
with and without each remedy. ``scripts/robustness.py`` is the command line over this module.

Situations (:func:`situations`), from the default start (home + (5, -2) cm), dt = 1 ms:

- ideal: the paper's world (the reference row);
- each motor off at 2 s on each motor x fault mode (none / known / detect);
- noise std 1e-5 m, 1e-3 m/s (seed 1) with each adapt guard (none, projection, sigma,
  deadzone), over ``NOISE_FACTOR`` x the duration (the noise slows the convergence);
- a 0.5 kg payload picked up at 5 s; a 20% model error (seed 0);
- a torque limit of 0.2 N m with prop1 (the motors clamp it) and with prop1-bounded.

Columns (:func:`robustness_table`), all from the library's helpers: the 2% settling time of
|X1| (:func:`clfadapt.io.smoothness.settle_position_2pct`), |X1| at the end
(:func:`clfadapt.io.fault_summary.fault_figures`), the peak Euclidean |tau|
(``SimulationResult.metrics().peak_tau``), the largest |Chat|_F
(:func:`clfadapt.io.smoothness.largest_chat_norm`), the detection time (fault mode detect).
"""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

__all__ = ["END", "NOISE", "NOISE_FACTOR", "START", "Situation", "markdown", "robustness_table",
           "run_situation", "situations", "update_readme"]

NOISE = (1e-5, 1e-3)  # (P [m], V [m/s]) std
NOISE_SEED = 1
NOISE_FACTOR = 2.0  # noise rows run this many times the duration (30 s -> 60 s)
PAYLOAD = (0.5, 5.0)  # (kg, s)
MODEL_ERROR = 20.0  # [%]
TORQUE_LIMIT = 0.2  # [N m]
FAULT_T = 2.0  # [s]
GUARDS = ("none", "projection", "sigma", "deadzone")
START, END = "<!-- robustness:start -->", "<!-- robustness:end -->"

Situation = tuple[str, str, dict[str, Any], float]  # (situation, remedy, Scenario kwargs, T factor)


def situations() -> list[Situation]:
    """Every row: (situation, remedy, the Scenario's keyword arguments, duration factor)."""
    rows: list[Situation] = [("ideal", "-", {}, 1.0)]
    for motor in (1, 2, 3):
        for mode in ("none", "known", "detect"):
            rows.append((f"motor {motor} off at {FAULT_T:g} s", f"fault mode {mode}",
                         {"faults": (f"motor{motor}:off@{FAULT_T:g}",), "fault_mode": mode}, 1.0))
    for guard in GUARDS:
        rows.append((f"noise {NOISE[0]:g} m, {NOISE[1]:g} m/s", f"guard {guard}",
                     {"noise": NOISE, "seed": NOISE_SEED, "adapt_guard": guard}, NOISE_FACTOR))
    rows.append((f"payload {PAYLOAD[0]:g} kg at {PAYLOAD[1]:g} s", "-", {"payload": PAYLOAD}, 1.0))
    rows.append((f"model error {MODEL_ERROR:g}%", "-", {"model_error": MODEL_ERROR, "seed": 0},
                 1.0))
    for law in ("prop1", "prop1-bounded"):
        rows.append((f"torque limit {TORQUE_LIMIT:g} N m", f"law {law}",
                     {"torque_limit": TORQUE_LIMIT, "law": law}, 1.0))
    return rows


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def run_situation(args: tuple[Situation, float]) -> dict[str, Any]:
    """The row of one situation over ``duration`` x its factor [s] (a pool task)."""
    from clfadapt.io.fault_summary import fault_figures
    from clfadapt.io.smoothness import largest_chat_norm, settle_position_2pct
    from clfadapt.run.scenarios import Scenario, run

    (name, remedy, kw, factor), duration = args
    T = duration * factor
    res = run(Scenario(case="C1", plant="manipulator", duration=T, **kw))
    f = fault_figures(res)
    detect = kw.get("fault_mode") == "detect"
    return {
        "situation": name, "remedy": remedy, "duration_s": T, "status": res.status,
        "settle_x1_2pct_s": _num(settle_position_2pct(res)),
        "x1_end_mm": _num(1e3 * f.x1_final),
        "peak_tau": _num(res.metrics().peak_tau),
        "max_chat_fro": _num(largest_chat_norm(res)),
        "detection_s": _num(f.detection_time) if detect else None,
        "detected_motor": f.detected_motor if detect else None,
        "false_alarms": f.false_alarms if detect else None,
    }


def robustness_table(duration: float = 30.0, workers: int = 1) -> list[dict[str, Any]]:
    """The rows of :func:`situations`, in order, in a process pool of ``workers``."""
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number, got {duration}")
    tasks = [(s, duration) for s in situations()]
    if workers <= 1:
        return [run_situation(t) for t in tasks]
    with ProcessPoolExecutor(min(workers, len(tasks))) as ex:
        return list(ex.map(run_situation, tasks))


def _detection(r: dict[str, Any]) -> str:
    if not r["remedy"].endswith("detect"):
        return "-"
    if r["detected_motor"] is None:
        return "not detected"
    alarms = f", {r['false_alarms']} false alarms" if r["false_alarms"] else ""
    return f"{r['detection_s']:.3f} s (motor {r['detected_motor']}{alarms})"


def markdown(rows: list[dict[str, Any]]) -> list[str]:
    """The table as markdown lines (norms as ‖.‖, so that they do not split cells)."""
    from clfadapt.io.summary import markdown_table

    def g(v: float | None, spec: str, unit: str = "") -> str:
        return "never" if v is None else f"{format(v, spec)}{unit}"

    text = markdown_table(
        ["situation", "remedy", "T", "2% time of ‖X1‖", "‖X1‖ at end", "peak ‖tau‖",
         "largest ‖Chat‖_F", "detection"],
        [(r["situation"], r["remedy"], f"{r['duration_s']:g} s",
          g(r["settle_x1_2pct_s"], ".2f", " s") if r["status"] == "completed" else r["status"],
          g(r["x1_end_mm"], ".3g", " mm"), g(r["peak_tau"], ".3f", " N m"),
          g(r["max_chat_fro"], ".3g"), _detection(r)) for r in rows])
    return text.splitlines()


def update_readme(path: Path, table: list[str], command: str) -> bool:
    """Replace the text between the robustness markers of ``path`` with the table; False (file
    untouched) if it has no markers."""
    text = path.read_text()
    if START not in text or END not in text:
        return False
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    body = ["", f"Generated by `{command}`.", "", *table, ""]
    from clfadapt.io.outputs import write_text

    write_text(path, head + START + "\n".join(body) + END + tail)  # atomically
    return True
