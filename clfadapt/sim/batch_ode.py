"""Many closed loops on the exact ODE plant at once: the RK4 of :mod:`clfadapt.sim.ode_loop`
and the law of :meth:`TaskSpaceController.law_floats`, on numpy arrays of N cases.

State layout: z is (8, N), rows x1x, x1y, x2x, x2y, h11, h12, h21, h22 (X and Chat, row-major);
every case has its own C (2, 2), delta profile, x0 (4,), law, robust term, Gamma, torque bound
and NaN-fault time. Cases whose structure differs (law, robust term, kind of delta, kind of
bound, dt, number of steps) run in separate groups; inside a group every operation is
elementwise over the cases.

Agreement with the single-run loop: each formula is written as the same sequence of
elementwise float operations as ``law_floats``, ``PaperODEPlant.rhs`` and ``_ode_floats``, in
the same order and with no reductions, and ``math.hypot`` is ``math.hypot`` itself for a few
cases and :func:`clfadapt.sim.float_exact.hypot` (the same bits) for many (``np.sin`` is the
C library's ``sin``, as ``math.sin``). So every sample of every case (state, Chat, tau, V, W,
a, beta) is the single run's to the last bit. The two rows of a pair (X2's x and y, tau1 and
tau2, d1 and d2, the rows of 2 P X) go through one numpy operation on a (2, n) or (4, n)
array, each row with its own scalar operations: the per-step cost that does not grow with
the number of cases (numpy's per-call overhead) is about half. A constant delta runs as a
sinusoid of frequency 0 and phase pi/2 (the same bits; checked at import), so a sweep's
constant and sinusoidal cases share one group. Three liberties leave every finite value
unchanged: products with a coefficient of exactly 0.0 are left out (or, in the rows of 2 P X,
kept as an exact 0.0 x_c where another row needs column c), products with 1.0 taken as the
factor itself (the ODE plant's M = I, the zeros of P and Gamma); they can change only the
sign of a zero, and what a NaN or an infinity turns into once the state is no longer finite,
when the step is stopped as diverged either way. Of the metrics, the integrals (IAE, effort)
are summed in another order than ``np.trapezoid``'s pairwise sum (partial sums of 128 steps):
they agree to about 1e-15 relative; the others are the same numbers.
``tests/test_batch_ode.py`` compares each case with ``clfadapt.run.scenarios.run``.

Divergence is per case, with the single loop's test and message
(:func:`~clfadapt.sim.buffers.divergence_message` on the step's new z): a case that diverges
keeps its samples up to the step before, and leaves the batch at once (the arrays are
compacted), so it costs the others nothing and cannot spread NaN into them.

What a case returns is :class:`BatchOutcome`: its status, message and the figures of
:meth:`clfadapt.io.result.SimulationResult.metrics`, accumulated while it runs (the batch keeps
no per-sample log unless asked for ``trajectories``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np

from clfadapt.control.controller import Law
from clfadapt.control.robust import RobustTerm
from clfadapt.errors import ConfigurationError
from clfadapt.io.result import Metrics
from clfadapt.paper.constants import PAPER_J, PAPER_X0
from clfadapt.paper.deltas import AdversarialDelta, ConstantDelta, DeltaProfile, SinusoidDelta
from clfadapt.sim import float_exact
from clfadapt.sim.buffers import check_timing, divergence_message

__all__ = ["BatchCase", "BatchOutcome", "BatchTrajectory", "simulate_batch",
           "simulate_scenarios"]

_BLOCK = 128  # steps per partial sum of the integrals (IAE, effort): error ~ 300 eps


_SMALL = 384  # below this many cases math.hypot case by case beats float_exact.hypot's ~50 ops


def _hypot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``math.hypot`` of each pair (np.hypot is the C library's, which differs): by
    ``math.hypot`` itself for a few cases (~0.4 us a pair, against ~60 us a call of the ~50
    numpy operations of :func:`float_exact.hypot`), by the latter for many. The same bits."""
    if a.size < _SMALL:
        return np.array(list(map(math.hypot, a.tolist(), b.tolist())), dtype=np.float64)
    return float_exact.hypot(a, b)


# A constant delta d runs as the sinusoid d sin(0 t + pi/2): 0 t + pi/2 is pi/2 and sin of it
# is 1.0 exactly (the double nearest pi/2 is within 1e-16 of it, and 1 - 1e-33 rounds to 1),
# so d sin(.) is d to the bit, and the constant and sinusoidal cases of a sweep share one
# group: half the steps' fixed cost. Checked here, on numpy's vector path, not assumed.
_HALF_PI = math.pi / 2.0
_CONST_AS_SIN = bool(np.all(np.sin(0.0 * np.arange(64.0) + np.full(64, _HALF_PI)) == 1.0))


