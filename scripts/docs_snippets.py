"""Rewrite the generated blocks of the documentation pages with what their commands print.

    python scripts/docs_snippets.py [--only NAME,...] [--list] [--api]

Each block (``<!-- snippet:NAME:start -->`` ... ``end``) of a page under ``docs/`` shows a
command and its real output; the commands and pages are listed in
``SNIPPETS`` of :mod:`clfadapt.io.docsgen`. Run it after changing what a command prints;
``tests/test_docs.py`` fails while a page shows output the code no longer prints. ``--api``
only rewrites the API reference (``docs/api/``, one page per subpackage, and its nav entries
in mkdocs.yml) from the package tree: run it after adding, moving or removing a module.
"""

from __future__ import annotations

import argparse
import sys

from clfadapt.io import docsgen as docs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default=None, metavar="NAME,...",
                    help="only these snippets (default: all)")
    ap.add_argument("--list", action="store_true", help="list the snippets and exit")
    ap.add_argument("--api", action="store_true",
                    help="only rewrite the API pages and their nav entries, from the package tree")
    args = ap.parse_args(argv)
    if args.api:
        pages = docs.write_api()
        print(f"docs_snippets.py: wrote {len(pages)} API page(s) and their nav entries")
        return 0
    if args.list:
        for s in docs.SNIPPETS:
            print(f"{s.name:24s} {s.page:28s} {s.command}")
        return 0
    names = None if args.only is None else [n for n in args.only.split(",") if n]
    known = {s.name for s in docs.SNIPPETS}
    bad = sorted(set(names or ()) - known)
    if bad:
        print(f"docs_snippets.py: error: unknown snippet(s): {', '.join(bad)}", file=sys.stderr)
        return 2
    try:
        done = docs.update_pages(names, log=sys.stdout)
    except (RuntimeError, OSError) as exc:
        print(f"docs_snippets.py: error: {exc}", file=sys.stderr)
        return 1
    print(f"docs_snippets.py: wrote {len(done)} block(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
