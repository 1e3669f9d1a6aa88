"""The documentation pages: generated blocks are what the code prints, every module has an API
entry, every page is in the navigation.

Bug seen (issue 17): the README's "What you will see" block looked like program output, but
nothing printed it. Now such blocks are written by ``scripts/docs_snippets.py``
(:mod:`clfadapt.io.docsgen`), and these tests rerun the cheap commands and compare.
"""

from __future__ import annotations

import functools
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from clfadapt.io import docsgen as docs

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
_BLOCK = re.compile(r"<!-- snippet:([a-z0-9-]+):start -->")
_PENDING: set[str] = set()  # every nav entry has its page


_LOOP_COMPILED = re.compile(r"^  loop +compiled$", re.M)


@functools.cache
def _settled() -> str | None:
    """The compiled step built (or another process's build of it waited for), once."""
    return docs.settle_kernel()


def _snippet(name: str) -> docs.Snippet:
    (s,) = [s for s in docs.SNIPPETS if s.name == name]
    return s


def _page_block(s: docs.Snippet) -> str:
    block = docs.block_of((ROOT / s.page).read_text(), s.name)
    assert block is not None, f"{s.page} has no block {s.name}"
    return block


def test_replace_block_round_trip_and_errors() -> None:
    start, end = docs.markers("x")
    text = f"head\n{start}\nold\n{end}\ntail\n"
    body = docs.render("python a.py --b", "line 1\nline 2\n", 2)
    new = docs.replace_block(text, "x", body)
    assert new.startswith("head\n") and new.endswith(f"{end}\ntail\n") and "old" not in new
    assert docs.block_of(new, "x") == body
    assert "$ python a.py --b\nline 1\nline 2\n[exit code 2]\n```" in body  # the exit code shows
    assert "[exit code" not in docs.render("python a.py", "ok\n", 0)
    table = docs.render("python t.py", "| a |\n|---|\n| 1 |\n", 0, markdown=True)
    assert "Printed by `python t.py`:\n\n| a |\n|---|\n| 1 |\n" in table and "```" not in table
    with pytest.raises(KeyError, match="no block 'y'"):
        docs.replace_block(text, "y", body)
    with pytest.raises(ValueError, match="starts with 'python SCRIPT'"):
        docs.run_snippet("sims/paper.py --case C1")


def test_every_block_is_a_snippet_and_every_snippet_has_its_block() -> None:
    names = [s.name for s in docs.SNIPPETS]
    assert len(set(names)) == len(names)
    found = {}
    for page in DOCS.rglob("*.md"):
        for name in _BLOCK.findall(page.read_text()):
            found[name] = str(page.relative_to(ROOT))
    assert found == {s.name: s.page for s in docs.SNIPPETS}
    for s in docs.SNIPPETS:  # each block was written from the registered command
        block = _page_block(s)
        if s.markdown:
            assert f"Printed by `{s.command}`:\n" in block, s.name
            continue
        assert f"```text\n$ {s.command}\n" in block, s.name
        assert block.rstrip().endswith(f"[exit code {s.rc}]\n```") == (s.rc != 0), s.name


@pytest.mark.parametrize("name", [s.name for s in docs.SNIPPETS])
def test_the_page_shows_what_the_code_prints(name: str) -> None:
    """Every generated block (about 40 s for all 13): on the versions the block says it was
    made with (its last line), the page must hold exactly what the command prints today; on
    other versions (the oldest pins: the converging tails' small numbers differ, e.g. a final
    |x| of 1.450e-04 against 3.653e-04, and a row's wording can follow a number across a
    threshold) the same rows with the same labels, numbers masked. A block whose output does
    not depend on the versions (a help text, a refusal) names none and is always compared
    exactly."""
    s = _snippet(name)
    block = _page_block(s)
    if _LOOP_COMPILED.search(block):  # the kernel built first: a build in progress in the
        _settled()  # shared cache made the run's loop row its state ("being built")
    out, rc = docs.run_snippet(s.command, timeout_s=300)
    assert rc == s.rc, out
    made = docs.made_with(block)
    assert (made is not None) == s.versions, f"{s.page}: block {name} must name its versions"
    now = docs.versions_line() if s.versions else None
    fresh = docs.render(s.command, out, rc, s.markdown, now)
    stale = f"{s.page} is stale: run python scripts/docs_snippets.py --only {name}"
    if made is None or made == now:
        assert block == fresh, stale
    else:  # made on other versions: the same rows and labels, every number masked
        assert now is not None
        assert docs.row_labels(block.replace(made, "")) == docs.row_labels(
            fresh.replace(now, "")), stale


