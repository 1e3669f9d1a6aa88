"""Plot runs laid out like the paper's Fig. 1-3: position error, velocity, and C estimates.

Usage::

    python scripts/plot_paper.py INPUT [INPUT ...] --out DIR [--c-true c11,c12,c21,c22]
                                 [--position-unit m] [--dpi 150]

Each INPUT is a ``.npz`` (keys ``t`` (N,), ``x`` (N, 4), ``c_hat`` (N, 2, 2); optional
``c_true`` (2, 2); ``tau``, ``V``, ``W`` may be present and are not plotted) or a ``.rrd`` written
by :class:`clfadapt.io.recording.Recorder` (read with
:func:`clfadapt.io.recording.read_recording`; the true C comes from its ``c_hat/cij_true``
channels and the position unit from its legend names).
One PNG per input, ``DIR/<input stem>.png`` (``<stem>_<ext>.png`` if two inputs share a stem).

Figure: three stacked panels over time [s]: (a) X1 = position error x, y; (b) X2 = velocity x, y;
(c) the four entries of C_hat (solid) with the true C (dashed, same color).

Exit status: 0 on success, 2 on bad input (one line on stderr per bad input; the others are still
plotted) or when matplotlib is missing. The figure code lives in :mod:`clfadapt.io.plots`.
"""

from __future__ import annotations

import os
import signal


def _interrupted(signum: int, frame: object) -> None:  # Ctrl-C while importing: one line
    os.write(2, b"plot_paper: interrupted\n")
    os._exit(130)


signal.signal(signal.SIGINT, _interrupted)  # before the imports (numpy, then matplotlib)

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import NoReturn  # noqa: E402

import numpy as np  # noqa: E402

from clfadapt.io.plots import DPI_MAX, DPI_MIN, MISSING_MPL, plot_inputs, use_agg  # noqa: E402
from clfadapt.io.plots import parse_c_true as _parse_c_true  # noqa: E402

signal.signal(signal.SIGINT, signal.default_int_handler)  # run_as_script says it from here


def parse_c_true(text: str) -> np.ndarray:
    """``"c11,c12,c21,c22"`` -> (2, 2) array (row-major), for argparse."""
    try:
        return _parse_c_true(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def parse_dpi(text: str) -> int:
    """``--dpi``: an integer in [DPI_MIN, DPI_MAX] (0 raised ValueError, 100000 MemoryError)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not DPI_MIN <= v <= DPI_MAX:
        raise argparse.ArgumentTypeError(f"must be in {DPI_MIN}..{DPI_MAX}, got {v}")
    return v


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status."""
    parser = _Parser(
        prog="plot_paper.py",
        description="Paper-style figures (position, velocity, C estimates) from .npz/.rrd runs."
    )
    parser.add_argument("inputs", nargs="+", type=Path, metavar="INPUT", help=".npz or .rrd")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument("--c-true", type=parse_c_true, default=None, metavar="C11,C12,C21,C22",
                        help="true C (row-major); overrides what the input holds")
    parser.add_argument(
        "--position-unit", default=None, metavar="UNIT",
        help='position unit for the axis labels, e.g. "m" (default: from the .rrd, else none)',
    )
    parser.add_argument("--dpi", type=parse_dpi, default=150,
                        help=f"resolution, {DPI_MIN}..{DPI_MAX} (default 150)")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing figure that is not a PNG")
    args = parser.parse_args(argv)
    try:
        use_agg()  # imports matplotlib
    except ImportError:
        print(MISSING_MPL, file=sys.stderr)
        return 2
    try:
        return plot_inputs(args.inputs, args.out, c_true=args.c_true,
                           position_unit=args.position_unit, dpi=args.dpi, force=args.force)
    except KeyboardInterrupt:  # the figures written so far are whole (atomic writes)
        print("plot_paper: interrupted", file=sys.stderr)
        return 130


def run_as_script() -> None:
    """The script's entry point: :func:`main`; a Ctrl-C outside the plotting (the parsing,
    matplotlib's import) is one line and exit status 130 too."""
    from clfadapt.io.cli import from_ctrl_c

    try:
        code = main()
    except BaseException as exc:  # a Ctrl-C, or an error a Ctrl-C caused (io.cli)
        if not from_ctrl_c(exc):
            raise
        sys.stderr.write("plot_paper: interrupted\n")
        code = 130
    sys.exit(code)


if __name__ == "__main__":
    run_as_script()
