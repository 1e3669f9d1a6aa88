"""The arm loop's step, compiled: :func:`clfadapt.sim.arm_loop.simulate_arm` for n dofs, k
motors and m task axes in one loop of machine code (:mod:`clfadapt.sim.arm_kernel`) that
calls MuJoCo's ``mj_step1`` and ``mj_step2`` (and ``mj_fullM``, ``mj_jac``, ``mj_jacDot``)
through their C addresses and does everything between them itself.

It takes the plainest runs (:func:`unsupported` says which): exact sensing or the sensors'
noise and encoders (the noise drawn before the run from the loop's own generator, in its
order), motor faults (off, stuck, gain) that the controller is not told of (fault_mode
``none``) or is told of at their time (``known``: the law allocates over the healthy motors,
a stuck torque cancelled), a payload (attached by Python at its sample, below), a controller
model error (the controller's own MjModel ``cm``, read through its own pointer), the
estimator (the loop's KalmanND: its state, a_prev and gain in the kernel's ``kf`` array,
:func:`~clfadapt.sim.arm_abi.kf_offsets`; a sample Python steps moves the same state on), the
fault detector and its supervisor (fault_mode ``detect``: the detector's joint filter, change
test and fit in the kernel's ``det`` array, :func:`~clfadapt.sim.arm_abi.det_offsets`; a
declaration's sample is Python's, below), the detector's probe (``--detect-probe``:
:mod:`~clfadapt.taskspace.preload_nd_compiled`, its sign pattern Python's) and, with a model
error or a payload bound (``--detect-payload``) beside it, its leak allowance
(:class:`~clfadapt.taskspace.preload_nd.ProbeLeak` in the kernel's ``lk`` array,
:mod:`~clfadapt.taskspace.probe_leak_compiled`: the filter's state handed to the loop's
ProbeLeak and back around each sample Python steps; on serial arms and closed chains alike),
regulation or any
reference (evaluated in Python by the loop's own ``full(t)`` for every sample before the
run), the three robust
terms, the friction cover, the null-space posture, the actuators' limit, the Chat guards
(the projection, Gamma-weighted as :func:`~clfadapt.taskspace.law_nd.project_chat`; the
sigma-modification ``leak``; the dead zone ``deadzone``, in the law's order), the computed
torque instead of the law (``--peer computed-torque``:
:class:`~clfadapt.taskspace.tracking_peers.ComputedTorqueND`, its P in ``prm``'s P, its
gains in ``AF.kp``, ``AF.kd``), PD+ and Slotine-Li (``--peer pd``, ``slotine-li``,
``slotine-li-x2``: :class:`~clfadapt.taskspace.tracking_peers.PDPlusND` and
:class:`~clfadapt.taskspace.tracking_peers.SlotineLiND`, their gains in the kernel's ``pc``
array, :func:`~clfadapt.sim.arm_abi.peer_offsets`, C_cor y from readouts of the bias on the
loop's private MjData ``shadow``; on a closed chain at qdot = Nc (Jx Nc)^-1 xdot with each
readout's loops' centripetal term, ``arm_kernel._peer_coriolis_loop``; beside actuators the
law does not drive whose force is affine in qdot, which cancels in the readouts), the
friction cover's boundary layer, the composite
adaptation (``composite``: its (g_c, v^2)), the paper's law (``clf="paper"``: J / r, u =
tau / r, Proposition 1's form in regulation), the anti-windup (Chat
held on a sample the limit scales), the adaptive offset
(``adapt_offset``: b_hat in the kernel's ``off`` array, its rows ``BH``), a hidden constant
offset (``b_true``), the law's own friction model (a robot read with ``friction="model"``:
b_q without the damping, the nominal force and its mismatch's cover in the kernel's
``_fm_cover``) and a NaN injected into the plant (``fault_nan_at``: every sample from its
first one on is Python's, with the loop's checks of MuJoCo's reset), a governed reference
(``--governor``: the timing of :class:`~clfadapt.sim.governor.TimeScaledND` stepped in the
kernel, its flag the actuators' limit's; a sample off the given timing has its row p(s)
from the kernel for a planar Circle, Lissajous or MinJerk and a 3-D Circle3 or MinJerk3,
else it returns ``GOV_ROW`` before its ``mj_step1`` and Python evaluates p(s) into its row,
:func:`_gov_row`), actuators
the law does not drive (their force at the controller's data out of b_q, through
``mj_fwdActuation``), closed chains (connect loops: Minv_c and the loops' centripetal term,
``arm_kernel._loop_reduce``), more motors than dofs and the RK4 integrator (``mj_forward``
and ``mj_step`` in the two engine slots, the loop's calls).
Any other run takes the Python loop, which stays the readable reference, and
``meta["loop"]`` says why (``"python (compiled step does not take ... yet)"``).

Where a sample needs a decision (a stop: runaway, a singularity, a non-finite command; a
joint limit met for the first time: an event; a readout the kernel's factorisations refuse),
the kernel returns right after that sample's ``mj_step1`` and :func:`_py_step` steps it with
the Python loop's own code (so the statuses, the messages and the events are the loop's),
then the kernel goes on from the next sample. A fault's sample is one of those: Python
sets the motors' health there (the plant's and, ``known``, the law's; ``arm_abi.AP.hl``) and
words its event with the loop's own :func:`~clfadapt.sim.arm_loop._apply_fault`. So is a
sample where the detector declares a motor or reports a change not yet reported: the
detector's state (its filter, counters, residual history; the refused changes mirrored
into the kernel) is handed to the loop's own ``KalmanND`` and ``ArmDetector``, the sample
stepped with :func:`~clfadapt.sim.arm_loop._detect` (the law's health set in ``hl``, the
events in the loop's words) and the state handed back. So is a payload's: Python attaches it
to the plant's MjModel in place (:func:`~clfadapt.sim.arm_loop._attach_payload`, the
kernel's ``pm`` is that model), words
its event and runs the sample's ``mj_step1`` again (the loop attaches it before that).

Building and loading are the manipulator kernel's (:mod:`clfadapt.sim.compiled`, with
:data:`SPEC`): object code in the user's cache folder, checked by size and sha256 digest,
loaded with llvmlite alone; where none is built a run takes the Python loop and starts the
build in the background; ``compiled="wait"`` builds it in the calling process.

The rows equal the Python loop's to rounding, not bit for bit: the kernel's Cholesky, Jacobi
and Householder steps order their sums otherwise than numpy's LAPACK
(``tests/test_arm_compiled.py`` states the tolerance; ``docs/compiled.md`` the speed).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, NamedTuple

import mujoco
import numpy as np

from clfadapt.sim import arm_abi
from clfadapt.sim import compiled as cache
from clfadapt.sim.arm_abi import AF, AI, AP, DONE, GOV_ROW, GV, PROGRESS, PY_STEP

__all__ = ["SPEC", "ArmRun", "ready", "run", "unsupported", "warm_up"]

SPEC = cache.KernelSpec(
    prefix="arm-kernel",
    sources=("arm_abi.py", "arm_kernel.py", "compiled_kernel.py", "compiled_abi.py",
             "jacobi_compiled.py",
             "../taskspace/law_compiled.py", "governor_compiled.py",
             "../taskspace/preload_compiled.py", "../taskspace/preload_nd_compiled.py",
             "../taskspace/probe_leak_compiled.py"),
    builder="clfadapt.sim.arm_kernel", lock="build-arm.lock", log="build-arm.log",
    warm="clfadapt.sim.arm_compiled:warm_up", loaded=[], damage=[])
"""The arm kernel in the cache of :mod:`clfadapt.sim.compiled` (files ``arm-kernel-KEY.*``)."""

PROGRESS_EVERY = 1000  # samples between two progress reports (the Python loop's)
CORIOLIS_PEERS = {"pd": 1, "slotine-li": 2, "slotine-li-x2": 3}  # arm_abi.AI.cp's codes
REFUSED_KEYS = 16  # the detector's reported changes the kernel holds (arm_abi.det_offsets)


def unsupported(robot: Any, s: Any) -> str | None:
    """None when :func:`run` reproduces this run, else what it does not take yet (the
    words of ``meta["loop"]``'s note)."""
    why = cache.available()
    if why is not None:
        return why
    # (the Coriolis peers' readouts, christoffel_nd's and the kernel's, leave the actuators
    # the law does not drive out: their force is no part of Lambda(x)'s symbols)
    checks = (
        (getattr(s, "peer", None) not in (None, "computed-torque", *CORIOLIS_PEERS),
         f"the peer {getattr(s, 'peer', None)} (--peer)"),
    )
    for on, what in checks:
        if on:
            return what
    m = robot.model
    for j in robot.joints:
        if int(m.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE),
                                      int(mujoco.mjtJoint.mjJNT_SLIDE)):
            return "a joint that is not a hinge or a slide"  # pragma: no cover - refused at load
    return None


