#!/usr/bin/env python
"""The manipulator's robustness table: one row per situation, with and without each remedy.

    python scripts/robustness.py [--duration 30] [--workers 2] [--json PATH]
        [--readme docs/robustness.md]

Situations and columns: see :mod:`clfadapt.experiments.robustness` (the logic is there).
Prints the markdown table; ``--readme PATH`` also writes it between the robustness markers of
that file. Exit status 0, 2 on bad arguments (one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import NoReturn

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from benchlib.args import positive  # noqa: E402

from clfadapt.experiments import robustness  # noqa: E402
from clfadapt.io.outputs import check_cli, write_text  # noqa: E402


class ArgError(Exception):
    """A bad command-line argument (one line)."""


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise ArgError(message)


def main(argv: list[str] | None = None) -> int:
    ap = Parser(prog="robustness.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=positive(float), default=30.0,
                    help=f"[s] per run (default 30; the noise rows run "
                         f"{robustness.NOISE_FACTOR:g}x it)")
    ap.add_argument("--workers", type=positive(int), default=1)
    ap.add_argument("--json", type=Path, default=None, metavar="PATH")
    ap.add_argument("--readme", type=Path, default=None, metavar="PATH",
                    help="write the table between the robustness markers of this file")
    ap.add_argument("--force", action="store_true",
                    help="replace an existing --json that is not JSON")
    try:
        args = ap.parse_args(argv)
        if args.readme is not None and not args.readme.is_file():
            raise ArgError(f"--readme {args.readme}: no such file")
        if args.json is not None and args.json.is_dir():
            raise ArgError(f"--json {args.json} is a folder")
    except ArgError as exc:
        print(f"robustness.py: error: {exc}", file=sys.stderr)
        return 2
    if not check_cli("robustness.py", [("--json", args.json), ("--readme", args.readme)],
                     force=args.force, kinds={"--json": "json"}):
        return 2
    rows = robustness.robustness_table(duration=args.duration, workers=args.workers)
    table = robustness.markdown(rows)
    print("\n".join(table))
    if args.json is not None:
        write_text(args.json, json.dumps(rows, indent=1, allow_nan=False) + "\n")
    if args.readme is not None:
        cmd = "python scripts/robustness.py --readme docs/robustness.md"
        if args.duration != 30.0:
            cmd += f" --duration {args.duration:g}"
        if not robustness.update_readme(args.readme, table, cmd):
            print(f"robustness.py: {args.readme} has no robustness markers; left alone")
    return 0


if __name__ == "__main__":
    sys.exit(main())
