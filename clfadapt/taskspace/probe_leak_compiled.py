"""The probe's leak allowance under a model error and a payload bound (``preload_nd.ProbeLeak``,
``--detect-probe`` with ``--model-error`` or ``--detect-payload``) in the form ``arm_kernel``
compiles (numba, no LAPACK, no allocation; issue 25).

The readable reference is ``ProbeLeak`` (its module docstring, "The leak of a model error"
and "Body by body"). What the kernel does per sample, on pointers (numpy arrays here, so the
functions run as they are in Python too; ``tests/test_arm_compiled_probe_leak.py`` compares
them with ``ProbeLeak`` on random states):

- :func:`step`: ``ProbeLeak.step``, the detector filter's steady gain run on the probe's
  joint torque, the same arithmetic in the same order, into the sample's new slots (the
  kernel commits them with the detector's state, :func:`commit`, so a sample it hands to
  Python leaves them untouched);
- :func:`allowance`: ``ProbeLeak.allowance``, rho per lag: for Delta f the filtered torque's
  change over the lag, w = Minv Delta f, v_b = M_b w and A = T^-1 M_qd,
  e / (1 - e) sum_b (|A Minv v_b| + e |A Q|_2 |Q v_b|). Where Python builds each body's
  M_b = m_b Jp_b^T Jp_b + Jr_b^T R_b I_b R_b^T Jr_b and then M_b w, the kernel takes
  v_b = m_b Jp_b^T (Jp_b w) + Jr_b^T (R_b I_b R_b^T (Jr_b w)) (the same vector, another
  order of its sums: to rounding); Jp_b, Jr_b are MuJoCo's ``mj_jacBodyCom`` of the
  controller's model at its data (the kernel calls it by address into ``lk``,
  :func:`body_frame` then reads the data's ``ximat``). Python forms Q = Minv^1/2 (numpy's
  ``eigh``, :func:`~clfadapt.taskspace.preload_nd.leak_split`) and |A Q|_2 (numpy's SVD);
  the kernel forms neither, for the same numbers: Q is symmetric with Q Q = Minv, so
  |Q v_b|^2 = v_b^T Minv v_b (y = Minv v_b is the first term's already) and
  |A Q|_2^2 = lambda_max(A Q Q A^T) = lambda_max(G), G = A Minv A^T = T^-1 H T^-1 (ndof,
  ndof), H = M_qd Minv_dd M_qd^T once a sample for both lags; lambda_max(G) is G's largest
  column norm after one-sided Jacobi (:func:`~clfadapt.sim.jacobi_compiled.jacobi`, the
  arm kernel's SVDs' routine: G >= 0, so its singular values are its eigenvalues). One
  Jacobi of the small G per lag instead of Jacobi on Minv for Q, Q itself and Jacobi on
  A Q; the same to rounding, on a closed chain's constrained Minv_c too (rank 2 of 8 on the
  planar manipulator: numpy's Q takes the null directions' rounding eigenvalues in at
  sqrt(eps), but Q Q and A Q Q A^T only at eps; rho within 8.2e-16 of the loop's there,
  ``tests/test_arm_compiled_probe_payload.py``). Where e = 0 (a payload bound alone) no body
  is packed and the model error's part is skipped, as ProbeLeak skips it.
- :func:`pay_rows`, :func:`pay_prep`, :func:`pay_bound` (with a payload bound):
  ``leak_bound_payload``. G = [Jp; w^T Jr] (``payload_rows``: the kernel calls ``mj_jac`` at
  the end-effector point by address, w from the data's ``xipos``), its rows kept where
  W_bar > 0. Python forms K = (W_bar^-1 + (1 - e) G Minv G^T)^-1 (numpy's ``inv``) and
  K^1/2 (``eigh``); the kernel factors K^-1 = R R^T (Cholesky, r <= 4 rows) and uses R^-T
  in K^1/2's place: R^-T (R^-T)^T = K = K^1/2 K^1/2, so R^-T = K^1/2 U with U orthogonal and
  every norm the bound takes is the same: |c| = |R^-1 G w|, B c = T^-1 F K G w (F = M_qd
  P_dofs, P = Minv G^T, K G w = R^-T R^-1 G w), |B|_2 = |T^-1 F R^-T|_2 (one-sided Jacobi of
  that (ndof, r) matrix), |Q G^T K^1/2|_2^2 = lambda_max(R^-1 S R^-T) (S = G P; Jacobi of the
  (r, r) matrix) and the read-out's |K^1/2 G Minv v_b| = |R^-1 G y_b| in the bodies' loop.
  Where K^-1 has no Cholesky factor (not seen: W_bar^-1 > 0 and S >= 0 to rounding)
  :func:`allowance` returns False and the sample is the Python loop's.
- :func:`save` / :func:`push`: the command before the probe, then ``ProbeLeak.push``'s
  B^T D (u - u_law) into the sample's new torque.

``lk`` (:func:`pack`, :func:`offsets`): [e [-], dt [s], depth (samples of history), the
bodies nb, cnt (the f's appended, the initial zeros counted: the newest at slot
(cnt - 1) % depth), the filter's velocity measured (1 / 0), its gain K (3, 2) row-major (the
second column 0 where one)], then the bodies' ids, masses [kg] and principal inertias (3 each)
[kg m^2] of the controller's model, the filter's error in p, v and its d^ f, the torque [N m]
(nv each), their new values (4 nv), the history of f (depth, nv), the bodies' Jp, Jr (3, nv
each) and R I R^T (3, 3), the command before the probe (k), and scratch: H, the Jacobi's
matrix, G and A (ndof, ndof each), w, v, y (nv each), rho (2); then the payload's (header:
its rows r (0: no bound), body, W_bar (4) [kg]): mj_jac's Jp, Jr (3, nv each), G (r, nv),
P (nv, r), R, S, X (r, r each), F, F R^-T and the Jacobi's T^-1 F R^-T (ndof, r each), c,
K G w and a body's R^-1 G y_b (r each), |K^1/2 G Q|_2.

This module imports no numba; :data:`COMPILED` names the functions the kernel module jits.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import mujoco
import numpy as np

from clfadapt.sim.compiled_abi import source_digest
from clfadapt.sim.jacobi_compiled import jacobi

__all__ = ["COMPILED", "LK_N", "absorb", "allowance", "bodies", "body_frame", "commit",
           "fill_bodies", "fill_payload", "fwd_solve", "offsets", "pack", "pay_bound",
           "pay_norm", "pay_prep", "pay_rows", "push", "save", "step", "sync"]

SOURCE_SHA256 = source_digest(__file__)  # the code this process imported (the kernel cache key)

COMPILED = ("offsets", "step", "body_frame", "allowance", "save",
            "push", "commit", "pay_rows", "pay_prep", "pay_norm", "pay_bound", "fwd_solve")

LK_EPS, LK_DT, LK_DEPTH, LK_NB, LK_CNT, LK_VEL, LK_K = 0, 1, 2, 3, 4, 5, 6
LK_PR, LK_PB, LK_W = 12, 13, 14  # the payload: its rows r (0: none), body, W_bar (4)
LK_N = 18  # the header's floats (K: 6 of them, W_bar 4)


def offsets(nv: int, ndof: int, nb: int, depth: int, k: int) -> tuple[int, ...]:
    """Where the bodies' ids, masses, inertias, ep, ev, f, tau, their new values, the
    history, Jp, Jr, R I R^T, the command before the probe, H, the Jacobi's matrix, G, A,
    w, v, y and rho sit in ``lk``; the last entry is the size."""
    o_id = LK_N
    o_ms = o_id + nb
    o_in = o_ms + nb
    o_ep = o_in + 3 * nb
    o_ev = o_ep + nv
    o_f = o_ev + nv
    o_t = o_f + nv
    o_nep = o_t + nv
    o_nev = o_nep + nv
    o_nf = o_nev + nv
    o_nt = o_nf + nv
    o_h = o_nt + nv
    o_jp = o_h + depth * nv
    o_jr = o_jp + 3 * nb * nv
    o_ri = o_jr + 3 * nb * nv
    o_u0 = o_ri + 9 * nb
    o_hm = o_u0 + k
    o_a = o_hm + ndof * ndof
    o_g = o_a + ndof * ndof
    o_at = o_g + ndof * ndof
    o_w = o_at + ndof * ndof
    o_v = o_w + nv
    o_y = o_v + nv
    o_rho = o_y + nv
    o_pjp = o_rho + 2  # the payload's: mj_jac's Jp, Jr at the point (3, nv each)
    o_pjr = o_pjp + 3 * nv
    o_gk = o_pjr + 3 * nv  # G's kept rows (r, nv)
    o_pp = o_gk + 4 * nv  # P = Minv G^T (nv, r)
    o_pr = o_pp + 4 * nv  # R, K^-1 = R R^T (r, r) lower
    o_ps = o_pr + 16  # S = G Minv G^T (r, r)
    o_px = o_ps + 16  # X = R^-1 S R^-T (r, r), Jacobi's matrix
    o_pf = o_px + 16  # F = M_qd P_dofs (ndof, r)
    o_pfs = o_pf + 4 * ndof  # F R^-T (ndof, r)
    o_pe = o_pfs + 4 * ndof  # T^-1 F R^-T (ndof, r), Jacobi's matrix
    o_pz = o_pe + 4 * ndof  # c = R^-1 G w (r), K G w (r), R^-1 G y_b (r)
    o_pq = o_pz + 12  # |K^1/2 G Q|_2
    return (o_id, o_ms, o_in, o_ep, o_ev, o_f, o_t, o_nep, o_nev, o_nf, o_nt, o_h, o_jp, o_jr,
            o_ri, o_u0, o_hm, o_a, o_g, o_at, o_w, o_v, o_y, o_rho, o_pjp, o_pjr, o_gk, o_pp,
            o_pr, o_ps, o_px, o_pf, o_pfs, o_pe, o_pz, o_pq, o_pq + 1)


def step(lk: Any, nv: int, ndof: int, k: int) -> None:
    """ProbeLeak.step into the new slots: ev = ev + dt (tau - f), ep = ep + dt ev, then the
    gain's correction (the same arithmetic, in its order)."""
    o = offsets(nv, ndof, int(lk[LK_NB]), int(lk[LK_DEPTH]), k)
    o_ep, o_ev, o_f, o_t, o_nep, o_nev, o_nf = o[3], o[4], o[5], o[6], o[7], o[8], o[9]
    dt = lk[LK_DT]
    K00, K01, K10, K11, K20, K21 = (lk[LK_K], lk[LK_K + 1], lk[LK_K + 2], lk[LK_K + 3],
                                    lk[LK_K + 4], lk[LK_K + 5])
    vel = lk[LK_VEL] != 0.0
    for q in range(nv):
        ev = lk[o_ev + q] + dt * (lk[o_t + q] - lk[o_f + q])
        ep = lk[o_ep + q] + dt * ev
        if vel:
            lk[o_nep + q] = ep - (K00 * ep + K01 * ev)
            lk[o_nev + q] = ev - (K10 * ep + K11 * ev)
            lk[o_nf + q] = lk[o_f + q] + K20 * ep + K21 * ev
        else:
            lk[o_nep + q] = ep - K00 * ep
            lk[o_nev + q] = ev - K10 * ep
            lk[o_nf + q] = lk[o_f + q] + K20 * ep


