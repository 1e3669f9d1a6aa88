"""Issue 25's mutants of helper planar25: the version-free left-to-right sum
(``clfadapt/control/floatsum.py``) and the adversarial delta in the planar kernel
(``clfadapt/sim/hidden_compiled.py``, ``clfadapt/sim/compiled_kernel.py``) and the peers
(``clfadapt/taskspace/peers_compiled.py``), each killed by
tests/test_compiled_more.py (the kernel's adversarial delta: tests/test_compiled_adversarial.py).

Plain tuples ``(name, file, original, replacement, tests, description)`` like
tests/mutants/round3.py; a snippet must occur exactly once in its file.
"""

from __future__ import annotations

__all__ = ["P25_MUTANTS"]

_C = "clfadapt/"
_FS = _C + "control/floatsum.py"
_HC = _C + "sim/hidden_compiled.py"
_K = _C + "sim/compiled_kernel.py"
_PC = _C + "taskspace/peers_compiled.py"
_T = ("tests/test_compiled_more.py",)
_TA = ("tests/test_compiled_adversarial.py",)

Row = tuple[str, str, str, str, tuple[str, ...], str]

P25_MUTANTS: tuple[Row, ...] = (
    # == fsum_lr ==============================================================================
    ("p25-fsum-float-start", _FS, "    s: float = 0\n", "    s: float = 0.0\n", _T,
     "the sum starts from 0.0, not sum()'s int 0 (an empty sum is a float)"),
    ("p25-fsum-reversed", _FS, "    for x in xs:\n", "    for x in reversed(list(xs)):\n", _T,
     "the floats added right to left"),
    ("p25-fsum-first-kept", _FS, "        s = s + x\n", "        s = s + x if s != 0 else x\n",
     _T, "the first term taken as it is (-0.0 stays -0.0; sum() gives 0 + -0.0 = 0.0)"),
    # == the adversarial delta's source ======================================================
    ("p25-inv2-no-pivot", _HC, "    if abs(c) > abs(a):  # idamax",
     "    if abs(c) > 1e300:  # idamax", _T, "the inverse without partial pivoting"),
    ("p25-inv2-divides", _HC, "    x11 = (y11 - q * x21) * rp\n", "    x11 = (y11 - q * x21) / p\n",
     _T, "a back substitution divides by the pivot instead of multiplying by its reciprocal"),
    ("p25-adv-sign-of-w", _HC, "    s1 = w1 * x2x\n", "    s1 = w1\n", _T,
     "d_1 follows the sign of w_1 alone, not of w_1 X2_1"),
    ("p25-adv-never-zero", _HC,
     "    d2 = math.copysign(hp[HP_N + 1], s2) if s2 != 0.0 else 0.0\n",
     "    d2 = math.copysign(hp[HP_N + 1], s2)\n", _T,
     "d_2 = +-N_2 where w_2 X2_2 is 0 (the profile gives 0 there)"),
    ("p25-adv-p-row", _HC, "        hp[HP_P:HP_P + 4] = delta.P[2]\n",
     "        hp[HP_P:HP_P + 4] = delta.P[1]\n", _T, "v1 from the second row of P, not the third"),
    ("p25-adv-int-n-taken", _HC, "and N.shape == (2,) and N.dtype == np.float64):",
     "and N.shape == (2,)):", _T, "an adversarial delta with an integer N taken"),
    # == the kernel ===========================================================================
    ("p25-kernel-adv-dropped", _K, "            elif adverse:  # AdversarialDelta",
     "            elif adverse and t < 0.0:  # AdversarialDelta", _TA,
     "the kernel forms the hidden force without the adversarial d"),
    ("p25-kernel-adv-model-m", _K, "                hp[hidden_compiled.HP_M + 1] = m01\n",
     "                hp[hidden_compiled.HP_M + 1] = 0.0\n", _TA,
     "the plant's M kept without its off-diagonal entry"),
    ("p25-kernel-peer-not-called", _K,
     "            if peer:\n                d11, d12, d21, d22, V, a, beta, sat, ok = _peer(",
     "            if False:\n                d11, d12, d21, d22, V, a, beta, sat, ok = _peer(",
     _T, "the kernel runs the one law on a peer's vector"),
    ("p25-kernel-coriolis-mixed-symbol", _K, "    lp[o + 1] = 0.5 * (b2x - b0x - b1x)\n",
     "    lp[o + 1] = 0.5 * (b2x - b0x + b1x)\n", _T,
     "the Coriolis probe's mixed symbol c112 with the wrong sign of c122"),
    ("p25-kernel-coriolis-velocity", _K, "                qv[ia] = s00 + s01\n",
     "                qv[ia] = s00\n", _T,
     "the probe's third velocity S (1, 1) without the y column on the motors' joints"),
    # == the peers ===========================================================================
    ("p25-peer-alloc-gram", _PC, "        g12 += r0 * r1\n", "        g12 += r0 * r0\n", _T,
     "the minimum-norm allocation with a wrong J^T J"),
    ("p25-peer-ct-v", _PC, "            V += xi * s\n", "            V += s * s\n", _T,
     "computed torque's V = |P X|^2 instead of X^T P X"),
    ("p25-peer-sl-regressor", _PC, "        rx = qrx if kind == K_SL else x2x\n",
     "        rx = x2x\n", _T, "Slotine-Li's regressor r = X2 on the x axis for either form"),
    ("p25-peer-ref10-bound", _PC, "        if ratio > 1.0:\n", "        if ratio > 2.0:\n", _T,
     "ref. [10]'s torque bound scales only beyond twice the bound"),
    ("p25-peer-w-plain", _PC, "    if lp[lc.LP_VEC + 5 * k + PV_W] == 0.0:\n", "    if True:\n",
     _T, "the adaptive peers' W without its estimation term"),
    ("p25-peer-friction-dropped", _PC,
     "            if lp[o + PV_FR] != 0.0:  # tracking_peers._friction_force",
     "            if False:  # tracking_peers._friction_force", _T,
     "computed torque tracking without its friction compensation"),
    ("p25-peer-coriolis-transposed", _PC, "        k12 = lp[y + 1] * vx + lp[y + 2] * vy\n",
     "        k12 = lp[y + 3] * vx + lp[y + 4] * vy\n", _T,
     "C_cor's entry (1, 2) from the second row of symbols"),
    ("p25-peer-slt-regressor", _PC, "        rx = qrx if kind == K_SLT else vx\n",
     "        rx = vx\n", _T, "Slotine-Li tracking's regressor xdot on the x axis for either form"),
    # == misc25: the regulation peers' friction compensation, one helper for both ==========
    ("m25-peer-reg-friction-dropped", _PC,
     "    if kind <= K_REF10 and lp[o + PV_FR] != 0.0:",
     "    if kind < K_PD and lp[o + PV_FR] != 0.0:", _T,
     "the kernel's regulation peer without its friction compensation"),
    ("m25-peer-friction-no-viscous", _PC,
     "math.tanh(qd / v_eps) + lp[o + PV_VEC + 2 * k + j] * qd\n",
     "math.tanh(qd / v_eps)\n", _T,
     "the shared friction helper without the viscous term"),
    ("m25-peer-friction-not-packed", _PC,
     "    _pack_friction(c.friction, lp, o, k)\n", "\n", _T,
     "the peers' friction models not packed: the kernel compensates nothing"),
    ("m25-peer-friction-k-taken", _PC,
     "    if fr is not None and (len(fr._coulomb) != k or len(fr._viscous) != k):",
     "    if False:", _T, "a friction model of another number of joints than motors taken"),
    ("m25-known-force-numpy-tanh", _C + "taskspace/baselines.py",
     "            t = fc * tanh(qd / v_eps) + b * qd\n",
     "            t = fc * float(np.tanh(qd / v_eps)) + b * qd\n", _T,
     "the Python peer's known force with numpy's tanh (rounds otherwise than libm's)"),
)
