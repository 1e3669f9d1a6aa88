"""Sontag's formula, eq. (11): the stable evaluation against the naive one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clfadapt.control.feedback import sontag_feedback, sontag_gain, sontag_gain_naive


def test_stable_matches_naive_where_naive_is_accurate(rng: np.random.Generator) -> None:
    for _ in range(2000):
        a = float(rng.normal() * 10.0)
        beta = float(abs(rng.normal()) * 10.0 + 0.1)
        if a < 0 and beta < 1e-3 * abs(a):
            continue  # the naive form cancels there
        assert sontag_gain(a, beta) == pytest.approx(sontag_gain_naive(a, beta), rel=1e-12)


def test_stable_is_accurate_where_naive_cancels() -> None:
    a, beta = -1.0, 1e-9
    exact = beta / (math.hypot(a, beta) - a)  # ~ beta / (2|a|)
    assert sontag_gain(a, beta) == pytest.approx(5e-10, rel=1e-12)
    assert sontag_gain(a, beta) == pytest.approx(exact, rel=1e-15)
    assert sontag_gain_naive(a, beta) == 0.0  # all digits lost


def test_finite_and_continuous_as_beta_goes_to_zero_with_a_negative() -> None:
    a = -2.0
    betas = np.logspace(-300, 0, 400)
    p = np.array([sontag_gain(a, b) for b in betas])
    assert np.all(np.isfinite(p))
    assert np.all(np.diff(p) > 0)  # monotone in beta, no jumps
    np.testing.assert_allclose(p[:200], betas[:200] / (2 * abs(a)), rtol=1e-12)
    assert sontag_gain(a, 0.0) == 0.0


def test_u_zero_when_beta_zero_and_lgv_u_identity() -> None:
    assert np.all(sontag_feedback(3.0, np.zeros(3)) == 0.0)
    LgV = np.array([0.3, -1.2, 0.5])
    for a in (-5.0, -1e-3, 0.0, 2.0):
        u = sontag_feedback(a, LgV)
        beta = float(LgV @ LgV)
        # L_g V u = -(a + sqrt(a^2 + beta^2)): what gives W' <= -sqrt(a^2 + beta^2)
        assert float(LgV @ u) == pytest.approx(-(a + math.hypot(a, beta)), rel=1e-12)