def body_frame(lk: Any, ximat: Any, nv: int, ndof: int, k: int) -> None:
    """Each body's R I R^T (3, 3) from the controller's data's ``ximat`` (nbody, 9) and the
    model's principal inertia (body_inertias' (R * I) @ R.T, in its order)."""
    nb = int(lk[LK_NB])
    o = offsets(nv, ndof, nb, int(lk[LK_DEPTH]), k)
    o_id, o_in, o_ri = o[0], o[2], o[14]
    for b in range(nb):
        r0 = 9 * int(lk[o_id + b])
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for c in range(3):
                    acc += ximat[r0 + 3 * i + c] * lk[o_in + 3 * b + c] * ximat[r0 + 3 * j + c]
                lk[o_ri + 9 * b + 3 * i + j] = acc


def allowance(lk: Any, Minv: Any, Mq: Any, dofs: Any, thr: Any, o_thr: int, nv: int,
              ndof: int, k: int, nlags: int, lag0: int, lag1: int) -> bool:
    """ProbeLeak.allowance into lk's rho (one per lag, in that lag's thresholds): ``Minv``,
    ``Mq`` (nv, nv) the model's, ``dofs`` (ndof,) the mechanism's, ``thr[o_thr + li ndof +
    j]`` lag li's thresholds; the bodies' Jp, Jr and R I R^T in ``lk`` (:func:`body_frame`,
    where e > 0), the payload's rows (:func:`pay_rows`, where it has a bound), the new f of
    :func:`step`. Q = Minv^1/2 is not formed: |Q v_b|^2 = v_b^T Minv v_b and
    |A Q|_2^2 = lambda_max(A Minv A^T) (module docstring). False (rho not written) where the
    payload's K^-1 has no Cholesky factor: the sample is the Python loop's."""
    nb, depth = int(lk[LK_NB]), int(lk[LK_DEPTH])
    o = offsets(nv, ndof, nb, depth, k)
    o_ms, o_nf, o_h, o_jp, o_jr, o_ri = o[1], o[9], o[11], o[12], o[13], o[14]
    o_hm, o_a, o_g, o_at, o_w, o_v, o_y, o_rho = (o[16], o[17], o[18], o[19], o[20], o[21],
                                                  o[22], o[23])
    o_gk, o_pr, o_pz, o_pq = o[26], o[28], o[34], o[35]
    e = lk[LK_EPS]
    r = int(lk[LK_PR])
    cnt = int(lk[LK_CNT])
    hdone = False
    pdone = False
    for li in range(nlags):
        lag = lag0 if li == 0 else lag1
        slot = ((cnt - lag) % depth) * nv  # hist[-1 - lag], the new f being hist[-1]
        mx = 0.0
        for a in range(nv):  # w = Minv Delta f
            acc = 0.0
            for b in range(nv):
                acc += Minv[a * nv + b] * (lk[o_nf + b] - lk[o_h + slot + b])
            lk[o_w + a] = acc
            if abs(acc) > mx or acc != acc:
                mx = abs(acc)
        if not mx > 0.0:  # (NaN too: leak_bound_bodies' max)
            lk[o_rho + li] = 0.0
            continue
        if r > 0 and not pdone:  # the payload's K, P, F once a sample (pay_prep)
            if not pay_prep(lk, Minv, Mq, dofs, nv, ndof, k):
                return False
            pdone = True
        t0 = o_thr + li * ndof
        rho = 0.0
        aq = 0.0
        dcs = 0.0  # the payload's sum_b (|K^1/2 G Minv v_b| + e |K^1/2 G Q|_2 |Q v_b|)
        if e > 0.0:
            if not hdone:  # H = M_qd Minv_dd M_qd^T (ndof, ndof), A Minv A^T's middle, once
                for j in range(ndof):  # M_qd Minv_dd into the Jacobi's matrix meanwhile
                    for c in range(ndof):
                        acc = 0.0
                        for l2 in range(ndof):
                            acc += Mq[dofs[j] * nv + dofs[l2]] * Minv[dofs[l2] * nv + dofs[c]]
                        lk[o_a + j * ndof + c] = acc
                for j in range(ndof):
                    for c in range(ndof):
                        acc = 0.0
                        for l2 in range(ndof):
                            acc += lk[o_a + j * ndof + l2] * Mq[dofs[c] * nv + dofs[l2]]
                        lk[o_hm + j * ndof + c] = acc
                hdone = True
            for j in range(ndof):  # A = T^-1 M_qd (ndof, ndof) and G = A Minv A^T = T^-1 H T^-1
                for c in range(ndof):
                    lk[o_at + j * ndof + c] = Mq[dofs[j] * nv + dofs[c]] / thr[t0 + j]
                    lk[o_g + j * ndof + c] = (0.5 * (lk[o_hm + j * ndof + c]
                                                     + lk[o_hm + c * ndof + j])
                                              / (thr[t0 + j] * thr[t0 + c]))
            for a in range(ndof * ndof):
                lk[o_a + a] = lk[o_g + a]
            jacobi(lk, o_a, ndof, ndof, lk, o_g, False)  # (no V: o_g unused)
            s2 = 0.0
            for c in range(ndof):  # lambda_max(G): G's largest column (G >= 0: |lambda| = sigma)
                acc = 0.0
                for rr in range(ndof):
                    acc += lk[o_a + rr * ndof + c] * lk[o_a + rr * ndof + c]
                if acc > s2:
                    s2 = acc
            aq = math.sqrt(math.sqrt(s2))  # |A Q|_2 = sqrt(lambda_max(G))
            total = 0.0
            for b in range(nb):
                pj = o_jp + 3 * b * nv
                rj = o_jr + 3 * b * nv
                t1, t2, t3 = 0.0, 0.0, 0.0  # Jp w
                r1, r2, r3 = 0.0, 0.0, 0.0  # Jr w
                for q in range(nv):
                    wq = lk[o_w + q]
                    t1 += lk[pj + q] * wq
                    t2 += lk[pj + nv + q] * wq
                    t3 += lk[pj + 2 * nv + q] * wq
                    r1 += lk[rj + q] * wq
                    r2 += lk[rj + nv + q] * wq
                    r3 += lk[rj + 2 * nv + q] * wq
                ri = o_ri + 9 * b
                s1 = lk[ri] * r1 + lk[ri + 1] * r2 + lk[ri + 2] * r3
                s2b = lk[ri + 3] * r1 + lk[ri + 4] * r2 + lk[ri + 5] * r3
                s3 = lk[ri + 6] * r1 + lk[ri + 7] * r2 + lk[ri + 8] * r3
                mb = lk[o_ms + b]
                for q in range(nv):  # v = M_b w
                    lk[o_v + q] = (mb * (lk[pj + q] * t1 + lk[pj + nv + q] * t2
                                         + lk[pj + 2 * nv + q] * t3)
                                   + (lk[rj + q] * s1 + lk[rj + nv + q] * s2b
                                      + lk[rj + 2 * nv + q] * s3))
                nq = 0.0
                for q in range(nv):  # y = Minv v and |Q v|^2 = v^T Minv v
                    acc = 0.0
                    for q2 in range(nv):
                        acc += Minv[q * nv + q2] * lk[o_v + q2]
                    lk[o_y + q] = acc
                    nq += lk[o_v + q] * acc
                na = 0.0
                for j in range(ndof):  # |A Minv v|
                    acc = 0.0
                    for l2 in range(ndof):
                        acc += lk[o_at + j * ndof + l2] * lk[o_y + dofs[l2]]
                    na += acc * acc
                qv = math.sqrt(max(nq, 0.0))
                total += math.sqrt(na) + e * aq * qv
                if r > 0:  # the payload's read-out K^1/2 G of the same v_b
                    dcs += (pay_norm(lk, o_y, o_gk, o_pr, o_pz + 8, nv, r)
                            + e * lk[o_pq] * qv)
            rho = e / (1.0 - e) * total
        if r > 0:
            rho += pay_bound(lk, thr, t0, aq, dcs, nv, ndof, k)
        lk[o_rho + li] = rho
    return True


