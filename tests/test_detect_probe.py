"""The detector's probe (clfadapt/taskspace/preload.py, ``--detect-probe``): a square-wave
internal preload along the null space of the actuation map. It must not move the task while
the motors are healthy (J^T n = 0 to rounding; the trajectory, W and the loop closure as
without it), must keep every command inside the motors' limit, must stop below three healthy
motors, and must make the late detections of issue 24 early without a false alarm."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.experiments.real_robot import WHOLE
from clfadapt.run.scenarios import Scenario, prepare_view, run
from clfadapt.taskspace.preload import (
    PROBE_LEAK,
    clamp,
    null_vector,
    parse_probe,
    square,
)

ENC = {"encoder": 65536, "estimator": "kalman", "fault_mode": "detect"}


# -- the null space, the wave, the headroom ---------------------------------------------------
def test_null_vector_annihilates_the_believed_actuation_map() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        J = rng.normal(size=(3, 2))
        eff = rng.uniform(0.2, 1.0, 3)
        n = np.array(null_vector(J.tolist(), eff.tolist()))
        assert abs(np.linalg.norm(n) - 1.0) < 1e-12 and n.sum() >= 0.0
        assert np.max(np.abs((eff[:, None] * J).T @ n)) < 1e-12  # J^T D n = 0
        m = np.array(null_vector(J.tolist(), None))
        assert np.max(np.abs(J.T @ m)) < 1e-12


def test_null_vector_is_none_below_three_healthy_motors() -> None:
    J = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]
    assert null_vector(J, [1.0, 0.0, 1.0]) is None  # two rows span the plane
    assert null_vector(J[:2], None) is None
    assert null_vector([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], None) is None  # degenerate
    four = null_vector([*J, [2.0, -1.0]], [1.0, 1.0, 0.0, 1.0])  # the first three healthy
    assert four is not None and four[2] == 0.0
    g = np.array([J[0], J[1], [2.0, -1.0]])
    assert np.max(np.abs(g.T @ np.array([four[0], four[1], four[3]]))) < 1e-12


def test_square_wave_levels_and_period() -> None:
    lv = [square(n, 1e-3, 0.3, 10.0) for n in range(200)]
    assert lv[:50] == [0.3] * 50 and lv[50:100] == [-0.3] * 50 and lv[100:150] == [0.3] * 50
    assert square(0, 1e-3, 0.3, 500.0) == 0.3 and square(1, 1e-3, 0.3, 500.0) == -0.3


def test_clamp_keeps_every_probed_command_strictly_inside_the_limit() -> None:
    rng = np.random.default_rng(1)
    for _ in range(2000):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        tau = rng.uniform(-0.5, 0.5, 3)
        p = float(rng.choice([-0.4, 0.4]))
        q = clamp(p, tau.tolist(), n.tolist(), 0.5)
        assert np.all(np.abs(tau + q * n) < 0.5), (tau, n, q)  # strictly: never "clipped"
        assert abs(q) <= abs(p) and (q == 0.0 or math.copysign(1.0, q) == math.copysign(1.0, p))
        if np.all(np.abs(tau + p * n) < 0.5 * (1 - 1e-9)):
            assert q == p  # headroom enough: the full level
    assert clamp(0.4, [0.6, 0.0, 0.0], [0.5, 0.5, 0.7], 0.5) == 0.0  # already beyond
    assert clamp(0.4, [0.3, 0.0, 0.0], [1.0, 0.0, 0.0], 0.5) == pytest.approx(0.2)
    assert clamp(0.4, [0.3, 0.0, 0.0], [1.0, 0.0, 0.0], None) == 0.4


@pytest.mark.parametrize("spec", ["0", "-0.1", "0.1,0", "0.1,501", "x", "0.1,2,3", "nan"])
def test_bad_probe_specs_are_one_line_errors(spec: str) -> None:
    with pytest.raises(ConfigurationError) as exc:
        parse_probe(spec)
    assert "\n" not in str(exc.value)
    assert parse_probe("0.2") == (0.2, 10.0) and parse_probe("0.2,5") == (0.2, 5.0)


@pytest.mark.parametrize("kw, words", [
    ({"fault_mode": "none"}, "needs --fault-mode detect"),
    ({"fault_mode": "detect", "torque_limit": 0.3}, "below the torque limit"),
])
def test_refused_combinations_say_why(kw: dict, words: str) -> None:
    with pytest.raises(ConfigurationError, match=words):
        Scenario(plant="manipulator", detect_probe=(0.3, 10.0), **kw).validate()


def test_the_command_line_takes_it_and_refuses_bad_ones(capsys: pytest.CaptureFixture) -> None:
    from clfadapt.run.cli import main

    assert main(["--plant", "manipulator", "--fault-mode", "detect", "--detect-probe", "-1",
                 "--duration", "0.01"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "amplitude" in err[0]


def test_the_compiled_step_takes_a_probed_run() -> None:
    """A probed run is no longer refused by the compiled step (it runs there bit for bit:
    tests/test_compiled_probe.py); the loop's note, where no kernel is loaded, names no
    probe."""
    from clfadapt.run.scenarios import run_engine

    sc = Scenario(plant="manipulator", duration=0.05, fault_mode="detect",
                  detect_probe=(0.2, 10.0))
    res = run_engine(sc, compiled=True)
    assert "probe" not in res.meta["loop"], res.meta["loop"]


# -- the engine: the probe moves nothing while healthy ----------------------------------------
def test_the_engine_sees_a_leak_within_the_detectors_allowance() -> None:
    """|M (a(tau + 0.4 n) - a(tau))| on 60 states near home, with the joint friction: the
    leak the detector's floor is told of (PROBE_LEAK per N m) holds it."""
    rng = np.random.default_rng(0)
    view = prepare_view(Scenario(plant="manipulator"))
    m, d = view.model, view.data
    home = view.home_position()
    worst = 0.0
    for _ in range(60):
        view.set_task_state(home + rng.uniform(-0.03, 0.03, 2), rng.uniform(-0.1, 0.1, 2))
        mujoco.mj_forward(m, d)
        st = view.state()
        M, J = st.M.copy(), st.J.copy()
        n = np.array(null_vector(J.tolist(), None))
        assert np.max(np.abs(J.T @ n)) < 1e-12
        tau = rng.uniform(-0.1, 0.1, 3)
        acc = []
        for u in (tau, tau + 0.4 * n):
            view.apply(u)
            mujoco.mj_forward(m, d)
            acc.append(d.qacc[view.ee_dofs].copy())
        worst = max(worst, float(np.linalg.norm(M @ (acc[1] - acc[0]))))
    assert 1e-4 < worst < PROBE_LEAK * 0.4  # a leak there is, and within the allowance