# the Scenario fields a BatchCase carries, and those the ode plant ignores (engine plants only)
_SCENARIO_FIELDS = frozenset({"case", "plant", "law", "robust", "delta", "duration", "dt",
                              "gamma", "torque_bound", "x0", "fault_nan_at", "C", "friction",
                              "compensate", "v_eps"})


def _same(a: object, b: object) -> bool:
    try:
        return bool(np.array_equal(a, b)) if isinstance(a, np.ndarray) else bool(a == b)
    except (TypeError, ValueError):
        return False


@dataclass(frozen=True)
class BatchCase:
    """One case of a batch: what ``scenarios.run`` takes for the ``ode`` plant.

    Attributes:
        C: the hidden true C  # (2, 2)
        delta: a ConstantDelta, SinusoidDelta or AdversarialDelta (exactly those classes).
        x0: the initial state (X1, X2)  # (4,)
        law: ``prop1`` or ``paper-B``.
        robust: ``worst-case``, ``paper`` or ``none``.
        gamma: the adaptation gain Gamma (scalar) > 0.
        torque_bound: a scalar or per-actuator (2,) bound [N m]; None = unbounded.
        fault_nan_at: from this sim time [s] on, the plant's X' is NaN (``Scenario``'s fault).
    """

    C: np.ndarray
    delta: DeltaProfile
    x0: np.ndarray
    law: str = "prop1"
    robust: str = "worst-case"
    gamma: float = 1.0
    torque_bound: float | tuple[float, ...] | None = None
    fault_nan_at: float | None = None

    @classmethod
    def from_scenario(cls, sc: object) -> BatchCase:
        """The case of a :class:`clfadapt.run.scenarios.Scenario` on the ``ode`` plant
        (its controller's defaults included: paper-B's default bound)."""
        from clfadapt.run.scenarios import Scenario

        if not isinstance(sc, Scenario):
            raise ConfigurationError(f"expected a Scenario, got {type(sc).__name__}")
        if sc.plant != "ode":
            raise ConfigurationError(
                f"the batched loop runs the ode plant only, not {sc.plant!r}")
        default = Scenario()
        for f in fields(Scenario):  # a setting this loop does not know must not be dropped
            if f.name not in _SCENARIO_FIELDS and not _same(getattr(sc, f.name),
                                                            getattr(default, f.name)):
                raise ConfigurationError(
                    f"the batched loop does not support Scenario.{f.name} (run it alone)")
        sc.validate()
        ctrl = sc.controller()
        bound = ctrl._bound
        return cls(C=sc.c_true(), delta=sc.delta_profile(),
                   x0=PAPER_X0.copy() if sc.x0 is None else np.asarray(sc.x0, dtype=float),
                   law=sc.law, robust=sc.robust, gamma=sc.adaptation_gain(),
                   torque_bound=None if bound is None else bound.limits,
                   fault_nan_at=sc.fault_nan_at)


class BatchOutcome(NamedTuple):
    """How one case of a batch ended, and its metrics (as ``SimulationResult.metrics``)."""

    status: str  # "completed" or "diverged"
    message: str  # what stopped it and when; "" when completed
    samples: int  # number of samples (steps + 1 when completed)
    t_end: float  # time of the last sample [s]
    metrics: Metrics
    z_end: tuple[float, ...]  # X and Chat (row-major) at the last sample, 8 floats


class BatchTrajectory(NamedTuple):
    """Per-sample logs of one case (only with ``trajectories=True``)."""

    t: np.ndarray  # (n,) [s]
    x: np.ndarray  # (n, 4)
    c_hat: np.ndarray  # (n, 2, 2)
    tau: np.ndarray  # (n, 2)
    V: np.ndarray  # (n,)
    W: np.ndarray  # (n,)
    a: np.ndarray  # (n,)
    beta: np.ndarray  # (n,)
    saturated: np.ndarray  # (n,) bool


# ------------------------------------------------------------------ set-up

class _Key(NamedTuple):
    """What must be the same for cases to share a group."""

    law: str
    robust: str
    delta: str  # const, sin, adversarial
    adv_P: tuple[float, ...] | None  # the adversarial profile's P
    bound: str  # none, scalar, vector
    fault: bool