def fwd_solve(lk: Any, o_r: int, r: int, o_x: int, stride: int) -> None:
    """x <- R^-1 x in place, R (r, r) lower at ``lk[o_r:]``, x's entries ``stride`` apart."""
    for c in range(r):
        acc = lk[o_x + c * stride]
        for l2 in range(c):
            acc -= lk[o_r + c * r + l2] * lk[o_x + l2 * stride]
        lk[o_x + c * stride] = acc / lk[o_r + c * r + c]


def pay_rows(lk: Any, xipos: Any, p3: Any, nv: int, ndof: int, k: int) -> None:
    """The payload's kept rows of G = [Jp; w^T Jr] (payload_rows: w = p - the body's centre
    of mass, ``xipos`` (nbody, 3) the controller's data's, ``p3`` (3,) the point) from the
    Jp, Jr that mj_jac wrote into ``lk``."""
    o = offsets(nv, ndof, int(lk[LK_NB]), int(lk[LK_DEPTH]), k)
    o_pjp, o_pjr, o_gk = o[24], o[25], o[26]
    b3 = 3 * int(lk[LK_PB])
    row = 0
    for i in range(4):
        if not lk[LK_W + i] > 0.0:
            continue
        if i < 3:
            for q in range(nv):
                lk[o_gk + row * nv + q] = lk[o_pjp + i * nv + q]
        else:
            w0, w1, w2 = p3[0] - xipos[b3], p3[1] - xipos[b3 + 1], p3[2] - xipos[b3 + 2]
            for q in range(nv):
                lk[o_gk + row * nv + q] = (w0 * lk[o_pjr + q] + w1 * lk[o_pjr + nv + q]
                                           + w2 * lk[o_pjr + 2 * nv + q])
        row += 1


