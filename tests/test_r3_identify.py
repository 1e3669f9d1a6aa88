"""Issue 28, identification and the detector (taskspace/c_ident.py, taskspace/fault_detect.py):
the polygons' ages at a restart, the clamp on the identified C, the delay with which a slab
enters the set, and the alignment of the filtered regressor's history with the residual's.

References (none of them the code's own bookkeeping):

- *which slabs the set in use holds*, in closed form from the docstring's schedule: polygon 0
  restarts at pushes P, 2P, ..., polygon 1 half a period later (its data begin after push
  P // 2), the older one is used, and the slab pushed at n clips at push n + delay; a polygon
  restarted at push m holds the slabs that entered at pushes m+1..n. The slabs are encoded so
  that the set itself shows them: every slab is along u = (1, 0); row x's are nested
  intervals that shrink with the push index (its width says the *newest* slab held), row y's
  grow (its width says the *oldest*). A hand-computed run with one inconsistent slab checks
  the restart of an emptied polygon.
- *the clamp*: the thresholds of the docstring by hand at X2 = 0 (where the identified
  regressor and the prediction vanish), for given identified sets (a stub in place of the
  identifier's set): the velocity margin (c + max N) sqrt 2 k v_std with c the largest |C|
  over the set clamped to c_bound, and the slabs' half-widths with the per-row |C_a| clamped.
- *the delay*: the first sample at which the set leaves the start box, lag + persist samples
  (the docstring's default) or ``ident_delay`` after the first slab.
- *the alignment*: a residual that is exactly the identified prediction h~ - C_c u~
  (G * (Chat X2_{n-1}) and G * X2_{n-1} computed beside the detector, C_c the centre of a
  fixed set) makes both tests' statistics zero, the change test's only if r_{n-lag} is paired
  with u~_{n-lag}, h~_{n-lag}; the same residual one sample late does not.
- *the identified bounds themselves*: the static and the change test's thresholds of the
  fault detector's docstring ("Identifying C") in plain numpy for a fixed set and a known
  regressor (u~ from the filter's first step from rest by hand, or FilteredSignal beside the
  detector), against the largest ratio the detector reports for a known jump.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from clfadapt.taskspace.c_ident import CIdentifier, CSet, FilteredSignal
from clfadapt.taskspace.estimator import TaskSpaceKalman
from clfadapt.taskspace.fault_detect import DetectorNoise, ResidualDetector, noisy_detector

DT = 1e-3
B = 50.0  # the start box |C_ai| <= B
W_X, W_Y, EPS = 45.0, 5.0, 0.05  # row x: |C_x1| <= W_X - EPS n; row y: |C_y1| <= W_Y + EPS n


@pytest.fixture(scope="module")
def A() -> np.ndarray:
    return TaskSpaceKalman(DT, (1e-5, 1e-3), velocity_measured=True).gain.A


# -- the ages of the staggered polygons ------------------------------------------------------
def _held(n: int, P: int, D: int, every: int) -> list[int]:
    """The slabs (their push indices) in the set in use after push n (1-based)."""
    age0 = n % P
    age1 = n - P // 2 if n < P // 2 else (n - P // 2) % P
    age = age0 if age0 >= age1 else age1
    if age <= 0:
        return []
    return [m - D for m in range(n - age + 1, n + 1) if m - D >= 1 and m % every == 0]


def _extent(verts: list[tuple[float, float]]) -> tuple[float, float]:
    xs = [v[0] for v in verts]
    return min(xs), max(xs)


def _push_encoded(idn: CIdentifier, n: int, swap: bool = False) -> None:
    """Slab n: row x shrinking, row y growing with n (``swap``: the other way round)."""
    shrink, grow = W_X - EPS * n, W_Y + EPS * n
    idn.push([1.0, 0.0, 0.0, 0.0], 0.0, 0.0, *((grow, shrink) if swap else (shrink, grow)))


@pytest.mark.parametrize("swap", [False, True])
@pytest.mark.parametrize(("P", "D", "every"), [(40, 7, 1), (41, 0, 1), (10, 25, 1), (2, 3, 1),
                                              (30, 5, 3), (7, 1, 2)])
def test_the_set_in_use_holds_the_slabs_of_its_schedule(A: np.ndarray, P: int, D: int,
                                                         every: int, swap: bool) -> None:
    """Every push, the newest and the oldest slab of the set in use (each row's restart is
    seen: with ``swap`` row x tells the oldest)."""
    idn = CIdentifier(A, B, delay=D, period=P, every=every)
    for n in range(1, 8 * P + D + 20):
        _push_encoded(idn, n, swap)
        held = _held(n, P, D, every)
        rx, ry = idn.current().rows
        if swap:
            rx, ry = ry, rx
        if not held:
            assert _extent(rx) == pytest.approx((-B, B)) and _extent(ry) == pytest.approx((-B, B))
            continue
        newest, oldest = max(held), min(held)
        assert _extent(rx) == pytest.approx((-(W_X - EPS * newest), W_X - EPS * newest),
                                            abs=1e-9), (n, held)
        assert _extent(ry) == pytest.approx((-(W_Y + EPS * oldest), W_Y + EPS * oldest),
                                            abs=1e-9), (n, held)
    assert idn.emptied == 0


def test_the_set_in_use_holds_half_a_period_to_a_period_of_data(A: np.ndarray) -> None:
    """The docstring's claim, from the schedule: once both polygons run, the set in use holds
    between P/2 and P - 1 slabs (every = 1, no delay)."""
    P = 20
    idn = CIdentifier(A, B, delay=0, period=P)
    for n in range(1, 6 * P):
        _push_encoded(idn, n)
        if n >= P:
            rx, ry = idn.current().rows
            newest = round((W_X - _extent(rx)[1]) / EPS)
            oldest = round((_extent(ry)[1] - W_Y) / EPS)
            assert newest == n and P // 2 <= newest - oldest + 1 <= P - 1, n


def test_an_emptied_polygon_restarts_alone_with_age_zero(A: np.ndarray) -> None:
    """Period 40, delay 5; at push 30 a row-y slab [5.5, 6.0] that the older polygon (holding
    slabs 1..29, row y within +-5.1) cannot hold, but the younger (slabs 16..29, +-6.6) can.
    It enters at push 35: the older empties and restarts (age 0), the younger is in use, clipped
    to [5.5, 6.0]; at push 60 the younger's periodic restart (its age reaches 40: it started
    at push 20) leaves the restarted one in use, with the slabs that entered at pushes 36..60
    (slabs 31..55: +-8.1); at 75 the first one's own restart (age 40 since 35) hands back."""
    idn = CIdentifier(A, B, delay=5, period=40)
    ys = {}
    for n in range(1, 80):
        if n == 30:
            idn.push([1.0, 0.0, 0.0, 0.0], 0.0, -5.75, 10.0, 0.25)
        else:
            idn.push([1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 10.0, W_Y + 0.1 * n)
        ys[n] = _extent(idn.current().rows[1])
        if n > 5:  # row x: every slab +-10
            assert _extent(idn.current().rows[0]) == pytest.approx((-10.0, 10.0))
    assert ys[34] == pytest.approx((-5.1, 5.1))
    for n in (35, 47, 59):
        assert ys[n] == pytest.approx((5.5, 6.0)), n
    assert ys[60] == pytest.approx((-8.1, 8.1))
    assert ys[74] == pytest.approx((-8.1, 8.1))  # 36..74 entered: slabs 31..69
    assert ys[75] == pytest.approx((-10.6, 10.6))  # the younger: 61..75 entered, slabs 56..70
    assert idn.emptied == 1


def test_reset_is_a_new_identifier(A: np.ndarray) -> None:
    """After reset the identifier behaves as a new one on the same data: the filter, the
    pending slabs, both polygons' ages and the ``every`` phase start again."""
    rng = np.random.default_rng(3)
    C = np.array([[4.0, -2.0], [1.5, 3.0]])

    def feed(idn: CIdentifier, i0: int, n: int) -> list:
        out = []
        g = FilteredSignal(A, 2)
        for i in range(i0, i0 + n):
            u = 0.1 * np.array([np.cos(0.02 * i), np.sin(0.031 * i)])
            r = g.step(list(-C @ u + rng.uniform(-0.05, 0.05, 2)))
            idn.push(idn.filtered(u[0], u[1], 0.0, 0.0), r[0], r[1], 0.06, 0.06)
            out.append([list(v) for v in idn.current().rows])
        return out

    used = CIdentifier(A, B, delay=9, period=60, every=2)
    feed(used, 0, 137)
    used.reset()
    state = rng.bit_generator.state
    got = feed(used, 500, 200)
    rng.bit_generator.state = state
    want = feed(CIdentifier(A, B, delay=9, period=60, every=2), 500, 200)
    assert got == want and used.emptied == 0


# -- the detector: hand-made noise terms, M = I, three rows, no friction ----------------------
M_I = [[1.0, 0.0], [0.0, 1.0]]
J3 = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]
NZ = DetectorNoise(d_std=0.01, dchange_std=0.5, v_std=0.002, k=5.0, spread=1.25, lag=15)
N_BOX = (0.5, 1.0)


