"""The task-space Kalman filter against independent references: a plain time-varying Kalman
filter iterated to convergence, simulated double integrators with known noise (consistency
of the error with the stated covariance), and exact recovery without noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from clfadapt.errors import ConfigurationError
from clfadapt.taskspace.estimator import KALMAN_SETTLE, TaskSpaceKalman, bandwidth_q

DT = 1e-3
GAUSS = (1e-5, 1e-3)  # --noise 1e-5,1e-3
ENC = (4.9e-6, 9.6e-5)  # about the encoder at 65536 counts (its velocity is not used)
SENSORS = [(GAUSS, True), (ENC, False)]


def simulate(kf: TaskSpaceKalman, n: int, rng: np.random.Generator, *, d0=(0.0, 0.0),
             q: float = 0.0, noise: tuple[float, float] | None = None, x0=(0.0, 0.0, 0.0, 0.0),
             accel=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``accel(t)``: the known input per axis on the time grid (arrays or scalars).

    Truth and estimates of a double integrator per axis, stepped as the filter's model
    says (semi-implicit Euler): v+ = v + dt (a + d), p+ = p + dt v+, d+ = d + w,
    Var w = q dt (the truth by cumulative sums). Returns truth (n, 3, 2) [p, v, d],
    estimate (n, 3, 2), measured (n, 2, 2)."""
    sp, sv = kf.noise if noise is None else noise
    t = np.arange(n) * DT
    a = np.zeros((n, 2)) if accel is None else np.column_stack(
        [np.broadcast_to(c, t.shape) for c in accel(t)])
    w = rng.standard_normal((n, 2)) * math.sqrt(q * DT)
    d = np.asarray(d0, float) + np.vstack((np.zeros(2), np.cumsum(w[:-1], axis=0)))
    v = np.asarray(x0[2:], float) + np.vstack((np.zeros(2), DT * np.cumsum(a + d, axis=0)[:-1]))
    p = np.asarray(x0[:2], float) + np.vstack((np.zeros(2), DT * np.cumsum(v[1:], axis=0)))
    nz = rng.standard_normal((n, 4))
    z1 = p + sp * nz[:, :2]
    z2 = v + sv * nz[:, 2:]
    a_prev = np.vstack((np.zeros(2), a[:-1]))
    rows = np.hstack((z1, z2, a_prev)).tolist()
    step, dist = kf.step, kf.disturbance
    out = [(*step(*r), *dist()) for r in rows]
    e = np.array(out)
    est = np.stack((e[:, 0:2], e[:, 2:4], e[:, 4:6]), axis=1)
    return np.stack((p, v, d), axis=1), est, np.stack((z1, z2), axis=1)