def ready(wait: bool) -> str | None:
    """None when the arm kernel is loaded (built now with ``wait``), else why not; a
    background build then starts (:func:`clfadapt.sim.compiled.ready`)."""
    return cache.ready(wait, SPEC)


def warm_up() -> float:
    """Build the arm kernel into the cache now (the background build's work); its seconds."""
    import time

    t0 = time.perf_counter()
    note = cache.ready(True, SPEC)
    if note is not None:
        raise RuntimeError(f"the arm kernel was not built: {note}")
    return time.perf_counter() - t0


class ArmRun(NamedTuple):
    """What :func:`clfadapt.sim.arm_loop.simulate_arm` set up for its loop (its names)."""

    robot: Any
    s: Any
    pm: Any
    pd: Any
    cm: Any
    cd: Any
    ctl: Any
    law: Any
    C: np.ndarray  # (m, m) the hidden C
    ref: Any  # t -> (x_d, xdot_d, xddot_d) (m,) each, or None (regulation)
    x_start: np.ndarray  # (m,)
    target: np.ndarray  # (m,)
    stop_error: float
    lim: np.ndarray  # (k,) bool: the actuators with a limit
    share: float
    q_post: np.ndarray  # (ndof,) the posture
    rows: dict[str, np.ndarray]  # T, X, XM, U, F, CH, V, W, A, BE, SAT, EE, XR, QP, CO,
    bids: np.ndarray  # BPOS, BQ, XR3: the loop's arrays
    events: list[Any]
    progress: Any
    kf: Any = None  # the estimator (KalmanND, the loop's ``_make_estimator``) or None
    det: Any = None  # the detector: (its KalmanND, its ArmDetector, LOST (N, nf, ndof), the
    # faulted motors of LOST (nf,), the faults in time order), or None
    bel: Any = None  # the loop's law health (d, s) (k,) each: set in place at the end
    b_true: Any = None  # (m,) the hidden constant offset b (zeros: none)
    ct: Any = None  # the computed torque (tracking_peers.ComputedTorqueND) instead of the law
    cp: Any = None  # PD+ or Slotine-Li (tracking_peers.PDPlusND, SlotineLiND) instead of it
    shadow: Any = None  # christoffel_nd's private MjData of the controller's model (with cp)
    comp: Any = None  # the composite adaptation's (g_c [1/s], v^2 [m^2/s^2]) or None
    said: Any = None  # MuJoCo's warnings of the run (list of str; the reset message's words)
    probe: Any = None  # the detector's probe (preload_nd.ArmProbe) or None
    leak: Any = None  # its leak allowance under a model error (preload_nd.ProbeLeak) or None


def _reference_rows(r: ArmRun, N: int, dt: float) -> np.ndarray:
    """(N, 3m): x_d (+ the start), xdot_d, xddot_d of every sample, the floats of the loop's
    own ``ref(t)``."""
    m = r.robot.m
    out = np.zeros((N, 3 * m))
    if r.ref is None:
        out[:, :m] = r.target
        return out
    traj = r.s.reference
    gov = _governed(r)
    ref = r.ref if gov is None else gov.base  # a governed reference: the given path's grid
    if not hasattr(traj, "full_nd"):  # a planar Trajectory: its own floats, packed at once
        # (its vectorised sample: the same numbers as full(i dt), tests/test_references.py)
        rows = np.asarray(traj.sample(np.arange(N) * dt), dtype=float).reshape(N, 6)
        for a, (p, v, acc) in enumerate(((0, 2, 4), (1, 3, 5))):
            out[:, a], out[:, m + a], out[:, 2 * m + a] = rows[:, p], rows[:, v], rows[:, acc]
        out[:, :m] = out[:, :m] + r.x_start
        return out
    for i in range(N):
        xr, vr, ar = ref(i * dt)
        out[i, :m] = xr + r.x_start
        out[i, m:2 * m] = vr
        out[i, 2 * m:] = ar
    return out


def _params(r: ArmRun) -> np.ndarray:
    """The kernel's constants (:func:`clfadapt.sim.arm_abi.prm_offsets`)."""
    robot, law, pm = r.robot, r.law, r.pm
    nv, k, m = pm.nv, robot.k, robot.m
    jl = _limited_joints(robot)
    o = arm_abi.prm_offsets(nv, k, m, len(robot.dofs), len(jl))
    prm = np.zeros(o[-1])
    acts = robot.actuators
    bp = pm.actuator_biasprm[acts]
    mz = np.zeros(m * m)
    Gb = mz if law.gamma_b_matrix is None else law.gamma_b_matrix.ravel()
    Gbi = mz if law.gamma_b_inv is None else law.gamma_b_inv.ravel()
    P = law.P if r.ct is None else r.ct.P  # the peer's W = X^T P X
    # Slotine-Li's W reads its own Gamma^-1 (prm's Gamma^-1 slot)
    Gi = r.cp.gamma_inv if getattr(r.cp, "adapts", False) else law.gamma_inv
    parts = (np.asarray(P).ravel(), law.N, law.gamma_matrix.ravel(), np.asarray(Gi).ravel(),
             np.asarray(r.C, dtype=float).ravel(), robot.force_range, robot.gain, bp[:, 0],
             bp[:, 1], bp[:, 2], robot._kv, robot._damp, robot.fric, robot.ee_offset,
             r.q_post, pm.jnt_range[jl, 0] if len(jl) else [],
             pm.jnt_range[jl, 1] if len(jl) else [], pm.jnt_margin[jl] if len(jl) else [],
             r.lim.astype(float), Gb, Gbi, np.zeros(m) if r.b_true is None else r.b_true)
    for at, end, v in zip(o[:-1], o[1:], parts, strict=True):
        prm[at:end] = np.asarray(v, dtype=float).ravel()
    return prm


def _limited_joints(robot: Any) -> np.ndarray:
    """The mechanism's joints with a limit (ids)."""
    m = robot.model
    return np.array([int(j) for j in robot.joints if m.jnt_limited[j]], dtype=int)


