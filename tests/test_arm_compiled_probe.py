"""The detector's probe on a redundant arm in the arm kernel (issue 25;
``clfadapt/taskspace/preload_nd_compiled.py`` in ``clfadapt/sim/arm_kernel.py``) against the
Python arm loop's :class:`~clfadapt.taskspace.preload_nd.ArmProbe`, the readable reference.

- **The kernel's functions** (run here as plain Python on numpy arrays) against
  ``ArmProbe.apply`` on random (J_u, health, limit, command, sample) cases: the same command
  to rounding (the projector Z Z^T from Householder reflections, not numpy's geqrf), the
  same level; a healthy set near numpy's rank cut is UNDECIDED (Python's sample), never a
  wrong null space.
- **The pattern** (``choose_signs``'s search) stays Python's: the kernel hands the run's first
  sample and each sample with a new healthy set to the loop, then holds what its ArmProbe
  chose.
- **Runs** on arm7 within the tolerances of ``tests/test_arm_compiled.py`` (RTOL, RTOL_LAW;
  the same samples, statuses, events), compiled with no fallback: healthy (exact, encoders
  with the Kalman filter, at rest) isolating nothing; the three isolations of
  ``docs/own-robot.md`` (motor 7 at +14 ms, motor 3 at +20 ms, motor 6 at +24 ms) at the
  same times; and a pairwise covering of the probe with sensing, the estimator, the
  detected faults, reference / regulation, the governor, the limit and the feedback's metric.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pairwise
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.sim import arm_compiled
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_faults
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace import preload_nd_compiled as pc
from clfadapt.taskspace.preload_nd import ArmProbe
from tests.test_arm_compiled import RTOL, RTOL_LAW, _both, _rel
from tests.test_arm_compiled_guards import assert_same

CIRCLE = "circle:0.03,0.5"
PROBE = (0.05, 10.0)


# == the kernel's functions against preload_nd ================================================

def _health(eff: np.ndarray) -> np.ndarray:
    """The kernel's ``hl`` (4k): the plant's d, s, the law's d, s."""
    k = eff.size
    return np.concatenate([np.ones(k), np.zeros(k), eff, np.zeros(k)])


def _random_cases(n: int, seed: int) -> list[tuple[Any, ...]]:
    """(J (k, m), eff (k,), lim (k,), u (k,), sample, degenerate) with k in 2..8, m in 1..3,
    some motors off or weakened, some J with a repeated column (rank m - 1)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        k, m = int(rng.integers(2, 9)), int(rng.integers(1, 4))
        J = rng.normal(size=(k, m)) * 10.0 ** rng.uniform(-2, 1)
        eff = np.ones(k)
        if rng.random() < 0.5:
            eff[rng.random(k) < 0.3] = 0.0
        if rng.random() < 0.3:
            eff = eff * rng.choice([1.0, 0.5, 0.2], size=k)
        degenerate = m >= 2 and rng.random() < 0.1
        if degenerate:
            J[:, 1] = J[:, 0]
        out.append((J, eff, rng.random(k) < 0.6, rng.uniform(-0.6, 0.6, k),
                    int(rng.integers(0, 300)), degenerate))
    return out


def test_the_kernels_probe_equals_arm_probe_on_random_cases() -> None:
    """9,000 cases: where the kernel decides, the command and the level within 1e-14 of
    ArmProbe.apply's (commands up to 0.6 plus a level of 0.2), ON exactly where numpy's rank
    leaves a null space; UNDECIDED on rank-deficient J only; each decision taken at least
    1,000 times (ON, OFF)."""
    seen = {pc.OFF: 0, pc.ON: 0, pc.UNDECIDED: 0}
    worst = 0.0
    for J, eff, lim, u, n_, degenerate in _random_cases(9000, 7):
        k, m = J.shape
        pr = ArmProbe(0.2, 10.0, 2e-3)
        want = pr.apply(n_, u.copy(), J, eff, lim, 0.7)
        pa = pc.pack(pr, k, m, lim, 0.7)
        got = u.copy()
        code = pc.probe(pa, got, (eff[:, None] * J).ravel(), _health(eff), 2 * k, k, m, n_)
        seen[code] += 1
        if code == pc.UNDECIDED:
            assert degenerate
            continue
        worst = max(worst, float(np.max(np.abs(got - want))))
        assert abs(pa[pc.PA_LEVEL] - pr.level) <= 1e-14, (k, m, eff)
        assert (code == pc.ON) == _has_null(J, eff), (k, m, eff)
    assert worst <= 1e-14, worst
    assert seen[pc.ON] >= 1000 and seen[pc.OFF] >= 1000 and seen[pc.UNDECIDED] > 0, seen


def _has_null(J: np.ndarray, eff: np.ndarray) -> bool:
    """preload_nd's null space on the healthy motors is not empty."""
    h = eff != 0.0
    DJ = (eff[:, None] * J)[h]
    return DJ.shape[0] > 0 and DJ.shape[0] > int(np.linalg.matrix_rank(DJ))