def pay_prep(lk: Any, Minv: Any, Mq: Any, dofs: Any, nv: int, ndof: int, k: int) -> bool:
    """The payload's per-sample factors (payload_middle_bound without an inverse or a
    square root): P = Minv G^T, S = G P, K^-1 = W_bar^-1 + (1 - e) S = R R^T (Cholesky,
    lower), F = M_qd P_dofs and F R^-T; where e > 0 |K^1/2 G Q|_2 = sqrt(lambda_max(R^-1 S
    R^-T)) (Jacobi; K^1/2 = R^-T U with U orthogonal, so every norm the bound takes is the
    same with R^-T for K^1/2). False where K^-1 has no Cholesky factor."""
    o = offsets(nv, ndof, int(lk[LK_NB]), int(lk[LK_DEPTH]), k)
    o_gk, o_pp, o_pr, o_ps, o_px, o_pf, o_pfs, o_pq = (o[26], o[27], o[28], o[29], o[30],
                                                       o[31], o[32], o[35])
    r = int(lk[LK_PR])
    e = lk[LK_EPS]
    for q in range(nv):  # P = Minv G^T (nv, r)
        for c in range(r):
            acc = 0.0
            for s in range(nv):
                acc += Minv[q * nv + s] * lk[o_gk + c * nv + s]
            lk[o_pp + q * r + c] = acc
    for i in range(r):  # S = G P (r, r)
        for j in range(r):
            acc = 0.0
            for q in range(nv):
                acc += lk[o_gk + i * nv + q] * lk[o_pp + q * r + j]
            lk[o_ps + i * r + j] = acc
    wi = 0
    for i in range(r):  # K^-1 = diag(1 / W_bar) + (1 - e) sym(S) = R R^T
        while not lk[LK_W + wi] > 0.0:
            wi += 1
        for j in range(i + 1):
            acc = (1.0 - e) * (0.5 * (lk[o_ps + i * r + j] + lk[o_ps + j * r + i]))
            if j == i:
                acc += 1.0 / lk[LK_W + wi]
            for l2 in range(j):
                acc -= lk[o_pr + i * r + l2] * lk[o_pr + j * r + l2]
            if j == i:
                if not acc > 0.0:
                    return False
                lk[o_pr + i * r + i] = math.sqrt(acc)
            else:
                lk[o_pr + i * r + j] = acc / lk[o_pr + j * r + j]
        for j in range(i + 1, r):
            lk[o_pr + i * r + j] = 0.0
        wi += 1
    for j in range(ndof):  # F = M_qd P_dofs (ndof, r), F R^-T row by row
        for c in range(r):
            acc = 0.0
            for l2 in range(ndof):
                acc += Mq[dofs[j] * nv + dofs[l2]] * lk[o_pp + dofs[l2] * r + c]
            lk[o_pf + j * r + c] = acc
            lk[o_pfs + j * r + c] = acc
        fwd_solve(lk, o_pr, r, o_pfs + j * r, 1)
    lk[o_pq] = 0.0
    if e > 0.0:  # X = R^-1 S R^-T: Y = R^-1 S by columns, then X = R^-1 Y^T by columns
        for j in range(r):
            for i in range(r):
                lk[o_px + i * r + j] = lk[o_ps + i * r + j]
            fwd_solve(lk, o_pr, r, o_px + j, r)  # column j of Y
        for i in range(r):  # Y^T in place: X's columns to solve are Y's rows
            for j in range(i + 1, r):
                t = lk[o_px + i * r + j]
                lk[o_px + i * r + j] = lk[o_px + j * r + i]
                lk[o_px + j * r + i] = t
        for j in range(r):
            fwd_solve(lk, o_pr, r, o_px + j, r)
        for i in range(r):  # sym(X)
            for j in range(i + 1, r):
                t = 0.5 * (lk[o_px + i * r + j] + lk[o_px + j * r + i])
                lk[o_px + i * r + j] = t
                lk[o_px + j * r + i] = t
        jacobi(lk, o_px, r, r, lk, o_px, False)
        s2 = 0.0
        for c in range(r):  # lambda_max(X): its largest column (X >= 0)
            acc = 0.0
            for i in range(r):
                acc += lk[o_px + i * r + c] * lk[o_px + i * r + c]
            if acc > s2:
                s2 = acc
        lk[o_pq] = math.sqrt(math.sqrt(s2))
    return True


