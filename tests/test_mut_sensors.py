"""Sensors and the controller's model pinned by hand (issue 19): the encoder rounds to the
nearest count (both signs), the velocity filter uses the time between samples, the noise is
the documented stream row by row across blocks, and the model error's per-body factors are
the documented stream applied to each body's mass and all three moments."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from clfadapt.run.scenarios import make_view
from clfadapt.robots.planar_pm import planar_pm_fk
from clfadapt.sim.controller_model import NominalModel, perturb_inertia
from clfadapt.sim.sensors import EncoderSensor, GaussianNoise


def _sensor(tau: float = 0.02) -> EncoderSensor:
    view = make_view("manipulator")
    view.reset("home")
    return EncoderSensor(view, 1024, tau=tau)


@pytest.mark.parametrize("frac", [0.9, 0.4, -0.6, -0.45, 0.51])
def test_the_encoder_rounds_each_joint_to_the_nearest_count(frac: float) -> None:
    """qpos = (n + frac) dq reads as count round-half-away... by hand: 0.9 -> n + 1,
    0.4 -> n, -0.6 -> n - 1, -0.45 -> n, 0.51 -> n + 1 (n = 3 on each joint; the sign of the
    reading is that of the joint's, not truncated towards zero)."""
    s = _sensor()
    dq = 2.0 * math.pi / 1024
    by_hand = {0.9: 1, 0.4: 0, -0.6: -1, -0.45: 0, 0.51: 1}[frac]
    qpos = s.view.data.qpos
    counts = []
    for i, a in enumerate(s._qadr):
        n = (3, -5, 7)[i]
        qpos[a] = (n + frac) * dq
        counts.append(n + by_hand)
    bases, l1, l2 = s._geom
    q = [c * dq - o for c, o in zip(counts, s._off, strict=True)]
    expect = planar_pm_fk(q, bases, l1, l2, s._home)
    assert s.position() == pytest.approx(expect, abs=1e-13)


def test_the_velocity_filter_uses_the_time_between_samples() -> None:
    """v_k = v_{k-1} + h / (tau + h) ((p_k - p_{k-1}) / h - v_{k-1}) with h = t_k - t_{k-1}
    (2.5 ms and 0.5 ms here, not the stated dt of 1 ms), by hand over three samples."""
    s = _sensor(tau=0.02)
    qpos = s.view.data.qpos
    a = s._qadr
    times = (0.0, 2.5e-3, 3e-3)
    ps, vs = [], []
    for k, t in enumerate(times):
        for i, adr in enumerate(a):
            qpos[adr] = float(s.view.data.qpos[adr]) + (0.01, -0.02, 0.015)[i] * k
        x1x, x1y, vx, vy = s.measure(t, 0.0, 0.0, 0.0, 0.0)
        ps.append((x1x, x1y))
        vs.append((vx, vy))
    v = np.zeros(2)
    for k in (1, 2):
        h = times[k] - times[k - 1]
        v = v + h / (0.02 + h) * ((np.array(ps[k]) - np.array(ps[k - 1])) / h - v)
        np.testing.assert_allclose(vs[k], v, rtol=1e-12, atol=1e-15)
    assert vs[0] == (0.0, 0.0)
    assert np.all(np.abs(vs[2]) > 0.0)


def test_a_repeated_sample_time_keeps_the_velocity_at_zero_and_reset_forgets() -> None:
    s = _sensor()
    s.measure(0.0, 0, 0, 0, 0)
    s.view.data.qpos[s._qadr[0]] += 0.05
    assert s.measure(0.0, 0, 0, 0, 0)[2:] == (0.0, 0.0)
    s.reset()
    assert s.measure(1e-3, 0, 0, 0, 0)[2:] == (0.0, 0.0)


@pytest.mark.parametrize("block", [1, 3, 4096])
def test_the_noise_is_row_i_of_its_seeded_stream(block: int) -> None:
    """Sample i adds row i of default_rng(seed).standard_normal((n, 4)), scaled by (P, P, V,
    V), whatever the block size."""
    g = GaussianNoise(2e-3, 5e-2, seed=11, block=block)
    got = np.array([g.measure(0.0, 1.0, -1.0, 0.5, 0.25) for _ in range(10)])
    z = np.random.default_rng(11).standard_normal((10, 4)) * [2e-3, 2e-3, 5e-2, 5e-2]
    np.testing.assert_allclose(got - [1.0, -1.0, 0.5, 0.25], z, rtol=1e-12, atol=1e-15)
    assert g.noise_level() == (2e-3, 5e-2)


def test_the_model_error_factors_are_their_stream_per_body() -> None:
    """f = default_rng([seed, 1]).uniform(1 - p, 1 + p, (nbody - 1, 2)); body b's mass times
    f[b, 0] and each of its three moments times f[b, 1]; the world body untouched."""
    view = make_view("manipulator")
    ref = view.model
    m = copy.copy(ref)
    f = perturb_inertia(m, 15.0, 9)
    expect = np.random.default_rng([9, 1]).uniform(0.85, 1.15, size=(ref.nbody - 1, 2))
    np.testing.assert_array_equal(f, expect)
    np.testing.assert_allclose(m.body_mass[1:], ref.body_mass[1:] * expect[:, 0], rtol=1e-15)
    for b in range(1, ref.nbody):
        np.testing.assert_allclose(m.body_inertia[b], ref.body_inertia[b] * expect[b - 1, 1],
                                   rtol=1e-15)
    assert m.body_mass[0] == ref.body_mass[0]
    np.testing.assert_array_equal(m.body_inertia[0], ref.body_inertia[0])
    # the noise of the same seed is another stream
    assert not np.allclose(np.random.default_rng(9).uniform(0.85, 1.15, size=4),
                           expect.reshape(-1)[:4])
    # the simple EE body's mass reaches M through dof_M0 (mj_setConst)
    j = ref.nbody - 1
    if abs(expect[j - 1, 0] - 1.0) > 1e-3 and ref.body_simple[j]:
        assert not np.allclose(m.dof_M0, ref.dof_M0)


def test_the_nominal_copy_uses_the_seed_and_percent() -> None:
    view = make_view("manipulator")
    a = NominalModel.copy_of(view, 10.0, 3)
    expect = np.random.default_rng([3, 1]).uniform(0.9, 1.1, size=(view.model.nbody - 1, 2))
    np.testing.assert_allclose(a.nominal.model.body_mass[1:],
                               view.model.body_mass[1:] * expect[:, 0], rtol=1e-15)
    b = NominalModel.copy_of(view, 0.0, 3)
    np.testing.assert_array_equal(b.nominal.model.body_mass, view.model.body_mass)
    assert math.isclose(float(a.nominal.model.body_mass[0]), float(view.model.body_mass[0]))
