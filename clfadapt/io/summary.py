"""Text for people: the one-screen summary of a run, number formatting, markdown tables."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from clfadapt.io.fault_summary import fault_rows
from clfadapt.io.result import SimulationResult

__all__ = ["fmt", "markdown_table", "summary"]


def fmt(v: Any, nd: int = 3, nan: str = "never") -> str:
    """A number for a table: ``-`` for None, ``nan`` (default "never": a time not reached)
    for NaN, ``inf``, scientific outside [1e-3, 1e4), else ``nd`` decimals. Strings pass."""
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    v = float(v)
    if not math.isfinite(v):
        return nan if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if v != 0 and (abs(v) >= 1e4 or abs(v) < 1e-3):
        return f"{v:.2e}"
    return f"{v:.{nd}f}"


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A markdown table; cells that are not strings go through :func:`fmt`."""
    def cell(v: Any) -> str:
        return v if isinstance(v, str) else fmt(v)

    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def _tracking(res: SimulationResult) -> bool:
    """Whether the run tracks a reference x_d(t) (then no settling row: its error starts at
    --x0, often 0, and 2% of it says nothing; the RMS and max rows say how well it tracks)."""
    return bool(res.meta.get("reference"))


def _realism_rows(res: SimulationResult) -> list[tuple[str, str]]:
    """Settling on the position, torque chatter, Chat's size (over every sample:
    :mod:`clfadapt.io.metrics`), and the sensing and model settings when a run has them."""
    from clfadapt.io.metrics import figures_of

    f = figures_of(res)
    ts = f.settle_x1_s
    rows = [] if _tracking(res) else [
        ("2% settling |X1|", "not reached" if np.isnan(ts) else f"{ts:.3f} s")]
    rows.append(("torque TV", f"{f.torque_tv:.4g} per s (total variation of tau)"))
    meta = res.meta
    for key, label in (("sensor", "sensor"), ("estimator", "estimator"),
                       ("quantization", "quantization"),
                       ("adapt_guard", "adapt guard"), ("adaptation", "adaptation"),
                       ("payload", "payload"), ("model_error", "model error")):
        if meta.get(key) not in (None, "none"):
            v = meta[key]
            rows.append((label, f"{v:g}% (masses, inertias)" if key == "model_error" else str(v)))
    if meta.get("boundary_layer") is not None:
        rows.append(("boundary layer", f"{meta['boundary_layer']:g} m on s = X1 + 3 X2"))
    if (meta.get("sensor") or meta.get("adapt_guard") not in (None, "none")
            or "faults" in meta):  # one row, also for the runs with fault rows
        rows.append(("largest |Chat|_F", f"{f.max_chat_fro:.4g}"))
    return rows


def _torque_rows(res: SimulationResult) -> list[tuple[str, str]]:
    """The size of the command: its largest Euclidean norm over the run, and the largest
    single motor torque (what a per-motor limit or bound is held against)."""
    from clfadapt.io.metrics import figures_of

    m = res.metrics()
    return [("peak |tau| (2-norm)", f"{m.peak_tau:.4f} (Euclidean norm over the motors)"),
            ("largest motor |tau_j|", f"{figures_of(res).peak_tau_motor:.4f}")]


def summary(res: SimulationResult, extra: Sequence[tuple[str, str]] = ()) -> str:
    """The one-screen table: one row per quantity; the law's torque bound only when it has
    one; no settling rows on a tracking run (:func:`_tracking`). ``extra`` rows (where the
    run was written) go last, aligned with the rest."""
    m = res.metrics()
    empty = res.t.size == 0  # stopped before its first sample
    meta = res.meta
    bound = meta.get("torque_bound")
    settle = "not reached" if np.isnan(m.settle_2pct_s) else f"{m.settle_2pct_s:.3f} s"
    if empty:
        settle = "- (no sample)"
    rise = f"{m.max_w_rise:.3e}" + (" (W fell on every step)" if m.max_w_rise < 0 else "")
    rows = [
        ("case / plant", f"{meta.get('case')} / {meta.get('plant')}"),
        ("law / robust", f"{meta.get('law')} / {meta.get('robust')}" if not meta.get("peer")
         else f"peer {meta['peer']}"),
        ("delta", str(meta.get("delta"))),
        ("dt / duration", f"{meta['dt']:g} s / {meta['duration']:g} s"),
        ("gamma", f"{meta.get('gamma'):g}"),
        # the law's own bound, only when it has one (a plant's limit: the "torque limit" row)
        *([] if bound is None else [("law torque bound", f"{np.max(bound):g} (saturated "
                                     f"{100 * m.saturated_fraction:.1f}% of samples)")]),
        ("status", res.status + (f": {res.message}" if res.message else "")),
        *([] if _tracking(res) else [("2% settling time", settle)]),
        *_realism_rows(res),
        ("final |x|", f"{m.final_norm:.3e}"),
        ("IAE of |x|", f"{m.iae:.4f}"),
        ("integral |tau|^2", f"{m.effort:.4f}"),
        *_torque_rows(res),
        ("largest rise of W", rise),
        ("Chat at end", "-") if empty else
        (f"Chat at {res.t[-1]:g} s", np.array2string(res.c_hat[-1], precision=3)
         .replace("\n", "")),
        ("true C", np.array2string(res.c_true, precision=3).replace("\n", "")),
        ("V, W at end", "-" if empty else f"{res.V[-1]:.3e}, {res.W[-1]:.4f}"),
    ]
    if meta.get("loop"):  # the compiled step, or why the Python loop ran instead
        rows.append(("loop", str(meta["loop"])))
    rows += fault_rows(res)  # faults, fault modes, torque limit: nothing for other runs
    from clfadapt.io.tracking_metrics import summary_rows

    rows += summary_rows(res)  # tracking runs only
    rows += list(extra)
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)
