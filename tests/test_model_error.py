"""The controller's own model (clfadapt.sim.controller_model) and the payload it does not see
(clfadapt.sim.payload)."""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.paper.deltas import ConstantDelta
from clfadapt.run.scenarios import Scenario, make_view, run_engine
from clfadapt.sim.controller_model import NominalModel, perturb_inertia
from clfadapt.sim.payload import Payload, parse_payload
from clfadapt.sim.stages import HiddenForce

FIELDS = ("x", "tau", "c_hat", "V", "W", "a", "beta")


def _at_offset(view: object, d: tuple[float, float] = (0.03, -0.01)) -> None:
    view.reset("home")  # type: ignore[attr-defined]
    view.set_task_state(view.home_position() + np.array(d), np.array([0.02, -0.01]))  # type: ignore[attr-defined]


@pytest.mark.parametrize("plant", ["manipulator", "mujoco"])
def test_payload_adds_its_mass_to_the_plant_only(plant: str) -> None:
    """M_true = M_nominal + KG I from the pick-up on; the nominal copy keeps M_nominal."""
    view = make_view(plant)
    nominal = NominalModel.copy_of(view)
    sync = nominal.hot()
    body = int(view.model.dof_bodyid[view.ee_dofs[0]])
    stage = Payload(HiddenForce(np.eye(2), ConstantDelta(np.zeros(2))), view.model, body, 0.7,
                    1.0).hot()
    _at_offset(view)
    mujoco.mj_step1(view.model, view.data)
    stage(0.5, 0.0, 0.0, 0.0, 0.0, view.state())  # before T: nothing
    mujoco.mj_step1(view.model, view.data)
    M0 = view.state().M.copy()
    np.testing.assert_array_equal(sync().M, M0)
    stage(1.0, 0.0, 0.0, 0.0, 0.0, view.state())  # the pick-up
    mujoco.mj_step1(view.model, view.data)
    np.testing.assert_allclose(view.state().M, M0 + 0.7 * np.eye(2), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(sync().M, M0)  # the controller's model does not see it


def test_body_mass_alone_does_not_reach_the_simple_ee_body() -> None:
    """Why the payload calls mj_setConst: the EE body has only slides (body_simple = 2) and its
    mass matrix entries are the constants dof_M0; body_mass alone changes nothing."""
    view = make_view("manipulator")
    body = int(view.model.dof_bodyid[view.ee_dofs[0]])
    assert int(view.model.body_simple[body]) == 2
    _at_offset(view)
    mujoco.mj_step1(view.model, view.data)
    M0 = view.state().M.copy()
    view.model.body_mass[body] += 1.0
    mujoco.mj_step1(view.model, view.data)
    np.testing.assert_array_equal(view.state().M, M0)
    mujoco.mj_setConst(view.model, mujoco.MjData(view.model))
    mujoco.mj_step1(view.model, view.data)
    np.testing.assert_allclose(view.state().M - M0, np.eye(2), atol=1e-12)


def test_payload_run_equals_the_ideal_run_until_the_pick_up() -> None:
    """The nominal copy is exact (same bits as reading the plant) and the payload acts from the
    step after T on; its final error stays at the ideal run's level."""
    ideal = run_engine(Scenario(plant="manipulator", duration=30.0))
    res = run_engine(Scenario(plant="manipulator", duration=30.0, payload=(1.0, 5.0)))
    k = 5001  # samples 0..5000 (t <= T) come from states before the payload acts
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(res, f)[:k], getattr(ideal, f)[:k], err_msg=f)
        assert not np.array_equal(getattr(res, f)[k + 1:], getattr(ideal, f)[k + 1:]), f
    x1 = np.linalg.norm(res.x[:, :2], axis=1)
    assert x1[k:].max() <= x1[k - 1] * 1.001  # picked up at matched velocity: no jump
    # measured: 2.7e-6 m (ideal run 1.1e-6 m) over the last second
    assert np.mean(x1[-1000:]) < 1e-5
    assert res.meta["payload"] == "1 kg at 5 s"


def test_model_error_draws_and_bounds_the_mass_matrix(rng: np.random.Generator) -> None:
    view = make_view("manipulator")
    a, b, c = (copy.copy(view.model) for _ in range(3))
    fa, fb, fc = perturb_inertia(a, 20, 4), perturb_inertia(b, 20, 4), perturb_inertia(c, 20, 5)
    np.testing.assert_array_equal(fa, fb)
    assert not np.array_equal(fa, fc)
    assert np.all((fa >= 0.8) & (fa <= 1.2)) and fa.shape == (view.model.nbody - 1, 2)
    np.testing.assert_allclose(a.body_mass[1:], view.model.body_mass[1:] * fa[:, 0])
    assert a.body_mass[0] == view.model.body_mass[0]
    # M is a sum of link terms scaled by factors in [0.8, 1.2] plus the exact armature:
    # the nominal M lies between 0.8 and 1.2 times the true one (in the matrix order)
    nominal = NominalModel.copy_of(view, 20, 4)
    sync = nominal.hot()
    for _ in range(10):
        _at_offset(view, tuple(rng.uniform(-0.06, 0.06, 2)))
        mujoco.mj_step1(view.model, view.data)
        Mt = view.state().M.copy()
        Mn = sync().M
        L = np.linalg.cholesky(Mt)
        ev = np.linalg.eigvalsh(np.linalg.solve(L, np.linalg.solve(L, Mn).T))
        assert 0.8 - 1e-9 <= ev.min() and ev.max() <= 1.2 + 1e-9
        assert not np.allclose(Mn, Mt, rtol=1e-3)


def test_model_error_final_error_is_bounded() -> None:
    """Measured over seeds 0-2 and P = 5..50 %: |X1| over the last second 1.1-2.1e-6 m, the
    ideal run's 1.1e-6 m. M, J and bias enter the law through w = M^-1 v2 and L_f V; at rest
    X2 = 0 and the mismatch terms (M_n - M) X2' and the Coriolis bias vanish, so the
    equilibrium is kept, and the law's direction J M_n^-1 v2 stays a descent direction while
    M_n^-1 M has a positive symmetric part (here: eigenvalues in [1 - P, 1 + P])."""
    res = run_engine(Scenario(plant="manipulator", duration=30.0, model_error=30.0, seed=0))
    assert res.completed
    assert res.meta["model_error"] == 30.0
    assert np.mean(np.linalg.norm(res.x[-1000:, :2], axis=1)) < 1e-5


def test_bad_payload_and_model_error_specs() -> None:
    assert parse_payload("0.25@3") == (0.25, 3.0)
    for spec, match in (("-1@2", "payload mass must be >= 0 kg"), ("1@-2", "time must be >= 0"),
                        ("1", "malformed payload"), ("a@1", "malformed payload"),
                        ("1@nan", "malformed payload")):
        with pytest.raises(ConfigurationError, match=match):
            parse_payload(spec)
    with pytest.raises(ConfigurationError, match=r"in \[0, 100\) percent"):
        perturb_inertia(copy.copy(make_view("mujoco").model), 100, 0)
    with pytest.raises(ConfigurationError, match="needs an engine plant"):
        Scenario(model_error=5).validate()
