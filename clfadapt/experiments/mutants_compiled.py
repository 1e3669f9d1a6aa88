"""Mutants of the compiled control step and the float-kernel protocols (issue 19): at least
three one-line bugs in each of ``sim/compiled.py``, ``sim/compiled_abi.py``,
``sim/compiled_kernel.py``, ``taskspace/law_compiled.py`` and ``taskspace/kernel.py``.

Rows as :data:`clfadapt.experiments.mutants_modules.MODULE_MUTANTS`. The compiled step's
reference is the Python loop (``tests/test_compiled.py`` runs both); a mutant of a kernel
source (``compiled.KERNEL_SOURCES``) changes the cache key, so its run rebuilds the kernel
(seconds) before the tests compare. The ABI's slot numbers are read by name on both sides,
so only a slot that one side fills by position (``fp``) or two codes made equal can break it.
"""

from __future__ import annotations

__all__ = ["COMPILED_MUTANTS"]

_C = "clfadapt/"
_T = "tests/"
_COMP = (_T + "test_compiled.py",)
_KER = (_T + "test_hot_path.py", _T + "test_controller.py", _T + "test_law.py")

Row = tuple[str, str, str, str, tuple[str, ...], str]

COMPILED_MUTANTS: tuple[Row, ...] = (
    # == sim/compiled_abi.py ==================================================================
    ("abi-fp-limit-swapped", _C + "sim/compiled_abi.py",
     "_FP(0, 1, 2)", "_FP(0, 2, 1)", _COMP,
     "the kernel reads lim2 and limit from each other's slot (prepare packs fp by position)"),
    ("abi-fp-limit-shared", _C + "sim/compiled_abi.py",
     "_FP(0, 1, 2)", "_FP(0, 1, 1)", _COMP,
     "limit read from lim2's slot: |x|^2 compared with |x|"),
    ("abi-code-engine-is-tau", _C + "sim/compiled_abi.py",
     "TAU_BAD, ENGINE_BAD = range(7)", "TAU_BAD, ENGINE_BAD = (0, 1, 2, 3, 4, 5, 5)", _COMP,
     "MuJoCo's bad state returns the non-finite-tau code"),
    ("abi-code-diverged-is-state", _C + "sim/compiled_abi.py",
     "TAU_BAD, ENGINE_BAD = range(7)", "TAU_BAD, ENGINE_BAD = (0, 1, 2, 2, 4, 5, 6)", _COMP,
     "a divergence returns the singular-state code"),
    # == sim/compiled.py (the Python side: packing, fallbacks, stops) =========================
    ("comp-hidden-omega-phase", _C + "sim/compiled.py",
     "hp[5:7], hp[7:9], hp[9:11] = delta.amplitude, delta.omega, delta.phase",
     "hp[5:7], hp[7:9], hp[9:11] = delta.amplitude, delta.phase, delta.omega", _COMP,
     "the sinusoid's omega and phase packed in each other's slots"),
    ("comp-hidden-kind", _C + "sim/compiled.py",
     "        hp[0] = 1.0\n", "        hp[0] = 0.0\n", _COMP,
     "a sinusoidal delta packed as the constant of its amplitudes"),
    ("comp-actuators-reversed", _C + "sim/compiled.py",
     "gi[37:40] = view._actuator_ids", "gi[37:40] = view._actuator_ids[::-1]", _COMP,
     "tau written to the actuators in reverse order"),
    ("comp-step1-mask", _C + "sim/compiled.py",
     "masks[1, list(step1_bad)] = 1", "masks[1, list(bad_idx)] = 1", _COMP,
     "every bad warning counted as mj_step1's (the stop one sample early)"),
    ("comp-engine-bad-samples", _C + "sim/compiled.py",
     "            end.samples = i + 1\n            new = warnings",
     "            end.samples = i\n            new = warnings", _COMP,
     "MuJoCo's bad state drops the last good sample"),
    ("comp-fallback-stage", _C + "sim/compiled.py",
     "        if getattr(stages, name) is not None:\n            return what",
     "        if getattr(stages, name) is None:\n            return what", _COMP,
     "the stage fallback inverted: runs with a sensor stage compiled, plain runs not"),
    ("comp-chat0-transposed", _C + "sim/compiled.py",
     "st[0:4] = c_hat.reshape(-1)", "st[0:4] = c_hat.T.reshape(-1)", _COMP,
     "the initial estimate Chat(0) packed transposed"),
    ("comp-last-cond-slot", _C + "sim/compiled.py",
     "view.last_cond = float(st[8])", "view.last_cond = float(st[9])", _COMP,
     "the view's cond(J) read from Chat'_11's slot"),
    # == sim/compiled_kernel.py (rebuilds the kernel) =========================================
    ("ck-cond-lmin-sign", _C + "sim/compiled_kernel.py",
     "lmin = (a * cc - b * b) / lmax", "lmin = (a * cc + b * b) / lmax", _COMP,
     "cond(J): det(J^T J) with +b^2"),
    ("ck-pm-w2-dropped", _C + "sim/compiled_kernel.py",
     "        w2 = w1 + qv[ip]\n", "        w2 = qv[ip]\n", _COMP,
     "the passive link's absolute rate without the active joint's"),
    ("ck-pm-x1y-target", _C + "sim/compiled_kernel.py",
     "x1y = qp[qy] + gf[4] - gf[6]", "x1y = qp[qy] + gf[4] - gf[5]", _COMP,
     "X1_y measured from the target's x coordinate"),
    ("ck-chat-euler-index", _C + "sim/compiled_kernel.py",
     "        st[1] += dt * st[10]\n", "        st[1] += dt * st[11]\n", _COMP,
     "Chat_12 integrated with Chat'_21"),
    ("ck-force-swapped", _C + "sim/compiled_kernel.py",
     "        qfrc[gi[40]] = fx\n        qfrc[gi[41]] = fy\n",
     "        qfrc[gi[40]] = fy\n        qfrc[gi[41]] = fx\n", _COMP,
     "the hidden force's components applied to the wrong dofs"),
    ("ck-sin-phase-index", _C + "sim/compiled_kernel.py",
     "math.sin(hp[8] * t + hp[10])", "math.sin(hp[8] * t + hp[9])", _COMP,
     "d_2(t) with phi_1"),
    ("ck-table-a-beta", _C + "sim/compiled_kernel.py",
     "            table[r + 11 + k] = a\n", "            table[r + 11 + k] = beta\n", _COMP,
     "the table's a column holds beta"),
    ("ck-nan-from-strict", _C + "sim/compiled_kernel.py",
     "if t >= nan_from:", "if t > nan_from:", _COMP,
     "the NaN fault starts one step late"),
    ("ck-warn-mask-row", _C + "sim/compiled_kernel.py",
     "total += warn[w * wstride] * masks[w]", "total += warn[w * wstride] * masks[nw + w]",
     _COMP, "MuJoCo's bad warnings counted with mj_step1's mask"),
    # == taskspace/law_compiled.py (rebuilds the kernel) ======================================
    ("lc-minv-sign", _C + "taskspace/law_compiled.py",
     "w2 = (m11 * v3 - m12 * v2) / det", "w2 = (m11 * v3 + m12 * v2) / det", _COMP,
     "the compiled w2 with M^-1's off-diagonal sign flipped"),
    ("lc-chat-transposed", _C + "taskspace/law_compiled.py",
     "(c11 * ux + c12 * uy) + w2 * (c21 * ux + c22 * uy)",
     "(c11 * ux + c21 * uy) + w2 * (c12 * ux + c22 * uy)", _COMP,
     "the compiled L_Chat V with Chat^T"),
    ("lc-rho-f-th", _C + "taskspace/law_compiled.py",
     "rho_f += (g if g >= 0.0 else -g) * fc * (1.0 - (th if th >= 0.0 else -th))",
     "rho_f += (g if g >= 0.0 else -g) * fc * (th if th >= 0.0 else -th)", _COMP,
     "the compiled rho_f with |tanh| for 1 - |tanh|"),
    ("lc-pack-N-swapped", _C + "taskspace/law_compiled.py",
     "lp[LP_N], lp[LP_N + 1] = c._N1, c._N2", "lp[LP_N], lp[LP_N + 1] = c._N2, c._N1", _COMP,
     "N_1 and N_2 packed in each other's slots"),
    ("lc-pack-friction-kind", _C + "taskspace/law_compiled.py",
     "lp[LP_FRICTION] = 1.0 if c._bl2 is None else 2.0",
     "lp[LP_FRICTION] = 2.0 if c._bl2 is None else 1.0", _COMP,
     "the exact friction cover and the boundary layer swapped"),
    ("lc-pack-subclass", _C + "taskspace/law_compiled.py",
     "if type(controller) is not TaskSpaceController:",
     "if not isinstance(controller, TaskSpaceController):", _COMP,
     "a subclass of the controller (which may change the law) is compiled"),
    ("lc-hypot-correction", _C + "taskspace/law_compiled.py",
     "    h += (csum - 1.0 + (f1 + f2)) / (2.0 * h)\n", "", _COMP,
     "py_hypot without its corrected square root (libm's last bit)"),
    ("lc-w-factor", _C + "taskspace/law_compiled.py",
     "return V + 0.5 * (e11 * (g11 * e11 + g12 * e21)",
     "return V + 1.0 * (e11 * (g11 * e11 + g12 * e21)", _COMP,
     "the compiled W without the 1/2"),
    # == taskspace/kernel.py ==================================================================
    ("kernel-output-a-beta", _C + "taskspace/kernel.py",
     "    a: float  # Sontag's a\n    beta: float  # |L_g V|^2\n",
     "    beta: float  # |L_g V|^2\n    a: float  # Sontag's a\n", _KER,
     "TaskSpaceOutput's fields a and beta in each other's places"),
    ("kernel-none", _C + "taskspace/kernel.py",
     "return law if callable(law) else None", "return None", _KER,
     "float_kernel never finds a kernel (every loop takes the numpy path)"),
    ("kernel-not-callable", _C + "taskspace/kernel.py",
     "return law if callable(law) else None", "return law if law is not None else None", _KER,
     "float_kernel returns a law_floats that is not callable"),
    ("kernel-unbound", _C + "taskspace/kernel.py",
     'law = getattr(controller, "law_floats", None)',
     'law = getattr(type(controller), "law_floats", None)', _KER,
     "float_kernel returns the unbound function of the class"),
)
