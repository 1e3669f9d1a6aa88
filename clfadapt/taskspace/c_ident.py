"""Set-membership identification of C from the estimator's residual, for the fault detector.

**Why.** Through the estimator, the detector's healthy bounds hold (Chat - C) X2 inside
(c_bound + |Chat|_F) |X2| (:mod:`clfadapt.taskspace.fault_detect`): with the default
c_bound = 50 N s/m against the true |C|_F of a few, that term dominates the thresholds
while the mechanism moves. This module replaces the ball |C|_F <= c_bound by a set of C
identified online from the same residual, by set membership.

**The slabs.** The true residual over the step that ends at sample n is
r_true = h - C u + e, with u = the X2 the detector uses (2,) [m/s], h = Chat u (known) [N]
and e = delta u - J^T (f - f_nom) + C e_v - delta e_v + the floor (bounded per axis by
:meth:`CIdentifier.push`'s ``width``). The filter (error dynamics A, the estimator's
:class:`~clfadapt.taskspace.estimator.KalmanGain`) sees r = G * r_true + noise, G linear
and time-invariant, so, because C is constant, G * (C u) = C (G * u): with the filtered
regressor u~ = G * u and h~ = G * h (:class:`FilteredSignal`, the filter's noise-free error
recursion), each sample gives per row a of C (a = x, y) a slab

    C_a . u~_n  in  [h~_a - r_a - w_a, h~_a - r_a + w_a]                   [N]

(w_a: the filter's spread times the bound on e_a, plus k noise stds). Assumptions: M changes
little over the filter's memory (r = M_{n-1} d^ is taken as G * (M d)), and the bounds on e
do too (the detector's own assumption).

**The set.** Per row a convex polygon in R^2 (:class:`Polygon`), starting as the box
|C_ai| <= c_bound, clipped by each slab. The slab enters ``delay`` samples late, so a fault
is in view of the tests (the change test's lag plus its persistence) before the data it
spoils reach the set. While the bounds hold the true C stays inside; an *empty* polygon means
the healthy model failed (a payload, model error the slabs do not cover, a fault): it is
restarted from the box. Forgetting: two staggered polygons per row, each restarted every
``period`` samples, half a period apart; the older one is used (it holds between half a
period and a period of data), so a change of the apparent C (payload, model error) leaves
the set within a period.
"""

from __future__ import annotations

from collections import deque
from typing import NamedTuple

__all__ = ["CIdentifier", "CSet", "FilteredSignal", "Polygon"]


class FilteredSignal:
    """G * s for scalar signals s: the filter's estimate of a disturbance s with an exact model
    and no noise (the error recursion e_n = A (e_{n-1} + (0, 0, s_n - s_{n-1})), output
    s_n - e_n[2]; a unit step gives :func:`~clfadapt.taskspace.estimator.step_response`).

    Args:
        A: the filter's error dynamics (3, 3) (``kf.gain.A``).
        n: how many signals (filtered side by side).
    """

    def __init__(self, A: object, n: int) -> None:
        rows = [[float(v) for v in row] for row in A]  # type: ignore[attr-defined]
        self._a = [v for row in rows for v in row]
        self.n = int(n)
        self.reset()

    def reset(self) -> None:
        self._e = [[0.0, 0.0, 0.0] for _ in range(self.n)]
        self._s = [0.0] * self.n

    def step(self, s: list[float]) -> list[float]:
        """The filtered values at this sample, for the signals' values ``s`` (n,) over the
        step that ends here (the filter starts at d^ = 0, signals at 0)."""
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = self._a
        out = []
        for i, v in enumerate(s):
            e = self._e[i]
            e0, e1 = e[0], e[1]
            e2 = e[2] + v - self._s[i]
            self._s[i] = v
            f2 = a20 * e0 + a21 * e1 + a22 * e2
            e[0] = a00 * e0 + a01 * e1 + a02 * e2
            e[1] = a10 * e0 + a11 * e1 + a12 * e2
            e[2] = f2
            out.append(v - f2)
        return out


