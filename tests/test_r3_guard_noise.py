"""Issue 28, the estimator: the noise level that the adaptation guards are given.

The dead zone's radius is d0 = 3 sqrt(2 sigma_p^2 + 2 sigma_v^2) (taskspace/guard.py) for the
noise of what the controller *sees*: the sensor's stated noise when the controller reads the
sensor, the estimate's steady-state error std under that noise when a Kalman filter sits
between them (its own posterior where it weighs the stated noise)
(sim/estimator_stage.py: the controller's filter, settling in KALMAN_SETTLE_CONTROL, not the
detector's faster one).

References: the sensor's stated stds by hand (--noise P,V; the encoders' rounding through a
finite-difference Jacobian and a simulated velocity filter); the filter's posterior covariance
by a plain-numpy iteration of the Riccati recursion of the model in the estimator's docstring
(F, H, Q = diag(0, 0, q dt), R from the sensor), not scipy's solve_discrete_are that the
estimator uses. The guard is read off the controller the run builds, through the run layer
(scenarios.run), so the wiring is tested with the numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from clfadapt.run import imperfections, scenarios
from clfadapt.sim.estimator_stage import KALMAN_RECOVERY, KALMAN_SETTLE_CONTROL
from clfadapt.taskspace.estimator import bandwidth_q

DT = 1e-3
GAUSS = (1e-5, 1e-3)


def _d0(sp: float, sv: float) -> float:
    return 3.0 * math.sqrt(2.0 * sp * sp + 2.0 * sv * sv)


def _posterior_std(noise: tuple[float, float], velocity_measured: bool, q: float
                   ) -> tuple[float, float]:
    """(std p, std v) of the steady-state posterior: P- <- F P+ F^T + Q, K = P- H^T (H P- H^T
    + R)^-1, P+ = (I - K H) P-, iterated to its fixed point."""
    F = np.array([[1.0, DT, DT * DT], [0.0, 1.0, DT], [0.0, 0.0, 1.0]])
    if velocity_measured:
        H = np.eye(3)[:2]
        R = np.diag([noise[0] ** 2, noise[1] ** 2])
    else:
        H = np.eye(3)[:1]
        R = np.array([[noise[0] ** 2]])
    Q = np.diag([0.0, 0.0, q * DT])
    Pp = np.diag([noise[0] ** 2, max(noise[1], 1e-3) ** 2, 1.0])
    for _ in range(200000):
        Pm = F @ Pp @ F.T + Q
        K = Pm @ H.T @ np.linalg.inv(H @ Pm @ H.T + R)
        new = (np.eye(3) - K @ H) @ Pm
        new = 0.5 * (new + new.T)
        if np.max(np.abs(new - Pp) / np.maximum(np.abs(new), 1e-300)) < 1e-13:
            Pp = new
            break
        Pp = new
    else:  # pragma: no cover
        raise AssertionError("the Riccati recursion did not converge")
    return math.sqrt(Pp[0, 0]), math.sqrt(Pp[1, 1])


def _error_std(weighed: tuple[float, float], stated: tuple[float, float], q: float
               ) -> tuple[float, float]:
    """(std p, std v) of the error of the filter that weighs ``weighed`` when the sensor's
    noise is ``stated``: the gain K of the weighed model's steady state (the Riccati
    iteration above), then e+ = (I - K H)(F e + w) - K n iterated for its covariance."""
    F = np.array([[1.0, DT, DT * DT], [0.0, 1.0, DT], [0.0, 0.0, 1.0]])
    H = np.eye(3)[:2]
    Q = np.diag([0.0, 0.0, q * DT])
    Pp = np.diag([weighed[0] ** 2, weighed[1] ** 2, 1.0])
    Rw = np.diag([weighed[0] ** 2, weighed[1] ** 2])
    for _ in range(200000):  # the weighed model's gain
        Pm = F @ Pp @ F.T + Q
        K = Pm @ H.T @ np.linalg.inv(H @ Pm @ H.T + Rw)
        new = (np.eye(3) - K @ H) @ Pm
        if np.max(np.abs(new - Pp) / np.maximum(np.abs(new), 1e-300)) < 1e-13:
            break
        Pp = 0.5 * (new + new.T)
    Rs = np.diag([stated[0] ** 2, stated[1] ** 2])
    IKH = np.eye(3) - K @ H
    E = np.zeros((3, 3))
    for _ in range(200000):  # the error's covariance under the stated noise, this gain
        new = IKH @ (F @ E @ F.T + Q) @ IKH.T + K @ Rs @ K.T
        if np.max(np.abs(new - E) / np.maximum(np.abs(new), 1e-300)) < 1e-13:
            E = new
            break
        E = new
    return math.sqrt(E[0, 0]), math.sqrt(E[1, 1])


def _guard_of(monkeypatch: pytest.MonkeyPatch, **kw: object):  # type: ignore[no-untyped-def]
    """The guard on the controller that scenarios.run builds for this scenario."""
    seen: list = []
    orig = imperfections.guard_controller

    def spy(*a, **k):  # type: ignore[no-untyped-def]
        out = orig(*a, **k)
        seen.append(out.guard)
        return out

    monkeypatch.setattr(imperfections, "guard_controller", spy)
    res = scenarios.run(scenarios.Scenario(plant="manipulator", duration=0.02,
                                           adapt_guard="deadzone", **kw))
    assert len(seen) == 1 and seen[0].kind == "deadzone"
    assert res.meta["adapt_guard"] == f"dead zone, |X| < {seen[0].deadzone:.3g}"
    return seen[0], res


def test_the_raw_sensors_noise_by_hand(monkeypatch: pytest.MonkeyPatch) -> None:
    guard, _ = _guard_of(monkeypatch, noise=GAUSS)
    assert guard.deadzone == pytest.approx(3.0 * math.sqrt(2e-10 + 2e-6), rel=1e-12)


def test_through_the_estimator_the_guard_gets_the_estimates_noise(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """With --estimator kalman the controller sees the estimate: d0 from its error's std
    under the sensor's stated noise (about 3e-6 m, 2e-4 m/s), five times below the raw
    sensor's. The controller's filter weighs the position at KALMAN_RECOVERY of its stated
    noise (issue 24): the std is of the error it makes, not of the one it believes (its own
    posterior, about 1e-6 m, three times smaller)."""
    guard, res = _guard_of(monkeypatch, noise=GAUSS, estimator="kalman")
    weighed = (KALMAN_RECOVERY * GAUSS[0], GAUSS[1])
    q = bandwidth_q(DT, weighed, True, settle=KALMAN_SETTLE_CONTROL)
    sp, sv = _error_std(weighed, GAUSS, q)
    believed = _posterior_std(weighed, True, q)
    assert believed[0] < sp / 2.0  # the two are told apart
    assert sp < GAUSS[0] and sv < GAUSS[1] / 3.0
    assert guard.deadzone == pytest.approx(_d0(sp, sv), rel=1e-6)
    assert guard.deadzone < _d0(*GAUSS) / 3.0
    # the run states the same estimate in its estimator line
    assert f"std of the estimate {sp:.2g} m, {sv:.2g} m/s" in res.meta["estimator"]


def test_through_the_estimator_with_detection_the_controllers_filter(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """With detection there are two filters; the guard takes the controller's (50 ms), not
    the detector's faster, noisier one (25 ms)."""
    guard, _ = _guard_of(monkeypatch, noise=GAUSS, estimator="kalman", fault_mode="detect")
    weighed = (KALMAN_RECOVERY * GAUSS[0], GAUSS[1])
    slow = _error_std(weighed, GAUSS, bandwidth_q(DT, weighed, True,
                                                  settle=KALMAN_SETTLE_CONTROL))
    fast = _posterior_std(GAUSS, True, bandwidth_q(DT, GAUSS, True, settle=0.025))
    assert _d0(*fast) > 1.1 * _d0(*slow)  # the two are told apart
    assert guard.deadzone == pytest.approx(_d0(*slow), rel=1e-6)