def _detector(A: np.ndarray, **kw: object) -> ResidualDetector:
    return ResidualDetector(DT, N_BOX, noise=NZ, lag=NZ.lag, identify=True,
                            filter_A=tuple(tuple(float(v) for v in row) for row in A), **kw)


def _stub(det: ResidualDetector, rows: tuple[list, list]) -> list:
    """The identified set fixed to ``rows``; the slabs the detector pushes, recorded."""
    pushed: list = []
    det._ident.current = lambda: CSet(rows)  # type: ignore[union-attr,method-assign]
    det._ident.push = lambda f, rx, ry, wx, wy: pushed.append((wx, wy))  # type: ignore[union-attr,method-assign]
    return pushed


BOX = [(-B, -B), (B, -B), (B, B), (-B, B)]
SMALL = ([(3.0, 4.0), (-3.0, 4.0), (0.0, -2.0)], [(1.0, 1.0), (2.0, 0.0), (0.0, 2.0)])
BIG = ([(40.0, 0.0), (0.0, 40.0), (-28.0, -28.0)], [(45.0, 0.0), (0.0, 45.0), (-30.0, -30.0)])
ONE_OUT = ([(60.0, 0.0), (0.0, 30.0), (-30.0, 0.0)], SMALL[1])


@pytest.mark.parametrize(("rows", "c_rows"), [
    ((BOX, BOX), (B, B)),  # the box's corners are B sqrt 2 out: clamped to B
    (SMALL, (5.0, 2.0)),
    (BIG, (40.0, 45.0)),  # each row inside, together sqrt(40^2 + 45^2) = 60 > B
    (ONE_OUT, (B, 2.0)),  # one vertex of row x beyond B
])
def test_the_clamp_on_the_identified_c(A: np.ndarray, rows: tuple, c_rows: tuple) -> None:
    """At X2 = 0 the thresholds hold only the floor and the noise margins: the static strip of
    J_2 = (0, 1) against r = (r0, 0) reads |r0| / (spread floor + vmar + k d_std), with
    vmar = (min(|(c_x, c_y)|, c_bound) + max N) sqrt 2 k v_std; the slab of row a has the
    half-width spread floor + (c_a sqrt 2 + N_a) k v_std + k d_std |M_a|. c_a: the largest
    |C_a| over the set, at most c_bound."""
    det = _detector(A)
    pushed = _stub(det, rows)
    det.store(M_I, J3, 0.0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0), [0.0, 0.0, 0.0])
    r0 = 0.37
    assert det.check_residual(DT, r0, 0.0, 0.0, 0.0, [False] * 3) is None
    ke, ks = NZ.k * NZ.v_std, NZ.k * NZ.d_std
    c = min(math.hypot(*c_rows), B)
    vmar = (c + max(N_BOX)) * math.sqrt(2.0) * ke
    assert det.max_ratio == pytest.approx(r0 / (NZ.spread * det.floor + vmar + ks), rel=1e-12)
    (wx, wy), = pushed
    assert wx == pytest.approx(NZ.spread * det.floor + (c_rows[0] * math.sqrt(2) + N_BOX[0]) * ke
                               + ks, rel=1e-12)
    assert wy == pytest.approx(NZ.spread * det.floor + (c_rows[1] * math.sqrt(2) + N_BOX[1]) * ke
                               + ks, rel=1e-12)


