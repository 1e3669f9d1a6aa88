"""Fault handling pinned against independent references (issue 19): the stuck torque the
fault-aware law holds and its limit, the hysteresis of the cond(D J) warning, every term of the
detector's static and change-test bounds (a plain-numpy re-derivation), which motor is isolated
when the residual fits several hypotheses, and the weighting of the stuck-torque cancellation
(the pseudo-inverse)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clfadapt.sim.faults import parse_faults
from clfadapt.taskspace.fault_aware import FaultAwareController
from clfadapt.taskspace.fault_detect import ResidualDetector, _strips
from clfadapt.taskspace.fault_tolerant import FaultTolerantController, effective_cond
from clfadapt.taskspace.friction import FrictionModel
from clfadapt.taskspace.state import TaskSpaceState

J3 = np.array([[0.9, -0.4], [-0.1, 1.0], [-0.8, -0.6]])
M2 = np.array([[1.4, 0.3], [0.3, 0.9]])
FR = FrictionModel(np.array([0.3, 0.2, 0.4]), np.array([0.05, 0.02, 0.1]), v_eps=0.05)
SMALL = settings(max_examples=30, deadline=None, derandomize=True)


# -- the stuck torque held by the known-mode law ------------------------------------------------
def _run_known(spec: str, limit: float | None, x1: tuple[float, float]) -> tuple[list, object]:
    ctrl = FaultAwareController(dt=1e-3, mode="known", faults=parse_faults([spec]), limit=limit)
    st_ = TaskSpaceState(np.array(x1), np.array([0.02, -0.01]), M2, J3, np.zeros(2))
    taus = []
    for _ in range(4):
        taus.append(ctrl(st_, np.zeros((2, 2))).tau.copy())
    return taus, ctrl


@pytest.mark.parametrize("motor", [1, 2, 3])
@pytest.mark.parametrize("frac", [None, 2.0, 0.4])
def test_a_known_stuck_motor_holds_its_last_command_clamped_to_the_limit(
        motor: int, frac: float | None) -> None:
    """Told at t = 2 ms: motor j holds the command of sample 1 (t = 1 ms), clipped to
    [-limit, limit]; d_j = 0; the others are healthy."""
    x1 = (0.01, -0.02) if motor != 2 else (-0.03, 0.01)
    healthy, _ = _run_known(f"motor{motor}:stuck@5", None, x1)  # never told within 4 samples
    prev = healthy[1][motor - 1]
    assert abs(prev) > 1e-3
    limit = None if frac is None else frac * abs(prev)
    _, ctrl = _run_known(f"motor{motor}:stuck@0.002", limit, x1)
    expect = prev if limit is None else float(np.clip(prev, -limit, limit))
    stuck = np.zeros(3)
    stuck[motor - 1] = expect
    assert ctrl.stuck == pytest.approx(tuple(stuck), abs=1e-15)
    assert ctrl.effectiveness == tuple(0.0 if j == motor - 1 else 1.0 for j in range(3))
    told = [e for e in ctrl.events if e.kind == "told"]
    assert [(e.t, e.motor) for e in told] == [(0.002, motor)]


def test_the_held_torques_have_both_signs_in_the_cases_above() -> None:
    """The parametrised cases clamp a positive and a negative command (the limit's both
    sides are exercised)."""
    signs = set()
    for motor in (1, 2, 3):
        x1 = (0.01, -0.02) if motor != 2 else (-0.03, 0.01)
        taus, _ = _run_known(f"motor{motor}:stuck@5", None, x1)
        signs.add(np.sign(taus[1][motor - 1]))
    assert signs == {-1.0, 1.0}


# -- the hysteresis of the cond(D J) warning ---------------------------------------------------
def _J_with_cond(c: float) -> list[list[float]]:
    """Rows 1, 2 = (1, 0), (1, e) with cond = c (numpy's 2-norm cond, by bisection on e);
    row 3 is the off motor."""
    lo, hi = 1e-6, 1.0
    for _ in range(200):
        e = 0.5 * (lo + hi)
        if np.linalg.cond(np.array([[1.0, 0.0], [1.0, e]])) > c:
            lo = e
        else:
            hi = e
    return [[1.0, 0.0], [1.0, 0.5 * (lo + hi)], [0.0, 1.0]]


def test_the_cond_warning_has_hysteresis_between_0_9_and_1_times_the_threshold() -> None:
    """Warn on crossing above cond_warn, clear only below 0.9 cond_warn, warn again above."""
    ctrl = FaultAwareController(dt=1e-3, mode="known", faults=parse_faults(["motor3:off@0"]),
                                cond_warn=10.0)
    seq = [5.0, 12.0, 9.5, 11.0, 8.5, 9.5, 9.95, 10.5, 9.2, 8.95]
    for c in seq:
        J = _J_with_cond(c)
        assert effective_cond(J, [1.0, 1.0, 0.0]) == pytest.approx(c, rel=1e-9)
        ctrl.law_floats(0.01, 0.0, 0.0, 0.0, [[1.0, 0.0], [0.0, 1.0]], J, [0.0, 0.0],
                        0.0, 0.0, 0.0, 0.0)
    got = [(e.kind, round(e.t / 1e-3)) for e in ctrl.events if e.kind.startswith("cond")]
    # the rule, by hand: warned flips up above 10, down below 9
    assert got == [("cond-warning", 1), ("cond-clear", 4), ("cond-warning", 7),
                   ("cond-clear", 9)]


# -- the detector's bounds, re-derived in numpy ------------------------------------------------
def _perp_dist(r: np.ndarray, j: np.ndarray) -> float:
    """|n . r| with n the unit normal of the line along j."""
    return abs(r[0] * j[1] - r[1] * j[0]) / np.hypot(*j)


def _thresholds(rho: float, J: np.ndarray, gens: list[tuple[np.ndarray, float]]) -> np.ndarray:
    """rho + sum_g |n_i . g| m_g per hypothesis i (the strip of line(J_i) + Z + B(rho))."""
    return np.array([rho + sum(_perp_dist(g, Ji) * m for g, m in gens) for Ji in J])


class _Reference:
    """The module docstring's detector, written again: residual, friction generators (with
    the flip to 2 fc - m where the joint reverses or creeps), static bound, disc bound and the
    change test against the sample ``lag`` back."""

    def __init__(self, dt: float, N: tuple[float, float], c_bound: float, floor: float,
                 lag: int, coulomb: np.ndarray, v_creep: float) -> None:
        self.dt, self.N, self.cb, self.floor, self.lag = dt, np.array(N), c_bound, floor, lag
        self.fc, self.vc = coulomb, v_creep
        self.prev = None
        self.hist: list = []
        self.static: list[float] = []
        self.change: list[float] = []
        self.flips = 0

    def check(self, x2: np.ndarray) -> None:
        if self.prev is None:
            return
        M, J, fp, px, chat, mism0 = self.prev
        r = M @ ((x2 - px) / self.dt) - fp
        qa, qb = J @ px, J @ x2
        keeps = (qa * qb > 0.0) & (np.abs(qb) > self.vc)
        flip = (self.fc > 0.0) & ~keeps
        self.flips += int(flip.sum())
        mism = np.where(flip, 2.0 * self.fc - mism0, mism0)
        nd = float(np.linalg.norm(self.N * px))
        rho = (self.cb + np.linalg.norm(chat)) * np.linalg.norm(px) + nd + self.floor
        gens = [(J[j], mism[j]) for j in range(len(J))]
        q = np.array([_perp_dist(r, Ji) for Ji in J]) / _thresholds(rho, J, gens)
        disc = np.linalg.norm(r) / (rho + sum(np.linalg.norm(g) * m for g, m in gens))
        self.static.append(max(float(q.max()), float(disc)))
        ch = 0.0
        if len(self.hist) == self.lag:
            br, bpx, bchat, bgens, bnd = self.hist[0]
            rho1 = ((self.cb + np.linalg.norm(chat)) * np.linalg.norm(px - bpx)
                    + np.linalg.norm(chat - bchat) * np.linalg.norm(bpx) + nd + bnd
                    + 2.0 * self.floor)
            ch = float((np.array([_perp_dist(r - br, Ji) for Ji in J])
                        / _thresholds(rho1, J, gens + bgens)).max())
            self.hist.pop(0)
        self.change.append(ch)
        self.hist.append((r, px, chat, gens, nd))

    def store(self, M: np.ndarray, J: np.ndarray, fp: np.ndarray, x2: np.ndarray,
              chat: np.ndarray, mism: np.ndarray) -> None:
        self.prev = (M, J, fp, x2, chat, mism)


def _drive(seed: int, lag: int, samples: int, creep: bool = True
           ) -> tuple[ResidualDetector, _Reference, list]:
    rng = np.random.default_rng(seed)
    dt, N, cb, floor = 1e-3, (0.05, 0.08), 50.0, 0.02
    fc = np.array([0.05, 0.0, 0.08])
    det = ResidualDetector(dt, N, c_bound=cb, floor=floor, persist=lag, lag=lag,
                           coulomb=tuple(fc), v_creep=1e-4)
    ref = _Reference(dt, N, cb, floor, lag, fc, 1e-4)
    # velocities near a base, with a creeping sample every 5 (the friction generators flip)
    x2s = [np.array([0.3, -0.2]) + 2e-4 * rng.normal(size=2) for _ in range(samples + 1)]
    for n in range(3, samples + 1, 5):
        if creep:
            x2s[n] = np.array([0.4, 0.9]) * 1e-5
    chat = rng.normal(size=(2, 2))
    maxima = []
    for n in range(samples):
        x2 = x2s[n]
        det.check(n * dt, float(x2[0]), float(x2[1]), [False] * 3)
        ref.check(x2)
        maxima.append(det.max_ratio)
        J = J3 + 0.01 * rng.normal(size=(3, 2))
        M = M2 + 0.01 * np.diag(rng.uniform(size=2))
        chat = chat + 1e-3 * rng.normal(size=(2, 2))
        mism = fc * rng.uniform(size=3)
        # F_pred chosen so that the next residual is a small r: M a - F_pred = r
        r = (0.004 * rng.normal(size=2) if creep else  # else: a growing, turning residual
             0.02 * ((n + 1) / samples) ** 2 * np.array([math.cos(0.7 * n), math.sin(0.7 * n)]))
        fp = M @ ((x2s[n + 1] - x2) / dt) - r
        det.store(M.tolist(), J.tolist(), float(fp[0]), float(fp[1]), float(x2[0]),
                  float(x2[1]), tuple(float(v) for v in chat.reshape(-1)), mism.tolist())
        ref.store(M, J, fp, x2, chat, mism)
    return det, ref, maxima


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_detector_ratios_are_the_bounds_of_its_docstring(seed: int) -> None:
    """max_ratio after every sample is the running maximum of the static, disc and change
    ratios of the numpy re-derivation, with the change test dominating at some samples (so
    each of its terms counts)."""
    det, ref, maxima = _drive(seed, lag=3, samples=40)
    assert not det.declared
    both = np.maximum(ref.static, ref.change)
    expect = np.maximum.accumulate(np.concatenate(([0.0], both)))[1:]
    np.testing.assert_allclose(maxima[1:], expect, rtol=1e-11)
    assert np.sum(np.array(ref.change) > np.array(ref.static)) >= 5
    assert ref.flips >= 5
    assert max(both) < 1.0  # a healthy residual, within its bound


@pytest.mark.parametrize("seed", [3, 4])
def test_the_change_test_bound_term_by_term(seed: int) -> None:
    """Moving, no creep: the static bound is large ((c_bound + |Chat|) |X2| ~ 18 N) and the
    change test's bound small, so its ratio sets max_ratio at many samples (a growing
    residual change): each of its terms is compared there."""
    det, ref, maxima = _drive(seed, lag=3, samples=60, creep=False)
    assert not det.declared and ref.flips == 0
    assert max(ref.static) < 0.01 < max(ref.change) < 1.0
    both = np.maximum(ref.static, ref.change)
    expect = np.maximum.accumulate(np.concatenate(([0.0], both)))[1:]
    np.testing.assert_allclose(maxima[1:], expect, rtol=1e-11)
    assert len(set(expect[10:].tolist())) >= 8  # the maximum moved at many samples


@given(st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2),
       st.lists(st.floats(-0.5, 0.5), min_size=2, max_size=2),
       st.floats(0.0, 60.0), st.floats(1e-3, 0.1))
@SMALL
def test_the_static_ratio_is_the_strip_and_disc_bound(r: list[float], px: list[float],
                                                      cb: float, floor: float) -> None:
    """One sample: max_ratio = max(strip ratios, disc ratio) with rho = (c_bound + |Chat|)
    |X2| + |N X2| + floor and the friction generators (here the joints keep direction)."""
    fc = np.array([0.1, 0.2, 0.05])
    det = ResidualDetector(1e-3, (0.5, 1.0), c_bound=cb, floor=floor, coulomb=tuple(fc))
    ref = _Reference(1e-3, (0.5, 1.0), cb, floor, 15, fc, 1e-4)
    px_a = np.array(px)
    chat = np.array([[1.0, -2.0], [0.5, 3.0]])
    mism = np.array([0.05, 0.1, 0.02])
    fp = -np.array(r)
    for obj in (det, ref):
        if obj is det:
            det.store(M2.tolist(), J3.tolist(), float(fp[0]), float(fp[1]), px[0], px[1],
                      tuple(chat.reshape(-1)), mism.tolist())
        else:
            ref.store(M2, J3, fp, px_a, chat, mism)
    det.check(1e-3, px[0], px[1], [False] * 3)
    ref.check(px_a)
    assert det.max_ratio == pytest.approx(ref.static[0], rel=1e-11)


# -- which motor is isolated -------------------------------------------------------------------
J60 = [[1.0, 0.0], [0.5, math.sqrt(3) / 2], [-0.5, math.sqrt(3) / 2]]  # lines 60 degrees apart


def _det_at_rest(persist: int = 2) -> ResidualDetector:
    """rho = floor = 0.1 (no C bound, no box, no friction, X2 = 0)."""
    return ResidualDetector(1e-3, (0.0, 0.0), c_bound=0.0, floor=0.1, persist=persist,
                            lag=persist)


def _feed(det: ResidualDetector, r: tuple[float, float], n: int,
          excluded: list[bool] | None = None) -> list[int | None]:
    out = []
    for i in range(n):
        det.store([[1.0, 0.0], [0.0, 1.0]], J60, -r[0], -r[1], 0.0, 0.0, (0.0,) * 4,
                  [0.0] * 3)
        out.append(det.check((i + 1) * 1e-3, 0.0, 0.0, excluded or [False] * 3))
    return out


def test_strips_by_hand() -> None:
    """A residual along row 2 lies in strip 2 only; the corner of the rhombus of strips 1
    and 2 lies in both and outside strip 3 (ambiguous: -2)."""
    r2 = 0.5 * np.array(J60[1])
    worst, cand = _strips(float(r2[0]), float(r2[1]), 0.1, J60, [])
    assert cand == 1
    assert worst == pytest.approx(max(_perp_dist(r2, np.array(j)) for j in J60) / 0.1)
    # |n1 . r| = |n2 . r| = 0.09: r = (x, y) with |y| = 0.09 and |x sin60 - y cos60| = 0.09
    corner = np.array([(0.09 + 0.09 * 0.5) / (math.sqrt(3) / 2), 0.09])
    d = [_perp_dist(corner, np.array(j)) for j in J60]
    assert d[0] <= 0.1 and d[1] <= 0.1 and d[2] > 0.1
    assert _strips(float(corner[0]), float(corner[1]), 0.1, J60, [])[1] == -2


def test_a_residual_that_fits_two_motors_isolates_none() -> None:
    corner = ((0.09 + 0.09 * 0.5) / (math.sqrt(3) / 2), 0.09)
    det = _det_at_rest()
    assert _feed(det, corner, 6) == [None] * 6
    assert det.inconsistent == 6 and not det.declared


def test_a_residual_along_one_row_isolates_that_motor_after_persist_samples() -> None:
    r2 = tuple(0.5 * v for v in J60[2])
    det = _det_at_rest(persist=3)
    got = _feed(det, r2, 4)
    assert got == [None, None, 2, None]  # 3 samples in a row, then the counts start again
    assert det.declared == [(3e-3, 2)]
    det = _det_at_rest(persist=3)
    assert _feed(det, r2, 6, excluded=[False, False, True]) == [None] * 6


def test_isolation_sets_that_motor_off() -> None:
    ctrl = FaultAwareController(dt=1e-3, mode="detect")
    ctrl._isolate(0.25, 1, 3)
    assert ctrl.effectiveness == (1.0, 0.0, 1.0) and ctrl.stuck == (0.0, 0.0, 0.0)
    assert ctrl.detections() == [(0.25, 2)]


# -- the stuck-torque cancellation: the pseudo-inverse ----------------------------------------
@pytest.mark.parametrize(("eff", "stuck"), [
    ((0.5, 1.0, 0.0), (0.0, 0.0, 0.7)),
    ((1.0, 0.0, 0.3), (0.0, -0.4, 0.0)),
    ((0.0, 0.6, 0.8), (0.9, 0.0, 0.0)),
])
def test_the_cancelling_torque_is_the_least_norm_solution(eff: tuple, stuck: tuple) -> None:
    """Without feedback (X = 0: v = 0) the command is tau_c = -(J^T D)^+ J^T s: J^T D tau_c
    = -J^T s, of least norm (numpy's pinv), and the known force includes J^T s."""
    ctrl = FaultTolerantController(effectiveness=eff, stuck=stuck)
    st_ = TaskSpaceState(np.zeros(2), np.zeros(2), M2, J3, np.array([0.1, -0.2]))
    tau = ctrl(st_, np.zeros((2, 2))).tau
    D = np.diag(eff)
    s = np.array(stuck)
    ref = -np.linalg.pinv(J3.T @ D) @ (J3.T @ s)
    np.testing.assert_allclose(tau, ref, atol=1e-12)
    np.testing.assert_allclose(J3.T @ (D @ tau + s), 0.0, atol=1e-12)
    np.testing.assert_allclose(ctrl.last_known, -np.array([0.1, -0.2]) + J3.T @ s, atol=1e-14)


def test_the_detectors_prediction_weights_each_command_by_its_effectiveness() -> None:
    """F_pred = last_known + J^T D tau - Chat X2 (module docstring of fault_detect), with
    friction."""
    ctrl = FaultAwareController(dt=1e-3, mode="detect", friction=FR)
    ctrl._isolate(0.0, 0, 3)
    ctrl.set_health((0.0, 0.5, 1.0), (0.0, 0.0, 0.0))
    chat = np.array([[1.0, -2.0], [0.5, 3.0]])
    x2 = np.array([0.02, -0.01])
    out = ctrl.law_floats(0.01, -0.02, *x2, M2.tolist(), J3.tolist(), [0.1, -0.2],
                          *chat.reshape(-1))
    tau = np.array(out[0])
    qd = J3 @ x2
    known = -np.array([0.1, -0.2]) - J3.T @ FR.torque(qd)
    fp = known + J3.T @ (np.array([0.0, 0.5, 1.0]) * tau) - chat @ x2
    prev = ctrl.detector._prev
    np.testing.assert_allclose(prev[3:5], fp, atol=1e-13)
    np.testing.assert_allclose(prev[9], FR.mismatch_bound(qd), atol=1e-15)


@pytest.mark.parametrize("eff", [(1.0, 0.0, 1.0), (0.4, 1.0, 1.0)])
def test_without_friction_the_law_is_sontag_on_D_J_w(eff: tuple) -> None:
    """No friction model: tau = -p_s(a, |D J w|^2) D J w with a = v1 . X2 + w . (-bias)
    - w . Chat X2 + sum N_i |w_i X2_i| (numpy, by the module docstring)."""
    from clfadapt.paper.constants import PAPER_N, PAPER_P

    rng = np.random.default_rng(3)
    ctrl = FaultTolerantController(effectiveness=eff)
    D = np.diag(eff)
    for _ in range(20):
        X = rng.normal(size=4) * 0.2
        bias, chat = rng.normal(size=2), rng.normal(size=(2, 2))
        out = ctrl(TaskSpaceState(X[:2], X[2:], M2, J3, bias), chat)
        Vx = 2.0 * PAPER_P @ X
        w = np.linalg.solve(M2, Vx[2:])
        a = Vx[:2] @ X[2:] - w @ bias - w @ (chat @ X[2:]) + PAPER_N @ np.abs(w * X[2:])
        g = D @ J3 @ w
        beta = float(g @ g)
        p = (a + math.hypot(a, beta)) / beta
        assert out.a == pytest.approx(a, rel=1e-10, abs=1e-13)
        np.testing.assert_allclose(out.tau, -p * g, rtol=1e-9, atol=1e-12)
