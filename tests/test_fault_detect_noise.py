"""The residual detector through noise: a simulated double integrator with the manipulator's
M and J at home, the task-space Kalman filter between the noisy sensor and the detector
(r = M d_hat), a bounded healthy unknown force, a jump along one motor's row, a stuck motor."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy import signal, stats

from clfadapt import robots
from clfadapt.robots.planar_pm import ManipulatorView
from clfadapt.taskspace.estimator import TaskSpaceKalman
from clfadapt.taskspace.fault_detect import (
    DETECT_FALSE_ALARMS_PER_HOUR,
    DetectorNoise,
    ResidualDetector,
    _both_above,
    estimator_noise,
    false_alarm_rate,
    noise_k,
    noisy_detector,
)

DT = 1e-3
GAUSS = ((1e-5, 1e-3), True)
ENC = ((4.9e-6, 9.6e-5), False)
C_TRUE = np.array([[30.0, 20.0], [-20.0, 25.0]])  # |C|_F = 48.2 < c_bound = 50
DELTA = np.diag([0.45, -0.9])  # inside the box N = (0.5, 1)


@pytest.fixture(scope="module")
def home() -> tuple[np.ndarray, np.ndarray]:
    """The manipulator's (M (2, 2), J (3, 2)) at home."""
    spec = robots.get("manipulator")
    m = robots.load_model(spec.xml)
    d = mujoco.MjData(m)
    view = ManipulatorView(m, d)
    view.reset("home")
    mujoco.mj_forward(m, d)
    st = view.state()
    return st.M.copy(), st.J.copy()


def run(home, sensor, n: int, *, seed: int = 0, v_amp: float = 0.02,
        extra=None, noise: bool = True, det_kw=None) -> tuple[ResidualDetector, list[float]]:
    """A prescribed motion from rest, X2 = v_amp (sin 2t, sin 1.5t) [m/s] (the truth), the healthy
    unknown force -C X2 + delta X2 + a bounded 0.015 N wobble, plus ``extra(t)`` (2,) [N];
    the model predicts a_true - M^-1 F_unknown. The filter sees the sensor; the detector
    sees r = M d_hat and the estimated X2. Returns the detector and the sample times."""
    M, J = home
    noise_lvl, vel = sensor
    kf = TaskSpaceKalman(DT, noise_lvl, velocity_measured=vel)
    det = noisy_detector(kf, **(det_kw or {})) if noise else ResidualDetector(DT)
    t = np.arange(n + 1) * DT
    v = v_amp * np.column_stack((np.sin(2 * t), np.sin(1.5 * t)))
    p = np.vstack((np.zeros(2), DT * np.cumsum(v[1:], axis=0)))
    a_true = np.diff(v, axis=0) / DT  # over step i
    f = v[:-1] @ (DELTA - C_TRUE).T + 0.015 * np.column_stack(
        (np.sin(7 * t[:-1]), np.cos(5 * t[:-1])))
    if extra is not None:
        f = f + np.array([extra(ti) for ti in t[:-1]])
    a_pred = a_true - f @ np.linalg.inv(M).T
    rng = np.random.default_rng(seed)
    z = np.hstack((p, v)) + rng.standard_normal((n + 1, 4)) * np.repeat(noise_lvl, 2)
    zl, al = z.tolist(), np.vstack((np.zeros(2), a_pred)).tolist()
    Ml, Jl = M.tolist(), J.tolist()
    (m00, m01), (_, m11) = Ml
    chat, mism = (0.0, 0.0, 0.0, 0.0), [0.0] * len(Jl)
    excl = [False] * len(Jl)
    for i in range(n + 1):
        z1x, z1y, z2x, z2y = zl[i]
        _, _, vx, vy = kf.step(z1x, z1y, z2x, z2y, *al[i])
        dx, dy = kf.disturbance()
        j = det.check_residual(i * DT, m00 * dx + m01 * dy, m01 * dx + m11 * dy, vx, vy, excl)
        if j is not None:
            excl[j] = True
        det.store(Ml, Jl, 0.0, 0.0, vx, vy, chat, mism)
    return det, t.tolist()


@pytest.mark.parametrize("sensor", [GAUSS, ENC], ids=["gauss", "encoder"])
def test_no_false_alarm_under_noise(home, sensor):
    """12 s of healthy running near the bound (|C|_F 48 of 50, delta near the box): no
    alarm, and every sample inside its bound; without the noise terms, the same run alarms."""
    det, _ = run(home, sensor, 12_000)
    assert det.declared == [] and det.inconsistent == 0
    assert 0.4 < det.max_ratio < 1.0, det.max_ratio
    blind, _ = run(home, sensor, 2_000, noise=False)
    assert blind.inconsistent > 0


