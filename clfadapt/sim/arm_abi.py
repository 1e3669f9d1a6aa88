"""The compiled arm kernel's interface (:mod:`clfadapt.sim.arm_kernel`): the codes it returns
and the slots of its three argument arrays (addresses, integers, floats). Part of the built
kernel's cache key: a change here rebuilds it (:data:`clfadapt.sim.arm_compiled.SPEC`)."""

from __future__ import annotations

from typing import NamedTuple

from clfadapt.sim.compiled_abi import source_digest

__all__ = ["AF", "AI", "AP", "DONE", "GOV_ROW", "GV", "PROGRESS", "PY_STEP", "det_offsets",
           "kf_offsets", "loop_offsets", "peer_loop_offsets", "peer_offsets", "prm_offsets",
           "scratch_offsets"]

SOURCE_SHA256 = source_digest(__file__)  # the code this process imported (the kernel cache key)

# codes the kernel returns with: the run's last sample is done; a progress report is due
# (sample ip[i] - 1 done); sample ip[i] is after mj_step1 and Python steps it (a stop, an
# event or a case the kernel leaves to the readable loop)
DONE, PROGRESS, PY_STEP = range(3)
# sample ip[i] (its mj_step1 not yet done) needs its governed reference row: the timing in
# ``gov`` left the given one (s != i dt, r != 1 or r' != 0), so Python evaluates the path
# p(s) there (TimeScaledND's arithmetic) into the sample's row of ``ref`` and sets GV.ready
GOV_ROW = 3


class _GV(NamedTuple):  # the governed reference's numbers in ``gov`` (float64)
    i: int  # the sample the timing stands at (governor_compiled's gs: i, s, r, r', c)
    s: int  # the path time s [s]
    r: int  # its rate r = s' [-]
    rd: int  # r' [1/s]
    c: int  # the clipped share c [-]
    over: int  # 1: the last sample's command asked an actuator beyond its limit
    ready: int  # the sample whose row Python wrote (GOV_ROW), -1: none
    tau: int  # governor.GOV_TAU_C [s]
    target: int  # GOV_C_TARGET [-]
    gain: int  # GOV_GAIN [1/s]
    rmin: int  # GOV_R_MIN [-]
    rmax: int  # GOV_R_MAX [-]
    decel: int  # GOV_CATCH_DECEL [1/s]
    pk: int  # 1: the kernel evaluates p(s) itself (a planar Circle, Lissajous or MinJerk:
    # governor_compiled.path with ``gp`` below); 2: a 3-D Circle3 or MinJerk3 (arm_kernel
    # _gov_path3, ``gp``'s kind 3 or 4); 0: GOV_ROW, Python's
    xs0: int  # x_start (3): the path's origin (x_d = p(s) + x_start)
    xs1: int
    xs2: int
    gp: int  # governor_compiled.path_params's 13 floats (the path's kind and numbers, 2 pi)
    n: int = 0  # the array's size (gp + governor_compiled.GP_N)


GV = _GV(*range(len(_GV._fields) - 1), len(_GV._fields) - 1 + 13)