def pay_norm(lk: Any, o_x: int, o_gk: int, o_pr: int, o_t: int, nv: int, r: int) -> float:
    """|R^-1 G x| (= |K^1/2 G x|) for x (nv,) at ``lk[o_x:]``, R^-1 G x left at ``lk[o_t:]``."""
    for c in range(r):
        acc = 0.0
        for q in range(nv):
            acc += lk[o_gk + c * nv + q] * lk[o_x + q]
        lk[o_t + c] = acc
    fwd_solve(lk, o_pr, r, o_t, 1)
    s = 0.0
    for c in range(r):
        s += lk[o_t + c] * lk[o_t + c]
    return math.sqrt(s)


def pay_bound(lk: Any, thr: Any, t0: int, aq: float, dcs: float, nv: int, ndof: int,
              k: int) -> float:
    """leak_bound_payload at this lag (w = Minv Delta f in ``lk``, ``thr[t0:]`` its
    thresholds, ``aq`` = |A Q|_2 and ``dcs`` the read-out's body sum where e > 0):
    (|B c| + |B|_2 |c|) / 2 with B = T^-1 F K^1/2, c = K^1/2 G w, each widened by the model
    error (dB = e |A Q|_2 |K^1/2 G Q|_2, dc = e / (1 - e) dcs); |B|_2 by one-sided Jacobi on
    T^-1 F R^-T (ndof, r)."""
    o = offsets(nv, ndof, int(lk[LK_NB]), int(lk[LK_DEPTH]), k)
    o_w, o_gk, o_pr, o_pf, o_pfs, o_pe, o_pz, o_pq = (o[20], o[26], o[28], o[31], o[32],
                                                      o[33], o[34], o[35])
    r = int(lk[LK_PR])
    e = lk[LK_EPS]
    nc = pay_norm(lk, o_w, o_gk, o_pr, o_pz, nv, r)  # c = R^-1 G w (R^-T c = K G w)
    for c in range(r - 1, -1, -1):  # K G w = R^-T c: back substitution with R^T
        acc = lk[o_pz + c]
        for l2 in range(c + 1, r):
            acc -= lk[o_pr + l2 * r + c] * lk[o_pz + 4 + l2]
        lk[o_pz + 4 + c] = acc / lk[o_pr + c * r + c]
    nbc = 0.0
    for j in range(ndof):  # B c = T^-1 F K G w
        acc = 0.0
        for c in range(r):
            acc += lk[o_pf + j * r + c] * lk[o_pz + 4 + c]
        acc = acc / thr[t0 + j]
        nbc += acc * acc
        for c in range(r):
            lk[o_pe + j * r + c] = lk[o_pfs + j * r + c] / thr[t0 + j]
    nbc = math.sqrt(nbc)
    jacobi(lk, o_pe, ndof, r, lk, o_pe, False)
    s2 = 0.0
    for c in range(r):  # |B|_2: the largest column after Jacobi
        acc = 0.0
        for j in range(ndof):
            acc += lk[o_pe + j * r + c] * lk[o_pe + j * r + c]
        if acc > s2:
            s2 = acc
    nb2 = math.sqrt(s2)
    db = 0.0
    dc = 0.0
    if e > 0.0:
        db = e * aq * lk[o_pq]
        dc = e / (1.0 - e) * dcs
    own = nbc + db * (nc + dc) + nb2 * dc  # >= |B c| (X = I)
    return 0.5 * (own + (nb2 + db) * (nc + dc))


