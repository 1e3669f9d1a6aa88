"""Builds the compiled loop of :mod:`clfadapt.sim.compiled` with numba (imported only to build
it: a run loads the built object code with llvmlite alone, see :func:`build`).

Low-level helpers (numba intrinsics: a call through a C address, loads from an address,
bitcasts, fma), the law of :mod:`clfadapt.taskspace.law_compiled` jitted, the manipulator's
task-space state (``ManipulatorView._update``, in the same order of operations) and the loop,
``kernel(pp, ip, fp) -> code``, a C function over three arrays of its arguments (addresses,
integers, floats: :data:`clfadapt.sim.compiled_abi.PP` ...). No Python object, allocation or
exception is in it (``error_model="numpy"``, pointers instead of arrays), so its object code
needs nothing of numba's at run time.
"""

from __future__ import annotations

import math
import types as pytypes
from typing import Any

from llvmlite import ir
from numba import cfunc, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from clfadapt.sim import compiled_abi as c
from clfadapt.sim import governor_compiled, hidden_compiled
from clfadapt.taskspace import detect_compiled, law_compiled, peers_compiled, preload_compiled

__all__ = ["build"]

SOURCE_SHA256 = c.source_digest(__file__)  # the code this process imported (the kernel cache key)

_JIT = {"error_model": "numpy"}
_F64P = types.CPointer(types.float64)
_I64P = types.CPointer(types.int64)
_I32P = types.CPointer(types.int32)


@intrinsic
def _call_rne(typingctx: Any, fn: Any, a: Any, b: Any, out: Any) -> Any:
    """Call MuJoCo's ``void mj_rne(const mjModel*, mjData*, int flg_acc, mjtNum* result)`` at
    address ``fn`` with ``(a, b, 0, out)``: the bias without acceleration."""
    sig = types.void(types.intp, types.intp, types.intp, types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64, i32 = ir.IntType(64), ir.IntType(32)
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [i64, i64, i32, i64])
                             .as_pointer())
        builder.call(f, [args[1], args[2], ir.Constant(i32, 0), args[3]])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _call2(typingctx: Any, fn: Any, a: Any, b: Any) -> Any:
    """Call the C function ``void f(void*, void*)`` at address ``fn`` with ``(a, b)``."""
    sig = types.void(types.intp, types.intp, types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64 = ir.IntType(64)
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [i64, i64]).as_pointer())
        builder.call(f, [args[1], args[2]])
        return context.get_dummy_value()

    return sig, codegen


def _pointer(kind: Any, llty: Any) -> Any:
    @intrinsic
    def cast(typingctx: Any, addr: Any) -> Any:
        sig = types.CPointer(kind)(types.intp)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.inttoptr(args[0], llty.as_pointer())

        return sig, codegen

    return cast


_f64p = _pointer(types.float64, ir.DoubleType())  # address -> float64*
_i64p = _pointer(types.int64, ir.IntType(64))
_i32p = _pointer(types.int32, ir.IntType(32))


@intrinsic
def _fma(typingctx: Any, a: Any, b: Any, cc: Any) -> Any:
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        d = ir.DoubleType()
        f = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]),
                                           "llvm.fma.f64")
        return builder.call(f, args)

    return sig, codegen


