"""How well a run tracked its reference: RMS and max of |X1| over the second half of the run,
and how far the estimate ended from the true C."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from clfadapt.io.result import SimulationResult

__all__ = ["TrackingMetrics", "summary_rows", "tracking_metrics"]


class TrackingMetrics(NamedTuple):
    """Tracking figures of one run (X1 = x - x_d, the logged position error)."""

    rms_x1: float  # RMS of |X1| over t >= t_end / 2 [m, or paper units]
    max_x1: float  # max of |X1| over t >= t_end / 2
    c_err: float  # ||Chat(t_end) - C||_F [N s/m]
    c_err_rel: float  # ||Chat(t_end) - C||_F / ||C||_F [-]


def tracking_metrics(res: SimulationResult, since: float | None = None) -> TrackingMetrics:
    """The figures of ``res`` over t >= ``since`` [s] (default: the second half, t_end / 2)."""
    if res.t.size == 0:
        nan = float("nan")
        return TrackingMetrics(nan, nan, nan, nan)
    t0 = 0.5 * float(res.t[-1]) if since is None else float(since)
    e = np.linalg.norm(res.x[res.t >= t0, :2], axis=1)
    c_err = float(np.linalg.norm(res.c_hat[-1] - res.c_true))
    c_norm = float(np.linalg.norm(res.c_true))
    return TrackingMetrics(
        rms_x1=float(np.sqrt(np.mean(e * e))) if e.size else float("nan"),
        max_x1=float(np.max(e)) if e.size else float("nan"),
        c_err=c_err, c_err_rel=c_err / c_norm if c_norm > 0 else float("nan"))


def summary_rows(res: SimulationResult) -> list[tuple[str, str]]:
    """The summary's tracking rows; none for a run without a reference (regulation)."""
    spec = res.meta.get("reference")
    if not spec:
        return []
    m = tracking_metrics(res)
    half = 0.5 * float(res.t[-1]) if res.t.size else float("nan")
    return [
        ("reference", str(spec)),
        ("RMS |X1| 2nd half", f"{m.rms_x1:.3e} (t >= {half:g} s)"),
        ("max |X1| 2nd half", f"{m.max_x1:.3e}"),
        ("|Chat - C| at end", f"{m.c_err:.3e} ({100 * m.c_err_rel:.2f}% of |C|, Frobenius)"),
    ]