def _delta_kind(d: DeltaProfile) -> str:
    kinds = {ConstantDelta: "const", SinusoidDelta: "sin", AdversarialDelta: "adversarial"}
    kind = kinds.get(type(d))
    if kind is None:
        raise ConfigurationError(
            f"the batched loop supports ConstantDelta, SinusoidDelta and AdversarialDelta, "
            f"not {type(d).__name__}")
    return kind


def _vec2(v: np.ndarray, what: str) -> tuple[float, float]:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (2,):
        raise ConfigurationError(f"{what} must have two entries, got {a.tolist()}")
    return float(a[0]), float(a[1])


class _Setup(NamedTuple):
    """Per-case numbers of a group, each (n,) (or (4, n) / (8, n))."""

    cols: dict[str, np.ndarray]
    P: tuple[float, ...]
    PB2: tuple[float, ...] | None
    J: tuple[tuple[float, float], ...]
    Minv: tuple[float, float, float, float]


def _controller_numbers(case: BatchCase) -> tuple[object, ...]:
    """The float constants the single run's controller uses (taken from one, so they are the
    same numbers)."""
    from clfadapt.taskspace.controller import TaskSpaceController

    law = Law.parse(case.law)
    ctrl = TaskSpaceController(gamma=case.gamma, law=law, robust=case.robust,
                               torque_bound=case.torque_bound)
    return (ctrl._Pf, ctrl._PB2f, ctrl._N1, ctrl._N2, ctrl._Gf, ctrl._Gif, ctrl._bound,
            ctrl.robust, ctrl.law)


def _prepare(cases: Sequence[BatchCase]) -> list[tuple[_Key, list[int], _Setup]]:
    """Validate the cases and sort them into groups: (key, case indices, numbers)."""
    from clfadapt.paper.ode_plant import PaperODEPlant

    cache: dict[tuple[object, ...], tuple[object, ...]] = {}
    plant = PaperODEPlant(C=np.zeros((2, 2)), delta=ConstantDelta(np.zeros(2)))
    box = plant.N
    groups: dict[_Key, list[int]] = {}
    rows: list[dict[str, float]] = []
    consts: dict[_Key, tuple[tuple[float, ...], tuple[float, ...] | None]] = {}
    for i, case in enumerate(cases):
        C = np.asarray(case.C, dtype=float)
        if C.shape != (2, 2) or not np.all(np.isfinite(C)):
            raise ConfigurationError(f"case {i}: C must be a finite (2, 2) matrix")
        x0 = np.asarray(case.x0, dtype=float)
        if x0.shape != (4,) or not np.all(np.isfinite(x0)):
            raise ConfigurationError(f"case {i}: x0 must be four finite numbers")
        if isinstance(case.delta, ConstantDelta):  # PaperODEPlant's check of the box
            d = np.asarray(case.delta.d, dtype=float)
            if d.shape != (2,) or np.any(np.abs(d) > box + 1e-12):
                raise ConfigurationError(
                    f"delta {d.tolist()} is outside the bounds |d_i| <= {box.tolist()}")
        ckey = (case.law, case.robust, float(case.gamma),
                None if case.torque_bound is None else np.asarray(case.torque_bound).tobytes())
        if ckey not in cache:
            cache[ckey] = _controller_numbers(case)
        Pf, PB2f, N1, N2, Gf, Gif, bound, robust, law = cache[ckey]
        kind = _delta_kind(case.delta)
        adv_P = None
        row: dict[str, float] = {"N1": N1, "N2": N2}  # type: ignore[dict-item]
        (row["C11"], row["C12"]), (row["C21"], row["C22"]) = C.tolist()
        row.update(zip(("g11", "g12", "g21", "g22"), Gf, strict=True))  # type: ignore[arg-type]
        row.update(zip(("gi11", "gi12", "gi21", "gi22"), Gif, strict=True))  # type: ignore[arg-type]
        for j, v in enumerate(x0.tolist()):
            row[f"x{j}"] = v
        limit = 1e6 * max(1.0, float(np.linalg.norm(x0)))  # as simulate_ode
        row["limit"] = limit
        row["lim2"] = limit * limit * (1.0 - 1e-9)
        if kind == "const" and _CONST_AS_SIN:
            kind = "sin"
            row["a1"], row["a2"] = _vec2(case.delta.d, "delta d")  # type: ignore[attr-defined]
            row["o1"] = row["o2"] = 0.0
            row["p1"] = row["p2"] = _HALF_PI
        elif kind == "const":
            row["d1"], row["d2"] = _vec2(case.delta.d, "delta d")  # type: ignore[attr-defined]
        elif kind == "sin":
            dl = case.delta
            for name, v in (("a", dl.amplitude), ("o", dl.omega), ("p", dl.phase)):  # type: ignore[attr-defined]
                row[f"{name}1"], row[f"{name}2"] = _vec2(v, f"delta {name}")
        else:
            dl = case.delta
            row["n1"], row["n2"] = _vec2(dl.N, "delta N")  # type: ignore[attr-defined]
            adv_P = tuple(float(v) for v in np.asarray(dl.P, dtype=float)[2:].reshape(-1))  # type: ignore[attr-defined]
            if len(adv_P) != 8:
                raise ConfigurationError(f"case {i}: the adversarial delta's P must be (4, 4)")
        if bound is None:
            bkind = "none"
        elif bound.is_scalar:  # type: ignore[attr-defined]
            bkind = "scalar"
            row["b"] = bound.limits  # type: ignore[attr-defined]
        else:
            lim = bound.limits  # type: ignore[attr-defined]
            if len(lim) != 2:
                raise ConfigurationError(f"case {i}: torque bound has {len(lim)} entries, "
                                         "expected 2")
            bkind = "vector"
            row["b1"], row["b2"] = lim
        fault = case.fault_nan_at is not None
        row["tf"] = float(case.fault_nan_at) if fault else math.inf  # type: ignore[arg-type]
        key = _Key(str(law.value), str(robust.value), kind, adv_P, bkind, fault)  # type: ignore[attr-defined]
        groups.setdefault(key, []).append(i)
        consts[key] = (Pf, PB2f)  # type: ignore[assignment]
        rows.append(row)
    J = tuple((float(a), float(b)) for a, b in np.asarray(plant.J, dtype=float).tolist())
    if J != tuple((float(a), float(b)) for a, b in PAPER_J.tolist()) or len(J) != 2:
        raise ConfigurationError("the batched loop expects the paper's J")
    (m11, m12), (m21, m22) = plant._Minv
    out = []
    for key, idx in groups.items():
        cols = {name: np.array([rows[i][name] for i in idx]) for name in rows[idx[0]]}
        Pf, PB2f = consts[key]
        out.append((key, idx, _Setup(cols, Pf, PB2f, J, (m11, m12, m21, m22))))
    return out


