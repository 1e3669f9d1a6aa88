"""Property-based tests (Hypothesis, issue 19): every spec parser round-trips what it accepts
and refuses with a one-line ConfigurationError what it must not accept; the references are
continuous with derivatives that match finite differences of their positions; the detector
never alarms on a residual inside its healthy set; a resumed sweep equals an uninterrupted
one."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from clfadapt.errors import ConfigurationError
from clfadapt.run.imperfections import parse_encoder, parse_noise
from clfadapt.sim.faults import FaultKind, parse_fault, parse_faults
from clfadapt.sim.payload import parse_payload
from clfadapt.sim.references import Circle, Lissajous, MinJerk, parse_reference
from clfadapt.taskspace.fault_detect import ResidualDetector

SMALL = settings(max_examples=40, deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.function_scoped_fixture])
finite = st.floats(-1e6, 1e6, allow_nan=False)
nonneg = st.floats(0.0, 1e6)
positive = st.floats(1e-3, 1e3)
bad_number = st.sampled_from(["nan", "inf", "-inf", "x", "", "1e", "--1"])


def _one_line(exc: pytest.ExceptionInfo[BaseException]) -> None:
    assert "\n" not in str(exc.value) and str(exc.value)


# -- faults -----------------------------------------------------------------------------------
@given(st.integers(1, 3), st.sampled_from(["off", "stuck", "gain"]), st.floats(0.0, 1.0),
       nonneg)
@SMALL
def test_a_fault_spec_round_trips(motor: int, kind: str, g: float, t: float) -> None:
    what = f"gain={g!r}" if kind == "gain" else kind
    f = parse_fault(f"  motor{motor}:{what}@{t!r} ")
    assert (f.motor, f.kind.value, f.t, f.index) == (motor, kind, t, motor - 1)
    if kind == "gain":
        assert f.gain == g
    elif kind == "off":
        assert f.gain == 0.0
    else:
        assert f.kind is FaultKind.STUCK and math.isnan(f.gain)
    again = parse_fault(f.spec())
    assert (again.motor, again.kind) == (f.motor, f.kind)
    assert again.t == pytest.approx(f.t, rel=1e-5)


@given(st.one_of(
    st.builds(lambda m: f"motor{m}:off@1", st.integers(4, 99)),
    st.builds(lambda m: f"motor{m}:off@1", st.just(0)),
    st.builds(lambda t: f"motor1:off@{t!r}", st.floats(-1e6, -1e-9)),
    st.builds(lambda g: f"motor2:gain={g!r}@1", st.one_of(st.floats(1.0001, 1e3),
                                                           st.floats(-1e3, -1e-9))),
    st.builds(lambda s: f"motor1:off@{s}", bad_number),
    st.builds(lambda s: f"motor1:gain={s}@1", bad_number.filter(lambda s: s != "inf")),
    st.sampled_from(["motor1:on@1", "motor:off@1", "motor1off@1", "m1:off@1", "motor1:off"]),
))
@SMALL
def test_a_bad_fault_spec_is_refused_in_one_line(spec: str) -> None:
    with pytest.raises(ConfigurationError) as exc:
        parse_fault(spec)
    _one_line(exc)


@given(st.permutations([1, 2, 3]), st.lists(nonneg, min_size=3, max_size=3))
@SMALL
def test_faults_are_sorted_by_time_then_motor_and_one_per_motor(order: list[int],
                                                               ts: list[float]) -> None:
    specs = [f"motor{m}:off@{t!r}" for m, t in zip(order, ts, strict=True)]
    got = parse_faults(specs)
    assert [(f.t, f.motor) for f in got] == sorted(zip(ts, order, strict=True))
    with pytest.raises(ConfigurationError, match="two faults"):
        parse_faults([*specs, f"motor{order[0]}:stuck@0"])
    same = parse_faults([f"motor{m}:off@1" for m in order])  # one time: by motor
    assert [f.motor for f in same] == [1, 2, 3]


# -- noise, encoder, payload ------------------------------------------------------------------
@given(nonneg, nonneg)
@SMALL
def test_noise_round_trips(p: float, v: float) -> None:
    assert parse_noise(f"{p!r},{v!r}") == (p, v)


@given(st.one_of(
    st.builds(lambda p, v: f"{p!r},{v!r}", st.floats(-1e6, -1e-12), nonneg),
    st.builds(lambda p, v: f"{p!r},{v!r}", nonneg, st.floats(-1e6, -1e-12)),
    st.builds(lambda s: f"{s},1", bad_number),
    st.sampled_from(["1", "1,2,3", "", ","])))
@SMALL
def test_bad_noise_is_refused_in_one_line(text: str) -> None:
    with pytest.raises(ConfigurationError) as exc:
        parse_noise(text)
    _one_line(exc)


@given(st.integers(4, 10**7), st.one_of(st.none(), st.floats(0.0, 10.0)))
@SMALL
def test_encoder_round_trips(cpr: int, tau: float | None) -> None:
    text = str(cpr) if tau is None else f"{cpr},{tau!r}"
    assert parse_encoder(text) == (cpr, tau)


@given(st.one_of(st.integers(-100, 3).map(str), st.sampled_from(["4.5", "x", "8,-1", "8,1,2",
                                                                 "8,nan", ""])))
@SMALL
def test_bad_encoder_is_refused_in_one_line(text: str) -> None:
    with pytest.raises(ConfigurationError) as exc:
        parse_encoder(text)
    _one_line(exc)


@given(nonneg, nonneg)
@SMALL
def test_payload_round_trips(kg: float, t: float) -> None:
    assert parse_payload(f"{kg!r}@{t!r}") == (kg, t)


@given(st.one_of(
    st.builds(lambda k: f"{k!r}@1", st.floats(-1e6, -1e-12)),
    st.builds(lambda t: f"1@{t!r}", st.floats(-1e6, -1e-12)),
    st.builds(lambda s: f"{s}@1", bad_number),
    st.builds(lambda s: f"1@{s}", bad_number),
    st.sampled_from(["1", "1@", "@1", "1@2@3", "-0.5@1", "1@-0.5", "-1e-9@0"])))
@SMALL
def test_bad_payload_is_refused_in_one_line(text: str) -> None:
    with pytest.raises(ConfigurationError) as exc:
        parse_payload(text)
    _one_line(exc)


# -- references ---------------------------------------------------------------------------------
refs = st.one_of(
    st.builds(Circle, positive, st.floats(0.05, 3.0)),
    st.builds(Lissajous, positive, positive, st.floats(0.05, 3.0), st.floats(0.05, 3.0)),
    st.builds(MinJerk, finite, finite, st.floats(0.1, 20.0)))


@given(refs)
@SMALL
def test_a_reference_spec_round_trips(ref: Any) -> None:
    exact = type(ref).__name__.lower().replace("minjerk", "minjerk")
    values = ",".join(repr(float(v)) for v in ref.__dict__.values())
    name = {"circle": "circle", "lissajous": "lissajous", "minjerk": "minjerk"}[exact]
    assert parse_reference(f"{name}:{values}") == ref
    assert parse_reference("point") is None and parse_reference(ref) is ref


@given(st.one_of(
    st.sampled_from(["circle", "circle:1", "circle:1,2,3", "square:1,2", "circle:a,1",
                     "lissajous:1,1,1", "minjerk:1,1", "circle:nan,1", "minjerk:1,1,inf",
                     "circle:0,1", "minjerk:1,1,0", "lissajous:1,0,1,1"]),
    st.builds(lambda r: f"circle:{r!r},1", st.floats(-1e3, 0.0)),
    st.builds(lambda t: f"minjerk:1,1,{t!r}", st.floats(-1e3, 0.0)),
    st.builds(lambda f: f"lissajous:1,1,1,{f!r}", st.floats(-1e3, 0.0))))
@SMALL
def test_a_bad_reference_is_refused_in_one_line(spec: str) -> None:
    with pytest.raises(ConfigurationError) as exc:
        parse_reference(spec)
    _one_line(exc)


@given(refs, st.floats(0.0, 30.0))
@SMALL
def test_reference_derivatives_are_finite_differences(ref: Any, t: float) -> None:
    """xdot_d and xddot_d against central differences of x_d and xdot_d (h = 1e-6 s, away
    from the kinks of the clamp at t = 0 the one-sided difference), and sample() = full()."""
    h = 1e-6
    t = max(t, 2 * h)
    for end in (1.0 / getattr(ref, "F", 1e9), 1.0 / getattr(ref, "FX", 1e9),
                1.0 / getattr(ref, "FY", 1e9), getattr(ref, "T", -1.0)):
        assume(abs(t - end) > 10 * h)  # the ramp's end: C2, the third difference jumps
    p, m = np.array(ref.full(t + h)), np.array(ref.full(t - h))
    c = np.array(ref.full(t))
    scale = 1.0 + np.max(np.abs(c))
    np.testing.assert_allclose((p[:2] - m[:2]) / (2 * h), c[2:4], atol=1e-6 * scale)
    np.testing.assert_allclose((p[2:4] - m[2:4]) / (2 * h), c[4:6], atol=1e-5 * scale)
    np.testing.assert_allclose(ref.sample(np.array([t]))[0], c, rtol=1e-12, atol=1e-12 * scale)
    assert ref.at(t) == tuple(c[:4])


@pytest.mark.parametrize("ref", [Circle(0.5, 0.4), Lissajous(0.3, 0.2, 0.25, 0.6),
                                 MinJerk(0.2, -0.1, 2.5)])
def test_derivatives_inside_the_ramp(ref: Any) -> None:
    """The same finite differences at times inside the ramps (phase acceleration != 0) and
    with frequencies and a duration away from 1 (a missing factor F or T shows)."""
    h = 1e-6
    for t in np.linspace(0.1, 2.3, 12):
        p, m, c = (np.array(ref.full(float(u))) for u in (t + h, t - h, t))
        scale = 1.0 + np.max(np.abs(c))
        np.testing.assert_allclose((p[:2] - m[:2]) / (2 * h), c[2:4], atol=1e-7 * scale)
        np.testing.assert_allclose((p[2:4] - m[2:4]) / (2 * h), c[4:6], atol=1e-6 * scale)
    assert np.max(np.abs([ref.full(float(t))[4:] for t in np.linspace(0.1, 2.3, 12)])) > 1e-3


@given(refs, st.floats(0.0, 20.0))
@SMALL
def test_references_are_continuous_and_start_at_rest(ref: Any, t: float) -> None:
    """x_d, xdot_d, xddot_d continuous across the ramp's end and the move's end (one-sided
    values within O(h)), and zero at t = 0 (the run starts on the reference, at rest)."""
    assert ref.full(0.0) == (0.0,) * 6 or np.allclose(ref.full(0.0), 0.0, atol=1e-15)
    ends = [1.0 / getattr(ref, k) for k in ("F", "FX", "FY") if hasattr(ref, k)]
    ends += [ref.T] if hasattr(ref, "T") else []
    for e in ends:
        lo, hi = np.array(ref.full(e * (1 - 1e-9))), np.array(ref.full(e * (1 + 1e-9)))
        np.testing.assert_allclose(lo, hi, atol=1e-5 * (1.0 + np.max(np.abs(lo))))


# -- the detector on healthy residuals -----------------------------------------------------------
@given(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
       st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2),
       st.lists(st.floats(-0.3, 0.3), min_size=2, max_size=2),
       st.floats(0.0, 0.95))
@SMALL
def test_a_healthy_residual_stays_within_the_detector_bound(u: list[float], b: list[float],
                                                           x2: list[float],
                                                           scale: float) -> None:
    """r = sum_j J_j m_j u_j + (a point of the ball of radius rho) * scale, |u_j| <= 1: a
    member of Z + B(rho) (the healthy set), so every ratio is <= 1 and nothing is declared,
    whatever the joint directions do."""
    J = [[0.9, -0.4], [-0.1, 1.0], [-0.8, -0.6]]
    fc = (0.05, 0.1, 0.08)
    N = (0.5, 1.0)
    det = ResidualDetector(1e-3, N, c_bound=50.0, floor=0.02, persist=1, lag=1, coulomb=fc)
    px = np.array(x2)
    rho = (50.0 + 2.0) * np.linalg.norm(px) + np.linalg.norm(np.array(N) * px) + 0.02
    mism = [0.5 * f for f in fc]
    # the detector flips a joint's generator to 2 fc - m where it reverses or creeps; the
    # velocity stays the same here, so a joint creeps iff |J_j X2| <= v_creep
    qd = np.array(J) @ px
    m_eff = [2 * f - m if abs(q) <= 1e-4 else m for f, m, q in zip(fc, mism, qd, strict=True)]
    ball = np.array(b)
    if np.linalg.norm(ball) > 1.0:
        ball = ball / np.linalg.norm(ball)
    r = sum(np.array(J[j]) * m_eff[j] * u[j] for j in range(3)) + ball * rho * scale
    chat = (1.0, 1.0, 1.0, 1.0)  # |Chat|_F = 2
    M = [[1.0, 0.0], [0.0, 1.0]]
    for n in range(3):
        det.store(M, J, float(-r[0]), float(-r[1]), float(px[0]), float(px[1]), chat, mism)
        assert det.check(1e-3 * (n + 1), float(px[0]), float(px[1]), [False] * 3) is None
    assert det.max_ratio <= 1.0 + 1e-12
    assert det.inconsistent == 0 and not det.declared


# -- resume -------------------------------------------------------------------------------------
@given(k=st.integers(1, 5), seed=st.integers(0, 2**31 - 1))
@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_a_resumed_sweep_equals_an_uninterrupted_one(k: int, seed: int, tmp_path: Path) -> None:
    """The table of a sweep cut after k of 6 cases and resumed is the uninterrupted one."""
    pq = pytest.importorskip("pyarrow.parquet")
    from clfadapt.experiments import sweep as S
    from clfadapt.experiments import sweep_scale as SS
    from clfadapt.experiments import sweep_table as ST

    cfg = S.make_config("ode", duration=0.05, dt=5e-3)
    n = 6
    full, part = tmp_path / f"full{seed}.parquet", tmp_path / f"part{seed}.parquet"
    for p in (full, part):
        p.unlink(missing_ok=True)
    SS.run(cfg, n, seed, SS.Plan(parquet=full, chunksize=2), progress=False)
    recs = [S.simulate_case(i, s, cfg)[0] for i, s in enumerate(S.case_seeds(seed, n))]
    ST.write_table(part, recs[:k], ST.settings(cfg, n, seed, "single"))
    SS.run(cfg, n, seed, SS.Plan(parquet=part, resume=True, chunksize=2), progress=False)

    def norm(path: Path) -> dict[str, list[Any]]:
        t = pq.read_table(path)
        return {c: [None if isinstance(v, float) and math.isnan(v) else v for v in col]
                for c, col in t.to_pydict().items()}

    assert norm(part) == norm(full)
    assert pq.read_table(part).schema.metadata == pq.read_table(full).schema.metadata
