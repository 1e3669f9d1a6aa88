"""Issue 28, the law: the saturation flag of Lin-Sontag's ball when the feedforward takes its
share first (room = B - |tau_ff|), and all of it when |tau_ff| >= B.

References: hand cases where tau_ff is computed on paper (J = I, M = I: tau_ff = F_ff; a stuck
motor's cancellation by the least-norm allocation), and a Hypothesis property that ties the
flag to the geometry of the returned torque (no formula of the kernel): unsaturated,
the feedback tau - tau_ff lies strictly inside the room; saturated with room, it lies on the
room's sphere, which it reaches exactly when a >= room |L_g V| (Lin-Sontag's ball, as
control/bounded.py states it); with no room, tau is the feedforward and the flag is up.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clfadapt.taskspace.law import TaskSpaceLaw
from clfadapt.taskspace.state import TaskSpaceState

I2 = np.eye(2)


def _call(law: TaskSpaceLaw, x, M, J, bias, C=None, vd=(0.0, 0.0), ad=(0.0, 0.0)):
    st_ = TaskSpaceState(np.asarray(x[:2], float), np.asarray(x[2:], float), np.asarray(M),
                         np.asarray(J, float), np.asarray(bias, float))
    return law(st_, np.zeros((2, 2)) if C is None else np.asarray(C), vd, ad)


@pytest.mark.parametrize(("B", "saturated"), [(4.0, True), (5.0, True), (5.0 + 1e-9, False),
                                              (6.0, False)])
def test_feedforward_that_takes_the_whole_ball_by_hand(B: float, saturated: bool) -> None:
    """X = 0, M = I, J = I (2 motors), Chat = 0, bias (3, 4): tau_ff = F_ff = bias, |tau_ff| =
    5, and the feedback is 0 (L_g V = 0). B <= 5 leaves no room: saturated, tau = tau_ff;
    B > 5 leaves room that the zero feedback does not use: not saturated."""
    law = TaskSpaceLaw(feedforward=True, bound=B)
    out = _call(law, np.zeros(4), I2, I2, (3.0, 4.0))
    assert bool(out.saturated) is saturated
    np.testing.assert_allclose(out.tau, [3.0, 4.0], rtol=1e-14)
    # a per-motor torque bound that does not bind leaves the ball's flag as it was
    law2 = TaskSpaceLaw(feedforward=True, bound=B, torque_bound=100.0)
    assert bool(_call(law2, np.zeros(4), I2, I2, (3.0, 4.0)).saturated) == saturated


def test_feedforward_of_the_reference_acceleration_by_hand() -> None:
    """The same with the share from M xdd_d: M = 2 I, xdd_d = (0, 1.5), no bias: tau_ff =
    (0, 3); B = 3 is taken whole (flag up), B = 3.5 is not."""
    for B, want in ((3.0, True), (3.5, False)):
        law = TaskSpaceLaw(feedforward=True, bound=B)
        out = _call(law, np.zeros(4), 2.0 * I2, I2, (0.0, 0.0), ad=(0.0, 1.5))
        assert bool(out.saturated) is want, B
        np.testing.assert_allclose(out.tau, [0.0, 3.0], atol=1e-14)


def test_stuck_cancellation_that_takes_the_whole_ball_by_hand() -> None:
    """Regulation form, motor 3 off (d = 0) and stuck at s = 1 N m, J rows (1, 0), (0, 1),
    (1, 1): F_s = J^T s = (1, 1), J^T D^2 J = I, so tau_c = -(1, 1, 0), |tau_c| = sqrt(2)."""
    J = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]
    for B, want in ((1.0, True), (math.sqrt(2.0), True), (2.0, False)):
        law = TaskSpaceLaw(bound=B, effectiveness=(1.0, 1.0, 0.0), stuck=(0.0, 0.0, 1.0))
        out = _call(law, np.zeros(4), I2, J, (0.0, 0.0))
        assert bool(out.saturated) is want, B
        np.testing.assert_allclose(out.tau, [-1.0, -1.0, 0.0], atol=1e-14)


@st.composite
def _case(draw):
    f = st.floats(-1.0, 1.0, allow_nan=False)
    x = np.array([draw(f) for _ in range(4)]) * draw(st.sampled_from([0.01, 0.1, 1.0]))
    A = np.array([[draw(f), draw(f)], [draw(f), draw(f)]])
    M = A @ A.T + 0.5 * I2
    J = np.array([[3.0, 0.5], [-1.0, 2.5], [-2.0, -2.0]]) + 0.5 * np.array(
        [[draw(f) for _ in range(2)] for _ in range(3)])
    bias = np.array([draw(f), draw(f)]) * draw(st.sampled_from([0.1, 1.0, 10.0]))
    C = np.array([[draw(f), draw(f)], [draw(f), draw(f)]])
    vd = np.array([draw(f), draw(f)]) * 0.1
    ad = np.array([draw(f), draw(f)])
    # the ball against the feedforward's share: none left, a little, or plenty
    F = M @ ad + bias + C @ (x[2:] + vd)
    nff = float(np.linalg.norm(J @ np.linalg.solve(J.T @ J, F)))
    B = max(nff * draw(st.sampled_from([0.5, 0.9, 1.02, 1.3, 3.0])), 1e-3)
    return x, M, J, bias, C, vd, ad, B


@settings(max_examples=150, deadline=None, derandomize=True)
@given(_case())
def test_flag_matches_the_geometry_of_the_torque(case) -> None:
    x, M, J, bias, C, vd, ad, B = case
    law = TaskSpaceLaw(feedforward=True, bound=B)
    out = _call(law, x, M, J, bias, C, vd, ad)
    # tau_ff by plain numpy: the least-norm tau with J^T tau = M xdd_d + bias + Chat xdot
    F = M @ ad + bias + C @ (x[2:] + vd)
    tau_ff = J @ np.linalg.solve(J.T @ J, F)
    np.testing.assert_allclose(J.T @ tau_ff, F, rtol=1e-9, atol=1e-12)
    room = B - float(np.linalg.norm(tau_ff))
    fb = out.tau - tau_ff
    nfb = float(np.linalg.norm(fb))
    if room <= 0.0:
        assert out.saturated, (room, out.tau)
        np.testing.assert_allclose(out.tau, tau_ff, rtol=1e-10, atol=1e-12)
        return
    # Lin-Sontag on the room R: |feedback| < R iff a < R |L_g V| (control/bounded.py's
    # docstring), with L_g V = J M^-1 (2 P X)_2 by numpy
    lgv = J @ np.linalg.solve(M, (2.0 * law.P @ x)[2:])
    edge = room * float(np.linalg.norm(lgv))
    if abs(out.a - edge) <= 1e-9 * (abs(edge) + abs(out.a)):
        return  # on the edge: either answer is right
    assert bool(out.saturated) is (out.a >= edge), (out.a, edge)
    if out.saturated:
        assert nfb == pytest.approx(room, rel=1e-9), (room, nfb)
    else:
        assert nfb < room, (room, nfb)