@pytest.mark.parametrize("sensor", [GAUSS, ENC], ids=["gauss", "encoder"])
@pytest.mark.parametrize("motor", [0, 1, 2])
def test_a_jump_along_one_row_is_isolated_within_50_samples(home, sensor, motor):
    """A motor losing 0.3 N m while the mechanism moves: the force J_j 0.3 appears at
    t0 = 0.3 s; the detector names motor j within 50 samples (the change test; the static
    one cannot: (c_bound + |Chat|) |X2| is ~1 N at 0.02 m/s)."""
    _, J = home
    t0 = 0.3
    lost = -0.3 * J[motor]
    det, _ = run(home, sensor, 400, seed=motor,
                 extra=lambda t: lost if t >= t0 - 1e-12 else np.zeros(2))
    assert len(det.declared) == 1, det.declared
    t, j = det.declared[0]
    assert j == motor
    assert t0 < t <= t0 + 50 * DT


@pytest.mark.parametrize("sensor", [GAUSS, ENC], ids=["gauss", "encoder"])
@pytest.mark.parametrize("motor", [0, 2])
def test_a_stuck_motor_is_found_once_the_gap_exceeds_the_threshold(home, sensor, motor):
    """At rest, the command to motor j ramps at 2 N m/s from t_s while the motor holds its
    torque: the gap |held - commanded| grows, and the static test isolates j once the gap's
    force leaves the other two strips (threshold computed here from the rule: the spread
    healthy floor, the velocity margin and k d_std |M n_i|, over |n_i . J_j|)."""
    M, J = home
    ts, ramp = 0.2, 2.0
    det, _ = run(home, sensor, 700, seed=10 + motor, v_amp=0.0,
                 extra=lambda t: -J[motor] * ramp * max(t - ts, 0.0))
    assert len(det.declared) == 1, det.declared
    t, j = det.declared[0]
    assert j == motor
    nz = det.noise
    vmar = (det.c_bound + max(det.N)) * math.sqrt(2.0) * nz.k * nz.v_std

    def gap_threshold(v_abs: float) -> float:
        rho = nz.spread * (det.c_bound * v_abs + max(det.N) * v_abs + det.floor) + vmar
        out = 0.0
        for i in range(3):
            if i == motor:
                continue
            n = np.array([J[i, 1], -J[i, 0]]) / np.linalg.norm(J[i])
            thr = rho + nz.k * nz.d_std * np.linalg.norm(M @ n)
            out = max(out, thr / abs(n @ J[motor]))
        return out

    gap = ramp * (t - ts)
    lo = gap_threshold(0.0)
    hi = gap_threshold(nz.k * math.sqrt(2.0) * nz.v_std)
    assert lo <= gap <= hi + ramp * 0.05, (lo, gap, hi)


def test_tail_probabilities_against_references():
    k = 2.0
    for rho in (0.0, 0.5, 0.85):
        ref = stats.multivariate_normal([0, 0], [[1, rho], [rho, 1]]).cdf([-k, -k])
        assert _both_above(k, rho) == pytest.approx(ref, rel=1e-4)
    assert _both_above(6.0, 0.0) == pytest.approx(stats.norm.sf(6.0) ** 2, rel=1e-8)


def test_excursion_starts_match_an_ar1_process():
    """The per-event term 2 P(X_n > k, X_{n-1} <= k) against the counted starts of
    |X| > k in a simulated AR(1) process of the same lag-1 correlation."""
    rho, k, n = 0.85, 2.5, 2_000_000
    e = np.random.default_rng(0).standard_normal(n) * math.sqrt(1 - rho * rho)
    x = signal.lfilter([1.0], [1.0, -rho], e)[1000:]
    out = np.abs(x) > k
    starts = np.count_nonzero(out[1:] & ~out[:-1]) / (len(x) - 1)
    pred = 2.0 * (stats.norm.sf(k) - _both_above(k, rho))
    assert starts == pytest.approx(pred, rel=0.05)
    # 13 such events at rho (0.85, 0.85, 0.85) per sample, per hour at 1 kHz
    assert false_alarm_rate(k, DT, (rho, rho, rho)) == pytest.approx(13 * pred * 3.6e6)


def test_k_meets_the_stated_rate_and_correlation_lowers_it():
    r = (0.85, 0.87, 0.89)
    k = noise_k(DT, r)
    assert false_alarm_rate(k, DT, r) == pytest.approx(DETECT_FALSE_ALARMS_PER_HOUR, rel=1e-6)
    assert noise_k(DT, (0.0, 0.0, 0.0)) > k  # independent samples: more starts per hour
    assert noise_k(DT, r, per_hour=1.0) < k


def test_fresh_keeps_the_settings_and_forgets_the_run():
    kf = TaskSpaceKalman(DT, GAUSS[0], velocity_measured=True)
    det = noisy_detector(kf)
    det.declared.append((1.0, 2))
    det.max_ratio, det.inconsistent = 3.0, 5
    new = det.fresh()
    assert new.noise == det.noise and new.declared == [] and new.max_ratio == 0.0
    assert det.declared == [(1.0, 2)]
    assert isinstance(det.noise, DetectorNoise) and det.noise.k > 5
    # the lag rule: the filter's 90 % time plus the persistence
    assert noisy_detector(kf).lag == round(kf.settle_time() / DT) + det.persist
    with pytest.raises(ValueError, match="lag"):
        ResidualDetector(DT, lag=20, noise=estimator_noise(kf, lag=15))