# -- the delay ---------------------------------------------------------------------------------
def _first_change(det: ResidualDetector, n: int = 80) -> int:
    """The check (1-based) after which the identified set first leaves the start box, for
    X2 = (0.5, 0.2) m/s from the start, Chat = 0 and r = 0 (C = 0: the slabs are centred)."""
    box = [list(v) for v in det._ident.current().rows]  # type: ignore[union-attr]
    det.store(M_I, J3, 0.0, 0.0, 0.5, 0.2, (0.0, 0.0, 0.0, 0.0), [0.0, 0.0, 0.0])
    for i in range(1, n):
        det.check_residual(i * DT, 0.0, 0.0, 0.5, 0.2, [False] * 3)
        det.store(M_I, J3, 0.0, 0.0, 0.5, 0.2, (0.0, 0.0, 0.0, 0.0), [0.0, 0.0, 0.0])
        if [list(v) for v in det._ident.current().rows] != box:  # type: ignore[union-attr]
            return i
    raise AssertionError("the set never changed")


@pytest.mark.parametrize(("lag", "persist", "delay", "want"), [
    (15, 10, None, 25),  # the default: lag + persist
    (20, 7, None, 27),
    (15, 10, 0, 0),
    (15, 10, 3, 3),
])
def test_a_slab_enters_the_set_delay_samples_late(A: np.ndarray, lag: int, persist: int,
                                                  delay: int | None, want: int) -> None:
    nz = NZ._replace(lag=lag, v_std=1e-7, d_std=1e-7)
    det = ResidualDetector(DT, (0.0, 0.0), noise=nz, lag=lag, persist=persist, identify=True,
                           ident_delay=delay,
                           filter_A=tuple(tuple(float(v) for v in row) for row in A))
    assert _first_change(det) == 1 + want  # the first slab is pushed at check 1


