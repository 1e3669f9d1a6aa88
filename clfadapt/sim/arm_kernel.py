"""Builds the compiled arm loop of :mod:`clfadapt.sim.arm_compiled` with numba (imported only
to build it: a run loads the object code with llvmlite alone, as the manipulator's kernel).

``arm_kernel(pp, ip, fp) -> code``: :func:`clfadapt.sim.arm_loop.simulate_arm`'s step for n
dofs, k motors and m task axes, in machine code between MuJoCo's ``mj_step1`` and
``mj_step2`` (called through their C addresses, with ``mj_fullM``, ``mj_jac``, ``mj_jacDot``
and, where the controller reads its own MjData, ``mj_fwdPosition`` / ``mj_fwdVelocity``)::

    mj_step1 -> [q, qd into the controller's data, its forward] -> M_q (+ dt D), B, Jx,
    Jdot qd, b_q -> Minv, Lambda, Jbar, J_u, bias, cond(J_u) -> X = x - x_d -> [the
    estimator: KalmanND.step] -> [the detector: its KalmanND on the joints, r = M_q d^,
    (the probe with a model error or a payload bound: ProbeLeak's step and allowance rho
    per lag, each body's mj_jacBodyCom, the payload's mj_jac; taskspace/probe_leak_compiled.py)
    ArmDetector.check's statistic (|dr| - rho), persistence and fit (_det_fit)] -> the law
    (TaskSpaceLawND, feedforward form, -Lambda d^) -> the null-space posture -> [the
    detector's probe; with a model error its torque B^T D (u - u_law) for the leak] -> the
    actuators' limit -> W -> [the estimator's a_prev, its state committed] -> [the
    detector's state committed, its model's joint acceleration, the faulted motors' lost
    torque] -> ctrl, the hidden force -C xdot -> the sample's row -> mj_step2
    -> Chat += dt Chat'

Where a sample needs a decision the kernel leaves to the readable loop (a stop, a joint
limit met, a singular readout, a non-finite value, the detector's declaration or a change it
has not reported yet), it returns ``PY_STEP`` right after
``mj_step1`` of that sample and Python steps it (:func:`clfadapt.sim.arm_compiled.run`).

The linear algebra is written out here (no numba runtime, no LAPACK): Cholesky factors
keeping 1 / L_ii for the solves and inverses of the SPD matrices (M_q, Jx Minv Jx^T,
J^T J; Minv and Lambda as T^T T, T = L^-1), Jacobi rotations on the Gram J^T J for cond(J);
the null-space posture as the torque (B^T D)^-1 Nn^T h where B^T D is square
(:func:`_posture_square`), elsewhere Householder reflections for the basis of
null((D J_u)^T) and the least squares, one-sided Jacobi for its pseudo-inverse near the
cut-off and a power iteration for the cut-off's scale. numpy's LAPACK orders its sums
otherwise, so the rows agree with the Python loop to rounding, not bit for bit
(``tests/test_arm_compiled.py`` states the tolerance). All matrices are row-major.
"""

from __future__ import annotations

import math
import types as pytypes
from typing import Any

from llvmlite import ir
from numba import cfunc, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from clfadapt.sim import arm_abi as c
from clfadapt.sim import jacobi_compiled
from clfadapt.sim.compiled_abi import source_digest
from clfadapt.sim.compiled_kernel import (
    _GOV,
    _JIT,
    _call2,
    _f64p,
    _gov_path,
    _i64p,
    _jit_law,
    _pointer,
    _py_hypot,
)
from clfadapt.taskspace import preload_nd_compiled, probe_leak_compiled

__all__ = ["build"]

SOURCE_SHA256 = source_digest(__file__)  # the code this process imported (the kernel cache key)

_i8p = _pointer(types.int8, ir.IntType(8))


@intrinsic
def _rint(typingctx: Any, x: Any) -> Any:
    """x rounded to the nearest integer, ties to even (``llvm.rint``: numpy's np.round)."""
    sig = types.float64(types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        d = ir.DoubleType()
        f = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d]),
                                           "llvm.rint.f64")
        return builder.call(f, args)

    return sig, codegen
_i32p = _pointer(types.int32, ir.IntType(32))


@intrinsic
def _call3(typingctx: Any, fn: Any, a: Any, b: Any, cc: Any) -> Any:
    """Call the C function ``void f(void*, void*, void*)`` at address ``fn``."""
    sig = types.void(types.intp, types.intp, types.intp, types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64 = ir.IntType(64)
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [i64] * 3).as_pointer())
        builder.call(f, list(args[1:]))
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _call_jac(typingctx: Any, fn: Any, m: Any, d: Any, jp: Any, jr: Any, pt: Any,
              body: Any) -> Any:
    """Call ``void mj_jac(const mjModel*, const mjData*, mjtNum*, mjtNum*, const mjtNum*,
    int)`` (and mj_jacDot, the same signature) at address ``fn``."""
    sig = types.void(types.intp, types.intp, types.intp, types.intp, types.intp, types.intp,
                     types.int32)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64, i32 = ir.IntType(64), ir.IntType(32)
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(),
                                                      [i64] * 5 + [i32]).as_pointer())
        builder.call(f, list(args[1:]))
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _call_jacb(typingctx: Any, fn: Any, m: Any, d: Any, jp: Any, jr: Any, body: Any) -> Any:
    """Call ``void mj_jacBodyCom(const mjModel*, const mjData*, mjtNum*, mjtNum*, int)`` at
    address ``fn``."""
    sig = types.void(types.intp, types.intp, types.intp, types.intp, types.intp, types.int32)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64, i32 = ir.IntType(64), ir.IntType(32)
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(),
                                                      [i64] * 4 + [i32]).as_pointer())
        builder.call(f, list(args[1:]))
        return context.get_dummy_value()

    return sig, codegen


def _jit(f: Any) -> Any:
    return njit(**_JIT)(f)


_prm_offsets = _jit(pytypes.FunctionType(c.prm_offsets.__code__, {}, "prm_offsets"))
_scratch_offsets = _jit(pytypes.FunctionType(c.scratch_offsets.__code__, {}, "scratch_offsets"))
_kf_offsets = _jit(pytypes.FunctionType(c.kf_offsets.__code__, {}, "kf_offsets"))
_det_offsets = _jit(pytypes.FunctionType(c.det_offsets.__code__, {}, "det_offsets"))
_peer_offsets = _jit(pytypes.FunctionType(c.peer_offsets.__code__, {}, "peer_offsets"))
_loop_offsets = _jit(pytypes.FunctionType(c.loop_offsets.__code__, {}, "loop_offsets"))
_GVS = c.GV  # the governed reference's slots in ``gov``, frozen into the code
_ARMPRB = _jit_law(preload_nd_compiled)  # the detector's probe on the arm (--detect-probe)
_arm_probe, _arm_probe_stale = _ARMPRB["probe"], _ARMPRB["stale"]
_JAC = _jit_law(jacobi_compiled)  # one-sided Jacobi: the SVDs here and the leak's
_jacobi = _JAC["jacobi"]
_LEAK = _jit_law(probe_leak_compiled, jacobi=_jacobi)  # the probe's leak allowance
_lk_offsets, _lk_step, _lk_frame = _LEAK["offsets"], _LEAK["step"], _LEAK["body_frame"]
_lk_allow, _lk_save, _lk_push = _LEAK["allowance"], _LEAK["save"], _LEAK["push"]
_lk_commit, _lk_prows = _LEAK["commit"], _LEAK["pay_rows"]


@njit(**_JIT)
def _at(base: Any, off: int) -> Any:
    return _f64p(base + 8 * off)


@njit(**_JIT)
def _chol(A: Any, L: Any, n: int) -> bool:
    """L (n, n) lower with L L^T = A, its diagonal holding 1 / L_ii (the solves multiply by
    it: no division in them); False where A is not positive definite."""
    for i in range(n):
        for j in range(i + 1):
            s = A[i * n + j]
            for q in range(j):
                s -= L[i * n + q] * L[j * n + q]
            if i == j:
                if not s > 0.0:
                    return False
                L[i * n + i] = 1.0 / math.sqrt(s)
            else:
                L[i * n + j] = s * L[j * n + j]
        for j in range(i + 1, n):
            L[i * n + j] = 0.0
    return True