def test_versions_line_and_skeleton() -> None:
    line = docs.versions_line()
    assert re.fullmatch(r"Made with Python \d+\.\d+\.\d+, mujoco \S+, numpy \S+, "
                        r"rerun-sdk \S+\.", line), line
    body = docs.render("python a.py", "x 1.5e-3 s\n", 0, versions=line)
    assert docs.made_with(body) == line
    assert docs.made_with(docs.render("python a.py", "x\n", 0)) is None
    assert docs.skeleton("final |x|   1.450e-04, t = 5.011 s (motor 1)") == \
        "final |x| #, t = # s (motor #)"
    assert docs.skeleton("[[0.965 1.8  ] [2.9 3.8]]") == docs.skeleton("[[0.965 1.805] [2.9 3.8]]")
    assert docs.skeleton("motor 1 isolated") != docs.skeleton("motor isolated")
    assert docs.row_labels("  final |x|    1.5e-3 m\n  detectability  motor 1 below\nend") == \
        ["final |x|", "detectability", "end"]
    assert docs.row_labels("  a  x\n") != docs.row_labels("  b  x\n")


def test_a_short_run_is_written_as_printed(tmp_path: Path) -> None:
    """The generator on a short run: the block holds the command's own output, line for
    line, as a second, plain subprocess prints it."""
    cmd = "python sims/paper.py --case C2 --no-record"
    out, rc = docs.run_snippet(cmd, extra=("--duration", "0.2"), timeout_s=120)
    plain = subprocess.run([sys.executable, str(ROOT / "sims" / "paper.py"), "--case", "C2",
                            "--no-record", "--duration", "0.2"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=120)
    assert rc == plain.returncode == 0 and out == plain.stdout + plain.stderr
    assert re.search(r"^  status +completed$", out, re.M)
    assert re.search(r"^  dt / duration +0.001 s / 0.2 s$", out, re.M)
    start, end = docs.markers("short")
    page = tmp_path / "p.md"
    page.write_text(f"# p\n\n{start}\n{end}\n")
    page.write_text(docs.replace_block(page.read_text(), "short", docs.render(cmd, out, rc)))
    block = docs.block_of(page.read_text(), "short")
    assert block is not None
    shown = block.split("```text\n", 1)[1].rsplit("```", 1)[0]
    assert shown == f"$ {cmd}\n{out}"


def test_every_fault_example_names_an_engine_plant() -> None:
    """Bug seen: the fault examples left out --plant manipulator (the ODE has no motors)."""
    lines = [ln for page in [ROOT / "README.md", *DOCS.rglob("*.md")]
             for ln in page.read_text().splitlines()
             if "sims/paper.py" in ln and "--fault " in ln]
    assert len(lines) >= 3, lines
    # an engine plant, or a --model arm (its motors are the model's actuators)
    assert all(re.search(r"--plant (manipulator|mujoco)|--model ", ln) for ln in lines), lines


def test_the_api_pages_and_their_nav_are_those_of_the_package_tree() -> None:
    """Every module has its entry (a module added or moved: python scripts/docs_snippets.py
    --api)."""
    for rel, text in docs.api_pages().items():
        assert (DOCS / rel).read_text() == text, f"docs/{rel} is stale"
    assert {f"api/{p.name}" for p in (DOCS / "api").glob("*.md")} == set(docs.api_pages())
    nav = (ROOT / "mkdocs.yml").read_text()
    assert "\n".join(docs.api_nav()) in nav.split(docs.NAV_START, 1)[1].split(docs.NAV_END)[0]
    for pkg in ("control", "io", "sim"):  # by hand: the tree is what the pages name
        page = (DOCS / "api" / f"{pkg}.md").read_text()
        for mod in (ROOT / "clfadapt" / pkg).glob("*.py"):
            if mod.stem != "__init__":
                assert f"::: clfadapt.{pkg}.{mod.stem}\n" in page


def test_write_api_follows_a_moved_module(tmp_path: Path) -> None:
    for f in ("clfadapt/__init__.py", "clfadapt/errors.py", "clfadapt/a/__init__.py",
              "clfadapt/a/x.py", "clfadapt/b/__init__.py", "clfadapt/b/y.py"):
        (tmp_path / f).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / f).write_text('"""doc"""\n')
    (tmp_path / "docs" / "api").mkdir(parents=True)
    (tmp_path / "docs" / "api" / "gone.md").write_text("old\n")
    (tmp_path / "mkdocs.yml").write_text(
        f"nav:\n  - Home: index.md\n  - API:\n      {docs.NAV_START}\n      - old.md\n"
        f"      {docs.NAV_END}\nplugins: []\n")
    written = docs.write_api(tmp_path)
    assert written == ["api/a.md", "api/b.md", "api/errors.md", "api/index.md"]
    assert not (tmp_path / "docs" / "api" / "gone.md").exists()
    assert "::: clfadapt.a.x\n" in (tmp_path / "docs" / "api" / "a.md").read_text()
    cfg = (tmp_path / "mkdocs.yml").read_text()
    assert "old.md" not in cfg and "      - clfadapt.b: api/b.md\n" in cfg
    assert cfg.startswith("nav:\n  - Home: index.md\n") and cfg.endswith("plugins: []\n")
    (tmp_path / "mkdocs.yml").write_text("nav: []\n")
    with pytest.raises(RuntimeError, match="api:start"):
        docs.write_api(tmp_path)