def test_the_run_layers_detector_waits_lag_plus_persist() -> None:
    """noisy_detector (the run layer's) with identification: the lag is the filter's 90 %
    time plus persist (35 samples at 1 ms), the slabs enter 45 samples late."""
    kf = TaskSpaceKalman(DT, (1e-5, 1e-3), velocity_measured=True)
    det = noisy_detector(kf, (0.0, 0.0), identify=True)
    assert det.lag == 35 and det.persist == 10
    assert _first_change(det, 120) == 1 + 45


# -- the alignment of the filtered regressor's history with the residual's --------------------
CHAT = (3.0, -1.0, 2.0, 4.0)
FIXED = ([(6.0, -1.0), (9.0, 2.0), (5.0, 4.0)], [(-2.0, 3.0), (1.0, 1.0), (0.0, 7.0), (-3.0, 5.0)])


def _x2(i: int) -> tuple[float, float]:
    return 0.3 * math.sin(0.05 * i) + 0.1 * math.cos(0.23 * i), 0.2 * math.cos(0.07 * i)


def _run_exact(A: np.ndarray, shift: int, n: int = 150, restart_at: int | None = None
               ) -> float:
    """The detector on r_n = (h~ - C_c u~) of sample n - shift, u~ = G * X2_{n-1} and
    h~ = G * (Chat X2_{n-1}) computed beside it, C_c the centre of the fixed set FIXED."""
    det = _detector(A)
    _stub(det, FIXED)
    cen = [np.mean(np.array(v), axis=0) for v in FIXED]
    g = FilteredSignal(A, 4)
    c11, c12, c21, c22 = CHAT
    pred = []
    det.store(M_I, J3, 0.0, 0.0, *_x2(0), CHAT, [0.0, 0.0, 0.0])
    for i in range(1, n):
        px, py = _x2(i - 1)
        ux, uy, hx, hy = g.step([px, py, c11 * px + c12 * py, c21 * px + c22 * py])
        pred.append((hx - cen[0] @ (ux, uy), hy - cen[1] @ (ux, uy)))
        rx, ry = pred[max(len(pred) - 1 - shift, 0)]
        if i == restart_at:
            det.restart()
        assert det.check_residual(i * DT, rx, ry, *_x2(i), [False] * 3) is None
        det.store(M_I, J3, 0.0, 0.0, *_x2(i), CHAT, [0.0, 0.0, 0.0])
    return det.max_ratio


def test_the_change_test_pairs_each_residual_with_its_own_regressor(A: np.ndarray) -> None:
    assert _run_exact(A, 0) < 1e-9
    assert _run_exact(A, 0, restart_at=60) < 1e-9  # after a restart too
    assert _run_exact(A, 1) > 1e-3  # one sample late: the test can see a misalignment