def test_check_residual_is_check_with_the_quotient(home):
    """Without noise terms, check_residual on r = M (X2_n - X2_{n-1}) / dt - F_pred decides
    exactly as check (the same test behind both)."""
    M, J = home
    Ml, Jl = M.tolist(), J.tolist()
    a, b = ResidualDetector(DT), ResidualDetector(DT)
    rng = np.random.default_rng(5)
    v_prev = (0.0, 0.0)
    for i in range(300):
        v = tuple((0.01 * rng.standard_normal(2)).tolist()) if i < 150 else (0.3, -0.2)
        fp = (0.0, 0.0)
        ax, ay = ((v[0] - v_prev[0]) * (1.0 / DT), (v[1] - v_prev[1]) * (1.0 / DT))
        r = (M[0, 0] * ax + M[0, 1] * ay - fp[0], M[0, 1] * ax + M[1, 1] * ay - fp[1])
        ja = a.check(i * DT, *v, [False] * 3)
        jb = b.check_residual(i * DT, *r, *v, [False] * 3) if i else None
        assert ja == jb
        for d in (a, b):
            d.store(Ml, Jl, *fp, *v, (0.0, 0.0, 0.0, 0.0), [0.0] * 3)
        v_prev = v
    assert a.max_ratio == b.max_ratio and a.inconsistent == b.inconsistent > 0


@pytest.mark.parametrize("sensor", [GAUSS, ENC], ids=["gauss", "encoder"])
def test_identified_c_sees_a_jump_the_ball_cannot(home, sensor):
    """Moving at 0.1 m/s (|C|_F 48 of 50: (c_bound + |Chat|) |X2| ~ 5 N), a motor losing
    0.2 N m at 2.5 s: with C identified (identify=True) the detector names it within 50
    samples, without it never; and the healthy run stays inside its bounds."""
    _, J = home
    t0, motor = 2.5, 1
    lost = -0.2 * J[motor]

    def extra(t):
        return lost if t >= t0 - 1e-12 else np.zeros(2)

    det, _ = run(home, sensor, 2600, v_amp=0.1, extra=extra, det_kw={"identify": True})
    assert det.declared and det.declared[0][1] == motor, det.declared
    assert t0 < det.declared[0][0] <= t0 + 50 * DT
    ball, _ = run(home, sensor, 2600, v_amp=0.1, extra=extra)
    assert ball.declared == []
    healthy, _ = run(home, sensor, 2600, v_amp=0.1, det_kw={"identify": True})
    assert healthy.declared == [] and healthy.inconsistent == 0
    assert healthy.max_ratio < 1.0 and healthy._ident.emptied == 0


def test_identify_off_is_the_detector_bit_for_bit(home):
    """identify=False (the default) gives the same residual ratios as before: the same run
    twice, once with the field given explicitly, agree exactly."""
    a, _ = run(home, GAUSS, 800, v_amp=0.05)
    b, _ = run(home, GAUSS, 800, v_amp=0.05, det_kw={"identify": False})
    assert a.max_ratio == b.max_ratio and a.inconsistent == b.inconsistent


def test_identify_needs_the_noise_terms():
    with pytest.raises(ValueError, match="identify"):
        ResidualDetector(DT, identify=True)


@pytest.mark.parametrize("sensor", [GAUSS, ENC], ids=["gauss", "encoder"])
def test_identifying_c_counts_its_two_slabs_in_the_rate(sensor):
    """With identification the union bound runs over 15 events (the two slabs' d noise) and
    k is set for the same stated rate: checked against the bivariate normal CDF (scipy) at
    a k where it is accurate, and on the detector the scenarios build."""
    lvl, vel = sensor
    kf = TaskSpaceKalman(DT, lvl, velocity_measured=vel)
    plain, ident = estimator_noise(kf), estimator_noise(kf, identify=True)
    assert ident.k > plain.k
    assert ident.rate == pytest.approx(DETECT_FALSE_ALARMS_PER_HOUR, rel=1e-6)
    assert false_alarm_rate(ident.k, DT, ident.rho1) < DETECT_FALSE_ALARMS_PER_HOUR
    # the two extra events at k = 3: 3600 / dt * 2 * 2 P(X_n > k, X_{n-1} <= k), rho = rho_d
    k, rho = 3.0, ident.rho1[0]
    both = stats.multivariate_normal([0.0, 0.0], [[1.0, rho], [rho, 1.0]]).cdf([k, k])
    p_up = stats.norm.sf(k) - (1.0 - 2.0 * stats.norm.cdf(k) + both)
    extra = false_alarm_rate(k, DT, ident.rho1, True) - false_alarm_rate(k, DT, ident.rho1)
    assert extra == pytest.approx(3600.0 / DT * 2 * 2.0 * p_up, rel=1e-4)
    det = noisy_detector(kf, identify=True)
    assert det.noise.k == ident.k and noisy_detector(kf).noise.k == plain.k
