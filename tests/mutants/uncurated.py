"""Mutation testing that nobody curates: cosmic-ray's operators generate the mutants, a seeded
random draw picks the sample, and the project's runner (:mod:`.harness`) applies each to a
temporary copy of the repository and runs the tests that name its module.

Against the curated list (``harness.MUTANTS``, every mutant written by hand for a bug that
matters), this measures the tests on bugs that nobody chose: every operator of cosmic-ray's
``core`` provider (binary, comparison and unary operators, ``and``/``or``, ``True``/``False``,
``break``/``continue``, numbers +- 1, exception types, removed decorators, zero-iteration loops)
at every position the tool finds in the modules of :data:`TARGETS`.

- **Enumeration** (:func:`enumerate_mutants`): cosmic-ray's own walk (``cosmic_ray.ast``,
  ``Operator.mutation_positions``), the same order as ``cosmic-ray init``; a mutant is
  ``(file, operator, occurrence)``, its id ``file#operator#occurrence``.
- **The draw** (:func:`draw`): the population sorted by id, shuffled by
  ``random.Random(seed)``; the first ``n`` that are *competent* are the sample. Skipped on the
  way (and counted): a mutant whose code does not compile, and one whose code has the same
  Python AST as the original once annotations are dropped in a module with
  ``from __future__ import annotations`` (there the tool mutates ``X | None`` into
  ``X & None`` in a hint that is never evaluated: equivalent by construction). No mutant is
  chosen or dropped by hand.
- **The tests** (:func:`tests_for`): every ``tests/test_*.py`` that imports or names the
  module (``clfadapt.sim.buffers``, ``from clfadapt.sim import buffers``, or the path
  ``clfadapt/sim/buffers.py``); for a module that no test names, the test files of the
  modules of ``clfadapt/`` that import it. ``tests/test_mutation_list.py`` (it fails on any
  edit of a curated snippet, which is not a test of behaviour) and
  ``tests/test_mutation_uncurated.py`` (it names modules as examples) are left out.
- **The run** (:func:`run_sample`): first a control run of the union of those files on an
  unmutated copy (it must pass; its per-file times come from pytest's junit XML); then each
  mutant with its files fastest first (``pytest -x``) and a timeout of
  ``TIMEOUT_FACTOR`` x the control time of its files + ``TIMEOUT_SLACK_S``. A timeout thus
  only happens where the same files passed unmutated in a third of the time or less, and it
  counts as killed (the mutant hangs or slows the tests by more than 3x); it is reported apart.
"""

from __future__ import annotations

import ast
import difflib
import json
import random
import re
import shutil
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from . import harness as MU

ROOT = MU.ROOT
# the modules the issue names (issue 28): taskspace/, sim/, io/metrics.py and run/
TARGETS = ("clfadapt/taskspace", "clfadapt/sim", "clfadapt/io/metrics.py", "clfadapt/run")
DEFAULT_SEED = 28
DEFAULT_N = 50
TIMEOUT_FACTOR = 3.0
TIMEOUT_SLACK_S = 30.0
EXCLUDED_TESTS = ("tests/test_mutation_list.py", "tests/test_mutation_uncurated.py")
TOOL = "cosmic-ray"
# beside harness.COPIED: what the selected tests read besides the package (test_readme.py checks
# the README's pages against mkdocs.yml's nav; others read the pins and the CI script)
EXTRA_COPIED = ("mkdocs.yml", "constraints", ".ci")


@dataclass(frozen=True)
class ToolMutant:
    """One mutant of the tool: ``operator`` applied at its ``occurrence``-th position."""

    file: str  # relative to the root, e.g. clfadapt/sim/buffers.py
    operator: str  # e.g. core/NumberReplacer
    occurrence: int
    line: int
    col: int

    @property
    def id(self) -> str:
        return f"{self.file.removeprefix('clfadapt/')}#{self.operator.removeprefix('core/')}" \
               f"#{self.occurrence}"


@dataclass
class UncuratedOutcome:
    id: str
    file: str
    line: int
    operator: str
    diff: str
    status: str  # killed / survived / timeout / error
    killed_by: str | None = None
    seconds: float = 0.0
    timeout_s: float = 0.0
    tests: list[str] = field(default_factory=list)
    detail: str = ""