def plain_kf_gain(dt: float, noise, velocity_measured: bool, q: float) -> np.ndarray:
    """The time-varying Kalman filter's gain, iterated from a large prior until it stops
    changing (textbook predict/update, no Riccati solver)."""
    F = np.array([[1.0, dt, dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    Q = np.zeros((3, 3))
    Q[2, 2] = q * dt
    if velocity_measured:
        H = np.eye(3)[:2]
        R = np.diag(np.square(noise))
    else:
        H = np.eye(3)[:1]
        R = np.array([[noise[0] ** 2]])
    P = np.diag([1e-2, 1e-1, 1e1])
    K_old = np.zeros((3, H.shape[0]))
    for _ in range(200_000):
        K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
        P = F @ ((np.eye(3) - K @ H) @ P) @ F.T + Q
        P = 0.5 * (P + P.T)
        if np.max(np.abs(K - K_old) / (np.abs(K) + 1e-300)) < 1e-13:
            break
        K_old = K
    return K


@pytest.mark.parametrize(("noise", "vel"), SENSORS)
def test_gain_is_the_limit_of_the_time_varying_filter(noise, vel):
    kf = TaskSpaceKalman(DT, noise, velocity_measured=vel)
    K = plain_kf_gain(DT, noise, vel, kf.q)
    np.testing.assert_allclose(kf.gain.K, K, rtol=1e-6)


@pytest.mark.parametrize(("noise", "vel"), SENSORS)
def test_error_is_consistent_with_the_stated_covariance(noise, vel):
    """NEES on samples 200 apart (the error forgets in ~25 ms: independent samples) is
    chi-square; the error std per state matches std() within 5 %."""
    kf = TaskSpaceKalman(DT, noise, velocity_measured=vel)
    n, skip = 40_000, 500
    truth, est, _ = simulate(kf, n, np.random.default_rng(1), q=kf.q,
                             accel=lambda t: (0.3 * np.sin(3 * t), -0.2 * np.cos(2 * t)))
    e = (truth - est)[skip:]  # (n', 3, 2)
    Pinv = np.linalg.inv(kf.gain.P_post)
    thin = e[::200]
    nees = np.einsum("nia,ij,nja->", thin, Pinv, thin)
    dof = 3 * thin.shape[0] * 2
    lo, hi = stats.chi2.ppf([5e-4, 1 - 5e-4], dof)
    assert lo < nees < hi, (nees / dof, lo / dof, hi / dof)
    std = np.sqrt(np.mean(e ** 2, axis=(0, 2)))
    np.testing.assert_allclose(std, kf.std(), rtol=0.05)


@pytest.mark.parametrize(("noise", "vel"), SENSORS)
def test_measurement_noise_part_matches_noise_cov(noise, vel):
    """With a constant true d (no process noise) the error is the measurement noise's part
    alone: its std and its correlation at the detector's lag match noise_cov/noise_autocov."""
    kf = TaskSpaceKalman(DT, noise, velocity_measured=vel)
    truth, est, _ = simulate(kf, 40_000, np.random.default_rng(2), d0=(0.1, -0.05))
    e = (truth - est)[2000:, 2, :]  # d error, both axes
    S = kf.noise_cov()
    np.testing.assert_allclose(np.sqrt(np.mean(e ** 2)), math.sqrt(S[2, 2]), rtol=0.05)
    L = 15
    c = np.mean(e[L:] * e[:-L]) / np.mean(e ** 2)
    assert abs(c - kf.noise_autocov(L)[2, 2] / S[2, 2]) < 0.05
    assert S[2, 2] < kf.gain.P_post[2, 2]


@pytest.mark.parametrize(("noise", "vel"), SENSORS)
def test_constant_unknown_acceleration_is_recovered(noise, vel):
    kf = TaskSpaceKalman(DT, noise, velocity_measured=vel)
    d = (0.3, -0.2)
    _, est, _ = simulate(kf, 3000, np.random.default_rng(3), d0=d,
                         accel=lambda t: (np.sin(5 * t), 0.5))
    dmean = est[1000:, 2, :].mean(axis=0)
    # 2000 samples, correlated over ~25: the mean's std is ~0.2 x std(d)
    np.testing.assert_allclose(dmean, d, atol=3 * 0.2 * kf.std()[2])


@pytest.mark.parametrize(("noise", "vel"), SENSORS)
def test_exact_after_the_transient_without_noise(noise, vel):
    """Exact model, no noise: the estimate converges to the truth (a moving start, a
    constant d and a known input), to round-off."""
    kf = TaskSpaceKalman(DT, noise, velocity_measured=vel)
    truth, est, _ = simulate(kf, 1500, np.random.default_rng(4), d0=(0.4, -0.7),
                             noise=(0.0, 0.0), x0=(0.01, -0.02, 0.05, 0.03),
                             accel=lambda t: (np.cos(7 * t), -2.0))
    err = np.abs(truth - est)[-1]
    assert np.all(err[0] < 1e-12) and np.all(err[1] < 1e-10) and np.all(err[2] < 1e-7), err
    assert np.abs(truth - est)[1].max() > 1e-3  # there was a transient to converge from


def test_first_call_initialises_from_the_measurement():
    kf = TaskSpaceKalman(DT, GAUSS, velocity_measured=True)
    assert kf.step(1.0, 2.0, 3.0, 4.0, 9.0, 9.0) == (1.0, 2.0, 3.0, 4.0)
    assert kf.disturbance() == (0.0, 0.0)
    enc = TaskSpaceKalman(DT, ENC, velocity_measured=False)
    assert enc.step(1.0, 2.0, 3.0, 4.0, 0.0, 0.0) == (1.0, 2.0, 0.0, 0.0)
    enc.step(1.0, 2.0, 3.0, 4.0, 1.0, 1.0)
    enc.reset()
    assert enc.step(5.0, 6.0, 7.0, 8.0, 0.0, 0.0) == (5.0, 6.0, 0.0, 0.0)


@pytest.mark.parametrize(("noise", "vel"), SENSORS)
def test_bandwidth_rule(noise, vel):
    """The d estimate of the filter itself (stepped, no noise) reaches 90 % of a step in d
    at KALMAN_SETTLE; with half the q it is later."""

    def t90(kf: TaskSpaceKalman) -> float:
        _, est, _ = simulate(kf, 200, np.random.default_rng(0), d0=(1.0, 1.0),
                             noise=(0.0, 0.0))
        s = est[:, 2, 0]
        i = int(np.argmax(s >= 0.9))
        return DT * (i - 1 + (0.9 - s[i - 1]) / (s[i] - s[i - 1]))

    kf = TaskSpaceKalman(DT, noise, velocity_measured=vel)
    assert t90(kf) == pytest.approx(KALMAN_SETTLE, abs=1e-6)
    assert t90(TaskSpaceKalman(DT, noise, velocity_measured=vel, q=kf.q / 2)) > \
        KALMAN_SETTLE + 1e-3
    assert kf.q == bandwidth_q(DT, kf.noise, vel)


def test_bad_noise_is_refused():
    with pytest.raises(ConfigurationError, match="noise > 0"):
        TaskSpaceKalman(DT, (0.0, 1e-3), velocity_measured=True)
    with pytest.raises(ConfigurationError, match="noise > 0"):
        TaskSpaceKalman(DT, (1e-5, 0.0), velocity_measured=True)
    TaskSpaceKalman(DT, (1e-5, 0.0), velocity_measured=False)  # v unused: fine
    with pytest.raises(ConfigurationError, match="q must be"):
        TaskSpaceKalman(DT, GAUSS, velocity_measured=True, q=-1.0)


def test_describe_and_l1():
    kf = TaskSpaceKalman(DT, GAUSS, velocity_measured=True)
    text = kf.describe()
    assert "kalman" in text and "25 ms" in text and "\n" not in text
    assert "settles" not in TaskSpaceKalman(DT, GAUSS, velocity_measured=True, q=1.0).describe()
    assert 1.0 <= kf.disturbance_l1() < 1.5


def test_the_steady_gain_is_remembered_read_only_and_the_same_bits() -> None:
    """A second filter of the same numbers reuses the gain (no second DARE solve, which wakes
    OpenBLAS's threads), its arrays read-only, bit for bit the solver's."""
    from clfadapt.taskspace import estimator as est

    args = (1e-3, (1e-5, 1e-3), True, 3.0e4)
    a, b = est.steady_gain(*args), est.steady_gain(*args)
    assert a is b
    fresh = est._solve_gain(*args)
    for x, y in zip(a, fresh, strict=True):
        assert not x.flags.writeable and x.tobytes() == y.tobytes()
    other = est.steady_gain(1e-3, (1e-5, 1e-3), False, 3.0e4)
    assert other is not a and other.K.shape == (3, 1)
