"""Reference trajectories (clfadapt.sim.references): what each promises, the spec parser, the
workspace check, and the command line's one-line errors before any file is written."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.run.scenarios import Scenario, make_view
from clfadapt.sim.references import (
    REFERENCE_COND_MAX,
    Circle,
    Lissajous,
    MinJerk,
    check_path,
    parse_reference,
)

ROOT = Path(__file__).resolve().parents[1]
SPECS = ["circle:0.03,0.5", "circle:2,1", "lissajous:0.03,0.02,0.5,0.3", "minjerk:0.04,-0.03,2"]


@pytest.mark.parametrize("spec", SPECS)
def test_starts_at_home_at_rest_and_is_smooth(spec: str) -> None:
    ref = parse_reference(spec)
    assert ref is not None and ref.spec == spec
    np.testing.assert_array_equal(ref.full(0.0), np.zeros(6))
    h = 1e-4
    t = np.arange(0.0, 6.0, h)
    S = ref.sample(t)
    np.testing.assert_array_equal(S, np.array([ref.full(x) for x in t]))  # the same numbers
    np.testing.assert_array_equal(S[::1000, :4], np.array([ref.at(x) for x in t[::1000]]))
    for k in (0, 2):  # velocity and acceleration are the derivatives
        d = (S[2:, k:k + 2] - S[:-2, k:k + 2]) / (2 * h)
        scale = np.max(np.abs(S[:, k + 2:k + 4]))
        # h * jerk at most (the min-jerk profile's jerk jumps at 0 and T)
        assert np.max(np.abs(d - S[1:-1, k + 2:k + 4])) < 1e-3 * scale
    # continuous acceleration: no jump larger than what its rate allows over one step
    jump = np.max(np.abs(np.diff(S[:, 4:], axis=0)))
    assert jump < 1e-3 * np.max(np.abs(S[:, 4:]))


def test_circle_passes_through_home_with_radius_R_and_period_1_over_F() -> None:
    ref = Circle(0.03, 0.5)
    t = np.linspace(0.0, 10.0, 5001)
    S = ref.sample(t)
    np.testing.assert_allclose(np.hypot(S[:, 0] + 0.03, S[:, 1]), 0.03, atol=1e-15)
    after = t >= 2.0  # the ramp is the first period
    speed = np.hypot(S[after, 2], S[after, 3])
    np.testing.assert_allclose(speed, 2 * np.pi * 0.5 * 0.03, rtol=1e-12)
    np.testing.assert_allclose(ref.full(2.0)[:2], ref.full(4.0)[:2], atol=1e-15)
    assert np.all(np.diff(np.hypot(S[t <= 2.0, 2], S[t <= 2.0, 3])) >= -1e-15)  # ramps up


def test_minjerk_reaches_the_goal_at_T_and_holds() -> None:
    ref = MinJerk(0.04, -0.03, 2.0)
    np.testing.assert_allclose(ref.full(2.0), [0.04, -0.03, 0, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(ref.full(7.5), [0.04, -0.03, 0, 0, 0, 0], atol=0)
    np.testing.assert_allclose(ref.full(1.0)[:2], [0.02, -0.015], atol=1e-15)  # halfway


def test_lissajous_axes_have_their_own_frequency() -> None:
    ref = Lissajous(0.03, 0.02, 0.5, 0.25)
    assert ref.full(5.0)[0] == pytest.approx(0.0, abs=1e-15)  # x: whole turns after the ramp
    assert abs(ref.full(5.0)[1]) == pytest.approx(0.02, rel=1e-12)  # y: a quarter off


@pytest.mark.parametrize(("spec", "match"), [
    ("square:1,2", "unknown reference 'square:1,2'"),
    ("pointy", "unknown reference"),
    ("circle", "malformed reference 'circle': expected circle:R,F with 2 finite numbers"),
    ("circle:1", "expected circle:R,F with 2 finite numbers"),
    ("circle:1,2,3", "expected circle:R,F with 2 finite numbers"),
    ("circle:a,1", "malformed reference 'circle:a,1': expected circle:R,F with numbers"),
    ("circle:inf,1", "finite numbers"),
    ("circle:0,1", "R must be positive, got 0"),
    ("circle:-0.03,1", "R must be positive, got -0.03"),
    ("circle:0.03,0", "F must be positive, got 0"),
    ("circle:0.03,-2", "F must be positive"),
    ("lissajous:0.03,0.02,0.5", "expected lissajous:AX,AY,FX,FY with 4 finite numbers"),
    ("lissajous:0.03,0.02,0.5,0", "FY must be positive"),
    ("minjerk:0.04,-0.03,0", "T must be positive"),
    ("minjerk:0.04,,2", "malformed reference"),
])
def test_bad_specs_are_rejected(spec: str, match: str) -> None:
    with pytest.raises(ConfigurationError, match=match):
        parse_reference(spec)
    with pytest.raises(ConfigurationError, match=match):
        Scenario(reference=spec).validate()


def test_point_is_no_reference() -> None:
    assert parse_reference("point") is None and parse_reference(None) is None


def test_cond_path_equals_cond_at(rng: np.random.Generator) -> None:
    view = make_view("manipulator")
    pts = rng.uniform(-0.25, 0.25, (400, 2))
    fast = view.cond_path(pts)
    slow = np.array([view.cond_at(p) for p in pts])
    np.testing.assert_array_equal(np.isfinite(fast), np.isfinite(slow))
    ok = np.isfinite(slow)
    assert ok.sum() > 100
    np.testing.assert_allclose(fast[ok], slow[ok], rtol=1e-12)


def test_the_whole_path_is_checked() -> None:
    view = make_view("manipulator")
    check_path(parse_reference("circle:0.05,1"), 20.0, 1e-3, view)  # fine
    with pytest.raises(ConfigurationError, match=r"'circle:0.3,0.5' leaves the workspace "
                                                 r"at t = \d"):
        check_path(parse_reference("circle:0.3,0.5"), 20.0, 1e-3, view)
    with pytest.raises(ConfigurationError, match=r"comes near a singularity at t = .*: "
                                                 rf"cond\(J\) = .* > {REFERENCE_COND_MAX:g}"):
        check_path(parse_reference("minjerk:0.1735,0,1"), 2.0, 1e-3, view)  # cond 6 at the end
    # the far side of this circle is reached only after the first second
    check_path(parse_reference("circle:0.13,0.5"), 1.0, 1e-3, view)
    with pytest.raises(ConfigurationError, match="leaves the workspace"):
        check_path(parse_reference("minjerk:0.3,0,1"), 2.0, 1e-3, view)
    check_path(parse_reference("circle:30,1"), 20.0, 1e-3, make_view("mujoco"))  # no limits
    Scenario(plant="ode", reference="circle:30,1").check_reference()


def _paper_main():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("paper_cli", ROOT / "sims" / "paper.py")
    mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod.main


@pytest.mark.parametrize(("args", "match"), [
    (["--reference", "spiral:1"], "unknown reference 'spiral:1'"),
    (["--reference", "circle:0,0.5"], "R must be positive"),
    (["--reference", "circle:0.03,0"], "F must be positive"),
    (["--reference", "circle:0.03,x"], "malformed reference"),
    (["--reference", "circle:0.3,0.5"], "leaves the workspace"),
    (["--reference", "lissajous:0.12,0.12,0.5,0.7"], "leaves the workspace at t = 2.4"),
    (["--reference", "minjerk:0.1735,0,1"], "comes near a singularity"),
    (["--reference", "minjerk:0.2,0.2,1"], "leaves the workspace"),
])
def test_the_command_line_rejects_bad_references_before_any_file(
    args: list[str], match: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    main = _paper_main()
    code = main(["--case", "all", "--plant", "ode,manipulator", *args,
                 "--npz", str(tmp_path / "r.npz")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("paper.py: error: ") and match in err
    assert len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_the_real_command_line_tracks_and_writes_x_ref(tmp_path: Path) -> None:
    out = tmp_path / "c.npz"
    p = subprocess.run([sys.executable, str(ROOT / "sims" / "paper.py"), "--plant",
                        "manipulator", "--reference", "circle:0.03,0.5", "--x0", "0,0,0,0",
                        "--duration", "1", "--no-record", "--npz", str(out)],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert re.search(r"^  case / plant +C1 / manipulator$", p.stdout, re.M)  # the same layout
    assert re.search(r"^  reference +circle:0.03,0.5$", p.stdout, re.M)
    assert "(t >= 0.5 s)" in p.stdout and "|Chat - C| at end" in p.stdout
    with np.load(out) as z:
        assert z["x_ref"].shape == (1001, 4) and z["x"].shape == (1001, 4)
        np.testing.assert_array_equal(z["x"][0], 0.0)
    bad = subprocess.run([sys.executable, str(ROOT / "sims" / "paper.py"), "--reference",
                          "circle:-1,1"], capture_output=True, text=True, timeout=300,
                         cwd=tmp_path)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.strip() == ("paper.py: error: reference 'circle:-1,1': R must be "
                                  "positive, got -1")