def run(r: ArmRun) -> tuple[int, str, str]:
    """The loop of :func:`~clfadapt.sim.arm_loop.simulate_arm`, compiled, filling its arrays;
    (the last sample, status, message) as the loop leaves them."""
    robot, s, pm, pd, cm, cd = r.robot, r.s, r.pm, r.pd, r.cm, r.cd
    nv, k, m = pm.nv, robot.k, robot.m
    dt = float(pm.opt.timestep)
    rows = r.rows
    N = rows["T"].shape[0]
    adr = np.ascontiguousarray(robot.qpos_adr, dtype=np.int64)
    dofs = np.ascontiguousarray(robot.dofs, dtype=np.int64)
    qres, tau_f, noise_q, noise_v = _sensors(s)
    sensing = bool(qres or noise_q or noise_v)
    kg = float(s.payload[0])
    pay_at = _fault_sample(float(s.payload[1]), dt, N) if kg > 0.0 else N  # (N: none)
    # the controller's own data wherever its model is not the plant's (a model error; a
    # payload, from t_on: the plant's model changes, the controller's does not)
    differs = s.model_error > 0.0 or pay_at < N
    own = sensing or differs or not (pm.nq == len(adr) and nv == len(dofs))
    dd = cd if own else pd  # the data the controller reads (the plant's own: the same bits)
    cmm = cm if own else pm
    jl = _limited_joints(robot)
    jlim = np.ascontiguousarray(pm.jnt_qposadr[jl] if len(jl) else np.zeros(0), dtype=np.int64)
    jseen = np.zeros(max(len(jl), 1), dtype=np.int64)
    ints = {n: np.ascontiguousarray(v, dtype=np.int64) for n, v in (
        ("acts", robot.actuators), ("axes", robot.axes), ("bids", r.bids))}
    prm = _params(r)
    REF = _reference_rows(r, N, dt)
    NQ, NV = _noise_rows(s, N, len(adr), len(dofs))
    sens = np.zeros(4 * len(adr) + 1 + len(dofs))
    sc = np.zeros(arm_abi.scratch_offsets(nv, k, m)[-1])
    chat = np.zeros(m * m)
    kfa = _kf_array(r.kf, m)
    dpar = _det_params(r.det, len(dofs), nv, k)
    dfa = dpar["a"]
    LOST = r.det[2] if r.det is not None else np.zeros(1)
    RES = rows["RES"] if r.det is not None else np.zeros(1)
    if not LOST.flags.c_contiguous:  # pragma: no cover - the loop's np.zeros
        raise RuntimeError("LOST is not contiguous")
    XE = rows["XE"] if r.kf is not None else np.zeros(1)
    off_on = r.law.gamma_b_matrix is not None
    offa = np.zeros(2 * m)  # b_hat, b_hat' (arm_abi.AP.off)
    BH = rows["BH"] if off_on else np.zeros(1)
    pca, sh = _peer_array(r, nv)
    pla = np.zeros(2 * k * m + m)  # the paper's law's J / r, D J / r, (J / r)^T s
    gov = _governed(r)  # the governor's TimeScaledND or None
    gva, GL = _gov_arrays(gov, N, r)
    oth = np.ascontiguousarray(robot._others if robot._others.size else np.zeros(1),
                               dtype=np.int64)
    ofs = np.zeros(nv)
    lpa = _loop_array(robot)
    lsc = np.zeros(arm_abi.loop_offsets(nv, len(robot.loops))[-1])
    pra = _probe_array(r, k, m)
    lka = _leak_array(r, len(dofs), k)
    from clfadapt.sim.arm_loop import (
        _BAD,
        _STEP1_BAD,
        _apply_fault,
        _attach_payload,
        _bad_state,
        _reset_message,
    )

    faults = sorted(s.faults, key=lambda f: (f.t, f.motor))
    at = [_fault_sample(f.t, dt, N) for f in faults]  # each fault's sample (N: none)
    hl = np.zeros(4 * k)  # the plant's d, s; the law's d, s (arm_abi.AP.hl)
    hl[:k], hl[2 * k:3 * k] = 1.0, 1.0
    health = (hl[:k], hl[k:2 * k], hl[2 * k:3 * k], hl[3 * k:])  # views: set in place
    spans: list[tuple[int, np.ndarray, np.ndarray]] = []  # (from sample, plant's d, s)
    keep: list[Any] = [adr, dofs, jlim, jseen, prm, REF, sc, chat, NQ, NV, sens, hl, sh,
                       *ints.values()]
    pp = np.zeros(len(AP), dtype=np.int64)
    # RK4 has no step1 / step2 split: the loop calls mj_forward, then mj_step (the command
    # held over its four stages), and so does the kernel through the same two slots
    names = ("mj_forward" if robot.rk4 else "mj_step1", "mj_step" if robot.rk4 else "mj_step2",
             "mj_fwdPosition", "mj_fwdVelocity", "mj_fullM", "mj_jac", "mj_jacDot")
    for slot, name in zip((AP.step1, AP.step2, AP.fwdpos, AP.fwdvel, AP.fullM, AP.jac,
                           AP.jacdot), names, strict=True):
        pp[slot] = cache.c_address(name)
    pp[AP.fwdact] = cache.c_address("mj_fwdActuation")
    pp[AP.jacbc] = cache.c_address("mj_jacBodyCom") if r.leak is not None else 0
    pp[AP.pm], pp[AP.pd], pp[AP.cm], pp[AP.cd] = pm._address, pd._address, cmm._address, \
        dd._address

    def addr(a: np.ndarray) -> int:
        if not a.flags.c_contiguous:  # pragma: no cover - MjData's arrays and the loop's are
            raise RuntimeError("a non-contiguous array")
        keep.append(a)
        return int(a.ctypes.data) if a.size else 0

    for slot, a in ((AP.p_qpos, pd.qpos), (AP.p_qvel, pd.qvel), (AP.p_ctrl, pd.ctrl),
                    (AP.p_qfrc, pd.qfrc_applied), (AP.p_site_xpos, pd.site_xpos),
                    (AP.p_xpos, pd.xpos), (AP.p_xmat, pd.xmat), (AP.p_xquat, pd.xquat),
                    (AP.p_alen, pd.actuator_length), (AP.p_avel, pd.actuator_velocity),
                    (AP.c_qpos, dd.qpos), (AP.c_qvel, dd.qvel), (AP.c_bias, dd.qfrc_bias),
                    (AP.c_passive, dd.qfrc_passive), (AP.c_moment, dd.actuator_moment),
                    (AP.c_rownnz, dd.moment_rownnz), (AP.c_rowadr, dd.moment_rowadr),
                    (AP.c_colind, dd.moment_colind), (AP.c_site_xpos, dd.site_xpos),
                    (AP.c_xpos, dd.xpos), (AP.c_xmat, dd.xmat), (AP.adr, adr), (AP.dofs, dofs),
                    (AP.acts, ints["acts"]), (AP.axes, ints["axes"]), (AP.bids, ints["bids"]),
                    (AP.jlim, jlim), (AP.jseen, jseen), (AP.prm, prm), (AP.ref, REF),
                    (AP.sc, sc), (AP.chat, chat), (AP.NQ, NQ), (AP.NV, NV), (AP.sens, sens),
                    (AP.hl, hl), (AP.kf, kfa), (AP.XE, XE), (AP.det, dfa), (AP.LOST, LOST),
                    (AP.RES, RES), (AP.off, offa), (AP.BH, BH), (AP.c_damper, dd.qfrc_damper),
                    (AP.pc, pca), (AP.pl, pla),
                    (AP.s_qpos, sh.qpos), (AP.s_qvel, sh.qvel), (AP.s_bias, sh.qfrc_bias),
                    (AP.s_passive, sh.qfrc_passive), (AP.gov, gva), (AP.GL, GL),
                    (AP.c_aforce, dd.actuator_force), (AP.oth, oth), (AP.ofs, ofs),
                    (AP.lp, lpa), (AP.lsc, lsc), (AP.pa, pra), (AP.lk, lka),
                    (AP.c_ximat, dd.ximat), (AP.c_xipos, dd.xipos)):
        pp[slot] = addr(a)
    pp[AP.sm], pp[AP.sh] = r.cm._address, sh._address
    for name in ("T", "X", "XM", "U", "CH", "V", "W", "A", "BE", "SAT", "EE", "QP", "CO",
                 "BPOS", "BQ"):
        pp[getattr(AP, name)] = addr(rows[name])
    for name in ("moment_rownnz", "moment_rowadr", "moment_colind"):
        if getattr(dd, name).dtype != np.int32:  # pragma: no cover - MuJoCo's int
            raise RuntimeError(f"{name} is not int32")
    ip = np.zeros(len(AI), dtype=np.int64)
    ip[AI.last] = N - 1
    ip[AI.every] = PROGRESS_EVERY if r.progress is not None else 0
    ip[AI.nv], ip[AI.k], ip[AI.m] = nv, k, m
    ip[AI.nadr], ip[AI.ndof], ip[AI.nb], ip[AI.nj] = len(adr), len(dofs), len(r.bids), len(jl)
    ip[AI.own] = own
    ip[AI.site], ip[AI.body] = robot.ee_site, robot._ee_body_id()
    fmod = getattr(robot, "friction", "engine") == "model"  # the law's own friction model
    ip[AI.damp] = robot.implicit_damping and not fmod  # (MjcfRobot.state: the engine's only)
    ip[AI.kv] = robot.implicit and bool(np.any(robot._kv != 0.0))
    ip[AI.robust] = {"none": 0, "worst-case": 1, "paper": 2}[r.law.robust.value]
    ip[AI.fric] = bool(s.friction_cover and np.any(robot.fric > 0)) and not fmod
    ip[AI.fmod] = fmod  # b_q without the damping; the model's force and cover (_fm_cover)
    ip[AI.null] = s.posture > 0.0 and k > m
    ip[AI.lim] = bool(np.any(r.lim))
    ip[AI.has_cb] = r.law.chat_bound is not None
    ip[AI.aw] = bool(s.anti_windup) and bool(np.any(r.lim))
    ip[AI.enc], ip[AI.encv] = bool(qres), bool(qres) and tau_f is not None
    ip[AI.has_nq], ip[AI.has_nv] = bool(noise_q), bool(noise_v)
    ip[AI.kf] = r.kf is not None
    ip[AI.kvel] = r.kf is not None and r.kf.velocity_measured
    ip[AI.off] = off_on
    ip[AI.bt] = r.s.b_true is not None
    ip[AI.leak] = r.law.leak is not None
    ip[AI.dz] = r.law.deadzone is not None
    ip[AI.peer] = r.ct is not None
    ip[AI.cp] = CORIOLIS_PEERS[s.peer] if r.cp is not None else 0
    ip[AI.nq] = cmm.nq
    # one readout per direction unless the passive force holds more than damping, springs
    # and gravity compensation (fluid forces: their part even in qdot is in christoffel_nd's
    # +-v pairs, so those are kept)
    ip[AI.cph] = not (float(cm.opt.density) > 0.0 or float(cm.opt.viscosity) > 0.0)
    for name in ("det", "dvel", "nf", "cap", "dL", "dP", "nlags", "lag0", "lag1", "confirm",
                 "kc"):
        ip[getattr(AI, name)] = dpar[name]
    fi = 0
    pay_on = False
    ip[AI.fault_at] = min(at[0] if faults else N, pay_at)
    nan_at = _nan_sample(s.fault_nan_at, dt, N)  # from it on each sample is Python's (N: none)
    ip[AI.fault_at] = min(ip[AI.fault_at], nan_at)
    bad, bad1 = _bad_state(pd, _BAD), _bad_state(pd, _STEP1_BAD)  # MuJoCo's resets so far
    fp = np.zeros(len(AF))
    fp[AF.dt], fp[AF.stop_error], fp[AF.share] = dt, r.stop_error, r.share
    from clfadapt.robots.mjcf import ARM_COND_MAX

    fp[AF.cond_stop] = 10.0 * ARM_COND_MAX
    fp[AF.omega_post] = s.posture
    fp[AF.cb] = r.law.chat_bound if r.law.chat_bound is not None else 0.0
    fp[AF.qres] = qres
    fp[AF.leak] = 0.0 if r.law.leak is None else r.law.leak
    fp[AF.dz] = 0.0 if r.law.deadzone is None else r.law.deadzone
    if r.ct is not None:
        fp[AF.kp], fp[AF.kd] = r.ct.kp, r.ct.kd
    if r.ct is None and r.law.acceleration_gain is not None:  # the acceleration metric
        ip[AI.acc], fp[AF.cacc] = 1, float(r.law.acceleration_gain)
    if r.ct is None and r.law.gain_cap is not None:
        ip[AI.gcap], fp[AF.gcap] = 1, float(r.law.gain_cap)
    ip[AI.paper] = s.clf == "paper"  # the paper's law: J / r, u = tau / r
    ip[AI.gov] = gov is not None
    ip[AI.no] = robot._others.size  # their force leaves b_q (MjcfRobot.state)
    ip[AI.nl] = len(robot.loops)  # the constraint-projected readout (_loop_reduce)
    ip[AI.probe] = r.probe is not None  # the detector's probe: its pattern Python's
    ip[AI.pleak] = r.leak is not None  # its leak allowance (a model error)
    ip[AI.ff] = bool(r.law.feedforward)  # else Proposition 1's form (the paper's, regulating)
    if r.law._bl2 is not None:  # the friction cover's boundary layer: 2 |P21|_2 eps
        ip[AI.bl], fp[AF.bl2] = 1, float(r.law._bl2)
    if r.comp is not None:  # the composite adaptation (its error needs the estimator)
        if r.kf is None:  # pragma: no cover - composite_gain refuses it
            raise RuntimeError("the composite adaptation needs the estimator")
        ip[AI.comp] = 1
        fp[AF.gc], fp[AF.cv2], fp[AF.cveps] = r.comp[0], r.comp[1], float(s.v_eps)
    fp[AF.tau_f] = 0.0 if tau_f is None else float(tau_f)
    from clfadapt.sim.arm_loop import FRICTION_V_EPS

    fp[AF.veps] = FRICTION_V_EPS
    fp[AF.veps_m] = s.v_eps
    from clfadapt.taskspace.fault_detect_nd import FIT_TOL, ISOLATE_MARGIN

    fp[AF.fit_tol], fp[AF.margin] = FIT_TOL, ISOLATE_MARGIN
    _populate([*rows.values(), LOST])  # the rows' fresh pages at once, not fault by fault
    kernel = cache._load(SPEC)
    args = (int(pp.ctypes.data), int(ip.ctypes.data), int(fp.ctypes.data))
    limit_seen: set[int] = set()
    written = 0
    status, message = "completed", ""
    while True:
        code = kernel(*args)
        i = int(ip[AI.i])
        if code == DONE:
            written = i + 1
            break
        if code == PROGRESS:
            r.progress((i - 1) * dt)
            continue
        if code == GOV_ROW:  # the governed path off its given timing: p(s), Python's
            _gov_row(gov, gva, REF, i, r.x_start, m)
            continue
        if code != PY_STEP:  # pragma: no cover
            raise RuntimeError(f"compiled arm step: unknown code {code}")
        while fi < len(faults) and at[fi] <= i:  # the loop's faults of this sample
            u_last = rows["U"][i - 1] if i > 0 else np.zeros(k)
            _apply_fault(faults[fi], i * dt, robot, s.fault_mode, u_last, health, r.events)
            spans.append((i, health[0].copy(), health[1].copy()))
            fi += 1
        if not pay_on and pay_at <= i:  # the payload: the plant's model changes here
            _attach_payload(pm, robot, kg)  # in place: the kernel's pm sees it
            pay_on = True
            r.events.append((i * dt, "payload", f"{kg:g} kg attached at the end effector"))
            # the loop attaches it before this sample's mj_step1 (RK4: mj_forward)
            (mujoco.mj_forward if robot.rk4 else mujoco.mj_step1)(pm, pd)
        ip[AI.fault_at] = min(at[fi] if fi < len(faults) else N, N if pay_on else pay_at)
        ip[AI.fault_at] = min(ip[AI.fault_at], nan_at)
        if i >= nan_at and not robot.rk4 and _bad_state(pd, _STEP1_BAD) != bad1:
            # the loop's reset check (none under RK4, which has no mj_step1): the step
            # before made it, this sample is MuJoCo's reset state (not written)
            status, message = "diverged", _reset_message(max(i - 1, 0) * dt, r.said or [])
            written = i
            if gov is not None:  # the loop stops before this sample's ref(t)
                _gov_back(gva, GL, i)
            i -= 1  # the last written sample (the loop's n = i + 1 after this run)
            break
        c_hat = chat.reshape(m, m).copy()
        if r.leak is not None:  # the kernel's committed leak state for the loop's ProbeLeak
            _leak_absorb(r.leak, lka, len(dofs), k)
        stop, wrote, c_hat = _py_step(r, i, dt, REF[i], c_hat, limit_seen,
                                      (NQ[i] if noise_q else None, NV[i] if noise_v else None,
                                       sens), health, kfa, (dfa, dpar["o"]),
                                      offa if off_on else None, gva if gov is not None else None)
        chat[:] = c_hat.ravel()
        if r.probe is not None:  # the pattern the loop's ArmProbe chose (or kept)
            _probe_sync(r.probe, pra, k)
        if r.leak is not None:  # and the state its ProbeLeak moved on
            _leak_sync(r.leak, lka, len(dofs), k)
        written = i + 1 if wrote else i
        for j, jid in enumerate(jl):
            jseen[j] = int(jid) in limit_seen
        if stop is not None:
            status, message = stop
            if gov is not None and message.startswith("stopped at"):  # before the loop's
                _gov_back(gva, GL, i)  # ref(t): its timing one sample behind
            break
        if i == N - 1:
            break
        if i >= nan_at:  # its mj_step2 ran in _py_step: MuJoCo's reset, as the loop sees it
            if _bad_state(pd, _BAD) != bad:
                status, message = "diverged", _reset_message(i * dt, r.said or [])
                break
            bad1 = _bad_state(pd, _STEP1_BAD)
        ip[AI.i] = i + 1
        if r.progress is not None and i % PROGRESS_EVERY == 0:
            r.progress(i * dt)
    keep.clear()  # the run is over: its arrays need not be held any more
    if gov is not None:  # the timing, its history and events as the loop's calls leave them
        from clfadapt.sim.governor_compiled import absorb

        absorb(gov, gva[:GV.over], GL)
    if r.kf is not None:  # the filter's state as the loop leaves it
        _kf_load(r.kf, kfa, m)
    if r.probe is not None:  # the probe's last level as the loop leaves it
        _probe_absorb(r.probe, pra)
    if r.leak is not None:  # its leak's filter and history too
        _leak_absorb(r.leak, lka, len(dofs), k)
    if r.det is not None:  # the detector's too; the law's health the loop's
        _det_load(r.det[0], r.det[1], dfa, dpar["o"])
    if r.bel is not None:
        r.bel[0][:], r.bel[1][:] = hl[2 * k:3 * k], hl[3 * k:]
    n = written
    ax = list(robot.axes)
    rows["XR"][:n] = REF[:n, :m]
    rows["F"][:n] = robot.force_range * rows["U"][:n]
    for at_i, d, st in spans:  # what the motors gave from each fault on: d u + s
        rows["F"][at_i:n] = robot.force_range * (d * rows["U"][at_i:n] + st)
    rows["XR3"][:n] = rows["EE"][:n]
    rows["XR3"][:n, ax] = rows["XR"][:n]
    return i, status, message


