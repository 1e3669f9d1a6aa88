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


# -- the plant's kinematics copied, the connects' rows by mj_jac (helper wr25c) ------------------

def _plan_mismatches(percent: float, n: int = 300, shift: float = 0.0,
                     payload: float = 0.5) -> tuple[int, int]:
    """(states at which the copied kinematics differ from the model's own mj_kinematics, states
    at which M, the connects' rows or the bias of the kernel's plan (the plant's kinematics
    copied, :data:`compiled.MODEL_STAGES_ON_COPY`, mj_jac twice per connect, mj_rne) differ
    from mj_step1's), of n random states near home; the nominal model off by ``percent``, the
    plant carrying ``payload`` kg on its EE, the nominal's first link ``shift`` m longer."""
    view = _view()
    pm = view.model
    ee = pm.body("end_effector").id
    pm.body_mass[ee] += payload
    mujoco.mj_setConst(pm, mujoco.MjData(pm))
    m = copy.copy(pm)
    m.body_mass[ee] -= payload
    if percent:
        perturb_inertia(m, percent, 3)
    m.body_pos[m.body("chain_1_distal").id, 0] += shift
    mujoco.mj_setConst(m, mujoco.MjData(m))
    pd, full, part = view.data, mujoco.MjData(m), mujoco.MjData(m)
    rng = np.random.default_rng(11)
    kin_bad = bad = 0
    nv, neq = m.nv, m.neq
    a, b = np.zeros((3, nv)), np.zeros((3, nv))
    for _ in range(n):
        q = view.data.qpos + rng.normal(size=m.nq) * 0.02
        v = rng.normal(size=m.nv) * 0.3
        pd.qpos[:], pd.qvel[:] = q, v
        mujoco.mj_step1(pm, pd)
        full.qpos[:], full.qvel[:] = q, v
        mujoco.mj_step1(m, full)
        part.qpos[:], part.qvel[:] = q, v
        for name in compiled._KINEMATICS:
            getattr(part, name)[:] = getattr(pd, name)
        kin_bad += not all(np.array_equal(getattr(part, k), getattr(full, k))
                           for k in compiled._KINEMATICS)
        for name in compiled.MODEL_STAGES_ON_COPY:
            getattr(mujoco, name)(m, part)
        rows = np.zeros((3 * neq, nv))
        for e in range(neq):
            s1, s2 = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
            mujoco.mj_jac(m, part, a, None, part.site_xpos[s1], int(m.site_bodyid[s1]))
            mujoco.mj_jac(m, part, b, None, part.site_xpos[s2], int(m.site_bodyid[s2]))
            rows[3 * e:3 * e + 3] = a - b
        mujoco.mj_rne(m, part, 0, part.qfrc_bias)
        bad += not (np.array_equal(full.M, part.M)
                    and rows.tobytes() == full.efc_J[:3 * neq * nv].tobytes()
                    and np.array_equal(full.qfrc_bias, part.qfrc_bias))
    return kin_bad, bad


@pytest.mark.parametrize("percent", [0.0, 20.0])
def test_the_plants_kinematics_and_the_connects_rows_give_step1s_bits(percent: float) -> None:
    """Model error and a payload change masses and inertias only: the plant's kinematics of
    the same qpos are the model's, and its connects' rows by mj_jac are mj_step1's."""
    assert _plan_mismatches(percent) == (0, 0)


def test_another_geometry_is_not_copied() -> None:
    """The comparison can fail: a model whose link is 1 mm longer has other kinematics (so
    :func:`compiled._model_plan` copies only where the geometry is the same bytes)."""
    kin_bad, bad = _plan_mismatches(20.0, n=20, shift=1e-3)
    assert kin_bad == 20 and bad == 20


def _plan(percent: float = 20.0, shift: float = 0.0, inactive: bool = False) -> list[int]:
    view = _view()
    m = copy.copy(view.model)
    perturb_inertia(m, percent, 3)
    m.body_pos[m.body("chain_1_distal").id, 0] += shift
    nominal = type(view)(m, mujoco.MjData(m), cond_max=view.cond_max)
    if inactive:
        nominal.data.eq_active[0] = 0
    nominal.data.qpos[:] = view.data.qpos
    return compiled._model_plan(nominal, view)[0].tolist()


