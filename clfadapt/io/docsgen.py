"""Generated blocks of the documentation pages: a command and what it really prints.

A page holds, for each snippet ``NAME`` of :data:`SNIPPETS` on it, a block between the markers
``<!-- snippet:NAME:start -->`` and ``<!-- snippet:NAME:end -->``: a line naming the script
that wrote it, then the command and its output (stdout and stderr together, as a terminal
shows them; a non-zero exit code on a last line). :func:`update_pages` (the script
``scripts/docs_snippets.py``) runs every command from a fresh temporary folder and rewrites
the blocks; ``tests/test_docs.py`` checks that a page's block is what the code prints, so
that no page shows output that nothing prints.

Commands are written as a user types them from the repository root (``python sims/...``);
they run with this interpreter, the script taken from the repository, the working directory a
temporary folder (what they write goes there: the paths they print stay relative), and
``COLUMNS=100`` (argparse wraps ``--help`` to it). The interpreter's path in a printed view
command is written ``python`` (:func:`as_typed`).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

__all__ = [
    "GENERATOR",
    "SNIPPETS",
    "VERSIONED",
    "Snippet",
    "api_nav",
    "api_pages",
    "as_typed",
    "block_of",
    "made_with",
    "markers",
    "render",
    "replace_block",
    "row_labels",
    "run_snippet",
    "settle_kernel",
    "skeleton",
    "summary_of",
    "update_pages",
    "versions_line",
    "write_api",
]

ROOT = Path(__file__).resolve().parents[2]  # the checkout (the docs are its pages: an editable
# install; the scripts and tests pass their own checkout where it matters)
NAV_START, NAV_END = "# api:start", "# api:end"
"""Comment lines around the API entries of mkdocs.yml's nav (written by :func:`write_api`)."""
GENERATOR = "python scripts/docs_snippets.py"
"""The command that writes the blocks (named in each block)."""


class Snippet(NamedTuple):
    """One generated block: ``name`` (its markers), the ``page`` it is on (relative to the
    repository root), the ``command`` as a user types it, the exit code it must end with (a
    block that shows an error shows its exit code), and ``markdown``: the output is markdown
    (tables) and goes into the page as it is, under a line naming the command."""

    name: str
    page: str
    command: str
    rc: int = 0
    markdown: bool = False
    versions: bool = True  # its output depends on the versions (a simulation): say which


VERSIONED = ("mujoco", "numpy", "rerun-sdk")
"""The packages whose versions change what a simulation prints (besides Python)."""


def versions_line() -> str:
    """``Made with Python 3.11.7, mujoco 4.1.0, numpy 2.4.6, rerun-sdk 0.46.1.``: the
    versions of this interpreter, the line a versioned block ends with."""
    from importlib import metadata

    parts = [f"Python {sys.version.split()[0]}"]
    parts += [f"{d} {metadata.version(d)}" for d in VERSIONED]
    return "Made with " + ", ".join(parts) + "."


_PM = "python sims/paper.py"
SNIPPETS: tuple[Snippet, ...] = (
    Snippet("first-c1-ode", "docs/getting-started.md", f"{_PM} --case C1"),
    Snippet("first-c2-ode", "docs/getting-started.md", f"{_PM} --case C2"),
    Snippet("first-c1-manipulator", "docs/getting-started.md",
            f"{_PM} --case C1 --plant manipulator"),
    Snippet("cli-help", "docs/cli.md", f"{_PM} --help", versions=False),
    Snippet("cli-bad-dt", "docs/cli.md", f"{_PM} --dt 0.3", rc=2, versions=False),
    Snippet("tracking-circle", "docs/tracking.md",
            f"{_PM} --plant manipulator --reference circle:0.03,0.5 --x0 0,0,0,0"),
    Snippet("fault-detect", "docs/faults.md",
            f"{_PM} --plant manipulator --fault motor1:off@5 --fault-mode detect"),
    Snippet("fault-known-stuck", "docs/faults.md",
            f"{_PM} --plant manipulator --fault motor2:stuck@3 --fault-mode known"),
    Snippet("fault-bad-motor", "docs/faults.md",
            f"{_PM} --plant manipulator --fault motor4:off@1", rc=2, versions=False),
    Snippet("noise-sigma", "docs/noise.md",
            f"{_PM} --plant manipulator --noise 1e-5,1e-3 --adapt-guard sigma"),
    Snippet("fault-table", "docs/faults.md",
            "python scripts/fault_table.py --only faults --workers 2", markdown=True),
    Snippet("fault-cond", "docs/faults.md", "python scripts/fault_table.py --only cond",
            markdown=True),
    Snippet("fault-bounded", "docs/faults.md",
            "python scripts/fault_table.py --only bounded --workers 2", markdown=True),
)