def _encoder_noise_by_hand(view, cpr: int, tau: float) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """The encoders' stated noise from its definition: a count's rounding is uniform, std
    dq / sqrt 12 per joint; at the EE the least-squares map of the joint errors has covariance
    sigma_q^2 (J^T J)^-1, J = d(active angles)/d(EE position) at home (here by central
    differences of the inverse kinematics), its largest per-direction std; the velocity is
    that through the dirty derivative, whose output std for white input is the root of the
    sum of its squared impulse response (here summed by running the filter on an impulse)."""
    from clfadapt.robots.planar_pm import planar_pm_ik

    bases, l1, l2 = (np.asarray(g, dtype=float) for g in (view.bases, view.l1, view.l2))
    home = np.asarray(view.home_position(), dtype=float)
    h = 1e-7
    J = np.column_stack([(planar_pm_ik(home + h * e, bases, l1, l2, view.branch)[0]
                          - planar_pm_ik(home - h * e, bases, l1, l2, view.branch)[0]) / (2 * h)
                         for e in np.eye(2)])
    sq = 2.0 * math.pi / cpr / math.sqrt(12.0)
    sp = sq * math.sqrt(float(np.max(np.linalg.eigvalsh(np.linalg.inv(J.T @ J)))))
    p_prev, v, acc = 0.0, 0.0, 0.0
    for k in range(20000):
        p = 1.0 if k == 0 else 0.0
        v = v + DT / (tau + DT) * ((p - p_prev) / DT - v)
        p_prev = p
        acc += v * v
    return sp, sp * math.sqrt(acc)


def test_encoders_with_and_without_the_estimator(monkeypatch: pytest.MonkeyPatch) -> None:
    """Encoders state (sigma_p, sigma_v) of their rounding (by hand above); without a filter
    the guard gets those, through the filter (position only measured) the estimate's
    posterior std."""
    sc = scenarios.Scenario(plant="manipulator", encoder=65536)
    view = scenarios.prepare_view(sc)
    sp_e, sv_e = _encoder_noise_by_hand(view, 65536, sc.encoder_tau)
    raw, _ = _guard_of(monkeypatch, encoder=65536)
    assert raw.deadzone == pytest.approx(_d0(sp_e, sv_e), rel=1e-6)
    monkeypatch.undo()
    filt, _ = _guard_of(monkeypatch, encoder=65536, estimator="kalman")
    q = bandwidth_q(DT, (sp_e, sv_e), False, settle=KALMAN_SETTLE_CONTROL)
    sp, sv = _posterior_std((sp_e, 0.0), False, q)
    assert filt.deadzone == pytest.approx(_d0(sp, sv), rel=1e-5)
    assert filt.deadzone != pytest.approx(raw.deadzone, rel=0.05)


def test_the_error_std_under_its_own_noise_is_the_posterior() -> None:
    """TaskSpaceKalman.std_under for the noise the filter weighs is its own P_post (the
    Joseph form of the optimal gain), and for a larger true noise it is larger."""
    from clfadapt.sim.estimator_stage import make_estimator

    own = make_estimator(DT, GAUSS, True, recovery=1.0).kalman
    assert own.std_under(GAUSS) == pytest.approx(own.std(), rel=1e-8)
    ltr = make_estimator(DT, GAUSS, True).kalman
    assert ltr.std_under(GAUSS)[0] > 2.0 * ltr.std()[0]
    assert ltr.std_under(ltr.noise) == pytest.approx(ltr.std(), rel=1e-8)
