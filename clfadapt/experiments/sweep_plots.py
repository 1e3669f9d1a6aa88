"""Pictures of a sweep table (:mod:`clfadapt.experiments.sweep_table`): where the law settles
and where it does not.

- :func:`settle_histogram`: the 2% settling times of the settled cases, with the failures
  counted in the title;
- :func:`robustness_map`: over two columns of the table (default: the smallest eigenvalue of
  sym(C) against |x0|), binned, the success rate and the median settling time of the settled
  cases in each bin (empty bins blank, bins with fewer than ``min_count`` cases hatched);
- :func:`worst_cases`: the slowest settled, the farthest from settling, the diverged and the
  errors, each with its case seed and the command that replays it to a ``.rrd``.

matplotlib is imported only when a figure is drawn (extra ``[plot]``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.experiments import sweep, sweep_table
from clfadapt.io.outputs import save_figure, write_text

__all__ = ["MapBins", "bin_map", "config_of", "draw_all", "robustness_map", "settle_histogram",
           "worst_cases"]

MISSING_MPL = "matplotlib is not installed: pip install 'clfadapt[plot]'"
LABELS = {
    "min_eig_sym_C": "smallest eigenvalue of sym(C)",
    "x0_norm": "|x0|",
    "settle_2pct_s": "2% settling time [s]",
}


class MapBins(NamedTuple):
    """A binned map: edges (nx + 1,), (ny + 1,); count, success rate, median settling time
    [s] per bin, each (ny, nx) (NaN where a bin has no case / no settled case)."""

    x_edges: np.ndarray
    y_edges: np.ndarray
    count: np.ndarray
    success: np.ndarray
    median_settle: np.ndarray


def _pyplot() -> Any:
    from clfadapt.io.plots import use_agg

    try:
        use_agg()  # a Ctrl-C during the import stays a KeyboardInterrupt (its docstring)
    except ImportError:
        raise ConfigurationError(MISSING_MPL) from None
    import matplotlib.pyplot as plt

    return plt


def config_of(meta: dict[str, Any]) -> sweep.Config:
    """The sweep Config stored in a table's settings."""
    return sweep.Config(**meta["config"])


def _column(table: Any, name: str) -> np.ndarray:
    if name not in table.column_names:
        raise ConfigurationError(f"the table has no column {name!r} (columns: "
                                 f"{', '.join(table.column_names)})")
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False), dtype=float)


def bin_map(table: Any, x: str = "min_eig_sym_C", y: str = "x0_norm", bins: tuple[int, int] =
            (12, 9)) -> MapBins:
    """Bin the cases over columns ``x`` and ``y`` (``bins`` = (nx, ny), linear over each
    column's range)."""
    xs, ys = _column(table, x), _column(table, y)
    ok = np.asarray(table.column("settled").to_numpy(zero_copy_only=False), dtype=bool)
    settle = _column(table, "settle_2pct_s")
    nx, ny = bins
    if nx < 1 or ny < 1:
        raise ConfigurationError(f"bins must be positive, got {nx}x{ny}")
    xe = np.linspace(np.nanmin(xs), np.nanmax(xs), nx + 1) if xs.size else np.arange(nx + 1.0)
    ye = np.linspace(np.nanmin(ys), np.nanmax(ys), ny + 1) if ys.size else np.arange(ny + 1.0)
    if xe[0] == xe[-1]:
        xe = xe + np.linspace(-0.5, 0.5, nx + 1)
    if ye[0] == ye[-1]:
        ye = ye + np.linspace(-0.5, 0.5, ny + 1)
    ix = np.clip(np.searchsorted(xe, xs, side="right") - 1, 0, nx - 1)
    iy = np.clip(np.searchsorted(ye, ys, side="right") - 1, 0, ny - 1)
    count = np.zeros((ny, nx))
    success = np.full((ny, nx), np.nan)
    med = np.full((ny, nx), np.nan)
    for j in range(ny):
        for i in range(nx):
            sel = (ix == i) & (iy == j)
            count[j, i] = sel.sum()
            if sel.any():
                success[j, i] = ok[sel].mean()
                st = settle[sel & ok]
                if st.size:
                    med[j, i] = float(np.median(st))
    return MapBins(xe, ye, count, success, med)


def settle_histogram(table: Any, path: Path, bins: int = 40) -> Path:
    """A histogram of the settled cases' 2% times, to ``path`` (PNG)."""
    plt = _pyplot()
    settle = _column(table, "settle_2pct_s")
    ok = np.asarray(table.column("settled").to_numpy(zero_copy_only=False), dtype=bool)
    status = table.column("status").to_pylist()
    n = table.num_rows
    times = settle[ok]
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    if times.size:
        ax.hist(times, bins=bins, color="#4477aa")
        med = float(np.median(times))
        ax.axvline(med, color="k", lw=1, ls="--", label=f"median {med:.2f} s")
        ax.legend(loc="upper right")
    not_settled = sum(1 for s, o in zip(status, ok, strict=True) if s == "completed" and not o)
    diverged = status.count("diverged")
    err = status.count("error")
    ax.set_title(f"{n} cases: {int(ok.sum())} settled ({100 * ok.mean() if n else 0:.1f}%), "
                 f"{not_settled} not settled, {diverged} diverged, {err} error",
                 fontsize=9)
    ax.set_xlabel(LABELS["settle_2pct_s"])
    ax.set_ylabel("cases")
    fig.tight_layout()
    try:
        save_figure(fig, path, dpi=120)  # atomically: never half a PNG
    finally:
        plt.close(fig)
    return path