def markers(name: str) -> tuple[str, str]:
    """The start and end markers of block ``name``."""
    return f"<!-- snippet:{name}:start -->", f"<!-- snippet:{name}:end -->"


def settle_kernel() -> str | None:
    """Have the manipulator's compiled step built before the snippets run: loaded from the
    cache, or waited for where another process builds it, or built here (seconds to a
    minute, once per version of its code); None when it is ready, else why not. A snippet's
    ``loop`` row then says ``compiled``, as its block does, and not the state of a build
    that happens to run (the blocks were stale whenever a kernel was being built)."""
    from clfadapt.sim import compiled

    return compiled.available() or compiled.ready(wait=True)


def run_snippet(command: str, *, extra: tuple[str, ...] = (), timeout_s: float = 600.0,
                root: Path = ROOT) -> tuple[str, int]:
    """Run ``command`` (``python SCRIPT ARGS``, SCRIPT relative to ``root``) plus ``extra``
    arguments from a fresh temporary folder; returns (stdout and stderr, as printed; the exit
    code). Raises ValueError for a command that does not start with ``python``."""
    argv = shlex.split(command)
    if len(argv) < 2 or argv[0] != "python":
        raise ValueError(f"a snippet command starts with 'python SCRIPT', got {command!r}")
    env = dict(os.environ, COLUMNS="100", PYTHONUNBUFFERED="1")
    with tempfile.TemporaryDirectory(prefix="clfadapt-snippet-") as tmp:
        p = subprocess.run([sys.executable, str(root / argv[1]), *argv[2:], *extra], cwd=tmp,
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True, timeout=timeout_s)
    return as_typed(p.stdout), p.returncode


def as_typed(output: str) -> str:
    """``output`` with this interpreter's path, where a command prints it in a view command
    (``/path/to/venv/bin/python -m rerun FILE``, :func:`clfadapt.io.outputs.view_command`),
    written ``python`` as the commands are: the pages hold no machine's paths, and the
    ``python`` the reader typed is the one that opens the file."""
    return output.replace(f"{shlex.quote(sys.executable)} -m rerun ", "python -m rerun ")


def render(command: str, output: str, rc: int, markdown: bool = False,
           versions: str | None = None) -> str:
    """The block's body: who wrote it, then the command and its output in one text block (or,
    ``markdown``, a line naming the command and the output as it is), then ``versions`` (the
    :func:`versions_line` it was made with) where its output depends on them."""
    tail = [] if versions is None else [f"*{versions}*", ""]
    if markdown:
        return "\n".join(["", f"<!-- generated by `{GENERATOR}`: do not edit -->",
                          f"Printed by `{command}`:", "", output.strip("\n"), "", *tail])
    lines = [f"$ {command}", *output.rstrip("\n").splitlines()]
    if rc != 0:
        lines.append(f"[exit code {rc}]")
    return "\n".join(["", f"<!-- generated by `{GENERATOR}`: do not edit -->", "```text",
                      *lines, "```", "", *tail])


_MADE_WITH = re.compile(r"^\*(Made with [^*]+)\*$", re.M)


def made_with(block: str) -> str | None:
    """The versions line a block was made with (None: it names none)."""
    m = _MADE_WITH.search(block)
    return None if m is None else m.group(1)


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def skeleton(text: str) -> str:
    """``text`` with every number written ``#`` and every run of spaces one space: what stays
    the same across versions (the rows, their labels and units, the events, the statuses;
    numpy pads ``[[0.965 1.8  ]]`` by the digits it prints)."""
    spaced = re.sub(r"[ \t]+", " ", _NUMBER.sub("#", text))
    return re.sub(r" ?([\[\]]) ?", r"\1", spaced)


