"""Figures laid out like the paper's Fig. 1-3: position error, velocity, and C estimates.

Inputs are ``.npz`` files (keys ``t`` (N,), ``x`` (N, 4), ``c_hat`` (N, 2, 2); optional
``c_true`` (2, 2); the rest of :meth:`SimulationResult.save_npz`'s keys may be present and are
not plotted) or ``.rrd`` recordings written by :class:`clfadapt.io.recording.Recorder` (the
true C comes from its ``c_hat/cij_true`` channels and the position unit from its legend
names), or a :class:`~clfadapt.io.result.SimulationResult` itself (:meth:`Run.from_result`).

matplotlib is an optional extra (``clfadapt[plot]``): it is imported only by the functions that
draw. ``scripts/plot_paper.py`` is the command line over this module.
"""

from __future__ import annotations

import contextlib
import re
import sys
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from clfadapt.io.result import SimulationResult

__all__ = [
    "MISSING_MPL", "InputError", "Run", "load", "load_rrd", "out_names", "parse_c_true",
    "plot_inputs", "plot_run", "read_npz", "use_agg",
]

MISSING_MPL = "matplotlib is not installed: pip install 'clfadapt[plot]'"


class InputError(Exception):
    """A bad input file (missing, unreadable, wrong keys or shapes); message is one line."""


@dataclass
class Run:
    """What a figure needs. Shapes: t (N,) [s], x (N, 4), c_hat (N, 2, 2), c_true (2, 2)|None."""

    t: np.ndarray
    x: np.ndarray
    c_hat: np.ndarray
    c_true: np.ndarray | None
    position_unit: str = ""

    @classmethod
    def from_result(cls, res: SimulationResult, position_unit: str = "") -> Run:
        """The run of a SimulationResult (its true C included)."""
        c_true = np.asarray(res.c_true, dtype=float)
        _check_shapes(res.t, res.x, res.c_hat, "result")
        return cls(np.asarray(res.t, dtype=float), np.asarray(res.x, dtype=float),
                   np.asarray(res.c_hat, dtype=float),
                   c_true.reshape(2, 2) if c_true.size == 4 else None, position_unit)


def _check_shapes(t: np.ndarray, x: np.ndarray, c_hat: np.ndarray, where: str) -> None:
    n = t.shape[0] if t.ndim == 1 else -1
    if t.ndim != 1 or n < 1:
        raise InputError(f"{where}: 't' must have shape (N,) with N >= 1, got {t.shape}")
    if x.shape != (n, 4):
        raise InputError(f"{where}: 'x' must have shape ({n}, 4), got {x.shape}")
    if c_hat.shape != (n, 2, 2):
        raise InputError(f"{where}: 'c_hat' must have shape ({n}, 2, 2), got {c_hat.shape}")


def read_npz(path: Path) -> Run:
    """Read an ``.npz`` run: ``t``, ``x``, ``c_hat`` needed, ``c_true`` optional (see the
    module docstring); :func:`clfadapt.io.result.load_npz` reads a whole result instead."""
    if not zipfile.is_zipfile(path):
        raise InputError(f"{path}: not a .npz archive")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ("t", "x", "c_hat") if k not in z.files]
            if missing:
                raise InputError(
                    f"{path}: missing key(s) {', '.join(missing)} (has: {', '.join(z.files)})"
                )
            t = np.asarray(z["t"], dtype=float)
            x = np.asarray(z["x"], dtype=float)
            c_hat = np.asarray(z["c_hat"], dtype=float)
            c_true = np.asarray(z["c_true"], dtype=float) if "c_true" in z.files else None
    except InputError:
        raise
    except Exception as exc:  # any unreadable file is a bad input
        raise InputError(f"{path}: not a readable .npz ({type(exc).__name__}: {exc})") from exc
    _check_shapes(t, x, c_hat, str(path))
    if c_true is not None and c_true.size != 4:
        raise InputError(f"{path}: 'c_true' must have 4 entries, got shape {c_true.shape}")
    return Run(t, x, c_hat, None if c_true is None else c_true.reshape(2, 2))


def _rrd_position_unit(path: Path) -> str:
    """Unit from the legend name of ``state/position/x`` (e.g. "x [m]" -> "m"), or ""."""
    try:
        import rerun as rr

        store = rr.chunk.RrdReader(path).stream().collect()
        for chunk in store.stream():
            if chunk.entity_path == "/state/position/x" and chunk.is_static:
                batch = chunk.to_record_batch()
                if "SeriesLines:names" in batch.schema.names:
                    names = batch.column("SeriesLines:names").to_pylist()[0] or []
                    m = re.search(r"\[(.+)\]", str(names[0])) if names else None
                    return m.group(1) if m else ""
    except Exception:  # the unit is cosmetic
        return ""
    return ""