def save(lk: Any, u: Any, nv: int, ndof: int, k: int) -> None:
    """The command (k,) before the probe (ProbeLeak's u_law)."""
    o_u0 = offsets(nv, ndof, int(lk[LK_NB]), int(lk[LK_DEPTH]), k)[15]
    for a in range(k):
        lk[o_u0 + a] = u[a]


def push(lk: Any, u: Any, B: Any, hl: Any, e0: int, nv: int, ndof: int, k: int) -> None:
    """ProbeLeak.push into the new torque: B^T (D (u - u_law)) (nv,), ``B`` (k, nv) the
    normalised moment arms, D the law's d at ``hl[e0:]``, ``u`` (k,) the probed command."""
    o = offsets(nv, ndof, int(lk[LK_NB]), int(lk[LK_DEPTH]), k)
    o_nt, o_u0 = o[10], o[15]
    for q in range(nv):
        acc = 0.0
        for a in range(k):
            acc += B[a * nv + q] * (hl[e0 + a] * (u[a] - lk[o_u0 + a]))
        lk[o_nt + q] = acc


def commit(lk: Any, nv: int, ndof: int, k: int) -> None:
    """The sample is the kernel's: the new ep, ev, f, tau in place, f into the history."""
    depth = int(lk[LK_DEPTH])
    o = offsets(nv, ndof, int(lk[LK_NB]), depth, k)
    o_ep, o_h = o[3], o[11]
    cnt = int(lk[LK_CNT])
    slot = (cnt % depth) * nv
    for q in range(nv):
        for s in range(4):  # ep, ev, f, tau <- their new values
            lk[o_ep + s * nv + q] = lk[o_ep + (4 + s) * nv + q]
        lk[o_h + slot + q] = lk[o_ep + 6 * nv + q]
    lk[LK_CNT] = float(cnt + 1)


