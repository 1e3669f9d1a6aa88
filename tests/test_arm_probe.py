"""The detector's probe on a redundant ``--model`` arm (clfadapt/taskspace/preload_nd.py, the
Python arm loop): a square wave along the null space of the task force J_u^T D. It must
change no task force (to rounding), keep the limited actuators inside their share, stop where
the healthy motors leave no null space, leave a healthy run without an isolation, and find a
dead motor that the passive detector does not see (arm7's flange roll, motor 7); the arm
kernel takes it, and the command line takes it with one-line refusals."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.run.cli import main
from clfadapt.sim import arm_loop
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.faults import parse_faults
from clfadapt.sim.references import parse_reference
from clfadapt.taskspace.preload_nd import ArmProbe, choose_signs, null_vector_nd


@pytest.fixture(scope="module")
def arm7():
    return from_mjcf(ARM7_XML, ee="ee")


def _states(arm7, n: int = 12):
    """The controller's readout at n random poses near the start."""
    rng = np.random.default_rng(3)
    d = mujoco.MjData(arm7.model)
    out = []
    for _ in range(n):
        arm7.set_start(d)
        d.qpos[arm7.qpos_adr] += rng.uniform(-0.3, 0.3, len(arm7.qpos_adr))
        d.qvel[arm7.dofs] = rng.uniform(-0.5, 0.5, len(arm7.dofs))
        out.append(arm7.state(d))
    return out


# -- the null space, the pattern, the headroom -----------------------------------------------
def test_the_null_vector_changes_no_task_force(arm7) -> None:
    """|n| = 1, J_u^T D n = 0 to rounding, 0 on a motor believed off; None where the healthy
    motors leave no null space (3 healthy rows for a 3-D task)."""
    for st in _states(arm7):
        for eff in (np.ones(7), np.array([1.0, 1.0, 0.0, 1.0, 0.5, 1.0, 0.0])):
            s = choose_signs(st.J, eff)
            n = null_vector_nd(st.J, eff, s)
            assert n is not None and abs(np.linalg.norm(n) - 1.0) < 1e-12
            assert np.max(np.abs((eff[:, None] * st.J).T @ n)) < 1e-12 * np.abs(st.J).max()
            assert np.all(n[eff == 0.0] == 0.0)
            assert np.min(np.abs(n[eff != 0.0])) > 0.02  # every healthy motor carries some
        three = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
        assert null_vector_nd(st.J, three, np.ones(7)) is None


def test_the_pattern_gives_every_motor_a_share(arm7) -> None:
    """The chosen sign pattern's smallest share is the best of all patterns (here against
    all ones, the pattern the search starts from)."""
    st = _states(arm7, 1)[0]
    eff = np.ones(7)
    best = null_vector_nd(st.J, eff, choose_signs(st.J, eff))
    ones = null_vector_nd(st.J, eff, np.ones(7))
    assert best is not None and ones is not None
    assert np.min(np.abs(best)) >= np.min(np.abs(ones))


def test_apply_keeps_the_task_force_and_the_headroom(arm7) -> None:
    """The probed command's task force is the law's to rounding; with a share every limited
    actuator stays strictly inside it, the level clamped where the command leaves less
    than a; 0 where the command is already beyond it; the wave's levels +-a."""
    rng = np.random.default_rng(5)
    lim = np.ones(7, dtype=bool)  # (each command within the share: "zero" only beyond it)
    seen = {"full": 0, "clamped": 0, "zero": 0}
    for st in _states(arm7):
        pr = ArmProbe(0.2, 10.0, 2e-3)
        for n_ in range(0, 200, 7):
            u = rng.uniform(-0.6, 0.6, 7)
            out = pr.apply(n_, u, st.J, np.ones(7), lim, 0.7)
            df = st.J.T @ (out - u)
            assert np.max(np.abs(df)) <= 1e-12 * np.abs(st.J).max() * (1.0 + abs(pr.level))
            if np.max(np.abs(u)) < 0.7:
                assert np.max(np.abs(out)) < 0.7  # never made to clip
            want = 0.2 if int(2.0 * 10.0 * n_ * 2e-3 + 1e-9) % 2 == 0 else -0.2
            if pr.level == want:
                seen["full"] += 1
            elif pr.level == 0.0:
                seen["zero"] += 1
                assert np.array_equal(out, u)
            else:
                seen["clamped"] += 1
                assert 0.0 < pr.level / want < 1.0
        beyond = np.full(7, 0.8)
        assert np.array_equal(pr.apply(0, beyond, st.J, np.ones(7), lim, 0.7), beyond)
        assert pr.level == 0.0
    assert seen["full"] > 0 and seen["clamped"] > 0, seen


def test_the_probe_stops_without_a_null_space(arm7) -> None:
    st = _states(arm7, 1)[0]
    pr = ArmProbe(0.1, 10.0, 2e-3)
    u = np.full(7, 0.1)
    eff = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    assert np.array_equal(pr.apply(0, u, st.J, eff, np.zeros(7, dtype=bool), 1.0), u)
    assert pr.level == 0.0
    eff[3] = 1.0  # one more healthy motor: a one-dimensional null space again
    out = pr.apply(0, u, st.J, eff, np.zeros(7, dtype=bool), 1.0)
    assert pr.level == 0.1 and not np.array_equal(out, u)