class _AP(NamedTuple):  # addresses
    step1: int
    step2: int
    fwdpos: int
    fwdvel: int
    fullM: int
    jac: int
    jacdot: int
    pm: int  # the plant's mjModel*, mjData*
    pd: int
    cm: int  # the controller's (the plant's own where ip[own] = 0)
    cd: int
    p_qpos: int  # the plant's arrays (numpy views of its mjData)
    p_qvel: int
    p_ctrl: int
    p_qfrc: int
    p_site_xpos: int
    p_xpos: int
    p_xmat: int
    p_xquat: int
    p_alen: int
    p_avel: int
    c_qpos: int  # the controller's
    c_qvel: int
    c_bias: int
    c_passive: int
    c_moment: int
    c_rownnz: int
    c_rowadr: int
    c_colind: int
    c_site_xpos: int
    c_xpos: int
    c_xmat: int
    adr: int  # int64: the mechanism's qpos addresses (nadr,)
    dofs: int  # int64: its dofs (ndof,)
    acts: int  # int64: the driven actuators (k,)
    axes: int  # int64: the task axes (m,)
    bids: int  # int64: the recorded bodies (nb,)
    jlim: int  # int64: limited joints' qpos address (nj,)
    jseen: int  # int64: 1 where that joint's limit was met already
    prm: int  # float64: the run's constants (module arm_compiled: _params)
    ref: int  # float64: (N, 3m) x_d, xdot_d, xddot_d of every sample
    sc: int  # float64: scratch (arm_compiled: scratch_size)
    chat: int  # float64: Chat (m, m), carried
    T: int  # the result's rows: t (N,)
    X: int  # (N, 2m) the true error
    XM: int  # (N, 2m) the measured one
    U: int  # (N, k)
    CH: int  # (N, m, m)
    V: int
    W: int
    A: int
    BE: int
    SAT: int  # bool (N,)
    EE: int  # (N, 3)
    QP: int  # (N, nadr)
    CO: int  # (N,)
    BPOS: int  # (N, nb, 3)
    BQ: int  # (N, nb, 4)
    NQ: int  # (N, nadr) the position noise of each sample (where ip[has_nq])
    NV: int  # (N, ndof) the velocity noise (where ip[has_nv])
    sens: int  # the encoders' state: q_prev (nadr), v_filt (nadr), has_prev (1); the sensed
    # q (nadr), qd (ndof) and the new v_filt (nadr) of the sample being stepped
    hl: int  # float64 (4k): the motors' health: the plant's d and s (what the motors give:
    # d u + s), the law's d and s (what the controller is told); Python sets them at a fault
    kf: int  # float64: the estimator's state, gains and scratch (kf_offsets; where ip[kf])
    XE: int  # (N, 2m) the estimated error (where ip[kf])
    det: int  # float64: the fault detector's filter, change test and history (det_offsets;
    # where ip[det])
    LOST: int  # float64 (N, nf, ndof): the joint torque each faulted motor took away
    RES: int  # (N, ndof) the detector's residual M_q d^ tested (where ip[det])
    off: int  # float64 (2m): the adaptive offset's b_hat (carried) and b_hat' (where ip[off])
    BH: int  # (N, m) b_hat of every sample (where ip[off])
    c_damper: int  # the controller's qfrc_damper (nv,): out of b_q with the law's friction
    # model (where ip[fmod])
    sm: int  # the Coriolis peers' shadow: the controller's mjModel*, a private mjData* of it
    sh: int  # (christoffel_nd's ``shadow``; where ip[cp])
    s_qpos: int  # the shadow's arrays
    s_qvel: int
    s_bias: int
    s_passive: int
    pc: int  # float64: the Coriolis peer's gains and scratch (peer_offsets; where ip[cp])
    pl: int  # float64 (2 k m + m): the paper's law's J / r, D J / r and (J / r)^T s
    gov: int  # float64 (GV.n): the governed reference's timing and constants (where ip[gov])
    GL: int  # (N, 4) the timing (s, r, r', c) of every sample (where ip[gov])
    fwdact: int  # mj_fwdActuation (the actuators the law does not drive: their force)
    c_aforce: int  # the controller's actuator_force (nu,)
    oth: int  # int64: the actuators the law does not drive (no,)
    ofs: int  # float64 (nv,): their joint force (scratch)
    lp: int  # float64: the connect loops, 10 per loop: body1, body2, site1, site2 (ids, -1:
    # none), the anchors a1, a2 (3 each) in their bodies' frames
    lsc: int  # float64: the loops' reduction scratch (loop_offsets)
    pa: int  # float64: the detector's probe on the arm (taskspace.preload_nd_compiled.pack;
    # where ip[probe])
    lk: int  # float64: the probe's leak allowance under a model error or a payload bound
    # (taskspace.probe_leak_compiled.pack; where ip[pleak])
    c_ximat: int  # the controller's ximat (nbody, 9): the bodies' inertial frames (ip[pleak])
    jacbc: int  # mj_jacBodyCom (each body's Jp, Jr at its centre of mass; ip[pleak])
    c_xipos: int  # the controller's xipos (nbody, 3): the payload's body's centre of mass
    # (its rows w^T Jr; ip[pleak] with a payload bound)


