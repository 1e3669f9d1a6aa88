"""The one-sided Jacobi the compiled kernels share (``clfadapt/sim/jacobi_compiled.py``: the
arm kernel's SVDs and the probe's leak allowance), run as plain Python on numpy arrays
against numpy's SVD: the column norms are the singular values, V is orthogonal and
A_in = A_out V^T, at an offset into a larger buffer, for tall, square, wide and rank-deficient
matrices; without ``want_v`` V's buffer is left alone."""

from __future__ import annotations

import numpy as np
import pytest

from clfadapt.sim.jacobi_compiled import jacobi


def _cases() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    out = [rng.normal(size=(r, c)) for r, c in ((7, 7), (9, 4), (3, 7), (1, 5), (6, 2))]
    low = rng.normal(size=(6, 2)) @ rng.normal(size=(2, 5))  # rank 2 of 5 columns
    out.append(low)
    out.append(np.diag([3.0, 2.0, 1.0]))  # already orthogonal: nothing rotates
    return out


@pytest.mark.parametrize("A", _cases(), ids=lambda a: f"{a.shape[0]}x{a.shape[1]}")
def test_the_columns_are_the_singular_values(A: np.ndarray) -> None:
    rows, cols = A.shape
    oa, ov = 5, 3
    buf = np.full(oa + rows * cols + 4, 9.0)
    buf[oa:oa + rows * cols] = A.ravel()
    vb = np.full(ov + cols * cols + 2, 9.0)
    jacobi(buf, oa, rows, cols, vb, ov, True)
    assert np.all(buf[:oa] == 9.0) and np.all(buf[oa + rows * cols:] == 9.0)
    assert np.all(vb[:ov] == 9.0) and np.all(vb[ov + cols * cols:] == 9.0)
    Au = buf[oa:oa + rows * cols].reshape(rows, cols)
    V = vb[ov:ov + cols * cols].reshape(cols, cols)
    s = np.sort(np.linalg.norm(Au, axis=0))[::-1]
    ref = np.zeros(cols)
    sv = np.linalg.svd(A, compute_uv=False)
    ref[:sv.size] = sv
    scale = float(ref[0])
    assert np.max(np.abs(s - ref)) <= 1e-14 * scale, (s, ref)
    assert np.max(np.abs(V.T @ V - np.eye(cols))) <= 1e-14
    assert np.max(np.abs(Au @ V.T - A)) <= 1e-14 * scale
    G = Au.T @ Au  # the columns orthogonal: G diagonal to the stop's 1e-15 (and rounding)
    off = G - np.diag(np.diag(G))
    assert np.max(np.abs(off)) <= 1e-14 * scale * scale


def test_without_v_its_buffer_is_untouched_and_the_values_the_same() -> None:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(7, 7))
    a1, a2 = A.ravel().copy(), A.ravel().copy()
    v1, v2 = np.zeros(49), np.full(49, 5.0)
    jacobi(a1, 0, 7, 7, v1, 0, True)
    jacobi(a2, 0, 7, 7, v2, 0, False)
    assert np.array_equal(a1, a2)  # V's rotations do not feed back into A's
    assert np.all(v2 == 5.0)