# ------------------------------------------------------------------ one group

def _lin(coefs: Sequence[float], rows: Sequence[np.ndarray]) -> np.ndarray:
    """sum_k c_k x_k from the left, as the scalar code writes it, without the terms whose
    coefficient is 0.0 and with x for c = 1.0 (the same value wherever it is finite: see the
    module docstring)."""
    out = None
    for c, x in zip(coefs, rows, strict=True):
        if c == 0.0:
            continue
        term = x if c == 1.0 else c * x
        out = term if out is None else out + term
    if out is None:
        return np.zeros_like(rows[0])
    return out


def _columns(rows: Sequence[Sequence[float]]) -> list[tuple[int, np.ndarray]]:
    """The columns c of a 4x4 matrix that are not all 0.0, each as a (4, 1) array."""
    return [(c, np.array([[r[c]] for r in rows])) for c in range(4)
            if any(r[c] != 0.0 for r in rows)]


def _stacked_lin(cols: list[tuple[int, np.ndarray]], X: np.ndarray) -> np.ndarray:
    """The four rows ``_lin(rows[r], X)`` at once (4, n): the same sums from the left, with a
    product 0.0 x_c where row r has a 0.0 in a column another row needs (adding it changes no
    finite sum, only, at most, the sign of a zero; see the module docstring)."""
    if not cols:
        return np.zeros((4, X.shape[1]))
    c, col = cols[0]
    out = col * X[c]
    for c, col in cols[1:]:
        out += col * X[c]
    return out


def _timed(fn: Callable[..., Any], clock: dict[str, float], name: str) -> Callable[..., Any]:
    """``fn`` adding its wall time [s] to ``clock[name]``."""
    perf = time.perf_counter

    def timed(*args: Any) -> Any:
        t0 = perf()
        try:
            return fn(*args)
        finally:
            clock[name] = clock.get(name, 0.0) + perf() - t0
    return timed