@pytest.mark.parametrize("ref", [None, "circle:0.03,0.5"])
def test_a_healthy_run_is_the_same_task_motion_with_and_without_it(ref: str | None) -> None:
    """Exact sensing, C1, 2 s: W' <= 0 along both (the theorem's check, the hold error of
    the discontinuous friction term aside), the loop closure as tight, no isolation, and the
    trajectory the same to what a probe of 1e-9 N m already changes (the friction sign's
    chatter amplifies any rounding) times 10 (measured: 9e-7 m of 0.64 mm on the circle)."""
    kw = {"plant": "manipulator", "duration": 2.0, "fault_mode": "detect"}
    if ref:
        kw.update(reference=ref, x0=np.zeros(4))
    runs = {p: run(Scenario(**kw, detect_probe=p)) for p in (None, (1e-9, 10.0), (0.4, 10.0))}
    base, tiny, big = runs[None], runs[(1e-9, 10.0)], runs[(0.4, 10.0)]
    for res in runs.values():
        assert res.completed and res.meta["detections"] == []
        assert np.max(np.diff(res.W)) < 2e-6  # as without it (1.0e-6 on the circle)
        assert np.max(res.extras["loop_residual"]) < 1e-6
    assert np.max(np.abs(big.tau)) > np.max(np.abs(base.tau)) + 0.1  # it is applied
    chaos = max(float(np.max(np.abs(tiny.x[:, :2] - base.x[:, :2]))), 1e-9)
    assert float(np.max(np.abs(big.x[:, :2] - base.x[:, :2]))) < 20 * chaos + 1e-8


