"""Every option with every other: a pairwise covering of the run's options on the manipulator
(every pair of values of any two options appears in at least one short run), and a smaller
one on the reduced plant. Each run must start, finish ``completed`` and print a summary with
no nan where a number belongs; the one law must also keep its promises where they hold (the
torque limit, the ball of the bounded law).

The covering is built greedily from random valid configurations (AETG style) with a fixed
seed, so the runs are the same every time; the test also checks that it covers every
feasible pair, so a new option or value cannot be left out unseen.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import random
import re

import pytest

from clfadapt.run import cli

FACTORS: dict[str, list[str]] = {
    "reference": ["point", "circle:0.01,0.5"],
    "fault": ["none", "motor1:off@0.1", "motor2:stuck@0.1"],
    "fault_mode": ["none", "known", "detect"],
    "adapt_guard": ["none", "projection", "sigma", "deadzone"],
    "boundary_layer": ["none", "1e-3"],
    "sensor": ["none", "noise", "encoder"],
    "estimator": ["none", "kalman"],
    "payload": ["none", "0.2@0.1"],
    "model_error": ["0", "10"],
    "torque_limit": ["none", "0.5"],
    "law": ["prop1", "paper-B", "prop1-bounded"],
    "governor": ["off", "on"],
    "composite": ["off", "0.01"],
}


def valid(c: dict[str, str]) -> bool:
    """The combinations that are refused for a mathematical reason (README, "Combinations"):
    an estimator needs a sensor (with exact measurements its gain is the identity), fault mode
    known needs a fault to be told of, the bounded law needs its bound, the governor a path
    to slow (a reference) and a clipping to follow (a torque limit), the composite adaptation
the estimator's prediction error."""
    if c.get("estimator") == "kalman" and c.get("sensor") == "none":
        return False
    if c.get("fault_mode") == "known" and c.get("fault") == "none":
        return False
    if c.get("governor") == "on" and c.get("torque_limit") == "none":
        return False
    if c.get("composite", "off") != "off" and "none" in (c.get("estimator"), c.get("sensor")):
        return False  # it needs the estimator, which needs a sensor
    if c.get("governor") == "on" and c.get("reference") == "point":
        return False
    return not (c.get("law") == "prop1-bounded" and c.get("torque_limit") == "none")


def _feasible_pairs(factors: dict[str, list[str]]) -> set[tuple[str, str, str, str]]:
    names = list(factors)
    out = set()
    for a, b in itertools.combinations(names, 2):
        for va in factors[a]:
            for vb in factors[b]:
                if valid({a: va, b: vb}):
                    out.add((a, va, b, vb))
    return out


def _pairs_of(c: dict[str, str]) -> set[tuple[str, str, str, str]]:
    return {(a, c[a], b, c[b]) for a, b in itertools.combinations(list(c), 2)}


def covering(factors: dict[str, list[str]], seed: int = 7, tries: int = 60,
             ) -> list[dict[str, str]]:
    rng = random.Random(seed)
    todo = _feasible_pairs(factors)
    rows: list[dict[str, str]] = []
    while todo:
        best, gain = None, -1
        for _ in range(tries):
            a, va, b, vb = rng.choice(sorted(todo))  # seed the row with an uncovered pair
            c = {k: rng.choice(v) for k, v in factors.items()}
            c[a], c[b] = va, vb
            if not valid(c):
                continue
            g = len(_pairs_of(c) & todo)
            if g > gain:
                best, gain = c, g
        assert best is not None
        rows.append(best)
        todo -= _pairs_of(best)
    return rows


def argv(c: dict[str, str], plant: str = "manipulator") -> list[str]:
    out = ["--plant", plant, "--duration", "0.3", "--no-record", "--law", c["law"]]
    if c["reference"] != "point":
        out += ["--reference", c["reference"], "--x0", "0,0,0,0"]
    if c["fault"] != "none":
        out += ["--fault", c["fault"]]
    out += ["--fault-mode", c["fault_mode"], "--adapt-guard", c["adapt_guard"]]
    if c["adapt_guard"] == "deadzone" and c["sensor"] == "none":
        out += ["--deadzone", "1e-4"]
    if c["boundary_layer"] != "none":
        out += ["--boundary-layer", c["boundary_layer"]]
    if c["sensor"] == "noise":
        out += ["--noise", "1e-5,1e-3"]
    elif c["sensor"] == "encoder":
        out += ["--encoder", "65536"]
    out += ["--estimator", c["estimator"]]
    if c["payload"] != "none":
        out += ["--payload", c["payload"]]
    out += ["--model-error", c["model_error"]]
    if c["torque_limit"] != "none":
        out += ["--torque-limit", c["torque_limit"]]
    if c.get("governor") == "on":
        out += ["--governor"]
    if c.get("composite", "off") != "off":
        out += ["--composite", c["composite"]]
    return out


