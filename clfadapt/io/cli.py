"""Small things every command line here shares."""

from __future__ import annotations

import argparse
import re
from collections.abc import Sequence

__all__ = ["join_negative_values"]

_NEGATIVE = re.compile(r"^-\.?[0-9]")  # -0.5,-1   -1e-3   -.5


def join_negative_values(parser: argparse.ArgumentParser, argv: Sequence[str]) -> list[str]:
    """``--delta -0.5,-1`` -> ``--delta=-0.5,-1`` for every option that takes one value.

    argparse reads a value that starts with ``-`` as an option unless it is a plain negative
    number (``-1``, ``-0.5``), so ``--delta -0.5,-1`` or ``--dt -1e-3`` failed with "expected
    one argument" and needed ``=``. A token after ``--`` is left alone.
    """
    takes_one = {opt for a in parser._actions if a.option_strings and a.nargs is None
                 for opt in a.option_strings}
    out: list[str] = []
    i, argv = 0, list(argv)
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            out += argv[i:]
            break
        if (tok in takes_one and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1])
                and argv[i + 1] not in parser._option_string_actions):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out