POPULATE_BYTES = 1 << 20  # arrays from this size on are populated ahead (_populate)
_MADV_POPULATE_WRITE = 23  # Linux >= 5.14
_madvise: list[Any] = []  # libc's madvise, once (None: not available)


def _populate(arrays: list[np.ndarray]) -> None:
    """Make the fresh pages of the large ``arrays`` resident and writable in one
    ``madvise(MADV_POPULATE_WRITE)`` each, before the kernel writes them sample by sample.

    A fresh allocation's pages are the operating system's zero pages until first written;
    each first write of a page is a fault (with numpy's huge-page advice, a compaction
    there), which in one process cost 283 ms for the first writes of 90 MB against 7-11 ms
    populated ahead (a 200-s arm7 run logs 90 MB: 2.8 -> 0.1 us a step); memory that glibc
    hands out again is resident already and costs nothing here. Where the call is not
    available (not Linux, an older kernel) nothing is done: the pages fault as before."""
    if not _madvise:
        import ctypes
        import ctypes.util
        import sys

        fn = None
        if sys.platform.startswith("linux"):
            try:
                fn = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").madvise
                fn.argtypes = (ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int)
                fn.restype = ctypes.c_int
            except (OSError, AttributeError):  # pragma: no cover - no libc here
                fn = None
        _madvise.append(fn)
    fn = _madvise[0]
    if fn is None:  # pragma: no cover - not Linux
        return
    for a in arrays:
        if a.nbytes < POPULATE_BYTES:
            continue
        at = int(a.ctypes.data)
        lo = at & ~4095  # whole pages (the array's own first and last pages are mapped)
        if fn(lo, (at + a.nbytes - lo + 4095) & ~4095, _MADV_POPULATE_WRITE) != 0:
            return  # EINVAL: this kernel does not know it (nothing else to try)


