"""The uncurated mutation sample (scripts/mutation_uncurated.py, tests/mutants/uncurated.py):
the draw is seeded and deterministic, the competence filter skips only what cannot change
behaviour, the test files per module are the ones that name it, and the tool is pinned.

CI does not install the ``mutation`` extra (the sample is a benchmark run by hand), so these
tests need only the project's code; where cosmic-ray is installed, the tool's own enumeration
is checked too (an import check that chooses what to assert, never a skip)."""

from __future__ import annotations

import importlib.util
import re
import tomllib
from pathlib import Path

from mutants import uncurated as UC

ROOT = Path(__file__).resolve().parents[1]


def _population(k: int) -> list[UC.ToolMutant]:
    return [UC.ToolMutant("clfadapt/sim/buffers.py", f"core/Op{i % 3}", i, i + 1, 0)
            for i in range(k)]


def _fake_mutate(m: UC.ToolMutant, root: Path) -> tuple[str, str | None]:
    """Every fifth mutant does not compile, every seventh only touches a hint."""
    original = "from __future__ import annotations\ndef f(x: int | None) -> int:\n    return 1\n"
    if m.occurrence % 5 == 0:
        return original, original.replace("return 1", "return (")
    if m.occurrence % 7 == 0:
        return original, original.replace("int | None", "int & None")
    return original, original.replace("return 1", f"return {m.occurrence + 2}")


def test_the_draw_is_seeded_deterministic_and_skips_only_incompetent_mutants() -> None:
    pop = _population(200)
    a, skipped_a = UC.draw(pop, 40, seed=28, mutate=_fake_mutate)
    b, skipped_b = UC.draw(list(reversed(pop)), 40, seed=28, mutate=_fake_mutate)
    assert a == b and skipped_a == skipped_b  # the population's order does not matter
    assert len(a) == 40 and len(set(a)) == 40
    assert all(m.occurrence % 5 and m.occurrence % 7 for m in a)
    assert set(skipped_a) <= {"syntax", "same-ast"} and sum(skipped_a.values()) > 0
    c, _ = UC.draw(pop, 40, seed=29, mutate=_fake_mutate)
    assert c != a  # another seed, another sample
    whole, _ = UC.draw(pop, 1000, seed=28, mutate=_fake_mutate)  # more than there are
    competent = [m for m in pop if m.occurrence % 5 and m.occurrence % 7]
    assert sorted(whole, key=lambda m: m.occurrence) == competent


def test_competence() -> None:
    fut = "from __future__ import annotations\n"
    src = "def f(x: int | None, n: int = 1) -> list[int]:\n    y: int | None = x\n    return [n]\n"
    assert UC.competence(fut + src, None) == "not-applied"
    assert UC.competence(fut + src, fut + src.replace("return [n]", "return [n")) == "syntax"
    # a hint is never evaluated under the future import: equivalent by construction
    assert UC.competence(fut + src, fut + src.replace("int | None", "int & None")) == "same-ast"
    assert UC.competence(fut + src, fut + src.replace("-> list[int]", "-> list[1]")) == "same-ast"
    # without it the hint is evaluated at definition (int & None raises): not skipped
    assert UC.competence(src, src.replace("x: int | None,", "x: int & None,")) == "ok"
    assert UC.competence(fut + src, fut + src.replace("n: int = 1", "n: int = 2")) == "ok"
    assert UC.competence(fut + src, fut + src.replace("x\n", "-x\n")) == "ok"


def test_diff_line() -> None:
    assert UC.diff_line("a = 1\nb = x + y\n", "a = 1\nb = x - y\n") == "`b = x + y` -> `b = x - y`"


