"""The offline estimation demo: its model acceleration against the engine's own, and the
script's bad input."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from clfadapt.experiments.estimation import filter_run, model_accel
from clfadapt.run.scenarios import Scenario, prepare_view, run
from clfadapt.taskspace.estimator import TaskSpaceKalman

ROOT = Path(__file__).resolve().parents[1]


def test_model_accel_is_the_engines_acceleration_without_hidden_forces():
    """C = 0, delta = 0, no friction: the logged torque's model acceleration at the true state
    is what MuJoCo did over the step ((X2_{i+1} - X2_i) / dt, semi-implicit Euler)."""
    sc = Scenario(plant="manipulator", duration=0.2, C=np.zeros((2, 2)), friction=False,
                  noise=(1e-5, 1e-3))
    res = run(sc)
    view = prepare_view(sc)
    x, tau = np.asarray(res.x), np.asarray(res.tau)
    acc = np.diff(x[:, 2:], axis=0) / sc.dt
    for i in (0, 50, 120, 199):
        a = model_accel(view, x, i, tau[i], np.zeros((2, 2)), tuple(x[i, 2:]), None)
        np.testing.assert_allclose(a, acc[i], rtol=2e-3, atol=1e-3 * np.abs(acc).max())
    kf = TaskSpaceKalman(sc.dt, res.meta["noise_level"], velocity_measured=True)
    est = filter_run(res, view, kf)
    err = np.abs(est - x)[50:]
    raw = np.abs(np.asarray(res.extras["x_meas"]) - x)[50:]
    assert err[:, 2:].mean() < 0.5 * raw[:, 2:].mean()  # the filter beats the raw velocity


def test_script_bad_input_exits_2(capsys):
    spec = importlib.util.spec_from_file_location("estimator_demo",
                                                  ROOT / "scripts" / "estimator_demo.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for argv, words in ((["--duration", "0"], "must be > 0"),
                        (["--warmup", "3", "--duration", "2"], "below --duration")):
        assert mod.main(argv) == 2
        out = capsys.readouterr()
        assert out.out == "" and out.err.count("\n") == 1 and words in out.err
