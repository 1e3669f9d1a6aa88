"""Tests for the gaps that the uncurated mutation sample found (docs/mutation.md, "Uncurated
sample"; scripts/mutation_uncurated.py): each against an independent reference (a simulation
of the filter itself, the docstring's formula, a plain numpy stream, the change test's
definition), not against the code's own arithmetic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clfadapt.io.memory import release_rows
from clfadapt.run.scenarios import Scenario, make_view, run
from clfadapt.sim.batch_ode import simulate_scenarios
from clfadapt.sim.buffers import Buffers
from clfadapt.sim.controller_model import NominalModel
from clfadapt.taskspace.estimator import TaskSpaceKalman
from clfadapt.taskspace.fault_aware import FaultAwareController
from clfadapt.taskspace.fault_detect import estimator_noise
from clfadapt.taskspace.fault_detect_nd import ArmDetector
from clfadapt.taskspace.law import TaskSpaceLaw

DT = 1e-3


# -- taskspace/fault_detect.py: the lag-1 correlation of the change r_n - r_{n-L} -----------
@pytest.mark.parametrize(("noise", "velocity"), [((1e-4, 2e-3), True), ((1e-5, 0.0), False)])
def test_the_change_tests_noise_is_that_of_the_simulated_filter(noise: tuple[float, float],
                                                                velocity: bool) -> None:
    """Run the filter itself on measurement noise alone (the truth at rest, the model exact):
    its d estimate is then exactly the noise part the detector's terms describe. The std of
    d, the std of its change over the lag and the lag-1 correlations of both, measured on
    200,000 samples, are those estimator_noise states."""
    kf = TaskSpaceKalman(DT, noise, velocity_measured=velocity)
    dn = estimator_noise(kf)
    lag = dn.lag
    rng = np.random.default_rng(28)
    n = 200_000
    z = (rng.standard_normal((n, 4)) * np.repeat(noise, 2)).tolist()
    d = np.empty(n)
    for i, (z1x, z1y, z2x, z2y) in enumerate(z):
        kf.step(z1x, z1y, z2x, z2y, 0.0, 0.0)
        d[i] = kf.disturbance()[0]
    d = d[2000:]  # past the start-up transient
    y = d[lag:] - d[:-lag]  # the change test's difference
    assert np.std(d) == pytest.approx(dn.d_std, rel=0.03)
    assert np.std(y) == pytest.approx(dn.dchange_std, rel=0.03)
    assert np.corrcoef(d[1:], d[:-1])[0, 1] == pytest.approx(dn.rho1[0], abs=0.02)
    assert np.corrcoef(y[1:], y[:-1])[0, 1] == pytest.approx(dn.rho1[1], abs=0.02)


# -- taskspace/fault_detect_nd.py: the first change test needs a whole lag of history -------
@pytest.mark.parametrize("restart", [False, True])
def test_the_first_change_test_is_a_whole_lag_after_the_start(restart: bool) -> None:
    """dr = (r(t) - r(t - L dt)) / thr (the module docstring): the first sample that has a
    residual L samples before it is sample L. A ramp along motor 3 fails the test at every
    sample from there on, so the declaration (after P failing samples) is at sample
    L + P - 1, with alpha the ramp's change over L samples in units of the direction."""
    H = np.eye(4) * np.array([2.0, 1.0, 3.0, 0.5])
    det = ArmDetector(DT, sigma_d=np.full(4, 1e-4), drift=0.0)
    if restart:
        for r in np.random.default_rng(0).normal(0, 1e-5, (50, 4)):
            det.check(r, H, np.zeros(4, dtype=bool))
        det.restart()
    L, P = det.L, det.P
    slope = -0.02  # per sample, along H[2]
    found = []
    for i in range(L + P + 20):
        j, alpha, _ = det.check(slope * i * H[2], H, np.zeros(4, dtype=bool))
        if j is not None:
            found.append((i, j, alpha))
    assert found[0][:2] == (L + P - 1, 2)
    assert found[0][2] == pytest.approx(slope * L, rel=1e-9)


