"""Many closed loops on the exact ODE plant at once: the RK4 of :mod:`clfadapt.sim.ode_loop`
and the law of :meth:`TaskSpaceController.law_floats`, on numpy arrays of N cases.

State layout: z is (8, N), rows x1x, x1y, x2x, x2y, h11, h12, h21, h22 (X and Chat, row-major);
every case has its own C (2, 2), delta profile, x0 (4,), law, robust term, Gamma, torque bound
and NaN-fault time. Cases whose structure differs (law, robust term, kind of delta, kind of
bound, dt, number of steps) run in separate groups; inside a group every operation is
elementwise over the cases.

Agreement with the single-run loop: each formula is written as the same sequence of
elementwise float operations as ``law_floats``, ``PaperODEPlant.rhs`` and ``_ode_floats`` (in
the same order, with no reductions), so every case follows the single run to rounding: the
only operation that can differ is ``np.hypot`` against ``math.hypot`` (in 1 of about 1,000
calls, by one unit in the last place). ``tests/test_batch_ode.py`` holds each case to 1e-12 of
``clfadapt.paper.scenarios.run``.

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
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from clfadapt.control.controller import Law
from clfadapt.control.robust import RobustTerm
from clfadapt.errors import ConfigurationError
from clfadapt.io.result import Metrics
from clfadapt.paper.constants import PAPER_J, PAPER_X0
from clfadapt.paper.deltas import AdversarialDelta, ConstantDelta, DeltaProfile, SinusoidDelta
from clfadapt.sim.buffers import check_timing, divergence_message

__all__ = ["BatchCase", "BatchOutcome", "BatchTrajectory", "simulate_batch"]

_BLOCK = 128  # steps per partial sum of the integrals (IAE, effort): error ~ 300 eps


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
        """The case of a :class:`clfadapt.paper.scenarios.Scenario` on the ``ode`` plant
        (its controller's defaults included: paper-B's default bound)."""
        from clfadapt.paper.scenarios import Scenario

        if not isinstance(sc, Scenario):
            raise ConfigurationError(f"expected a Scenario, got {type(sc).__name__}")
        if sc.plant != "ode":
            raise ConfigurationError(
                f"the batched loop runs the ode plant only, not {sc.plant!r}")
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
        PaperODEPlant(C=C, delta=case.delta)  # validates a constant delta against the box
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
        if kind == "const":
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
    plant = PaperODEPlant(C=np.zeros((2, 2)), delta=ConstantDelta(np.zeros(2)))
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

def _run_group(key: _Key, setup: _Setup, steps: int, dt: float, want_traj: bool
               ) -> tuple[list[BatchOutcome], list[BatchTrajectory] | None]:
    """Advance the cases of one group to the end; their outcomes in the group's order."""
    cols = dict(setup.cols)
    n0 = cols["x0"].shape[0]
    p = setup.P
    (p00, p01, p02, p03, p10, p11, p12, p13, p20, p21, p22, p23, p30, p31, p32, p33) = p
    (j1x, j1y), (j2x, j2y) = setup.J
    a11, a12, a21, a22 = setup.Minv
    q = setup.PB2
    robust, dkind, bkind = key.robust, key.delta, key.bound
    wc, paper_rt = robust == RobustTerm.WORST_CASE.value, robust == RobustTerm.PAPER.value
    paper_b = key.law == Law.PAPER_B.value
    if key.adv_P is not None:
        ap20, ap21, ap22, ap23, ap30, ap31, ap32, ap33 = key.adv_P
    sqrt, hypot, where, absolute, copysign = np.sqrt, np.hypot, np.where, np.abs, np.copysign
    maximum = np.maximum
    nan = math.nan

    # per-case parameters of the active cases (compacted when cases leave)
    par = cols

    def law(x1x: np.ndarray, x1y: np.ndarray, x2x: np.ndarray, x2y: np.ndarray,
            c11: np.ndarray, c12: np.ndarray, c21: np.ndarray, c22: np.ndarray,
            full: bool) -> tuple[np.ndarray, ...]:
        """law_floats for M = I (the plant's), J the paper's, no bias and no friction."""
        v0 = 2.0 * (p00 * x1x + p01 * x1y + p02 * x2x + p03 * x2y)
        v1 = 2.0 * (p10 * x1x + p11 * x1y + p12 * x2x + p13 * x2y)
        v2 = 2.0 * (p20 * x1x + p21 * x1y + p22 * x2x + p23 * x2y)
        v3 = 2.0 * (p30 * x1x + p31 * x1y + p32 * x2x + p33 * x2y)
        V = 0.5 * (v0 * x1x + v1 * x1y + v2 * x2x + v3 * x2y) if full else None
        # M = [[m11, m12], [m12, m22]] = I: det = 1.0 and w = M^-1 v2 on the same floats
        w1 = (m22 * v2 - m12 * v3) / det
        w2 = (m11 * v3 - m12 * v2) / det
        g1 = j1x * w1 + j1y * w2
        g2 = j2x * w1 + j2y * w2
        beta = g1 * g1 + g2 * g2  # 0.0 + g1 g1 == g1 g1
        a = v0 * x2x + v1 * x2y + w1 * fx0 + w2 * fy0  # L_f V, bias 0 (-0.0)
        a = a - (w1 * (c11 * x2x + c12 * x2y) + w2 * (c21 * x2x + c22 * x2y))
        if wc:
            a = a + ((par["N1"] * absolute(w1 * x2x) + par["N2"] * absolute(w2 * x2y)) + 0.0)
        elif paper_rt:
            a = a + (par["N1"] * w1 * x2x + par["N2"] * w2 * x2y)
        if paper_b:
            s0 = q[0] * x1x + q[1] * x1y + q[2] * x2x + q[3] * x2y
            s1 = q[4] * x1x + q[5] * x1y + q[6] * x2x + q[7] * x2y
            s2 = q[8] * x1x + q[9] * x1y + q[10] * x2x + q[11] * x2y
            s3 = q[12] * x1x + q[13] * x1y + q[14] * x2x + q[15] * x2y
            a = a + 2.0 * (x1x * s0 + x1y * s1 + x2x * s2 + x2y * s3)
        rr = hypot(a, beta)
        ps = where(a >= 0.0, (a + rr) / beta, beta / (rr - a))
        ps = -where(beta <= 0.0, 0.0, ps)
        t1 = ps * g1
        t2 = ps * g2
        sat = None
        if bkind == "scalar":
            ratio = maximum(absolute(t1), absolute(t2)) / par["b"]
            sat = ratio > 1.0
            t1 = where(sat, t1 / ratio, t1)
            t2 = where(sat, t2 / ratio, t2)
        elif bkind == "vector":
            ratio = maximum(absolute(t1) / par["b1"], absolute(t2) / par["b2"])
            sat = ratio > 1.0
            t1 = where(sat, t1 / ratio, t1)
            t2 = where(sat, t2 / ratio, t2)
        r1 = -(par["g11"] * w1 + par["g12"] * w2)
        r2 = -(par["g21"] * w1 + par["g22"] * w2)
        return t1, t2, r1 * x2x, r1 * x2y, r2 * x2x, r2 * x2y, V, a, beta, sat

    m11, m12, m22 = 1.0, 0.0, 1.0  # the ODE plant's M (checked against its M^-1 below)
    det = m11 * m22 - m12 * m12
    if (a11, a12, a21, a22) != (1.0, 0.0, 0.0, 1.0):
        raise ConfigurationError("the batched loop expects M = I")
    fx0, fy0 = -0.0, -0.0  # -bias

    def delta(t: float, x1x: np.ndarray, x1y: np.ndarray, x2x: np.ndarray,
              x2y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if dkind == "const":
            return par["d1"], par["d2"]
        if dkind == "sin":
            return (par["a1"] * np.sin(par["o1"] * t + par["p1"]),
                    par["a2"] * np.sin(par["o2"] * t + par["p2"]))
        # AdversarialDelta.__call__: sum() starts from 0, then M^-1 (= I) v
        u1 = 2.0 * (ap20 * x1x + ap21 * x1y + ap22 * x2x + ap23 * x2y)
        u2 = 2.0 * (ap30 * x1x + ap31 * x1y + ap32 * x2x + ap33 * x2y)
        w1 = a11 * u1 + a12 * u2
        w2 = a21 * u1 + a22 * u2
        s1 = w1 * x2x
        s2 = w2 * x2y
        return (where(s1 != 0.0, copysign(par["n1"], s1), 0.0),
                where(s2 != 0.0, copysign(par["n2"], s2), 0.0))

    def field(t: float, z: np.ndarray, full: bool) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        x1x, x1y, x2x, x2y, c11, c12, c21, c22 = z
        out = law(x1x, x1y, x2x, x2y, c11, c12, c21, c22, full)
        t1, t2 = out[0], out[1]
        d1, d2 = delta(t, x1x, x1y, x2x, x2y)
        fx = d1 * x2x - par["C11"] * x2x - par["C12"] * x2y
        fy = d2 * x2y - par["C21"] * x2x - par["C22"] * x2y
        fx = fx + j1x * t1
        fy = fy + j1y * t1
        fx = fx + j2x * t2
        fy = fy + j2y * t2
        k = np.empty_like(z)
        k[0] = x2x
        k[1] = x2y
        k[2] = a11 * fx + a12 * fy
        k[3] = a21 * fx + a22 * fy
        if key.fault:
            hit = t >= par["tf"]
            if hit.any():
                k[:4, hit] = nan  # NaNFault: X' * nan
        k[4], k[5], k[6], k[7] = out[2], out[3], out[4], out[5]
        return k, out

    def W_of(V: np.ndarray, z: np.ndarray) -> np.ndarray:
        """TaskSpaceController.W on floats."""
        e11 = z[4] - par["C11"]
        e12 = z[5] - par["C12"]
        e21 = z[6] - par["C21"]
        e22 = z[7] - par["C22"]
        g11, g12, g21, g22 = par["gi11"], par["gi12"], par["gi21"], par["gi22"]
        return V + 0.5 * (e11 * (g11 * e11 + g12 * e21) + e12 * (g11 * e12 + g12 * e22)
                          + e21 * (g21 * e11 + g22 * e21) + e22 * (g21 * e12 + g22 * e22))

    # state and metric accumulators of the active cases
    z = np.zeros((8, n0))
    for j in range(4):
        z[j] = cols[f"x{j}"]
    ids = np.arange(n0)
    acc = {
        "norm0": np.zeros(n0), "last_above": np.full(n0, -1, dtype=np.int64),
        "iae": np.zeros(n0), "iae_part": np.zeros(n0), "eff": np.zeros(n0),
        "eff_part": np.zeros(n0), "peak": np.zeros(n0), "rise": np.full(n0, -math.inf),
        "nsat": np.zeros(n0, dtype=np.int64), "prev_norm": np.zeros(n0),
        "prev_tn2": np.zeros(n0), "prev_W": np.zeros(n0),
    }
    results: list[BatchOutcome | None] = [None] * n0
    traj: list[np.ndarray] | None = [] if want_traj else None

    k1, out = field(0.0, z, True)
    W_i = W_of(out[6], z)
    x1 = z[:4]
    acc["norm0"] = sqrt(((x1[0] * x1[0] + x1[1] * x1[1]) + x1[2] * x1[2]) + x1[3] * x1[3])
    thr = 0.02 * acc["norm0"]
    t_prev = 0.0

    def finish(sel: np.ndarray, i: int, status: str, messages: list[str] | None) -> None:
        """Write the outcomes of the active cases ``sel`` (a bool mask), last sample i."""
        n_samples = i + 1
        t_last = i * dt
        for j in np.flatnonzero(sel):
            norm0 = float(acc["norm0"][j])
            last = int(acc["last_above"][j])
            if norm0 == 0.0 or last < 0:
                settle = 0.0
            else:
                settle = math.nan if last >= n_samples - 2 else (last + 1) * dt
            m = Metrics(
                settle_2pct_s=settle,
                iae=float(acc["iae"][j] + acc["iae_part"][j]) if n_samples > 1 else 0.0,
                effort=float(acc["eff"][j] + acc["eff_part"][j]) if n_samples > 1 else 0.0,
                peak_tau=float(acc["peak"][j]),
                final_norm=float(acc["prev_norm"][j]),
                max_w_rise=float(acc["rise"][j]) if n_samples > 1 else 0.0,
                saturated_fraction=float(acc["nsat"][j]) / n_samples,
            )
            msg = "" if messages is None else messages.pop(0)
            results[int(ids[j])] = BatchOutcome(status, msg, n_samples, t_last, m,
                                                tuple(z[:, j].tolist()))

    with np.errstate(all="ignore"):
        for i in range(steps + 1):
            t = i * dt
            # --- the sample i: metrics as SimulationResult.metrics computes them
            x1 = z[:4]
            norm = sqrt(((x1[0] * x1[0] + x1[1] * x1[1]) + x1[2] * x1[2]) + x1[3] * x1[3])
            t1, t2 = out[0], out[1]
            tn = sqrt(t1 * t1 + t2 * t2)
            tn2 = tn * tn
            if i > 0:
                h = t - t_prev
                acc["iae_part"] += h * (norm + acc["prev_norm"]) / 2.0
                acc["eff_part"] += h * (tn2 + acc["prev_tn2"]) / 2.0
                if i % _BLOCK == 0:
                    acc["iae"] += acc["iae_part"]
                    acc["eff"] += acc["eff_part"]
                    acc["iae_part"][:] = 0.0
                    acc["eff_part"][:] = 0.0
                acc["rise"] = maximum(acc["rise"], W_i - acc["prev_W"])
            acc["peak"] = maximum(acc["peak"], tn)
            above = norm >= thr
            acc["last_above"][above] = i
            if out[9] is not None:
                acc["nsat"] += out[9]
            acc["prev_norm"], acc["prev_tn2"], acc["prev_W"] = norm, tn2, W_i
            t_prev = t
            if traj is not None:
                snap = np.full((16, n0), nan)
                snap[0] = t
                snap[1:9, ids] = z
                snap[9, ids], snap[10, ids] = t1, t2
                snap[11, ids], snap[12, ids], snap[13, ids] = out[6], W_i, out[7]
                snap[14, ids] = out[8]
                snap[15, ids] = 0.0 if out[9] is None else out[9]
                traj.append(snap)
            if i == steps:
                finish(np.ones(ids.size, dtype=bool), i, "completed", None)
                break
            # --- one RK4 step (ode_loop._ode_floats.rk4)
            hh = 0.5 * dt
            k2 = field(t + hh, z + hh * k1, False)[0]
            k3 = field(t + hh, z + hh * k2, False)[0]
            k4 = field(t + dt, z + dt * k3, False)[0]
            h6 = dt / 6.0
            z_next = z + h6 * (((k1 + 2.0 * k2) + 2.0 * k3) + k4)
            ss = z_next[0] * z_next[0]
            for r in range(1, 8):
                ss = ss + z_next[r] * z_next[r]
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
                    finish(dead, i, "diverged", msgs)
                    keep = ~dead
                    ids = ids[keep]
                    if ids.size == 0:
                        break
                    par = {k_: v[keep] for k_, v in par.items()}
                    acc = {k_: v[keep] for k_, v in acc.items()}
                    thr = thr[keep]
                    z_next = z_next[:, keep]
            k1, out = field(t + dt, z_next, True)
            W_i = W_of(out[6], z_next)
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
                   trajectories: bool = False
                   ) -> tuple[list[BatchOutcome], list[BatchTrajectory] | None]:
    """Run every case for ``duration`` [s] at the fixed step ``dt`` [s]; (the outcomes in the
    order of ``cases``, their per-sample logs or None).

    ``trajectories`` keeps every sample of every case (memory ~ 100 bytes x cases x steps:
    for tests and small batches).
    """
    steps = check_timing(duration, dt)
    if not cases:
        return [], [] if trajectories else None
    outcomes: list[BatchOutcome | None] = [None] * len(cases)
    trajs: list[BatchTrajectory | None] = [None] * len(cases)
    for key, idx, setup in _prepare(cases):
        outs, tr = _run_group(key, setup, steps, dt, trajectories)
        for j, o in zip(idx, outs, strict=True):
            outcomes[j] = o
        if tr is not None:
            for j, o in zip(idx, tr, strict=True):
                trajs[j] = o
    return ([o for o in outcomes if o is not None],
            [o for o in trajs if o is not None] if trajectories else None)
