"""The robustness table (clfadapt.experiments.robustness, scripts/robustness.py)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from clfadapt.experiments import robustness

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "robustness.py"


def test_situations_cover_every_remedy() -> None:
    rows = robustness.situations()
    remedies = {(s, r) for s, r, _, _ in rows}
    assert len(remedies) == len(rows) == 1 + 9 + 4 + 1 + 1 + 2
    for k in (1, 2, 3):
        for mode in ("none", "known", "detect"):
            assert (f"motor {k} off at 2 s", f"fault mode {mode}") in remedies
    noise = [r for r in rows if "noise" in r[2]]
    assert [r[2]["adapt_guard"] for r in noise] == list(robustness.GUARDS)
    assert all(r[3] == 2.0 for r in noise)
    assert {r[2]["law"] for r in rows if "torque_limit" in r[2]} == {"prop1", "prop1-bounded"}


def test_a_detect_row_reports_the_detection() -> None:
    sit = next(s for s in robustness.situations() if s[1] == "fault mode detect")
    row = robustness.run_situation((sit, 2.5))
    assert row["status"] == "completed" and row["duration_s"] == 2.5
    assert row["detected_motor"] == 1 and 2.0 <= row["detection_s"] < 2.1
    assert row["false_alarms"] == 0
    assert row["settle_x1_2pct_s"] is None  # 2.5 s is too short to settle
    assert 20.0 < row["x1_end_mm"] < 60.0 and row["peak_tau"] > 0 and row["max_chat_fro"] > 0
    ideal = robustness.run_situation((robustness.situations()[0], 2.5))
    assert ideal["detection_s"] is None and ideal["detected_motor"] is None


def test_update_readme_between_markers(tmp_path: Path) -> None:
    p = tmp_path / "R.md"
    p.write_text(f"head\n{robustness.START}\nold\n{robustness.END}\ntail\n")
    assert robustness.update_readme(p, ["| a |", "|---|"], "cmd")
    text = p.read_text()
    assert "old" not in text and "| a |" in text and "`cmd`" in text
    assert text.startswith("head\n") and text.endswith("tail\n")
    q = tmp_path / "Q.md"
    q.write_text("no markers\n")
    assert not robustness.update_readme(q, ["x"], "cmd") and q.read_text() == "no markers\n"


def test_the_readme_holds_the_generated_table() -> None:
    text = (ROOT / "docs" / "robustness.md").read_text()
    block = text.split(robustness.START, 1)[1].split(robustness.END, 1)[0]
    lines = [ln for ln in block.splitlines() if ln.startswith("| ")]
    assert len(lines) == 1 + len(robustness.situations())  # header + one row per situation
    assert "scripts/robustness.py --readme docs/robustness.md" in block


def _run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True,
                          timeout=120, cwd=cwd)


@pytest.mark.parametrize("args", [["--duration", "-1"], ["--duration", "x"],
                                  ["--workers", "0"], ["--readme", "/nonexistent/R.md"],
                                  ["--bogus"]])
def test_bad_arguments_exit_2_with_one_line(args: list[str]) -> None:
    p = _run(*args)
    assert p.returncode == 2 and p.stdout == ""
    assert len(p.stderr.strip().splitlines()) == 1 and "robustness.py: error" in p.stderr


def test_script_writes_json_and_readme(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text(f"x\n{robustness.START}\n{robustness.END}\n")
    out = tmp_path / "r.json"
    p = _run("--duration", "2.2", "--workers", "2", "--json", str(out), "--readme", str(readme))
    assert p.returncode == 0, p.stderr
    rows = json.loads(out.read_text())
    assert len(rows) == len(robustness.situations())
    assert all(r["status"] == "completed" for r in rows)
    assert [r["duration_s"] for r in rows if r["remedy"].startswith("guard")] == [4.4] * 4
    assert all(math.isfinite(r["x1_end_mm"]) for r in rows)
    assert "--duration 2.2" in readme.read_text() and readme.read_text().count("| noise") == 4