# -- the tool -----------------------------------------------------------------------------------
def tool_version() -> str:
    from importlib.metadata import version

    return version("cosmic-ray")


def operators() -> list[tuple[str, Any]]:
    """Every operator of cosmic-ray that takes no arguments, by name (the tool's order)."""
    import cosmic_ray.plugins as plugins

    out = []
    for name in plugins.operator_names():
        cls = plugins.get_operator(name)
        if not cls.arguments():  # VariableReplacer / VariableInserter need a configuration
            out.append((name, cls()))
    return out


def target_files(root: Path = ROOT, targets: Sequence[str] = TARGETS) -> list[str]:
    files: list[str] = []
    for t in targets:
        p = root / t
        if p.is_dir():
            files += sorted(str(f.relative_to(root)) for f in p.glob("*.py"))
        elif p.is_file():
            files.append(t)
    return files


def enumerate_mutants(files: Sequence[str], root: Path = ROOT) -> list[ToolMutant]:
    """Every mutant the tool makes in ``files``, sorted by id (file, operator, occurrence)."""
    from cosmic_ray.ast import ast_nodes, get_ast_from_path

    ops = operators()
    out: list[ToolMutant] = []
    for f in files:
        nodes = list(ast_nodes(get_ast_from_path(root / f)))
        for name, op in ops:
            occ = 0
            for node in nodes:
                for (line, col), _end in op.mutation_positions(node):
                    out.append(ToolMutant(f, name, occ, line, col))
                    occ += 1
    out.sort(key=lambda m: (m.file, m.operator, m.occurrence))
    return out


def mutated_source(m: ToolMutant, root: Path = ROOT) -> tuple[str, str | None]:
    """(original, mutated) text of the mutant's file; mutated is None if nothing applied."""
    import cosmic_ray.plugins as plugins
    from cosmic_ray.mutating import mutate_code

    original = (root / m.file).read_text(encoding="utf-8")
    return original, mutate_code(original, plugins.get_operator(m.operator)(), m.occurrence)


def _strip_annotations(tree: ast.AST) -> str:
    for node in ast.walk(tree):
        if isinstance(node, ast.arg):
            node.annotation = None
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            node.returns = None
        elif isinstance(node, ast.AnnAssign):
            node.annotation = ast.Constant(None)
    return ast.dump(tree)


_FUTURE = re.compile(r"^from __future__ import [^\n]*\bannotations\b", re.MULTILINE)


def competence(original: str, mutated: str | None) -> str:
    """``ok``, or why the mutant is skipped: ``not-applied``, ``syntax`` (does not compile),
    ``same-ast`` (identical AST, annotations dropped where they are never evaluated)."""
    if mutated is None:
        return "not-applied"
    try:
        new = ast.parse(mutated)
    except SyntaxError:
        return "syntax"
    old = ast.parse(original)
    if _FUTURE.search(original):
        if _strip_annotations(old) == _strip_annotations(new):
            return "same-ast"
    elif ast.dump(old) == ast.dump(new):
        return "same-ast"
    return "ok"


def diff_line(original: str, mutated: str) -> str:
    """The changed line(s), ``- old`` / ``+ new``, stripped."""
    a, b = original.splitlines(), mutated.splitlines()
    rem, add = [], []
    for ln in difflib.unified_diff(a, b, lineterm="", n=0):
        if ln.startswith("---") or ln.startswith("+++") or ln.startswith("@@"):
            continue
        if ln.startswith("-"):
            rem.append(ln[1:].strip())
        elif ln.startswith("+"):
            add.append(ln[1:].strip())
    return f"`{' / '.join(rem)}` -> `{' / '.join(add)}`"


