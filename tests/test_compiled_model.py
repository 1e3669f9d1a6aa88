"""The compiled step's cheaper paths to the same bits (issue 25, the whole robot's speed): the
controller model's engine stages (``compiled.MODEL_STAGES`` instead of ``mj_step1``), the
reference's path evaluated in the kernel (``governor_compiled.path`` instead of ``full(t)``
rows from Python) and the path check's screen (``ManipulatorView.cond_screen``)."""

from __future__ import annotations

import copy
import types

import mujoco
import numpy as np
import pytest
from compiled_compare import pair, same

from clfadapt import robots
from clfadapt.errors import ConfigurationError
from clfadapt.experiments.real_robot import WHOLE
from clfadapt.run.scenarios import Scenario, run_engine
from clfadapt.sim import compiled
from clfadapt.sim.compiled_abi import IP
from clfadapt.sim.controller_model import perturb_inertia
from clfadapt.sim.references import SCREEN_MARGIN, check_path, parse_reference

TENDON_XML = """<mujoco><worldbody><body><joint name="a" type="hinge"/><geom size=".1"/>
<body pos="0 0 1"><joint name="b" type="hinge"/><geom size=".1"/></body></body></worldbody>
<tendon><fixed name="t"><joint joint="a" coef="1"/><joint joint="b" coef="-1"/></fixed>
</tendon></mujoco>"""


def _view() -> object:
    view = robots.get("manipulator").make_view(None)
    view.reset("home")
    return view


def _stages(m: mujoco.MjModel, d: mujoco.MjData, names: tuple[str, ...]) -> None:
    for name in names:
        getattr(mujoco, name)(m, d)
    mujoco.mj_rne(m, d, 0, d.qfrc_bias)


def _mismatches(names: tuple[str, ...], percent: float, n: int = 300) -> int:
    """States (of n random ones near home, the nominal model off by ``percent``) at which the
    stages ``names`` then mj_rne leave M, the constraint rows or the bias other than
    mj_step1 does (bit for bit)."""
    view = _view()
    m = copy.copy(view.model)
    if percent:
        perturb_inertia(m, percent, 3)
    full, part = mujoco.MjData(m), mujoco.MjData(m)
    rng = np.random.default_rng(7)
    bad = 0
    for _ in range(n):
        q = view.data.qpos + rng.normal(size=m.nq) * 0.02
        v = rng.normal(size=m.nv) * 0.3
        full.qpos[:], full.qvel[:] = q, v
        mujoco.mj_step1(m, full)
        part.qpos[:], part.qvel[:] = q, v
        _stages(m, part, names)
        bad += not (full.nefc == part.nefc and np.array_equal(full.M, part.M)
                    and np.array_equal(full.efc_J, part.efc_J)
                    and np.array_equal(full.qfrc_bias, part.qfrc_bias))
    return bad


@pytest.mark.parametrize("percent", [0.0, 20.0])
def test_the_model_stages_give_step1s_bits(percent: float) -> None:
    assert _mismatches(compiled.MODEL_STAGES, percent) == 0


@pytest.mark.parametrize("drop", ["mj_comVel", "mj_comPos", "mj_makeM"])
def test_a_stage_less_does_not(drop: str) -> None:
    """The comparison can fail: each of these stages feeds what the law reads."""
    names = tuple(s for s in compiled.MODEL_STAGES if s != drop)
    assert _mismatches(names, 20.0, n=20) == 20


def test_the_kernels_stage_addresses() -> None:
    arr = compiled._model_stages(_view())
    names = compiled.MODEL_STAGES
    assert arr.dtype == np.int64 and arr[0] == len(names) and arr.size == len(names) + 2
    assert arr[1:-1].tolist() == [compiled.c_address(n) for n in names]
    assert arr[-1] == compiled.c_address("mj_rne") != 0


def test_a_model_with_a_tendon_gets_step1() -> None:
    """Tendons feed M (armature) and the bias: the stages do not cover such a model."""
    m = mujoco.MjModel.from_xml_string(TENDON_XML)
    assert m.ntendon == 1
    arr = compiled._model_stages(types.SimpleNamespace(model=m))
    assert arr.tolist() == [1, compiled.c_address("mj_step1"), 0]


@pytest.mark.usefixtures("built")
def test_the_whole_robot_told_runs_the_stages_bit_for_bit() -> None:
    """The controller's model (20 % error, payload) through the stages in the kernel, the
    Python loop through mj_step1: the same rows (6 s: the payload at 3 s, the fault at 5)."""
    sc = Scenario(plant="manipulator", **{**WHOLE, "fault_mode": "known", "duration": 6.0,
                                          "rms_window": (0.0, 6.0)})
    same(*pair(sc))