def robustness_map(table: Any, path: Path, x: str = "min_eig_sym_C", y: str = "x0_norm",
                   bins: tuple[int, int] = (12, 9), min_count: int = 5) -> Path:
    """Success rate and median 2% time over columns ``x`` and ``y``, to ``path`` (PNG)."""
    plt = _pyplot()
    m = bin_map(table, x, y, bins)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    extent = (m.x_edges[0], m.x_edges[-1], m.y_edges[0], m.y_edges[-1])
    panels = ((m.success, "success rate (settled within 2% by T)", "RdYlGn", (0.0, 1.0)),
              (m.median_settle, "median 2% settling time of the settled [s]", "viridis", None))
    for ax, (data, title, cmap, lim) in zip(axes, panels, strict=True):
        kw = {} if lim is None else {"vmin": lim[0], "vmax": lim[1]}
        im = ax.pcolormesh(m.x_edges, m.y_edges, np.ma.masked_invalid(data), cmap=cmap,
                           shading="flat", **kw)
        sparse = (m.count > 0) & (m.count < min_count)
        for j, i in zip(*np.nonzero(sparse), strict=True):
            ax.add_patch(plt.Rectangle((m.x_edges[i], m.y_edges[j]),
                                       m.x_edges[i + 1] - m.x_edges[i],
                                       m.y_edges[j + 1] - m.y_edges[j], fill=False,
                                       hatch="///", lw=0, color="0.4"))
        fig.colorbar(im, ax=ax)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(LABELS.get(x, x))
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
    axes[0].set_ylabel(LABELS.get(y, y))
    fig.suptitle(f"{table.num_rows} cases, {bins[0]}x{bins[1]} bins "
                 f"(hatched: fewer than {min_count} cases)", fontsize=9)
    fig.tight_layout()
    try:
        save_figure(fig, path, dpi=120)  # atomically: never half a PNG
    finally:
        plt.close(fig)
    return path


def worst_cases(table: Any, meta: dict[str, Any], worst: int = 10, out: Path | None = None
                ) -> list[dict[str, Any]]:
    """The worst cases (:func:`sweep.summarize`'s lists) with their replay commands; written as
    Markdown to ``out`` when given. Each row: category, seed, index, what happened, replay."""
    cfg = config_of(meta)
    records = sweep_table.from_table(table)
    rep = sweep.summarize(records, cfg, meta["seed"], worst)
    rows = []
    for cat, recs in rep["worst_cases"].items():
        for r in recs:
            if r["status"] != "completed":
                what = r["message"]
            elif r["settle_2pct_s"] is not None:
                what = f"settles in {r['settle_2pct_s']:.3f} s"
            else:
                ratio = r["final_ratio"]
                what = "|x(T)|/|x0| " + ("-" if ratio is None else f"{ratio:.3g}")
            rows.append({"category": cat, "seed": r["seed"], "index": r["index"], "what": what,
                         "replay": r["replay"] + f" --out runs/sweep_case_{r['seed']}.rrd"})
    if out is not None:
        lines = [f"# Worst cases of {table.num_rows} (seed {meta['seed']}, loop "
                 f"{meta['loop']})", "", "| category | seed | case | what | replay |",
                 "|---|---|---|---|---|"]
        lines += [f"| {r['category']} | {r['seed']} | {r['index']} | {r['what']} | "
                  f"`{r['replay']}` |" for r in rows]
        write_text(out, "\n".join(lines) + "\n")
    return rows


def draw_all(table_path: Path, out_dir: Path, x: str = "min_eig_sym_C", y: str = "x0_norm",
             bins: tuple[int, int] = (12, 9), worst: int = 10) -> dict[str, Any]:
    """Every picture of a table into ``out_dir``: ``settle_hist.png``, ``robustness_map.png``
    and ``worst_cases.md``; returns their paths and the worst-case rows."""
    meta, table = sweep_table.read_table(table_path)
    for col in (x, y):
        _column(table, col)  # a missing column fails before any figure
    if not math.prod(bins) > 0:
        raise ConfigurationError(f"bins must be positive, got {bins}")
    hist = settle_histogram(table, out_dir / "settle_hist.png")
    rmap = robustness_map(table, out_dir / "robustness_map.png", x, y, bins)
    md = out_dir / "worst_cases.md"
    rows = worst_cases(table, meta, worst, md)
    return {"histogram": hist, "map": rmap, "worst_cases": md, "rows": rows}