def test_every_page_is_in_the_nav_and_every_nav_entry_exists() -> None:
    yaml = pytest.importorskip("yaml")
    cfg = yaml.safe_load((ROOT / "mkdocs.yml").read_text())

    def entries(nav: object) -> list[str]:
        if isinstance(nav, str):
            return [nav]
        if isinstance(nav, dict):
            return [e for v in nav.values() for e in entries(v)]
        return [e for v in nav for e in entries(v)] if isinstance(nav, list) else []

    nav = entries(cfg["nav"])
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")}
    assert pages - set(nav) == set(), "pages missing from the nav"
    assert set(nav) - pages <= _PENDING, "nav entries without a page"
    assert cfg["theme"]["name"] == "material"
    assert any("mkdocstrings" in (p if isinstance(p, str) else next(iter(p)))
               for p in cfg["plugins"])


def _layout_sections() -> dict[str, set[str]]:
    """The module names (``name.py``) docs/layout.md's tree names under each package."""
    text = (DOCS / "layout.md").read_text()
    tree = text.split("```\nclfadapt/\n", 1)[1].split("```", 1)[0]
    sections: dict[str, set[str]] = {"": set()}
    current = ""
    for line in tree.splitlines():
        m = re.match(r"^  ([a-z_]+)/ ", line + " ")
        if m:
            current = m.group(1)
            sections.setdefault(current, set())
            continue
        if re.match(r"^\S", line):  # models/, sims/, scripts/, tests/: past the package
            current = None
            continue
        if current is None:
            continue
        body = line[4:] if line.startswith("    ") else line[2:]
        if body.startswith(" "):  # a description's continuation line
            continue
        column = body.split("  ", 1)[0]  # the names, before the description
        sections[current].update(re.findall(r"\b([a-z_0-9]+\.py)\b", column))
    return sections