def load_rrd(path: Path) -> Run:
    """Read an ``.rrd`` written by :class:`clfadapt.io.recording.Recorder`."""
    from clfadapt.io import recording

    try:
        data = recording.read_recording(path)
    except Exception as exc:  # any unreadable file is a bad input
        raise InputError(f"{path}: not a readable .rrd ({type(exc).__name__}: {exc})") from exc
    x_keys = ["state/position/x", "state/position/y", "state/velocity/x", "state/velocity/y"]
    c_keys = ["c_hat/c11", "c_hat/c12", "c_hat/c21", "c_hat/c22"]
    missing = [k for k in x_keys + c_keys if k not in data]
    if missing:
        raise InputError(f"{path}: missing channel(s) {', '.join(missing)}")
    # A salvaged (hard-killed) file may end at slightly different steps per channel: plot the
    # common prefix.
    n = min(data[k][0].size for k in x_keys + c_keys)
    t = data[x_keys[0]][0][:n]
    for k in x_keys + c_keys:
        if not np.allclose(data[k][0][:n], t, rtol=0, atol=1e-9):
            raise InputError(f"{path}: channel {k} is not on the same time steps as {x_keys[0]}")
    x = np.stack([data[k][1][:n] for k in x_keys], axis=1)
    c_hat = np.stack([data[k][1][:n] for k in c_keys], axis=1).reshape(-1, 2, 2)
    true_keys = [f"{k}_true" for k in c_keys]
    c_true = None
    if all(k in data and data[k][1].size for k in true_keys):
        c_true = np.array([data[k][1][0] for k in true_keys]).reshape(2, 2)
    _check_shapes(t, x, c_hat, str(path))
    return Run(t, x, c_hat, c_true, _rrd_position_unit(path))


def load(path: Path) -> Run:
    """Dispatch on the suffix (``.npz`` or ``.rrd``)."""
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return read_npz(path)
    if suffix == ".rrd":
        return load_rrd(path)
    raise InputError(f"{path}: unsupported file type {suffix!r} (expected .npz or .rrd)")


def parse_c_true(text: str) -> np.ndarray:
    """``"c11,c12,c21,c22"`` -> (2, 2) array (row-major); ValueError if malformed."""
    try:
        vals = [float(v) for v in text.replace(";", ",").split(",") if v.strip()]
    except ValueError as exc:
        raise ValueError(f"--c-true: not numbers: {text!r}") from exc
    if len(vals) != 4:
        raise ValueError(f"--c-true needs 4 numbers c11,c12,c21,c22: {text!r}")
    if not np.all(np.isfinite(vals)):  # nan was accepted and drawn as nothing
        raise ValueError(f"--c-true needs 4 finite numbers c11,c12,c21,c22: {text!r}")
    return np.array(vals).reshape(2, 2)


def use_agg() -> None:
    """Select matplotlib's file-only backend; ImportError if matplotlib is missing.

    A Ctrl-C during the import raises KeyboardInterrupt, not ImportError: numpy's C
    ``import_array()``, which matplotlib's extensions call as they load, replaces an interrupt
    raised inside it by ``ImportError("numpy.core.multiarray failed to import")`` (a CI run
    printed "matplotlib is not installed" for a Ctrl-C 0.3 s into `plot_paper.py`). A SIGINT
    seen while importing therefore wins over the ImportError it may have become."""
    import signal
    import threading

    seen: list[int] = []
    prev = signal.getsignal(signal.SIGINT)

    def on_int(sig: int, frame: Any) -> None:
        if prev is signal.SIG_IGN:
            return
        seen.append(sig)
        if callable(prev):
            prev(sig, frame)  # the default handler raises KeyboardInterrupt
        raise KeyboardInterrupt

    mine = threading.current_thread() is threading.main_thread() and prev is not None
    if mine:
        signal.signal(signal.SIGINT, on_int)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot
    except ImportError:
        if seen:
            raise KeyboardInterrupt from None
        raise
    finally:
        if mine:
            signal.signal(signal.SIGINT, prev)


