"""The compiled kernel's interface (:mod:`clfadapt.sim.compiled_kernel`): the codes it returns
and the slots of its three argument arrays. Part of the built kernel's cache key: a change
here rebuilds it (:func:`clfadapt.sim.compiled.build`)."""

from __future__ import annotations

import hashlib
from typing import NamedTuple

__all__ = ["COMMIT", "DECLARE", "DIVERGED", "DONE", "ENGINE_BAD", "EV_CAP", "FLUSH", "FP", "GROW",
           "IP", "KP", "LAW_FAIL", "MODEL_FAIL", "PAYLOAD", "PP", "SENSE_FAIL", "STATE_FAIL",
           "TAU_BAD", "TOLD", "source_digest"]


def source_digest(path: str) -> str:
    """The sha256 (hex) of a file's bytes. Each module the kernels are built from calls it on
    its own ``__file__`` as it is imported (``SOURCE_SHA256``), so the cache key describes the
    code this process holds, not what the file on disk says now (a file edited after the
    import would otherwise file old code under the new source's key)."""
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


SOURCE_SHA256 = source_digest(__file__)

# codes the kernel returns with
DONE, COMMIT, STATE_FAIL, DIVERGED, LAW_FAIL, TAU_BAD, ENGINE_BAD = range(7)
TOLD = 7  # the fault-aware supervisor is told of a fault at this sample, before its law
SENSE_FAIL = 9  # the encoders' forward kinematics is singular (Python's sensor raises it)
FLUSH = 8  # the supervisor's event buffer is full (after the sample's row)
EV_CAP = 32  # its entries: (sample, cond(D J)) of each cond-warning / cond-clear
MODEL_FAIL = 10  # the controller's own model is singular (its view's state() raises it)
PAYLOAD = 11  # the payload is picked up in this step (Python sets the mass, mj_setConst)
DECLARE = 12  # the supervisor's detector declared a motor at this sample, before its law
GROW = 13  # its identified set's polygons need wider slots (before its check: grown, again)

# the estimator's floats (PP.kf): the stage's [dt, has a limit, limit, ax, ay, M (4)], then
# each filter's block of KF_W floats [dt, velocity measured, k00, k01, k10, k11, k20, k21,
# started, px, py, vx, vy, dx, dy] (the controller's at KF_MAIN, the detector's fast one at
# KF_FAST)
KF_W = 15
KF_MAIN = 10
KF_FAST = KF_MAIN + KF_W
KF_N = KF_FAST + KF_W


class _PP(NamedTuple):  # the kernel's addresses: slots of its first argument
    step1: int
    step2: int
    model: int
    data: int
    efc: int  # the offset of the efc_J pointer in mjData
    M: int
    qvel: int
    qpos: int
    bias: int
    ctrl: int
    qfrc: int
    warn: int
    wl: int
    masks: int
    gi: int
    gf: int
    lp: int
    hp: int
    Cw: int
    table: int
    st: int
    snap_rows: int
    snap_src: int
    anchor_rows: int
    anchor_src: int
    ref: int  # tracking: the reference's rows (x_d, xdot_d, xddot_d) from sample ip[ref0] on
    act: int  # the actuator stage (MotorStage): [limit (0: none), nf, (motor, kind, t, G) nf]
    act_st: int  # its state: delivered over the last step (k), per fault active (nf), held (nf)
    cmd: int  # the commanded tau of every sample (steps + 1, k), as the stage keeps it
    over: int  # per sample, 1.0 where the command asked some motor beyond the limit
    sv: int  # the fault-aware supervisor: [next T told (inf: none), its dt, cond_warn,
    #          warned, has a last command, the last command (k)]
    ev: int  # its cond(D J) events since the last return: (sample, cond) EV_CAP times
    nz: int  # the sensor's noise rows (4 floats a sample) from sample ip[nz0] on
    xm: int  # the x_meas table (steps + 1, 4): what the controller saw
    enc: int  # the encoders: [dq, tau, target (2), home (2), qposadr (3), offsets (3),
    #           bases (3 x 2), l1 (3), l2 (3), the target's counts (3)]
    enc_st: int  # their state: [has a last estimate, p (2), its t, the filtered v (2),
    #              the reading is the target's counts]
    kf: int  # the estimator stage (KF_N floats, above)
    xe: int  # the x_est table (steps + 1, 4): the estimate the controller saw
    xo: int  # the law's extra in/out: [d^ (2) in, the known force (2) out, M d^ (2) in,
    #          the encoders' reading in the target's cell (1.0) in]
    jt: int  # the plant's J (2 k) where the controller's model gives the law its own
    nfwd: int  # the controller's model: the addresses of the engine stages it runs (int64:
    #            [n, n stages f(m, d), mj_rne or 0]; compiled.MODEL_STAGES)
    nmodel: int  # its mjModel, its mjData
    ndata: int
    nM: int  # its qM, qvel, qpos, qfrc_bias
    nqvel: int
    nqpos: int
    nbias: int
    ngi: int  # its view's indices and constants (as gi, gf)
    ngf: int
    dp: int  # the supervisor's residual detector: its parameters (detect_compiled.pack)
    ds: int  # its state (detect_compiled: the last prediction, the counts, the history)
    dl: int  # its log for the reports (ip[dlog] floats a sample): [tested, the change
    #          thresholds are set, the static thresholds (k), the change thresholds (k),
    #          the prediction's J (2 k), the motors believed off (k), the command (k), J (2 k)]
    gp: int  # the governed reference (governor_compiled): its parameters, its timing's
    gs: int  # state, its log (s, r, r', c) per sample and the run's x_ref rows (steps + 1, 4)
    gl: int
    gx: int
    cfp: int  # a tracking peer's Coriolis probe (CoriolisProbe): mj_fwdPosition's and
    cfv: int  # mj_fwdVelocity's addresses, its private mjData, and that data's qM, qvel,
    cdata: int  # qpos, qfrc_bias; a scratch J (2 k)
    cM: int
    cqvel: int
    cqpos: int
    cbias: int
    cJ: int
    pr: int  # the supervisor's probe (--detect-probe; taskspace.preload_compiled.pack): [its
    #          amplitude (0: none), frequency, dt, has a limit, the limit, the last level]