def _prepared_gov(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    seen: list[int] = []
    orig = compiled.prepare

    def spy(*a: object, **k: object) -> compiled.Prepared:
        prep = orig(*a, **k)
        seen.append(int(prep.ip[IP.gov]))
        return prep

    monkeypatch.setattr(compiled, "prepare", spy)
    return seen


@pytest.mark.usefixtures("built")
@pytest.mark.parametrize("ref", ["circle:0.03,0.5", "lissajous:0.02,0.02,0.5,1",
                                 "minjerk:0.03,0.02,1.5"])
def test_the_kernel_evaluates_the_path(ref: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The path in the kernel (IP.gov 2), the rows from Python (0) and the Python loop: the
    same bits (2 s with encoders and the Kalman filter, the ramp of the phase included)."""
    sc = Scenario(plant="manipulator", reference=ref, x0=(0.0, 0.0, 0.0, 0.0),
                  encoder=65536, estimator="kalman", torque_limit=0.5, duration=2.0)
    seen = _prepared_gov(monkeypatch)
    py, cc = pair(sc)
    monkeypatch.setattr(compiled, "_own_path", lambda ref: False)
    rows = run_engine(sc, compiled="wait")
    assert seen == [2, 0]
    same(py, cc)
    same(py, rows)


def test_only_the_shipped_paths_are_evaluated_in_the_kernel() -> None:
    circle = parse_reference("circle:0.03,0.5")
    other = type("Other", (type(circle),), {})(0.03, 0.5)
    assert compiled._own_path(circle) and not compiled._own_path(other)
    assert not compiled._own_path(None)


def test_the_screen_agrees_with_cond_path() -> None:
    view = _view()
    rng = np.random.default_rng(11)
    pts = np.asarray(view.target) + rng.uniform(-0.3, 0.3, size=(50_000, 2))
    exact, fast = view.cond_path(pts), view.cond_screen(pts)
    fin = np.isfinite(exact)
    assert np.array_equal(fin, np.isfinite(fast)) and 0.2 < fin.mean() < 1.0
    assert np.max(np.abs(fast[fin] / exact[fin] - 1.0)) < SCREEN_MARGIN * 1e-3


@pytest.mark.parametrize(("spec", "duration"), [
    ("circle:0.3,0.5", 20.0), ("minjerk:0.1735,0,1", 2.0), ("minjerk:0.3,0,1", 2.0),
    ("circle:0.13,0.5", 20.0), ("lissajous:0.1,0.12,0.5,0.7", 20.0)])
def test_check_path_with_the_screen_says_what_cond_path_says(spec: str,
                                                             duration: float) -> None:
    """The refusal (its sample, its value) or none, with the screen and with cond_path alone
    (a view without the screen): the same words."""
    view = _view()
    bare = types.SimpleNamespace(target=view.target, cond_path=view.cond_path)
    ref = parse_reference(spec)

    def said(v: object) -> str:
        try:
            check_path(ref, duration, 1e-3, v)
        except ConfigurationError as exc:
            return str(exc)
        return ""

    assert said(view) == said(bare)


def test_check_path_refuses_at_the_margin(monkeypatch: pytest.MonkeyPatch) -> None:
    """A screen that puts a sample just inside the margin below cond_max has it checked
    exactly: cond_path's value above cond_max refuses (the screen alone would pass it)."""
    view = _view()
    ref = parse_reference("circle:0.03,0.5")
    cm = 5.0
    inside = cm * (1.0 - 0.5 * SCREEN_MARGIN)

    def screen(pts: np.ndarray) -> np.ndarray:
        out = np.full(len(pts), 1.5)
        out[100] = inside
        return out

    def exact(pts: np.ndarray) -> np.ndarray:
        return np.full(len(pts), cm + 1.0)

    fake = types.SimpleNamespace(target=view.target, cond_path=exact, cond_screen=screen)
    with pytest.raises(ConfigurationError, match=r"at t = 0\.100 s"):
        check_path(ref, 1.0, 1e-3, fake)
    screen_far = types.SimpleNamespace(target=view.target, cond_path=exact,
                                       cond_screen=lambda p: np.full(len(p), 1.5))
    check_path(ref, 1.0, 1e-3, screen_far)  # the screen's values stand where they are far
