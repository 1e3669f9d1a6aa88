"""One-sided Jacobi rotations in the form the compiled kernels jit (numba, no LAPACK, no
allocation; issue 25): the arm kernel's SVDs (a closed chain's null space, the posture's
pseudo-inverse near its cut-off) and the probe's leak allowance (lambda_max of
A Minv A^T, :mod:`clfadapt.taskspace.probe_leak_compiled`) share this one routine.

Matrices are row-major at an offset into a flat buffer (a numpy array here, so the function
runs as it is in Python too; a pointer in the kernel).

:func:`jacobi`: A (rows, cols) <- A V with orthogonal columns (their norms the singular
values), cyclic sweeps over the column pairs until every pair's |a_p . a_q| <= 1e-15
|a_p| |a_q|; V (cols, cols) accumulates the rotations from the identity. Columns that pass
that test have the Gram matrix D^1/2 (I + E) D^1/2, D their squared norms, |E|_2 <=
(cols - 1) 1e-15, so the squared singular values lie within a relative (cols - 1) 1e-15 of
D (Ostrowski), besides the rotations' rounding.

This module imports no numba; :data:`COMPILED` names the functions the kernels jit.
"""

from __future__ import annotations

import math
from typing import Any

from clfadapt.sim.compiled_abi import source_digest

__all__ = ["COMPILED", "SWEEPS", "TOL2", "jacobi"]

COMPILED = ("jacobi",)
SOURCE_SHA256 = source_digest(__file__)  # the code this process imported (the kernel cache key)

TOL2 = 1e-30  # the stop: a pair's ga^2 <= TOL2 al be, |a_p . a_q| <= 1e-15 |a_p| |a_q|
SWEEPS = 80  # at most (a 7x7 takes 4 that rotate and one that finds nothing to do)


def jacobi(A: Any, oa: int, rows: int, cols: int, V: Any, ov: int, want_v: bool) -> None:
    """One-sided Jacobi on A[oa:] (rows, cols): its columns made orthogonal, A <- A V (their
    norms the singular values: A_in = U S V^T); with ``want_v`` V[ov:] (cols, cols) <- V."""
    if want_v:
        for i in range(cols):
            for j in range(cols):
                V[ov + i * cols + j] = 1.0 if i == j else 0.0
    for _ in range(SWEEPS):
        rot = False
        for p in range(cols - 1):
            for q in range(p + 1, cols):
                al = 0.0
                be = 0.0
                ga = 0.0
                for r in range(rows):
                    x = A[oa + r * cols + p]
                    y = A[oa + r * cols + q]
                    al += x * x
                    be += y * y
                    ga += x * y
                if ga == 0.0 or ga * ga <= TOL2 * (al * be):  # |ga| <= 1e-15 sqrt(al be)
                    continue
                rot = True
                # t = sgn(zeta) / (|zeta| + sqrt(1 + zeta^2)), zeta = (be - al) / (2 ga),
                # times |2 ga| above and below: one square root and one division fewer
                xz = be - al
                yz = 2.0 * ga
                t = yz / (abs(xz) + math.sqrt(xz * xz + yz * yz))
                if xz < 0.0:
                    t = -t
                cs = 1.0 / math.sqrt(1.0 + t * t)
                sn = cs * t
                for r in range(rows):
                    x = A[oa + r * cols + p]
                    y = A[oa + r * cols + q]
                    A[oa + r * cols + p] = cs * x - sn * y
                    A[oa + r * cols + q] = sn * x + cs * y
                if want_v:
                    for r in range(cols):
                        x = V[ov + r * cols + p]
                        y = V[ov + r * cols + q]
                        V[ov + r * cols + p] = cs * x - sn * y
                        V[ov + r * cols + q] = sn * x + cs * y
        if not rot:
            return
