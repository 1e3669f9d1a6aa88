"""The torque bound (clfadapt.control.saturation): one validation, one scaling rule."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.control.saturation import TorqueBound, apply_torque_bound
from clfadapt.errors import ConfigurationError, ShapeError


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), [1.0, -2.0], "x"])
def test_a_bound_must_be_positive_and_finite(bad: object) -> None:
    with pytest.raises(ConfigurationError, match="torque bound must be"):
        TorqueBound.parse(bad)  # type: ignore[arg-type]


def test_a_vector_bound_must_fit_the_actuators() -> None:
    with pytest.raises(ShapeError, match="2 entries, expected 3"):
        TorqueBound.parse([1.0, 2.0], k=3)
    assert TorqueBound.parse(None) is None


def test_scaling_keeps_the_direction_and_meets_the_bound(rng: np.random.Generator) -> None:
    for _ in range(100):
        u = rng.normal(scale=5.0, size=3)
        b = rng.uniform(0.5, 3.0, size=3)
        tb = TorqueBound.parse(b, k=3)
        v, sat = apply_torque_bound(u, tb)
        assert sat == bool(np.any(np.abs(u) > b))
        assert np.all(np.abs(v) <= b * (1 + 1e-15))
        if sat:  # the largest ratio sits exactly on its bound; the direction is kept
            assert np.isclose(np.max(np.abs(v) / b), 1.0, rtol=1e-15)
            np.testing.assert_allclose(np.cross(u, v), 0.0, atol=1e-12)
            assert u @ v > 0
        else:
            np.testing.assert_array_equal(v, u)
        fl, sat_f = tb.scale(u.tolist())
        assert sat_f == sat and fl == v.tolist()  # float path == numpy path, bit for bit


def test_scalar_bound_equals_the_same_vector_bound(rng: np.random.Generator) -> None:
    u = rng.normal(scale=4.0, size=3).tolist()
    assert TorqueBound.parse(1.5).scale(u) == TorqueBound.parse([1.5] * 3).scale(u)
    assert TorqueBound.parse(2.0).max() == 2.0 and TorqueBound.parse([1.0, 4.0]).max() == 4.0


def test_a_torque_on_the_bound_is_not_saturated() -> None:
    """'saturated' means the bound scaled tau down: a torque exactly on the bound is left as it
    is and not reported (both the float path and the numpy path)."""
    tau = [0.75, -2.0, 1.25]
    for bound in (2.0, [0.75, 2.0, 1.25], [1.0, 2.0, 2.0]):
        tb = TorqueBound.parse(bound, k=3)
        assert tb.scale(list(tau)) == (tau, False)
        v, sat = apply_torque_bound(np.array(tau), tb)
        assert not sat and v.tolist() == tau
    assert TorqueBound.parse(1.999).scale(list(tau))[1]
    assert apply_torque_bound(np.array(tau), TorqueBound.parse([0.75, 2.0, 1.2]))[1]
