"""How well a run tracked its reference: RMS and max of |X1| over its RMS window (default the
second half of the run), and how far the estimate ended from the true C."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from clfadapt.io.metrics import figures_of
from clfadapt.io.result import SimulationResult

__all__ = ["TrackingMetrics", "summary_rows", "tracking_metrics"]


class TrackingMetrics(NamedTuple):
    """Tracking figures of one run (X1 = x - x_d, the logged position error)."""

    rms_x1: float  # RMS of |X1| over t >= t_end / 2 [m, or paper units]
    max_x1: float  # max of |X1| over t >= t_end / 2
    c_err: float  # ||Chat(t_end) - C||_F [N s/m]
    c_err_rel: float  # ||Chat(t_end) - C||_F / ||C||_F [-]


def tracking_metrics(res: SimulationResult, since: float | None = None) -> TrackingMetrics:
    """The figures of ``res`` over t >= ``since`` [s]; by default over the run's RMS window
    (``--rms-window``, else the second half of its duration), from every sample
    (:func:`clfadapt.io.metrics.figures_of`). An explicit ``since`` reads the kept arrays."""
    if res.t.size == 0:
        nan = float("nan")
        return TrackingMetrics(nan, nan, nan, nan)
    c_err = float(np.linalg.norm(res.c_hat[-1] - res.c_true))
    c_norm = float(np.linalg.norm(res.c_true))
    c_rel = c_err / c_norm if c_norm > 0 else float("nan")
    if since is None:
        f = figures_of(res)
        return TrackingMetrics(f.rms_x1, f.max_x1, c_err, c_rel)
    e = np.linalg.norm(res.x[res.t >= float(since), :2], axis=1)
    return TrackingMetrics(
        rms_x1=float(np.sqrt(np.mean(e * e))) if e.size else float("nan"),
        max_x1=float(np.max(e)) if e.size else float("nan"), c_err=c_err, c_err_rel=c_rel)


def summary_rows(res: SimulationResult) -> list[tuple[str, str]]:
    """The summary's tracking rows; none for a run without a reference (regulation)."""
    spec = res.meta.get("reference")
    if not spec:
        if res.meta.get("rms_window") is None:
            return []
        f = figures_of(res)  # regulation with an explicit window
        t0, t1 = f.window
        return [("RMS |X1| window", f"{f.rms_x1:.3e} ({t0:g} s <= t <= {t1:g} s)"),
                ("max |X1| window", f"{f.max_x1:.3e}")]
    m = tracking_metrics(res)
    t0, t1 = figures_of(res).window
    half = res.meta.get("rms_window") is None  # the default window: the second half
    where = f"t >= {t0:g} s" if half else f"{t0:g} s <= t <= {t1:g} s"
    name = "2nd half" if half else "window"
    return [
        ("reference", str(spec)),
        (f"RMS |X1| {name}", f"{m.rms_x1:.3e} ({where})"),
        (f"max |X1| {name}", f"{m.max_x1:.3e}"),
        ("|Chat - C| at end", f"{m.c_err:.3e} ({100 * m.c_err_rel:.2f}% of |C|, Frobenius)"),
    ]