def test_restart_keeps_the_identified_set_and_fresh_forgets_it(A: np.ndarray) -> None:
    """restart() (a swap of the belief) keeps the set of C; fresh() starts from the box."""
    det = _detector(A, ident_delay=0)
    det.store(M_I, J3, 0.0, 0.0, 0.5, 0.2, (0.0, 0.0, 0.0, 0.0), [0.0, 0.0, 0.0])
    for i in range(1, 40):
        det.check_residual(i * DT, 0.0, 0.0, 0.5, 0.2, [False] * 3)
        det.store(M_I, J3, 0.0, 0.0, 0.5, 0.2, (0.0, 0.0, 0.0, 0.0), [0.0, 0.0, 0.0])
    before = [list(v) for v in det._ident.current().rows]  # type: ignore[union-attr]
    assert _extent(before[0]) != pytest.approx((-B, B))
    det.restart()
    assert [list(v) for v in det._ident.current().rows] == before  # type: ignore[union-attr]
    new = det.fresh()
    assert [list(v) for v in new._ident.current().rows] == [BOX, BOX]  # type: ignore[union-attr]


# -- the identified static bound, by hand at the first sample ----------------------------------
@pytest.mark.parametrize("offset", [(0.9, 0.0), (0.0, -0.7), (0.5, -0.5), (0.3, 0.8)])
def test_the_identified_static_bound_by_hand(A: np.ndarray, offset: tuple[float, float]) -> None:
    """First sample after X2_0 = (0.4, -0.3): u~ = (1 - A_dd) X2_0 (the error recursion's first
    step from rest), h~ = Chat u~; with the set fixed to FIXED (centre C_c), the residual
    r = h~ - C_c u~ + offset is tested on strip j against spread (|N X2_0| + floor) + vmar
    + k d_std |M n_j| + sum_a rad_a |n_j,a|, rad_a = max over the set of |(C_a - C_c,a) . u~|,
    and on the disc against the same without the strip terms plus k d_std |M|_2 sqrt 2 +
    |rad| (M = I, no friction)."""
    det = _detector(A)
    _stub(det, FIXED)
    x2 = np.array([0.4, -0.3])
    ch = np.array(CHAT).reshape(2, 2)
    det.store(M_I, J3, 0.0, 0.0, *x2, CHAT, [0.0, 0.0, 0.0])
    u = (1.0 - A[2, 2]) * x2
    cen = [np.mean(np.array(v), axis=0) for v in FIXED]
    pred = ch @ u - np.array([cen[0] @ u, cen[1] @ u])
    rad = np.array([np.max(np.abs((np.array(v) - c) @ u)) for v, c in zip(FIXED, cen, strict=True)])
    cmax = [max(math.hypot(*p) for p in v) for v in FIXED]
    ke, ks = NZ.k * NZ.v_std, NZ.k * NZ.d_std
    vmar = (min(math.hypot(*cmax), B) + max(N_BOX)) * math.sqrt(2.0) * ke
    rho = NZ.spread * (math.hypot(N_BOX[0] * x2[0], N_BOX[1] * x2[1]) + det.floor) + vmar
    off = np.array(offset)
    ratios = []
    for jx, jy in J3:
        nj = math.hypot(jx, jy)
        thr = rho + ks + rad[0] * abs(jy) / nj + rad[1] * abs(jx) / nj
        ratios.append(abs(off[0] * jy - off[1] * jx) / nj / thr)
    ratios.append(np.hypot(*off) / (rho + ks * math.sqrt(2.0) + np.hypot(*rad)))
    r = pred + off
    det.check_residual(DT, r[0], r[1], 0.1, 0.1, [False] * 3)
    assert rad[0] != pytest.approx(rad[1], rel=0.1)  # the rows' radii are told apart
    assert det.max_ratio == pytest.approx(max(ratios), rel=1e-9)


