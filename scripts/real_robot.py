"""The real-robot issue's target table, measured: ``python scripts/real_robot.py [--quick]``.

The logic is :mod:`clfadapt.experiments.real_robot`; this prints its markdown table.
"""

from __future__ import annotations

import argparse

from clfadapt.experiments.real_robot import table


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="every run 10x shorter (a smoke test)")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    a = p.parse_args()
    print(table(quick=a.quick, workers=a.workers))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