# -- sim/buffers.py: a streamed run gives its rows back and still ends right ---------------
def test_a_streamed_buffer_gives_back_the_rows_it_handed_out() -> None:
    """keep=False: every chunk goes out (here to no sink), its pages are given back (they
    read as zeros, :func:`clfadapt.io.memory.release_rows`), and the result holds the last
    sample and the metrics of the whole run, as the same rows kept in full give them."""
    n, k, chunk = 20_000, 3, 1000
    rng = np.random.default_rng(5)
    rows = rng.normal(size=(n, 14 + k))
    rows[:, 0] = np.arange(n) * DT
    rows[:, 13 + k] = (rng.random(n) < 0.2).astype(float)
    full = Buffers(n, k, np.eye(2), None, chunk)
    streamed = Buffers(n, k, np.eye(2), None, chunk, keep=False)
    for b in (full, streamed):
        pack, mem, size = b.writer()
        due = b.commit(0)
        for i in range(n):
            pack(mem, i * size, *rows[i].tolist())
            if i == due:
                due = b.commit(i + 1)
        b.commit(n)
        b.flush(final=True)
    a, s = full.result("completed", "", {}), streamed.result("completed", "", {})
    assert s.t.tolist() == [rows[-1, 0]] and s.meta["samples"] == n
    np.testing.assert_array_equal(s.x[-1], rows[-1, 1:5])
    assert s.metrics() == a.metrics()
    probe = np.ones((4 * 4096, 1))
    if release_rows(probe, 0, probe.shape[0]) > 0:  # madvise works on this machine
        # given back: the whole pages of the rows handed out read as zeros (a page that
        # straddles a chunk's end stays until the next one)
        gone = ~streamed.table[: n // 2].any(axis=1)
        assert gone.mean() > 0.9
        np.testing.assert_array_equal(full.table, rows)  # the kept table is untouched


# -- sim/controller_model.py: the default seed is the run's default seed ---------------------
def test_the_nominal_copy_without_a_seed_is_the_default_runs_model() -> None:
    """copy_of(plant, p) draws the documented stream default_rng([seed, 1]) with the seed of a
    default run (Scenario().seed): one uniform factor in [1 - p, 1 + p] per body for the
    mass and one for the inertia."""
    view = make_view("manipulator")
    mass0, inertia0 = view.model.body_mass.copy(), view.model.body_inertia.copy()
    nominal = NominalModel.copy_of(view, 10.0)
    f = np.random.default_rng([Scenario().seed, 1]).uniform(0.9, 1.1, (view.model.nbody - 1, 2))
    np.testing.assert_allclose(nominal.nominal.model.body_mass[1:], mass0[1:] * f[:, 0],
                               rtol=1e-12)
    np.testing.assert_allclose(nominal.nominal.model.body_inertia[1:],
                               inertia0[1:] * f[:, 1:2], rtol=1e-12)
    np.testing.assert_array_equal(view.model.body_mass, mass0)  # the plant keeps its own


# -- taskspace/law.py: W for every array type that holds Chat ---------------------------------
class _Tagged(np.ndarray):
    """An ndarray subclass (e.g. what a caller's own array type gives)."""


def test_W_is_eq_13_for_lists_and_array_subclasses() -> None:
    """W = V + 1/2 tr((Chat - C)^T Gamma^-1 (Chat - C)), by hand with Gamma^-1 from numpy,
    whatever holds Chat: an ndarray, a list of lists, an ndarray subclass."""
    gamma = np.array([[2.0, 0.3], [0.3, 1.0]])
    law = TaskSpaceLaw(gamma=gamma)
    C = np.array([[1.0, -0.5], [0.25, 2.0]])
    c_hat = np.array([[0.5, 0.7], [-1.0, 3.0]])
    E = c_hat - C
    want = 1.5 + 0.5 * float(np.trace(E.T @ np.linalg.inv(gamma) @ E))
    for ch in (c_hat, c_hat.tolist(), c_hat.view(_Tagged)):
        assert law.W(1.5, ch, C) == pytest.approx(want, rel=1e-12)
    assert law.W(1.5, C.tolist(), C) == pytest.approx(1.5, rel=1e-12)  # no error: W = V


# -- taskspace/fault_aware.py: a refused take-back names the motors (1-based) ----------------
class _Script:
    """A detector that declares ``script[n]`` (0-based motor) at its n-th check."""

    def __init__(self, script: dict[int, int]) -> None:
        self.script, self.n = script, 0

    def fresh(self) -> _Script:
        return self

    def check(self, t: float, x2x: float, x2y: float, excluded: list[bool]) -> int | None:
        self.n += 1
        return self.script.get(self.n - 1)

    def store(self, *args: object, **kwargs: object) -> None:
        pass

    def restart(self) -> None:
        pass


def test_a_refused_take_back_names_the_motors_it_would_leave() -> None:
    """Motors 1 and 3 push along the same line (J rows (1, 0) and (-1, 0)), motor 2 across.
    Motor 1 declared (three healthy): isolated. Motor 2 declared (two healthy): taking motor 1
    back would leave motors 1 and 3, parallel rows, so the declaration is refused, and the
    event says so with the motors' own numbers."""
    J = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]
    ctrl = FaultAwareController(mode="detect", detector=_Script({1: 0, 3: 1}), dt=1e-3)
    for _ in range(6):
        ctrl.law_floats(0.01, -0.005, 0.02, 0.01, [[1.0, 0.1], [0.1, 1.2]], J, [0.0, 0.0],
                        0.0, 0.0, 0.0, 0.0)
    ev = [(e.kind, e.motor) for e in ctrl.events if e.kind != "told"]
    assert ev == [("detected", 1), ("not-isolated", 2)]
    msg = ctrl.events[-1].message
    assert "taking motor 1 back for it would leave motors 1 and 3, whose rows are parallel" in msg