def row_labels(text: str) -> list[str]:
    """The rows of a summary as a version-independent outline: each line's label (the text
    before its first run of two or more spaces; the whole line where it has none), numbers
    masked. What a row says can change with a number (a loss above or below a threshold is
    worded differently), its label does not."""
    out = []
    for line in text.splitlines():
        body = line.strip()
        m = re.match(r"^(.*?\S)\s{2,}\S", body)
        out.append(skeleton(m.group(1) if m else body))
    return out


def block_of(text: str, name: str) -> str | None:
    """The body between the markers of ``name`` in ``text``; None if they are not there."""
    start, end = markers(name)
    m = re.search(re.escape(start) + r"(.*?)" + re.escape(end), text, re.S)
    return None if m is None else m.group(1)


def replace_block(text: str, name: str, body: str) -> str:
    """``text`` with the body of block ``name`` replaced; KeyError if it has no such block."""
    start, end = markers(name)
    if block_of(text, name) is None:
        raise KeyError(f"no block {name!r} (markers {start} ... {end})")
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    return head + start + body + end + tail


def update_pages(names: list[str] | None = None, *, root: Path = ROOT,
                 log: object = None) -> list[str]:
    """Run the snippets (all, or those named) and rewrite their blocks in their pages under
    ``root``; returns the names written. A snippet whose exit code is not the one it must have,
    or whose page has no block for it, raises RuntimeError (nothing of it is written)."""
    chosen = [s for s in SNIPPETS if names is None or s.name in names]
    unknown = set(names or ()) - {s.name for s in SNIPPETS}
    if unknown:
        raise KeyError(f"unknown snippet(s): {', '.join(sorted(unknown))}")
    done = []
    if any(s.versions for s in chosen):  # a simulation's loop row: the kernel, built
        settle_kernel()
    for s in chosen:
        page = root / s.page
        text = page.read_text()
        if block_of(text, s.name) is None:
            raise RuntimeError(f"{s.page} has no block {s.name!r}")
        if log is not None:
            print(f"docs_snippets: {s.name}: {s.command}", file=log)  # type: ignore[arg-type]
        out, rc = run_snippet(s.command, root=root)
        if rc != s.rc:
            raise RuntimeError(f"{s.name}: {s.command!r} exited {rc}, expected {s.rc}:\n{out}")
        made = versions_line() if s.versions else None
        page.write_text(replace_block(text, s.name,
                                      render(s.command, out, rc, s.markdown, made)))
        done.append(s.name)
    return done


# ------------------------------------------------------------------- the API reference


def _packages(root: Path) -> list[Path]:
    return sorted(p for p in (root / "clfadapt").iterdir()
                  if p.is_dir() and (p / "__init__.py").is_file())


def _top_modules(root: Path) -> list[str]:
    """The top-level modules with an API page: not ``__init__`` (the index) nor ``__main__``
    (``python -m clfadapt``: the command line's entry, documented in docs/cli.md)."""
    return sorted(p.stem for p in (root / "clfadapt").glob("*.py")
                  if p.stem not in ("__init__", "__main__"))


_ABBREV = ("eq", "eqs", "ref", "refs", "e.g", "i.e", "cf", "fig", "prop", "sec", "vs", "etc")


def summary_of(path: Path) -> str:
    """The first sentence of a module's docstring, on one line (read with :mod:`ast`, nothing
    imported); ``""`` without a docstring. A sentence ends at a full stop outside brackets
    that no abbreviation (``eq.``, ``e.g.``) makes; roles are shown as their last name, and
    ``|`` escaped, so that a markdown table cell shows them as text."""
    import ast

    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    para = " ".join(doc.split("\n\n", 1)[0].split())
    depth, end = 0, len(para)
    for i, ch in enumerate(para):
        depth += (ch in "([{") - (ch in ")]}")
        if ch == "." and depth == 0 and (i + 1 == len(para) or para[i + 1] == " "):
            word = para[:i].rsplit(" ", 1)[-1].lower().lstrip("(")
            if word not in _ABBREV:
                end = i + 1
                break
    text = para[:end]
    text = re.sub(r":[a-z]+:`~?([^`]+)`", lambda g: f"`{g.group(1).rsplit('.', 1)[-1]}`", text)
    return text.replace("``", "`").replace("|", "\\|")