class _AI(NamedTuple):  # integers
    i: int  # the sample to step next (in and out)
    last: int  # N - 1, the last sample
    every: int  # progress every this many samples (0: none)
    nv: int
    k: int
    m: int
    nadr: int
    ndof: int
    nb: int
    nj: int
    own: int  # 1: the controller reads its own MjData (q, qd copied in, forward run there)
    site: int  # the EE site (-1: the body's origin plus an offset)
    body: int  # the EE body
    damp: int  # 1: M_q + dt D (implicit damping)
    kv: int  # 1: M_q - dt B^T kv B (implicit actuator velocity gains)
    robust: int  # 0 none, 1 worst-case, 2 paper
    fric: int  # 1: the exact friction cover
    null: int  # 1: the null-space posture (k > m)
    lim: int  # 1: some actuator has a limit (the radial scaling)
    has_cb: int  # 1: the projection guard on Chat
    aw: int  # 1: the anti-windup (Chat' = 0 on a sample the actuators' limit scales)
    enc: int  # 1: encoders (positions quantised)
    encv: int  # 1: the encoders' filtered velocity
    has_nq: int  # 1: position noise
    has_nv: int  # 1: velocity noise
    fault_at: int  # the next fault's sample (Python steps it: the fault, its event); past the
    # last sample where none is left
    kf: int  # 1: the estimator (KalmanND) between the sensed error and the law
    kvel: int  # 1: its velocity is measured (its gain K has 2 columns)
    det: int  # 1: the fault detector (fault_mode detect): its filter and change test
    dvel: int  # 1: the detector's filter measures the velocity (K has 2 columns)
    nf: int  # the faulted motors whose lost torque is recorded (LOST)
    cap: int  # the change test's history: its longest lag + 1 samples
    dL: int  # the change test's short lag L [samples]
    dP: int  # the samples |dr| > 1 before the fit (Python's)
    nlags: int  # the lags tested (1 or 2)
    lag0: int  # the lags [samples], ascending
    lag1: int
    confirm: int  # below the isolation margin: samples one motor must be the unique fit
    kc: int  # the refused keys the kernel holds (Python's set, mirrored)
    off: int  # 1: the adaptive offset b_hat (law_nd gamma_b): Gamma_b, Gamma_b^-1 in prm
    bt: int  # 1: a hidden constant task force b (prm's b): the plant gets -b at the EE
    leak: int  # 1: the sigma-modification guard (Chat' - sigma Chat; AF.leak)
    dz: int  # 1: the dead zone guard (Chat' = 0 while |(X1, X2)| < AF.dz)
    peer: int  # 1: the computed torque (tracking_peers.ComputedTorqueND) instead of the law:
    # prm's P is its Lyapunov P, its gains AF.kp, AF.kd
    acc: int  # 1: the acceleration metric of the Sontag feedback (law_nd acceleration_gain,
    # its c in AF.cacc): tau_fb = -p c D J (J^T D^2 J)^-1 M v2, beta' = c |v2|^2
    gcap: int  # 1: the gain cap of the friction cover (law_nd gain_cap, AF.gcap)
    fmod: int  # 1: the law's own friction model (a robot read with friction="model"): b_q
    # without the dofs' damping, the nominal F^T (fl tanh(F u / v_eps) + b F u) in the
    # feedforward and the cover's fl (1 - |tanh|) on the friction dofs' rows F = Jbar
    cp: int  # the Coriolis peer instead of the law (tracking_peers): 0 none, 1 PD+
    # (PDPlusND), 2 Slotine-Li (SlotineLiND, r = qr'), 3 Slotine-Li r = xdot (slotine-li-x2)
    nq: int  # the controller's model's nq (the shadow's qpos, copied whole)
    cph: int  # 1: C_cor y from two readouts of the bias without the passive force,
    # (bias(z + v) - bias(z - v)) / 4 alpha, z = alpha y; 0: christoffel_nd's symbols from
    # its 1 + m (m + 1) readouts in +-v pairs (fluid forces on)
    bl: int  # 1: the friction cover's boundary layer (law_nd boundary_layer; AF.bl2)
    comp: int  # 1: the composite adaptation (arm_loop composite_error; AF.gc, cv2, cveps)
    paper: int  # 1: the paper's law (clf paper: J / r, the command u = tau / r)
    ff: int  # 1: the law's feedforward form; 0: Proposition 1's (the paper's law, regulating)
    gov: int  # 1: a governed reference (governor.TimeScaledND; its timing in ``gov``)
    no: int  # the actuators the law does not drive (their force leaves b_q: MjcfRobot.state)
    nl: int  # the connect loops (closed chains: the constraint-projected readout)
    probe: int  # 1: the detector's probe (--detect-probe: preload_nd's square wave along
    # null((D J_u)^T), in ``pa``; its pattern chosen by Python)
    pleak: int  # 1: the probe's leak allowance (--detect-probe with --model-error or
    # --detect-payload: preload_nd.ProbeLeak in ``lk``), the detector's test |dr| - rho <= 1


