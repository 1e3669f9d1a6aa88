"""Proposition 2 (quadratic CLF through the Lyapunov equation) and a CLF-condition checker."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from clfadapt.control.clf import QuadraticCLF, check_spd
from clfadapt.errors import NotPositiveDefiniteError, ShapeError, SynthesisError


def lyapunov_solve(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """P with A^T P + P A = -Q (eq. (22)).

    scipy's ``solve_continuous_lyapunov(a, q)`` solves a X + X a^H = q, so it is called with
    a = A^T and q = -Q.
    """
    A = np.asarray(A, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or Q.shape != A.shape:
        raise ShapeError(f"A has shape {A.shape} and Q has shape {Q.shape}; need equal squares")
    P = solve_continuous_lyapunov(A.T, -Q)
    return 0.5 * (P + P.T)


class Prop2Result(NamedTuple):
    """The outcome of Proposition 2's synthesis."""

    P: np.ndarray  # (n-m, n-m), solves A1*^T P + P A1* = -Q
    P_star: np.ndarray  # (n, n) = blockdiag(P, I), eq. (25)
    clf: QuadraticCLF  # V = x^T P* x


def synthesize_prop2(
    A_star: np.ndarray, m: int, Q: np.ndarray, g_tilde: np.ndarray | list[np.ndarray]
) -> Prop2Result:
    """Proposition 2: V = x^T blockdiag(P, I) x for the system of eq. (17)-(19).

    Args:
        A_star: A* = A + E_e N  # (n, n)
        m: number of inputs (size of X2).
        Q: positive definite  # (n-m, n-m)
        g_tilde: g~ at one or more sample states  # (m, m) or a list of them.

    Raises:
        SynthesisError: naming the condition that failed (A1* Hurwitz, det g~ != 0, P > 0).
    """
    A_star = np.asarray(A_star, dtype=float)
    n = A_star.shape[0]
    if A_star.shape != (n, n) or not 0 < m < n:
        raise ShapeError(f"A* has shape {A_star.shape} with m = {m}; need square and 0 < m < n")
    A1 = A_star[: n - m, : n - m]
    eig = np.linalg.eigvals(A1)
    if np.max(eig.real) >= 0.0:
        raise SynthesisError(
            f"A1* is not Hurwitz (largest real part of its eigenvalues {np.max(eig.real):.3g}); "
            "Proposition 2 needs X1' = A1* X1 asymptotically stable"
        )
    samples = [g_tilde] if isinstance(g_tilde, np.ndarray) else list(g_tilde)
    for g in samples:
        g = np.asarray(g, dtype=float)
        if g.shape != (m, m):
            raise ShapeError(f"g~ has shape {g.shape}, expected ({m}, {m})")
        if abs(np.linalg.det(g)) <= 1e-12 * max(1.0, float(np.max(np.abs(g)))) ** m:
            raise SynthesisError("det g~ = 0: Proposition 2 needs det g~(x) != 0")
    try:
        check_spd(Q, "Q")
    except NotPositiveDefiniteError as exc:
        raise SynthesisError(str(exc)) from None
    P = lyapunov_solve(A1, Q)
    try:
        check_spd(P, "P")
    except NotPositiveDefiniteError as exc:
        raise SynthesisError(f"the Lyapunov solution is not > 0: {exc}") from None
    P_star = np.eye(n)
    P_star[: n - m, : n - m] = P
    return Prop2Result(P=P, P_star=P_star, clf=QuadraticCLF(P_star))


class CLFCheck(NamedTuple):
    """Verdict of :func:`check_clf_conditions` on the set {L_g V = 0}."""

    satisfied: bool  # a < 0 at every sample with L_g V ~ 0, x != 0 (condition (8))
    worst_a: float  # the largest a found there (on samples with |x| = radius before projection)
    worst_state: np.ndarray  # (n,) where it was found
    sigma_max: float  # largest sigma with a + sigma V < 0 there: min of -a / V
    sigma_state: np.ndarray  # (n,) where that minimum is attained
    max_lgv: float  # largest |L_g V| / |x| among the kept samples (how close to the set)
    n_samples: int  # samples kept


TermsFn = Callable[[np.ndarray], tuple[float, np.ndarray, float]]


def _project_to_lgv_zero(terms: TermsFn, x: np.ndarray, iters: int = 8) -> np.ndarray:
    """Gauss-Newton on L_g V(x) = 0 from x, with a central-difference Jacobian."""
    n = x.size
    for _ in range(iters):
        lgv = terms(x)[1]
        if np.linalg.norm(lgv) <= 1e-13 * max(1.0, float(np.linalg.norm(x))):
            break
        h = 1e-6 * max(1.0, float(np.linalg.norm(x)))
        Jac = np.empty((lgv.size, n))
        for i in range(n):
            dx = np.zeros(n)
            dx[i] = h
            Jac[:, i] = (terms(x + dx)[1] - terms(x - dx)[1]) / (2 * h)
        x = x - np.linalg.lstsq(Jac, lgv, rcond=None)[0]
    return x


def check_clf_conditions(
    terms: TermsFn,
    n_states: int,
    *,
    n_samples: int = 500,
    radius: float = 1.0,
    seed: int = 0,
    tol: float = 1e-8,
) -> CLFCheck:
    """Sample the set {L_g V = 0} and check condition (8): a < 0 there for x != 0.

    Random states on the sphere |x| = radius are projected onto {L_g V = 0} by Gauss-Newton;
    samples with |L_g V| <= tol |x| after projection are kept.

    Args:
        terms: x -> (a, L_g V, V) for the controller being checked.
        n_states: n.
    """
    rng = np.random.default_rng(seed)
    worst_a, worst_x = -np.inf, np.zeros(n_states)
    sigma, sigma_x = np.inf, np.zeros(n_states)
    max_lgv, kept = 0.0, 0
    for _ in range(n_samples):
        x = rng.normal(size=n_states)
        x *= radius / np.linalg.norm(x)
        x = _project_to_lgv_zero(terms, x)
        nx = float(np.linalg.norm(x))
        if nx <= 1e-9 * radius:
            continue
        a, lgv, V = terms(x)
        rel = float(np.linalg.norm(lgv)) / nx
        if rel > tol:
            continue
        kept += 1
        max_lgv = max(max_lgv, rel)
        if a > worst_a:
            worst_a, worst_x = a, x
        if -a / V < sigma:
            sigma, sigma_x = -a / V, x
    return CLFCheck(
        satisfied=bool(kept > 0 and worst_a < 0.0),
        worst_a=float(worst_a),
        worst_state=worst_x,
        sigma_max=float(sigma),
        sigma_state=sigma_x,
        max_lgv=max_lgv,
        n_samples=kept,
    )