def test_the_null_vector_is_in_the_null_space_and_off_on_dead_motors() -> None:
    """n from the kernel's reflections: |n| = 1, (D J)^T n = 0 to rounding, 0 where d = 0;
    OFF with as many healthy motors as axes."""
    rng = np.random.default_rng(2)
    J = rng.normal(size=(7, 3))
    for eff in (np.ones(7), np.array([1.0, 0.0, 1.0, 0.5, 1.0, 0.0, 1.0])):
        pr = ArmProbe(0.1, 10.0, 2e-3)
        pr.apply(0, np.zeros(7), J, eff, np.zeros(7, dtype=bool), 1.0)
        pa = pc.pack(pr, 7, 3, np.zeros(7, dtype=bool), 1.0)
        assert pc.null_vector(pa, (eff[:, None] * J).ravel(), _health(eff), 14, 7, 3) == pc.ON
        n = pa[pc.offsets(7, 3)[3]:pc.offsets(7, 3)[4]]
        assert abs(np.linalg.norm(n) - 1.0) < 1e-14
        assert np.max(np.abs((eff[:, None] * J).T @ n)) < 1e-14 * np.abs(J).max()
        assert np.all(n[eff == 0.0] == 0.0) and np.all(n[eff != 0.0] != 0.0)
    three = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    pa = pc.pack(ArmProbe(0.1, 10.0, 2e-3), 7, 3, np.zeros(7, dtype=bool), 1.0)
    assert pc.null_vector(pa, (three[:, None] * J).ravel(), _health(three), 14, 7, 3) == pc.OFF


def test_the_pattern_is_stale_until_the_loop_chose_it_for_this_health() -> None:
    """stale: True before the loop's ArmProbe chose a pattern, False after sync for the same
    healthy set, True again once a motor is believed off (a weakened one is still healthy)."""
    rng = np.random.default_rng(4)
    J, eff = rng.normal(size=(7, 3)), np.ones(7)
    pr = ArmProbe(0.1, 10.0, 2e-3)
    pa = pc.pack(pr, 7, 3, np.zeros(7, dtype=bool), 1.0)
    assert pc.stale(pa, _health(eff), 14, 7)
    pr.apply(0, np.zeros(7), J, eff, np.zeros(7, dtype=bool), 1.0)
    pc.sync(pr, pa, 7)
    assert not pc.stale(pa, _health(eff), 14, 7)
    assert np.array_equal(pa[pc.offsets(7, 3)[0]:pc.offsets(7, 3)[1]], pr._signs)
    eff[4] = 0.5
    assert not pc.stale(pa, _health(eff), 14, 7)
    eff[2] = 0.0
    assert pc.stale(pa, _health(eff), 14, 7)


# == runs on arm7 ==============================================================================

def _settings(duration: float, faults: tuple[str, ...] = (), **kw: Any) -> ArmSettings:
    base: dict[str, Any] = {"duration": duration, "reference": parse_reference(CIRCLE),
                            "fault_mode": "detect", "detect_probe": PROBE}
    return ArmSettings(**{**base, "faults": parse_faults(list(faults), 7), **kw})


def _detected(res: Any) -> list[tuple[float, str]]:
    return [(t, txt) for t, kind, txt in res.meta["events"] if kind == "detected"]


def test_the_probe_is_compiled_now(arm7: Any) -> None:
    """No fallback for the probe, with a model error too (its leak allowance in the kernel:
    tests/test_arm_compiled_probe_leak.py) and with a --detect-payload bound (round 40:
    tests/test_arm_compiled_probe_payload.py); a payload without a bound is refused by
    preload_nd.probe_refusal before either loop."""
    if arm_compiled.cache.available() is not None:
        pytest.skip(f"no compiled step here: {arm_compiled.cache.available()}")
    assert arm_compiled.unsupported(arm7, _settings(0.1)) is None
    assert arm_compiled.unsupported(arm7, _settings(0.1, model_error=0.2)) is None
    assert arm_compiled.unsupported(arm7, _settings(0.1, payload=(0.5, 0.0),
                                                    detect_payload=0.5)) is None
    with pytest.raises(ConfigurationError, match="--detect-payload KG"):
        simulate_arm(arm7, _settings(0.1, payload=(0.5, 0.0)), compiled="wait")