class _AF(NamedTuple):  # floats
    dt: int
    stop_error: int
    cond_stop: int
    share: int
    omega_post: int  # the posture's omega
    cb: int  # the guard's radius
    qres: int  # the encoders' resolution [rad or m]
    tau_f: int  # their velocity filter's time constant [s]
    veps: int  # the detector's dry-friction model's velocity scale [rad/s]
    fit_tol: int  # the fit's relative tolerance (fault_detect_nd.FIT_TOL)
    margin: int  # the isolation margin (fault_detect_nd.ISOLATE_MARGIN)
    leak: int  # the sigma-modification's rate sigma [1/s]
    dz: int  # the dead zone's radius d0 on |(X1, X2)| [SI, mixed m and m/s]
    kp: int  # the computed torque's gains Kp = omega^2 [1/s^2], Kd = 2 omega [1/s]
    kd: int
    cacc: int  # the acceleration metric's c [(m/s^2) per unit of v2] (where ip[acc])
    gcap: int  # the Sontag gain's cap p_cap [-] with the friction cover (where ip[gcap])
    veps_m: int  # the law's friction model's smooth sign scale v_eps (where ip[fmod])
    bl2: int  # the boundary layer's 2 |P21|_2 eps [model length] (where ip[bl])
    gc: int  # the composite adaptation's rate g_c [1/s], its v^2 [m^2/s^2] and the nominal
    cv2: int  # friction's sign scale v_eps [rad/s or m/s] (where ip[comp])
    cveps: int


AP = _AP(*range(len(_AP._fields)))
AI = _AI(*range(len(_AI._fields)))
AF = _AF(*range(len(_AF._fields)))


def prm_offsets(nv: int, k: int, m: int, ndof: int, nj: int) -> tuple[int, ...]:
    """Where the run's constants sit in ``prm`` (plain integer arithmetic: the kernel jits
    it): P (2m, 2m), N (m), Gamma (m, m), Gamma^-1, C (m, m), r (k), gain (k), the bias
    parameters b0, b1, b2 (k each), kv (k), damping (nv), frictionloss (nv), the EE offset
    (3), the posture q_0 (ndof), the limited joints' low, high and margin (nj each), the
    limited actuators' mask (k), the offset's Gamma_b and Gamma_b^-1 (m, m each) and the
    hidden offset b (m); the last entry is the size."""
    mm = 2 * m
    o = 0
    P = o
    o += mm * mm
    N = o
    o += m
    G = o
    o += m * m
    Gi = o
    o += m * m
    C = o
    o += m * m
    r = o
    o += k
    gain = o
    o += k
    b0 = o
    o += k
    b1 = o
    o += k
    b2 = o
    o += k
    kv = o
    o += k
    damp = o
    o += nv
    fl = o
    o += nv
    off = o
    o += 3
    qpost = o
    o += ndof
    jlo = o
    o += nj
    jhi = o
    o += nj
    jmg = o
    o += nj
    lim = o
    o += k
    Gb = o
    o += m * m
    Gbi = o
    o += m * m
    bt = o
    o += m
    return (P, N, G, Gi, C, r, gain, b0, b1, b2, kv, damp, fl, off, qpost, jlo, jhi, jmg, lim,
            Gb, Gbi, bt, o)


def scratch_offsets(nv: int, k: int, m: int) -> tuple[int, ...]:
    """Where the kernel's scratch arrays sit in ``sc`` (the kernel's names, in order); the
    last entry is the size."""
    n2, km, m2 = nv * nv, k * m, m * m
    o0 = 0
    o1 = o0 + n2
    o2 = o1 + n2
    o3 = o2 + n2
    o4 = o3 + k * nv
    o5 = o4 + 3 * nv
    o6 = o5 + 3 * nv
    o7 = o6 + 3 * nv
    o8 = o7 + m * nv
    o9 = o8 + m2
    o10 = o9 + m2
    o11 = o10 + nv * m
    o12 = o11 + km
    o13 = o12 + nv
    o14 = o13 + 3
    o15 = o14 + m
    o16 = o15 + m
    o17 = o16 + m
    o18 = o17 + 3
    o19 = o18 + 3
    o20 = o19 + 3 * nv
    o21 = o20 + m
    o22 = o21 + 2 * m
    o23 = o22 + 2 * m
    o24 = o23 + m
    o25 = o24 + k
    o26 = o25 + k
    o27 = o26 + m2
    o28 = o27 + m2
    o29 = o28 + m
    o30 = o29 + k + m
    o31 = o30 + m2
    o32 = o31 + km
    o33 = o32 + km
    o34 = o33 + k * k
    o35 = o34 + n2
    o36 = o35 + n2
    o37 = o36 + nv * k
    o38 = o37 + nv * k
    o39 = o38 + nv
    o40 = o39 + k * k
    o41 = o40 + nv * k
    o42 = o41 + k * k
    o43 = o42 + k
    o44 = o43 + k
    o45 = o44 + nv
    o46 = o45 + nv
    o47 = o46 + 3
    o48 = o47 + nv + m
    o49 = o48 + 3
    return (o0, o1, o2, o3, o4, o5, o6, o7, o8, o9, o10, o11, o12, o13, o14, o15, o16, o17,
            o18, o19, o20, o21, o22, o23, o24, o25, o26, o27, o28, o29, o30, o31, o32, o33,
            o34, o35, o36, o37, o38, o39, o40, o41, o42, o43, o44, o45, o46, o47, o48, o49)


