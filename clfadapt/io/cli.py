"""Small things every command line here shares."""

from __future__ import annotations

import argparse
import re
from collections.abc import Sequence

__all__ = ["from_ctrl_c", "join_negative_values"]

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


def from_ctrl_c(exc: BaseException) -> bool:
    """Whether ``exc`` is a Ctrl-C, or an exception a Ctrl-C caused: CPython 3.11 wraps an
    exception raised in a class's ``__set_name__`` (as a KeyboardInterrupt is, when it lands
    while an import creates such a class: matplotlib's) in a RuntimeError whose cause is the
    KeyboardInterrupt. The entry points treat both as an interrupt: one line, exit 130."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False
