"""The fourth mutant list: one-line bugs in the modules of "your own robot" (issue 23): the
m-axis law (``taskspace/law_nd.py``), the MJCF reduction (``robots/mjcf.py``), the arm loop
(``sim/arm_loop.py``) and its command line (``run/arm_cli.py``), each against its killers.

Plain tuples ``(name, file, original, replacement, tests, description)`` as in
:mod:`clfadapt.experiments.mutants_modules`; a snippet must occur exactly once in its file.
"""

from __future__ import annotations

__all__ = ["ARM_MUTANTS"]

_C = "clfadapt/"
_T = "tests/"
_LAW = (_T + "test_law_nd.py",)
_MJ = (_T + "test_mjcf.py",)
_LOOP = (_T + "test_arm_loop.py",)
_CLI = (_T + "test_arm_cli.py",)

ARM_MUTANTS: tuple[tuple[str, str, str, str, tuple[str, ...], str], ...] = (
    ("nd-friction-signed", _C + "taskspace/law_nd.py",
     "rob += float(fl @ np.abs(F @ w))", "rob += float(fl @ (F @ w))", _LAW,
     "the friction cover signed: a dry friction against the descent is not covered"),
    ("nd-prop1-stuck-twice", _C + "taskspace/law_nd.py",
     "known = -bias if (Fs is None or tau_ff is not None) else -bias + Fs",
     "known = -bias if Fs is None else -bias + Fs", _LAW,
     "Proposition 1 counts a stuck torque in the drift although the feedforward cancels it"),
    ("nd-regressor-error", _C + "taskspace/law_nd.py",
     "c_dot = -np.outer(self.gamma_matrix @ w, u)",
     "c_dot = -np.outer(self.gamma_matrix @ w, X2)", _LAW,
     "the adaptation's regressor is the velocity error, not the velocity (tracking)"),
    ("nd-omega-once", _C + "taskspace/law_nd.py",
     "np.array([[2.0 * omega * omega, omega], [omega, 3.0]])",
     "np.array([[2.0 * omega, omega], [omega, 3.0]])", _LAW,
     "the time-scaled P scales its X1 block by omega, not omega^2"),
    ("mj-no-implicit-damping", _C + "robots/mjcf.py",
     "Mq[np.diag_indices(nv)] += m.opt.timestep * self._damp",
     "Mq[np.diag_indices(nv)] += 0.0 * self._damp", _MJ,
     "the readout forgets that the engine integrates damping implicitly"),
    ("mj-no-jdot", _C + "robots/mjcf.py",
     "bias = Jbar.T @ bq - Lam @ acc0", "bias = Jbar.T @ bq", _MJ,
     "the task bias without Jdot qd (the centripetal task acceleration)"),
    ("mj-unnormalised", _C + "robots/mjcf.py",
     "J = (B @ Jbar) * self.force_range[:, None]", "J = B @ Jbar", _MJ,
     "J of the actuator force, not of the normalised command the loop sends"),
    ("mj-servo-bias-sign", _C + "robots/mjcf.py",
     "return (self.force_range * u - fb) / self.gain",
     "return (self.force_range * u + fb) / self.gain", _MJ,
     "a position servo's bias added instead of undone"),
    ("arm-clf-scale-2x", _C + "sim/arm_loop.py",
     "return kappa / (2.0 * P0_22 * dt * lam)", "return kappa / (P0_22 * dt * lam)", _LOOP,
     "the sampled CLF scale twice the rule (the velocity step at the edge of contraction)"),
    ("arm-dead-motor-delivers", _C + "sim/arm_loop.py",
     "u_act = eff_true * u + stuck_true", "u_act = u + stuck_true", _LOOP,
     "a motor that is off still delivers its command"),
    ("arm-no-posture", _C + "sim/arm_loop.py",
     "a_post = omega * omega * e - 2.0 * omega * cd.qvel",
     "a_post = 0.0 * e - 2.0 * omega * cd.qvel", _LOOP,
     "the null space is damped but not pulled back to the start pose"),
    ("arm-ref-not-at-start", _C + "sim/arm_loop.py",
     "            xr = xr + x_start\n", "            xr = xr + 0.0 * x_start\n", _LOOP,
     "the reference in world coordinates, not started at the end effector"),
    ("ref3-tilt-cos-sin", _C + "sim/references_3d.py",
     "e = np.array([0.0, math.cos(a), math.sin(a)])",
     "e = np.array([0.0, math.sin(a), math.cos(a)])", _LOOP,
     "the tilted circle's second axis swapped: TILT = 0 is then vertical"),
    ("ref3-accel-sign", _C + "sim/references_3d.py",
     "acc = -R * (c * w2 + s * al) * ex + R * (c * al - s * w2) * e",
     "acc = -R * (c * w2 - s * al) * ex + R * (c * al - s * w2) * e", _LOOP,
     "the tilted circle's acceleration loses the phase ramp's tangential term"),
    ("ref3-minjerk-vel", _C + "sim/references_3d.py",
     "return D * s0, D * (s1 / T), D * (s2 / (T * T))",
     "return D * s0, D * s1, D * (s2 / (T * T))", _LOOP,
     "the 3-D minimum-jerk velocity in units of the normalised time"),
    ("ref3-on-2d", _C + "sim/references_3d.py",
     "    if m != 3:\n", "    if m > 3:\n", _LOOP,
     "a 3-D reference accepted on a planar task"),
    ("knd-velocity-gain", _C + "taskspace/estimator_nd.py",
     "            v = v + K[1, 0] * e + K[1, 1] * f\n",
     "            v = v + K[1, 0] * e\n", (_T + "test_estimator_nd.py",),
     "the filter ignores its velocity innovation"),
    ("knd-no-d-in-predict", _C + "taskspace/estimator_nd.py",
     "        v = self.v + dt * (a + self.d)\n", "        v = self.v + dt * a\n",
     (_T + "test_estimator_nd.py",), "the prediction leaves the disturbance estimate out"),
    ("knd-task-noise-sum", _C + "taskspace/estimator_nd.py",
     "return float(np.sqrt(np.max((Jx * Jx) @ (s * s))))",
     "return float(np.sqrt(np.sum((Jx * Jx) @ (s * s))))", (_T + "test_estimator_nd.py",),
     "the task noise of every axis summed, not the largest axis"),
    ("arm-est-no-prediction", _C + "sim/arm_loop.py",
     "            a_prev = np.linalg.solve(st.M, Fc) - ar\n",
     "            a_prev = -ar\n", _LOOP,
     "the filter predicts with the reference's acceleration only, not the model's"),
    ("cli-arm-no-share", _C + "run/arm_cli.py",
     "if not (math.isfinite(share) and 0.0 < share <= 1.0):",
     "if not math.isfinite(share):", _CLI,
     "a torque share beyond the actuators' range is accepted"),
    ("cli-arm-name-path-only", _C + "run/arm_cli.py",
     "        h.update(Path(robot.path).read_bytes())\n",
     "        h.update(str(robot.path).encode())\n", _CLI,
     "the default name hashes the model's path, not its content"),
    ("cli-arm-dt-ignored", _C + "run/arm_cli.py",
     "            robot.model.opt.timestep = float(args.dt)\n",
     "            pass\n", _CLI,
     "--dt is accepted on an arm and silently ignored"),
)