@njit(**_JIT)
def _chol_solve(L: Any, n: int, b: Any, x: Any) -> None:
    """x = A^-1 b from A's factor (x may be b)."""
    for i in range(n):
        s = b[i]
        for q in range(i):
            s -= L[i * n + q] * x[q]
        x[i] = s * L[i * n + i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for q in range(i + 1, n):
            s -= L[q * n + i] * x[q]
        x[i] = s * L[i * n + i]


@njit(**_JIT)
def _chol_inv(L: Any, n: int, out: Any) -> None:
    """out = A^-1 (n, n) from A's factor, exactly symmetric: L <- T = L^-1 in place (lower
    triangular, row by row, each row's columns in ascending order), then out = T^T T."""
    for i in range(n):
        di = L[i * n + i]
        for j in range(i):
            s = 0.0
            for q in range(j, i):
                s += L[i * n + q] * L[q * n + j]
            L[i * n + j] = -s * di
    for i in range(n):
        for j in range(i + 1):
            s = 0.0
            for q in range(i, n):
                s += L[q * n + i] * L[q * n + j]
            out[i * n + j] = s
            out[j * n + i] = s


@njit(**_JIT)
def _fm_cover(ndof: int, dofs: Any, m: int, Jbar: Any, w: Any, u: Any, prm: Any, o_fl: int,
              o_damp: int, veps: float, fnom: Any) -> float:
    """The law's own friction model (law_nd ``friction_model``, a robot read with
    friction="model") on the rows F = Jbar[f] of the friction dofs f (the mechanism's dofs
    with damping b or dry friction fl): fnom (m,) <- F^T (fl tanh(F u / v_eps) + b F u), the
    nominal friction force the feedforward adds; returns the cover's part of a,
    sum_f fl (1 - |tanh(F u / v_eps)|) |F w| (the mismatch's bound per row)."""
    for b in range(m):
        fnom[b] = 0.0
    rf = 0.0
    for j in range(ndof):
        q = dofs[j]
        cj = prm[o_fl + q]
        vj = prm[o_damp + q]
        if not (cj > 0.0 or vj > 0.0):
            continue
        qd = 0.0
        g = 0.0
        for b in range(m):
            qd += Jbar[q * m + b] * u[b]
            g += Jbar[q * m + b] * w[b]
        th = math.tanh(qd / veps)
        fj = cj * th + vj * qd
        for b in range(m):
            fnom[b] += Jbar[q * m + b] * fj
        rf += cj * (1.0 - abs(th)) * abs(g)
    return rf


@njit(**_JIT)
def _cond_gram(G: Any, m: int, W: Any) -> float:
    """cond(J) from its Gram G = J^T J (m, m), symmetric (kept; W (m, m) scratch):
    sqrt(lambda_max / lambda_min), the eigenvalues by cyclic Jacobi rotations until each
    off-diagonal entry is below 1e-15 sqrt(W_pp W_qq) (inf where lambda_min <= 0). Forming
    G costs lambda_min eps lambda_max of rounding: cond to eps cond^2 relative (1e-13 at
    cond 20, 1e-10 at the stop's 1000)."""
    for i in range(m * m):
        W[i] = G[i]
    for _ in range(60):
        rot = False
        for p in range(m - 1):
            for q in range(p + 1, m):
                g = W[p * m + q]
                if g == 0.0 or g * g <= 1e-30 * (W[p * m + p] * W[q * m + q]):
                    continue
                rot = True
                xz = W[q * m + q] - W[p * m + p]
                yz = 2.0 * g
                t = yz / (abs(xz) + math.sqrt(xz * xz + yz * yz))  # tan of the angle
                if xz < 0.0:
                    t = -t
                cs = 1.0 / math.sqrt(1.0 + t * t)
                sn = cs * t
                W[p * m + p] -= t * g
                W[q * m + q] += t * g
                W[p * m + q] = 0.0
                W[q * m + p] = 0.0
                for r in range(m):
                    if r != p and r != q:
                        x = W[r * m + p]
                        y = W[r * m + q]
                        W[r * m + p] = cs * x - sn * y
                        W[p * m + r] = cs * x - sn * y
                        W[r * m + q] = sn * x + cs * y
                        W[q * m + r] = sn * x + cs * y
        if not rot:
            break
    lmax = 0.0
    lmin = math.inf
    for j in range(m):
        lmax = max(lmax, W[j * m + j])
        lmin = min(lmin, W[j * m + j])
    if not lmin > 0.0:
        return math.inf
    return math.sqrt(lmax / lmin)


@njit(**_JIT)
def _cond3(G: Any) -> float:
    """cond(J) from its 3 x 3 Gram G = J^T J (row-major, symmetric) in closed form:
    sqrt(lambda_max / lambda_min), inf where lambda_min <= 0 (_cond_gram's value, without
    its 9-12 Jacobi rotations of two square roots and two divisions each).

    The isolated eigenvalue l0 comes from the trigonometric solution of the characteristic
    cubic (lambda_max where det(G - q I) >= 0, q = tr(G) / 3, else lambda_min: the root away
    from the pair that acos cannot separate), its eigenvector v from the largest cross
    product of two rows of G - l0 I, and the other two eigenvalues from G on the plane
    orthogonal to v (a 2 x 2 symmetric eigenproblem). Each eigenvalue carries an absolute
    error of a few eps lambda_max (forming G costs as much): cond to a few eps cond^2
    relative, as _cond_gram (``tests/test_arm_compiled_cond3.py``: against numpy's SVD)."""
    a00, a11, a22 = G[0], G[4], G[8]
    a01, a02, a12 = G[1], G[2], G[5]
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = (b00 * b00 + b11 * b11 + b22 * b22
          + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0
    if not p2 > 0.0:  # G = q I
        return 1.0 if q > 0.0 else math.inf
    p = math.sqrt(p2)
    det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
           + a02 * (a01 * a12 - b11 * a02))
    r = det / (2.0 * p2 * p)  # det((G - q I) / p) / 2, in [-1, 1] but for rounding
    r = min(1.0, max(-1.0, r))
    phi = math.acos(r) / 3.0  # in [0, pi / 3]
    if r >= 0.0:  # lambda_max isolated: q + 2 p cos(phi)
        l0 = q + 2.0 * p * math.cos(phi)
    else:  # lambda_min isolated: q + 2 p cos(phi + 2 pi / 3)
        l0 = q + 2.0 * p * math.cos(phi + 2.0943951023931957)
    c00, c11, c22 = a00 - l0, a11 - l0, a22 - l0  # the rows of G - l0 I, their cross products
    x0, x1, x2 = a01 * a12 - a02 * c11, a02 * a01 - c00 * a12, c00 * c11 - a01 * a01
    y0, y1, y2 = a01 * c22 - a02 * a12, a02 * a02 - c00 * c22, c00 * a12 - a01 * a02
    z0, z1, z2 = c11 * c22 - a12 * a12, a12 * a02 - a01 * c22, a01 * a12 - c11 * a02
    nx, ny, nz = x0 * x0 + x1 * x1 + x2 * x2, y0 * y0 + y1 * y1 + y2 * y2, \
        z0 * z0 + z1 * z1 + z2 * z2
    if nx >= ny and nx >= nz:
        v0, v1, v2, nn = x0, x1, x2, nx
    elif ny >= nz:
        v0, v1, v2, nn = y0, y1, y2, ny
    else:
        v0, v1, v2, nn = z0, z1, z2, nz
    if not nn > 0.0:
        return math.inf
    s = 1.0 / math.sqrt(nn)
    v0, v1, v2 = v0 * s, v1 * s, v2 * s
    if abs(v0) > abs(v1):  # u orthogonal to v, w = v x u
        s = 1.0 / math.sqrt(v0 * v0 + v2 * v2)
        u0, u1, u2 = -v2 * s, 0.0, v0 * s
    else:
        s = 1.0 / math.sqrt(v1 * v1 + v2 * v2)
        u0, u1, u2 = 0.0, v2 * s, -v1 * s
    w0, w1, w2 = v1 * u2 - v2 * u1, v2 * u0 - v0 * u2, v0 * u1 - v1 * u0
    g0 = a00 * u0 + a01 * u1 + a02 * u2  # G u
    g1 = a01 * u0 + a11 * u1 + a12 * u2
    g2 = a02 * u0 + a12 * u1 + a22 * u2
    h0 = a00 * w0 + a01 * w1 + a02 * w2  # G w
    h1 = a01 * w0 + a11 * w1 + a12 * w2
    h2 = a02 * w0 + a12 * w1 + a22 * w2
    e00 = u0 * g0 + u1 * g1 + u2 * g2
    e01 = 0.5 * ((u0 * h0 + u1 * h1 + u2 * h2) + (w0 * g0 + w1 * g1 + w2 * g2))
    e11 = w0 * h0 + w1 * h1 + w2 * h2
    mean = 0.5 * (e00 + e11)
    half = 0.5 * (e00 - e11)
    dd = math.sqrt(half * half + e01 * e01)
    hi, lo = mean + dd, mean - dd
    top, bot = max(l0, hi), min(l0, lo)  # lambda_max, lambda_min
    if not bot > 0.0:
        return math.inf
    return math.sqrt(top / bot)


@njit(**_JIT)
def _col_norm(A: Any, rows: int, cols: int, j: int) -> float:
    s = 0.0
    for r in range(rows):
        s += A[r * cols + j] * A[r * cols + j]
    return math.sqrt(s)


@njit(**_JIT)
def _householder(J: Any, k: int, m: int, H: Any, Hv: Any) -> None:
    """J = Q R (k, m; k >= m), Householder: H (k, m) <- R in its top m rows (what lies below
    is rounding), Hv (k, m) <- the reflectors' vectors (zero above the diagonal)."""
    for i in range(k * m):
        H[i] = J[i]
    for j in range(m):
        nrm = 0.0
        for i in range(j, k):
            nrm += H[i * m + j] * H[i * m + j]
        nrm = math.sqrt(nrm)
        alpha = -nrm if H[j * m + j] >= 0.0 else nrm
        vv = 0.0
        for i in range(k):
            v = 0.0 if i < j else H[i * m + j]
            if i == j:
                v -= alpha
            Hv[i * m + j] = v
            vv += v * v
        if vv == 0.0:
            continue
        tv = 2.0 / vv
        for col in range(j, m):
            d = 0.0
            for i in range(j, k):
                d += Hv[i * m + j] * H[i * m + col]
            f = d * tv
            for i in range(j, k):
                H[i * m + col] -= f * Hv[i * m + j]


@njit(**_JIT)
def _null_z(Hv: Any, k: int, m: int, Z: Any) -> None:
    """Z (k, k - m): an orthonormal basis of null(J^T), the last columns of the complete Q of
    J = Q R from its reflectors Hv (:func:`_householder`; J of rank m)."""
    r = k - m
    for i in range(k):
        for col in range(r):
            Z[i * r + col] = 1.0 if i == m + col else 0.0
    for j in range(m - 1, -1, -1):
        vv = 0.0
        for i in range(j, k):
            vv += Hv[i * m + j] * Hv[i * m + j]
        if vv == 0.0:
            continue
        tv = 2.0 / vv
        for col in range(r):
            d = 0.0
            for i in range(j, k):
                d += Hv[i * m + j] * Z[i * r + col]
            f = d * tv
            for i in range(j, k):
                Z[i * r + col] -= f * Hv[i * m + j]


@njit(**_JIT)
def _norm2(MB: Any, rows: int, cols: int, G: Any, v: Any, w: Any) -> float:
    """||MB||_2 (rows, cols) by a power iteration on MB^T MB (G (cols, cols), v, w (cols,)
    scratch): the scale of the posture's cut-off, to 1e-9 (a threshold, no more)."""
    for i in range(cols):
        for j in range(cols):
            s = 0.0
            for r in range(rows):
                s += MB[r * cols + i] * MB[r * cols + j]
            G[i * cols + j] = s
    for i in range(cols):
        v[i] = 1.0
    lam = 0.0
    for _ in range(200):
        s = 0.0
        for i in range(cols):
            t = 0.0
            for j in range(cols):
                t += G[i * cols + j] * v[j]
            w[i] = t
            s += t * t
        nrm = math.sqrt(s)
        if not nrm > 0.0:
            return 0.0
        for i in range(cols):
            v[i] = w[i] / nrm
        if abs(nrm - lam) <= 1e-12 * nrm:
            lam = nrm
            break
        lam = nrm
    return math.sqrt(lam)


@njit(**_JIT)
def _project(A: Any, rows: int, cols: int, m: int, Jbar: Any, J3: Any, axes: Any,
             t: Any) -> None:
    """A (rows = nv, cols) <- Nn A, Nn = I - Jbar Jx (never formed); t: scratch (3,)."""
    nv = rows
    for b in range(cols):
        for a in range(m):
            acc = 0.0
            ra = axes[a] * nv
            for q in range(nv):
                acc += J3[ra + q] * A[q * cols + b]
            t[a] = acc
        for q in range(nv):
            acc = 0.0
            for a in range(m):
                acc += Jbar[q * m + a] * t[a]
            A[q * cols + b] -= acc


@njit(**_JIT)
def _mat_z(MB: Any, Z: Any, nv: int, k: int, r: int, out: Any) -> None:
    """out (nv, r) = MB (nv, k) Z (k, r) (each entry summed over k in order)."""
    for q in range(nv):
        for b in range(r):
            out[q * r + b] = 0.0
        for a in range(k):
            mq = MB[q * k + a]
            for b in range(r):
                out[q * r + b] += mq * Z[a * r + b]


@njit(**_JIT)
def _qr_solve(A: Any, rows: int, cols: int, b: Any, Hs: Any, Ri: Any, y: Any) -> float:
    """y (cols,) = the least squares of A y = b (A (rows, cols), rows >= cols, Householder
    QR; A and b are overwritten, Hs (rows, cols) and Ri (cols, cols) scratch); returns a
    lower bound on A's smallest singular value, 1 / ||R^-1||_F (0 where R is singular).
    y = R^-1 (Q^T b)[:cols], with the R^-1 the bound needs."""
    for j in range(cols):
        nrm = 0.0
        for i in range(j, rows):
            nrm += A[i * cols + j] * A[i * cols + j]
        nrm = math.sqrt(nrm)
        alpha = -nrm if A[j * cols + j] >= 0.0 else nrm
        vv = 0.0
        for i in range(j, rows):
            v = A[i * cols + j]
            if i == j:
                v -= alpha
            Hs[i * cols + j] = v
            vv += v * v
        if vv == 0.0:
            continue
        tv = 2.0 / vv
        for c2 in range(j, cols):
            d = 0.0
            for i in range(j, rows):
                d += Hs[i * cols + j] * A[i * cols + c2]
            f = d * tv
            for i in range(j, rows):
                A[i * cols + c2] -= f * Hs[i * cols + j]
        d = 0.0
        for i in range(j, rows):
            d += Hs[i * cols + j] * b[i]
        f = d * tv
        for i in range(j, rows):
            b[i] -= f * Hs[i * cols + j]
    for j in range(cols):
        if A[j * cols + j] == 0.0:
            return 0.0
    fr = 0.0
    for i in range(cols - 1, -1, -1):  # R^-1 row by row, bottom up (upper triangular)
        di = 1.0 / A[i * cols + i]
        for c2 in range(i):
            Ri[i * cols + c2] = 0.0
        Ri[i * cols + i] = di
        fr += di * di
        for c2 in range(i + 1, cols):
            s = 0.0
            for q in range(i + 1, c2 + 1):
                s += A[i * cols + q] * Ri[q * cols + c2]
            v = -s * di
            Ri[i * cols + c2] = v
            fr += v * v
    for i in range(cols):
        s = 0.0
        for q in range(i, cols):
            s += Ri[i * cols + q] * b[q]
        y[i] = s
    return 1.0 / math.sqrt(fr)


@njit(**_JIT)
def _posture_square(nv: int, k: int, m: int, acts: Any, nnz: Any, radr: Any, colind: Any,
                    B: Any, hl: Any, Mq: Any, Minv: Any, JM: Any, Lam: Any, J3: Any,
                    axes: Any, bq: Any, tau: Any, e: Any, qv: Any, om: float, h: Any,
                    cw: Any, zy: Any) -> bool:
    """The posture's Z y (zy, (k,)) without Z, where B^T D (nv, k) is square and invertible
    with one motor on each dof (k = nv, each driven actuator's moment one nonzero, on a dof
    of its own, each motor told healthy or weak: D > 0); False (nothing done) elsewhere, or
    where the bound below does not clear the loop's cut-off.

    There lhs = Minv B^T D Z (nv, r) spans ker(Jx): Jx lhs = 0 ((D J_u)^T Z = Lam Jx lhs
    = 0) and its rank is r = nv - m (B^T D Z is injective). The loop's rhs = Nn rhs0
    (Nn = I - Jbar Jx, rhs0 = a_post + Minv (b_q - B^T D u)) lies in ker(Jx) too
    (Jx Nn = 0), so its least squares is exact, lhs y = rhs, and
    Z y = (B^T D)^-1 M_q Nn rhs0 = (B^T D)^-1 Nn^T h, h = M_q a_post + b_q - B^T D u,
    Nn^T h = h - Jx^T Lam (JM h): the dynamically consistent null-space torque of the joint
    PD, the loop's y to rounding. The loop keeps every direction where lhs's singular values
    exceed 1e-9 ||Minv B^T D||_2; sigma_min(lhs) >= sigma_min(B^T D) / ||M_q||_2 and
    ||Minv B^T D||_2 <= ||Minv||_2 sigma_max(B^T D), and ||.||_2 <= the trace of an SPD
    matrix, so tr(M_q) tr(Minv) max|b| < 1e8 min|b| (b: B^T D's nonzeros) is kept to it.

    Scratch: h (nv,), cw (2m,); zy (k = nv,) is written (a_post, then Z y) only where this
    returns True."""
    if k != nv:
        return False
    bmax = 0.0
    bmin = math.inf
    for a in range(k):
        row = acts[a]
        if nnz[row] != 1 or not hl[2 * k + a] > 0.0:
            return False
        la = colind[radr[row]]
        for b in range(a):
            if colind[radr[acts[b]]] == la:
                return False
        ba = abs(B[a * nv + la] * hl[2 * k + a])
        bmax = max(bmax, ba)
        bmin = min(bmin, ba)
    trm = 0.0
    tri = 0.0
    for q in range(nv):
        trm += Mq[q * nv + q]
        tri += Minv[q * nv + q]
    if not trm * tri * bmax < 1e8 * bmin:
        return False
    for s2 in range(nv):  # a_post, once (in zy: written last, from h and cw only)
        zy[s2] = om * om * e[s2] - 2.0 * om * qv[s2]
    for q in range(nv):  # h = M_q a_post + b_q - B^T D u
        acc = 0.0
        for s2 in range(nv):
            acc += Mq[q * nv + s2] * zy[s2]
        h[q] = acc + bq[q]
    for a in range(k):
        la = colind[radr[acts[a]]]
        h[la] -= B[a * nv + la] * hl[2 * k + a] * tau[a]
    for a in range(m):  # JM h, then Lam (JM h)
        acc = 0.0
        for q in range(nv):
            acc += JM[a * nv + q] * h[q]
        cw[a] = acc
    for a in range(m):
        acc = 0.0
        for b in range(m):
            acc += Lam[a * m + b] * cw[b]
        cw[m + a] = acc
    for a in range(k):  # Z y = (B^T D)^-1 (h - Jx^T Lam JM h)
        la = colind[radr[acts[a]]]
        acc = 0.0
        for b in range(m):
            acc += J3[axes[b] * nv + la] * cw[m + b]
        zy[a] = (h[la] - acc) / (B[a * nv + la] * hl[2 * k + a])
    return True


@njit(**_JIT)
def _det_unsettle(da: Any, g_age: int, g_nage: int, g_r: int, g_ring: int, g_thr: int,
                  ndof: int, cap: int, cnt: int, hlen: int, nlags: int, lag0: int, lag1: int,
                  lmem: float) -> int:
    """``ArmDetector._unsettle`` on the new ages ``da[g_nage:]``: a row not at its limit
    whose last age was in the memory's last settling time [lag1, lmem] goes back to lag1
    unless its own change over every lag the history holds (``hlen``: 0 where the test does
    not run) is within one threshold (fault_detect_nd, "A joint at its limit"); returns the
    rows held now (age <= lmem)."""
    nheld = 0
    for j in range(ndof):
        old = da[g_age + j]
        if da[g_nage + j] != 0.0 and old >= float(lag1) and old <= lmem:
            ok = hlen > 0
            for li in range(nlags):
                if not ok:
                    break
                lag = lag0 if li == 0 else lag1
                if hlen <= lag:
                    break
                slot = ((cnt - 1 - lag) % cap) * ndof
                dj = (da[g_r + j] - da[g_ring + slot + j]) / da[g_thr + li * ndof + j]
                if not abs(dj) <= 1.0:
                    ok = False
            if not ok:
                da[g_nage + j] = float(lag1)
        if da[g_nage + j] <= lmem:
            nheld += 1
    return nheld


@njit(**_JIT)
def _det_fit(da: Any, i: int, nv: int, k: int, ndof: int, cap: int, cnt: int, lsel: int,
             nmax: float, lag0: int, lag1: int, dofs: Any, Mq: Any, Minv: Any, B: Any,
             hl: Any, g_thr: int, g_ring: int, g_r: int, g_nc: int, g_c: int, g_w1: int, g_hd: int,
             g_rest: int, g_idx: int, g_dr: int, g_keys: int, kc: int, confirm: int,
             fit_tol: float, margin: float, cut: float, nheld: int, g_nage: int,
             lmem: float, cut_o: float = 0.0) -> bool:
    """``ArmDetector.check``'s fit on a sample whose test has failed for its persistence:
    True where the sample ends in a declaration or a change not yet reported (Python's: its
    event), else the counters' new run and run_j set among the sample's new counters (the
    sample is the kernel's).
    dr is the chosen lag's scaled change, the motors' directions h_j = (Minv B_j^T) M_q on
    the dofs (arm_loop._motor_directions), the motors told dead left out; unique as the
    check's: the only consistent motor, twice as good as the next, or, where the test held
    over the long lag before (calm, ``da[g_c + 5]``), the only one within the healthy rest
    max(FIT_TOL |dr|, 1) + cut, twice as good as the next (fault_detect_nd, "The healthy
    rest"); ``cut`` the tested
    lag's leak allowance (0 without one, ArmDetector.check's ``allow``): a fit may leave that
    much more, and ``nmax`` is then |dr| - cut. ``nheld`` rows are held (their joint seen at
    its limit: ``da[g_nage + j] <= lmem``): dropped from dr and every h_j, and a motor with at
    most FIT_TOL of its h_j / thr left on the other rows fitted but never declared
    (fault_detect_nd, "A joint at its limit"). A unique motor is declared only where the
    other lag, if the history holds it and its change exceeds the margin (less its allowance
    ``cut_o``), is fitted by it within max(FIT_TOL |dr_o|, 1) + cut_o (ArmDetector._step_off,
    fault_detect_nd "A loss is a step")."""
    lag = lag0 if lsel == 0 else lag1
    slot = ((cnt - 1 - lag) % cap) * ndof
    for j in range(ndof):
        da[g_dr + j] = (da[g_r + j] - da[g_ring + slot + j]) / da[g_thr + lsel * ndof + j]
        if nheld > 0 and da[g_nage + j] <= lmem:
            da[g_dr + j] = 0.0
    nr = 0
    for a in range(k):
        if hl[2 * k + a] == 0.0:  # excluded: told dead
            continue
        for q in range(nv):  # g = Minv B_a^T
            acc = 0.0
            for q2 in range(nv):
                acc += Minv[q * nv + q2] * B[a * nv + q2]
            da[g_w1 + q] = acc
        gg = 0.0
        gd = 0.0
        for j in range(ndof):  # h_j / thr on the dofs, and its products
            acc = 0.0
            for q in range(nv):
                acc += da[g_w1 + q] * Mq[q * nv + dofs[j]]
            da[g_hd + j] = acc / da[g_thr + lsel * ndof + j]
        if nheld > 0:  # the held rows dropped
            for j in range(ndof):
                if da[g_nage + j] <= lmem:
                    da[g_hd + j] = 0.0
        for j in range(ndof):
            gj = da[g_hd + j]
            gg += gj * gj
            gd += gj * da[g_dr + j]
        if gg <= 0.0:
            continue
        alpha = gd / gg
        rr = 0.0
        for j in range(ndof):
            e = da[g_dr + j] - alpha * da[g_hd + j]
            rr += e * e
        rr = math.sqrt(rr)
        # insertion by (rest, motor), as Python's sort of (rest, j, alpha)
        p = nr
        while p > 0 and da[g_rest + p - 1] > rr:
            da[g_rest + p] = da[g_rest + p - 1]
            da[g_idx + p] = da[g_idx + p - 1]
            p -= 1
        da[g_rest + p] = rr
        da[g_idx + p] = float(a)
        nr += 1
    nok = 0
    nhr = 0  # within the healthy rest (fault_detect_nd.HEALTHY_REST, the test's own 1)
    hr = max(fit_tol * nmax, 1.0) + cut  # (ArmDetector.check's tol)
    for p in range(nr):
        if da[g_rest + p] <= fit_tol * nmax + cut:
            nok += 1
        if da[g_rest + p] <= hr:
            nhr += 1
    # the consistent motors come first in the order (their rests are the smallest)
    unique = nok == 1 and (nr == 1 or da[g_rest + 1] > 2.0 * da[g_rest])
    if da[g_c + 5] >= lag1:  # the test held over the long lag before: the healthy rest
        unique = unique or (nhr == 1 and (nr == 1 or da[g_rest + 1] > 2.0 * da[g_rest]))
    if unique and nheld > 0:  # the motor unobservable on the rows left: held, not declared
        a = int(da[g_idx])
        for q in range(nv):
            acc = 0.0
            for q2 in range(nv):
                acc += Minv[q * nv + q2] * B[a * nv + q2]
            da[g_w1 + q] = acc
        whole = 0.0
        gg = 0.0
        for j in range(ndof):
            acc = 0.0
            for q in range(nv):
                acc += da[g_w1 + q] * Mq[q * nv + dofs[j]]
            gj = acc / da[g_thr + lsel * ndof + j]
            whole += gj * gj
            if da[g_nage + j] > lmem:
                gg += gj * gj
        if gg <= fit_tol * fit_tol * whole:
            unique = False
    if unique and lag1 != lag0 and min(cnt, cap) > (lag0 if lsel == 1 else lag1):
        # ArmDetector._step_off: the other lag's change, if past the margin, fitted by the
        # same motor within max(FIT_TOL |dr|, 1) + its allowance cut_o (a loss is a step)
        lo = 1 - lsel
        lag_o = lag0 if lo == 0 else lag1
        slot = ((cnt - 1 - lag_o) % cap) * ndof
        a = int(da[g_idx])
        for q in range(nv):
            acc = 0.0
            for q2 in range(nv):
                acc += Minv[q * nv + q2] * B[a * nv + q2]
            da[g_w1 + q] = acc
        dd = 0.0
        gg = 0.0
        gd = 0.0
        for j in range(ndof):  # d_o in g_dr's place is not needed: h_j / thr_o in g_hd
            th = da[g_thr + lo * ndof + j]
            acc = 0.0
            for q in range(nv):
                acc += da[g_w1 + q] * Mq[q * nv + dofs[j]]
            dj = (da[g_r + j] - da[g_ring + slot + j]) / th
            gj = acc / th
            if nheld > 0 and da[g_nage + j] <= lmem:
                dj = 0.0
                gj = 0.0
            da[g_hd + j] = gj
            dd += dj * dj
            gg += gj * gj
            gd += gj * dj
        no = math.sqrt(dd) - cut_o
        if no >= margin and gg > 0.0:
            alpha = gd / gg
            rr = 0.0
            for j in range(ndof):
                dj = (da[g_r + j] - da[g_ring + slot + j]) / da[g_thr + lo * ndof + j]
                if nheld > 0 and da[g_nage + j] <= lmem:
                    dj = 0.0
                e = dj - alpha * da[g_hd + j]
                rr += e * e
            if math.sqrt(rr) > max(fit_tol * no, 1.0) + cut_o:
                unique = False
    run, run_j = da[g_c + 2], da[g_c + 3]
    if nmax < margin:
        jj = da[g_idx] if unique else -1.0
        run = run + 1.0 if (jj >= 0.0 and jj == run_j) else (1.0 if jj >= 0.0 else 0.0)
        run_j = jj
        if run < confirm:
            da[g_nc + 2] = run
            da[g_nc + 4] = run_j
            return False
    if unique:
        return True
    for key in range(int(da[g_keys])):  # a change already reported: nothing new
        at = g_keys + 1 + key * (k + 1)
        if int(da[at]) != nok:
            continue
        same = True
        for p in range(nok):
            if da[at + 1 + p] != da[g_idx + p]:
                same = False
        if same:
            da[g_nc + 2] = run
            da[g_nc + 4] = run_j
            return False
    return True


@njit(**_JIT)
def _fm_layer(ndof: int, dofs: Any, m: int, Jbar: Any, w: Any, u: Any, prm: Any, o_fl: int,
              o_damp: int, veps: float, fnom: Any, A3: Any, bl2: float) -> float:
    """:func:`_fm_cover` under the boundary layer (law_nd: the mismatch's smooth cover): fnom
    (m,) <- the nominal force F^T (fl tanh(F u / v_eps) + b F u); returns sum_f fl (1 -
    |tanh(F u / v_eps)|) g tanh(g / e_f), g = F_f w, e_f = 2 |P21| eps |Lam^-1 F_f^T| (law_nd
    _layer_widths; Lam^-1 = A3), 0 where e_f = 0."""
    for b in range(m):
        fnom[b] = 0.0
    cover = 0.0
    for j in range(ndof):
        dof = dofs[j]
        flj = prm[o_fl + dof]
        bj = prm[o_damp + dof]
        if not (flj > 0.0 or bj > 0.0):
            continue
        vq = 0.0
        gq = 0.0
        for b in range(m):
            vq += Jbar[dof * m + b] * u[b]
            gq += Jbar[dof * m + b] * w[b]
        tq = math.tanh(vq / veps)
        force = flj * tq + bj * vq
        for b in range(m):
            fnom[b] += Jbar[dof * m + b] * force
        e2 = 0.0
        for a in range(m):
            acc = 0.0
            for b in range(m):
                acc += A3[a * m + b] * Jbar[dof * m + b]
            e2 += acc * acc
        eq = bl2 * math.sqrt(e2)
        smooth = gq * math.tanh(gq / eq) if eq > 0.0 else 0.0
        cover += (flj * (1.0 - abs(tq))) * smooth
    return cover


@njit(**_JIT)
def _gov_advance(gv: Any, GL: Any, dt: float) -> None:
    """One step of the governed reference's timing (governor._Timing._advance, term by term:
    the same bits): the clipped share's mean, the rate's integral law and its bounds, the
    trapezoid s' = r clamped to s <= t; its (s, r, r', c) into GL's row."""
    n = int(gv[_GVS.i]) + 1
    t = n * dt
    over = 1.0 if gv[_GVS.over] != 0.0 else 0.0
    cs = gv[_GVS.c]
    cs += (dt / gv[_GVS.tau]) * (over - cs)
    lag = (n - 1) * dt - gv[_GVS.s]
    if lag <= 0.0:
        ceiling = 1.0
    else:
        ceiling = 1.0 + math.sqrt(2.0 * gv[_GVS.decel] * lag)
        rmax = gv[_GVS.rmax]
        ceiling = ceiling if ceiling < rmax else rmax  # min(GOV_R_MAX, ...)
    r0 = gv[_GVS.r]
    r = r0 + dt * gv[_GVS.gain] * (gv[_GVS.target] - cs)
    rmin = gv[_GVS.rmin]
    r = rmin if r < rmin else (ceiling if r > ceiling else r)
    if r == 1.0 and r0 == 1.0 and lag == 0.0:
        sn = t  # on the given timing: the grid's t itself
    else:
        sn = gv[_GVS.s] + 0.5 * dt * (r0 + r)
        if sn > t:
            sn = t
    gv[_GVS.i] = float(n)
    gv[_GVS.s] = sn
    gv[_GVS.r] = r
    gv[_GVS.rd] = (r - r0) / dt
    gv[_GVS.c] = cs
    GL[4 * n] = sn
    GL[4 * n + 1] = r
    GL[4 * n + 2] = gv[_GVS.rd]
    GL[4 * n + 3] = cs


@njit(**_JIT)
def _gov_own_row(gv: Any, gvb: int, ref: Any, rr: int, m: int) -> None:
    """The governed row (x_d, xdot_d, xddot_d) of a planar path at the timing's s, r, r'
    (TimeScaledND.__call__ over arm_loop's planar embedding, (x, y[, 0]), element by element
    the same operations), x_d moved to x_start, into ref[rr:rr + 3m]."""
    x, y, vx, vy, ax, ay = _gov_path(_at(gvb, _GVS.gp), gv[_GVS.s])
    r = gv[_GVS.r]
    rd = gv[_GVS.rd]
    az = 0.0
    vz = 0.0
    if r != 1.0 or rd != 0.0:
        ax = ax * (r * r) + vx * rd
        ay = ay * (r * r) + vy * rd
        az = az * (r * r) + vz * rd
        vx = vx * r
        vy = vy * r
        vz = vz * r
    ref[rr] = x + gv[_GVS.xs0]
    ref[rr + 1] = y + gv[_GVS.xs1]
    ref[rr + m] = vx
    ref[rr + m + 1] = vy
    ref[rr + 2 * m] = ax
    ref[rr + 2 * m + 1] = ay
    if m == 3:
        ref[rr + 2] = 0.0 + gv[_GVS.xs2]
        ref[rr + m + 2] = vz
        ref[rr + 2 * m + 2] = az


@njit(**_JIT)
def _other_force(fact: int, cm: int, cd: int, no: int, oth: Any, nnz: Any, radr: Any,
                 colind: Any, mom: Any, af: Any, ofs: Any, bq: Any, nv: int) -> None:
    """b_q -= the joint force of the actuators the law does not drive (MjcfRobot
    _other_force: mj_fwdActuation on the controller's data, their ctrl as the loop leaves
    it, B_o^T f_o over their sparse moment rows)."""
    _call2(fact, cm, cd)
    for q in range(nv):
        ofs[q] = 0.0
    for j in range(no):
        row = oth[j]
        ra = radr[row]
        fo = af[row]
        for l2 in range(nnz[row]):
            ofs[colind[ra + l2]] += mom[ra + l2] * fo
    for q in range(nv):
        bq[q] = bq[q] - ofs[q]


@njit(**_JIT)
def _loop_reduce(fjac: int, fjacd: int, cm: int, cd: int, lpa: Any, nl: int, lsb: int,
                 nv: int, Mq: Any, Minv: Any, J3: Any, jdq: Any, qv: Any, site_x: Any,
                 xpos: Any, xmat: Any) -> bool:
    """MjcfRobot.state's closed chain (module docstring of robots/mjcf.py): J_c and Jdot_c qd
    of the connect loops at the controller's data, Nc = null(J_c) from a one-sided Jacobi
    SVD (numpy's rank rule: singular values above max(max(3L, nv) eps s_max, 1e-12)),
    Minv <- Minv_c = Nc (Nc^T M_q Nc)^-1 Nc^T and jdq (3,) += Jx qdd_c, qdd_c = (I - Minv_c
    M_q) q0 with q0 = -J_c^+ Jdot_c qd: the loops' centripetal term, equal to the loop's
    -Minv J_c^T (J_c Minv J_c^T)^+ Jdot_c qd (both solve J_c qdd = -Jdot_c qd in least
    squares, M-orthogonally to null(J_c)). False (Python's sample) where a singular value
    lies near the rank's cut (kept below 1e-4 s_max, cut above a tenth of the cut: the two
    rank rules could disagree there) or the reduced inertia is not positive definite."""
    o = _loop_offsets(nv, nl)
    ls = _f64p(lsb)
    oJc, ojd, oAV, oV, oNc, oNMN, oLr, oRi, oMN, oq0, oMq0, ojp, ojpd, opt, okeep, _ = o
    L3 = 3 * nl
    for a in range(L3 * nv):
        ls[oJc + a] = 0.0
    for a in range(L3):
        ls[ojd + a] = 0.0
    for lo in range(nl):
        for side in range(2):
            b = int(lpa[10 * lo + side])
            if b == 0:
                continue
            st = int(lpa[10 * lo + 2 + side])
            sgn = 1.0 if side == 0 else -1.0
            an = 10 * lo + 4 + 3 * side
            for d3 in range(3):
                if st >= 0:
                    ls[opt + d3] = site_x[3 * st + d3]
                else:
                    ls[opt + d3] = xpos[3 * b + d3] + (
                        xmat[9 * b + 3 * d3] * lpa[an] + xmat[9 * b + 3 * d3 + 1] * lpa[an + 1]
                        + xmat[9 * b + 3 * d3 + 2] * lpa[an + 2])
            _call_jac(fjac, cm, cd, lsb + 8 * ojp, 0, lsb + 8 * opt, b)
            _call_jac(fjacd, cm, cd, lsb + 8 * ojpd, 0, lsb + 8 * opt, b)
            for d3 in range(3):
                row = (3 * lo + d3) * nv
                acc = 0.0
                for q in range(nv):
                    ls[oJc + row + q] += sgn * ls[ojp + d3 * nv + q]
                    acc += ls[ojpd + d3 * nv + q] * qv[q]
                ls[ojd + 3 * lo + d3] += sgn * acc
    for a in range(L3 * nv):
        ls[oAV + a] = ls[oJc + a]
    _jacobi(ls, oAV, L3, nv, ls, oV, True)
    smax = 0.0
    for j in range(nv):
        ls[okeep + j] = _col_norm(_at(lsb, oAV), L3, nv, j)
        smax = max(smax, ls[okeep + j])
    cut = max(float(max(L3, nv)) * 2.220446049250313e-16 * smax, 1e-12)
    r = 0
    for j in range(nv):
        sj = ls[okeep + j]
        if sj > cut:
            if sj < 1e-4 * smax:
                return False
        elif sj > 0.1 * cut:
            return False
        else:
            for q in range(nv):  # the null column j of V: Nc's column r
                ls[oNc + q * nv + r] = ls[oV + q * nv + j]
            r += 1
    if r == 0:
        return False
    for q in range(nv):  # M_q Nc (nv, r)
        for b in range(r):
            acc = 0.0
            for q2 in range(nv):
                acc += Mq[q * nv + q2] * ls[oNc + q2 * nv + b]
            ls[oMN + q * nv + b] = acc
    for a in range(r):  # Nc^T M_q Nc (r, r), packed r x r
        for b in range(r):
            acc = 0.0
            for q in range(nv):
                acc += ls[oNc + q * nv + a] * ls[oMN + q * nv + b]
            ls[oNMN + a * r + b] = acc
    if not _chol(_at(lsb, oNMN), _at(lsb, oLr), r):
        return False
    _chol_inv(_at(lsb, oLr), r, _at(lsb, oRi))
    for q in range(nv):  # Minv_c = Nc Ri Nc^T
        for q2 in range(q + 1):
            acc = 0.0
            for a in range(r):
                t2 = 0.0
                for b in range(r):
                    t2 += ls[oRi + a * r + b] * ls[oNc + q2 * nv + b]
                acc += ls[oNc + q * nv + a] * t2
            Minv[q * nv + q2] = acc
            Minv[q2 * nv + q] = acc
    for q in range(nv):  # q0 = -sum over the kept columns of V_j (AV_j . jd) / s_j^2
        ls[oq0 + q] = 0.0
    for j in range(nv):
        sj = ls[okeep + j]
        if not sj > cut:
            continue
        d = 0.0
        for a in range(L3):
            d += ls[oAV + a * nv + j] * ls[ojd + a]
        f = d / (sj * sj)
        for q in range(nv):
            ls[oq0 + q] -= ls[oV + q * nv + j] * f
    for q in range(nv):  # M_q q0
        acc = 0.0
        for q2 in range(nv):
            acc += Mq[q * nv + q2] * ls[oq0 + q2]
        ls[oMq0 + q] = acc
    for q in range(nv):  # qdd_c = q0 - Minv_c M_q q0 (into Mq0's slot, row by row after)
        acc = 0.0
        for q2 in range(nv):
            acc += Minv[q * nv + q2] * ls[oMq0 + q2]
        ls[ojp + q] = ls[oq0 + q] - acc  # (the point Jacobian's slot is free now)
    for d3 in range(3):  # jdq += Jx qdd_c
        acc = 0.0
        for q in range(nv):
            acc += J3[d3 * nv + q] * ls[ojp + q]
        jdq[d3] = acc + jdq[d3]
    return True


P, I, F = c.AP, c.AI, c.AF  # slot numbers, frozen into the code


@njit(**_JIT)
def _inv_small(A: Any, W: Any, n: int, out: Any) -> bool:
    """out = A^-1 (n, n) by Gauss-Jordan elimination with partial pivoting on W (a copy of
    A); False where a pivot is zero (numpy's inv raises there)."""
    for a in range(n * n):
        W[a] = A[a]
        out[a] = 0.0
    for a in range(n):
        out[a * n + a] = 1.0
    for col in range(n):
        piv, best = col, abs(W[col * n + col])
        for r in range(col + 1, n):
            if abs(W[r * n + col]) > best:
                piv, best = r, abs(W[r * n + col])
        if not best > 0.0:
            return False
        if piv != col:
            for b in range(n):
                W[col * n + b], W[piv * n + b] = W[piv * n + b], W[col * n + b]
                out[col * n + b], out[piv * n + b] = out[piv * n + b], out[col * n + b]
        dinv = 1.0 / W[col * n + col]
        for b in range(n):
            W[col * n + b] *= dinv
            out[col * n + b] *= dinv
        for r in range(n):
            if r != col:
                f = W[r * n + col]
                if f != 0.0:
                    for b in range(n):
                        W[r * n + b] -= f * W[col * n + b]
                        out[r * n + b] -= f * out[col * n + b]
    return True


@njit(**_JIT)
def _peer_bias(pcb: int, o_v: int, sgn: float, o_out: int, fvel: int, fjacd: int, sm: int,
               sh: int, s_qvel: Any, s_bias: Any, s_pass: Any, nv: int, m: int, dofs: Any,
               axes: Any, Jbar: Any, Lam: Any, p3addr: int, body: int,
               passive: bool) -> None:
    """One readout of christoffel_nd on the shadow (its qpos set, mj_fwdPosition run):
    qvel = S (sgn v) on the mechanism's m dofs (0 elsewhere), mj_fwdVelocity, and the task
    bias Jbar^T (qfrc_bias - qfrc_passive) - Lambda Jdot qdot (MjcfRobot.state's, at the
    readout's q: the kernel's Jbar, Lambda; without ``passive`` the passive force left out)
    into pc[o_out:o_out + m]; v = pc[o_v:o_v + m] (o_v < 0: v = 0)."""
    o = _peer_offsets(m, nv)
    pc = _f64p(pcb)
    o_S, o_jd, o_bq = o[5], o[13], o[14]
    for q in range(nv):
        s_qvel[q] = 0.0
    if o_v >= 0:
        for j in range(m):
            acc = 0.0
            for b in range(m):
                acc += pc[o_S + j * m + b] * (sgn * pc[o_v + b])
            s_qvel[dofs[j]] = acc
    _call2(fvel, sm, sh)
    _call_jac(fjacd, sm, sh, pcb + 8 * o_jd, 0, p3addr, body)
    for q in range(nv):
        pc[o_bq + q] = s_bias[q] - s_pass[q] if passive else s_bias[q]
    for b in range(m):
        acc = 0.0
        for q in range(nv):
            acc += Jbar[q * m + b] * pc[o_bq + q]
        acc2 = 0.0
        for a in range(m):
            ra = axes[a] * nv
            jv = 0.0
            for q in range(nv):
                jv += pc[o_jd + ra + q] * s_qvel[q]
            acc2 += Lam[b * m + a] * jv
        pc[o_out + b] = acc - acc2


@njit(**_JIT)
def _peer_quad(pcb: int, o_v: int, o_out: int, fvel: int, fjacd: int, sm: int, sh: int,
               s_qvel: Any, s_bias: Any, s_pass: Any, nv: int, m: int, dofs: Any, axes: Any,
               Jbar: Any, Lam: Any, p3addr: int, body: int) -> None:
    """christoffel_nd's quad(v) = ((-2 b0 + bias(v)) + bias(-v)) / 2 into pc[o_out:]."""
    o = _peer_offsets(m, nv)
    pc = _f64p(pcb)
    o_b0, o_bt = o[7], o[8]
    for b in range(m):
        pc[o_out + b] = -2.0 * pc[o_b0 + b]
    for sgn in (1.0, -1.0):
        _peer_bias(pcb, o_v, sgn, o_bt, fvel, fjacd, sm, sh, s_qvel, s_bias, s_pass, nv, m,
                   dofs, axes, Jbar, Lam, p3addr, body, True)
        for b in range(m):
            pc[o_out + b] = pc[o_out + b] + pc[o_bt + b]
    for b in range(m):
        pc[o_out + b] = 0.5 * pc[o_out + b]


@njit(**_JIT)
def _peer_coriolis(pcb: int, fpos: int, fvel: int, fjacd: int, sm: int, sh: int, s_qpos: Any,
                   c_qpos: Any, nq: int, s_qvel: Any, s_bias: Any, s_pass: Any, nv: int,
                   m: int, dofs: Any, axes: Any, J3: Any, Jbar: Any, Lam: Any, xd: Any,
                   p3addr: int, body: int, half: bool, cp: int, Xv: Any) -> bool:
    """C_cor(x, xdot) y (m,) into pc's cy, y = X2 (PD+, cp 1) or s = X2 + omega X1
    (Slotine-Li) into pc's sv, xdot the sensed task velocity, at the controller's qpos
    copied into the shadow; S = Jx[:, dofs]^-1 (qdot = S xdot on a serial arm of m dofs).
    ``half``: C_cor y = B(y, xdot), B the symmetric form of Q(v) = bias(v) - bias(0), by
    polarization from two readouts of the bias without the passive force (qfrc_bias and
    Jdot qdot are exactly quadratic in qdot past gravity): (bias(z + xdot) - bias(z -
    xdot)) / (4 alpha), z = alpha y, alpha = |xdot| / |y| (C_cor y = 0 where either is 0).
    Else christoffel_nd's symbols c from its 1 + m (m + 1) readouts in +-v pairs and
    coriolis_nd's C_cor = c . xdot (pc's cc), then C_cor y. False where Jx[:, dofs] is
    singular."""
    o = _peer_offsets(m, nv)
    pc = _f64p(pcb)
    o_S, o_Sw, o_b0, o_bt, o_qs, o_dg, o_cs, o_cc, o_sv, o_F, o_cy = o[5], o[6], o[7], o[8], \
        o[9], o[10], o[11], o[12], o[15], o[17], o[18]
    w = pc[o[3]]
    for a in range(m):
        pc[o_sv + a] = Xv[m + a] if cp == 1 else Xv[m + a] + w * Xv[a]
    for a in range(m):  # Jx[:, dofs] into the cc slot (free until C_cor is formed)
        for b in range(m):
            pc[o_cc + a * m + b] = J3[axes[a] * nv + dofs[b]]
    if not _inv_small(_at(pcb, o_cc), _at(pcb, o_Sw), m, _at(pcb, o_S)):
        return False
    for q in range(nq):
        s_qpos[q] = c_qpos[q]
    _call2(fpos, sm, sh)
    if half:
        ny = 0.0
        nx = 0.0
        for a in range(m):
            ny += pc[o_sv + a] * pc[o_sv + a]
            nx += xd[a] * xd[a]
        if not (ny > 0.0 and nx > 0.0):
            for a in range(m):
                pc[o_cy + a] = 0.0
            return True
        al = math.sqrt(nx / ny)
        for a in range(m):  # z + xdot into F, z - xdot into qs (as directions)
            pc[o_F + a] = al * pc[o_sv + a] + xd[a]
            pc[o_qs + a] = al * pc[o_sv + a] - xd[a]
        _peer_bias(pcb, o_F, 1.0, o_bt, fvel, fjacd, sm, sh, s_qvel, s_bias, s_pass, nv, m,
                   dofs, axes, Jbar, Lam, p3addr, body, False)
        for a in range(m):
            pc[o_cy + a] = pc[o_bt + a]
        _peer_bias(pcb, o_qs, 1.0, o_bt, fvel, fjacd, sm, sh, s_qvel, s_bias, s_pass, nv, m,
                   dofs, axes, Jbar, Lam, p3addr, body, False)
        for a in range(m):
            pc[o_cy + a] = (pc[o_cy + a] - pc[o_bt + a]) / (4.0 * al)
        return True
    _peer_bias(pcb, -1, 1.0, o_b0, fvel, fjacd, sm, sh, s_qvel, s_bias, s_pass, nv, m, dofs,
               axes, Jbar, Lam, p3addr, body, True)
    for j in range(m):  # the diagonal: Q(e_j)
        for b in range(m):
            pc[o_F + b] = 1.0 if b == j else 0.0
        _peer_quad(pcb, o_F, o_qs, fvel, fjacd, sm, sh, s_qvel, s_bias, s_pass, nv, m, dofs,
                   axes, Jbar, Lam, p3addr, body)
        for a in range(m):
            pc[o_dg + a * m + j] = pc[o_qs + a]
            pc[o_cs + (a * m + j) * m + j] = pc[o_qs + a]
    for j in range(m):
        for kk in range(j + 1, m):
            for b in range(m):
                pc[o_F + b] = 1.0 if (b == j or b == kk) else 0.0
            _peer_quad(pcb, o_F, o_qs, fvel, fjacd, sm, sh, s_qvel, s_bias, s_pass, nv, m,
                       dofs, axes, Jbar, Lam, p3addr, body)
            for a in range(m):
                v = 0.5 * (pc[o_qs + a] - pc[o_dg + a * m + j] - pc[o_dg + a * m + kk])
                pc[o_cs + (a * m + j) * m + kk] = v
                pc[o_cs + (a * m + kk) * m + j] = v
    for a in range(m):  # C_cor_ij = sum_k c_ijk xdot_k
        for j in range(m):
            acc = 0.0
            for kk in range(m):
                acc += pc[o_cs + (a * m + j) * m + kk] * xd[kk]
            pc[o_cc + a * m + j] = acc
    for a in range(m):  # C_cor y
        acc = 0.0
        for b in range(m):
            acc += pc[o_cc + a * m + b] * pc[o_sv + b]
        pc[o_cy + a] = acc
    return True


@njit(**_JIT)
def _peer_force(pcb: int, cp: int, m: int, nv: int, Xv: Any, ref: Any, rr: int, Lam: Any,
                bias: Any, chat: Any, cdot: Any) -> float:
    """The Coriolis peer's task force F (m,) into pc's F, its Chat' into cdot (m, m) and its
    V (returned), term by term PDPlusND.step (cp 1) and SlotineLiND.step (cp 2: r = qr', cp
    3: r = xdot), C_cor y in pc's cy (_peer_coriolis), X1 = Xv[:m], X2 = Xv[m:]."""
    o = _peer_offsets(m, nv)
    pc = _f64p(pcb)
    o_Kp, o_Kd, o_K, o_om, o_G, o_cy, o_sv, o_rg, o_F = o[0], o[1], o[2], o[3], o[4], o[18], \
        o[15], o[16], o[17]
    V = 0.0
    if cp == 1:  # F = M xdd_d + bias - C_cor X2 - Kp X1 - Kd X2, E = X2 M X2 / 2 + X1 Kp X1 / 2
        for a in range(m):
            t1 = 0.0
            t3 = 0.0
            t4 = 0.0
            for b in range(m):
                t1 += Lam[a * m + b] * ref[rr + 2 * m + b]
                t3 += pc[o_Kp + a * m + b] * Xv[b]
                t4 += pc[o_Kd + a * m + b] * Xv[m + b]
            pc[o_F + a] = (((t1 + bias[a]) - pc[o_cy + a]) - t3) - t4
        e1 = 0.0
        e2 = 0.0
        for a in range(m):
            s1 = 0.0
            s2 = 0.0
            for b in range(m):
                s1 += Lam[a * m + b] * Xv[m + b]
                s2 += pc[o_Kp + a * m + b] * Xv[b]
            e1 += Xv[m + a] * s1
            e2 += Xv[a] * s2
        V = 0.5 * e1 + 0.5 * e2
        for a in range(m * m):
            cdot[a] = 0.0
        return V
    w = pc[o_om]  # Slotine-Li: s = X2 + w X1, qr = xdot_d - w X1, ar = xdd_d - w X2
    for a in range(m):
        pc[o_sv + a] = Xv[m + a] + w * Xv[a]
        if cp == 2:
            pc[o_rg + a] = ref[rr + m + a] - w * Xv[a]
        else:
            pc[o_rg + a] = Xv[m + a] + ref[rr + m + a]
    for a in range(m):  # F = M ar + bias - C_cor s + Chat r - K s
        t1 = 0.0
        t3 = 0.0
        t4 = 0.0
        for b in range(m):
            t1 += Lam[a * m + b] * (ref[rr + 2 * m + b] - w * Xv[m + b])
            t3 += chat[a * m + b] * pc[o_rg + b]
            t4 += pc[o_K + a * m + b] * pc[o_sv + b]
        pc[o_F + a] = (((t1 + bias[a]) - pc[o_cy + a]) + t3) - t4
    for a in range(m):  # Chat' = -(Gamma s) r^T
        acc = 0.0
        for b in range(m):
            acc += pc[o_G + a * m + b] * pc[o_sv + b]
        for b in range(m):
            cdot[a * m + b] = -(acc * pc[o_rg + b])
    e1 = 0.0
    for a in range(m):
        s1 = 0.0
        for b in range(m):
            s1 += Lam[a * m + b] * pc[o_sv + b]
        e1 += pc[o_sv + a] * s1
    return 0.5 * e1


@njit(**_JIT)
def _composite(cdot: Any, Lam: Any, Jbar: Any, kfa: Any, k_nd: int, prm: Any, o_fl: int,
               c_qvel: Any, dofs: Any, u: Any, m: int, ndof: int, gc: float, cv2: float,
               cveps: float) -> None:
    """The composite term of arm_loop (its composite_error and the loop's update): e =
    Lambda d^ - Jbar[dofs]^T tau_nom, tau_nom = -fl tanh(qd / v_eps) at the sensed joint
    velocities, d^ the filter's new d (kfa[k_nd:]); Chat' -= g_c / (v^2 + |u|^2) e u^T, u =
    X2 + xdot_d."""
    uu = 0.0
    for b in range(m):
        uu += u[b] * u[b]
    kc = gc / (cv2 + uu)
    for a in range(m):
        acc = 0.0
        for b in range(m):
            acc += Lam[a * m + b] * kfa[k_nd + b]
        acc2 = 0.0
        for j in range(ndof):
            q = dofs[j]
            acc2 += Jbar[q * m + a] * (-prm[o_fl + q] * math.tanh(c_qvel[q] / cveps))
        ea = acc - acc2
        for b in range(m):
            cdot[a * m + b] = cdot[a * m + b] - kc * (ea * u[b])


_peer_loop_offsets = _jit(pytypes.FunctionType(c.peer_loop_offsets.__code__,
                                               {"peer_offsets": _peer_offsets},
                                               "peer_loop_offsets"))
_gov_phase, _gov_s = _GOV["_phase"], _GOV["_s"]  # governor_compiled's references._phase, _s


@njit(**_JIT)
def _gov_path3(gp: Any, t: float) -> tuple[float, float, float, float, float, float, float,
                                            float, float]:
    """A 3-D path's ``full_nd(t)`` (references_3d: x_d (3) [m], xdot_d (3) [m/s], xddot_d (3)
    [m/s^2]) at its own time t [s], element by element numpy's operations on its arrays
    (the same bits): gp's kind 3 a Circle3 (its numbers R, F, cos TILT, sin TILT: x_d = R (c -
    1) ex + R s e, e = (0, cos, sin)), kind 4 a MinJerk3 (DX, DY, DZ, T)."""
    if gp[0] == 3.0:  # Circle3.full_nd
        th, w, al = _gov_phase(t, gp[2], gp[5])
        cc, s = math.cos(th), math.sin(th)
        R = gp[1]
        e1, e2 = gp[3], gp[4]
        w2 = w * w
        X, Y = R * (cc - 1.0), R * s
        VX, VY = -R * s * w, R * cc * w
        AX, AY = -R * (cc * w2 + s * al), R * (cc * al - s * w2)
        return (X * 1.0 + Y * 0.0, X * 0.0 + Y * e1, X * 0.0 + Y * e2,
                VX * 1.0 + VY * 0.0, VX * 0.0 + VY * e1, VX * 0.0 + VY * e2,
                AX * 1.0 + AY * 0.0, AX * 0.0 + AY * e1, AX * 0.0 + AY * e2)
    T = gp[4]  # MinJerk3.full_nd: D s0, D (s1 / T), D (s2 / (T T))
    s0, s1, s2 = _gov_s(t / T)
    v, a = s1 / T, s2 / (T * T)
    DX, DY, DZ = gp[1], gp[2], gp[3]
    return DX * s0, DY * s0, DZ * s0, DX * v, DY * v, DZ * v, DX * a, DY * a, DZ * a


@njit(**_JIT)
def _gov_own_row3(gv: Any, gvb: int, ref: Any, rr: int) -> None:
    """The governed row of a 3-D path at the timing's s, r, r' (TimeScaledND.__call__:
    p(s), p'(s) r, p''(s) r^2 + p'(s) r', element by element), x_d moved to x_start, into
    ref[rr:rr + 9]."""
    p = _gov_path3(_at(gvb, _GVS.gp), gv[_GVS.s])
    r = gv[_GVS.r]
    rd = gv[_GVS.rd]
    scaled = r != 1.0 or rd != 0.0
    for a in range(3):
        vv = p[3 + a]
        aa = p[6 + a]
        if scaled:
            aa = aa * (r * r) + vv * rd
            vv = vv * r
        ref[rr + a] = p[a] + gv[_GVS.xs0 + a]
        ref[rr + 3 + a] = vv
        ref[rr + 6 + a] = aa


@njit(**_JIT)
def _peer_loop_map(pcb: int, lsb: int, nl: int, nv: int, m: int, J3: Any, axes: Any) -> bool:
    """christoffel_nd's closed-chain velocity map S = Nc (Jx Nc)^-1 (nv, m) into pc's Sc, Nc
    the null-space basis of J_c that _loop_reduce left in ``lsc`` this sample (its columns
    at or below the rank's cut; S does not depend on the basis chosen). False where the
    mobility r differs from m or Jx Nc is singular (Python's sample: the loop's inv raises)."""
    ol = _loop_offsets(nv, nl)
    ls = _f64p(lsb)
    oNc, okeep = ol[4], ol[14]
    o = _peer_loop_offsets(m, nv, nl)
    pc = _f64p(pcb)
    oSc, oJN, oJNw, oJNi = o[0], o[1], o[2], o[3]
    smax = 0.0
    for j in range(nv):
        smax = max(smax, ls[okeep + j])
    cut = max(float(max(3 * nl, nv)) * 2.220446049250313e-16 * smax, 1e-12)
    r = 0
    for j in range(nv):
        if not ls[okeep + j] > cut:
            r += 1
    if r != m:
        return False
    for a in range(m):  # Jx Nc (m, m)
        ra = axes[a] * nv
        for b in range(m):
            acc = 0.0
            for q in range(nv):
                acc += J3[ra + q] * ls[oNc + q * nv + b]
            pc[oJN + a * m + b] = acc
    if not _inv_small(_at(pcb, oJN), _at(pcb, oJNw), m, _at(pcb, oJNi)):
        return False
    for q in range(nv):
        for b in range(m):
            acc = 0.0
            for a in range(m):
                acc += ls[oNc + q * nv + a] * pc[oJNi + a * m + b]
            pc[oSc + q * m + b] = acc
    return True


@njit(**_JIT)
def _peer_bias_loop(pcb: int, o_v: int, sgn: float, o_out: int, fvel: int, fjacd: int, sm: int,
                    sh: int, s_qvel: Any, s_bias: Any, s_pass: Any, nv: int, m: int,
                    axes: Any, Jbar: Any, Lam: Any, p3addr: int, body: int, passive: bool,
                    lpa: Any, nl: int, lsb: int, Mq: Any, Minv: Any, J3: Any, site_x: Any,
                    xpos: Any, xmat: Any) -> None:
    """_peer_bias on a closed chain (christoffel_nd's readout through MjcfRobot.state with
    loops): qvel = S (sgn v) over every dof (S = Nc (Jx Nc)^-1, _peer_loop_map), and the task
    bias Jbar^T b_q - Lambda (Jdot qdot + Jx qdd_c), qdd_c the loops' centripetal term at the
    readout's velocity: Jdot_c qd from mj_jacDot of the loop points on the shadow, q0 = -J_c^+
    Jdot_c qd (the kept columns of _loop_reduce's SVD, this sample's), qdd_c = q0 - Minv_c M_q
    q0 (Minv the kernel's Minv_c)."""
    o = _peer_offsets(m, nv)
    o2 = _peer_loop_offsets(m, nv, nl)
    ol = _loop_offsets(nv, nl)
    pc = _f64p(pcb)
    ls = _f64p(lsb)
    o_jd, o_bq = o[13], o[14]
    oSc, ojdc, oq0, oMq0, oqdd, opt, ojpd = o2[0], o2[4], o2[5], o2[6], o2[7], o2[8], o2[9]
    oAV, oV, okeep = ol[2], ol[3], ol[14]
    for q in range(nv):
        acc = 0.0
        if o_v >= 0:
            for b in range(m):
                acc += pc[oSc + q * m + b] * (sgn * pc[o_v + b])
        s_qvel[q] = acc
    _call2(fvel, sm, sh)
    _call_jac(fjacd, sm, sh, pcb + 8 * o_jd, 0, p3addr, body)
    L3 = 3 * nl
    for a in range(L3):
        pc[ojdc + a] = 0.0
    for lo in range(nl):
        for side in range(2):
            b = int(lpa[10 * lo + side])
            if b == 0:
                continue
            st = int(lpa[10 * lo + 2 + side])
            sg = 1.0 if side == 0 else -1.0
            an = 10 * lo + 4 + 3 * side
            for d3 in range(3):
                if st >= 0:
                    pc[opt + d3] = site_x[3 * st + d3]
                else:
                    pc[opt + d3] = xpos[3 * b + d3] + (
                        xmat[9 * b + 3 * d3] * lpa[an] + xmat[9 * b + 3 * d3 + 1] * lpa[an + 1]
                        + xmat[9 * b + 3 * d3 + 2] * lpa[an + 2])
            _call_jac(fjacd, sm, sh, pcb + 8 * ojpd, 0, pcb + 8 * opt, b)
            for d3 in range(3):
                acc = 0.0
                for q in range(nv):
                    acc += pc[ojpd + d3 * nv + q] * s_qvel[q]
                pc[ojdc + 3 * lo + d3] += sg * acc
    smax = 0.0
    for j in range(nv):
        smax = max(smax, ls[okeep + j])
    cut = max(float(max(L3, nv)) * 2.220446049250313e-16 * smax, 1e-12)
    for q in range(nv):
        pc[oq0 + q] = 0.0
    for j in range(nv):
        sj = ls[okeep + j]
        if not sj > cut:
            continue
        d = 0.0
        for a in range(L3):
            d += ls[oAV + a * nv + j] * pc[ojdc + a]
        f = d / (sj * sj)
        for q in range(nv):
            pc[oq0 + q] -= ls[oV + q * nv + j] * f
    for q in range(nv):
        acc = 0.0
        for q2 in range(nv):
            acc += Mq[q * nv + q2] * pc[oq0 + q2]
        pc[oMq0 + q] = acc
    for q in range(nv):
        acc = 0.0
        for q2 in range(nv):
            acc += Minv[q * nv + q2] * pc[oMq0 + q2]
        pc[oqdd + q] = pc[oq0 + q] - acc
    for q in range(nv):
        pc[o_bq + q] = s_bias[q] - s_pass[q] if passive else s_bias[q]
    for b in range(m):
        acc = 0.0
        for q in range(nv):
            acc += Jbar[q * m + b] * pc[o_bq + q]
        acc2 = 0.0
        for a in range(m):
            ra = axes[a] * nv
            jv = 0.0
            jc = 0.0
            for q in range(nv):
                jv += pc[o_jd + ra + q] * s_qvel[q]
                jc += J3[ra + q] * pc[oqdd + q]
            acc2 += Lam[b * m + a] * (jc + jv)
        pc[o_out + b] = acc - acc2


@njit(**_JIT)
def _peer_quad_loop(pcb: int, o_v: int, o_out: int, fvel: int, fjacd: int, sm: int, sh: int,
                    s_qvel: Any, s_bias: Any, s_pass: Any, nv: int, m: int, axes: Any,
                    Jbar: Any, Lam: Any, p3addr: int, body: int, lpa: Any, nl: int,
                    lsb: int, Mq: Any, Minv: Any, J3: Any, site_x: Any, xpos: Any,
                    xmat: Any) -> None:
    """_peer_quad on a closed chain (its readouts _peer_bias_loop's)."""
    o = _peer_offsets(m, nv)
    pc = _f64p(pcb)
    o_b0, o_bt = o[7], o[8]
    for b in range(m):
        pc[o_out + b] = -2.0 * pc[o_b0 + b]
    for sgn in (1.0, -1.0):
        _peer_bias_loop(pcb, o_v, sgn, o_bt, fvel, fjacd, sm, sh, s_qvel, s_bias, s_pass, nv,
                        m, axes, Jbar, Lam, p3addr, body, True, lpa, nl, lsb, Mq, Minv, J3,
                        site_x, xpos, xmat)
        for b in range(m):
            pc[o_out + b] = pc[o_out + b] + pc[o_bt + b]
    for b in range(m):
        pc[o_out + b] = 0.5 * pc[o_out + b]


@njit(**_JIT)
def _peer_coriolis_loop(pcb: int, fpos: int, fvel: int, fjacd: int, sm: int, sh: int,
                        s_qpos: Any, c_qpos: Any, nq: int, s_qvel: Any, s_bias: Any,
                        s_pass: Any, nv: int, m: int, axes: Any, J3: Any, Jbar: Any,
                        Lam: Any, xd: Any, p3addr: int, body: int, half: bool, cp: int,
                        Xv: Any, lpa: Any, nl: int, lsb: int, Mq: Any, Minv: Any,
                        site_x: Any, xpos: Any, xmat: Any) -> bool:
    """_peer_coriolis on a closed chain (connect loops, mobility m): the same polarizations
    (``half``: two readouts; else christoffel_nd's 1 + m (m + 1)) over _peer_bias_loop's
    readouts, qdot = Nc (Jx Nc)^-1 xdot (_peer_loop_map). False (Python's sample) where
    that map does not exist."""
    o = _peer_offsets(m, nv)
    pc = _f64p(pcb)
    o_b0, o_bt, o_qs, o_dg, o_cs, o_cc, o_sv, o_F, o_cy = o[7], o[8], o[9], o[10], o[11], \
        o[12], o[15], o[17], o[18]
    w = pc[o[3]]
    for a in range(m):
        pc[o_sv + a] = Xv[m + a] + w * Xv[a] if cp != 1 else Xv[m + a]
    if not _peer_loop_map(pcb, lsb, nl, nv, m, J3, axes):
        return False
    for q in range(nq):
        s_qpos[q] = c_qpos[q]
    _call2(fpos, sm, sh)
    if half:
        ny = 0.0
        nx = 0.0
        for a in range(m):
            ny += pc[o_sv + a] * pc[o_sv + a]
            nx += xd[a] * xd[a]
        if not (ny > 0.0 and nx > 0.0):
            for a in range(m):
                pc[o_cy + a] = 0.0
            return True
        al = math.sqrt(nx / ny)
        for a in range(m):
            pc[o_F + a] = pc[o_sv + a] * al + xd[a]
            pc[o_qs + a] = al * pc[o_sv + a] - xd[a]
        _peer_bias_loop(pcb, o_F, 1.0, o_bt, fvel, fjacd, sm, sh, s_qvel, s_bias, s_pass, nv, m,
                        axes, Jbar, Lam, p3addr, body, False, lpa, nl, lsb, Mq, Minv, J3,
                        site_x, xpos, xmat)
        for a in range(m):
            pc[o_cy + a] = pc[o_bt + a]
        _peer_bias_loop(pcb, o_qs, 1.0, o_bt, fvel, fjacd, sm, sh, s_qvel, s_bias, s_pass, nv,
                        m, axes, Jbar, Lam, p3addr, body, False, lpa, nl, lsb, Mq, Minv, J3,
                        site_x, xpos, xmat)
        for a in range(m):
            pc[o_cy + a] = (pc[o_cy + a] - pc[o_bt + a]) / (al * 4.0)
        return True
    _peer_bias_loop(pcb, -1, 1.0, o_b0, fvel, fjacd, sm, sh, s_qvel, s_bias, s_pass, nv, m,
                    axes, Jbar, Lam, p3addr, body, True, lpa, nl, lsb, Mq, Minv, J3, site_x,
                    xpos, xmat)
    for j in range(m):
        for b in range(m):
            pc[o_F + b] = 1.0 if b == j else 0.0
        _peer_quad_loop(pcb, o_F, o_qs, fvel, fjacd, sm, sh, s_qvel, s_bias, s_pass, nv, m,
                        axes, Jbar, Lam, p3addr, body, lpa, nl, lsb, Mq, Minv, J3, site_x,
                        xpos, xmat)
        for a in range(m):
            pc[o_dg + a * m + j] = pc[o_qs + a]
            pc[o_cs + (a * m + j) * m + j] = pc[o_qs + a]
    for j in range(m):
        for kk in range(j + 1, m):
            for b in range(m):
                pc[o_F + b] = 1.0 if (b == j or b == kk) else 0.0
            _peer_quad_loop(pcb, o_F, o_qs, fvel, fjacd, sm, sh, s_qvel, s_bias, s_pass, nv,
                            m, axes, Jbar, Lam, p3addr, body, lpa, nl, lsb, Mq, Minv, J3,
                            site_x, xpos, xmat)
            for a in range(m):
                v = (pc[o_qs + a] - pc[o_dg + a * m + j] - pc[o_dg + a * m + kk]) * 0.5
                pc[o_cs + (a * m + j) * m + kk] = v
                pc[o_cs + (a * m + kk) * m + j] = v
    for a in range(m):
        for j in range(m):
            acc = 0.0
            for kk in range(m):
                acc += xd[kk] * pc[o_cs + (a * m + j) * m + kk]
            pc[o_cc + a * m + j] = acc
    for a in range(m):
        acc = 0.0
        for b in range(m):
            acc += pc[o_cc + a * m + b] * pc[o_sv + b]
        pc[o_cy + a] = acc
    return True


@cfunc(types.int64(types.intp, types.intp, types.intp), **_JIT)
def arm_kernel(pp_addr: int, ip_addr: int, fp_addr: int) -> int:
    """Steps from sample ``ip[I.i]`` (its mj_step1 not yet done) until the last sample, a
    progress report or a sample for Python (``PY_STEP``, after its mj_step1); returns the
    code, the sample in ``ip[I.i]``."""
    pp = _i64p(pp_addr)
    ip = _i64p(ip_addr)
    fp = _f64p(fp_addr)
    fn1, fn2, fpos, fvel = pp[P.step1], pp[P.step2], pp[P.fwdpos], pp[P.fwdvel]
    ffull, fjac, fjacd = pp[P.fullM], pp[P.jac], pp[P.jacdot]
    pm, pd, cm, cd = pp[P.pm], pp[P.pd], pp[P.cm], pp[P.cd]
    p_qpos, p_qvel, p_ctrl, p_qfrc = (_f64p(pp[P.p_qpos]), _f64p(pp[P.p_qvel]),
                                      _f64p(pp[P.p_ctrl]), _f64p(pp[P.p_qfrc]))
    p_site, p_xpos, p_xmat, p_xquat = (_f64p(pp[P.p_site_xpos]), _f64p(pp[P.p_xpos]),
                                       _f64p(pp[P.p_xmat]), _f64p(pp[P.p_xquat]))
    p_alen, p_avel = _f64p(pp[P.p_alen]), _f64p(pp[P.p_avel])
    c_qpos, c_qvel, c_bias, c_pass = (_f64p(pp[P.c_qpos]), _f64p(pp[P.c_qvel]),
                                      _f64p(pp[P.c_bias]), _f64p(pp[P.c_passive]))
    c_mom = _f64p(pp[P.c_moment])
    c_nnz, c_radr, c_col = _i32p(pp[P.c_rownnz]), _i32p(pp[P.c_rowadr]), _i32p(pp[P.c_colind])
    c_site, c_xpos, c_xmat = _f64p(pp[P.c_site_xpos]), _f64p(pp[P.c_xpos]), _f64p(pp[P.c_xmat])
    adr, dofs = _i64p(pp[P.adr]), _i64p(pp[P.dofs])
    acts, axes = _i64p(pp[P.acts]), _i64p(pp[P.axes])
    bids, jlim, jseen = _i64p(pp[P.bids]), _i64p(pp[P.jlim]), _i64p(pp[P.jseen])
    prm, ref, chat = _f64p(pp[P.prm]), _f64p(pp[P.ref]), _f64p(pp[P.chat])
    T, X, XM, U, CH = (_f64p(pp[P.T]), _f64p(pp[P.X]), _f64p(pp[P.XM]), _f64p(pp[P.U]),
                       _f64p(pp[P.CH]))
    Vr, Wr, Ar, BEr, SAT = (_f64p(pp[P.V]), _f64p(pp[P.W]), _f64p(pp[P.A]), _f64p(pp[P.BE]),
                            _i8p(pp[P.SAT]))
    EE, QP, CO, BPOS, BQ = (_f64p(pp[P.EE]), _f64p(pp[P.QP]), _f64p(pp[P.CO]),
                            _f64p(pp[P.BPOS]), _f64p(pp[P.BQ]))
    NQ, NV, sens = _f64p(pp[P.NQ]), _f64p(pp[P.NV]), _f64p(pp[P.sens])
    hl = _f64p(pp[P.hl])  # the health: the plant's d (0), s (k), the law's d (2k), s (3k)
    kfa_base = pp[P.kf]
    kfa, XE = _f64p(kfa_base), _f64p(pp[P.XE])  # the estimator (where kf_on)
    kf_on, kvel = ip[I.kf] != 0, ip[I.kvel] != 0
    fault_at = ip[I.fault_at]
    enc_on, encv_on = ip[I.enc] != 0, ip[I.encv] != 0
    has_nq, has_nv = ip[I.has_nq] != 0, ip[I.has_nv] != 0
    qres, tau_f = fp[F.qres], fp[F.tau_f]
    i, last, every = ip[I.i], ip[I.last], ip[I.every]
    nv, k, m = ip[I.nv], ip[I.k], ip[I.m]
    nadr, ndof, nb, nj = ip[I.nadr], ip[I.ndof], ip[I.nb], ip[I.nj]
    own, site, body = ip[I.own] != 0, ip[I.site], ip[I.body]
    damp_on, kv_on, robust, fric_on = ip[I.damp] != 0, ip[I.kv] != 0, ip[I.robust], ip[I.fric] != 0
    null_on, lim_on, has_cb = ip[I.null] != 0, ip[I.lim] != 0, ip[I.has_cb] != 0
    aw_on = ip[I.aw] != 0
    off_on, bt_on = ip[I.off] != 0, ip[I.bt] != 0  # the adaptive offset; a hidden b
    offa, BH = _f64p(pp[P.off]), _f64p(pp[P.BH])  # b_hat (m), b_hat' (m); its rows
    dt, stop_error, cond_stop, share = fp[F.dt], fp[F.stop_error], fp[F.cond_stop], fp[F.share]
    om, cb = fp[F.omega_post], fp[F.cb]
    leak_on, dz_on, peer_on = ip[I.leak] != 0, ip[I.dz] != 0, ip[I.peer] != 0
    sig, d0, kp, kd = fp[F.leak], fp[F.dz], fp[F.kp], fp[F.kd]
    acc_on, cacc = ip[I.acc] != 0, fp[F.cacc]  # the acceleration metric and its c
    gcap_on, gcap = ip[I.gcap] != 0, fp[F.gcap]  # the friction cover's gain cap
    fmod_on, veps_m = ip[I.fmod] != 0, fp[F.veps_m]  # the law's own friction model
    c_damp = _f64p(pp[P.c_damper])
    bl_on, bl2 = ip[I.bl] != 0, fp[F.bl2]  # the friction cover's boundary layer
    comp_on, gc, cv2, cveps = ip[I.comp] != 0, fp[F.gc], fp[F.cv2], fp[F.cveps]
    paper_on, ff_on = ip[I.paper] != 0, ip[I.ff] != 0  # the paper's law; its form
    plb = pp[P.pl]  # its scratch: J / r, D J / r (k, m) each, J^T s (m) in force units
    J0r, JL, colL = _at(plb, 0), _at(plb, k * m), _at(plb, 2 * k * m)
    (oP, oN, oG, oGi, oC, o_r, o_gain, o_b0, o_b1, o_b2, o_kv, o_damp, o_fl, o_off, o_qpost,
     o_jlo, o_jhi, o_jmg, o_lim, oGb, oGbi, o_bt, _) = _prm_offsets(nv, k, m, ndof, nj)
    (sMq, sL, sMinv, sB, sJ3, _sJr, sJ3d, sJM, sA3, sLam, sJbar, sJ, sbq, sjdq, sbias, sx,
     sxd, sp3, spt, sPJ, sw, svx, sX, su, slgv, stau, scd, sG, sFv, sy, sW, sH, sHv, sZ, sNn,
     sAn, _sABD, slhs, srhs, sVm, sMB, sgram, spv, spw, se, sap, sfh, scol, sxt, _) = \
        _scratch_offsets(nv, k, m)
    base = pp[P.sc]
    Mq, Lc, Minv, B = _at(base, sMq), _at(base, sL), _at(base, sMinv), _at(base, sB)
    J3, J3d, JM = _at(base, sJ3), _at(base, sJ3d), _at(base, sJM)
    A3, Lam, Jbar, J = _at(base, sA3), _at(base, sLam), _at(base, sJbar), _at(base, sJ)
    bq, jdq, bias = _at(base, sbq), _at(base, sjdq), _at(base, sbias)
    x, xd = _at(base, sx), _at(base, sxd)
    p3, pt, PJ = _at(base, sp3), _at(base, spt), _at(base, sPJ)
    w, vx, Xv, u, lgv, tau = (_at(base, sw), _at(base, svx), _at(base, sX), _at(base, su),
                              _at(base, slgv), _at(base, stau))
    cdot, G, Fv, y, Ws = _at(base, scd), _at(base, sG), _at(base, sFv), _at(base, sy), _at(base, sW)
    H, Hv, Z, An = _at(base, sH), _at(base, sHv), _at(base, sZ), _at(base, sAn)
    lhs, rhs, Vm, MB = _at(base, slhs), _at(base, srhs), _at(base, sVm), _at(base, sMB)
    gram, pv, pw = _at(base, sgram), _at(base, spv), _at(base, spw)
    e, ap = _at(base, se), _at(base, sap)
    fh, col, xt = _at(base, sfh), _at(base, scol), _at(base, sxt)
    gch = _at(base, sNn)  # the projection's Gamma Chat (m, m) (nv^2 >= m^2 entries)
    (k_p, k_v, k_d, k_st, k_a, k_K, k_np, k_nv, k_nd, k_zm, k_fc, k_ao, _) = _kf_offsets(m)
    K00, K01, K10, K11, K20, K21 = (kfa[k_K], kfa[k_K + 1], kfa[k_K + 2], kfa[k_K + 3],
                                    kfa[k_K + 4], kfa[k_K + 5])
    det_on, dvel = ip[I.det] != 0, ip[I.dvel] != 0  # the fault detector (fault_detect_nd)
    nf, cap, dL, dP, nlags = ip[I.nf], ip[I.cap], ip[I.dL], ip[I.dP], ip[I.nlags]
    veps = fp[F.veps]
    da, LOST, RES = _f64p(pp[P.det]), _f64p(pp[P.LOST]), _f64p(pp[P.RES])
    kc, confirm, fit_tol, margin = ip[I.kc], ip[I.confirm], fp[F.fit_tol], fp[F.margin]
    (g_p, g_v, g_d, g_st, g_aq, g_K, g_c, g_thr, g_fi, g_np, g_nv, g_nd, g_r, g_nc, g_w1,
     g_w2, g_ring, g_hd, g_rest, g_idx, g_dr, g_keys, g_lim, g_age, g_nage,
     _) = _det_offsets(ndof, nv, nf, cap, k, kc)
    lmem = da[g_lim + 2 * ndof] if det_on else 0.0  # ArmDetector.limit_memory
    D00, D01, D10, D11, D20, D21 = (da[g_K], da[g_K + 1], da[g_K + 2], da[g_K + 3],
                                    da[g_K + 4], da[g_K + 5])
    cp_on = ip[I.cp]  # the Coriolis peer (PD+, Slotine-Li): its shadow, gains and scratch
    cp_half = ip[I.cph] != 0  # its polarization from one readout per direction
    sm, sh, pcb, nqc = pp[P.sm], pp[P.sh], pp[P.pc], ip[I.nq]
    s_qpos, s_qvel = _f64p(pp[P.s_qpos]), _f64p(pp[P.s_qvel])
    s_bias, s_pass = _f64p(pp[P.s_bias]), _f64p(pp[P.s_passive])
    o_pF = _peer_offsets(m, nv)[17]
    gov_on = ip[I.gov] != 0  # a governed reference: its timing here, its off-grid rows Python's
    gva, GLr = _f64p(pp[P.gov]), _f64p(pp[P.GL])
    n_oth, nl = ip[I.no], ip[I.nl]  # the actuators the law does not drive; the loops
    ffact, c_af = pp[P.fwdact], _f64p(pp[P.c_aforce])
    othr, ofsa = _i64p(pp[P.oth]), _f64p(pp[P.ofs])
    lpa, lsb = _f64p(pp[P.lp]), pp[P.lsc]
    prb_on, pra = ip[I.probe] != 0, _f64p(pp[P.pa])  # the detector's probe (preload_nd)
    pl_on, lkb = ip[I.pleak] != 0, pp[P.lk]  # its leak allowance (probe_leak_compiled)
    lka, c_ximat, fjbc = _f64p(lkb), _f64p(pp[P.c_ximat]), pp[P.jacbc]
    nbl = int(lka[probe_leak_compiled.LK_NB])
    lko = _lk_offsets(nv, ndof, nbl, int(lka[probe_leak_compiled.LK_DEPTH]), k)
    lko_id, lko_jp, lko_jr, lko_rho = lko[0], lko[12], lko[13], lko[23]
    lko_pjp, lko_pjr = lko[24], lko[25]  # the payload's mj_jac (its bound: LK_PR rows)
    pl_pay, c_xipos = lka[probe_leak_compiled.LK_PR] > 0.0, _f64p(pp[P.c_xipos])
    r_null = k - m
    mm = 2 * m
    while True:
        if gov_on:  # the timing to sample i (the previous sample's flag); off the given
            while gva[_GVS.i] < i:  # timing the row is Python's p(s)
                _gov_advance(gva, GLr, dt)
            if gva[_GVS.ready] != i and not (gva[_GVS.s] == i * dt and gva[_GVS.r] == 1.0
                                             and gva[_GVS.rd] == 0.0):
                if gva[_GVS.pk] == 0.0:  # a path the kernel does not evaluate: Python's p(s)
                    ip[I.i] = i
                    return c.GOV_ROW
                if gva[_GVS.pk] == 2.0:  # a 3-D Circle3 or MinJerk3: _gov_path3
                    _gov_own_row3(gva, pp[P.gov], ref, 9 * i)
                else:
                    _gov_own_row(gva, pp[P.gov], ref, 3 * m * i, m)
        _call2(fn1, pm, pd)
        if i >= fault_at:  # a fault: Python sets the health and words its event
            ip[I.i] = i
            return c.PY_STEP
        if prb_on and _arm_probe_stale(pra, hl, 2 * k, k):  # the probe's pattern: Python's
            ip[I.i] = i  # (the first sample; a new healthy set: ArmProbe.choose_signs)
            return c.PY_STEP
        # joint limits: a limit met for the first time is Python's (its event)
        for j in range(nj):
            if jseen[j] == 0:
                q = p_qpos[jlim[j]]
                mg = prm[o_jmg + j]
                if q - prm[o_jlo + j] < mg + 1e-9 or prm[o_jhi + j] - q < mg + 1e-9:
                    ip[I.i] = i
                    return c.PY_STEP
        if own:  # the sensors: the joints into the controller's data
            sq = 2 * nadr + 1  # sens: the sensed q, qd, the new v_filt (committed below)
            for j in range(nadr):
                qj = p_qpos[adr[j]]
                if enc_on:
                    qj = _rint(qj / qres) * qres
                sens[sq + j] = qj
            for j in range(ndof):
                sens[sq + nadr + j] = p_qvel[dofs[j]]
            if enc_on and encv_on:  # the quantised positions' difference, filtered
                a_f = dt / (tau_f + dt)
                for j in range(nadr):
                    raw = 0.0 if sens[2 * nadr] == 0.0 else (sens[sq + j] - sens[j]) / dt
                    vf = sens[nadr + j] + a_f * (raw - sens[nadr + j])
                    sens[sq + nadr + ndof + j] = vf
                    sens[sq + nadr + j] = vf
            if has_nq:
                for j in range(nadr):
                    sens[sq + j] = sens[sq + j] + NQ[i * nadr + j]
            if has_nv:
                for j in range(ndof):
                    sens[sq + nadr + j] = sens[sq + nadr + j] + NV[i * ndof + j]
            for j in range(nadr):
                c_qpos[adr[j]] = sens[sq + j]
            for j in range(ndof):
                c_qvel[dofs[j]] = sens[sq + nadr + j]
            _call2(fpos, cm, cd)
            _call2(fvel, cm, cd)
        # --- the readout (MjcfRobot.state) ---
        _call3(ffull, cm, cd, base + 8 * sMq)
        for a in range(k):  # B (k, nv), dense, of the driven actuators
            for q in range(nv):
                B[a * nv + q] = 0.0
            row = acts[a]
            ra = c_radr[row]
            for q in range(c_nnz[row]):
                B[a * nv + c_col[ra + q]] = c_mom[ra + q]
        if damp_on:
            for q in range(nv):
                Mq[q * nv + q] += dt * prm[o_damp + q]
        if kv_on:  # Mq -= dt (B^T kv) B
            for q in range(nv):
                for s2 in range(nv):
                    acc = 0.0
                    for a in range(k):
                        acc += B[a * nv + q] * prm[o_kv + a] * B[a * nv + s2]
                    Mq[q * nv + s2] -= dt * acc
        if site >= 0:
            for d3 in range(3):
                p3[d3] = c_site[3 * site + d3]
        else:
            for d3 in range(3):
                p3[d3] = c_xpos[3 * body + d3] + (
                    c_xmat[9 * body + 3 * d3] * prm[o_off]
                    + c_xmat[9 * body + 3 * d3 + 1] * prm[o_off + 1]
                    + c_xmat[9 * body + 3 * d3 + 2] * prm[o_off + 2])
        # jacr NULL (MuJoCo's jacp and jacr are computed independently: no rotational rows)
        _call_jac(fjac, cm, cd, base + 8 * sJ3, 0, base + 8 * sp3, body)
        _call_jac(fjacd, cm, cd, base + 8 * sJ3d, 0, base + 8 * sp3, body)
        for d3 in range(3):
            acc = 0.0
            for q in range(nv):
                acc += J3d[d3 * nv + q] * c_qvel[q]
            jdq[d3] = acc
        for q in range(nv):
            bq[q] = c_bias[q] - c_pass[q]
        if fmod_on:  # the law's friction model takes the dofs' damping (the loop's order)
            for q in range(nv):
                bq[q] = c_bias[q] - (c_pass[q] - c_damp[q])
        if n_oth > 0:  # the actuators the law does not drive: their force out of b_q
            _other_force(ffact, cm, cd, n_oth, othr, c_nnz, c_radr, c_col, c_mom, c_af, ofsa,
                         bq, nv)
        ok = _chol(Mq, Lc, nv)
        if ok:
            _chol_inv(Lc, nv, Minv)
            if nl > 0 and not _loop_reduce(fjac, fjacd, cm, cd, lpa, nl, lsb, nv, Mq, Minv,
                                           J3, jdq, c_qvel, c_site, c_xpos, c_xmat):
                ip[I.i] = i  # near the rank's cut: the readable loop's sample
                return c.PY_STEP
            for a in range(m):  # JM = Jx Minv (m, nv), each entry summed over s2 in order,
                ra = axes[a] * nv  # in a register (not row by row in memory: the stores and
                for q in range(nv):  # loads of JM made the kernel's hottest chain)
                    acc = 0.0
                    for s2 in range(nv):
                        acc += J3[ra + s2] * Minv[s2 * nv + q]
                    JM[a * nv + q] = acc
            for a in range(m):  # A3 = JM Jx^T
                for b in range(m):
                    acc = 0.0
                    rb = axes[b] * nv
                    for q in range(nv):
                        acc += JM[a * nv + q] * J3[rb + q]
                    A3[a * m + b] = acc
            ok = _chol(A3, Ws, m)
        if not ok:  # a singular readout: Python raises it (or steps on)
            ip[I.i] = i
            return c.PY_STEP
        _chol_inv(Ws, m, Lam)  # exactly symmetric (the loop's 0.5 (Lam + Lam^T))
        for q in range(nv):  # Jbar = JM^T Lam (nv, m)
            for b in range(m):
                acc = 0.0
                for a in range(m):
                    acc += JM[a * nv + q] * Lam[a * m + b]
                Jbar[q * m + b] = acc
        for a in range(k):  # B normalised (diag(r) B: its nonzeros) and J = B Jbar (k, m)
            ra = prm[o_r + a]
            row = acts[a]
            for q in range(c_radr[row], c_radr[row] + c_nnz[row]):
                B[a * nv + c_col[q]] *= ra
        for a in range(k):  # over the row's nonzeros (the moment's sparse columns)
            row = acts[a]
            ra = c_radr[row]
            for b in range(m):
                acc = 0.0
                for q in range(c_nnz[row]):
                    l2 = c_col[ra + q]
                    acc += B[a * nv + l2] * Jbar[l2 * m + b]
                J[a * m + b] = acc
        for b in range(m):  # bias = Jbar^T bq - Lam jdq
            acc = 0.0
            for q in range(nv):
                acc += Jbar[q * m + b] * bq[q]
            acc2 = 0.0
            for a in range(m):
                acc2 += Lam[b * m + a] * jdq[axes[a]]
            bias[b] = acc - acc2
        for a in range(m):  # G = J^T J (the law's, where it is told no fault), cond(J)
            for b in range(a + 1):
                acc = 0.0
                for q in range(k):
                    acc += J[q * m + a] * J[q * m + b]
                G[a * m + b] = acc
                G[b * m + a] = acc
        cond = _cond3(G) if m == 3 else _cond_gram(G, m, Ws)  # (Ws: _chol's below)
        if not cond < cond_stop * (1.0 - 1e-7):  # (cond to 1e-10 there: _cond_gram)
            ip[I.i] = i
            return c.PY_STEP
        # the health the law is told: the stuck torques' task force J^T s (col), then J <- D J
        has_s = False
        for a in range(k):
            if hl[3 * k + a] != 0.0:
                has_s = True
        if paper_on:  # the paper's law: its J in the actuators' force units, J / r
            for a in range(k):
                for b in range(m):
                    J0r[a * m + b] = J[a * m + b] / prm[o_r + a]
        if has_s:
            for b in range(m):
                acc = 0.0
                acc5 = 0.0
                for a in range(k):
                    acc += J[a * m + b] * hl[3 * k + a]
                    if paper_on:
                        acc5 += J0r[a * m + b] * hl[3 * k + a]
                col[b] = acc
                colL[b] = acc5
        d_told = False  # some motor's health told to the law: G is redone on D J
        for a in range(k):
            if hl[2 * k + a] != 1.0:
                d_told = True
            for b in range(m):
                J[a * m + b] *= hl[2 * k + a]
        for a in range(m):
            ra = axes[a] * nv
            acc = 0.0
            for q in range(nv):
                acc += J3[ra + q] * c_qvel[q]
            xd[a] = acc
            x[a] = p3[axes[a]]
        # --- the error and the law (TaskSpaceLawND, feedforward form, J = D J) ---
        rr = 3 * m * i
        ss = 0.0
        for a in range(m):
            Xv[a] = x[a] - ref[rr + a]
            Xv[m + a] = xd[a] - ref[rr + m + a]
            ss += Xv[a] * Xv[a]
        if kf_on:  # KalmanND.step: (X1, X2) the estimate, its state committed below
            for a in range(mm):
                kfa[k_zm + a] = Xv[a]
            if kfa[k_st] == 0.0:  # the first sample: p = z1, v = z2 (or 0), d = 0
                for a in range(m):
                    kfa[k_np + a] = Xv[a]
                    kfa[k_nv + a] = Xv[m + a] if kvel else 0.0
                    kfa[k_nd + a] = 0.0
            else:
                for a in range(m):
                    dold = kfa[k_d + a]
                    vp = kfa[k_v + a] + dt * (kfa[k_a + a] + dold)
                    pq = kfa[k_p + a] + dt * vp
                    ee = Xv[a] - pq
                    if kvel:
                        ff = Xv[m + a] - vp
                        kfa[k_np + a] = pq + K00 * ee + K01 * ff
                        kfa[k_nv + a] = vp + K10 * ee + K11 * ff
                        kfa[k_nd + a] = dold + K20 * ee + K21 * ff
                    else:
                        kfa[k_np + a] = pq + K00 * ee
                        kfa[k_nv + a] = vp + K10 * ee
                        kfa[k_nd + a] = dold + K20 * ee
            ss = 0.0
            for a in range(m):
                Xv[a] = kfa[k_np + a]
                Xv[m + a] = kfa[k_nv + a]
                ss += Xv[a] * Xv[a]
        if not (math.isfinite(ss) and math.sqrt(ss) < stop_error * (1.0 - 1e-12)):
            ip[I.i] = i
            return c.PY_STEP
        if det_on:  # the detector: its KalmanND.step on the sensed joints, committed below
            if pl_on:  # the probe's leak: ProbeLeak.step on the last torque (new slots)
                _lk_step(lka, nv, ndof, k)
            if da[g_st] == 0.0:  # the first sample: p = q, v = qd (or 0), d = 0
                for j in range(ndof):
                    da[g_np + j] = c_qpos[adr[j]]
                    da[g_nv + j] = c_qvel[dofs[j]] if dvel else 0.0
                    da[g_nd + j] = 0.0
            else:
                for j in range(ndof):
                    dold = da[g_d + j]
                    vp = da[g_v + j] + dt * (da[g_aq + j] + dold)
                    pq = da[g_p + j] + dt * vp
                    ee = c_qpos[adr[j]] - pq
                    if dvel:
                        ff = c_qvel[dofs[j]] - vp
                        da[g_np + j] = pq + D00 * ee + D01 * ff
                        da[g_nv + j] = vp + D10 * ee + D11 * ff
                        da[g_nd + j] = dold + D20 * ee + D21 * ff
                    else:
                        da[g_np + j] = pq + D00 * ee
                        da[g_nv + j] = vp + D10 * ee
                        da[g_nd + j] = dold + D20 * ee
            for j in range(ndof):  # the residual r = M_q d^ on the mechanism's dofs
                acc = 0.0
                for l2 in range(ndof):
                    acc += Mq[dofs[j] * nv + dofs[l2]] * da[g_nd + l2]
                da[g_r + j] = acc
            # ArmDetector.check's joint limits: the samples since each was seen at its limit
            nheld = 0
            for j in range(ndof):
                qj = c_qpos[adr[j]]
                if qj <= da[g_lim + j] or qj >= da[g_lim + ndof + j]:
                    da[g_nage + j] = 0.0
                else:
                    da[g_nage + j] = min(da[g_age + j] + 1.0, lmem + 1.0)
                if da[g_nage + j] <= lmem:
                    nheld += 1
            # ArmDetector.check up to the fit: quiet, push, the statistic, its persistence
            dquiet, dbad, drun, dcount = da[g_c], da[g_c + 1], da[g_c + 2], da[g_c + 4]
            da[g_nc], da[g_nc + 1], da[g_nc + 2], da[g_nc + 3] = 0.0, dbad, drun, 0.0
            da[g_nc + 4] = da[g_c + 3]
            da[g_nc + 5] = da[g_c + 5]  # calm: the test held this many samples in a row
            if dquiet > 0.0:  # held after a declaration: nothing pushed
                da[g_nc] = dquiet - 1.0
                if lmem > 0.0:  # a row in its memory's last settling time: back to its start
                    nheld = _det_unsettle(da, g_age, g_nage, g_r, g_ring, g_thr, ndof, cap,
                                          0, 0, nlags, ip[I.lag0], ip[I.lag1], lmem)
            else:
                da[g_nc + 3] = 1.0
                cnt = int(dcount) + 1
                hlen = min(cnt, cap)
                if lmem > 0.0:  # ArmDetector._unsettle: settled where the test runs
                    nheld = _det_unsettle(da, g_age, g_nage, g_r, g_ring, g_thr, ndof, cap,
                                          cnt, hlen if hlen > dL else 0, nlags, ip[I.lag0],
                                          ip[I.lag1], lmem)
                if hlen > dL:
                    nmax = -1.0
                    lsel = 0
                    cut = 0.0  # the allowance of the lag tested (in its thresholds)
                    stop = 0.0  # the held rows' largest change over a lag (thresholds)
                    if pl_on:  # ProbeLeak.allowance: each body's Jp, Jr, then rho per lag
                        for b in range(nbl):
                            _call_jacb(fjbc, cm, cd, lkb + 8 * (lko_jp + 3 * b * nv),
                                       lkb + 8 * (lko_jr + 3 * b * nv), int(lka[lko_id + b]))
                        _lk_frame(lka, c_ximat, nv, ndof, k)
                        if pl_pay:  # the payload's rows G = [Jp; w^T Jr] at the EE point
                            _call_jac(fjac, cm, cd, lkb + 8 * lko_pjp, lkb + 8 * lko_pjr,
                                      base + 8 * sp3, body)
                            _lk_prows(lka, c_xipos, p3, nv, ndof, k)
                        if not _lk_allow(lka, Minv, Mq, dofs, da, g_thr, nv, ndof, k, nlags,
                                         ip[I.lag0], ip[I.lag1]):
                            ip[I.i] = i  # the payload's K^-1 not factored: Python's sample
                            return c.PY_STEP
                        nmax = -math.inf
                    for li in range(nlags):
                        lag = ip[I.lag0] if li == 0 else ip[I.lag1]
                        if hlen <= lag:
                            break
                        slot = ((cnt - 1 - lag) % cap) * ndof
                        s2 = 0.0
                        sh2 = 0.0
                        for j in range(ndof):
                            dj = (da[g_r + j] - da[g_ring + slot + j]) / da[g_thr + li * ndof + j]
                            if nheld > 0 and da[g_nage + j] <= lmem:  # a held row: dropped
                                sh2 += dj * dj
                                dj = 0.0
                            s2 += dj * dj
                        if nheld > 0:
                            stop = max(stop, math.sqrt(sh2))
                        nd2 = math.sqrt(s2)
                        if pl_on:  # the lag exceeding its allowance most (ArmDetector._allowed)
                            over = nd2 - lka[lko_rho + li]
                            if over > nmax:
                                nmax = over
                                lsel = li
                                cut = lka[lko_rho + li]
                        elif nd2 > nmax:
                            nmax = nd2
                            lsel = li
                    if nmax <= 1.0:
                        da[g_nc + 5] = da[g_c + 5] + 1.0 if dbad == 0.0 else 1.0
                        da[g_nc + 1], da[g_nc + 2] = 0.0, 0.0
                    else:
                        da[g_nc + 1] = dbad + 1.0
                        cut_o = 0.0  # the other lag's allowance (ArmDetector._step_off)
                        if pl_on and nlags == 2:
                            cut_o = lka[lko_rho + 1 - lsel]
                        if dbad + 1.0 >= dP and stop > 1.0:  # a stop's torque changing:
                            ip[I.i] = i  # the test restarts (ArmDetector.check's, Python's)
                            return c.PY_STEP
                        elif dbad + 1.0 >= dP and _det_fit(
                                da, i, nv, k, ndof, cap, cnt, lsel, nmax, ip[I.lag0],
                                ip[I.lag1], dofs, Mq, Minv, B, hl, g_thr, g_ring, g_r, g_nc,
                                g_c, g_w1, g_hd, g_rest, g_idx, g_dr, g_keys, kc, confirm, fit_tol,
                                margin, cut, nheld, g_nage, lmem, cut_o):  # a declaration or a new
                            ip[I.i] = i  # note: Python's
                            return c.PY_STEP
        V = 0.0
        for a in range(mm):
            acc = 0.0
            for b in range(mm):
                acc += prm[oP + a * mm + b] * Xv[b]
            vx[a] = 2.0 * acc
        for a in range(mm):
            V += vx[a] * Xv[a]
        V = 0.5 * V
        if cp_on > 0 and nl > 0 and not _peer_coriolis_loop(
                pcb, fpos, fvel, fjacd, sm, sh, s_qpos, c_qpos, nqc, s_qvel, s_bias, s_pass,
                nv, m, axes, J3, Jbar, Lam, xd, base + 8 * sp3, body, cp_half, cp_on, Xv, lpa,
                nl, lsb, Mq, Minv, c_site, c_xpos, c_xmat):
            ip[I.i] = i  # no velocity map (a singular Jx Nc): the readable loop's own error
            return c.PY_STEP
        if cp_on > 0 and nl == 0 and not _peer_coriolis(
                pcb, fpos, fvel, fjacd, sm, sh, s_qpos, c_qpos, nqc, s_qvel, s_bias, s_pass, nv,
                m, dofs, axes, J3, Jbar, Lam, xd, base + 8 * sp3, body, cp_half, cp_on, Xv):
            ip[I.i] = i  # Jx singular: the readable loop's own error
            return c.PY_STEP
        if peer_on or cp_on > 0:  # a peer instead of the law: the computed torque
            # (tracking_peers.ComputedTorqueND, W = X^T P X) or PD+ / Slotine-Li (their W)
            for a in range(m):
                u[a] = Xv[m + a] + ref[rr + m + a]
            if d_told:  # G = (D J)^T (D J), its lower triangle
                for a in range(m):
                    for b in range(a + 1):
                        acc = 0.0
                        for q in range(k):
                            acc += J[q * m + a] * J[q * m + b]
                        G[a * m + b] = acc
            if cp_on > 0:  # PD+ / Slotine-Li: F, Chat' and V (tracking_peers' step)
                V = _peer_force(pcb, cp_on, m, nv, Xv, ref, rr, Lam, bias, chat, cdot)
            for a in range(m):  # F = M (xdd_d - Kp X1 - Kd X2) + bias + C xdot [- J^T s]
                if cp_on > 0:
                    Fv[a] = _f64p(pcb)[o_pF + a]
                else:
                    acc = 0.0
                    for b in range(m):
                        acc += Lam[a * m + b] * (ref[rr + 2 * m + b] - kp * Xv[b]
                                                 - kd * Xv[m + b])
                    acc2 = 0.0
                    for b in range(m):
                        acc2 += prm[oC + a * m + b] * u[b]
                    Fv[a] = acc + bias[a] + acc2
                if has_s:
                    Fv[a] = Fv[a] - col[a]
            if _chol(G, Ws, m):
                _chol_solve(Ws, m, Fv, y)
            else:  # singular: the readable loop's own error
                ip[I.i] = i
                return c.PY_STEP
            for a in range(k):  # u = D J (J^T D^2 J)^-1 F (J is D J here)
                acc = 0.0
                for b in range(m):
                    acc += J[a * m + b] * y[b]
                tau[a] = acc
            if cp_on == 0:
                for a in range(m * m):
                    cdot[a] = 0.0
            aa = math.nan
            beta = math.nan
        else:  # the law
            for a in range(m):  # w = Lam^-1 (2 P X)_2 = A3 (...): Lam^-1 is Jx Minv Jx^T
                acc = 0.0
                for b in range(m):
                    acc += A3[a * m + b] * vx[m + b]
                w[a] = acc
            for a in range(m):
                u[a] = Xv[m + a] + ref[rr + m + a]
            JJ, cJ = J, col  # the law's J (D J) and J^T s
            if paper_on:  # the paper's law (clf paper): D (J / r), in the actuators' units
                for a in range(k):
                    for b in range(m):
                        JL[a * m + b] = hl[2 * k + a] * J0r[a * m + b]
                JJ, cJ = JL, colL
            beta = 0.0
            for a in range(k):
                acc = 0.0
                for b in range(m):
                    acc += JJ[a * m + b] * w[b]
                lgv[a] = acc
                beta += acc * acc
            rob = 0.0
            fr = 0.0  # the friction cover's part of a (the gain cap's rob_f)
            if robust == 1:
                for a in range(m):
                    rob += prm[oN + a] * abs(w[a] * u[a])
            elif robust == 2:
                for a in range(m):
                    rob += prm[oN + a] * (w[a] * u[a])
            if fric_on:
                for q in range(nv):
                    acc = 0.0
                    for b in range(m):
                        acc += Jbar[q * m + b] * w[b]
                    if bl_on:  # the boundary layer: g tanh(g / e), e = 2 |P21| eps
                        # |Lam^-1 Jbar_q^T| (law_nd._layer_widths; Lam^-1 = A3); 0 at e = 0
                        e2 = 0.0
                        for a in range(m):
                            acc4 = 0.0
                            for b in range(m):
                                acc4 += A3[a * m + b] * Jbar[q * m + b]
                            e2 += acc4 * acc4
                        eq = bl2 * math.sqrt(e2)
                        fr += prm[o_fl + q] * (acc * math.tanh(acc / eq) if eq > 0.0 else 0.0)
                    else:
                        fr += prm[o_fl + q] * abs(acc)
                rob += fr
            if fmod_on:  # the law's friction model: F^T f_nom into e (free until the posture)
                fr = (_fm_layer(ndof, dofs, m, Jbar, w, u, prm, o_fl, o_damp, veps_m, e, A3,
                                bl2) if bl_on else
                      _fm_cover(ndof, dofs, m, Jbar, w, u, prm, o_fl, o_damp, veps_m, e))
                rob += fr
            if d_told or paper_on:  # G = (D J)^T (D J), its lower triangle (all _chol reads)
                for a in range(m):
                    for b in range(a + 1):
                        acc = 0.0
                        for q in range(k):
                            acc += JJ[q * m + a] * JJ[q * m + b]
                        G[a * m + b] = acc
            for a in range(m):  # F = M xdd_d + bias + Chat u
                if not ff_on:  # Proposition 1's form: only a stuck torque's -J^T s
                    Fv[a] = -cJ[a] if has_s else 0.0
                    continue
                acc = 0.0
                for b in range(m):
                    acc += Lam[a * m + b] * ref[rr + 2 * m + b]
                acc2 = 0.0
                for b in range(m):
                    acc2 += chat[a * m + b] * u[b]
                if off_on:  # the adaptive offset: Chat u + b_hat
                    acc2 = acc2 + offa[a]
                Fv[a] = acc + bias[a] + acc2
                if fmod_on:  # + the friction model's nominal force
                    Fv[a] = Fv[a] + e[a]
                if has_s:  # a stuck torque is cancelled
                    Fv[a] = Fv[a] - cJ[a]
                if kf_on:  # the estimator's d^: - M d^
                    acc3 = 0.0
                    for b in range(m):
                        acc3 += Lam[a * m + b] * kfa[k_nd + b]
                    Fv[a] = Fv[a] - acc3
            aa = 0.0
            for a in range(m):
                aa += vx[a] * Xv[m + a]
            if not ff_on:  # Proposition 1: a = v1 X2 + w (-bias [+ J^T s]) - w (Chat u) + rob
                a2 = 0.0
                a3 = 0.0
                for a in range(m):
                    chu = 0.0  # (Chat u + b_hat)_a
                    for b in range(m):
                        chu += chat[a * m + b] * u[b]
                    if off_on:
                        chu = chu + offa[a]
                    a2 += w[a] * (-bias[a])
                    a3 += w[a] * chu
                aa = (aa + a2) - a3
            aa += rob
            if not ff_on and not has_s:  # no feedforward: y = 0
                for a in range(m):
                    y[a] = 0.0
            elif _chol(G, Ws, m):
                _chol_solve(Ws, m, Fv, y)
            else:  # J^T J singular: the readable loop's except branch (and its metric's)
                ip[I.i] = i
                return c.PY_STEP
            if acc_on:  # the acceleration metric: lgv <- c D J (J^T D^2 J)^-1 M v2
                for a in range(m):  # Fv <- M v2 (Fv is free once y is solved)
                    acc = 0.0
                    for b in range(m):
                        acc += Lam[a * m + b] * vx[m + b]
                    Fv[a] = acc
                _chol_solve(Ws, m, Fv, Fv)  # (J^T D^2 J)^-1 M v2
                beta = 0.0
                for a in range(m):
                    beta += vx[m + a] * vx[m + a]
                beta = cacc * beta  # beta' = c |v2|^2 = L_g V . fb
                for a in range(k):
                    acc = 0.0
                    for b in range(m):
                        acc += J[a * m + b] * Fv[b]
                    lgv[a] = cacc * acc
            if beta <= 0.0:
                pgain = 0.0
            else:
                hr = _py_hypot(aa, beta)
                pgain = (aa + hr) / beta if aa >= 0.0 else beta / (hr - aa)
                if gcap_on and fr > 0.0 and pgain > gcap:  # law_nd's gain cap
                    a0 = aa - fr  # the gain without the friction cover
                    r0 = _py_hypot(a0, beta)
                    pgain = max(gcap, (a0 + r0) / beta if a0 >= 0.0 else beta / (r0 - a0))
            for a in range(k):
                acc = 0.0
                for b in range(m):
                    acc += JJ[a * m + b] * y[b]
                tau[a] = -pgain * lgv[a] + acc
                if paper_on:  # u = tau / r (the paper's law commands forces)
                    tau[a] = tau[a] / prm[o_r + a]
            for a in range(m):  # Chat' = -Gamma w u^T
                acc = 0.0
                for b in range(m):
                    acc += prm[oG + a * m + b] * w[b]
                for b in range(m):
                    cdot[a * m + b] = -(acc * u[b])
            if off_on:  # b_hat' = -Gamma_b w (not projected)
                for a in range(m):
                    acc = 0.0
                    for b in range(m):
                        acc += prm[oGb + a * m + b] * w[b]
                    offa[m + a] = -acc
            if has_cb:  # the projection (law_nd.project_chat): R - lambda Gamma Chat
                nrm = 0.0
                for a in range(m * m):
                    nrm += chat[a] * chat[a]
                nrm = math.sqrt(nrm)
                if nrm >= cb * (1.0 - 1e-12):  # law_nd.ON_BALL: on the boundary, to rounding
                    radial = 0.0
                    for a in range(m * m):
                        radial += chat[a] * cdot[a]
                    if radial > 0.0:
                        cgc = 0.0  # <Chat, Gamma Chat>; gch = Gamma Chat (m, m)
                        for a in range(m):
                            for b in range(m):
                                acc = 0.0
                                for q in range(m):
                                    acc += prm[oG + a * m + q] * chat[q * m + b]
                                gch[a * m + b] = acc
                                cgc += chat[a * m + b] * acc
                        f = radial / cgc
                        for a in range(m * m):
                            cdot[a] = cdot[a] - f * gch[a]
                nn = 0.0  # the sampled step, radially back onto the ball
                for a in range(m * m):
                    gch[a] = chat[a] + dt * cdot[a]
                    nn += gch[a] * gch[a]
                nn = math.sqrt(nn)
                if nn > cb:
                    for a in range(m * m):
                        cdot[a] = ((cb / nn) * gch[a] - chat[a]) / dt
            if leak_on:  # the sigma-modification: Chat' - sigma Chat
                for a in range(m * m):
                    cdot[a] = cdot[a] - sig * chat[a]
            if dz_on:  # the dead zone: Chat frozen while |(X1, X2)| < d0
                s2 = 0.0
                for a in range(mm):
                    s2 += Xv[a] * Xv[a]
                if math.sqrt(s2) < d0:
                    for a in range(m * m):
                        cdot[a] = 0.0
            if comp_on:  # the composite adaptation: Chat' -= g_c / (v^2 + |u|^2) e u^T
                _composite(cdot, Lam, Jbar, kfa, k_nd, prm, o_fl, c_qvel, dofs, u, m, ndof,
                           gc, cv2, cveps)
        # --- the null-space posture (arm_loop._null_space, the law's health D) ---
        if null_on:  # u + Z y, y the least squares of (Nn Minv B^T D Z) y = rhs
            for q in range(nv):
                e[q] = 0.0
            for j in range(ndof):
                e[dofs[j]] = prm[o_qpost + j] - c_qpos[adr[j]]
            if nl > 0 or not _posture_square(  # (a closed chain: Minv_c, not M_q^-1)
                    nv, k, m, acts, c_nnz, c_radr, c_col, B, hl, Mq, Minv, JM, Lam, J3, axes,
                    bq, tau, e, c_qvel, om, ap, gram, pv):
                _householder(J, k, m, H, Hv)  # Z: null((D J_u)^T), J is D J_u here
                _null_z(Hv, k, m, Z)
                for a in range(k):  # MB = Minv B^T D (nv, k), over B's sparse columns
                    row = acts[a]
                    ra = c_radr[row]
                    nz = c_nnz[row]
                    for q in range(nv):
                        acc = 0.0
                        for l3 in range(nz):
                            l2 = c_col[ra + l3]
                            acc += Minv[q * nv + l2] * B[a * nv + l2]
                        MB[q * k + a] = acc * hl[2 * k + a]  # Minv B^T D
                # lhs = MB Z. Nn lhs = lhs: (D J_u)^T Z = Lam Jx MB Z = 0, so Jx lhs = 0 and the
                # loop's projection Nn = I - Jbar Jx changes lhs by rounding only (not applied)
                _mat_z(MB, Z, nv, k, r_null, lhs)
                for q in range(nv):  # rhs = Nn (a_post + Minv bq - MB u)
                    a2 = 0.0
                    for s2 in range(nv):
                        a2 += Minv[q * nv + s2] * bq[s2]
                    a3 = 0.0
                    for a in range(k):
                        a3 += MB[q * k + a] * tau[a]
                    rhs[q] = (om * om * e[q] - 2.0 * om * c_qvel[q]) + a2 - a3
                _project(rhs, nv, 1, m, Jbar, J3, axes, fh)
                # the cut-off scale ||Minv B^T||_2 lies in [fro / sqrt(min(nv, k)), fro]
                fro = 0.0
                for q in range(nv * k):
                    fro += MB[q] * MB[q]
                fro = math.sqrt(fro)
                low = fro / math.sqrt(float(min(nv, k)))
                for q in range(nv):
                    ap[q] = rhs[q]
                # (fewer rows than null directions, k - m > nv: more motors than dofs, the
                # SVD's cut below decides at once)
                smin = _qr_solve(lhs, nv, r_null, ap, An, gram, y) if nv >= r_null else 0.0
                if not smin > 1e-9 * fro:  # a direction near the cut: the SVD's own decision
                    _mat_z(MB, Z, nv, k, r_null, lhs)  # lhs again (the QR overwrote it)
                    _jacobi(lhs, 0, nv, r_null, Vm, 0, True)
                    refn = -1.0
                    for b in range(r_null):
                        y[b] = 0.0
                    anykeep = False
                    for j in range(r_null):
                        sj = _col_norm(lhs, nv, r_null, j)
                        if sj > 1e-9 * fro:
                            keepj = True
                        elif sj <= 1e-9 * low:
                            keepj = False
                        else:
                            if refn < 0.0:
                                refn = _norm2(MB, nv, k, gram, pv, pw)
                            keepj = sj > 1e-9 * refn
                        if keepj:
                            anykeep = True
                            d = 0.0
                            for q in range(nv):
                                d += lhs[q * r_null + j] * rhs[q]
                            d = d / (sj * sj)
                            for b in range(r_null):
                                y[b] += Vm[b * r_null + j] * d
                    if not anykeep:
                        for b in range(r_null):
                            y[b] = 0.0
                for a in range(k):  # Z y
                    acc = 0.0
                    for b in range(r_null):
                        acc += Z[a * r_null + b] * y[b]
                    pv[a] = acc
            for a in range(k):
                tau[a] = (tau[a] + pv[a]) * (1.0 if hl[2 * k + a] > 0.0 else 0.0)
        if pl_on:  # the command before the probe (ProbeLeak's u_law)
            _lk_save(lka, tau, nv, ndof, k)
        if prb_on and _arm_probe(pra, tau, J, hl, 2 * k, k, m, i) == 2:  # +-a along
            ip[I.i] = i  # null((D J_u)^T) (J is D J_u); near numpy's rank cut: Python's
            return c.PY_STEP
        if pl_on:  # ProbeLeak.push: the probe's joint torque B^T D (u - u_law)
            _lk_push(lka, tau, B, hl, 2 * k, nv, ndof, k)
        sat = False
        if lim_on:
            mx = 0.0
            for a in range(k):
                if prm[o_lim + a] != 0.0:
                    mx = max(mx, abs(tau[a]))
            ratio = mx / share
            if gov_on:  # the governor's flag: the command asked a motor beyond its limit
                gva[_GVS.over] = 1.0 if ratio > 1.0 else 0.0
            if ratio > 1.0:
                for a in range(k):
                    tau[a] = tau[a] / ratio
                sat = True
                if aw_on:  # the anti-windup: Chat (and b_hat) held on this sample
                    for a in range(m * m):
                        cdot[a] = 0.0
                    if off_on:
                        for a in range(m):
                            offa[m + a] = 0.0
        fin = True
        for a in range(k):
            if not math.isfinite(tau[a]):
                fin = False
        if not fin:
            ip[I.i] = i
            return c.PY_STEP
        if kf_on:  # the model's error acceleration over the coming step; the state moves on
            for b in range(m):  # J^T (D u + s) - bias - Chat (X2 + xdot_d)
                acc = 0.0
                for a in range(k):
                    acc += J[a * m + b] * tau[a]
                if has_s:
                    acc += col[b]
                acc2 = 0.0
                for a in range(m):  # (the peer's oracle knows C)
                    acc2 += (prm[oC + b * m + a] if peer_on else chat[b * m + a]) * u[a]
                kfa[k_fc + b] = acc - bias[b] - acc2
                if off_on:  # the modelled offset too
                    kfa[k_fc + b] = kfa[k_fc + b] - offa[b]
            for a in range(m):  # Lam^-1 (...) = A3 (...)
                acc = 0.0
                for b in range(m):
                    acc += A3[a * m + b] * kfa[k_fc + b]
                kfa[k_ao + a] = acc
            for a in range(m):
                kfa[k_a + a] = kfa[k_ao + a] - ref[rr + 2 * m + a]
                kfa[k_p + a] = kfa[k_np + a]
                kfa[k_v + a] = kfa[k_nv + a]
                kfa[k_d + a] = kfa[k_nd + a]
            kfa[k_st] = 1.0
        if det_on:  # the detector's state moves on; the model's joint acceleration
            for j in range(ndof):
                da[g_p + j], da[g_v + j], da[g_d + j] = da[g_np + j], da[g_nv + j], da[g_nd + j]
                RES[i * ndof + j] = da[g_r + j]
            da[g_st] = 1.0
            if da[g_nc + 3] != 0.0:  # the residual into the history
                slot = (int(da[g_c + 4]) % cap) * ndof
                for j in range(ndof):
                    da[g_ring + slot + j] = da[g_r + j]
                da[g_c + 4] = da[g_c + 4] + 1.0
            da[g_c], da[g_c + 1], da[g_c + 2] = da[g_nc], da[g_nc + 1], da[g_nc + 2]
            da[g_c + 3], da[g_c + 5] = da[g_nc + 4], da[g_nc + 5]
            for j in range(ndof):  # the samples since each joint was seen at its limit
                da[g_age + j] = da[g_nage + j]
            if pl_on:  # the leak's filter, torque and history move on
                _lk_commit(lka, nv, ndof, k)
            # aq_prev = (Minv (B^T (D u + s) - b_q - fl tanh(qd / v_eps)))[dofs], the law's D, s
            for q in range(nv):
                acc = 0.0
                for a in range(k):
                    acc += B[a * nv + q] * (hl[2 * k + a] * tau[a] + hl[3 * k + a])
                da[g_w1 + q] = acc - bq[q] + (-prm[o_fl + q]) * math.tanh(c_qvel[q] / veps)
            for j in range(ndof):
                acc = 0.0
                for q in range(nv):
                    acc += Minv[dofs[j] * nv + q] * da[g_w1 + q]
                da[g_aq + j] = acc
            for f2 in range(nf):  # the joint torque a faulted motor takes away: (u - d u - s) h
                jm = int(da[g_fi + f2])
                du = tau[jm] - (hl[jm] * tau[jm] + hl[k + jm])
                for q in range(nv):  # g = Minv B_j^T, h = g M_q (arm_loop._motor_directions)
                    acc = 0.0
                    for q2 in range(nv):
                        acc += Minv[q * nv + q2] * B[jm * nv + q2]
                    da[g_w2 + q] = acc
                for j in range(ndof):
                    acc = 0.0
                    for q in range(nv):
                        acc += da[g_w2 + q] * Mq[q * nv + dofs[j]]
                    LOST[(i * nf + f2) * ndof + j] = du * acc
        E2 = 0.0  # W = V + 1/2 tr(E^T Gamma^-1 E), E = Chat - C
        for a in range(m):
            for b in range(m):
                acc = 0.0
                for q in range(m):
                    acc += prm[oGi + a * m + q] * (chat[q * m + b] - prm[oC + q * m + b])
                E2 += (chat[a * m + b] - prm[oC + a * m + b]) * acc
        # the computed torque's W = X^T P X (its P in prm), PD+'s E; Slotine-Li's V + 1/2
        # tr(E^T Gamma^-1 E) with its own Gamma^-1 in prm
        Wv = V if (peer_on or cp_on == 1) else V + 0.5 * E2
        if off_on:  # + 1/2 (b_hat - b)^T Gamma_b^-1 (b_hat - b)
            E3 = 0.0
            for a in range(m):
                acc = 0.0
                for b in range(m):
                    acc += prm[oGbi + a * m + b] * (offa[b] - prm[o_bt + b])
                E3 += (offa[a] - prm[o_bt + a]) * acc
            Wv = Wv + 0.5 * E3
        # --- actuation: ctrl = (r (d u + s) - f_bias) / gain, the plant's d and s ---
        for a in range(k):
            ac = acts[a]
            fb = prm[o_b0 + a] + prm[o_b1 + a] * p_alen[ac] + prm[o_b2 + a] * p_avel[ac]
            ua = hl[a] * tau[a] + hl[k + a]  # what the motor gives: d u + s
            p_ctrl[ac] = (prm[o_r + a] * ua - fb) / prm[o_gain + a]
        # the true end effector and the hidden force -C xdot on it
        if own:
            if site >= 0:
                for d3 in range(3):
                    pt[d3] = p_site[3 * site + d3]
            else:
                for d3 in range(3):
                    pt[d3] = p_xpos[3 * body + d3] + (
                        p_xmat[9 * body + 3 * d3] * prm[o_off]
                        + p_xmat[9 * body + 3 * d3 + 1] * prm[o_off + 1]
                        + p_xmat[9 * body + 3 * d3 + 2] * prm[o_off + 2])
            _call_jac(fjac, pm, pd, base + 8 * sPJ, 0, base + 8 * spt, body)
            JP = PJ
        else:
            for d3 in range(3):
                pt[d3] = p3[d3]
            JP = J3
        for d3 in range(3):
            acc = 0.0
            for q in range(nv):
                acc += JP[d3 * nv + q] * p_qvel[q]
            xt[d3] = acc
        for d3 in range(3):
            fh[d3] = 0.0
        for a in range(m):
            acc = 0.0
            for b in range(m):
                acc += prm[oC + a * m + b] * xt[axes[b]]
            fh[axes[a]] = -acc
            if bt_on:  # the hidden constant offset
                fh[axes[a]] = fh[axes[a]] - prm[o_bt + a]
        for q in range(nv):
            p_qfrc[q] = JP[q] * fh[0] + JP[nv + q] * fh[1] + JP[2 * nv + q] * fh[2]
        # --- the sample's row ---
        T[i] = i * dt
        for a in range(m):
            X[i * mm + a] = pt[axes[a]] - ref[rr + a]
            X[i * mm + m + a] = xt[axes[a]] - ref[rr + m + a]
            if kf_on:  # the measured error; the estimate
                XM[i * mm + a] = kfa[k_zm + a]
                XM[i * mm + m + a] = kfa[k_zm + m + a]
                XE[i * mm + a] = Xv[a]
                XE[i * mm + m + a] = Xv[m + a]
            else:
                XM[i * mm + a] = Xv[a]
                XM[i * mm + m + a] = Xv[m + a]
        for a in range(k):
            U[i * k + a] = tau[a]
        for a in range(m * m):
            CH[i * m * m + a] = chat[a]
        if off_on:
            for a in range(m):
                BH[i * m + a] = offa[a]
        Vr[i] = V
        Wr[i] = Wv
        Ar[i] = aa
        BEr[i] = beta
        SAT[i] = 1 if sat else 0
        for d3 in range(3):
            EE[3 * i + d3] = pt[d3]
        for j in range(nadr):
            QP[i * nadr + j] = p_qpos[adr[j]]
        CO[i] = cond
        for j in range(nb):
            bb = bids[j]
            for d3 in range(3):
                BPOS[(i * nb + j) * 3 + d3] = p_xpos[3 * bb + d3]
            for d3 in range(4):
                BQ[(i * nb + j) * 4 + d3] = p_xquat[4 * bb + d3]
        if enc_on:  # the sample is the kernel's: the encoders' state moves on
            sq = 2 * nadr + 1
            for j in range(nadr):
                if encv_on:
                    sens[nadr + j] = sens[sq + nadr + ndof + j]
                qj = p_qpos[adr[j]]  # q_prev: the quantised position, before the noise
                sens[j] = _rint(qj / qres) * qres
            sens[2 * nadr] = 1.0
        if i == last:
            ip[I.i] = i
            return c.DONE
        _call2(fn2, pm, pd)
        for a in range(m * m):
            chat[a] = chat[a] + dt * cdot[a]
        if off_on:
            for a in range(m):
                offa[a] = offa[a] + dt * offa[m + a]
        i += 1
        if every > 0 and (i - 1) % every == 0:
            ip[I.i] = i
            return c.PROGRESS


def build() -> tuple[bytes, str, list[str]]:
    """(the kernel's object code, its symbol, the external symbols it declares)."""
    lib = arm_kernel._library
    declared = []
    for line in lib.get_llvm_str().splitlines():
        if line.startswith("declare "):
            name = line.split("@", 1)[1].split("(", 1)[0].strip('"')
            if not name.startswith("llvm."):
                declared.append(name)
    return lib._get_compiled_object(), arm_kernel.native_name, sorted(set(declared))