def _module_table(rows: list[tuple[str, str, str]]) -> list[str]:
    """A markdown table of ``(name, link, summary)`` rows."""
    return ["| module | what it holds |", "| --- | --- |",
            *(f"| [`{name}`]({link}) | {summ} |" for name, link, summ in rows), ""]


def api_pages(root: Path = ROOT) -> dict[str, str]:
    """The API reference's pages, ``{path under docs/: text}``: one per subpackage of
    ``clfadapt`` (its docstring, then every module, by mkdocstrings), one per top-level module
    (``clfadapt.errors``) and an index. Derived from the package tree, so that a module or
    subpackage added or moved gets its entry by rerunning :func:`write_api`.

    Each package page and the index open with a table of the modules and the first sentence
    of each docstring (:func:`summary_of`): what a reader on GitHub, who sees the
    mkdocstrings directives (``::: clfadapt...``) as text, can read; the built site renders
    the directives below it."""
    pkgs = _packages(root)
    tops = _top_modules(root)
    pages: dict[str, str] = {}
    index = ["# API reference", "", f"<!-- generated by `{GENERATOR} --api`: do not edit -->", "",
             "Generated from the docstrings by mkdocstrings (python handler): `mkdocs serve` "
             "(the `docs` extra) renders each module's classes and functions. On GitHub the "
             "pages show the modules and their first sentence, and the `::: clfadapt...` "
             "lines are the directives the site renders.", ""]
    for pkg in pkgs:
        mods = sorted(m.stem for m in pkg.glob("*.py") if m.stem != "__init__")
        rows = [(f"clfadapt.{pkg.name}.{m}", f"#clfadapt.{pkg.name}.{m}",
                 summary_of(pkg / f"{m}.py")) for m in mods]
        lines = [f"# clfadapt.{pkg.name}", "", f"<!-- generated by `{GENERATOR} --api` -->", "",
                 *_module_table(rows),
                 f"::: clfadapt.{pkg.name}", "    options:", "      members: false",
                 "      show_root_heading: false", ""]
        lines += [ln for m in mods for ln in (f"::: clfadapt.{pkg.name}.{m}", "")]
        pages[f"api/{pkg.name}.md"] = "\n".join(lines)
        index += [f"## [clfadapt.{pkg.name}]({pkg.name}.md)", "",
                  summary_of(pkg / "__init__.py"), "",
                  *_module_table([(n, f"{pkg.name}.md{a}", s) for n, a, s in rows])]
    for top in tops:
        pages[f"api/{top}.md"] = f"# clfadapt.{top}\n\n::: clfadapt.{top}\n"
        index += [f"## [clfadapt.{top}]({top}.md)", "",
                  summary_of(root / "clfadapt" / f"{top}.py"), ""]
    pages["api/index.md"] = "\n".join(index)
    return pages


def api_nav(root: Path = ROOT, indent: int = 6) -> list[str]:
    """The nav lines (YAML, ``indent`` spaces) of the API pages, index first."""
    pad = " " * indent
    names = [*(p.name for p in _packages(root)),
             *_top_modules(root)]
    return [f"{pad}- api/index.md", *(f"{pad}- clfadapt.{n}: api/{n}.md" for n in names)]


def write_api(root: Path = ROOT) -> list[str]:
    """Write :func:`api_pages` under ``root/docs``, remove API pages of modules that are gone,
    and rewrite the nav lines between :data:`NAV_START` and :data:`NAV_END` of mkdocs.yml;
    returns the pages written. RuntimeError if mkdocs.yml has no such lines."""
    cfg = root / "mkdocs.yml"
    text = cfg.read_text()
    m = re.search(rf"^( *){re.escape(NAV_START)}\n.*?^ *{re.escape(NAV_END)}$", text, re.S | re.M)
    if m is None:
        raise RuntimeError(f"{cfg} has no '{NAV_START}' ... '{NAV_END}' lines in its nav")
    pad = m.group(1)
    block = "\n".join([f"{pad}{NAV_START}", *api_nav(root, len(pad)), f"{pad}{NAV_END}"])
    pages = api_pages(root)
    for old in (root / "docs" / "api").glob("*.md"):
        if f"api/{old.name}" not in pages:
            old.unlink()
    for rel, page in pages.items():
        (root / "docs" / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / "docs" / rel).write_text(page)
    cfg.write_text(text[:m.start()] + block + text[m.end():])
    return sorted(pages)