class _IP(NamedTuple):  # its integers
    i: int
    stop_at: int
    resume: int
    steps: int
    warn0: int
    has_w: int
    every: int
    nw: int
    wstride: int
    ncols: int
    snap_w: int
    anchor_w: int
    track: int  # 1: a reference (the law sees X - x_d and gets xdot_d, xddot_d)
    ref0: int  # the sample of the reference's first row
    has_act: int  # 1: an actuator stage between the law and the motors
    ndel: int  # the commands the actuator stage has delivered (written by the kernel)
    sup: int  # 1: the law is a fault-aware supervisor's (told of the faults)
    nev: int  # the events in ev (the kernel adds, Python empties)
    nlaw: int  # the law's calls so far (the supervisor's clock)
    sensed: int  # 1: a GaussianNoise sensor stage (the law sees x + n); 2: encoders
    nz0: int  # the sample of the noise's first row
    est: int  # 0: no estimator; 1: the controller's filter; 2: and the detector's fast one
    pf: int  # 1: the estimator predicts with the law's predicted_force (else J^T tau - bias)
    dob: int  # 1: the law's disturbance feedforward reads the fast filter's d^ (else main's)
    model: int  # 1: the controller's own model (NominalModel) gives the law M, J, bias
    nq: int  # the plant's nq and nv (copied into the model each step)
    nv: int
    payload: int  # 1: a payload is still to be picked up (at fp[FP.t_pay])
    det: int  # the supervisor's detector: 0 none, 1 the difference quotient (exact), 2 the
    #           estimator's residual M d^ (noise terms)
    dlog: int  # the floats of its log a sample (0: no log)
    gov: int  # 1: the reference is governed (--governor): the kernel evaluates its rows;
    #           2: an ungoverned Circle / Lissajous / MinJerk, its full(i dt) evaluated
    #           by the kernel (PP.gp: governor_compiled.path_params); 0: rows in PP.ref
    peer: int  # 1: the controller is a peer (taskspace.peers_compiled), not the one law
    cor: int  # 1: the peer reads the task-space Coriolis matrix (its probe, in the kernel)


class _FP(NamedTuple):  # its floats
    dt: int
    lim2: int
    limit: int
    t_pay: int  # [s] the payload's pick-up time


class _KP(NamedTuple):  # the estimator stage's slots in PP.kf
    dt: int
    has_lim: int
    lim: int
    ax: int
    ay: int
    M: int


PP, IP, FP = _PP(*range(len(_PP._fields))), _IP(*range(len(_IP._fields))), _FP(0, 1, 2, 3)
KP = _KP(0, 1, 2, 3, 4, 5)