class Polygon:
    """A convex polygon in R^2 (vertices counter-clockwise), clipped by half-planes.

    Args:
        bound: the start, the box |x_i| <= bound.
    """

    def __init__(self, bound: float) -> None:
        b = float(bound)
        self.bound = b
        self.v: list[tuple[float, float]] = [(-b, -b), (b, -b), (b, b), (-b, b)]

    def empty(self) -> bool:
        return len(self.v) < 3

    def clip(self, ax: float, ay: float, b: float) -> None:
        """Keep {x : a . x <= b} (Sutherland-Hodgman on one edge)."""
        v = self.v
        if not v:
            return
        out: list[tuple[float, float]] = []
        px, py = v[-1]
        fp = ax * px + ay * py - b
        for qx, qy in v:
            fq = ax * qx + ay * qy - b
            if fq <= 0.0:
                if fp > 0.0:
                    s = fp / (fp - fq)
                    out.append((px + s * (qx - px), py + s * (qy - py)))
                out.append((qx, qy))
            elif fp <= 0.0:
                s = fp / (fp - fq)
                out.append((px + s * (qx - px), py + s * (qy - py)))
            px, py, fp = qx, qy, fq
        self.v = out if len(out) >= 3 else []

    def slab(self, ax: float, ay: float, lo: float, hi: float) -> None:
        """Keep {x : lo <= a . x <= hi}."""
        self.clip(ax, ay, hi)
        self.clip(-ax, -ay, -lo)

    def support(self, ax: float, ay: float) -> tuple[float, float]:
        """(min, max) of a . x over the polygon."""
        lo = hi = None
        for x, y in self.v:
            s = ax * x + ay * y
            if lo is None or s < lo:
                lo = s
            if hi is None or s > hi:
                hi = s
        return (lo, hi) if lo is not None else (0.0, 0.0)  # type: ignore[return-value]


class CSet(NamedTuple):
    """The identified set of C in use: per row a (x, y) its polygon's vertices."""

    rows: tuple[list[tuple[float, float]], list[tuple[float, float]]]


class CIdentifier:
    """The identification of the module docstring: filtered regressor, delayed slabs, two
    staggered polygons per row.

    Args:
        A: the detector's filter's error dynamics (3, 3).
        bound: the start box |C_ai| <= bound [N s/m] (the detector's c_bound).
        delay: samples a slab waits before it clips (>= the change test's lag + persist;
            the detector's default: :data:`~clfadapt.taskspace.fault_detect.
            DETECT_IDENT_DELAY`, 100).
        period: samples between restarts of each polygon (the two are half apart).
        every: clip with one slab in ``every`` (the rest are dropped: cost).
    """

    def __init__(self, A: object, bound: float, delay: int, period: int, every: int = 1
                 ) -> None:
        if not (delay >= 0 and period >= 2 and every >= 1):
            raise ValueError(f"need delay >= 0, period >= 2, every >= 1, got {delay}, "
                             f"{period}, {every}")
        self.bound, self.delay, self.period, self.every = float(bound), delay, period, every
        self.filt = FilteredSignal(A, 4)
        self.reset()

    def reset(self) -> None:
        self.filt.reset()
        self._pend: deque[tuple[float, float, float, float, float, float]] = deque()
        self._poly = [[Polygon(self.bound), Polygon(self.bound)] for _ in range(2)]
        self._age = [0, -(self.period // 2)]  # the second starts half a period later
        self._n = 0
        self.emptied = 0  # polygons found empty (the healthy model failed)
        self.dropped = 0  # slabs discarded before they clipped (drop_pending)

    def filtered(self, ux: float, uy: float, hx: float, hy: float) -> list[float]:
        """(u~x, u~y, h~x, h~y) at this sample from the step's u [m/s] and h = Chat u [N]."""
        return self.filt.step([ux, uy, hx, hy])

    def push(self, f: list[float], rx: float, ry: float, wx: float, wy: float) -> None:
        """This sample's slabs: filtered ``f`` (from :meth:`filtered`), residual r [N], and
        half-widths w per row [N]; they clip ``delay`` samples later."""
        self._pend.append((f[0], f[1], f[2] - rx, f[3] - ry, wx, wy))
        self._n += 1
        for k in range(2):
            self._age[k] += 1
            if self._age[k] >= self.period:
                self._restart(k)
        if len(self._pend) > self.delay:
            ux, uy, cx, cy, wx, wy = self._pend.popleft()
            if self._n % self.every:
                return
            for k in range(2):
                if self._age[k] <= 0:
                    continue
                for a, (c, w) in enumerate(((cx, wx), (cy, wy))):
                    p = self._poly[a][k]
                    p.slab(ux, uy, c - w, c + w)
                    if p.empty():
                        self.emptied += 1
                        self._restart(k)
                        break

    def drop_pending(self) -> int:
        """Discard the slabs still waiting their ``delay`` (they never clip); returns how
        many. The filtered signals and the polygons are kept: the set stays what the older
        data made it, an outer bound (fewer slabs only leave it larger)."""
        n = len(self._pend)
        self._pend.clear()
        self.dropped += n
        return n

    def _restart(self, k: int) -> None:
        self._poly[0][k] = Polygon(self.bound)
        self._poly[1][k] = Polygon(self.bound)
        self._age[k] = 0

    def current(self) -> CSet:
        """The set in use: the older of the two polygons per row (the box when none has
        data)."""
        k = 0 if self._age[0] >= self._age[1] else 1
        return CSet((self._poly[0][k].v, self._poly[1][k].v))