@intrinsic
def _f64_bits(typingctx: Any, x: Any) -> Any:
    sig = types.int64(types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen


@intrinsic
def _bits_f64(typingctx: Any, b: Any) -> Any:
    sig = types.float64(types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


def _jit_law(module: Any = law_compiled, **bind: Any) -> dict[str, Any]:
    """A kernel source's functions jitted (law_compiled's, detect_compiled's), over a copy
    of its globals in which the primitives are the intrinsics above, ``bind``'s names are
    the given (jitted) functions and each name of ``COMPILED`` is its jitted self."""
    ns = dict(vars(module))
    ns.update(_fma=_fma, _f64_bits=_f64_bits, _bits_f64=_bits_f64, **bind)
    for name in module.COMPILED:
        f = vars(module)[name]
        ns[name] = njit(**_JIT)(pytypes.FunctionType(f.__code__, ns, name, f.__defaults__))
    return ns


_LAW = _jit_law()
_law, _w_value, _py_hypot = _LAW["law"], _LAW["w_value"], _LAW["py_hypot"]
_DET = _jit_law(detect_compiled)
_det_check, _det_store, _det_restart = _DET["check"], _DET["store"], _DET["restart"]
_GOV = _jit_law(governor_compiled)
_gov_row, _gov_path = _GOV["row"], _GOV["path"]
_adversarial = _jit_law(hidden_compiled)["adversarial"]
_PEER = _jit_law(peers_compiled, _hypot=_py_hypot)  # Sontag's p_s with CPython's hypot
_peer, _peer_w = _PEER["peer"], _PEER["peer_w"]
_probe = _jit_law(preload_compiled)["probe"]  # the detector's probe (--detect-probe)


@njit(**_JIT)
def _cond_2col(a: float, b: float, cc: float) -> float:
    """clfadapt.robots.base.cond_2col."""
    lmax = 0.5 * (a + cc) + _py_hypot(0.5 * (a - cc), b)
    if lmax <= 0.0:
        return math.inf
    lmin = (a * cc - b * b) / lmax
    if lmin <= 0.0:
        return math.inf
    return math.sqrt(lmax / lmin)


@njit(**_JIT)
def _pm_state(efc: Any, Mv: Any, qv: Any, qp: Any, qb: Any, gi: Any, gf: Any,
              J: Any) -> tuple:
    """ManipulatorView._update: fills J (3, 2) row-major, returns (x1x, x1y, x2x, x2y, m00,
    m01, m11, bx, by, cond, ok). ``ok`` is False where the view raises (a chain exactly
    stretched or folded)."""
    kxx, kxy, kyy, qx, qy, dx, dy = gi[30], gi[31], gi[32], gi[33], gi[34], gi[35], gi[36]
    m00 = Mv[kxx] if kxx >= 0 else 0.0  # task-space mass, starting from the EE's own
    m01 = Mv[kxy] if kxy >= 0 else 0.0
    m11 = Mv[kyy] if kyy >= 0 else 0.0
    bx = qb[dx]
    by = qb[dy]
    a00 = 0.0  # J^T J
    a01 = 0.0
    a11 = 0.0
    for ch in range(3):
        b = 12 + 6 * ch
        o, ia, ip, ka, kb, kc = gi[b], gi[b + 1], gi[b + 2], gi[b + 3], gi[b + 4], gi[b + 5]
        sg = gf[ch]
        ga = efc[gi[o]] * sg  # G_i of the tip: rows x, y; cols theta_i, phi_i
        gb = efc[gi[o + 1]] * sg
        gc = efc[gi[o + 2]] * sg
        gd = efc[gi[o + 3]] * sg
        det = ga * gd - gb * gc
        if det == 0.0:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.inf, False
        s00 = gd / det
        s01 = -gb / det
        s10 = -gc / det
        s11 = ga / det
        w1 = qv[ia]
        w2 = w1 + qv[ip]
        w1 *= w1
        w2 *= w2
        cx = w1 * (gc - gd) + w2 * gd
        cy = -(w1 * (ga - gb) + w2 * gb)
        v0 = s00 * cx + s01 * cy  # (Sdot xd)_i = S_i c_i
        v1 = s10 * cx + s11 * cy
        maa = Mv[ka] if ka >= 0 else 0.0
        mpa = Mv[kb] if kb >= 0 else 0.0
        mpp = Mv[kc] if kc >= 0 else 0.0
        u00 = maa * s00 + mpa * s10  # M_i S_i
        u01 = maa * s01 + mpa * s11
        u10 = mpa * s00 + mpp * s10
        u11 = mpa * s01 + mpp * s11
        m00 += s00 * u00 + s10 * u10  # + S_i^T M_i S_i
        m01 += s00 * u01 + s10 * u11
        m11 += s01 * u01 + s11 * u11
        h0 = qb[ia] + maa * v0 + mpa * v1  # qfrc_bias + M Sdot xd
        h1 = qb[ip] + mpa * v0 + mpp * v1
        bx += s00 * h0 + s10 * h1
        by += s01 * h0 + s11 * h1
        a00 += s00 * s00
        a01 += s00 * s01
        a11 += s01 * s01
        J[2 * ch] = s00
        J[2 * ch + 1] = s01
    x1x = qp[qx] + gf[3] - gf[5]
    x1y = qp[qy] + gf[4] - gf[6]
    return (x1x, x1y, qv[dx], qv[dy], m00, m01, m11, bx, by, _cond_2col(a00, a01, a11), True)


@njit(**_JIT)
def _round_even(x: float) -> float:
    """Python's ``round(x)`` (ties to even) as a float, for |x| < 2^52."""
    t = float(int(x))  # towards zero
    f = t - 1.0 if t > x else t  # floor
    d = x - f  # exact
    if d > 0.5:
        return f + 1.0
    if d < 0.5:
        return f
    h = f * 0.5
    return f if h == float(int(h)) else f + 1.0


@njit(**_JIT)
def _encoders(qp: Any, ep: Any, es: Any) -> tuple:
    """EncoderSensor.position: (px, py, ok) [m], the quantised joints' least-squares forward
    kinematics (clfadapt.robots.planar_pm.planar_pm_fk) warm-started from the last estimate;
    ok False where it raises (a singular normal matrix or an elbow on the EE)."""
    dq = ep[0]
    b0x = ep[12] + ep[18] * math.cos(_round_even(qp[int(ep[6])] / dq) * dq - ep[9])
    b1x = ep[14] + ep[19] * math.cos(_round_even(qp[int(ep[7])] / dq) * dq - ep[10])
    b2x = ep[16] + ep[20] * math.cos(_round_even(qp[int(ep[8])] / dq) * dq - ep[11])
    b0y = ep[13] + ep[18] * math.sin(_round_even(qp[int(ep[6])] / dq) * dq - ep[9])
    b1y = ep[15] + ep[19] * math.sin(_round_even(qp[int(ep[7])] / dq) * dq - ep[10])
    b2y = ep[17] + ep[20] * math.sin(_round_even(qp[int(ep[8])] / dq) * dq - ep[11])
    es[6] = 1.0 if (_round_even(qp[int(ep[6])] / dq) == ep[24]  # at_target_cell: the
                    and _round_even(qp[int(ep[7])] / dq) == ep[25]  # target's own counts
                    and _round_even(qp[int(ep[8])] / dq) == ep[26]) else 0.0
    if es[0] != 0.0:
        cx = es[1]
        cy = es[2]
    else:
        cx = ep[4]
        cy = ep[5]
    for _ in range(30):
        s00 = 0.0
        s01 = 0.0
        s11 = 0.0
        g0 = 0.0
        g1 = 0.0
        for ch in range(3):
            if ch == 0:
                ex, ey = b0x, b0y
            elif ch == 1:
                ex, ey = b1x, b1y
            else:
                ex, ey = b2x, b2y
            ux = cx - ex
            uy = cy - ey
            d = _py_hypot(ux, uy)
            if d == 0.0:
                return 0.0, 0.0, False
            ux /= d
            uy /= d
            r = d - ep[21 + ch]
            s00 += ux * ux
            s01 += ux * uy
            s11 += uy * uy
            g0 += ux * r
            g1 += uy * r
        det = s00 * s11 - s01 * s01
        if not det > 1e-12:
            return 0.0, 0.0, False
        dx = -(s11 * g0 - s01 * g1) / det
        dy = -(s00 * g1 - s01 * g0) / det
        cx += dx
        cy += dy
        if dx * dx + dy * dy <= 1e-13 * 1e-13:
            break
    return cx, cy, True


@njit(**_JIT)
def _kf_step(kf: Any, b: int, z1x: float, z1y: float, z2x: float, z2y: float, ax: float,
             ay: float) -> tuple:
    """TaskSpaceKalman.step on the filter block at ``kf[b]`` (compiled_abi.KF_W floats), in
    its order of operations: (px, py, vx, vy)."""
    vm = kf[b + 1] != 0.0
    if kf[b + 8] == 0.0:  # the first call: p = z1, v = z2 (or 0), d = 0
        kf[b + 8] = 1.0
        kf[b + 9] = z1x
        kf[b + 10] = z1y
        if vm:
            kf[b + 11] = z2x
            kf[b + 12] = z2y
        else:
            kf[b + 11] = 0.0
            kf[b + 12] = 0.0
        kf[b + 13] = 0.0
        kf[b + 14] = 0.0
        return kf[b + 9], kf[b + 10], kf[b + 11], kf[b + 12]
    dt = kf[b]
    k00 = kf[b + 2]
    k10 = kf[b + 4]
    k20 = kf[b + 6]
    dx = kf[b + 13]
    dy = kf[b + 14]
    vx = kf[b + 11] + dt * (ax + dx)
    vy = kf[b + 12] + dt * (ay + dy)
    px = kf[b + 9] + dt * vx
    py = kf[b + 10] + dt * vy
    ex = z1x - px
    ey = z1y - py
    if vm:
        k01 = kf[b + 3]
        k11 = kf[b + 5]
        k21 = kf[b + 7]
        fx = z2x - vx
        fy = z2y - vy
        px += k00 * ex + k01 * fx
        py += k00 * ey + k01 * fy
        vx += k10 * ex + k11 * fx
        vy += k10 * ey + k11 * fy
        dx += k20 * ex + k21 * fx
        dy += k20 * ey + k21 * fy
    else:
        px += k00 * ex
        py += k00 * ey
        vx += k10 * ex
        vy += k10 * ey
        dx += k20 * ex
        dy += k20 * ey
    kf[b + 9] = px
    kf[b + 10] = py
    kf[b + 11] = vx
    kf[b + 12] = vy
    kf[b + 13] = dx
    kf[b + 14] = dy
    return px, py, vx, vy


P, I, F = c.PP, c.IP, c.FP  # slot numbers, frozen into the code


@intrinsic
def _call_jac(typingctx: Any, fn: Any, m: Any, d: Any, jacp: Any, point: Any, body: Any
              ) -> Any:
    """Call MuJoCo's ``void mj_jac(const mjModel*, const mjData*, mjtNum* jacp, mjtNum* jacr,
    const mjtNum point[3], int body)`` at address ``fn`` with ``(m, d, jacp, NULL, point,
    body)``: the (3, nv) translational Jacobian of a point on a body."""
    sig = types.void(types.intp, types.intp, types.intp, types.intp, types.intp, types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64, i32 = ir.IntType(64), ir.IntType(32)
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [i64, i64, i64, i64, i64,
                                                                      i32]).as_pointer())
        builder.call(f, [args[1], args[2], args[3], ir.Constant(i64, 0), args[4],
                         builder.trunc(args[5], i32)])
        return context.get_dummy_value()

    return sig, codegen


@njit(**_JIT)
def _model_tail(nfw: Any) -> int:
    """Where the controller model's plan (compiled._model_plan) goes on after its stages and
    mj_rne: the index of its copy count."""
    return nfw[0] + 2


@njit(**_JIT)
def _model_copy(nfw: Any) -> None:
    """The plan's copies (count, then [dst, src, n doubles] each): the plant's kinematics,
    which the model's mj_kinematics would compute from the same qpos and geometry."""
    b = _model_tail(nfw)
    for n in range(nfw[b]):
        o = b + 1 + 3 * n
        dst = _f64p(nfw[o])
        src = _f64p(nfw[o + 1])
        for j in range(nfw[o + 2]):
            dst[j] = src[j]


@njit(**_JIT)
def _model_jac(nfw: Any, nmp: int, ndp: int, nv: int) -> None:
    """The plan's connects (count, mj_jac, the rows' buffer, a scratch, then [point 1, body 1,
    point 2, body 2] each): row block e of the buffer = jac(point 1) - jac(point 2), as
    mj_instantiateEquality's dense rows (mj_jacDifPair: mj_jac twice, mju_sub)."""
    b = _model_tail(nfw)
    b += 1 + 3 * nfw[b]
    w = 3 * nv
    rows = _f64p(nfw[b + 2])
    scr = _f64p(nfw[b + 3])
    for e in range(nfw[b]):
        o = b + 4 + 4 * e
        _call_jac(nfw[b + 1], nmp, ndp, nfw[b + 2] + 8 * w * e, nfw[o], nfw[o + 1])
        _call_jac(nfw[b + 1], nmp, ndp, nfw[b + 3], nfw[o + 2], nfw[o + 3])
        for j in range(w):
            rows[w * e + j] = rows[w * e + j] - scr[j]


@njit(**_JIT)
def _model_efc(nfw: Any, ndp: int, efc_off: int) -> Any:
    """The constraint rows the model's view reads: the plan's buffer where it computes the
    connects' rows itself, else the model's efc_J (it lives in the arena: read each step)."""
    b = _model_tail(nfw)
    b += 1 + 3 * nfw[b]
    if nfw[b] > 0:
        return _f64p(nfw[b + 2])
    return _f64p(_i64p(ndp + efc_off)[0])

KP = c.KP


@njit(**_JIT)
def _coriolis(mp: int, cfp: int, cfv: int, cdp: int, efc_off: int, Mv: Any, qv: Any,
              qp: Any, qb: Any, qplant: Any, nq: int, nv: int, gi: Any, gf: Any, J: Any,
              lp: Any, k: int) -> bool:
    """``CoriolisProbe.symbols``: the plant's qpos into the probe's mjData at zero velocity,
    mj_fwdPosition, the velocity map S from its efc_J (``ManipulatorView.velocity_map``),
    then for v = (1, 0), (0, 1), (1, 1) qvel = S v, mj_fwdVelocity and the view's bias
    (``_pm_state``); the six symbols into ``lp`` (``peers_compiled.PV_SYM``). False where the
    probe's view raises."""
    for j in range(nq):
        qp[j] = qplant[j]
    for j in range(nv):
        qv[j] = 0.0
    _call2(cfp, mp, cdp)
    efc = _f64p(_i64p(cdp + efc_off)[0])
    dx, dy = gi[40], gi[41]
    b0x = b0y = b1x = b1y = b2x = b2y = 0.0
    for case in range(3):
        for j in range(nv):
            qv[j] = 0.0
        e0 = 1.0 if case != 1 else 0.0  # v = (e0, e1)
        e1 = 1.0 if case != 0 else 0.0
        qv[dx] = e0
        qv[dy] = e1
        for ch in range(3):
            b = 12 + 6 * ch
            o, ia, ip_ = gi[b], gi[b + 1], gi[b + 2]
            sg = gf[ch]
            ga = sg * efc[gi[o]]
            gb = sg * efc[gi[o + 1]]
            gc = sg * efc[gi[o + 2]]
            gd = sg * efc[gi[o + 3]]
            det = ga * gd - gb * gc
            if det == 0.0:
                return False
            s00 = gd / det
            s01 = -gb / det
            s10 = -gc / det
            s11 = ga / det
            if case == 0:
                qv[ia] = s00
                qv[ip_] = s10
            elif case == 1:
                qv[ia] = s01
                qv[ip_] = s11
            else:
                qv[ia] = s00 + s01
                qv[ip_] = s10 + s11
        _call2(cfv, mp, cdp)
        efc = _f64p(_i64p(cdp + efc_off)[0])
        (_a, _b, _c, _d, _m0, _m1, _m2, bx, by, cond, ok) = _pm_state(
            efc, Mv, qv, qp, qb, gi, gf, J)
        if not ok or cond > gf[7]:
            return False
        if case == 0:
            b0x, b0y = bx, by
        elif case == 1:
            b1x, b1y = bx, by
        else:
            b2x, b2y = bx, by
    o = law_compiled.LP_VEC + 5 * k + peers_compiled.PV_SYM
    lp[o] = b0x  # c111, c112, c122, c211, c212, c222
    lp[o + 1] = 0.5 * (b2x - b0x - b1x)
    lp[o + 2] = b1x
    lp[o + 3] = b0y
    lp[o + 4] = 0.5 * (b2y - b0y - b1y)
    lp[o + 5] = b1y
    return True


@cfunc(types.int64(types.intp, types.intp, types.intp), **_JIT)
def kernel(pp_addr: int, ip_addr: int, fp_addr: int) -> int:
    """Steps from sample ``ip[I.i]`` (``ip[I.resume]``: its row is written, go on after the
    commit) until a stop or the row of ``ip[I.stop_at]``; returns the code, the sample is
    left in ``ip[I.i]``. ``st``: [Chat (4), x (4), cond, Chat' (4), tau (k), J (2 k)] (x the
    true state: the hidden force acts on it). With ``ip[I.track]`` the law and the row get
    X - x_d and the reference's xdot_d, xddot_d from ``ref`` (6 floats a sample, from sample
    ``ip[I.ref0]`` on; the caller fills them up to ``stop_at`` before each call)."""
    pp = _i64p(pp_addr)
    ip = _i64p(ip_addr)
    fp = _f64p(fp_addr)
    fn1, fn2, mp, dp, efc_off = pp[P.step1], pp[P.step2], pp[P.model], pp[P.data], pp[P.efc]
    Mv, qv, qp, qb = _f64p(pp[P.M]), _f64p(pp[P.qvel]), _f64p(pp[P.qpos]), _f64p(pp[P.bias])
    ctrl, qfrc = _f64p(pp[P.ctrl]), _f64p(pp[P.qfrc])
    warn, wl, masks = _i32p(pp[P.warn]), _i64p(pp[P.wl]), _i64p(pp[P.masks])
    gi, gf, lp, hp = _i64p(pp[P.gi]), _f64p(pp[P.gf]), _f64p(pp[P.lp]), _f64p(pp[P.hp])
    Cw, table, st = _f64p(pp[P.Cw]), _f64p(pp[P.table]), _f64p(pp[P.st])
    snap_rows, snap_src = _f64p(pp[P.snap_rows]), _f64p(pp[P.snap_src])
    anchor_rows, anchor_src = _f64p(pp[P.anchor_rows]), _f64p(pp[P.anchor_src])
    ref = _f64p(pp[P.ref])
    track, ref0 = ip[I.track] != 0, ip[I.ref0]
    nz0 = ip[I.nz0]
    ap, act_st, cmd, overs = _f64p(pp[P.act]), _f64p(pp[P.act_st]), _f64p(pp[P.cmd]), \
        _f64p(pp[P.over])
    has_act = ip[I.has_act] != 0
    sv, ev = _f64p(pp[P.sv]), _f64p(pp[P.ev])
    sup = ip[I.sup] != 0
    nz, xm = _f64p(pp[P.nz]), _f64p(pp[P.xm])
    ep, es = _f64p(pp[P.enc]), _f64p(pp[P.enc_st])
    sensed = ip[I.sensed] == 1
    encoded = ip[I.sensed] == 2
    kf, xe, xo = _f64p(pp[P.kf]), _f64p(pp[P.xe]), _f64p(pp[P.xo])
    est = ip[I.est]
    pf, dob = ip[I.pf] != 0, ip[I.dob] != 0
    has_model = ip[I.model] != 0
    nq, nv = ip[I.nq], ip[I.nv]
    nfw, nmp, ndp = _i64p(pp[P.nfwd]), pp[P.nmodel], pp[P.ndata]
    nMv, nqv, nqp, nqb = _f64p(pp[P.nM]), _f64p(pp[P.nqvel]), _f64p(pp[P.nqpos]), \
        _f64p(pp[P.nbias])
    ngi, ngf = _i64p(pp[P.ngi]), _f64p(pp[P.ngf])
    dpv, dsv, dl = _f64p(pp[P.dp]), _f64p(pp[P.ds]), _f64p(pp[P.dl])
    detm, dlog = ip[I.det], ip[I.dlog]
    has_lim = ap[0] != 0.0
    alim = ap[1]
    nf = int(ap[2])
    i, stop_at, resume, steps = ip[I.i], ip[I.stop_at], ip[I.resume], ip[I.steps]
    warn0, has_w, every = ip[I.warn0], ip[I.has_w] != 0, ip[I.every]
    nw, wstride, ncols = ip[I.nw], ip[I.wstride], ip[I.ncols]
    snap_w, anchor_w = ip[I.snap_w], ip[I.anchor_w]
    dt, lim2, limit = fp[F.dt], fp[F.lim2], fp[F.limit]
    k = int(lp[law_compiled.LP_K])
    tau_at = 13
    J = _f64p(pp[P.st] + 8 * (13 + k))
    Jp = _f64p(pp[P.jt]) if has_model else J  # the plant's J (the law's is the model's)
    tau = _f64p(pp[P.st] + 8 * tau_at)
    cond_max = gf[7]
    nan_from = hp[11]
    C11, C12, C21, C22 = hp[1], hp[2], hp[3], hp[4]
    sinus = hp[0] == 1.0
    adverse = hp[0] == hidden_compiled.KIND_ADVERSARIAL  # d(t, X): the sample's M kept in hp
    gov = ip[I.gov] == 1  # a governed reference: its rows follow the run (ref: one row)
    own_path = ip[I.gov] == 2  # a path the kernel evaluates at t itself (ref: one row)
    peer = ip[I.peer] != 0  # a peer controller instead of the one law (peers_compiled)
    cor = ip[I.cor] != 0  # the peer's Coriolis probe: its private mjData
    cfp, cfv, cdp = pp[P.cfp], pp[P.cfv], pp[P.cdata]
    cMv, cqv, cqp, cqb = _f64p(pp[P.cM]), _f64p(pp[P.cqvel]), _f64p(pp[P.cqpos]), \
        _f64p(pp[P.cbias])
    cJ = _f64p(pp[P.cJ])
    gpv, gsv, glv, gxv = _f64p(pp[P.gp]), _f64p(pp[P.gs]), _f64p(pp[P.gl]), _f64p(pp[P.gx])
    prv = _f64p(pp[P.pr])
    probed = prv[preload_compiled.PR_AMP] > 0.0  # the supervisor's probe (--detect-probe)
    while True:
        if resume != 1:  # 0: a new sample; 2: the sample again from its state, after TOLD
            # (or DECLARE); 3: the same, its detector's check again (after GROW)
            if resume == 0:
                _call2(fn1, mp, dp)
            t = i * dt
            efc = _f64p(_i64p(dp + efc_off)[0])  # efc_J lives in the arena: read it each step
            (x1x, x1y, x2x, x2y, m00, m01, m11, bx, by, cond, ok) = _pm_state(
                efc, Mv, qv, qp, qb, gi, gf, Jp)
            st[8] = cond
            if adverse:
                hp[hidden_compiled.HP_M] = m00
                hp[hidden_compiled.HP_M + 1] = m01
                hp[hidden_compiled.HP_M + 2] = m11
            if not ok or cond > cond_max:
                ip[I.i] = i
                return c.STATE_FAIL
            st[4] = x1x
            st[5] = x1y
            st[6] = x2x
            st[7] = x2y
            ss = x1x * x1x + x1y * x1y + x2x * x2x + x2y * x2y
            if not ss < lim2:  # divergence_message decides exactly
                if not math.isfinite(ss) or math.sqrt(ss) > limit:
                    ip[I.i] = i
                    return c.DIVERGED
            e1x = x1x  # what the controller sees
            e1y = x1y
            e2x = x2x
            e2y = x2y
            if sensed:  # GaussianNoise.measure: the stream's row of this sample added
                q = 4 * (i - nz0)
                e1x = x1x + nz[q]
                e1y = x1y + nz[q + 1]
                e2x = x2x + nz[q + 2]
                e2y = x2y + nz[q + 3]
                xm[4 * i] = e1x
                xm[4 * i + 1] = e1y
                xm[4 * i + 2] = e2x
                xm[4 * i + 3] = e2y
            elif encoded:  # EncoderSensor.measure: position, then the filtered difference
                if resume < 2:  # (a sample run again after TOLD was measured already)
                    px, py, ok = _encoders(qp, ep, es)
                    if not ok:
                        ip[I.i] = i
                        return c.SENSE_FAIL
                    if es[0] == 0.0 or t <= es[3]:
                        vx = 0.0
                        vy = 0.0
                    else:
                        hh = t - es[3]
                        kk = hh / (ep[1] + hh)
                        vx = es[4]
                        vy = es[5]
                        vx += kk * ((px - es[1]) / hh - vx)
                        vy += kk * ((py - es[2]) / hh - vy)
                    es[0] = 1.0
                    es[1] = px
                    es[2] = py
                    es[3] = t
                    es[4] = vx
                    es[5] = vy
                e1x = es[1] - ep[2]
                e1y = es[2] - ep[3]
                e2x = es[4]
                e2y = es[5]
                xm[4 * i] = e1x
                xm[4 * i + 1] = e1y
                xm[4 * i + 2] = e2x
                xm[4 * i + 3] = e2y
            if est != 0:  # EstimatorStage.estimate: the fast filter first, then the law's
                if resume < 2:  # (a sample run again after TOLD was estimated already)
                    ax = kf[KP.ax]
                    ay = kf[KP.ay]
                    if est == 2:
                        _kf_step(kf, c.KF_FAST, e1x, e1y, e2x, e2y, ax, ay)
                    e1x, e1y, e2x, e2y = _kf_step(kf, c.KF_MAIN, e1x, e1y, e2x, e2y, ax, ay)
                    xe[4 * i] = e1x
                    xe[4 * i + 1] = e1y
                    xe[4 * i + 2] = e2x
                    xe[4 * i + 3] = e2y
                else:
                    e1x = xe[4 * i]
                    e1y = xe[4 * i + 1]
                    e2x = xe[4 * i + 2]
                    e2y = xe[4 * i + 3]
            if has_model:  # NominalModel: the plant's joints in the model, its engine stages
                if resume == 0:
                    for j in range(nq):
                        nqp[j] = qp[j]
                    for j in range(nv):
                        nqv[j] = qv[j]
                    _model_copy(nfw)  # the plant's kinematics (compiled._model_plan)
                    nst = nfw[0]  # the stages its M, J and bias need (MODEL_STAGES)
                    for j in range(nst):
                        _call2(nfw[1 + j], nmp, ndp)
                    _model_jac(nfw, nmp, ndp, nv)  # its connects' rows, if not the stages'
                    if nfw[1 + nst] != 0:
                        _call_rne(nfw[1 + nst], nmp, ndp, pp[P.nbias])
                nefc = _model_efc(nfw, ndp, efc_off)
                (_a, _b, _c, _d, m00, m01, m11, bx, by, ncond, ok) = _pm_state(
                    nefc, nMv, nqv, nqp, nqb, ngi, ngf, J)
                if not ok or ncond > ngf[7]:
                    ip[I.i] = i
                    return c.MODEL_FAIL
            vdx = vdy = adx = ady = 0.0
            if track:  # the error state, logged: X = x - x_d (st keeps the true x)
                if gov:  # the governed reference's row, here (governor_compiled.row)
                    _gov_row(gpv, gsv, glv, gxv, overs, i, ref)
                elif own_path:  # the path's full(t) (governor_compiled.path)
                    ref[0], ref[1], ref[2], ref[3], ref[4], ref[5] = _gov_path(gpv, t)
                q = 0 if gov or own_path else 6 * (i - ref0)
                x1x -= ref[q]
                x1y -= ref[q + 1]
                x2x -= ref[q + 2]
                x2y -= ref[q + 3]
                e1x = e1x - ref[q]
                e1y = e1y - ref[q + 1]
                e2x = e2x - ref[q + 2]
                e2y = e2y - ref[q + 3]
                vdx, vdy, adx, ady = ref[q + 2], ref[q + 3], ref[q + 4], ref[q + 5]
            if sup and resume == 0 and i * sv[1] >= sv[0]:  # told of a fault: in Python
                ip[I.i] = i
                return c.TOLD
            h11, h12, h21, h22 = st[0], st[1], st[2], st[3]
            rb = c.KF_FAST if dob else c.KF_MAIN  # the residual filter: the detector's
            dhx = kf[rb + 13]  # fast one, else the controller's: its d^, and M d^ with
            dhy = kf[rb + 14]  # the M of the last prediction (EstimatorStage.residual)
            xo[0] = dhx
            xo[1] = dhy
            xo[4] = kf[KP.M] * dhx + kf[KP.M + 1] * dhy
            xo[5] = kf[KP.M + 2] * dhx + kf[KP.M + 3] * dhy
            xo[6] = es[6] if encoded else 0.0  # the reading is the target's counts
            if detm != 0 and resume != 2:  # ResidualDetector.check(_residual), before the law
                e0 = law_compiled.LP_VEC + 3 * k
                health = lp[law_compiled.LP_HEALTH] != 0.0
                if dlog > 0:  # the prediction's J, before the check (the report's _last_J)
                    r = i * dlog
                    for j in range(2 * k):
                        dl[r + 2 + 2 * k + j] = dsv[detect_compiled.DS_J + j]
                    for j in range(k):
                        dl[r + 2 + 4 * k + j] = 1.0 if health and lp[e0 + j] == 0.0 else 0.0
                cand = _det_check(dpv, dsv, health, lp, e0, k, e2x + vdx, e2y + vdy, xo[4],
                                  xo[5], kf[KP.ax] + dhx, kf[KP.ay] + dhy)
                if dlog > 0:  # its thresholds, for the supervisor's reports (compiled.py)
                    r = i * dlog
                    t0 = detect_compiled.DS_J + 3 * k
                    dl[r] = dsv[detect_compiled.DS_TESTED]
                    dl[r + 1] = dsv[detect_compiled.DS_THR1]
                    for j in range(2 * k):
                        dl[r + 2 + j] = dsv[t0 + j]
                if cand >= 0:  # the supervisor decides in Python, the law runs after
                    ip[I.i] = i
                    return c.DECLARE
                if cand == detect_compiled.GROW:  # nothing changed: wider slots, again
                    ip[I.i] = i
                    return c.GROW
            if peer and cor:  # CoriolisProbe.symbols at the plant's qpos, into lp
                ok = _coriolis(mp, cfp, cfv, cdp, efc_off, cMv, cqv, cqp, cqb, qp, nq, nv, gi,
                               gf, cJ, lp, k)
                if not ok:
                    ip[I.i] = i
                    return c.LAW_FAIL
            if peer:
                d11, d12, d21, d22, V, a, beta, sat, ok = _peer(
                    e1x, e1y, e2x, e2y, vdx, vdy, adx, ady, m00, m01, m11, J, bx, by,
                    h11, h12, h21, h22, lp, tau)
            else:
                d11, d12, d21, d22, V, a, beta, sat, ok = _law(
                    e1x, e1y, e2x, e2y, vdx, vdy, adx, ady, m00, m01, m11, J, bx, by,
                    h11, h12, h21, h22, lp, tau, xo)
            if not ok:
                ip[I.i] = i
                return c.LAW_FAIL
            if not has_w:
                W = math.nan
            elif peer:
                W = _peer_w(V, h11, h12, h21, h22, Cw, lp)
            else:
                W = _w_value(V, h11, h12, h21, h22, Cw, lp)
            st[9] = d11
            st[10] = d12
            st[11] = d21
            st[12] = d22
            if probed:  # FaultAwareController._probe: + p n along the null space of J^T D
                _probe(prv, tau, J, lp, law_compiled.LP_VEC + 3 * k,
                       lp[law_compiled.LP_HEALTH] != 0.0, k, i)
            if sup:  # FaultAwareController: its last command, its cond(D J) check
                for j in range(k):
                    sv[5 + j] = tau[j]
                sv[4] = 1.0
                ip[I.nlaw] = i + 1
                if lp[law_compiled.LP_HEALTH] != 0.0:
                    e0 = law_compiled.LP_VEC + 3 * k
                    a00 = 0.0
                    a01 = 0.0
                    a11 = 0.0
                    for j in range(k):
                        e = lp[e0 + j]
                        e2 = e * e
                        jx = J[2 * j]
                        jy = J[2 * j + 1]
                        a00 += e2 * jx * jx
                        a01 += e2 * jx * jy
                        a11 += e2 * jy * jy
                    cnd = _cond_2col(a00, a01, a11)
                    if (sv[3] == 0.0 and cnd > sv[2]) or (sv[3] != 0.0 and cnd < 0.9 * sv[2]):
                        n = ip[I.nev]
                        ev[2 * n] = i
                        ev[2 * n + 1] = cnd
                        ip[I.nev] = n + 1
                        sv[3] = 1.0 - sv[3]
            if est != 0:  # EstimatorStage.predict: the model's acceleration over the step
                elim = kf[KP.lim]
                has_elim = kf[KP.has_lim] != 0.0
                if pf:  # the law's predicted_force: its known force, J^T D tau, - Chat u
                    fx = xo[2]
                    fy = xo[3]
                    health = lp[law_compiled.LP_HEALTH] != 0.0
                    e0 = law_compiled.LP_VEC + 3 * k
                    for j in range(k):
                        u = tau[j]
                        if has_elim:
                            u = elim if u > elim else (-elim if u < -elim else u)
                        dj = lp[e0 + j] * u if health else u
                        fx += J[2 * j] * dj
                        fy += J[2 * j + 1] * dj
                    ux = e2x + vdx
                    uy = e2y + vdy
                    fx -= h11 * ux + h12 * uy
                    fy -= h21 * ux + h22 * uy
                else:  # the rigid body's J^T tau - bias
                    fx = -bx
                    fy = -by
                    for j in range(k):
                        u = tau[j]
                        if has_elim:
                            u = elim if u > elim else (-elim if u < -elim else u)
                        fx += J[2 * j] * u
                        fy += J[2 * j + 1] * u
                det = m00 * m11 - m01 * m01
                kf[KP.ax] = (m11 * fx - m01 * fy) / det
                kf[KP.ay] = (m00 * fy - m01 * fx) / det
                kf[KP.M] = m00
                kf[KP.M + 1] = m01
                kf[KP.M + 2] = m01
                kf[KP.M + 3] = m11
            if detm != 0:  # ResidualDetector.store: what this sample predicts for the next
                fx = 0.0  # through the estimator: its residual has F_pred already
                fy = 0.0
                if detm == 1:  # the law's predicted_force, the command clamped to the limit
                    fx = xo[2]
                    fy = xo[3]
                    health = lp[law_compiled.LP_HEALTH] != 0.0
                    e0 = law_compiled.LP_VEC + 3 * k
                    dlim = dpv[detect_compiled.DP_LIM + 1]
                    has_dlim = dpv[detect_compiled.DP_LIM] != 0.0
                    for j in range(k):
                        u = tau[j]
                        if has_dlim:
                            u = dlim if u > dlim else (-dlim if u < -dlim else u)
                        dj = lp[e0 + j] * u if health else u
                        fx += J[2 * j] * dj
                        fy += J[2 * j + 1] * dj
                    qx = e2x + vdx  # the regressor u the law saw
                    qy = e2y + vdy
                    fx -= h11 * qx + h12 * qy
                    fy -= h21 * qx + h22 * qy
                _det_store(dpv, dsv, m00, m01, m11, J, k, fx, fy, e2x + vdx, e2y + vdy, h11,
                           h12, h21, h22, xo, 7)
                if dlog > 0:  # the command and J (the detectability report's)
                    r = i * dlog
                    for j in range(k):
                        dl[r + 2 + 5 * k + j] = tau[j]
                    for j in range(2 * k):
                        dl[r + 2 + 6 * k + j] = J[j]
            if has_act:  # MotorStage.deliver: the command kept, faults, then the limit
                c0 = i * k
                for j in range(k):
                    cmd[c0 + j] = tau[j]
                if has_lim:
                    over = 0.0
                    for j in range(k):
                        v = tau[j]
                        if v > alim or v < -alim:
                            over = 1.0
                            break
                    overs[i] = over
                for f in range(nf):  # a fault acts from its first sample t_i >= T on
                    q = 3 + 4 * f
                    if act_st[k + f] == 0.0 and t >= ap[q + 2]:
                        act_st[k + f] = 1.0
                        j = int(ap[q])
                        if ap[q + 1] == 1.0:  # stuck: what it delivered over the last step
                            act_st[k + nf + f] = act_st[j]
                        else:
                            act_st[k + nf + f] = ap[q + 3]
                for f in range(nf):
                    if act_st[k + f] != 0.0:
                        q = 3 + 4 * f
                        j = int(ap[q])
                        kind = ap[q + 1]
                        if kind == 1.0:
                            tau[j] = act_st[k + nf + f]
                        elif kind == 0.0:
                            tau[j] = 0.0
                        else:  # gain: G * command
                            tau[j] = act_st[k + nf + f] * tau[j]
                if has_lim:  # min(max(v, -B), B), as Python's (a NaN stays NaN)
                    for j in range(k):
                        v = tau[j]
                        if -alim > v:
                            v = -alim
                        if alim < v:
                            v = alim
                        tau[j] = v
                for j in range(k):
                    act_st[j] = tau[j]
                ip[I.ndel] = i + 1
            for j in range(snap_w):  # the probe's per-step copy of the sites
                snap_rows[i * snap_w + j] = snap_src[j]
            if every > 0 and i % every == 0:
                r = (i // every) * anchor_w
                for j in range(anchor_w):
                    anchor_rows[r + j] = anchor_src[j]
            r = i * ncols  # the sample's row: t | x | c_hat | tau | V | W | a | beta | sat
            table[r] = t
            table[r + 1] = x1x
            table[r + 2] = x1y
            table[r + 3] = x2x
            table[r + 4] = x2y
            table[r + 5] = h11
            table[r + 6] = h12
            table[r + 7] = h21
            table[r + 8] = h22
            for j in range(k):
                table[r + 9 + j] = tau[j]
            table[r + 9 + k] = V
            table[r + 10 + k] = W
            table[r + 11 + k] = a
            table[r + 12 + k] = beta
            table[r + ncols - 1] = 1.0 if sat else 0.0
            if i == stop_at:
                ip[I.i] = i
                return c.COMMIT
            if sup and ip[I.nev] >= c.EV_CAP:
                ip[I.i] = i
                return c.FLUSH
        resume = 0
        if i == steps:
            ip[I.i] = i
            return c.DONE
        for j in range(k):
            v = tau[j]
            if v - v != 0.0:  # NaN or +-Inf
                ip[I.i] = i
                return c.TAU_BAD
        t = i * dt
        if ip[I.payload] != 0 and t >= fp[F.t_pay]:  # Payload: picked up in Python
            ip[I.i] = i
            return c.PAYLOAD
        x2x = st[6]
        x2y = st[7]
        if t >= nan_from:  # the hidden force: -C X2 + diag(d(t)) X2
            fx = math.nan
            fy = math.nan
        else:
            if sinus:
                d1 = hp[5] * math.sin(hp[7] * t + hp[9])
                d2 = hp[6] * math.sin(hp[8] * t + hp[10])
            elif adverse:  # AdversarialDelta on the true state and the plant's M
                d1, d2 = _adversarial(hp, st[4], st[5], x2x, x2y)
            else:
                d1 = hp[5]
                d2 = hp[6]
            fx = -(C11 * x2x + C12 * x2y) + d1 * x2x
            fy = -(C21 * x2x + C22 * x2y) + d2 * x2y
        for j in range(k):
            ctrl[gi[37 + j]] = tau[j]
        qfrc[gi[40]] = fx
        qfrc[gi[41]] = fy
        _call2(fn2, mp, dp)
        changed = False
        for w in range(nw):
            if warn[w * wstride] != wl[w]:
                changed = True
        if changed:
            total = 0
            for w in range(nw):
                total += warn[w * wstride] * masks[w]
            if total != warn0:
                ip[I.i] = i
                return c.ENGINE_BAD
            for w in range(nw):
                wl[w] = warn[w * wstride]
        st[0] += dt * st[9]  # Chat += dt Chat'
        st[1] += dt * st[10]
        st[2] += dt * st[11]
        st[3] += dt * st[12]
        i += 1


def build() -> tuple[bytes, str, list[str]]:
    """(the kernel's object code, its symbol, the external symbols it declares)."""
    lib = kernel._library
    declared = []
    for line in lib.get_llvm_str().splitlines():
        if line.startswith("declare "):
            name = line.split("@", 1)[1].split("(", 1)[0].strip('"')
            if not name.startswith("llvm."):
                declared.append(name)
    return lib._get_compiled_object(), kernel.native_name, sorted(set(declared))