def plot_run(run: Run, out: Path, *, title: str, dpi: int = 150) -> None:
    """Write the three-panel figure of ``run`` to ``out`` (PNG): (a) X1 = position error x, y;
    (b) X2 = velocity x, y; (c) the four entries of C_hat (solid) with the true C (dashed)."""
    import matplotlib.pyplot as plt

    def finite(a: np.ndarray) -> np.ndarray:
        return np.where(np.isfinite(a), a, np.nan)  # a diverged run may hold inf

    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
    u = run.position_unit
    pos_u = f" [{u}]" if u else ""
    vel_u = f" [{u}/s]" if u else ""
    t = run.t
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 8.0), sharex=True, constrained_layout=True)
    ax_p, ax_v, ax_c = axes
    for i, lab in enumerate(("x", "y")):
        ax_p.plot(t, finite(run.x[:, i]), color=colors[i], lw=1.4, label=f"${lab}$")
        ax_v.plot(t, finite(run.x[:, 2 + i]), color=colors[i], lw=1.4, label=f"$\\dot {lab}$")
    ax_p.set_ylabel(f"position error $X_1${pos_u}")
    ax_p.set_title("(a) position error", loc="left", fontsize=10)
    ax_v.set_ylabel(f"velocity $X_2${vel_u}")
    ax_v.set_title("(b) velocity", loc="left", fontsize=10)
    for k, (i, j) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        ax_c.plot(t, finite(run.c_hat[:, i, j]), color=colors[k], lw=1.4,
                  label=f"$\\hat c_{{{i + 1}{j + 1}}}$")
        if run.c_true is not None:
            ax_c.axhline(run.c_true[i, j], color=colors[k], lw=1.1, ls="--",
                         label=f"$c_{{{i + 1}{j + 1}}}$")
    note = "" if run.c_true is not None else " (true C unknown)"
    ax_c.set_title(f"(c) estimate of C (solid) and true C (dashed){note}", loc="left", fontsize=10)
    ax_c.set_ylabel("$\\hat C$ entries")
    ax_c.set_xlabel("time [s]")
    for ax, ncol in ((ax_p, 2), (ax_v, 2), (ax_c, 4)):
        ax.grid(True, alpha=0.3)
        ax.axhline(0.0, color="0.6", lw=0.6, zorder=0)
        ax.legend(loc="best", ncol=ncol, fontsize=9, framealpha=0.85)
    ax_c.set_xlim(t[0], t[-1] if t[-1] > t[0] else t[0] + 1.0)
    fig.suptitle(title, fontsize=11)
    from clfadapt.io.outputs import atomic_write

    try:
        with atomic_write(out) as f:  # a temporary file renamed onto out: never half a PNG
            fig.savefig(f, dpi=dpi, format=out.suffix.lstrip(".") or "png")
    finally:
        plt.close(fig)


def out_names(inputs: Sequence[Path], out_dir: Path) -> list[Path]:
    """``DIR/<input stem>.png``, or ``<stem>_<ext>.png`` where two inputs share a stem."""
    stems = [p.stem for p in inputs]
    names = []
    for p in inputs:
        stem = p.stem if stems.count(p.stem) == 1 else f"{p.stem}_{p.suffix.lstrip('.')}"
        names.append(out_dir / f"{stem}.png")
    return names


DPI_MIN, DPI_MAX = 10, 2400  # a figure of 10 x 10.5 in: 24k x 25k pixels at most (1.8 GB)


def plot_inputs(inputs: Sequence[Path], out_dir: Path, *, c_true: np.ndarray | None = None,
                position_unit: str | None = None, dpi: int = 150, prog: str = "plot_paper",
                stdout: TextIO | None = None, stderr: TextIO | None = None,
                force: bool = False) -> int:
    """One figure per input (:func:`out_names`); prints each written path on ``stdout`` and
    one line per bad input on ``stderr`` (the others are still plotted). ``c_true`` and
    ``position_unit`` override what the inputs hold. Returns 0, or 2 if any input was bad."""
    from clfadapt.io.outputs import OutputError, check_distinct, check_output, claim

    stdout = sys.stdout if stdout is None else stdout
    stderr = sys.stderr if stderr is None else stderr
    names = out_names(inputs, out_dir)
    try:  # every figure's path, before the first is drawn (e.g. --out is a plain file)
        if not (isinstance(dpi, int) and DPI_MIN <= dpi <= DPI_MAX):
            raise OutputError(f"--dpi must be in {DPI_MIN}..{DPI_MAX}, got {dpi!r}")
        for out in names:
            check_output(out, "--out", kind="png", force=force)
        check_distinct([(str(p), out) for p, out in zip(inputs, names, strict=True)])
    except OutputError as exc:
        print(f"{prog}: error: {exc}", file=stderr)
        return 2
    with contextlib.ExitStack() as locks:
        try:  # a second plot_paper on the same figures is refused
            claim(names, locks)
        except OutputError as exc:
            print(f"{prog}: error: {exc}", file=stderr)
            return 2
        return _plot_all(inputs, names, c_true, position_unit, dpi, prog, stdout, stderr)


def _plot_all(inputs: Sequence[Path], names: Sequence[Path], c_true: np.ndarray | None,
              position_unit: str | None, dpi: int, prog: str, stdout: TextIO,
              stderr: TextIO) -> int:
    status = 0
    for path, out in zip(inputs, names, strict=True):
        try:
            run = load(path)
        except InputError as exc:
            print(f"{prog}: {exc}", file=stderr)
            status = 2
            continue
        if position_unit is not None:
            run.position_unit = position_unit
        if c_true is not None:
            run.c_true = c_true
        elif run.c_true is None:
            print(f"{prog}: {path}: no true C (use --c-true); plotting without it", file=stderr)
        plot_run(run, out, title=path.stem, dpi=dpi)
        print(out, file=stdout)
    return status