def _nan_sample(t_nan: float | None, dt: float, N: int) -> int:
    """The first sample i whose time i dt the loop's NaN injection ``i dt >= t_nan`` takes
    (N: none of the run's N, or no injection)."""
    if t_nan is None or not t_nan <= N * dt:
        return N
    i = max(0, math.ceil(t_nan / dt) - 2)
    while i < N and not i * dt >= t_nan:
        i += 1
    return i


def _peer_array(r: ArmRun, nv: int) -> tuple[np.ndarray, Any]:
    """The kernel's ``pc`` (:func:`clfadapt.sim.arm_abi.peer_offsets`: the Coriolis peer's
    gains, its scratch zero) and the shadow MjData its readouts run on (the loop's own, else
    a new one of the controller's model); zeros (and the loop's or a new shadow) without a
    Coriolis peer."""
    m = r.robot.m
    o = arm_abi.peer_offsets(m, nv)
    a = np.zeros(arm_abi.peer_loop_offsets(m, nv, len(r.robot.loops))[-1])
    sh = r.shadow if r.shadow is not None else mujoco.MjData(r.cm)
    cp = r.cp
    if cp is None:
        return a, sh
    if not r.robot.loops and len(r.robot.dofs) != m:  # pragma: no cover - arm_peer_refusal
        raise RuntimeError("a Coriolis peer needs as many mechanism dofs as task axes")
    Kp, Kd, K, om, G = o[:5]
    if hasattr(cp, "Kp"):  # PD+
        a[Kp:Kp + m * m], a[Kd:Kd + m * m] = np.ravel(cp.Kp), np.ravel(cp.Kd)
    else:  # Slotine-Li
        a[K:K + m * m], a[G:G + m * m] = np.ravel(cp.K), np.ravel(cp.gamma_matrix)
    a[om] = cp.omega
    return a, sh


def _governed(r: ArmRun) -> Any:
    """The run's governed reference (governor.TimeScaledND, the loop's ``ref``) or None."""
    from clfadapt.sim.governor import TimeScaledND

    return r.ref if isinstance(r.ref, TimeScaledND) else None