def draw(population: Sequence[ToolMutant], n: int, seed: int, root: Path = ROOT,
         mutate: Callable[[ToolMutant, Path], tuple[str, str | None]] | None = None,
         ) -> tuple[list[ToolMutant], dict[str, int]]:
    """The first ``n`` competent mutants of the population shuffled by ``seed``, and the
    number skipped per reason. ``mutate`` (default :func:`mutated_source`) gives a mutant's
    original and mutated text."""
    mutate = mutated_source if mutate is None else mutate
    order = sorted(population, key=lambda m: (m.file, m.operator, m.occurrence))
    random.Random(seed).shuffle(order)
    picked: list[ToolMutant] = []
    skipped: dict[str, int] = {}
    for m in order:
        if len(picked) >= n:
            break
        original, mutated = mutate(m, root)
        why = competence(original, mutated)
        if why == "ok":
            picked.append(m)
        else:
            skipped[why] = skipped.get(why, 0) + 1
    return picked, skipped


# -- the tests per module -----------------------------------------------------------------------
def _module_patterns(file: str) -> re.Pattern[str]:
    mod = file.removesuffix(".py").replace("/", ".")
    pkg, _, name = mod.rpartition(".")
    return re.compile(rf"\b{re.escape(mod)}\b|from {re.escape(pkg)} import [^#\n]*\b"
                      rf"{re.escape(name)}\b|\b{re.escape(file)}\b")


def _naming(file: str, candidates: Sequence[Path], root: Path) -> list[str]:
    pat = _module_patterns(file)
    return sorted(str(p.relative_to(root)) for p in candidates
                  if pat.search(p.read_text(encoding="utf-8")))


def tests_for(file: str, root: Path = ROOT) -> list[str]:
    """The test files that import or name ``file``'s module (see the module docstring)."""
    tests = [p for p in sorted((root / "tests").glob("test_*.py"))
             if str(p.relative_to(root)) not in EXCLUDED_TESTS]
    direct = _naming(file, tests, root)
    if direct:
        return direct
    importers = [f for f in _naming(file, sorted((root / "clfadapt").rglob("*.py")), root)
                 if f != file]
    return sorted({t for imp in importers for t in _naming(imp, tests, root)})


# -- running ------------------------------------------------------------------------------------
def copy_tree(root: Path, dest: Path) -> None:
    """:func:`harness.copy_tree` and :data:`EXTRA_COPIED`."""
    MU.copy_tree(root, dest)
    for name in EXTRA_COPIED:
        src = root / name
        if src.is_dir():
            shutil.copytree(src, dest / name, symlinks=True)
        elif src.is_file():
            shutil.copy2(src, dest / name)


def control_times(files: Sequence[str], root: Path = ROOT, timeout_s: float = 3600.0,
                  ) -> tuple[str, str | None, float, dict[str, float]]:
    """The files once on an unmutated copy: (status, first failure, seconds, seconds per
    file from the junit XML)."""
    with tempfile.TemporaryDirectory(prefix="mutant-uncurated-control-") as tmp:
        copy = Path(tmp)
        copy_tree(root, copy)
        xml = copy / "control.xml"
        status, _, log, secs = MU.run_pytest(copy, files, timeout_s,
                                             pytest_args=("--junitxml", str(xml)))
        per: dict[str, float] = dict.fromkeys(files, 0.0)
        if xml.is_file():
            for case in ET.parse(xml).getroot().iter("testcase"):
                cls = case.get("classname", "")  # tests.test_x or tests.test_x.TestClass
                parts = cls.split(".")
                for k in range(len(parts), 0, -1):
                    f = "/".join(parts[:k]) + ".py"
                    if f in per:
                        per[f] += float(case.get("time", 0.0))
                        break
    return status, MU.first_failure(log), secs, per


def run_one(m: ToolMutant, tests: Sequence[str], timeout_s: float, root: Path = ROOT,
            ) -> UncuratedOutcome:
    original, mutated = mutated_source(m, root)
    out = UncuratedOutcome(m.id, m.file, m.line, m.operator, "", "error", tests=list(tests),
                           timeout_s=round(timeout_s, 1))
    if mutated is None:
        out.detail = "the tool applied nothing"
        return out
    out.diff = diff_line(original, mutated)
    if not tests:
        out.status, out.detail = "survived", "no test file names the module or an importer"
        return out
    with tempfile.TemporaryDirectory(prefix="mutant-uncurated-") as tmp:
        copy = Path(tmp)
        copy_tree(root, copy)
        (copy / m.file).write_text(mutated, encoding="utf-8")
        status, rc, log, secs = MU.run_pytest(copy, tests, timeout_s)
    out.seconds = round(secs, 1)
    if status == "timeout":
        out.status = "timeout"
    elif status == "passed":
        out.status = "survived"
    elif rc in (1, 2):
        out.status, out.killed_by = "killed", MU.first_failure(log)
        if out.killed_by is None:
            out.detail = log.strip().splitlines()[-1] if log.strip() else ""
    else:
        out.status = "error"
        out.detail = f"pytest exit {rc}: " + " | ".join(log.strip().splitlines()[-3:])
    return out


