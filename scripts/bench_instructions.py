#!/usr/bin/env python
"""Instructions per closed-loop step against a bare mj_step, counted by callgrind.

    python scripts/bench_instructions.py [--against OLD_TREE] [--json PATH]

``--against`` also measures another source tree (e.g. a ``git worktree`` of an older commit),
in the same run, for a before/after figure that load on the machine cannot move.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from benchlib.bench_ir import measure

from clfadapt.io.summary import markdown_table


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--against", type=Path, default=None, help="another source tree")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--force", action="store_true",
                   help="replace an existing --json that is not JSON")
    args = p.parse_args(argv)
    from clfadapt.io.outputs import check_cli, write_text

    if not check_cli("bench_instructions.py", [("--json", args.json)], force=args.force,
                     kinds={"--json": "json"}):
        return 2
    roots = {"this tree": ""}
    if args.against is not None:
        roots = {"against": str(args.against.resolve()), **roots}
    try:
        out = measure(roots)
    except RuntimeError as exc:
        raise SystemExit(f"bench_instructions.py: error: {exc}") from None
    rows = [(k, f"{v['mj_step']:.0f}", f"{v['closed_loop']:.0f}", f"{v['ratio']:.3f}")
            for k, v in out.items()]
    print(markdown_table(["tree", "mj_step [Ir/step]", "closed loop [Ir/step]", "ratio"], rows))
    if args.json is not None:
        write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