def _gov_arrays(gov: Any, N: int, r: ArmRun) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's ``gov`` (arm_abi.GV: the timing at sample 0, s = 0, r = 1, no row
    written, the governor's constants; for a planar Circle, Lissajous or MinJerk the path's
    numbers, which the kernel evaluates itself, and x_start) and GL (N, 4) flat, its row 0
    (0, 1, 0, 0); zeros without a governor."""
    gva = np.zeros(GV.n)
    GL = np.zeros(4 * N if gov is not None else 1)
    if gov is None:
        return gva, GL
    from clfadapt.sim import governor as g

    if gov._i != 0 or gov.s != 0.0 or gov.r != 1.0:  # pragma: no cover - a fresh run's
        raise RuntimeError("compiled arm step: the governed reference is not at its start")
    gva[GV.r] = 1.0
    gva[GV.ready] = -1.0
    gva[GV.tau:GV.decel + 1] = (g.GOV_TAU_C, g.GOV_C_TARGET, g.GOV_GAIN, g.GOV_R_MIN, g.GOV_R_MAX,
                        g.GOV_CATCH_DECEL)
    GL[1] = 1.0
    from clfadapt.sim.governor_compiled import GP_N, path_params
    from clfadapt.sim.references import Circle, Lissajous, MinJerk

    traj = r.s.reference
    if type(traj) in (Circle, Lissajous, MinJerk) and r.robot.m in (2, 3):
        # (arm_loop._reference_nd's full: its floats are governor_compiled.path's)
        gva[GV.pk] = 1.0
        gva[GV.xs0:GV.xs0 + r.robot.m] = r.x_start
        gva[GV.gp:GV.gp + GP_N] = path_params(traj)
    elif r.robot.m == 3 and _path3_params(traj) is not None:  # arm_kernel._gov_path3
        gva[GV.pk] = 2.0
        gva[GV.xs0:GV.xs0 + 3] = r.x_start
        gva[GV.gp:GV.gp + GP_N] = _path3_params(traj)
    return gva, GL


def _path3_params(b: Any) -> np.ndarray | None:
    """``gp`` (governor_compiled.GP_N floats) for arm_kernel._gov_path3: a Circle3 (kind 3:
    R, F, cos TILT, sin TILT, the floats of its own full_nd) or a MinJerk3 (kind 4: DX, DY,
    DZ, T), 2 pi; None for any other reference."""
    from clfadapt.sim.governor_compiled import GP_N, GP_P, GP_TWO_PI
    from clfadapt.sim.references import TWO_PI
    from clfadapt.sim.references_3d import Circle3, MinJerk3

    gp = np.zeros(GP_N)
    if type(b) is Circle3:
        a = math.radians(b.TILT)
        gp[0], gp[GP_P:GP_P + 4] = 3.0, (b.R, b.F, math.cos(a), math.sin(a))
    elif type(b) is MinJerk3:
        gp[0], gp[GP_P:GP_P + 4] = 4.0, (b.DX, b.DY, b.DZ, b.T)
    else:
        return None
    gp[GP_TWO_PI] = TWO_PI
    return gp


def _gov_row(gov: Any, gva: np.ndarray, REF: np.ndarray, i: int, x_start: np.ndarray,
             m: int) -> None:
    """Sample i's governed row (TimeScaledND.__call__ at the kernel's s, r, r': p(s), p'(s)
    r, p''(s) r^2 + p'(s) r', the same operations) into REF, x_d moved to the start."""
    x, v, a = gov.base(float(gva[GV.s]))
    r, rd = float(gva[GV.r]), float(gva[GV.rd])
    if r != 1.0 or rd != 0.0:
        a = a * (r * r) + v * rd
        v = v * r
    REF[i, :m] = x + x_start
    REF[i, m:2 * m] = v
    REF[i, 2 * m:] = a
    gva[GV.ready] = float(i)


def _gov_back(gva: np.ndarray, GL: np.ndarray, i: int) -> None:
    """The timing back at sample i - 1 (a stop before the loop's ``ref(t)`` of sample i)."""
    j = max(i - 1, 0)
    gva[GV.i] = float(j)
    gva[GV.s], gva[GV.r], gva[GV.rd], gva[GV.c] = GL[4 * j:4 * j + 4]


def _loop_array(robot: Any) -> np.ndarray:
    """The kernel's ``lp`` (arm_abi.AP.lp): per connect loop its bodies, sites (-1: none) and
    anchors (MjcfRobot._loop_rows' _Loop), as floats; one zero without loops."""
    lps = robot.loops
    a = np.zeros(max(10 * len(lps), 1))
    for n, lp in enumerate(lps):
        a[10 * n:10 * n + 4] = lp.b1, lp.b2, lp.site1, lp.site2
        a[10 * n + 4:10 * n + 7] = lp.a1
        a[10 * n + 7:10 * n + 10] = lp.a2
    return a


def _fault_sample(t_f: float, dt: float, N: int) -> int:
    """The first sample i whose time i dt the loop's test ``t_f <= i dt + 1e-12`` passes (N:
    none of the run's N)."""
    if not t_f <= N * dt:
        return N
    i = max(0, math.ceil((t_f - 1e-12) / dt) - 2)
    while i < N and not t_f <= i * dt + 1e-12:
        i += 1
    return i


def _sensors(s: Any) -> tuple[float, float | None, float, float]:
    """(the encoders' resolution (0: exact), their filter's tau (None: the engine's
    velocity), the position noise's std, the velocity noise's std), as the loop reads them."""
    cpr, tau_f = int(s.encoder[0]), s.encoder[1]
    noise_q, noise_v = (float(v) for v in s.noise)
    return (2.0 * np.pi / cpr) if cpr else 0.0, tau_f, noise_q, noise_v


def _noise_rows(s: Any, N: int, nq: int, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """The sensors' noise of every sample, (N, nq) and (N, nv) (empty where off): the loop's
    draws, ``rng.normal(0, std, n)`` per sample, positions first, from its generator."""
    _, _, noise_q, noise_v = _sensors(s)
    per = (nq if noise_q else 0) + (nv if noise_v else 0)
    if not per:
        return np.zeros(0), np.zeros(0)
    z = np.random.default_rng(s.seed).normal(0.0, 1.0, N * per).reshape(N, per)
    NQ = 0.0 + noise_q * z[:, :nq] if noise_q else np.zeros(0)  # normal(0, std): 0 + std z
    NV = 0.0 + noise_v * z[:, per - nv:] if noise_v else np.zeros(0)
    return np.ascontiguousarray(NQ), np.ascontiguousarray(NV)


def _kf_array(kf: Any, m: int) -> np.ndarray:
    """The kernel's ``kf`` (:func:`clfadapt.sim.arm_abi.kf_offsets`): the filter's state, a
    zero a_prev (the loop's start) and its gain; zeros without a filter."""
    o = arm_abi.kf_offsets(m)
    a = np.zeros(o[-1])
    if kf is None:
        return a
    p, v, d, st, _, K = o[:6]
    a[p:p + m], a[v:v + m], a[d:d + m] = kf.p, kf.v, kf.d
    a[st] = float(kf._started)
    Kx = np.asarray(kf.K, dtype=float)
    for row in range(3):
        a[K + 2 * row] = Kx[row, 0]
        if kf.velocity_measured:
            a[K + 2 * row + 1] = Kx[row, 1]
    return a


def _kf_load(kf: Any, a: np.ndarray, m: int) -> np.ndarray:
    """The filter's state from the kernel's ``kf`` into ``kf``; its a_prev (m,)."""
    p, v, d, st, ap = arm_abi.kf_offsets(m)[:5]
    kf.p, kf.v, kf.d = a[p:p + m].copy(), a[v:v + m].copy(), a[d:d + m].copy()
    kf._started = bool(a[st])
    return a[ap:ap + m].copy()


def _kf_store(kf: Any, a: np.ndarray, m: int, a_prev: np.ndarray) -> None:
    """The filter's state and a_prev into the kernel's ``kf``."""
    p, v, d, st, ap = arm_abi.kf_offsets(m)[:5]
    a[p:p + m], a[v:v + m], a[d:d + m] = kf.p, kf.v, kf.d
    a[st] = float(kf._started)
    a[ap:ap + m] = a_prev


def _det_params(det: Any, ndof: int, nv: int, k: int) -> dict[str, Any]:
    """The kernel's detector: its ``det`` array (:func:`clfadapt.sim.arm_abi.det_offsets`:
    the filter's state and gain, the change test's counters, thresholds and history, the
    faulted motors of LOST), those offsets (``o``) and its integers (``AI``'s det, dvel, nf,
    cap, dL, dP, nlags, lag0, lag1); zeros without a detector."""
    names = ("det", "dvel", "nf", "cap", "dL", "dP", "nlags", "lag0", "lag1", "confirm", "kc")
    if det is None:
        o0 = arm_abi.det_offsets(ndof, nv, 0, 0)
        return {**dict.fromkeys(names, 0), "a": np.zeros(o0[-1]), "o": o0}
    dkf, dt_, _, fidx, _ = det
    if len(dt_.lags) > 2:  # pragma: no cover - ArmDetector tests one or two lags
        raise RuntimeError("the kernel's detector tests at most two lags")
    cap = dt_.lags[-1] + 1
    o = arm_abi.det_offsets(ndof, nv, len(fidx), cap, k, REFUSED_KEYS)
    a = np.zeros(o[-1])
    K, thr, fi = o[5], o[7], o[8]
    Kd = np.zeros((3, 2))  # the gain, its second column 0 where the velocity is not measured
    Kd[:, :2 if dkf.velocity_measured else 1] = np.asarray(dkf.K, dtype=float)
    a[K:K + 6] = Kd.ravel()
    for li, th in enumerate(dt_.thrs):
        a[thr + li * ndof:thr + (li + 1) * ndof] = np.broadcast_to(th, (ndof,))
    a[fi:fi + len(fidx)] = fidx
    lim = o[22]  # the joint limits (ArmDetector's limits, -inf / inf: none) and the memory
    lo, hi = (np.full(ndof, -np.inf), np.full(ndof, np.inf)) if dt_.limits is None \
        else dt_.limits
    a[lim:lim + ndof], a[lim + ndof:lim + 2 * ndof] = lo, hi
    a[lim + 2 * ndof] = dt_.limit_memory
    a[o[23]:o[23] + ndof] = dt_.limit_memory + 1  # never seen at a limit
    _det_store(dkf, dt_, a, o, np.zeros(ndof))
    return {"det": 1, "dvel": int(dkf.velocity_measured), "nf": len(fidx), "cap": cap,
            "dL": dt_.L, "dP": dt_.P, "nlags": len(dt_.lags), "lag0": dt_.lags[0],
            "lag1": dt_.lags[-1], "confirm": dt_.confirm, "kc": REFUSED_KEYS, "a": a, "o": o}


def _det_load(dkf: Any, dt_: Any, a: np.ndarray, o: tuple[int, ...]) -> np.ndarray:
    """The detector's state from the kernel's ``det`` (offsets ``o``) into its filter and
    change test; its aq_prev (ndof,)."""
    n, cap = dkf.m, dt_.lags[-1] + 1
    p, v, d, st, aq, _, ctr = o[:7]
    ring = o[16]
    dkf.p, dkf.v, dkf.d = a[p:p + n].copy(), a[v:v + n].copy(), a[d:d + n].copy()
    dkf._started = bool(a[st])
    dt_._quiet, dt_._bad, dt_._run, dt_._run_j = (int(a[ctr + j]) for j in range(4))
    dt_._calm = int(a[ctr + 5])
    if dt_.limits is not None:  # the samples since each joint was seen at its limit
        dt_._age = a[o[23]:o[23] + n].astype(int)
    count = int(a[ctr + 4])
    dt_._hist = deque((a[ring + (c % cap) * n:ring + (c % cap + 1) * n].copy()
                       for c in range(max(0, count - cap), count)), maxlen=cap)
    return a[aq:aq + n].copy()


def _det_store(dkf: Any, dt_: Any, a: np.ndarray, o: tuple[int, ...],
               aq_prev: np.ndarray) -> None:
    """The detector's filter, change test (its history in slots 0.. in order) and aq_prev
    into the kernel's ``det``."""
    n = dkf.m
    p, v, d, st, aq, _, ctr = o[:7]
    ring = o[16]
    a[p:p + n], a[v:v + n], a[d:d + n] = dkf.p, dkf.v, dkf.d
    a[st] = float(dkf._started)
    a[aq:aq + n] = aq_prev
    a[ctr:ctr + 4] = dt_._quiet, dt_._bad, dt_._run, dt_._run_j
    a[ctr + 5] = dt_._calm
    if dt_.limits is not None:
        a[o[23]:o[23] + n] = dt_._age
    a[ctr + 4] = len(dt_._hist)
    for c, r in enumerate(dt_._hist):
        a[ring + c * n:ring + (c + 1) * n] = r
    if len(o) > 22:  # the refused keys, as many as the kernel holds (the rest: Python's)
        keys, kk = o[21], (o[22] - o[21] - 1) // REFUSED_KEYS - 1 if REFUSED_KEYS else 0
        held = sorted(dt_.refused)[:REFUSED_KEYS]
        a[keys] = len(held)
        for c, key in enumerate(held):
            at = keys + 1 + c * (kk + 1)
            a[at] = len(key)
            a[at + 1:at + 1 + len(key)] = key


def _py_step(r: ArmRun, i: int, dt: float, ref_row: np.ndarray, c_hat: np.ndarray,
             limit_seen: set[int], sensed: tuple[Any, Any, np.ndarray],
             health: tuple[np.ndarray, ...], kfa: np.ndarray | None = None,
             dfa: tuple[np.ndarray, tuple[int, ...]] | None = None,
             offa: np.ndarray | None = None, gova: np.ndarray | None = None
             ) -> tuple[tuple[str, str] | None, bool, np.ndarray]:
    """Sample i of the Python loop (after its mj_step1; the supported runs' branches only;
    ``sensed``: this sample's noise (or None) and the encoders' state, moved on here;
    ``health``: the plant's d, s and the law's, this sample's faults applied; ``kfa``: the
    estimator's state in the kernel's array, moved on here; ``dfa``: the detector's, and its
    offsets, moved on here, a declared motor set off in the law's health; ``offa``: the
    adaptive offset's b_hat (and b_hat'), moved on here): (the stop
    (status, message) or None, whether its row was written, Chat after it)."""
    from clfadapt.errors import SingularConfigurationError
    from clfadapt.robots.mjcf import ARM_COND_MAX
    from clfadapt.sim.arm_loop import _detect, _model_qdd, _null_space, _PeerOut
    from clfadapt.taskspace.tracking_peers import least_norm_command

    robot, s, pm, pd, cd, ctl, law = r.robot, r.s, r.pm, r.pd, r.cd, r.ctl, r.law
    m, k = robot.m, robot.k
    adr, dofs = robot.qpos_adr, robot.dofs
    rows = r.rows
    t = i * dt
    q = pd.qpos[adr].copy()
    qd = pd.qvel[dofs].copy()
    qres, tau_f, _, _ = _sensors(s)
    nq_row, nv_row, sens = sensed
    n = len(adr)
    if qres:
        q = np.round(q / qres) * qres
        if tau_f is not None:  # the quantised positions' difference, filtered
            raw = np.zeros_like(q) if not sens[2 * n] else (q - sens[:n]) / dt
            a_f = dt / (tau_f + dt)
            sens[n:2 * n] = sens[n:2 * n] + a_f * (raw - sens[n:2 * n])
            qd = sens[n:2 * n].copy()
        sens[:n] = q
        sens[2 * n] = 1.0
    if nq_row is not None:
        q = q + nq_row
    if nv_row is not None:
        qd = qd + nv_row
    cd.qpos[adr] = q
    cd.qvel[dofs] = qd
    try:
        st = ctl.state(cd)
    except SingularConfigurationError as exc:
        return ("diverged", f"stopped at t = {t:.4f} s: {exc}"), False, c_hat
    x_true = robot.ee_point(pd)
    xr, vr, ar = ref_row[:m], ref_row[m:2 * m], ref_row[2 * m:]
    X1m, X2m = st.x - xr, st.xd - vr  # what the sensors say
    kf = r.kf
    if kf is not None:
        a_prev = _kf_load(kf, kfa, m)
        X1, X2 = kf.step(X1m, X2m, a_prev)
    else:
        X1, X2 = X1m, X2m
    fr = (st.Jbar, robot.fric) if (s.friction_cover and np.any(robot.fric > 0)) else None
    if law.friction_model is not None:  # the law's own model: the friction dofs' rows
        fd = robot.friction_dofs()
        fr = (st.Jbar[fd], robot.fric[fd])
    eff_true, stuck_true, eff_bel, stuck_bel = health
    det = r.det
    allow = None
    if r.leak is not None and det is not None:  # the probe's leak: the detector's allowance
        from clfadapt.sim.arm_loop import _leak_allowance

        r.leak.step()
        allow = _leak_allowance(r.leak, st, dofs, det[1], ctl, cd)
    if det is not None and dfa is not None:  # the loop's detector and supervisor
        dkf, dtest, LOST, fidx, faults = det
        aq_prev = _det_load(dkf, dtest, *dfa)
        h_dir, rows["RES"][i] = _detect(dkf, dtest, q, qd, aq_prev, st, ctl,
                                        (eff_bel, stuck_bel), faults, t, r.events, allow)
    law.set_health(eff_bel if np.any(eff_bel < 1.0) else None,
                   stuck_bel if np.any(stuck_bel != 0.0) else None)
    b_hat = None if offa is None else offa[:m].copy()
    ct = r.ct
    if ct is not None:  # the peer instead of the law: u of minimum norm, W = X^T P X
        u = ct.command(ct.force(X1, X2, vr, ar, st.M, st.bias), st.J, eff_bel, stuck_bel)
        out = _PeerOut(ct.W(X1, X2), np.zeros((m, m)))
    elif r.cp is not None:  # PD+ / Slotine-Li: C_cor at the sensed q and xdot
        from clfadapt.robots.coriolis import christoffel_nd, coriolis_nd

        Fp, cdot, Vp = r.cp.step(X1, X2, vr, ar, st.M, st.bias,
                                 coriolis_nd(christoffel_nd(ctl, cd, r.shadow), st.xd), c_hat)
        u = least_norm_command(Fp, st.J, eff_bel, stuck_bel)
        out = _PeerOut(Vp, cdot)
    elif s.clf == "paper":  # the law in force units: tau = r u
        out = law(X1, X2, vr, ar, st.M, st.J / robot.force_range[:, None], st.bias, c_hat,
                  friction=fr, b_hat=b_hat)
        u = out.tau / robot.force_range
    else:
        out = law(X1, X2, vr, ar, st.M, st.J, st.bias, c_hat, friction=fr, b_hat=b_hat)
        u = out.tau
    if r.comp is not None:  # the loop's composite term: Chat' -= (g_c / v^2) e u^T
        from clfadapt.sim.arm_loop import composite_error

        e_c = composite_error(st, kf.disturbance(), qd, ctl, s.v_eps)
        u_c = X2 + vr
        out = out._replace(c_hat_dot=out.c_hat_dot - r.comp[0] / (r.comp[1] + u_c @ u_c)
                           * np.outer(e_c, u_c))
    if s.posture > 0.0 and k > m:
        u = _null_space(ctl, cd, st, u, r.q_post, s.posture, eff_bel)
    if r.probe is not None:  # the detector's probe: +-a along null((D J_u)^T)
        u_law = u
        u = r.probe.apply(i, u, st.J, eff_bel, r.lim, r.share)
        if r.leak is not None:  # its joint torque (the limit below scales no probed u)
            r.leak.push(st.B.T @ (eff_bel * (u - u_law)))
    sat = out.saturated
    lim = r.lim
    clipped = False
    if np.any(lim):
        ratio = float(np.max(np.abs(u[lim]))) / r.share
        clipped = ratio > 1.0
        if gova is not None:  # the governor's flag for the next sample's timing
            gova[GV.over] = 1.0 if clipped else 0.0
        if ratio > 1.0:
            u = u / ratio
            sat = True
    cw = (out.V if ct is not None else r.cp.W(out.V, c_hat, r.C) if r.cp is not None
          else law.W(out.V, c_hat, r.C) if b_hat is None
          else law.W(out.V, c_hat, r.C, b_hat, r.b_true))
    if not np.all(np.isfinite(u)):
        return ("diverged", f"NaN or Inf in the command at t = {t:.4f} s"), False, c_hat
    if kf is not None:  # the model's error acceleration over the coming step
        Fc = (st.J.T @ (eff_bel * u + stuck_bel) - st.bias
              - (r.C if ct is not None else c_hat) @ (X2 + vr))  # the oracle knows C
        if b_hat is not None:
            Fc = Fc - b_hat
        _kf_store(kf, kfa, m, np.linalg.solve(st.M, Fc) - ar)
    u_act = eff_true * u + stuck_true
    if det is not None and dfa is not None:  # the model's joint acceleration; the lost torque
        _det_store(dkf, dtest, dfa[0], dfa[1], _model_qdd(st, ctl, cd, u, eff_bel, stuck_bel))
        for a, j in enumerate(fidx):
            LOST[i, a] = (u[j] - u_act[j]) * h_dir[j]
    pd.ctrl[robot.actuators] = robot.ctrl_for(pd, u_act)
    jac3 = np.zeros((3, pm.nv))
    jr = np.zeros((3, pm.nv))
    mujoco.mj_jac(pm, pd, jac3, jr, x_true, robot._ee_body_id())
    ax = list(robot.axes)
    xdot_true = (jac3 @ pd.qvel)[ax]
    fh = np.zeros(3)
    fh[ax] = -r.C @ xdot_true
    if s.b_true is not None:  # the hidden constant offset
        fh[ax] = fh[ax] - r.b_true
    if s.fault_nan_at is not None and t >= s.fault_nan_at:  # the loop's NaN injection
        fh[:] = math.nan
    pd.qfrc_applied[:] = jac3.T @ fh
    rows["T"][i], rows["X"][i, :m], rows["X"][i, m:] = t, x_true[ax] - xr, xdot_true - vr
    rows["XM"][i, :m], rows["XM"][i, m:] = X1m, X2m
    if kf is not None:
        rows["XE"][i, :m], rows["XE"][i, m:] = X1, X2
    rows["U"][i], rows["F"][i], rows["CH"][i] = u, robot.force_range * u_act, c_hat
    if b_hat is not None:
        rows["BH"][i] = b_hat
    rows["V"][i], rows["W"][i], rows["A"][i] = out.V, cw, out.a
    rows["BE"][i], rows["SAT"][i] = out.beta, sat
    rows["EE"][i], rows["XR"][i], rows["QP"][i] = x_true, xr, pd.qpos[adr]
    rows["CO"][i] = st.cond
    rows["BPOS"][i], rows["BQ"][i] = pd.xpos[r.bids], pd.xquat[r.bids]
    rows["XR3"][i] = x_true
    rows["XR3"][i, ax] = xr
    stop = None
    if not np.all(np.isfinite(u)) or not np.all(np.isfinite(X1)):
        stop = "diverged", f"NaN in the state or command at t = {t:.4f} s"
    elif float(np.linalg.norm(X1)) > r.stop_error:
        stop = ("diverged", f"runaway: |x - x_d| = {np.linalg.norm(X1):.4g} > "
                f"{r.stop_error:.4g} at t = {t:.4f} s")
    elif st.cond > 10.0 * ARM_COND_MAX:
        stop = ("diverged", f"near a singularity: cond(J) = {st.cond:.3g} at t = {t:.4f} s")
    if stop is not None:
        return stop, True, c_hat
    for j in robot.joint_limit_hits(pd):
        if j not in limit_seen:
            limit_seen.add(j)
            r.events.append((t, "joint-limit", f"joint {robot.joint_name(j)} reached its "
                             f"limit"))
    if i == rows["T"].shape[0] - 1:
        return None, True, c_hat
    (mujoco.mj_step if robot.rk4 else mujoco.mj_step2)(pm, pd)
    if s.anti_windup and clipped:  # the loop's anti-windup: Chat (and b_hat) held
        return None, True, c_hat
    if offa is not None:
        offa[:m] = b_hat + dt * out.b_hat_dot
    return None, True, c_hat + dt * out.c_hat_dot


def _probe_array(r: ArmRun, k: int, m: int) -> np.ndarray:
    """The detector's probe for the kernel (taskspace.preload_nd_compiled.pack; one unused
    slot without one)."""
    if r.probe is None:
        return np.zeros(1)
    from clfadapt.taskspace import preload_nd_compiled

    return preload_nd_compiled.pack(r.probe, k, m, r.lim, r.share)


def _probe_sync(pr: Any, pra: np.ndarray, k: int) -> None:
    """After a sample Python stepped: the pattern (and level) its ArmProbe holds, for the
    kernel."""
    from clfadapt.taskspace.preload_nd_compiled import sync

    sync(pr, pra, k)


def _probe_absorb(pr: Any, pra: np.ndarray) -> None:
    """After the run: the kernel's last level into the loop's ArmProbe."""
    from clfadapt.taskspace.preload_nd_compiled import absorb

    absorb(pr, pra)


def _leak_array(r: ArmRun, ndof: int, k: int) -> np.ndarray:
    """The probe's leak allowance for the kernel (taskspace.probe_leak_compiled.pack, the
    controller's model's bodies; the header alone, zeros, without one)."""
    from clfadapt.taskspace import probe_leak_compiled

    if r.leak is None:
        return np.zeros(probe_leak_compiled.LK_N)
    return probe_leak_compiled.pack(r.leak, r.cm, ndof, k, body=r.ctl._ee_body_id())


def _leak_sync(leak: Any, lka: np.ndarray, ndof: int, k: int) -> None:
    """After a sample Python stepped: its ProbeLeak's state, for the kernel."""
    from clfadapt.taskspace.probe_leak_compiled import sync

    sync(leak, lka, ndof, k)


def _leak_absorb(leak: Any, lka: np.ndarray, ndof: int, k: int) -> None:
    """The kernel's committed leak state into the loop's ProbeLeak (before a sample Python
    steps; after the run)."""
    from clfadapt.taskspace.probe_leak_compiled import absorb

    absorb(leak, lka, ndof, k)