def test_the_plan_of_the_manipulators_model() -> None:
    """Its layout: the three stages and mj_rne, the copies of what mj_kinematics writes (plant
    -> model, their sizes), the three connects (mj_jac, the buffers, site / body pairs)."""
    plan = _plan()
    names = compiled.MODEL_STAGES_ON_COPY
    assert plan[0] == len(names)
    assert plan[1:1 + len(names)] == [compiled.c_address(n) for n in names]
    assert plan[1 + len(names)] == compiled.c_address("mj_rne")
    b = 2 + len(names)
    assert plan[b] == len(compiled._KINEMATICS)
    view = _view()
    sizes = [getattr(view.data, n).size for n in compiled._KINEMATICS]
    assert plan[b + 3:b + 3 * plan[b] + 1:3] == sizes
    j = b + 1 + 3 * plan[b]
    assert plan[j] == 3 and plan[j + 1] == compiled.c_address("mj_jac")
    sites = view.model.eq_obj1id.tolist()
    bodies = [int(view.model.site_bodyid[s]) for s in sites]
    assert plan[j + 5:j + 4 + 4 * 3:4] == bodies
    assert len(plan) == j + 4 + 4 * 3


def test_the_plan_falls_back_where_it_must() -> None:
    """Another geometry: the stages with mj_kinematics, no copy, no connects of its own; a
    connect switched off: the copy, but mj_collision and mj_makeConstraint run (its rows are
    not in efc_J, and the others move up)."""
    view = _view()
    base = compiled._model_stages(view).tolist()
    assert _plan(shift=1e-3) == [*base, 0, 0]
    off = _plan(inactive=True)
    names = tuple(n for n in compiled.MODEL_STAGES if n != "mj_kinematics")
    assert off[:len(names) + 1] == [len(names), *(compiled.c_address(n) for n in names)]
    assert off[len(names) + 2] == len(compiled._KINEMATICS) and off[-1] == 0


@pytest.mark.usefixtures("built")
def test_the_whole_robot_detecting_runs_the_plan_bit_for_bit(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The real-robot table's row (detecting, with the identification of C) through the plan
    in the kernel (copies and connects on), against the Python loop: the same rows (6 s)."""
    seen: list[list[int]] = []
    orig = compiled._model_plan

    def spy(nview: object, view: object) -> tuple[np.ndarray, tuple[object, ...]]:
        out = orig(nview, view)
        seen.append(out[0].tolist())
        return out

    monkeypatch.setattr(compiled, "_model_plan", spy)
    sc = Scenario(plant="manipulator", **{**WHOLE, "duration": 6.0, "rms_window": (0.0, 6.0)})
    py, cc = pair(sc)
    assert seen and seen[0][0] == len(compiled.MODEL_STAGES_ON_COPY) and seen[0][-16] == 3
    same(py, cc)


# -- the detector's slab that leaves a polygon as it is (helper wr25c) ---------------------------

def test_a_slab_that_keeps_every_vertex_skips_its_clips() -> None:
    """``detect_compiled._inside`` says True exactly where the slab's two clips give the
    polygon back bit for bit (random polygons, slabs that cut it or not, NaN bounds)."""
    from clfadapt.taskspace import detect_compiled as dc

    rng = np.random.default_rng(5)
    w = 1 + 2 * 64
    seen = {True: 0, False: 0}
    for _ in range(3000):
        n = int(rng.integers(3, 12))
        ang = np.sort(rng.uniform(0.0, 2.0 * np.pi, n))
        r = rng.uniform(0.5, 1.0)
        ds = np.zeros(3 * w)
        ds[0] = n
        ds[1:1 + 2 * n:2] = r * np.cos(ang)
        ds[2:2 + 2 * n:2] = r * np.sin(ang)
        th = rng.uniform(0.0, 2.0 * np.pi)
        ux, uy = float(np.cos(th)), float(np.sin(th))
        c = float(rng.normal() * 0.3)
        wd = float(rng.choice([rng.uniform(0.2, 0.8), rng.uniform(1.0, 2.0), np.nan]))
        hi, nlo = c + wd, -(c - wd)
        inside = dc._inside(ds, 0, ux, uy, hi, nlo)
        before = ds[:w].copy()
        dc._clip(ds, 0, w, ux, uy, hi)
        dc._clip(ds, w, 0, -ux, -uy, nlo)
        if inside:
            assert ds[:w].tobytes() == before.tobytes()
        seen[inside] += 1
    assert seen[True] > 300 and seen[False] > 300
