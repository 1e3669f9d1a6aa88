"""Pictures of a sweep table (``sweep.py --parquet TABLE``).

Usage::

    python scripts/plot_sweep.py TABLE.parquet --out DIR [--x COLUMN] [--y COLUMN]
                                 [--bins NXxNY] [--worst K]

Writes ``DIR/settle_hist.png`` (the 2% times of the settled cases), ``DIR/robustness_map.png``
(success rate and median 2% time over two columns, default the smallest eigenvalue of sym(C)
against |x0|) and ``DIR/worst_cases.md`` (the worst cases with their seeds and the command that
records each to a ``.rrd``), and prints the worst cases. See
:mod:`clfadapt.experiments.sweep_plots`. Exit status: 0, or 2 on bad input (one line on stderr).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from clfadapt.errors import ConfigurationError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise ConfigurationError(message)


def _bins(text: str) -> tuple[int, int]:
    try:
        nx, ny = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NXxNY such as 12x9, got {text!r}") from None
    if nx < 1 or ny < 1:
        raise argparse.ArgumentTypeError(f"bins must be positive, got {text!r}")
    return nx, ny


def main(argv: Sequence[str] | None = None) -> int:
    p = _Parser(prog="plot_sweep.py", description=__doc__.splitlines()[0])
    p.add_argument("table", type=Path)
    p.add_argument("--out", type=Path, required=True, metavar="DIR")
    p.add_argument("--x", default="min_eig_sym_C", help="map's x column (min_eig_sym_C)")
    p.add_argument("--y", default="x0_norm", help="map's y column (x0_norm)")
    p.add_argument("--bins", type=_bins, default=(12, 9), metavar="NXxNY")
    p.add_argument("--worst", type=int, default=10, help="worst cases per category (10)")
    try:
        args = p.parse_args(argv)
        if not args.table.is_file():
            raise ConfigurationError(f"{args.table}: no such file")
        from clfadapt.experiments import sweep_plots
        from clfadapt.io.outputs import check_output

        check_output(args.out / "settle_hist.png", "--out")  # a folder we can write, up front

        res = sweep_plots.draw_all(args.table, args.out, args.x, args.y, args.bins, args.worst)
    except ConfigurationError as exc:
        print(f"plot_sweep.py: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    for key in ("histogram", "map", "worst_cases"):
        print(f"{key:12} {res[key]}")
    for r in res["rows"]:
        print(f"  {r['category']:11} seed {r['seed']:>10} (case {r['index']}): {r['what']}\n"
              f"              {r['replay']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