ROWS = covering(FACTORS)


def test_the_covering_covers_every_feasible_pair() -> None:
    covered = set().union(*(_pairs_of(r) for r in ROWS))
    assert _feasible_pairs(FACTORS) <= covered
    assert all(valid(r) for r in ROWS)
    assert len(ROWS) < 40  # a covering, not the full product (2 * 3**4 * 4 * ... runs)


def _run(args: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli.main(args)
    return rc, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("row", range(len(ROWS)))
def test_pairwise_manipulator(row: int, tmp_path) -> None:
    import numpy as np

    c = ROWS[row]
    args = [*argv(c), "--npz", str(tmp_path / "r.npz")]
    unknown = c["fault"] != "none" or c["payload"] != "none"  # to the filter's model, at 0.1 s
    if c["estimator"] == "kalman" and c["sensor"] == "noise" and unknown:
        args[args.index("--duration") + 1] = "0.6"  # room for the estimate after it
    rc, out, err = _run(args)
    assert rc == 0, f"{' '.join(args)}\n{err}{out}"
    assert re.search(r"^  status +completed$", out, re.M)
    for line in out.splitlines():
        if "nan" in line.split():
            raise AssertionError(f"nan in the summary of {' '.join(args)}: {line}")
    d = np.load(tmp_path / "r.npz")
    assert np.all(np.isfinite(d["x"])) and np.all(np.isfinite(d["tau"]))
    if c["sensor"] != "none":
        assert d["x_meas"].shape == d["x"].shape
    if c["estimator"] == "kalman":
        assert d["x_est"].shape == d["x"].shape
    if c["estimator"] == "kalman" and c["sensor"] == "noise":
        # the velocity it estimates is closer to the truth than the sensor's (after 0.1 s;
        # where a fault or a payload its model does not know comes at 0.1 s, from 0.15 s
        # after the model is right again: the fault's time, or its detection's (which
        # changes the model), plus three settling times of the disturbance state, 50 ms);
        # both are relative to the target, x to the reference (tracking): one frame
        ref = d["x_ref"] if "x_ref" in d.files else np.zeros_like(d["x"])
        i0 = 100
        if unknown:
            det = re.search(r"^  detection time +([0-9.]+) s", out, re.M)
            i0 = round((max(0.1, float(det.group(1)) if det else 0.1) + 0.15) / 1e-3)
            assert i0 < d["x"].shape[0] - 100
        err_est = np.abs(d["x_est"][i0:, 2:] - ref[i0:, 2:] - d["x"][i0:, 2:]).mean()
        err_meas = np.abs(d["x_meas"][i0:, 2:] - ref[i0:, 2:] - d["x"][i0:, 2:]).mean()
        assert err_est < err_meas
    if c["law"] == "prop1-bounded":  # Lin-Sontag's ball |tau| <= B, feedforward included
        assert np.max(np.abs(d["tau"])) <= 0.5 + 1e-9


PAPER_FACTORS = {k: v for k, v in FACTORS.items()
                 if k not in ("sensor", "estimator", "composite")}
PAPER_FACTORS["reference"] = ["point", "circle:0.5,0.5"]
PAPER_FACTORS["fault"] = ["none", "motor1:gain=0.5@0.1"]  # two motors: a gain fault keeps both
PAPER_FACTORS["torque_limit"] = ["none", "60"]


@pytest.mark.parametrize("row", range(len(covering(PAPER_FACTORS, seed=3))))
def test_pairwise_reduced_plant(row: int) -> None:
    c = covering(PAPER_FACTORS, seed=3)[row]
    c = {**c, "sensor": "none", "estimator": "none"}
    args = argv(c, plant="mujoco")
    rc, out, err = _run(args)
    assert rc == 0, f"{' '.join(args)}\n{err}{out}"
    assert "completed" in out


# --- the same on a --model arm (arm7, its dry friction on): every option that takes part there

ARM_FACTORS: dict[str, list[str]] = {
    "reference": ["point", "circle:0.03,0.5", "circle3:0.03,0.5,60"],
    "fault": ["none", "motor1:off@0.1", "motor5:stuck@0.1"],
    "fault_mode": ["none", "known", "detect"],
    "adapt_guard": ["none", "projection"],
    "boundary_layer": ["none", "1e-4"],
    "sensor": ["none", "noise", "encoder"],
    "estimator": ["none", "kalman"],
    "payload": ["none", "0.2@0.1"],
    "model_error": ["0", "10"],
    "torque_limit": ["none", "0.3"],
    "anti_windup": ["on", "off"],
    "governor": ["off", "on"],
    "log_every": ["1", "5"],
    "rms_window": ["none", "0.1,0.3"],
}


def arm_argv(c: dict[str, str]) -> list[str]:
    from clfadapt.robots.mjcf import ARM7_XML

    out = ["--model", str(ARM7_XML), "--ee", "ee", "--duration", "0.3", "--no-record"]
    if c["reference"] != "point":
        out += ["--reference", c["reference"]]
    if c["fault"] != "none":
        out += ["--fault", c["fault"]]
    out += ["--fault-mode", c["fault_mode"], "--adapt-guard", c["adapt_guard"]]
    if c["boundary_layer"] != "none":
        out += ["--boundary-layer", c["boundary_layer"]]
    if c["sensor"] == "noise":
        out += ["--noise", "1e-5,1e-3"]
    elif c["sensor"] == "encoder":
        out += ["--encoder", "65536"]
    out += ["--estimator", c["estimator"], "--model-error", c["model_error"],
            "--anti-windup", c["anti_windup"], "--log-every", c["log_every"]]
    if c["payload"] != "none":
        out += ["--payload", c["payload"]]
    if c["torque_limit"] != "none":
        out += ["--torque-limit", c["torque_limit"]]
    if c["governor"] == "on":
        out += ["--governor"]
    if c["rms_window"] != "none":
        out += ["--rms-window", c["rms_window"]]
    return out


# and one row where the anti-windup acts on every kept sample: regulation from the 5 cm
# offset asks beyond a 0.3 share at the start (4 samples), which no covering row need hold
HELD = {**{k: v[0] for k, v in ARM_FACTORS.items()}, "torque_limit": "0.3"}
ARM_ROWS = [*covering(ARM_FACTORS, seed=11), HELD]


def test_the_arm_covering_covers_every_feasible_pair() -> None:
    covered = set().union(*(_pairs_of(r) for r in ARM_ROWS))
    assert _feasible_pairs(ARM_FACTORS) <= covered
    assert all(valid(r) for r in ARM_ROWS)
    assert len(ARM_ROWS) < 40


@pytest.mark.parametrize("row", range(len(ARM_ROWS)))
def test_pairwise_arm(row: int, tmp_path) -> None:
    """Each row completes with a finite summary; the limit holds (|u_j| <= the share); with
    the anti-windup on and every sample kept, Chat is held on every clipped sample."""
    import numpy as np

    c = ARM_ROWS[row]
    args = [*arm_argv(c), "--npz", str(tmp_path / "r.npz")]
    rc, out, err = _run(args)
    assert rc == 0, f"{' '.join(args)}\n{err}{out}"
    assert re.search(r"^\| status \| completed \|$", out, re.M), out
    for line in out.splitlines():
        if "nan" in line.replace("|", " ").split():
            raise AssertionError(f"nan in the summary of {' '.join(args)}: {line}")
    d = np.load(tmp_path / "r.npz")
    n = round(0.3 / 0.002) + 1
    every = int(c["log_every"])
    assert d["t"].size == len(range(0, n, every)) + (0 if (n - 1) % every == 0 else 1)
    assert np.all(np.isfinite(d["x"])) and np.all(np.isfinite(d["u"]))
    share = 1.0 if c["torque_limit"] == "none" else float(c["torque_limit"])
    assert np.max(np.abs(d["u"])) <= share * (1 + 1e-12)
    if c["rms_window"] != "none":
        assert "RMS ‖X1‖, 0.1-0.3 s" in out
    held = c["anti_windup"] == "on" and c["torque_limit"] != "none"
    assert ("Chat held there (anti-windup)" in out) == held
    if held and every == 1:
        clipped = np.abs(d["u"]).max(axis=1) >= share * (1 - 1e-12)
        assert clipped.any() or c is not HELD
        ch = d["c_hat"].reshape(d["t"].size, -1)
        assert not np.any(ch[1:] != ch[:-1], axis=1)[clipped[:-1]].any()