def loop_offsets(nv: int, nl: int) -> tuple[int, ...]:
    """Where the loops' reduction sits in ``lsc`` (MjcfRobot.state with loops): J_c (3L, nv),
    Jdot_c qd (3L), the one-sided Jacobi's A V (3L, nv) and V (nv, nv), the null-space basis
    Nc (nv, nv: its r columns first), Nc^T M_q Nc (nv, nv: r x r used), its factor (nv, nv),
    its inverse (nv, nv), M_q Nc (nv, nv), q0 (nv), M_q q0 (nv), a point's Jacobian and its
    derivative (3, nv each), the point (3), the kept columns' mask (nv); the last entry is
    the size."""
    L3 = 3 * nl
    n2 = nv * nv
    o = 0
    Jc = o
    o += L3 * nv
    jd = o
    o += L3
    AV = o
    o += L3 * nv
    V = o
    o += n2
    Nc = o
    o += n2
    NMN = o
    o += n2
    Lr = o
    o += n2
    Ri = o
    o += n2
    MN = o
    o += n2
    q0 = o
    o += nv
    Mq0 = o
    o += nv
    jp = o
    o += 3 * nv
    jpd = o
    o += 3 * nv
    pt = o
    o += 3
    keep = o
    o += nv
    return (Jc, jd, AV, V, Nc, NMN, Lr, Ri, MN, q0, Mq0, jp, jpd, pt, keep, o)


def kf_offsets(m: int) -> tuple[int, ...]:
    """Where the estimator's numbers sit in ``kf`` (KalmanND per axis): its state p, v, d (m
    each), started (1), the model's error acceleration a_prev of the step that ends at the
    next sample (m), its gain K (3, 2) row-major (the second column 0 where the velocity is
    not measured), then the sample's scratch: the new p, v, d (m each), the measured (X1, X2)
    (2m), the task force (m) and its acceleration (m); the last entry is the size."""
    o = 0
    p = o
    o += m
    v = o
    o += m
    d = o
    o += m
    st = o
    o += 1
    a = o
    o += m
    K = o
    o += 6
    np_ = o
    o += m
    nv_ = o
    o += m
    nd = o
    o += m
    zm = o
    o += 2 * m
    fc = o
    o += m
    ao = o
    o += m
    return (p, v, d, st, a, K, np_, nv_, nd, zm, fc, ao, o)


