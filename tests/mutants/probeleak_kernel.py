"""Mutants of the probe's leak allowance in the arm kernel (issue 25, helper probek):
``taskspace/probe_leak_compiled.py`` (the kernel's arithmetic, run as Python by the random
cases) and its use in ``sim/arm_kernel.py`` and ``sim/arm_compiled.py``, each against
``tests/test_arm_compiled_probe_leak.py``; the payload's bound (round 40, ``pay_*``) against
``tests/test_arm_compiled_probe_payload.py``.

Plain tuples ``(name, file, original, replacement, tests, description)`` as in
tests/mutants/modules.py; a snippet must occur exactly once in its file.
"""

from __future__ import annotations

__all__ = ["PROBELEAK_KERNEL_MUTANTS"]

_C = "clfadapt/"
_T = ("tests/test_arm_compiled_probe_leak.py",)
_L = _C + "taskspace/probe_leak_compiled.py"
_K = _C + "sim/arm_kernel.py"
_P = _C + "sim/arm_compiled.py"
_J = _C + "sim/jacobi_compiled.py"
_TJ = ("tests/test_jacobi_compiled.py", *_T)
_TP = ("tests/test_arm_compiled_probe_payload.py",)

PROBELEAK_KERNEL_MUTANTS: tuple[tuple[str, str, str, str, tuple[str, ...], str], ...] = (
    # the kernel's arithmetic (probe_leak_compiled)
    ("plk-first-order-only", _L,
     "                total += math.sqrt(na) + e * aq * qv",
     "                total += math.sqrt(na)", _T,
     "the body-by-body bound without its second-order term e |A Q|_2 |Q v_b|"),
    ("plk-filter-velocity-gain-lost", _L,
     "            lk[o_nf + q] = lk[o_f + q] + K20 * ep + K21 * ev",
     "            lk[o_nf + q] = lk[o_f + q] + K20 * ep", _T,
     "the leak's filter drops d^'s velocity gain (not the detector's filter any more)"),
    ("plk-lag-one-short", _L,
     "        slot = ((cnt - lag) % depth) * nv  # hist[-1 - lag]",
     "        slot = ((cnt - lag + 1) % depth) * nv  # hist[-1 - lag]", _T,
     "Delta f over lag - 1 samples, not the lag"),
    ("plk-history-stands-still", _L,
     "    lk[LK_CNT] = float(cnt + 1)",
     "    lk[LK_CNT] = float(cnt)", _T,
     "the history's count never moves on (each f written over the last: Delta f over no lag)"),
    ("plk-push-ignores-health", _L,
     "            acc += B[a * nv + q] * (hl[e0 + a] * (u[a] - lk[o_u0 + a]))",
     "            acc += B[a * nv + q] * (u[a] - lk[o_u0 + a])", _T,
     "the probe's torque of a motor told dead counted (B^T (u - u_law), not B^T D (...))"),
    # the Q-free form (helper jacobi): |Q v|^2 = v^T Minv v, |A Q|_2^2 = lambda_max(G)
    ("plk-qv-without-minv", _L,
     "                nq += lk[o_v + q] * acc",
     "                nq += lk[o_v + q] * lk[o_v + q]", _T,
     "|Q v_b| taken as |v_b| (v^T v, not v^T Minv v)"),
    ("plk-aq-not-rooted", _L,
     "        aq = math.sqrt(math.sqrt(s2))  # |A Q|_2 = sqrt(lambda_max(G))",
     "        aq = math.sqrt(s2)  # |A Q|_2 = sqrt(lambda_max(G))", _T,
     "|A Q|_2 taken as lambda_max(G), not its square root"),
    ("plk-g-scaled-one-side", _L,
     "                                          / (thr[t0 + j] * thr[t0 + c]))",
     "                                          / thr[t0 + j])", _T,
     "G = T^-1 H, not T^-1 H T^-1 (the columns not in the lag's thresholds)"),
    ("plk-h-without-minv", _L,
     "                        acc += Mq[dofs[j] * nv + dofs[l2]] * Minv[dofs[l2] * nv + dofs[c]]",
     "                        acc += Mq[dofs[j] * nv + dofs[l2]] * (1.0 if l2 == c else 0.0)",
     _T, "H = M_qd M_qd^T, not M_qd Minv_dd M_qd^T"),
    # the shared one-sided Jacobi (jacobi_compiled), run as Python by both test files
    ("jac-stop-loose", _J,
     "TOL2 = 1e-30  # the stop",
     "TOL2 = 1e-12  # the stop", _TJ,
     "Jacobi stops at |a_p . a_q| <= 1e-6 |a_p| |a_q|: the column norms off the singular values"),
    ("jac-v-rotation-sign", _J,
     "                        V[ov + r * cols + p] = cs * x - sn * y",
     "                        V[ov + r * cols + p] = cs * x + sn * y", _TJ,
     "V's rotation with the wrong sign (A_in != A_out V^T)"),
    ("jac-one-sweep", _J,
     "        if not rot:\n            return",
     "        if not rot or True:\n            return", _TJ,
     "a single sweep, whether it converged or not"),
    # the bench's cheaper bounds (scripts/bench_arm_probe_leak.py --bounds)
    ("plb-gershgorin-least-row", "scripts/benchlib/bench_leak.py",
     "np.sqrt(np.max(np.sum(np.abs(Gm), axis=1)))",
     "np.sqrt(np.min(np.sum(np.abs(Gm), axis=1)))", ("tests/test_bench_sweep.py",),
     "Gershgorin's least row sum, not the largest: no upper bound on lambda_max any more"),
    ("plb-frobenius-largest-diagonal", "scripts/benchlib/bench_leak.py",
     "np.sqrt(np.trace(Gm))", "np.sqrt(np.max(np.diag(Gm)))", ("tests/test_bench_sweep.py",),
     "Frobenius' tr G taken as G's largest diagonal entry (<= lambda_max)"),
    # the kernel (a rebuild each)
    ("plkk-allowance-ignored", _K,
     "                            over = nd2 - lka[lko_rho + li]",
     "                            over = nd2 - 0.0 * lka[lko_rho + li]", _T,
     "the kernel's change test without the allowance (|dr| <= 1 while Python widens it)"),
    ("plkk-leak-not-committed", _K,
     "            if pl_on:  # the leak's filter, torque and history move on\n"
     "                _lk_commit(lka, nv, ndof, k)",
     "            if pl_on:  # the leak's filter, torque and history move on\n"
     "                pass", _T,
     "the leak's filter never moves on in the kernel (rho from Python's samples only)"),
    ("plkk-fit-cut-dropped", _K,
     "        if da[g_rest + p] <= fit_tol * nmax + cut:",
     "        if da[g_rest + p] <= fit_tol * nmax + 0.0 * cut:", _T,
     "the kernel's fit without the allowance's cut (a motor leaving rho more not consistent)"),
    # the payload's bound (round 40, helper payleak: pay_*), run as Python by the random cases
    ("plp-model-error-not-widening-b", _L,
     "        db = e * aq * lk[o_pq]", "        db = 0.0 * aq * lk[o_pq]", _TP,
     "the payload's B not widened by the model error (dB = e |A Q|_2 |K^1/2 G Q|_2 dropped)"),
    ("plp-k-for-its-root", _L,
     "    fwd_solve(lk, o_pr, r, o_t, 1)\n", "    pass\n", _TP,
     "|G x| for |K^1/2 G x| = |R^-1 G x| (c and the read-out's body terms without R^-1)"),
    ("plp-weights-not-inverted", _L,
     "                acc += 1.0 / lk[LK_W + wi]", "                acc += lk[LK_W + wi]", _TP,
     "K^-1 = W_bar + (1 - e) S, not W_bar^-1 + (1 - e) S"),
    ("plp-back-solve-with-r", _L,
     "            acc -= lk[o_pr + l2 * r + c] * lk[o_pz + 4 + l2]",
     "            acc -= lk[o_pr + c * r + l2] * lk[o_pz + 4 + l2]", _TP,
     "K G w back-solved with R (its zero upper part), not R^T: B c off"),
    # the run (arm_compiled)
    ("plkc-python-sample-not-synced", _P,
     "            _leak_sync(r.leak, lka, len(dofs), k)", "            pass", _T,
     "the leak's state a Python sample moved on never handed back to the kernel"),
    # the lead's merge of det3 (the healthy rest) with probek (the allowance's cut)
    ("plk-healthy-rest-no-cut", _K,
     "    hr = max(fit_tol * nmax, 1.0) + cut  # (ArmDetector.check's tol)",
     "    hr = max(fit_tol * nmax, 1.0)", _T,
     "the kernel's healthy rest without the allowance's cut (ArmDetector.check adds it)"),
)