def test_the_layout_page_names_every_module_and_no_other() -> None:
    """Issue 26: layout.md listed 7 modules of run/ under paper/, and had no compiled step,
    no estimator and no identification. Its tree is now checked against the package: each
    package's section names exactly the modules that package has."""
    sections = _layout_sections()
    pkg = ROOT / "clfadapt"
    tree = {"": {p.name for p in pkg.glob("*.py")} - {"__init__.py", "py.typed"}}
    for d in sorted(p for p in pkg.iterdir() if (p / "__init__.py").is_file()):
        tree[d.name] = {p.name for p in d.glob("*.py")} - {"__init__.py"}
    assert set(sections) == set(tree), (set(sections) ^ set(tree))
    for name, mods in tree.items():
        named = sections[name] - {"__init__.py"}
        assert named == mods, (name or "clfadapt", "missing:", sorted(mods - named),
                               "not there:", sorted(named - mods))


@pytest.mark.parametrize(("doc", "first"), [
    ("The uncertain system of eq. (3). Then more.", "The uncertain system of eq. (3)."),
    ("Builds it (imported only to build it. Never at run time). Rest.",
     "Builds it (imported only to build it. Never at run time)."),
    ("One line without a full stop", "One line without a full stop"),
    ("A :class:`~clfadapt.sim.x.Thing` and a | bar, e.g. this. Next.",
     "A `Thing` and a \\| bar, e.g. this."),
    ("First paragraph\nwrapped.\n\nSecond paragraph.", "First paragraph wrapped."),
])
def test_an_api_summary_is_the_docstrings_first_sentence(tmp_path: Path, doc: str,
                                                           first: str) -> None:
    f = tmp_path / "m.py"
    f.write_text(f'"""{doc}"""\n')
    assert docs.summary_of(f) == first
    f.write_text("x = 1\n")
    assert docs.summary_of(f) == ""


def test_the_api_index_reads_without_the_site() -> None:
    """On GitHub the index shows every module and its first sentence (issue 26: the README's
    API links showed raw ``:::`` lines only)."""
    index = (DOCS / "api" / "index.md").read_text()
    for mod in (ROOT / "clfadapt").rglob("*.py"):
        if mod.stem in ("__init__", "__main__") or mod.parent.name == "clfadapt":
            continue
        name = ".".join(mod.relative_to(ROOT).with_suffix("").parts)
        row = next(ln for ln in index.splitlines() if ln.startswith(f"| [`{name}`]"))
        assert len(row.split(" | ")[1]) > 10, row
    assert not any(ln.startswith(":::") for ln in index.splitlines())


def test_a_snippet_waits_for_a_kernel_build_in_progress(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Bug seen (issue 25): while a kernel build ran in the shared cache, the snippets'
    ``loop`` row said "python (the compiled step is being built ...)" and the blocks were
    stale. The blocks that show a compiled run now have the kernel settled first
    (:func:`docs.settle_kernel`): where another process builds it, that build is waited
    for (not a second one started), and the row is compared exactly as before."""
    import threading
    import time

    from clfadapt.sim import compiled

    assert any(_LOOP_COMPILED.search(_page_block(s)) for s in docs.SNIPPETS)
    assert not _LOOP_COMPILED.search(_page_block(_snippet("first-c1-ode")))
    monkeypatch.setenv("CLFADAPT_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(compiled, "_LOADED", [])
    monkeypatch.setattr(compiled, "AWAIT_POLL_S", 0.02)
    (tmp_path / "cache").mkdir()
    lock = Path(compiled.build_lock())
    lock.write_text(f"{os.getppid()} building\n")  # a live process builds it
    built: list[int] = []
    monkeypatch.setattr(compiled, "build", lambda *a, **k: built.append(1))
    monkeypatch.setattr(compiled, "_load", lambda *a: None if lock.exists() else object())
    t = threading.Timer(0.3, lock.unlink)
    t.start()
    t0 = time.monotonic()
    try:
        assert docs.settle_kernel() is None
    finally:
        t.join()
    assert time.monotonic() - t0 >= 0.25 and built == []