def test_the_test_files_of_a_module_are_those_that_name_it() -> None:
    got = UC.tests_for("clfadapt/sim/buffers.py", ROOT)
    pat = re.compile(r"clfadapt\.sim\.buffers\b|from clfadapt\.sim import [^#\n]*\bbuffers\b"
                     r"|clfadapt/sim/buffers\.py")
    want = sorted(f"tests/{p.name}" for p in (ROOT / "tests").glob("test_*.py")
                  if pat.search(p.read_text(encoding="utf-8"))
                  and f"tests/{p.name}" not in UC.EXCLUDED_TESTS)
    assert got == want and got
    for f in ("clfadapt/taskspace/law.py", "clfadapt/sim/buffers.py"):
        assert not set(UC.EXCLUDED_TESTS) & set(UC.tests_for(f, ROOT))
    # a module that no test names gets the test files of the modules that import it
    abi = UC.tests_for("clfadapt/sim/compiled_abi.py", ROOT)
    assert abi and set(abi) <= {f"tests/{p.name}" for p in (ROOT / "tests").glob("test_*.py")}


def test_the_targets_are_the_issues_modules() -> None:
    files = UC.target_files(ROOT)
    assert "clfadapt/io/metrics.py" in files
    assert not [f for f in files if f.startswith("clfadapt/io/") and f != "clfadapt/io/metrics.py"]
    for d in ("taskspace", "sim", "run"):
        assert sorted(f for f in files if f.startswith(f"clfadapt/{d}/")) == sorted(
            str(p.relative_to(ROOT)) for p in (ROOT / "clfadapt" / d).glob("*.py"))


def test_the_tool_is_pinned_and_its_enumeration_is_deterministic() -> None:
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    pins = [r for r in extras["mutation"] if r.startswith("cosmic-ray")]
    assert len(pins) == 1 and re.fullmatch(r"cosmic-ray==\d+(\.\d+)+", pins[0])
    if importlib.util.find_spec("cosmic_ray") is None:
        return  # the extra is not installed (CI): the checks above are all that can run
    assert UC.tool_version() == pins[0].split("==")[1]
    files = ["clfadapt/sim/buffers.py"]
    first = UC.enumerate_mutants(files, ROOT)
    assert len(first) > 0 and first == UC.enumerate_mutants(files, ROOT)
    a, _ = UC.draw(first, 5, seed=28, root=ROOT)
    b, _ = UC.draw(UC.enumerate_mutants(files, ROOT), 5, seed=28, root=ROOT)
    assert a == b and len(a) == 5
    for m in a:
        original, mutated = UC.mutated_source(m, ROOT)
        assert mutated is not None and mutated != original
        assert UC.competence(original, mutated) == "ok"


def test_the_scripts_list_is_the_same_sample_twice(capsys) -> None:
    """``--list`` for one module with a fixed seed: the same mutants, with their diffs and test
    files, on two calls (and the sample's size); without the tool, the script says what is
    missing instead of a traceback."""
    import importlib.util as iu

    spec = iu.spec_from_file_location("mutation_uncurated", ROOT / "scripts" /
                                      "mutation_uncurated.py")
    assert spec is not None and spec.loader is not None
    script = iu.module_from_spec(spec)
    spec.loader.exec_module(script)
    args = ["--list", "--target", "clfadapt/sim/buffers.py", "-n", "4", "--seed", "7"]
    if importlib.util.find_spec("cosmic_ray") is None:
        assert script.main(args) == 2
        assert "pip install -e .[mutation]" in capsys.readouterr().err
        return
    outs = []
    for _ in range(2):
        assert script.main(args) == 0
        outs.append(capsys.readouterr().out)
    assert outs[0] == outs[1]
    rows = outs[0].strip().splitlines()[1:]
    assert len(rows) == 4
    assert all(r.startswith("sim/buffers.py#") and "test_hot_path.py" in r for r in rows)


def test_without_the_tool_the_script_names_the_extra(capsys, monkeypatch) -> None:
    import importlib.util as iu

    spec = iu.spec_from_file_location("mutation_uncurated_absent", ROOT / "scripts" /
                                      "mutation_uncurated.py")
    assert spec is not None and spec.loader is not None
    script = iu.module_from_spec(spec)
    spec.loader.exec_module(script)
    real = iu.find_spec
    monkeypatch.setattr(iu, "find_spec",
                        lambda name, *a, **k: None if name == "cosmic_ray" else real(name, *a, **k))
    assert script.main(["--list", "--target", "clfadapt/sim/buffers.py"]) == 2
    assert "pip install -e .[mutation]" in capsys.readouterr().err