def run_sample(sample: Sequence[ToolMutant], root: Path = ROOT,
               report: Callable[[str], None] = print, control: bool = True,
               ) -> tuple[list[UncuratedOutcome], dict[str, Any]]:
    """Control run, then every mutant of ``sample`` (see the module docstring)."""
    tests = {f: tests_for(f, root) for f in sorted({m.file for m in sample})}
    union = sorted({t for ts in tests.values() for t in ts})
    info: dict[str, Any] = {"control_files": union}
    per: dict[str, float] = {}
    if control and union:
        status, failed, secs, per = control_times(union, root)
        info.update(control_status=status, control_s=round(secs, 1),
                    control_per_file={k: round(v, 2) for k, v in per.items()})
        if status != "passed":
            raise RuntimeError(f"the unmutated tests do not pass ({status}: {failed})")
        report(f"control run: {len(union)} files pass unmutated ({secs:.0f} s)")
    outcomes = []
    for m in sample:
        files = sorted(tests[m.file], key=lambda t: (per.get(t, 0.0), t))  # fastest first
        budget = TIMEOUT_FACTOR * sum(per.get(t, 0.0) for t in files) + TIMEOUT_SLACK_S
        if not per:
            budget = 600.0
        o = run_one(m, files, budget, root)
        outcomes.append(o)
        report(f"{o.status:8s} {o.id:48s} {o.seconds:6.1f} s  {o.killed_by or o.detail}")
    return outcomes, info


def score(outcomes: Sequence[UncuratedOutcome], equivalent: Sequence[str] = ()) -> dict:
    """Killed (a timeout counts as killed) among those run; also with ``equivalent`` ids
    left out of the denominator."""
    c = {s: sum(o.status == s for o in outcomes) for s in ("killed", "survived", "timeout",
                                                            "error")}
    ran = c["killed"] + c["survived"] + c["timeout"]
    dead = c["killed"] + c["timeout"]
    eq = sum(o.status == "survived" and o.id in equivalent for o in outcomes)
    return {"counts": c, "ran": ran, "killed_pct": round(100 * dead / ran, 1) if ran else None,
            "equivalent": eq,
            "killed_pct_without_equivalent":
                round(100 * dead / (ran - eq), 1) if ran - eq else None,
            "survivors": [o.id for o in outcomes if o.status == "survived"]}


def format_table(outcomes: Sequence[UncuratedOutcome], equivalent: Sequence[str] = ()) -> str:
    s = score(outcomes, equivalent)
    c = s["counts"]
    lines = [f"{c['killed']} killed, {c['timeout']} timed out (counted killed), "
             f"{c['survived']} survived of {s['ran']} run: {s['killed_pct']}% killed "
             f"({s['killed_pct_without_equivalent']}% with the {s['equivalent']} equivalent "
             f"left out); {c['error']} errors", "",
             "| mutant | file:line | operator | diff | status | killed by |",
             "|---|---|---|---|---|---|"]
    for o in outcomes:
        diff = o.diff.replace("|", "\\|")
        lines.append(f"| {o.id} | {o.file.removeprefix('clfadapt/')}:{o.line} | "
                     f"{o.operator.removeprefix('core/')} | {diff} | {o.status} | "
                     f"{o.killed_by or o.detail} |")
    return "\n".join(lines)


def write_json(path: Path, outcomes: Sequence[UncuratedOutcome], extra: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({**extra, **score(outcomes),
                                "mutants": [asdict(o) for o in outcomes]}, indent=2) + "\n")