def test_the_identified_change_bound_by_hand(A: np.ndarray) -> None:
    """After 200 samples of a residual that is exactly the prediction, a jump ``off``: the
    change test reads off against spread (|N X2_n| + |N X2_{n-lag}| + 2 floor) + 2 vmar
    + k dchange_std |M n_j| + sum_a rad1_a |n_j,a|, rad1_a = max over the set of
    |(C_a - C_c,a) . (u~_n - u~_{n-lag})| (the static test as above; the larger ratio is
    reported)."""
    nz = NZ._replace(dchange_std=0.002, d_std=0.05, v_std=1e-5)
    nb = (0.05, 0.1)
    det = ResidualDetector(DT, nb, noise=nz, lag=nz.lag, identify=True,
                           filter_A=tuple(tuple(float(v) for v in row) for row in A))
    _stub(det, FIXED)
    cen = [np.mean(np.array(v), axis=0) for v in FIXED]
    ch = np.array(CHAT).reshape(2, 2)
    g = FilteredSignal(A, 2)
    us, x2s = [], []
    off = np.array([0.6, -0.25])
    det.store(M_I, J3, 0.0, 0.0, *_x2(0), CHAT, [0.0, 0.0, 0.0])
    L = nz.lag
    n = 200
    for i in range(1, n + 1):
        px, py = _x2(i - 1)
        x2s.append(np.array([px, py]))
        u = np.array(g.step([px, py]))
        us.append(u)
        pred = ch @ u - np.array([cen[0] @ u, cen[1] @ u])  # h~ = G * (Chat X2) = Chat u~
        r = pred + (off if i == n else 0.0)
        if i == n:
            det.max_ratio = 0.0  # this sample's ratios only
        det.check_residual(i * DT, r[0], r[1], *_x2(i), [False] * 3)
        det.store(M_I, J3, 0.0, 0.0, *_x2(i), CHAT, [0.0, 0.0, 0.0])
    u, ub, x2, x2b = us[-1], us[-1 - L], x2s[-1], x2s[-1 - L]
    du = u - ub
    cmax = [max(math.hypot(*p) for p in v) for v in FIXED]
    ke, ks, kc = nz.k * nz.v_std, nz.k * nz.d_std, nz.k * nz.dchange_std
    vmar = (min(math.hypot(*cmax), B) + max(nb)) * math.sqrt(2.0) * ke
    nd = math.hypot(nb[0] * x2[0], nb[1] * x2[1])
    ndb = math.hypot(nb[0] * x2b[0], nb[1] * x2b[1])
    rad = np.array([np.max(np.abs((np.array(v) - c) @ u)) for v, c in zip(FIXED, cen, strict=True)])
    rad1 = np.array([np.max(np.abs((np.array(v) - c) @ du))
                     for v, c in zip(FIXED, cen, strict=True)])
    rho = nz.spread * (nd + det.floor) + vmar
    rho1 = nz.spread * (nd + ndb + 2.0 * det.floor) + 2.0 * vmar
    ratios = []
    for jx, jy in J3:
        nj = math.hypot(jx, jy)
        cross = abs(off[0] * jy - off[1] * jx) / nj
        ratios.append(cross / (rho + ks + rad[0] * abs(jy) / nj + rad[1] * abs(jx) / nj))
        ratios.append(cross / (rho1 + kc + rad1[0] * abs(jy) / nj + rad1[1] * abs(jx) / nj))
    ratios.append(np.hypot(*off) / (rho + ks * math.sqrt(2.0) + np.hypot(*rad)))
    change = ratios[1:6:2]
    assert max(change) > max(ratios[0:6:2] + ratios[6:])  # the change test is the larger
    assert det.max_ratio == pytest.approx(max(ratios), rel=1e-9)


@pytest.mark.parametrize(("bound", "quarantine", "want_delay", "want_on"), [
    (0.0, None, 25, False),  # no payload bound: the detector before the rules, bit for bit
    (1.0, None, 100, True),  # with it: DETECT_IDENT_DELAY and the quarantine
    (0.0, True, 25, True),  # set explicitly
    (1.0, False, 100, False),
])
def test_the_rules_for_a_growing_loss_apply_with_a_payload_bound(
        A: np.ndarray, bound: float, quarantine: bool | None, want_delay: int,
        want_on: bool) -> None:
    """fault_detect's "Where the rules apply": the longer wait and the quarantine are the
    default only with a payload bound (the healthy set then holds on every path measured)."""
    nz = NZ._replace(lag=15, v_std=1e-7, d_std=1e-7)
    det = ResidualDetector(DT, (0.0, 0.0), noise=nz, lag=15, persist=10, identify=True,
                           payload_bound=bound, ident_quarantine=quarantine,
                           filter_A=tuple(tuple(float(v) for v in row) for row in A))
    assert det._ident is not None and det._ident.delay == want_delay
    det._ident._pend.append(object())  # a slab waiting
    det._quarantine()
    assert (len(det._ident._pend) == 0) == want_on
