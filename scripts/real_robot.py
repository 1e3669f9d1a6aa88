"""The real-robot issue's target table, measured: ``python scripts/real_robot.py [--quick]
[--write]``.

The logic is :mod:`clfadapt.experiments.real_robot`; this prints its markdown table, and with
``--write`` puts it into ``docs/real-robot.md`` (between its ``real-robot`` markers).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from clfadapt.experiments.real_robot import table, write_page

PAGE = Path(__file__).resolve().parents[1] / "docs" / "real-robot.md"


def main() -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--quick", action="store_true", help="every run 10x shorter (a smoke test)")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--write", action="store_true", help=f"write the table into {PAGE.name}")
    a = p.parse_args()
    text = table(quick=a.quick, workers=a.workers)
    print(text)
    if a.write:
        write_page(PAGE, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
