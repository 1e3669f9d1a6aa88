"""Mutants of the arm kernel's last ports (issue 25, helper armbreadth): the governed
reference, the actuators the law does not drive, the boundary layer over the law's friction
model, closed chains, more motors than dofs and RK4, in ``sim/arm_kernel.py`` and
``sim/arm_compiled.py``, each against ``tests/test_arm_compiled_breadth.py``; and helper
armbreadth2's: the Coriolis peers on closed chains and beside actuators the law does not
drive, the 3-D governed paths, against ``tests/test_arm_compiled_breadth2.py``.

Plain tuples ``(name, file, original, replacement, tests, description)`` as in
tests/mutants/modules.py; a snippet must occur exactly once in its file.
"""

from __future__ import annotations

__all__ = ["ARMBREADTH_MUTANTS"]

_C = "clfadapt/"
_B = ("tests/test_arm_compiled_breadth.py",)
_B2 = ("tests/test_arm_compiled_breadth2.py",)
_K = _C + "sim/arm_kernel.py"
_P = _C + "sim/arm_compiled.py"

ARMBREADTH_MUTANTS: tuple[tuple[str, str, str, str, tuple[str, ...], str], ...] = (
    # the governed reference
    ("arm-kernel-gov-flag-never", _K,
     "    over = 1.0 if gv[_GVS.over] != 0.0 else 0.0", "    over = 0.0", _B,
     "the governor's timing never told of the clipping (the path never slows)"),
    ("arm-kernel-gov-flag-stale", _K,
     "                gva[_GVS.over] = 1.0 if ratio > 1.0 else 0.0",
     "                gva[_GVS.over] = 1.0 if ratio > 2.0 else 0.0", _B,
     "the governor's flag raised only past twice the limit"),
    ("arm-kernel-gov-euler-path-time", _K,
     "        sn = gv[_GVS.s] + 0.5 * dt * (r0 + r)", "        sn = gv[_GVS.s] + dt * r", _B,
     "the path time integrated by Euler, not the loop's trapezoid"),
    ("arm-kernel-gov-rows-given", _K,
     "            if gva[_GVS.ready] != i and not (", "            if False and not (", _B,
     "the governed rows off the given timing never asked of Python (the given path's used)"),
    ("arm-comp-gov-row-unscaled", _P,
     "        v = v * r\n    REF[i, :m]", "    REF[i, :m]", _B,
     "the governed velocity not scaled by the rate"),
    ("arm-comp-gov-not-absorbed", _P,
     "        absorb(gov, gva[:GV.over], GL)", "        pass", _B,
     "the governor's history and events not handed back (its summary is the start's)"),
    ("arm-kernel-gov-own-row-unscaled", _K,
     "        vx = vx * r\n        vy = vy * r\n", "", _B,
     "the kernel's governed planar velocity not scaled by the rate"),
    ("arm-kernel-gov-own-row-origin", _K,
     "    ref[rr] = x + gv[_GVS.xs0]", "    ref[rr] = x", _B,
     "the kernel's governed planar x_d not moved to the start"),
    ("arm-comp-gov-path-pythons", _P,
     "        gva[GV.pk] = 1.0", "        gva[GV.pk] = 0.0", _B,
     "a planar governed path's rows left to Python (GOV_ROW on every slowed sample)"),
    # the actuators the law does not drive
    ("arm-kernel-others-sign", _K,
     "        bq[q] = bq[q] - ofs[q]", "        bq[q] = bq[q] + ofs[q]", _B,
     "the other actuators' force added to b_q, not taken out"),
    ("arm-kernel-others-unit-force", _K,
     "            ofs[colind[ra + l2]] += mom[ra + l2] * fo",
     "            ofs[colind[ra + l2]] += mom[ra + l2]", _B,
     "the other actuators' moment taken as their force"),
    ("arm-comp-others-none", _P,
     "    ip[AI.no] = robot._others.size", "    ip[AI.no] = 0", _B,
     "the other actuators' force left in the plant's b_q unseen"),
    # the boundary layer over the law's friction model
    ("arm-kernel-fm-layer-hard", _K,
     "        smooth = gq * math.tanh(gq / eq) if eq > 0.0 else 0.0",
     "        smooth = abs(gq)", _B,
     "the friction model's cover without its boundary layer (|g|)"),
    ("arm-kernel-fm-layer-whole-fl", _K,
     "        cover += (flj * (1.0 - abs(tq))) * smooth", "        cover += flj * smooth", _B,
     "the layer's cover on the whole fl, not the mismatch's fl (1 - |tanh|)"),
    ("arm-kernel-fm-layer-no-nominal", _K,
     "            fnom[b] += Jbar[dof * m + b] * force", "            fnom[b] += 0.0", _B,
     "the friction model's nominal force lost under the layer"),
    # closed chains
    ("arm-kernel-loop-no-centripetal", _K,
     "        jdq[d3] = acc + jdq[d3]", "        jdq[d3] = jdq[d3]", _B,
     "the loops' centripetal term Jx qdd_c left out of the task bias"),
    ("arm-kernel-loop-full-minv", _K,
     "            if nl > 0 and not _loop_reduce(", "            if False and not _loop_reduce(",
     _B, "a closed chain read with the free chains' M_q^-1 (no constraint projection)"),
    ("arm-kernel-loop-sides-added", _K,
     "                    ls[oJc + row + q] += sgn * ls[ojp + d3 * nv + q]",
     "                    ls[oJc + row + q] += ls[ojp + d3 * nv + q]", _B,
     "a loop's two points' Jacobians added, not subtracted"),
    # more motors than dofs
    ("arm-kernel-posture-wide-skips-svd", _K,
     "if nv >= r_null else 0.0", "if nv >= r_null else 1.0", _B,
     "the wide posture least squares taken as solved (no SVD: a stale y)"),
    # RK4
    ("arm-comp-rk4-euler-slots", _P,
     '    names = ("mj_forward" if robot.rk4 else "mj_step1", '
     '"mj_step" if robot.rk4 else "mj_step2",',
     '    names = ("mj_step1", "mj_step2",', _B,
     "an RK4 model stepped with mj_step1 / mj_step2 (not the loop's mj_forward, mj_step)"),
    ("arm-comp-rk4-py-step-euler", _P,
     "    (mujoco.mj_step if robot.rk4 else mujoco.mj_step2)(pm, pd)",
     "    mujoco.mj_step2(pm, pd)", _B,
     "a Python-stepped sample of an RK4 run ends with mj_step2"),
    # armbreadth2: the Coriolis peers on a closed chain (arm_kernel._peer_coriolis_loop)
    ("arm-kernel-peer-loop-no-centripetal", _K,
     "            acc2 += Lam[b * m + a] * (jc + jv)", "            acc2 += Lam[b * m + a] * jv",
     _B2, "a closed chain's Coriolis readouts without the loops' centripetal term Jx qdd_c"),
    ("arm-kernel-peer-loop-map-uninverted", _K,
     "                acc += ls[oNc + q * nv + a] * pc[oJNi + a * m + b]",
     "                acc += ls[oNc + q * nv + a] * pc[oJN + a * m + b]", _B2,
     "the closed chain's velocity map Nc (Jx Nc), not Nc (Jx Nc)^-1"),
    ("arm-kernel-peer-loop-sides-added", _K,
     "                pc[ojdc + 3 * lo + d3] += sg * acc",
     "                pc[ojdc + 3 * lo + d3] += acc", _B2,
     "a readout's loop rows Jdot_c qd with the two points added, not subtracted"),
    ("arm-kernel-peer-loop-qdd-unprojected", _K,
     "        pc[oqdd + q] = pc[oq0 + q] - acc", "        pc[oqdd + q] = pc[oq0 + q]", _B2,
     "a readout's qdd_c as -J_c^+ Jdot_c qd (not M-orthogonal to null(J_c))"),
    # armbreadth2 / round 38: the Coriolis peers beside actuators the law does not drive
    ("coriolis-readout-others-in", _C + "robots/coriolis.py",
     "            out = out + robot.state(d, others=False).bias\n",
     "            out = out + robot.state(d).bias\n", _B2,
     "christoffel_nd's +-v readouts take the undriven actuators' force (a clamp's spurious "
     "symbols)"),
    ("coriolis-readout-others-b0", _C + "robots/coriolis.py",
     "    st0 = robot.state(d, others=False)\n", "    st0 = robot.state(d)\n", _B2,
     "christoffel_nd's bias(0) takes the undriven actuators' force, its +-v readouts not"),
    ("mjcf-state-others-ignored", _C + "robots/mjcf.py",
     "        if others and self._others.size:", "        if self._others.size:", _B2,
     "MjcfRobot.state(others=False) still takes the undriven actuators' force"),
    # armbreadth2: 3-D governed paths (arm_kernel._gov_path3, _gov_own_row3)
    ("arm-comp-gov3-pk-off", _P,
     "        gva[GV.pk] = 2.0", "        gva[GV.pk] = 0.0", _B2,
     "a 3-D governed path's rows left to Python (GOV_ROW on every slowed sample)"),
    ("arm-kernel-gov3-velocity-unscaled", _K,
     "            vv = vv * r\n", "", _B2,
     "the kernel's governed 3-D velocity not scaled by the rate"),
    ("arm-kernel-gov3-tilt-swapped", _K,
     "X * 0.0 + Y * e1, X * 0.0 + Y * e2,", "X * 0.0 + Y * e2, X * 0.0 + Y * e1,", _B2,
     "the tilted circle's y and z swapped (cos and sin of the tilt)"),
    ("arm-kernel-gov3-minjerk-accel", _K,
     "    v, a = s1 / T, s2 / (T * T)\n    DX, DY, DZ", "    v, a = s1 / T, s2 / T\n    DX, DY, DZ",
     _B2, "the 3-D minimum-jerk acceleration divided by T once, not T^2"),
)