# -- the closed loop on arm7 -------------------------------------------------------------------
def _run(arm7, probe, faults=(), duration=1.3, **kw):
    return simulate_arm(arm7, ArmSettings(duration=duration,
                                          reference=parse_reference("circle:0.03,0.5"),
                                          fault_mode="detect", faults=parse_faults(
                                              list(faults), 7), detect_probe=probe, **kw))


def _detected(res) -> list[tuple[float, str]]:
    return [(t, txt) for t, kind, txt in res.meta["events"] if kind == "detected"]


def test_a_healthy_probed_run_moves_no_task_force_and_isolates_nothing(
        arm7, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every sample's probed command changes the task force by rounding only (the loop's own
    J_u and health), nothing is isolated, and the tracking stays within a tenth of a mm of
    the unprobed run's (measured over 1-5 s: 0.139 mm probed, 0.148 mm unprobed)."""
    seen: list[float] = []
    real = ArmProbe.apply

    def spy(self, n, u, J, eff, lim, share):  # type: ignore[no-untyped-def]
        out = real(self, n, u, J, eff, lim, share)
        seen.append(float(np.max(np.abs(J.T @ (eff * (out - u))))) / float(np.abs(J).max()))
        return out

    monkeypatch.setattr(ArmProbe, "apply", spy)
    on = _run(arm7, (0.05, 10.0), duration=2.0)
    off = _run(arm7, None, duration=2.0)
    assert len(seen) == on.t.size and max(seen) < 1e-14
    assert on.status == "completed" and _detected(on) == [] and _detected(off) == []
    assert on.meta["detect_probe"] == {"amp": 0.05, "freq": 10.0}
    assert "detect_probe" not in off.meta
    assert not np.array_equal(on.tau, off.tau)  # it did probe
    h = on.t >= 1.0
    e_on = np.linalg.norm(on.x[h, :3], axis=1)
    e_off = np.linalg.norm(off.x[h, :3], axis=1)
    assert np.max(np.abs(e_on - e_off)) < 1e-4


def test_the_probe_finds_the_flange_roll_that_the_passive_detector_misses(arm7) -> None:
    """Motor 7 (the flange roll) off at 1 s carries almost nothing on this path: without the
    probe it is not found (a not-found event), with --detect-probe 0.05 it is, within 30 ms
    (measured: +14 ms at 4 s in a 5-s run, +8 ms at 0.2)."""
    spec = ("motor7:off@1",)
    on = _run(arm7, (0.05, 10.0), spec)
    off = _run(arm7, None, spec)
    det = _detected(on)
    assert len(det) == 1 and det[0][1].startswith("motor7 ") and 1.0 <= det[0][0] <= 1.03
    assert _detected(off) == []
    assert [kind for _, kind, _ in off.meta["events"]] == ["fault", "not-found"]


# -- refusals ----------------------------------------------------------------------------------
@pytest.mark.parametrize(("kw", "words"), [
    ({"fault_mode": "known"}, "needs --fault-mode detect"),
    ({"payload": (0.5, 0.0)}, "M_hat (M + P)^-1 - I reaches -1"),
    ({"detect_probe": (0.5, 10.0), "torque_share": 0.5}, "below the torque share 0.5"),
    ({"detect_probe": (0.05, 1000.0)}, "the frequency must be in")])
def test_the_loop_refuses_what_it_cannot_take(arm7, kw: dict, words: str) -> None:
    base = {"duration": 0.01, "fault_mode": "detect", "detect_probe": (0.05, 10.0)}
    with pytest.raises(ConfigurationError, match=words.replace("(", r"\(").replace(")", r"\)")
                       .replace("^", r"\^").replace("+", r"\+")):
        simulate_arm(arm7, ArmSettings(**{**base, **kw}))


def test_no_null_space_is_refused() -> None:
    """k <= m: the task force J_u^T u of as many motors as axes leaves no null space."""
    with pytest.raises(ConfigurationError, match="more motors than task axes"):
        arm_loop._arm_probe(ArmSettings(fault_mode="detect", detect_probe=(0.05, 10.0)),
                            3, 3, 2e-3, None)


def test_the_arm_kernel_takes_it(arm7) -> None:
    """The arm kernel runs the probe (tests/test_arm_compiled_probe.py compares it with this
    loop)."""
    from clfadapt.sim import arm_compiled

    if arm_compiled.cache.available() is not None:
        pytest.skip(f"no compiled step here: {arm_compiled.cache.available()}")
    s = ArmSettings(duration=0.01, fault_mode="detect", detect_probe=(0.05, 10.0))
    assert arm_compiled.unsupported(arm7, s) is None
    res = simulate_arm(arm7, s, compiled="wait")
    assert res.meta["loop"] == "compiled" and res.meta["detect_probe"] == {"amp": 0.05,
                                                                           "freq": 10.0}


def test_the_command_line_takes_it_and_refuses_in_one_line(tmp_path: Path, capsys) -> None:
    base = ["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.02", "--no-record"]
    assert main([*base, "--fault-mode", "detect", "--detect-probe", "0.05"]) == 0
    capsys.readouterr()
    for extra, words in ((["--fault-mode", "detect", "--detect-probe", "0.05",
                           "--payload", "0.5@0"], "reaches -1"),
                         (["--detect-probe", "0.05"], "needs --fault-mode detect"),
                         (["--fault-mode", "detect", "--detect-probe", "0.6",
                           "--torque-limit", "0.5"], "below the torque share"),
                         (["--fault-mode", "detect", "--detect-probe", "x"], "not numbers")):
        assert main([*base, *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err