# -- Python's side -----------------------------------------------------------------------------
def bodies(model: mujoco.MjModel) -> np.ndarray:
    """The bodies ``body_inertias`` sums (ids, those with a mass or an inertia)."""
    return np.array([b for b in range(1, model.nbody)
                     if model.body_mass[b] > 0.0 or np.any(model.body_inertia[b] > 0.0)],
                    dtype=int)


def pack(leak: Any, model: mujoco.MjModel, ndof: int, k: int, body: int = -1) -> np.ndarray:
    """The loop's :class:`~clfadapt.taskspace.preload_nd.ProbeLeak` ``leak`` for the kernel,
    with the controller's ``model``'s bodies (where its e > 0: ProbeLeak takes them there
    only), ``ndof`` the mechanism's dofs, ``k`` motors; with a payload bound its W_bar and
    ``body``, the end effector's (the payload's rows, :func:`pay_rows`)."""
    ids = bodies(model) if leak.eps > 0.0 else np.zeros(0, dtype=int)
    nv, depth = leak.f.size, len(leak._hist)
    o = offsets(nv, ndof, ids.size, depth, k)
    lk = np.zeros(o[-1])
    lk[LK_EPS], lk[LK_DT], lk[LK_DEPTH], lk[LK_NB] = leak.eps, leak.dt, depth, ids.size
    K = np.zeros((3, 2))
    K[:, :leak.K.shape[1]] = leak.K
    lk[LK_VEL] = leak.K.shape[1] == 2
    lk[LK_K:LK_K + 6] = K.ravel()
    if leak.payload_bound > 0.0:
        if body < 0:
            raise ValueError("a payload bound needs the end effector's body")
        lk[LK_W:LK_W + 4] = np.where(leak.wts > 0.0, leak.wts, 0.0)
        lk[LK_PR], lk[LK_PB] = int(np.count_nonzero(leak.wts > 0.0)), body
    lk[o[0]:o[0] + ids.size] = ids
    lk[o[1]:o[1] + ids.size] = model.body_mass[ids]
    lk[o[2]:o[2] + 3 * ids.size] = model.body_inertia[ids].ravel()
    sync(leak, lk, ndof, k)
    return lk


