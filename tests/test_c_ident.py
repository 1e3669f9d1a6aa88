"""Set-membership identification of C (clfadapt.taskspace.c_ident): the polygon against
scipy's linprog, the filtered regressor against the filter's step response and a direct
convolution, a synthetic residual with a known C, and the detector that uses the set."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from clfadapt.taskspace.c_ident import CIdentifier, FilteredSignal, Polygon
from clfadapt.taskspace.estimator import TaskSpaceKalman, step_response

DT = 1e-3


@pytest.fixture(scope="module")
def kf() -> TaskSpaceKalman:
    return TaskSpaceKalman(DT, (1e-5, 1e-3), velocity_measured=True)


@pytest.mark.parametrize("seed", range(6))
def test_polygon_matches_linprog(seed):
    """Random slabs through a box: the polygon's support in random directions is linprog's
    optimum over the same constraints, and it is empty exactly when linprog is infeasible."""
    rng = np.random.default_rng(seed)
    b = 10.0
    p = Polygon(b)
    A_ub, b_ub = [], []
    x0 = rng.uniform(-3, 3, 2)
    for _ in range(12):
        a = rng.standard_normal(2)
        c = a @ x0 + rng.normal(0, 1.5)
        w = rng.uniform(0.5, 4.0)
        p.slab(a[0], a[1], c - w, c + w)
        A_ub += [a, -a]
        b_ub += [c + w, -(c - w)]
    bounds = [(-b, b), (-b, b)]
    for _ in range(5):
        d = rng.standard_normal(2)
        lp_min = linprog(d, A_ub=A_ub, b_ub=b_ub, bounds=bounds)
        lp_max = linprog(-d, A_ub=A_ub, b_ub=b_ub, bounds=bounds)
        assert p.empty() == (lp_min.status == 2)
        if not p.empty():
            lo, hi = p.support(d[0], d[1])
            assert lo == pytest.approx(lp_min.fun, abs=1e-7)
            assert hi == pytest.approx(-lp_max.fun, abs=1e-7)


def test_polygon_empties_on_disjoint_slabs():
    p = Polygon(5.0)
    p.slab(1.0, 0.0, 1.0, 2.0)
    assert not p.empty()
    p.slab(1.0, 0.0, 3.0, 4.0)
    assert p.empty() and p.support(1.0, 0.0) == (0.0, 0.0)


def test_filtered_signal_is_the_filters_response(kf):
    """A unit step gives step_response; a random signal gives its convolution with the
    impulse response (the differences of the step response)."""
    A = kf.gain.A
    f = FilteredSignal(A, 2)
    n = 300
    rng = np.random.default_rng(1)
    s = rng.standard_normal(n)
    out = np.array([f.step([1.0, float(v)]) for v in s])
    sr = step_response(A, n)
    assert np.max(np.abs(out[:, 0] - sr)) < 1e-12
    g = np.diff(np.concatenate(([0.0], sr)))
    conv = np.convolve(s, g)[:n]
    assert np.max(np.abs(out[:, 1] - conv)) < 1e-9


def test_filtered_signal_matches_the_kalman_filter(kf):
    """The filter itself, noise-free measurements of a double integrator driven by an
    unknown acceleration s (the model predicts 0): its d^ is FilteredSignal's G * s."""
    k2 = TaskSpaceKalman(DT, kf.noise, velocity_measured=True, q=kf.q)
    f = FilteredSignal(kf.gain.A, 1)
    p = v = 0.0
    k2.step(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    err = 0.0
    for i in range(1, 400):
        s = np.sin(0.03 * i) + (0.5 if i > 150 else 0.0)
        v += DT * s
        p += DT * v
        k2.step(p, 0.0, v, 0.0, 0.0, 0.0)
        err = max(err, abs(k2.disturbance()[0] - f.step([s])[0]))
    assert err < 1e-9


def _synthetic(kf, C, n, w_e, seed=0):
    """u rotating (0.1 m/s), Chat = 0, r = G * (-C u + e) with |e_a| <= w_e: the identifier
    fed with half-widths w = spread w_e."""
    rng = np.random.default_rng(seed)
    sp = kf.disturbance_l1()
    g = FilteredSignal(kf.gain.A, 2)
    idn = CIdentifier(kf.gain.A, 50.0, delay=45, period=10**9)
    areas = []
    for i in range(n):
        t = i * DT
        u = 0.1 * np.array([np.cos(3 * t), np.sin(3 * t)])
        e = rng.uniform(-w_e, w_e, 2)
        r = g.step(list(-C @ u + e))
        fl = idn.filtered(u[0], u[1], 0.0, 0.0)
        idn.push(fl, r[0], r[1], sp * w_e, sp * w_e)
        if i % 500 == 499:
            v = np.array(idn.current().rows[0])
            x, y = v[:, 0], v[:, 1]
            areas.append(0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))
    return idn, areas


def _inside(verts, c):
    v = np.array(verts)
    edges = np.roll(v, -1, axis=0) - v
    cross = edges[:, 0] * (c[1] - v[:, 1]) - edges[:, 1] * (c[0] - v[:, 0])
    return bool(np.all(cross >= -1e-9))


def test_identified_set_holds_c_and_shrinks(kf):
    C = np.array([[4.0, -2.0], [1.5, 3.0]])
    idn, areas = _synthetic(kf, C, 3000, 0.05)
    rows = idn.current().rows
    assert _inside(rows[0], C[0]) and _inside(rows[1], C[1])
    assert areas[-1] < 5.0 and areas[-1] <= areas[0]  # of the box's 1e4
    assert idn.emptied == 0


def test_too_narrow_slabs_exclude_c(kf):
    """With half-widths a tenth of what e needs, the set loses C (or empties): the test of
    the containment above can fail."""
    C = np.array([[4.0, -2.0], [1.5, 3.0]])
    rng = np.random.default_rng(2)
    g = FilteredSignal(kf.gain.A, 2)
    idn = CIdentifier(kf.gain.A, 50.0, delay=0, period=10**9)
    for i in range(3000):
        u = 0.1 * np.array([np.cos(3e-3 * i), np.sin(3e-3 * i)])
        r = g.step(list(-C @ u + rng.uniform(-0.05, 0.05, 2)))
        idn.push(idn.filtered(u[0], u[1], 0.0, 0.0), r[0], r[1], 0.005, 0.005)
    rows = idn.current().rows
    assert idn.emptied > 0 or not (_inside(rows[0], C[0]) and _inside(rows[1], C[1]))


def test_scenario_field_is_named_and_reaches_the_detector():
    """detect_identify (default on) reaches the detector of a kalman + detect run; off, it
    adds the token "noident" to the run's name; the CLI's --detect-identify sets it."""
    import dataclasses

    from clfadapt.run.cli import build_parser, scenario_of
    from clfadapt.run.names import scenario_tag
    from clfadapt.run.scenarios import Scenario, run

    base = Scenario(plant="manipulator", encoder=65536, estimator="kalman", fault_mode="detect",
                    duration=0.05)
    assert base.detect_identify and "ident" not in scenario_tag(base)
    off = dataclasses.replace(base, detect_identify=False)
    assert "_noident" in scenario_tag(off)
    assert run(base).meta["detector_ident_emptied"] == 0
    assert "detector_ident_emptied" not in run(off).meta
    for flag, want in ((["--detect-identify", "off"], False), ([], True)):
        args = build_parser().parse_args(["--plant", "manipulator", *flag])
        assert scenario_of(args, "C1", "manipulator").detect_identify is want