def _run_group(key: _Key, setup: _Setup, steps: int, dt: float, want_traj: bool,
               clock: dict[str, float] | None = None,
               ) -> tuple[list[BatchOutcome], list[BatchTrajectory] | None]:
    """Advance the cases of one group to the end; their outcomes in the group's order.
    ``clock`` (a dict) collects the wall time of the law, delta, the whole field and W."""
    par = dict(setup.cols)  # per-case numbers of the active cases (compacted as cases leave)
    n0 = par["x0"].shape[0]
    P = [setup.P[4 * r:4 * r + 4] for r in range(4)]
    q = None if setup.PB2 is None else [setup.PB2[4 * r:4 * r + 4] for r in range(4)]
    (j1x, j1y), (j2x, j2y) = setup.J
    if setup.Minv != (1.0, 0.0, 0.0, 1.0):
        raise ConfigurationError("the batched loop expects the ODE plant's M = I")
    wc = key.robust == RobustTerm.WORST_CASE.value
    paper_rt = key.robust == RobustTerm.PAPER.value
    dkind, bkind = key.delta, key.bound
    # Gamma (and its inverse) diagonal in every case: the off-diagonal products are 0.0
    diag_g = not (np.any(par["g12"]) or np.any(par["g21"]))
    diag_gi = not (np.any(par["gi12"]) or np.any(par["gi21"]))
    adv = None if key.adv_P is None else (key.adv_P[:4], key.adv_P[4:])
    sqrt, where, absolute, maximum, multiply = np.sqrt, np.where, np.abs, np.maximum, np.multiply
    hypot = _hypot

    # The two rows of one quantity (X2's x and y, tau1 and tau2, ...) go through one numpy
    # operation on a (2, n) array, each row with the same float operations, in the same order,
    # as the scalar code: per step about half the operations of writing the rows out one by one.
    def pair(a: str, b: str) -> None:
        par[a + b] = np.stack((par[a], par[b]))

    pair("N1", "N2")
    pair("g11", "g22")
    for a, b in (("C11", "C21"), ("C12", "C22")):
        pair(a, b)
    for name in ("d", "a", "o", "p", "n"):
        if f"{name}1" in par:
            pair(f"{name}1", f"{name}2")
    pcols = _columns(P)  # 2 P X, the four rows at once
    qcols = None if q is None else _columns(q)
    jx = np.array([[j1x], [j2x]])  # L_g V = J w: column 0 of J (times w1), column 1 (w2)
    jy = np.array([[j1y], [j2y]])
    jt1 = np.array([[j1x], [j1y]])  # J^T tau: row 0 of J (times tau1), row 1 (tau2)
    jt2 = np.array([[j2x], [j2y]])

    def law(z: np.ndarray, full: bool, k: np.ndarray) -> tuple[np.ndarray | None, ...]:
        """law_floats with the ODE plant's M = I (w = M^-1 v2 is v2 itself), the paper's J, no
        bias and no friction: (tau1, tau2, V, a, beta, saturated); Chat' goes to k[4:8]."""
        X = z[:4]
        x2 = z[2:4]
        vw = _stacked_lin(pcols, X)
        vw *= 2.0  # rows v0, v1, w1, w2: V_x = 2 P X, w = M^-1 (v2, v3) = (v2, v3)
        w = vw[2:4]
        V = None
        if full:
            m = vw * X
            V = 0.5 * (((m[0] + m[1]) + m[2]) + m[3])
        G = jx * w[0]  # rows g1 = j1x w1 + j1y w2, g2 = j2x w1 + j2y w2
        G += jy * w[1]
        GG = G * G
        beta = GG[0] + GG[1]
        a = vw[0] * z[2]  # L_f V (no bias, no friction)
        a += vw[1] * z[3]
        cx = z[4:8:2] * z[2]  # rows c11 x2x + c12 x2y, c21 x2x + c22 x2y
        cx += z[5:8:2] * z[3]
        cx *= w
        a -= cx[0] + cx[1]  # L_Chat V
        if wc:
            r = w * x2
            absolute(r, out=r)
            r *= par["N1N2"]
            a += r[0] + r[1]
        elif paper_rt:
            r = par["N1N2"] * w
            r *= x2
            a += r[0] + r[1]
        if qcols is not None:  # paper-B: V_x B X = 2 X^T P B X
            m = _stacked_lin(qcols, X)
            m *= X
            a += 2.0 * (((m[0] + m[1]) + m[2]) + m[3])
        rr = hypot(a, beta)  # Sontag's p_s(a, beta)
        ps = where(a >= 0.0, (a + rr) / beta, beta / (rr - a))
        zero = beta <= 0.0
        if zero.any():
            ps[zero] = 0.0
        ps = -ps
        tau = G * ps  # tau = -p_s L_g V
        t1, t2 = tau[0], tau[1]
        sat = None
        if bkind != "none":  # TorqueBound.scale
            if bkind == "scalar":
                ratio = maximum(absolute(t1), absolute(t2)) / par["b"]
            else:
                ratio = maximum(absolute(t1) / par["b1"], absolute(t2) / par["b2"])
            sat = ratio > 1.0
            if sat.any():
                t1 = where(sat, t1 / ratio, t1)
                t2 = where(sat, t2 / ratio, t2)
        if diag_g:  # r = -Gamma w
            rg = par["g11g22"] * w
            np.negative(rg, out=rg)
        else:
            rg = np.stack((-(par["g11"] * w[0] + par["g12"] * w[1]),
                           -(par["g21"] * w[0] + par["g22"] * w[1])))
        multiply(rg[:, None, :], x2[None, :, :], out=k[4:8].reshape(2, 2, -1))  # Chat' = r X2^T
        return t1, t2, V, a, beta, sat

    memo: dict[float, np.ndarray] = {}  # sin: d at the step's two times

    def delta(t: float, z: np.ndarray) -> np.ndarray:
        """d(t, X) of the cases' profiles (DeltaProfile.__call__), rows d1, d2."""
        if dkind == "const":
            return par["d1d2"]
        if dkind == "sin":  # time only: RK4 asks twice for t + h/2 and t + h
            d = memo.get(t)
            if d is None:
                if len(memo) > 2:
                    memo.clear()
                d = par["o1o2"] * t
                d += par["p1p2"]
                np.sin(d, out=d)
                d *= par["a1a2"]
                memo[t] = d
            return d
        assert adv is not None  # AdversarialDelta: N_i sign(w_i X2_i), w = M^-1 v = v
        xs = tuple(z[:4])
        s1 = (2.0 * _lin(adv[0], xs)) * z[2]
        s2 = (2.0 * _lin(adv[1], xs)) * z[3]
        return np.stack((where(s1 != 0.0, np.copysign(par["n1"], s1), 0.0),
                         where(s2 != 0.0, np.copysign(par["n2"], s2), 0.0)))

    def field(t: float, z: np.ndarray, full: bool) -> tuple[np.ndarray, tuple[object, ...]]:
        """(z', the law's output) at time t: PaperODEPlant.rhs (M^-1 = I) and Chat'."""
        k = np.empty_like(z)
        out = law(z, full, k)
        x2 = z[2:4]
        d = delta(t, z)
        k[0:2] = x2
        f = d * x2  # rows fx = d1 x2x - C11 x2x - C12 x2y, fy = d2 x2y - C21 x2x - C22 x2y
        f -= par["C11C21"] * z[2]
        f -= par["C12C22"] * z[3]
        f += jt1 * out[0]  # + J^T tau
        np.add(f, jt2 * out[1], out=k[2:4])
        if key.fault:
            hit = t >= par["tf"]
            if hit.any():
                k[:4, hit] = np.nan  # NaNFault: X' * nan
        return k, out

    def W_of(V: np.ndarray, z: np.ndarray) -> np.ndarray:
        """TaskSpaceController.W on floats: V + 1/2 tr(E^T Gamma^-1 E), E = Chat - C."""
        e11 = z[4] - par["C11"]
        e12 = z[5] - par["C12"]
        e21 = z[6] - par["C21"]
        e22 = z[7] - par["C22"]
        g11, g22 = par["gi11"], par["gi22"]
        if diag_gi:
            return V + 0.5 * (e11 * (g11 * e11) + e12 * (g11 * e12) + e21 * (g22 * e21)
                              + e22 * (g22 * e22))
        g12, g21 = par["gi12"], par["gi21"]
        return V + 0.5 * (e11 * (g11 * e11 + g12 * e21) + e12 * (g11 * e12 + g12 * e22)
                          + e21 * (g21 * e11 + g22 * e21) + e22 * (g21 * e12 + g22 * e22))

    if clock is not None:  # rebinding the names: field and the loop look them up per call
        law = _timed(law, clock, "law")
        hypot = _timed(hypot, clock, "hypot")
        delta = _timed(delta, clock, "delta")
        field = _timed(field, clock, "field")
        W_of = _timed(W_of, clock, "W")

    z = np.zeros((8, n0))
    for j in range(4):
        z[j] = par[f"x{j}"]
    ids = np.arange(n0)  # group index of each active case
    acc = {  # metric accumulators of the active cases
        "iae": np.zeros(n0), "iae_part": np.zeros(n0), "eff": np.zeros(n0),
        "eff_part": np.zeros(n0), "peak": np.zeros(n0), "rise": np.full(n0, -math.inf),
        "nsat": np.zeros(n0), "last_above": np.full(n0, -1.0), "norm0": np.zeros(n0),
        "thr": np.zeros(n0),
    }
    results: list[BatchOutcome | None] = [None] * n0
    traj: list[np.ndarray] | None = [] if want_traj else None

    def finish(sel: np.ndarray, i: int, status: str, messages: list[str] | None,
               norm: np.ndarray) -> None:
        """The outcomes of the active cases ``sel`` (a bool mask) whose last sample is i."""
        n = i + 1
        for j in np.flatnonzero(sel):
            norm0, last = float(acc["norm0"][j]), int(acc["last_above"][j])
            if norm0 == 0.0 or last < 0:  # settling_time
                settle = 0.0
            else:
                settle = math.nan if last >= n - 2 else (last + 1) * dt
            m = Metrics(
                settle_2pct_s=settle,
                iae=float(acc["iae"][j] + acc["iae_part"][j]),
                effort=float(acc["eff"][j] + acc["eff_part"][j]),
                peak_tau=float(acc["peak"][j]),
                final_norm=float(norm[j]),
                max_w_rise=float(acc["rise"][j]) if n > 1 else 0.0,
                saturated_fraction=float(acc["nsat"][j]) / n,
            )
            msg = "" if messages is None else messages.pop(0)
            results[int(ids[j])] = BatchOutcome(status, msg, n, i * dt, m, tuple(z[:, j].tolist()))

    with np.errstate(all="ignore"):
        k1, out = field(0.0, z, True)
        W_i = W_of(out[2], z)  # type: ignore[arg-type]
        x = z[:4]
        nsq = ((x[0] * x[0] + x[1] * x[1]) + x[2] * x[2]) + x[3] * x[3]
        acc["norm0"] = sqrt(nsq)
        acc["thr"] = 0.02 * acc["norm0"]
        prev_norm = prev_tn2 = prev_W = None
        t_prev = 0.0
        for i in range(steps + 1):
            t = i * dt
            # --- sample i, into the metrics as SimulationResult.metrics computes them
            norm = sqrt(nsq)  # np.linalg.norm(x, axis=1): ((x0^2 + x1^2) + x2^2) + x3^2
            t1, t2 = out[0], out[1]
            tn = sqrt(t1 * t1 + t2 * t2)  # type: ignore[operator]
            tn2 = tn * tn
            if i > 0:
                h = t - t_prev  # np.diff(t)
                acc["iae_part"] += h * (norm + prev_norm) / 2.0  # np.trapezoid
                acc["eff_part"] += h * (tn2 + prev_tn2) / 2.0
                if i % _BLOCK == 0:
                    acc["iae"] += acc["iae_part"]
                    acc["eff"] += acc["eff_part"]
                    acc["iae_part"].fill(0.0)
                    acc["eff_part"].fill(0.0)
                np.maximum(acc["rise"], W_i - prev_W, out=acc["rise"])
            np.maximum(acc["peak"], tn, out=acc["peak"])
            above = norm >= acc["thr"]
            acc["last_above"][above] = i
            if out[5] is not None:
                acc["nsat"] += out[5]
            prev_norm, prev_tn2, prev_W, t_prev = norm, tn2, W_i, t
            if traj is not None:
                snap = np.full((16, n0), np.nan)
                snap[0] = t
                snap[1:9, ids] = z
                snap[9, ids], snap[10, ids] = t1, t2
                snap[11, ids], snap[12, ids], snap[13, ids] = out[2], W_i, out[3]
                snap[14, ids] = out[4]
                snap[15, ids] = 0.0 if out[5] is None else out[5]
                traj.append(snap)
            if i == steps:
                finish(np.ones(ids.size, dtype=bool), i, "completed", None, norm)
                break
            # --- one RK4 step (ode_loop._ode_floats.rk4)
            if clock is not None:
                clock["case_steps"] = clock.get("case_steps", 0) + ids.size
            hh = 0.5 * dt
            k2 = field(t + hh, z + hh * k1, False)[0]
            k3 = field(t + hh, z + hh * k2, False)[0]
            k4 = field(t + dt, z + dt * k3, False)[0]
            k2 *= 2.0
            k3 *= 2.0
            k1 += k2
            k1 += k3
            k1 += k4
            k1 *= dt / 6.0
            z_next = z + k1
            sq = z_next * z_next  # the divergence test: sum of squares from the left
            nsq = ((sq[0] + sq[1]) + sq[2]) + sq[3]
            ss = ((((nsq + sq[4]) + sq[5]) + sq[6]) + sq[7])
            cand = ~(ss < par["lim2"])
            if cand.any():
                dead = np.zeros(ids.size, dtype=bool)
                msgs = []
                for j in np.flatnonzero(cand):
                    msg = divergence_message(z_next[:, j].copy(), t + dt, float(par["limit"][j]))
                    if msg is not None:
                        dead[j] = True
                        msgs.append(msg)
                if dead.any():
                    finish(dead, i, "diverged", msgs, norm)
                    keep = ~dead
                    ids = ids[keep]
                    if ids.size == 0:
                        break
                    par = {name: v[..., keep] for name, v in par.items()}
                    memo.clear()
                    acc = {name: v[keep] for name, v in acc.items()}
                    z_next, nsq = z_next[:, keep], nsq[keep]
                    prev_norm, prev_tn2, prev_W = prev_norm[keep], prev_tn2[keep], prev_W[keep]
            k1, out = field(t + dt, z_next, True)
            W_i = W_of(out[2], z_next)  # type: ignore[arg-type]
            z = z_next

    outcomes = [r for r in results if r is not None]
    if len(outcomes) != n0:  # pragma: no cover - every case ends in finish()
        raise RuntimeError("a case of the batch has no outcome")
    trajs = None
    if traj is not None:
        trajs = [_trajectory(traj, j, outcomes[j].samples) for j in range(n0)]
    return outcomes, trajs