def sync(leak: Any, lk: np.ndarray, ndof: int, k: int) -> None:
    """The state ``leak`` holds (after a sample Python stepped) into ``lk``: its history in
    slots 0.. in order."""
    nv, depth = leak.f.size, int(lk[LK_DEPTH])
    o = offsets(nv, ndof, int(lk[LK_NB]), depth, k)
    for at, v in zip(o[3:7], (leak._ep, leak._ev, leak.f, leak._tau), strict=True):
        lk[at:at + nv] = v
    for c, f in enumerate(leak._hist):
        lk[o[11] + c * nv:o[11] + (c + 1) * nv] = f
    lk[LK_CNT] = float(depth)


def absorb(leak: Any, lk: np.ndarray, ndof: int, k: int) -> None:
    """The kernel's committed state into ``leak`` (before a sample Python steps, and at the
    run's end)."""
    nv, depth = leak.f.size, int(lk[LK_DEPTH])
    o = offsets(nv, ndof, int(lk[LK_NB]), depth, k)
    leak._ep, leak._ev, leak.f, leak._tau = (lk[at:at + nv].copy() for at in o[3:7])
    cnt = int(lk[LK_CNT])
    leak._hist = deque((lk[o[11] + (c % depth) * nv:o[11] + (c % depth + 1) * nv].copy()
                        for c in range(cnt - depth, cnt)), maxlen=depth)


def fill_bodies(lk: np.ndarray, model: mujoco.MjModel, data: mujoco.MjData, ndof: int,
                k: int) -> None:
    """What the kernel does before :func:`allowance` (its ``mj_jacBodyCom`` calls by address,
    here through the bindings) and :func:`body_frame`, at ``data``'s state."""
    nv = model.nv
    o = offsets(nv, ndof, int(lk[LK_NB]), int(lk[LK_DEPTH]), k)
    jp, jr = np.zeros((3, nv)), np.zeros((3, nv))
    for b, bid in enumerate(lk[o[0]:o[0] + int(lk[LK_NB])].astype(int)):
        mujoco.mj_jacBodyCom(model, data, jp, jr, int(bid))
        lk[o[12] + 3 * b * nv:o[12] + 3 * (b + 1) * nv] = jp.ravel()
        lk[o[13] + 3 * b * nv:o[13] + 3 * (b + 1) * nv] = jr.ravel()
    body_frame(lk, data.ximat.ravel(), nv, ndof, k)


def fill_payload(lk: np.ndarray, model: mujoco.MjModel, data: mujoco.MjData,
                 point: np.ndarray, ndof: int, k: int) -> None:
    """What the kernel does before :func:`allowance` with a payload bound: ``mj_jac`` at the
    end-effector ``point`` (3,) on the payload's body into ``lk`` (by address there, through
    the bindings here), then :func:`pay_rows`."""
    nv = model.nv
    o = offsets(nv, ndof, int(lk[LK_NB]), int(lk[LK_DEPTH]), k)
    jp, jr = np.zeros((3, nv)), np.zeros((3, nv))
    pt = np.asarray(point, dtype=float)
    mujoco.mj_jac(model, data, jp, jr, pt, int(lk[LK_PB]))
    lk[o[24]:o[24] + 3 * nv] = jp.ravel()
    lk[o[25]:o[25] + 3 * nv] = jr.ravel()
    pay_rows(lk, data.xipos.ravel(), pt, nv, ndof, k)
