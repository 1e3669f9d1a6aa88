"""The mutant list (scripts/mutation.py) stays applicable: every snippet occurs exactly once in
its file, every mutant changes its file and names test files that exist, names are unique, and
each module of taskspace/, sim/, control/, experiments/sweep*, io/ (outputs, signals,
summary, metrics) and robots/mjcf.py has at least three mutants (issue 19)."""

from __future__ import annotations

import importlib
import re
from collections import Counter
from pathlib import Path

import pytest
from mutants import harness as MU

ROOT = Path(__file__).resolve().parents[1]
# names kept for old imports, with no code of their own (the law is taskspace/law.py)
SHIMS = ("taskspace/controller.py",)


def test_every_mutant_applies_exactly_once() -> None:
    bad = {m.name: MU.count(m, ROOT) for m in MU.MUTANTS if MU.count(m, ROOT) != 1}
    assert not bad, f"stale (0, -1) or ambiguous (> 1) snippets: {bad}"


def test_mutants_are_distinct_and_name_existing_tests() -> None:
    names = Counter(m.name for m in MU.MUTANTS)
    assert [n for n, c in names.items() if c > 1] == []
    for m in MU.MUTANTS:
        assert m.original != m.replacement, m.name
        assert m.tests and all((ROOT / t).is_file() for t in m.tests), m.name
        assert m.description, m.name
    assert len(MU.MUTANTS) >= 150


def _modules() -> list[str]:
    out = []
    for pkg in ("taskspace", "sim", "control"):
        out += [f"{pkg}/{p.name}" for p in sorted((ROOT / "clfadapt" / pkg).glob("*.py"))
                if p.name != "__init__.py" and f"{pkg}/{p.name}" not in SHIMS]
    out += [f"experiments/{p.name}" for p in sorted((ROOT / "clfadapt/experiments")
                                                      .glob("sweep*.py"))]
    out += [f"io/{n}" for n in ("outputs.py", "signals.py", "summary.py", "result.py",
                                "tracking_metrics.py")]
    out += ["robots/mjcf.py"]  # your own robot's reduction (issue 23; checked in issue 28)
    return out


@pytest.mark.parametrize("module", _modules())
def test_each_module_has_three_mutants(module: str) -> None:
    n = sum(m.file == "clfadapt/" + module for m in MU.MUTANTS)
    assert n >= 3, f"{module} has {n} mutants"


def test_the_docs_count_of_mutants_is_the_lists() -> None:
    """docs/mutation.md's "Mutants in all" paragraph: its total and each file's figure are the
    list's, every file of tests/mutants/ with a ``*_MUTANTS`` list named (the total was left at
    561 while the list grew to 986)."""
    text = (ROOT / "docs" / "mutation.md").read_text()
    para = text[text.index("**Mutants in all**"):]
    para = " ".join(para[:para.index("\n\n")].split())
    total = int(re.search(r"files\): (\d+), of them", para).group(1))
    assert total == len(MU.MUTANTS)
    files = {"first round": len(MU.FIRST_ROUND)}
    for path in sorted((ROOT / "tests" / "mutants").glob("*.py")):
        if path.stem in ("__init__", "harness"):
            continue
        mod = importlib.import_module(f"mutants.{path.stem}")
        rows = [v for k, v in vars(mod).items() if k.endswith("_MUTANTS")
                and isinstance(v, (list, tuple))]
        if rows:
            files[f"`{path.name}`"] = sum(len(v) for v in rows)
    said = {k: int(v) for k, v in re.findall(r"(first round|`\w+\.py`) (\d+)", para)}
    assert said == files
    assert sum(said.values()) == total