# -- sim/batch_ode.py: no settling time when only the final sample is inside the band --------
def test_a_batched_case_that_enters_the_band_at_its_last_sample_has_not_settled() -> None:
    """The 2% rule (:func:`clfadapt.io.result.settling_time`): nan when the norm is below the
    band only at the final sample (nothing shows that it stays). A single run of C1 finds the
    last sample above the band; a batched run that ends one sample after it has not settled,
    one that ends two samples after it settles at the time of the sample after it."""
    dt = 0.05
    long = run(Scenario(case="C1", duration=15.0, dt=dt))
    norm = np.linalg.norm(long.x, axis=1)
    last = int(np.flatnonzero(norm >= 0.02 * norm[0])[-1])
    assert 0 < last < long.t.size - 3
    for extra, want in ((1, math.nan), (2, long.t[last + 1]), (3, long.t[last + 1])):
        sc = Scenario(case="C1", duration=(last + extra) * dt, dt=dt)
        (out,), _ = simulate_scenarios([sc])
        assert out.samples == last + extra + 1
        got = out.metrics.settle_2pct_s
        assert (math.isnan(got) and math.isnan(want)) or got == pytest.approx(want, abs=1e-12)


# -- taskspace/law_compiled.py: paper-B's margin with a B of the caller's --------------------
def test_the_compiled_paper_B_margin_is_2_xT_P_B_x_for_any_B(monkeypatch) -> None:
    """The source the kernel compiles (``law_compiled.law``, run as Python): its a with a
    margin matrix B minus its a with B = 0 is the margin 2 X^T P B X, by numpy, for random
    full B (the paper's P B is diagonal, which hides the off-diagonal entries)."""
    from fractions import Fraction

    from clfadapt.taskspace import law_compiled as LC
    from clfadapt.taskspace.controller import TaskSpaceController

    monkeypatch.setattr(LC, "_fma", lambda a, b, c: float(Fraction(a) * Fraction(b)
                                                          + Fraction(c)))
    rng = np.random.default_rng(29)
    M = [[1.3, 0.2], [0.2, 0.9]]
    J = [[1.0, 0.2], [-0.3, 1.0], [-0.8, -0.6]]
    for _ in range(20):
        x = rng.normal(size=4)
        B = rng.normal(size=(4, 4))
        C = rng.normal(size=4).tolist()
        a = []
        for b in (B, np.zeros((4, 4))):
            ctrl = TaskSpaceController(law="paper-B", B=b, torque_bound=50.0)
            lp = LC.pack_law(ctrl, 3)
            out = LC.law(*x.tolist(), 0.0, 0.0, 0.0, 0.0, M[0][0], M[0][1], M[1][1],
                         [v for row in J for v in row], 0.1, -0.2, *C, lp, [0.0] * 3,
                         [0.0] * 4)
            assert out[-1] is True
            a.append(out[5])
        want = 2.0 * float(x @ ctrl.P @ B @ x)
        assert a[0] - a[1] == pytest.approx(want, rel=1e-9, abs=1e-9)