def _trajectory(traj: list[np.ndarray], j: int, n: int) -> BatchTrajectory:
    """Case j's first n samples out of the per-sample snapshots (16, cases)."""
    a = np.array([snap[:, j] for snap in traj[:n]]).reshape(n, 16)
    return BatchTrajectory(t=a[:, 0], x=a[:, 1:5], c_hat=a[:, 5:9].reshape(n, 2, 2),
                           tau=a[:, 9:11], V=a[:, 11], W=a[:, 12], a=a[:, 13], beta=a[:, 14],
                           saturated=a[:, 15] != 0.0)


# ------------------------------------------------------------------ the entry point

def simulate_batch(cases: Sequence[BatchCase], *, duration: float = 20.0, dt: float = 1e-3,
                   trajectories: bool = False, clock: dict[str, float] | None = None,
                   ) -> tuple[list[BatchOutcome], list[BatchTrajectory] | None]:
    """Run every case for ``duration`` [s] at the fixed step ``dt`` [s]; (the outcomes in the
    order of ``cases``, their per-sample logs or None).

    ``trajectories`` keeps every sample of every case (memory ~ 130 bytes x cases x steps:
    for tests and small batches). ``clock`` (a dict) receives where the wall time went [s]:
    ``setup``, ``total`` (the loops), and inside it ``field`` (the 4 evaluations a step, of
    which ``law``, with its ``hypot``, and ``delta``) and ``W``; the rest of ``total`` is the
    RK4 sums, the metrics
    and the divergence test; ``case_steps``, the RK4 steps taken summed over the cases (a case
    that has left the batch takes none).
    """
    t0 = time.perf_counter()
    steps = check_timing(duration, dt)
    if not cases:
        return [], [] if trajectories else None
    outcomes: list[BatchOutcome | None] = [None] * len(cases)
    trajs: list[BatchTrajectory | None] = [None] * len(cases)
    groups = _prepare(cases)
    t1 = time.perf_counter()
    for key, idx, setup in groups:
        outs, tr = _run_group(key, setup, steps, dt, trajectories, clock)
        for j, o in zip(idx, outs, strict=True):
            outcomes[j] = o
        if tr is not None:
            for j, o in zip(idx, tr, strict=True):
                trajs[j] = o
    if clock is not None:
        clock["setup"] = clock.get("setup", 0.0) + t1 - t0
        clock["total"] = clock.get("total", 0.0) + time.perf_counter() - t1
    return ([o for o in outcomes if o is not None],
            [o for o in trajs if o is not None] if trajectories else None)


def simulate_scenarios(scenarios: Sequence[object], trajectories: bool = False
                       ) -> tuple[list[BatchOutcome], list[BatchTrajectory] | None]:
    """:func:`simulate_batch` of ``ode`` Scenarios, which must share duration and dt."""
    cases = [BatchCase.from_scenario(sc) for sc in scenarios]
    timing = {(sc.duration, sc.dt) for sc in scenarios}  # type: ignore[attr-defined]
    if len(timing) > 1:
        raise ConfigurationError(f"the scenarios of one batch must share duration and dt, "
                                 f"got {sorted(timing)}")
    if not cases:
        return [], [] if trajectories else None
    duration, dt = timing.pop()
    return simulate_batch(cases, duration=duration, dt=dt, trajectories=trajectories)
