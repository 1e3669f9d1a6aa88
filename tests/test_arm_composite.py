"""The composite adaptation on an arm (``--composite [RATE]``, ``ArmSettings(composite=)``):
Chat driven by the Kalman filter's prediction error too, the joints' nominal dry friction
removed from it first (:mod:`clfadapt.sim.arm_loop`, "The composite adaptation")."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from clfadapt.errors import ConfigurationError
from clfadapt.robots.mjcf import ARM7_XML, from_mjcf
from clfadapt.run.cli import main
from clfadapt.sim.arm_loop import ArmSettings, composite_error, composite_gain, simulate_arm
from clfadapt.sim.references import parse_reference

CIRCLE = "circle:0.03,0.5"


def _excited_error(res: Any) -> float:
    """|Chat - C|_F / |C|_F at the end on C's x and y columns (a horizontal path never
    excites the z column: u_z = 0)."""
    C, Ch = res.c_true, res.c_hat[-1]
    return float(np.linalg.norm(Ch[:, :2] - C[:, :2]) / np.linalg.norm(C[:, :2]))


@pytest.mark.parametrize("friction", [False, True])
def test_the_composite_learns_c_through_the_estimator(friction: bool) -> None:
    """arm7's 3 cm circle at 0.5 Hz through encoders 2^16 and the filter, 5 s: the gradient
    law's Chat stays about 100 % off C on the excited columns (its error is cancelled by the
    feedforward of d^), the composite's converges (measured 97.3 -> 14.2 % without dry
    friction, 99.7 -> 27.0 % with it; at 20 s 98.8 -> 3.2 % and 145 -> 21.5 %), and W ends
    lower (2.5e-5 -> 1.2e-6 without friction)."""
    got = {}
    for comp in (None, "auto"):
        r = from_mjcf(ARM7_XML, ee="ee")
        if not friction:
            r.model.dof_frictionloss[:] = 0.0
        res = simulate_arm(r, ArmSettings(duration=5.0, reference=parse_reference(CIRCLE),
                                          encoder=(65536, None), estimator=True,
                                          composite=comp), compiled=comp is not None)
        assert res.status == "completed", res.message
        if comp is not None:  # the compiled step takes it (tests/test_arm_compiled_peers.py)
            assert "does not take" not in res.meta["loop"], res.meta["loop"]
        got[comp] = res
    g, c = got[None], got["auto"]
    assert g.meta["composite"] is None and c.meta["composite"] == 1.0  # g_c [1/s]
    assert c.meta["composite_v2"] == pytest.approx((2 * np.pi * 0.5 * 0.03) ** 2, rel=1e-3)
    assert _excited_error(g) > 0.8
    assert _excited_error(c) <= (0.5 if not friction else 0.6), _excited_error(c)
    assert c.W[-1] < 0.5 * g.W[-1]


def test_the_error_is_ctilde_u_where_the_friction_is_the_nominal_one(
        rng: np.random.Generator) -> None:
    """With d^ exactly the acceleration the model misses, Lambda^-1 (Ctilde u + Jbar^T
    tau_nom(qd)), the composite's error is Ctilde u: the friction's nominal force is what
    it removes (and only that: the error of a frictionless arm is Lambda d^ itself)."""
    r = from_mjcf(ARM7_XML, ee="ee")
    d = mujoco.MjData(r.model)
    r.set_start(d)
    st = r.state(d)
    for _ in range(3):
        Ct, u = rng.normal(size=(3, 3)), rng.normal(0.0, 0.1, 3)
        qd = rng.normal(0.0, 0.05, len(r.dofs))
        tau = -r.fric[r.dofs] * np.tanh(qd / 1e-2)
        assert np.abs(tau).max() > 0.1  # arm7 has dry friction
        dh = np.linalg.solve(st.M, Ct @ u + st.Jbar[r.dofs].T @ tau)
        np.testing.assert_allclose(composite_error(st, dh, qd, r, 1e-2), Ct @ u, atol=1e-10)
    r.model.dof_frictionloss[:] = 0.0
    np.testing.assert_allclose(composite_error(st, dh, qd, r, 1e-2), st.M @ dh, atol=1e-14)


def test_the_composite_refusals(tmp_path: Path, capsys: Any) -> None:
    """Without the estimator, without a reference, with an adaptation guard, with a peer,
    a non-positive rate: refused in one line (exit 2 on the command line)."""
    path = [(np.zeros(3), np.array([0.0, 0.1, 0.0]), np.zeros(3))]
    s = ArmSettings(composite="auto")
    with pytest.raises(ConfigurationError, match="needs --estimator kalman"):
        composite_gain(s, None, path)
    with pytest.raises(ConfigurationError, match="moving --reference"):
        composite_gain(s, object(), [])
    with pytest.raises(ConfigurationError, match="guard"):
        composite_gain(ArmSettings(composite="auto", chat_bound=10.0), object(), path)
    with pytest.raises(ConfigurationError, match="positive"):
        composite_gain(ArmSettings(composite=-1.0), object(), path)
    assert composite_gain(ArmSettings(composite=2.0), object(), path) == pytest.approx(
        (2.0, 0.01))
    base = ["--model", str(ARM7_XML), "--ee", "ee", "--duration", "1", "--no-record",
            "--reference", CIRCLE, "--encoder", "65536", "--estimator", "kalman"]
    for extra, needle in ((["--adapt-guard", "projection"], "guard"),
                          (["--peer", "computed-torque"], "replaces the law")):
        assert main([*base, "--composite", *extra]) == 2
        _, err = capsys.readouterr()
        assert len(err.strip().splitlines()) == 1 and needle in err, err
    assert main([*base, "--composite", "2"]) == 0
    out, _ = capsys.readouterr()
    assert "composite, g_c = 2 1/s" in out