# -- sim/arm_loop.py: the arm's estimator with a sensor that measures velocity ---------------
def test_the_arms_estimator_with_measured_velocity_says_both_noise_levels() -> None:
    """A Gaussian joint sensor (position and velocity noise, no encoder) and the estimator:
    the run completes and its meta names the filter with both task-space noise levels; a std
    scales with the joint std, so the velocity's is the position's x 20 for joint noise
    (1e-4 rad, 2e-3 rad/s)."""
    import re

    from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
    from clfadapt.sim.arm_loop import ArmSettings, simulate_arm

    res = simulate_arm(from_mjcf(ARM7_XML, ee="ee"),
                       ArmSettings(duration=0.05, noise=(1e-4, 2e-3), estimator=True))
    assert res.status == "completed"
    m = re.fullmatch(r"kalman \(p, v measured, task noise (\S+), (\S+)\)", res.meta["estimator"])
    assert m is not None, res.meta["estimator"]
    sp, sv = float(m.group(1)), float(m.group(2))
    assert sp > 0.0 and sv / sp == pytest.approx(20.0, rel=0.01)


# -- sim/buffers.py: a thinned log (every > 1) keeps whole rows ------------------------------
@pytest.mark.parametrize("k", [2, 3])
def test_a_thinned_buffer_keeps_samples_0_every_2every_and_the_last_whole(k: int) -> None:
    """keep=True, every=3: the result holds samples 0, 3, 6, ... and the last one, every
    field of each (t, x, c_hat, tau, V, W, a, beta, saturated) as written, by the column
    order of the table (t | x | c_hat | tau | V | W | a | beta | saturated)."""
    n, chunk, every = 1000, 64, 3
    rng = np.random.default_rng(k)
    rows = rng.normal(size=(n, 14 + k))
    rows[:, 0] = np.arange(n) * DT
    rows[:, 13 + k] = (rng.random(n) < 0.3).astype(float)
    b = Buffers(n, k, np.eye(2), None, chunk, every=every)
    pack, mem, size = b.writer()
    due = b.commit(0)
    for i in range(n):
        pack(mem, i * size, *rows[i].tolist())
        if i == due:
            due = b.commit(i + 1)
    b.commit(n)
    b.flush(final=True)
    res = b.result("completed", "", {})
    idx = sorted({*range(0, n, every), n - 1})
    kept = rows[idx]
    np.testing.assert_array_equal(res.t, kept[:, 0])
    np.testing.assert_array_equal(res.x, kept[:, 1:5])
    np.testing.assert_array_equal(res.c_hat, kept[:, 5:9].reshape(-1, 2, 2))
    np.testing.assert_array_equal(res.tau, kept[:, 9:9 + k])
    for j, name in enumerate(("V", "W", "a", "beta")):
        np.testing.assert_array_equal(getattr(res, name), kept[:, 9 + k + j])
    np.testing.assert_array_equal(res.saturated, kept[:, 13 + k] != 0.0)
