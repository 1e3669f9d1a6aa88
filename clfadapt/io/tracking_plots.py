"""The tracking figure: the tracked path against the reference (dashed), |X1| and
||Chat - C||_F over time, for several runs of the same reference (e.g. Gamma = 1 and the
default). ``scripts/plot_tracking.py`` is the command line; matplotlib (``clfadapt[plot]``) is
imported only here, when drawing."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from clfadapt.io.result import SimulationResult

__all__ = ["plot_tracking"]


def plot_tracking(runs: Mapping[str, SimulationResult], out: Path, *, title: str,
                  scale: float = 1.0, unit: str = "", dpi: int = 150) -> None:
    """Write the three-panel figure to ``out`` (PNG).

    Args:
        runs: label -> a tracking run (``extras["x_ref"]`` (N, 4): x_d, xdot_d); the reference
            is drawn from the first.
        scale: lengths are multiplied by it (1e3 with unit "mm").
        unit: the label of the scaled lengths.

    Panels: (a) the path x = X1 + x_d in the plane, x against y, with the reference dashed;
    (b) |X1| against time (log scale); (c) ||Chat - C||_F against time (log scale).
    """
    import matplotlib.pyplot as plt

    u = f" [{unit}]" if unit else ""
    fig = plt.figure(figsize=(11.0, 4.6), constrained_layout=True)
    gs = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.25))
    ax_p = fig.add_subplot(gs[:, 0])
    ax_e = fig.add_subplot(gs[0, 1])
    ax_c = fig.add_subplot(gs[1, 1], sharex=ax_e)
    first = next(iter(runs.values()))
    xr = first.extras["x_ref"]
    ax_p.plot(scale * xr[:, 0], scale * xr[:, 1], "k--", lw=1.2, label="reference $x_d$",
              zorder=3)
    colors = ["tab:orange", "tab:blue", "tab:green", "tab:red"]
    for k, (label, res) in enumerate(runs.items()):
        c = colors[k % len(colors)]
        pos = res.x[:, :2] + res.extras["x_ref"][:, :2]
        ax_p.plot(scale * pos[:, 0], scale * pos[:, 1], color=c, lw=1.0, label=label)
        e = np.linalg.norm(res.x[:, :2], axis=1)
        ax_e.semilogy(res.t, np.maximum(scale * e, 1e-300), color=c, lw=1.0, label=label)
        err = np.linalg.norm(res.c_hat - res.c_true, axis=(1, 2))
        ax_c.semilogy(res.t, np.maximum(err, 1e-300), color=c, lw=1.2, label=label)
    ax_p.plot([0.0], [0.0], "k+", ms=10, label="home")
    ax_p.set_aspect("equal", adjustable="datalim")
    ax_p.set_xlabel(f"x{u}")
    ax_p.set_ylabel(f"y{u}")
    ax_p.set_title("(a) path x = $X_1$ + $x_d$ and reference (dashed)", loc="left", fontsize=10)
    ax_e.set_ylabel(f"$|X_1|${u}")
    ax_e.set_title("(b) position error", loc="left", fontsize=10)
    ax_c.set_ylabel(r"$\|\hat C - C\|_F$")
    ax_c.set_xlabel("time [s]")
    ax_c.set_title("(c) distance of the estimate from the true C", loc="left", fontsize=10)
    for ax in (ax_p, ax_e, ax_c):
        ax.grid(True, alpha=0.3, which="both")
        ax.legend(loc="best", fontsize=8, framealpha=0.85)
    ax_c.set_xlim(first.t[0], first.t[-1])
    fig.suptitle(title, fontsize=11)
    from clfadapt.io.outputs import save_figure

    try:
        save_figure(fig, out, dpi=dpi)  # atomically: never half a PNG
    finally:
        plt.close(fig)