def test_a_probed_run_equals_the_loop_and_hands_python_only_the_pattern(
        arm7_smooth: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """0.98 s, a healthy probed circle: within the tolerances, the kernel's own samples but the
    first (the pattern's); the probe changes the compiled run (it is not ignored) and the
    ArmProbe ends at the loop's last level."""
    stepped: list[int] = []
    real = arm_compiled._py_step

    def spy(r: Any, i: int, *a: Any, **kw: Any) -> Any:
        stepped.append(i)
        return real(r, i, *a, **kw)

    made: list[ArmProbe] = []
    init = ArmProbe.__init__

    def record(self: ArmProbe, *a: Any) -> None:
        init(self, *a)
        made.append(self)

    monkeypatch.setattr(arm_compiled, "_py_step", spy)
    monkeypatch.setattr(ArmProbe, "__init__", record)
    s = _settings(0.98)  # (its last sample on the wave's second level)
    py, cc = _both(arm7_smooth, s)
    assert stepped == [0]
    assert_same(py, cc)
    assert len(made) == 2 and made[0].level == made[1].level == -0.05  # the last sample's
    assert _detected(py) == [] and cc.meta["detect_probe"] == {"amp": 0.05, "freq": 10.0}
    off = simulate_arm(arm7_smooth, _settings(0.98, detect_probe=None), compiled="wait")
    assert off.meta["loop"] == "compiled" and _rel(cc.tau, off.tau) > 1e-3


EARLY = 50  # samples (0.1 s): the shipped arm7's probed rows agree to rounding before its
# first stick-slip (MuJoCo's dry friction then turns rounding into 1e-8 and more: the same
# without the probe, tests/test_arm_compiled.py), so only the events compare after it


def _masked(events: list[Any]) -> list[tuple[float, str, str]]:
    """The events with the figures of the detector's notes masked (its "not-isolated" and
    "not-found" notes quote the residual's size, which the friction's stick-slip moves in
    the third digit); the detections' and the faults' words kept whole."""
    return [(t, kind, txt if kind in ("fault", "detected") else re.sub(r"\d+\.\d+", "#", txt))
            for t, kind, txt in events]


def _same_events_early(py: Any, cc: Any) -> None:
    """The same samples and the first EARLY rows within the tolerances."""
    assert np.array_equal(py.t, cc.t)
    for f in ("x", "tau", "c_hat", "V", "W"):
        assert _rel(getattr(py, f)[:EARLY], getattr(cc, f)[:EARLY]) <= RTOL_LAW, f
    assert _rel(py.extras["qpos"][:EARLY], cc.extras["qpos"][:EARLY]) <= RTOL


def _same_events(py: Any, cc: Any) -> None:
    """The same samples, status and events (their times and kinds; the notes' figures
    masked: :func:`_masked`); the first EARLY rows within the tolerances."""
    assert (py.status, py.message) == (cc.status, cc.message)
    assert np.array_equal(py.t, cc.t)
    assert _masked(py.meta["events"]) == _masked(cc.meta["events"])
    _same_events_early(py, cc)


@pytest.mark.slow
@pytest.mark.parametrize(("kw", "duration"), [
    ({}, 5.0),
    ({"encoder": (65536, 0.005), "estimator": True}, 6.0),
    ({"reference": None, "target_offset": (0.0, 0.0, 0.0)}, 5.0)],
    ids=["exact", "encoders-kalman", "at-rest"])
def test_healthy_probed_runs_isolate_nothing_in_both_loops(arm7: Any, kw: dict,
                                                           duration: float) -> None:
    """docs/own-robot.md's healthy runs on the shipped arm7 (dry friction): no event in either
    loop, the same samples, compiled with no fallback."""
    py, cc = _both(arm7, _settings(duration, **kw))
    assert py.status == "completed"
    assert py.meta["events"] == []
    _same_events(py, cc)


@pytest.mark.slow
@pytest.mark.parametrize(("motor", "at", "after"), [(7, 4.0, 0.016), (3, 3.0, 0.020),
                                                    (6, 5.0, 0.032)])
def test_the_isolations_come_at_the_same_sample(arm7_smooth: Any, motor: int, at: float,
                                                after: float) -> None:
    """docs/own-robot.md's three isolations (arm7's 3 cm circle, --detect-probe 0.05, exact
    sensing) on the frictionless arm7, where the whole run stays within the tolerances: the
    same events in both loops, the motor found at the measured delay (+16, +20, +32 ms; the
    run ends 60 ms after the fault: the detector is causal)."""
    py, cc = _both(arm7_smooth, _settings(at + 0.06, (f"motor{motor}:off@{at:g}",)))
    assert_same(py, cc)
    det = _detected(cc)
    assert len(det) == 1 and det[0][1].startswith(f"motor{motor} "), det
    assert abs(det[0][0] - (at + after)) < 1e-9, det


@pytest.mark.slow
@pytest.mark.parametrize(("motor", "at"), [(7, 4.0), (3, 3.0), (6, 5.0)])
def test_the_shipped_arm_finds_them_in_both_loops(arm7: Any, motor: int, at: float) -> None:
    """The shipped arm7 (dry friction), the documented runs: each loop isolates the motor
    within 30 ms (measured: both at +14 ms for motor 7, +20 ms for motor 3 and +24 ms for
    motor 6). The times are not held equal: after the first stick-slip the two loops'
    rounding leaves MuJoCo's friction solver on different paths (tau 20 % apart by 4 s, with
    or without the probe; unprobed, motor 5 off at 3 s is found at +14 ms by the loop and
    +16 ms by the kernel). Motor 3 is the detector's healthy rest (fault_detect_nd): its
    fit's rest was 0.15-0.25 |dr| in both loops, and by the relative tolerance alone the loop
    found it at +22 ms, the kernel at +64 ms (after this test's 60 ms)."""
    s = _settings(at + 0.06, (f"motor{motor}:off@{at:g}",))
    py, cc = _both(arm7, s)
    for res in (py, cc):
        det = _detected(res)
        assert len(det) == 1 and det[0][1].startswith(f"motor{motor} "), det
        assert at < det[0][0] <= at + 0.03, det
    _same_events_early(py, cc)


# == a pairwise covering =======================================================================

FACTORS: dict[str, list[str]] = {
    "sensing": ["exact", "noise", "encoders"],
    "estimator": ["off", "kalman"],
    "fault": ["none", "off", "stuck", "gain"],
    "reference": ["regulation", "circle", "governed"],
    "limit": ["off", "half", "half+aw"],
    "metric": ["input", "acceleration"],
}


def _valid(c: dict[str, str]) -> bool:
    """The estimator needs a sensor; the governor needs a limit to clip."""
    return not ((c["estimator"] == "kalman" and c["sensing"] == "exact")
                or (c["reference"] == "governed" and c["limit"] == "off"))


ROWS = pairwise.covering(FACTORS, _valid, seed=25, tries=60)
FAULT = {"off": "motor7:off@0.425", "stuck": "motor1:stuck@0.425",
         "gain": "motor1:gain=0.5@0.425"}  # (mid-level of the wave: no switch at the fault)


def _row_settings(c: dict[str, str]) -> ArmSettings:
    kw: dict[str, Any] = {"duration": 0.8, "seed": 3, "feedback_metric": c["metric"]}
    if c["sensing"] == "noise":
        kw["noise"] = (1e-5, 1e-3)
    elif c["sensing"] == "encoders":
        kw["encoder"] = (65536, 0.005)
    kw["estimator"] = c["estimator"] == "kalman"
    if c["reference"] == "regulation":
        kw["reference"] = None
    elif c["reference"] == "governed":  # tests/test_arm_compiled_breadth.py's clipping circle
        kw["reference"] = parse_reference("circle:0.08,2")
        kw["governor"] = True
    if c["limit"] != "off":
        kw["torque_share"] = 0.225 if c["reference"] == "governed" else 0.5
        kw["anti_windup"] = c["limit"] == "half+aw"
    else:
        kw["torque_limit"] = False
    faults = () if c["fault"] == "none" else (FAULT[c["fault"]],)
    return _settings(kw.pop("duration"), faults, **kw)


def test_the_covering_holds_every_pair() -> None:
    covered = set().union(*(pairwise.pairs(c) for c in ROWS))
    assert covered == pairwise.feasible(FACTORS, _valid) and all(_valid(c) for c in ROWS)
    assert len(ROWS) <= 20


@pytest.mark.parametrize("c", ROWS, ids=lambda c: "-".join(c.values()))
def test_the_pairwise_covering_equals_the_python_loop(arm7_smooth: Any,
                                                      c: dict[str, str]) -> None:
    """Each row, 0.8 s on the frictionless arm7 with --detect-probe 0.05 (a fault at 0.4 s):
    compiled with no fallback and within the tolerances of the Python loop (events, the
    detector's residual, the governor's summary included)."""
    py, cc = _both(arm7_smooth, _row_settings(c))
    assert py.status == "completed", py.message
    assert_same(py, cc)
    assert py.meta.get("governor") == cc.meta.get("governor")
    assert py.meta["detect_probe"] == cc.meta["detect_probe"] == {"amp": 0.05, "freq": 10.0}