def det_offsets(ndof: int, nv: int, nf: int, cap: int, k: int = 0, kc: int = 0
                ) -> tuple[int, ...]:
    """Where the fault detector's numbers sit in ``det``
    (:class:`~clfadapt.taskspace.fault_detect_nd.ArmDetector` and its joint-space KalmanND): the
    filter's state p, v, d (ndof each), started (1), the model's joint acceleration aq_prev
    (ndof), its gain K (3, 2) row-major (the second column 0 where the velocity is not
    measured); the change test's counters quiet, bad, run, run_j, count (the residuals pushed
    since its restart), calm (the samples in a row it held up to a failing stretch); its
    thresholds at the lags (2 ndof: the second lag's where there are two); the faulted motors of
    LOST (nf, as floats); the sample's scratch: the filter's new p, v, d (ndof each), the
    residual r (ndof), the counters' new quiet, bad, run, push, run_j and calm (6), a joint
    vector (nv) and a second (nv); the history, a ring of cap residuals (cap, ndof), the one
    pushed as number c in slot c % cap; the fit's scratch: a motor's joint torque over the
    threshold h_j / thr (ndof), the motors' rests and indices (k each), dr (ndof); the refused
    keys, their number (1) and kc slots of (k + 1): a key's length, then its motors in the fit's
    order; the joint limits (ArmDetector's ``limits``: lo, hi (ndof each, -inf / inf where
    none) and its limit_memory (1)); the samples since each joint was seen at its limit (ndof)
    and the sample's new ones (ndof); the last entry is the size."""
    o = 0
    p = o
    o += ndof
    v = o
    o += ndof
    d = o
    o += ndof
    st = o
    o += 1
    aq = o
    o += ndof
    K = o
    o += 6
    ctr = o
    o += 6
    thr = o
    o += 2 * ndof
    fidx = o
    o += nf
    np_ = o
    o += ndof
    nv_ = o
    o += ndof
    nd = o
    o += ndof
    r = o
    o += ndof
    nctr = o
    o += 6
    w1 = o
    o += nv
    w2 = o
    o += nv
    ring = o
    o += cap * ndof
    hd = o
    o += ndof
    rest = o
    o += k
    idx = o
    o += k
    dr = o
    o += ndof
    keys = o
    o += 1 + kc * (k + 1)
    lim = o
    o += 2 * ndof + 1
    age = o
    o += ndof
    nage = o
    o += ndof
    return (p, v, d, st, aq, K, ctr, thr, fidx, np_, nv_, nd, r, nctr, w1, w2, ring, hd, rest,
            idx, dr, keys, lim, age, nage, o)


def peer_offsets(m: int, nv: int) -> tuple[int, ...]:
    """Where the Coriolis peer's numbers sit in ``pc`` (PD+ and Slotine-Li,
    :mod:`clfadapt.taskspace.tracking_peers`): its gains Kp, Kd (PD+: omega^2 Lambda0, 2 omega
    Lambda0) and K (Slotine-Li's omega Lambda0), (m, m) each [N/m, N s/m], omega (1) [1/s],
    Gamma (m, m) [1/kg/s]; the sample's scratch: the velocity map S = Jx^-1 (m, m), its
    elimination's copy (m, m), the task bias at zero velocity b0 (m), a readout's bias (m),
    a polarization's sum (m), Q(e_j) (m, m: column j), the Christoffel symbols c (m, m, m),
    C_cor (m, m), a readout's Jdot (3, nv), its joint bias (nv), s (m), the regressor r
    (m), the task force F (m), C_cor y (m: y = X2 for PD+, s for Slotine-Li); the last entry
    is the size."""
    o = 0
    Kp = o
    o += m * m
    Kd = o
    o += m * m
    K = o
    o += m * m
    om = o
    o += 1
    G = o
    o += m * m
    S = o
    o += m * m
    Sw = o
    o += m * m
    b0 = o
    o += m
    bt = o
    o += m
    qs = o
    o += m
    dg = o
    o += m * m
    cs = o
    o += m * m * m
    cc = o
    o += m * m
    jd = o
    o += 3 * nv
    bq = o
    o += nv
    sv = o
    o += m
    rg = o
    o += m
    F = o
    o += m
    cy = o
    o += m
    return (Kp, Kd, K, om, G, S, Sw, b0, bt, qs, dg, cs, cc, jd, bq, sv, rg, F, cy, o)


def peer_loop_offsets(m: int, nv: int, nl: int) -> tuple[int, ...]:
    """Where the Coriolis peer's closed-chain scratch sits in ``pc``, after
    :func:`peer_offsets`' (its size is where it starts): christoffel_nd's velocity map
    S = Nc (Jx Nc)^-1 (nv, m) [m^-1 or rad/m], Jx Nc (m, m), its elimination's copy (m, m)
    and inverse (m, m), a readout's loop rows Jdot_c qd (3L) [m/s^2], q0 = -J_c^+ Jdot_c qd
    (nv), M_q q0 (nv), qdd_c (nv), a loop point (3) [m] and its Jacobian's derivative (3, nv);
    zero size without loops (nl = 0). The last entry is the end (pc's size)."""
    o = peer_offsets(m, nv)[-1]
    if nl == 0:
        return (o, o, o, o, o, o, o, o, o, o, o)
    Sc = o
    o += nv * m
    JN = o
    o += m * m
    JNw = o
    o += m * m
    JNi = o
    o += m * m
    jdc = o
    o += 3 * nl
    q0 = o
    o += nv
    Mq0 = o
    o += nv
    qdd = o
    o += nv
    pt = o
    o += 3
    jpd = o
    o += 3 * nv
    return (Sc, JN, JNw, JNi, jdc, q0, Mq0, qdd, pt, jpd, o)
