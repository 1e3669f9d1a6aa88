"""The arm kernel's closed-form cond(J_u) of a 3-axis task (``arm_kernel._cond3``, helper
arm7d): against numpy's SVD and the Jacobi rotations it replaces on random Jacobians (well
and ill conditioned, two nearly parallel columns: the pair of close eigenvalues the
trigonometric solution cannot separate), its edge cases, and the logged cond row of a
compiled arm7 run against the Python loop's ``np.linalg.cond``."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.sim import arm_kernel as ak
from clfadapt.sim.arm_loop import ArmSettings, simulate_arm
from clfadapt.sim.references import parse_reference


def _jacobians(n: int, seed: int = 0) -> list[np.ndarray]:
    """n random (k, 3) Jacobians, k in 3..7: standard normal, columns scaled over 1e4, and
    one column within 1e-3 (relative) of another (cond ~1e3)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        k = int(rng.integers(3, 8))
        J = rng.normal(size=(k, 3))
        if i % 3 == 1:
            J = J * rng.uniform(0.01, 100.0, size=3)
        elif i % 3 == 2:
            J[:, 2] = J[:, 1] + 1e-3 * rng.normal(size=k)
        out.append(J)
    return out


def test_cond3_is_the_svds_to_eps_cond_squared() -> None:
    """To 1e-15 cond (1 + cond^2), the bound test_arm_compiled holds _cond_gram to (measured
    here: 3.1e-16), wherever cond < 1e5; and the same side of a stop at 1000 as the SVD."""
    worst = 0.0
    for J in _jacobians(3000):
        sv = np.linalg.svd(J, compute_uv=False)
        want = sv[0] / sv[-1]
        G = (J.T @ J).ravel().copy()
        got = ak._cond3(G)
        if want < 1e5:
            worst = max(worst, abs(got - want) / (want * (1.0 + want * want)))
        assert (got < 1000.0) == (want < 1000.0)
    assert worst <= 1e-15, worst


def test_cond3_agrees_with_the_jacobi_rotations() -> None:
    """The closed form and _cond_gram (the kernel's general m) on the same Grams: to 2e-15
    (1 + cond^2) relative."""
    for J in _jacobians(1000, seed=1):
        G = (J.T @ J).ravel().copy()
        a = ak._cond3(G)
        b = ak._cond_gram(G.copy(), 3, np.zeros(9))
        assert abs(a - b) <= 2e-15 * b * (1.0 + b * b), (a, b)


@pytest.mark.parametrize(("diag", "want"), [((1.0, 1.0, 1.0), 1.0), ((4.0, 1.0, 1.0), 2.0),
                                            ((1.0, 1.0, 4.0), 2.0), ((9.0, 4.0, 1.0), 3.0),
                                            ((1.0, 0.0, 1.0), np.inf)])
def test_cond3_of_diagonal_and_rotated_grams(diag: tuple[float, ...], want: float) -> None:
    """G = Q diag Q^T for a rotation Q: the pairs of equal eigenvalues on either side (r = +1
    and -1), a multiple of I (p = 0) and a singular G (inf)."""
    Q, _ = np.linalg.qr(np.random.default_rng(3).normal(size=(3, 3)))
    G = np.diag(diag)
    assert ak._cond3(G.ravel().copy()) == want
    got = ak._cond3((Q @ G @ Q.T).ravel().copy())
    if np.isinf(want):
        assert got > 1e7  # rounding leaves lambda_min at eps lambda_max or below
    else:
        assert got == pytest.approx(want, rel=1e-14)


def test_cond3_of_a_rank_one_gram_is_inf() -> None:
    """All ones: lambda_min = 0 (the cross products of G - l0 I vanish or lambda_min <= 0)."""
    assert ak._cond3(np.ones(9)) == np.inf


def test_compiled_arm7_logs_the_loops_cond() -> None:
    """arm7 tracking the 3 cm circle, 0.2 s: the compiled run's cond row (the closed form, m =
    3) against the Python loop's np.linalg.cond(J_u), to 1e-12 relative (no dry-friction
    transition in 0.2 s; test_arm_compiled's RTOL_LAW is 1e-9)."""
    robot = from_mjcf(ARM7_XML, ee="ee")
    s = ArmSettings(duration=0.2, reference=parse_reference("circle:0.03,0.5"))
    py = simulate_arm(robot, s)
    cc = simulate_arm(robot, s, compiled="wait")
    assert cc.meta["loop"] == "compiled", cc.meta["loop"]
    a, b = py.extras["cond"], cc.extras["cond"]
    assert a.shape == b.shape and a.size > 50
    assert float(np.max(np.abs(a - b) / a)) <= 1e-12