def test_a_probe_without_a_fault_changes_no_task_force_in_the_model() -> None:
    """The supervisor's own model: the predicted force of the probed command equals the
    unprobed one's to rounding, at every sample of a run (the detector's F_pred and the
    estimator's prediction carry it exactly)."""
    from clfadapt.taskspace import fault_aware as FA

    seen: list[float] = []
    orig = FA.FaultAwareController._probe

    def spy(self, n, tau, J, eff):  # type: ignore[no-untyped-def]
        out = orig(self, n, tau, J, eff)
        fx = sum(Jj[0] * (u - v) for Jj, u, v in zip(J, out, tau, strict=True))
        fy = sum(Jj[1] * (u - v) for Jj, u, v in zip(J, out, tau, strict=True))
        seen.append(math.hypot(fx, fy))
        return out

    FA.FaultAwareController._probe = spy  # type: ignore[method-assign]
    try:
        run(Scenario(plant="manipulator", duration=0.5, fault_mode="detect",
                     detect_probe=(0.4, 10.0)))
    finally:
        FA.FaultAwareController._probe = orig  # type: ignore[method-assign]
    assert len(seen) == 501 and max(seen) < 1e-12


# -- what it buys: the late detections of issue 24, early ------------------------------------
def _whole(path: str, fault: str, probe: tuple[float, float] | None, **kw: object):
    sc = Scenario(plant="manipulator", **{**WHOLE, "x0": np.zeros(4), "reference": path,
                                          "faults": (fault,), "governor": True,
                                          "detect_payload": 1.0, "duration": 5.4,
                                          "rms_window": (5.0, 5.4), "detect_probe": probe,
                                          **kw})
    return run(sc)


def _first(res, t_fault: float = 5.0) -> tuple[float, int] | None:
    d = [(t, k) for t, k in res.meta["detections"] if t >= t_fault]
    return None if not d else (d[0][0] - t_fault, d[0][1])


@pytest.mark.parametrize("path, k", [("circle:0.03,0.5", 3),
                                     ("lissajous:0.02,0.02,0.5,1", 1),
                                     ("lissajous:0.02,0.02,0.5,1", 3)])
def test_the_whole_robot_finds_the_late_motors_within_100_ms(path: str, k: int) -> None:
    """Issue 24's late cases (without the probe +249, +187, +225 ms, seed 3): the right motor
    within 100 ms with 0.4 N m (measured +30, +35, +42 ms), and nothing before the fault."""
    res = _whole(path, f"motor{k}:off@5", (0.4, 10.0))
    assert res.completed
    assert all(t >= 5.0 for t, _ in res.meta["detections"])
    got = _first(res)
    assert got is not None and got[1] == k and got[0] <= 0.100, res.meta["detections"]


def test_a_stuck_motor_on_the_circle_is_found_through_encoders_within_half_a_second() -> None:
    """Without the probe +683 ms (the law commands it within 0.07 N m of what it holds);
    with 0.2 N m +27 ms measured."""
    sc = Scenario(plant="manipulator", reference="circle:0.03,0.5", x0=np.zeros(4),
                  faults=("motor1:stuck@5",), duration=5.6, detect_probe=(0.2, 10.0), **ENC)
    res = run(sc)
    got = _first(res)
    assert got is not None and got[1] == 1 and got[0] <= 0.1, res.meta["detections"]


