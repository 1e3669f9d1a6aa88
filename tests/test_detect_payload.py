"""The detector's payload bound (issue 24, the wrong motor isolated on the Lissajous path).

A point mass m at the task point that the model lacks puts -m a into the residual. On a
circle a = omega R(90 deg) xdot, so that force looks like a C xdot and the identified set of C
absorbs it; on a two-frequency path it cannot: the healthy whole robot's static residual on
lissajous:0.02,0.02,0.5,1 reached 1.11 of its bound at 5.16 s (0.15 without the payload,
0.21 with the model error alone), and motor 1's loss at 5 s was isolated as motor 2. With
``--detect-payload PBAR`` the healthy set holds -m a for every m in [0, PBAR]: a zonotope
generator along a (centred at -PBAR a / 2), a through the filter as the residual sees it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.experiments.real_robot import WHOLE
from clfadapt.run.scenarios import Scenario, run
from clfadapt.taskspace.fault_detect import ResidualDetector

ROOT = Path(__file__).resolve().parents[1]
M = [[2.0, 0.3], [0.3, 1.5]]
J = [[1.0, 0.2], [-0.5, 0.9], [0.3, -1.0]]


def _exact_run(pb: float, m: float, n: int = 40, v0: tuple[float, float] = (0.0, 0.0),
               **kw: object) -> ResidualDetector:
    """An exact-measurement detector fed a residual that is exactly a point mass m [kg] the
    model lacks: F_pred = (M + m I) a for a varying acceleration a, from the velocity v0."""
    det = ResidualDetector(1e-3, **{"c_bound": 1.0, **kw}, payload_bound=pb)
    v = np.array(v0, dtype=float)
    for i in range(n):
        a = np.array([3.0 * np.cos(0.2 * i), 2.0 * np.sin(0.3 * i)])  # [m/s^2]
        if i:
            assert det.check(i * 1e-3, float(v[0]), float(v[1]), [False] * 3) is None
        f = (np.array(M) + m * np.eye(2)) @ a  # the model's force, the payload missing
        det.store(M, J, float(f[0]), float(f[1]), float(v[0]), float(v[1]),
                  (0.0, 0.0, 0.0, 0.0), [0.0, 0.0, 0.0])
        v = v + 1e-3 * a
    return det


@pytest.mark.parametrize("m", [0.0, 0.25, 0.5, 1.0])
def test_a_payload_within_the_bound_is_healthy(m: float) -> None:
    det = _exact_run(1.0, m)
    assert det.inconsistent == 0 and det.max_ratio <= 1.0 + 1e-12


@pytest.mark.parametrize("pb, m", [(0.0, 0.5), (1.0, 1.3), (1.0, -0.3)])
def test_a_payload_beyond_the_bound_leaves_the_healthy_set(pb: float, m: float) -> None:
    """Without the bound, beyond it, or a negative mass (the segment is [0, PBAR], not
    symmetric): the healthy hypothesis fails."""
    det = _exact_run(pb, m)
    assert det.inconsistent > 0 and det.max_ratio > 1.0


@pytest.mark.parametrize("m, healthy", [(0.9, True), (1.3, False)])
def test_the_change_test_holds_the_payload_to_its_segment(m: float, healthy: bool) -> None:
    """Fast, so that the static bound (c_bound |X2|: 5.6 N) holds the payload's force, while
    the change test's (c_bound |X2_n - X2_{n-lag}|, N = 0) is small: it alone sees a mass
    beyond [0, PBAR]."""
    det = _exact_run(1.0, m, 60, v0=(1.0, 0.5), c_bound=5.0, N=(0.0, 0.0))
    assert (det.inconsistent == 0) is healthy


def test_the_bound_needs_the_acceleration() -> None:
    det = ResidualDetector(1e-3, payload_bound=0.5)
    det.store(M, J, 0.0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0), [0.0] * 3)
    with pytest.raises(ValueError, match="acceleration estimate"):
        det.check_residual(1e-3, 0.0, 0.0, 0.0, 0.0, [False] * 3)
    with pytest.raises(ValueError, match="non-negative mass"):
        ResidualDetector(1e-3, payload_bound=-1.0)


@pytest.mark.parametrize("kw, match", [
    ({"detect_payload": -0.5, "fault_mode": "detect"}, "non-negative mass"),
    ({"detect_payload": float("nan"), "fault_mode": "detect"}, "non-negative mass"),
    ({"detect_payload": 0.5}, "needs --fault-mode detect"),
])
def test_bad_bounds_are_refused(kw: dict, match: str) -> None:
    with pytest.raises(ConfigurationError, match=match):
        Scenario(plant="manipulator", **kw).validate()


def test_the_command_line_refuses_in_one_line() -> None:
    p = subprocess.run([sys.executable, str(ROOT / "sims" / "paper.py"), "--plant",
                        "manipulator", "--detect-payload", "0.5", "--duration", "0.1"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and "--fault-mode detect" in p.stderr


def test_the_whole_robot_on_the_lissajous_path_isolates_the_right_motor() -> None:
    """Motor 1 off at 5 s: without the bound motor 2 is isolated first (the payload's force
    taken for it); told of a 1 kg rated payload, motor 1 is the first and only one."""
    kw = {**WHOLE, "reference": "lissajous:0.02,0.02,0.5,1", "duration": 5.4,
          "rms_window": (5.0, 5.4), "x0": np.zeros(4)}
    without = run(Scenario(plant="manipulator", **kw))
    told = run(Scenario(plant="manipulator", **kw, detect_payload=1.0))
    assert without.meta["detections"][0][1] == 2  # the defect the bound removes
    (t, motor), = told.meta["detections"]
    assert motor == 1 and 5.0 < t < 5.4