@pytest.mark.parametrize("k", [2, 3])
def test_encoders_in_regulation_find_motors_2_and_3(k: int) -> None:
    """Never found without the probe (their share of the force at rest is 0.017-0.22 N
    against 0.58 N); 0.5 N m: +43 / +46 ms measured."""
    sc = Scenario(plant="manipulator", faults=(f"motor{k}:off@5",), duration=5.3,
                  detect_probe=(0.5, 10.0), **ENC)
    res = run(sc)
    got = _first(res)
    assert got is not None and got[1] == k and got[0] <= 0.1, res.meta["detections"]


@pytest.mark.parametrize("path", ["circle:0.03,0.5", "minjerk:0.03,0.02,8"])
def test_a_healthy_whole_robot_isolates_nothing(path: str) -> None:
    """Healthy 8 s with the probe: no isolation, and the probe stays on (three motors)."""
    sc = Scenario(plant="manipulator", **{**WHOLE, "x0": np.zeros(4), "reference": path,
                                          "faults": (), "governor": True,
                                          "detect_payload": 1.0, "duration": 8.0,
                                          "rms_window": (6.0, 8.0),
                                          "detect_probe": (0.4, 10.0)})
    res = run(sc)
    assert res.completed and res.meta["detections"] == []
    assert res.meta["commanded_over_limit"] == 0.0  # the probe never clips


def test_the_probe_stops_below_three_healthy_motors() -> None:
    """With a motor believed off (an isolation) two rows remain: no null space, the command
    is the law's, bit for bit; with three it is the law's plus p n."""
    from clfadapt.run.scenarios import friction_model

    sc = Scenario(plant="manipulator", fault_mode="detect", detect_probe=(0.4, 10.0))
    view = prepare_view(sc)
    mujoco.mj_forward(view.model, view.data)
    st = view.state()
    args = (0.01, -0.004, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, st.M.tolist(), st.J.tolist(),
            st.bias.tolist(), 0.0, 0.0, 0.0, 0.0)
    on = sc.controller(friction=friction_model(sc, view))
    off = Scenario(plant="manipulator", fault_mode="detect").controller(
        friction=friction_model(sc, view))
    assert on.probe_amp == 0.4 and off.probe_amp == 0.0
    a, b = on.track_floats(*args)[0], off.track_floats(*args)[0]
    n = null_vector(st.J.tolist(), None)
    np.testing.assert_allclose(np.subtract(a, b), 0.4 * np.array(n), atol=1e-15)
    assert on.probe_level == 0.4
    for c in (on, off):
        c.set_health([1.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    a, b = on.track_floats(*args)[0], off.track_floats(*args)[0]
    assert a == b and on.probe_level == 0.0


def test_the_detector_is_told_of_the_leak_on_both_paths() -> None:
    """The floor grows by PROBE_LEAK a: the default detector and the estimator's."""
    from clfadapt.run.scenarios import friction_model
    from clfadapt.taskspace import fault_detect as FD

    for probe, extra in ((None, 0.0), ((0.4, 10.0), PROBE_LEAK * 0.4)):
        sc = Scenario(plant="manipulator", fault_mode="detect", detect_probe=probe)
        ctrl = sc.controller(friction=friction_model(sc, prepare_view(sc)))
        assert ctrl.detector.floor == FD.DETECT_FLOOR + extra
        floors: list[float] = []
        orig = FD.ResidualDetector.check_residual

        def spy(self, *a, _floors=floors, _orig=orig, **k):  # type: ignore[no-untyped-def]
            _floors.append(self.floor)  # (this loop's list and method, bound now: B023)
            return _orig(self, *a, **k)

        FD.ResidualDetector.check_residual = spy  # type: ignore[method-assign]
        try:
            run(Scenario(plant="manipulator", duration=0.01, detect_probe=probe, **ENC))
        finally:
            FD.ResidualDetector.check_residual = orig  # type: ignore[method-assign]
        assert floors and set(floors) == {FD.DETECT_FLOOR + extra}
