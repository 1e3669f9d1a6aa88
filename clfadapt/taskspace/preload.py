"""Active fault detection through the actuation redundancy: an internal preload that varies.

**The null space.** The manipulator has three motors for a two-dimensional task: the task
force of the commands tau (3,) [N m] is F = J^T D tau (J (3, 2) the engine's actuation rows
J_j [1/m] the law already uses, D the believed effectiveness). Three vectors g_j = d_j J_j in
the plane have the one-dimensional null space spanned by::

    n = (g_2 x g_3, g_3 x g_1, g_1 x g_2) / |.|,   sum_j n_j g_j = 0   (Cramer's rule)

(a x b = a_x b_y - a_y b_x), so a torque p n added to the law's command moves nothing while
the three motors are as believed: an internal preload (the anti-backlash practice of
redundantly actuated parallel manipulators). Theorem 1's W' is untouched in the controller's
model (L_g V p n = w^T J^T D n p = 0: the law's V, a, beta, the adaptation and the detector's
predicted force are those of the command without it, to rounding).

**What it buys the detector.** When motor i stops delivering (off, or stuck at the torque of
the fault's sample), its share n_i p(t) goes missing with the rest of its command: a loss
J_i n_i p(t) (|J_i| |n_i| |p| [N]) whatever the law commands, along motor i's own row, which
is the hypothesis "motor i lost torque" of :mod:`clfadapt.taskspace.fault_detect` (an
unknown eps along J_i holds it: the hypotheses already include the probe, and the predicted
force includes it exactly, since J^T D n = 0). A square wave p(t) = +a, -a (half a period
each, :func:`square`) makes a stuck motor visible within half a period: it holds the level of
the fault's sample and misses the next change, 2 a |n_i| in torque.

**The amplitude.** The loss clears the static test's thresholds of the other rows when
a |n_i| |J_i x n_j| > thr_j (n_j here the unit row j) for both j != i; thresholds through
encoders and the filter on the whole robot are 0.55-0.65 N while tracking. The motors' limit
bounds it: the probe only takes the headroom the law's command leaves,
|tau_j + p n_j| <= limit for every j (:func:`clamp`), so the probe never clips a command the
law made (a clipped probe would leave the null space) and is off on a sample where the law
itself asks beyond the limit. The trade-off: a larger a finds a fault sooner and on more of
the path, but takes torque the law may need (the samples where the headroom is smaller than
a see a smaller probe), and its leak under model error grows with it.

**Under model error.** The plant's actuation differs from the model's (here: the loop
closure's soft constraints and the joint friction, not the kinematics, which ``--model-error``
leaves exact): the probe then moves the task by |J_true^T n - J^T n| |p|, a matched bounded
disturbance that the robust term's delta box and the detector's floor must hold. Measured on
the manipulator (200 states within 3 cm of home at up to 0.1 m/s, a command of up to 0.1 N m
per motor, mj_forward with and without 0.4 n): |M (a_probe - a_0)| at most 1.2e-3 N without
joint friction (the soft loop closure) and 0.015 N with it (MuJoCo's dry friction is a
constraint that the preload's joint torques load): 0.038 N per N m. The detector is told
(:data:`PROBE_LEAK`): its floor grows by PROBE_LEAK a (``tests/test_detect_probe.py``
re-measures the bound).

**Off** once fewer than three motors are believed healthy (no null space: the remaining two
rows span the plane), and before the first command (no J yet).
"""

from __future__ import annotations

import math

from clfadapt.errors import ConfigurationError

__all__ = ["PROBE_FREQ", "PROBE_LEAK", "clamp", "null_vector", "parse_probe", "square"]

PROBE_LEAK: float = 0.05
"""[N per N m] the bound on the task force the probe leaks into the plant per unit of its
amplitude (module docstring, "Under model error": measured 0.038 on the manipulator): the
detector's floor grows by PROBE_LEAK a."""

PROBE_FREQ: float = 10.0
"""[Hz] the default probe frequency: half a period of 50 ms, so that a stuck motor's missed
change comes within 50 ms of the fault, and each level lasts two of the detector filter's
settling times (25 ms) plus its persistence (10 ms)."""


def parse_probe(spec: str | tuple[float, ...] | None, dt: float = 1e-3,
                ) -> tuple[float, float] | None:
    """``AMP[,FREQ]`` -> (amplitude [N m], frequency [Hz]); None for None. ConfigurationError
    for a non-positive amplitude, or a frequency beyond a level per control sample
    (f <= 1 / (2 dt): the square wave needs a sample on each level)."""
    if spec is None:
        return None
    if isinstance(spec, str):
        try:
            vals = tuple(float(v) for v in spec.split(","))
        except ValueError:
            raise ConfigurationError(f"--detect-probe AMP[,FREQ]: not numbers: {spec!r}") \
                from None
    else:
        vals = tuple(float(v) for v in spec)
    if len(vals) == 1:
        vals = (vals[0], PROBE_FREQ)
    if len(vals) != 2:
        raise ConfigurationError(f"--detect-probe AMP[,FREQ] takes one or two numbers, got "
                                 f"{len(vals)}")
    a, f = vals
    if not (math.isfinite(a) and a > 0.0):
        raise ConfigurationError(f"--detect-probe: the amplitude must be a positive torque "
                                 f"[N m], got {a:g}")
    if not (math.isfinite(f) and 0.0 < f <= 0.5 / dt):
        raise ConfigurationError(f"--detect-probe: the frequency must be in (0, {0.5 / dt:g}] "
                                 f"Hz (a square wave needs a control sample on each level at "
                                 f"dt = {dt:g} s), got {f:g}")
    return a, f


def square(n: int, dt: float, amp: float, freq: float) -> float:
    """The probe's level at sample n (t = n dt): +amp on the first half of each period, -amp
    on the second [N m]."""
    return amp if int(2.0 * freq * n * dt + 1e-9) % 2 == 0 else -amp


def null_vector(J: list[list[float]], eff: list[float] | None) -> list[float] | None:
    """The unit null vector n (k,) of the believed actuation map: sum_j eff_j n_j J_j = 0,
    on the first three motors believed healthy (eff_j != 0; the rest 0), sign such that
    sum n >= 0; None where fewer than three are healthy or the three rows are degenerate."""
    k = len(J)
    idx = [j for j in range(k) if eff is None or eff[j] != 0.0][:3]
    if len(idx) < 3:
        return None
    g = [(J[j][0] * (1.0 if eff is None else eff[j]),
          J[j][1] * (1.0 if eff is None else eff[j])) for j in idx]
    c = [g[1][0] * g[2][1] - g[1][1] * g[2][0],
         g[2][0] * g[0][1] - g[2][1] * g[0][0],
         g[0][0] * g[1][1] - g[0][1] * g[1][0]]
    s = math.sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
    if not s > 0.0:
        return None
    if c[0] + c[1] + c[2] < 0.0:
        s = -s
    out = [0.0] * k
    for j, v in zip(idx, c, strict=True):
        out[j] = v / s
    return out


def clamp(p: float, tau: list[float], n: list[float], limit: float | None) -> float:
    """The probe level p [N m] within the headroom the command ``tau`` (k,) leaves:
    the p' nearest p with |tau_j + p' n_j| <= limit (1 - 1e-9) for every j (strictly inside,
    so that rounding never makes a probed command count as clipped); 0 where the command
    itself is beyond that on a probed motor (no p' of either sign helps). No limit: p."""
    if limit is None:
        return p
    limit *= 1.0 - 1e-9  # strictly inside: tau_j + p n_j rounds to at most the limit
    lo, hi = -math.inf, math.inf
    for u, v in zip(tau, n, strict=True):
        if v == 0.0:
            continue
        a, b = (-limit - u) / v, (limit - u) / v
        if a > b:
            a, b = b, a
        if a > lo:
            lo = a
        if b < hi:
            hi = b
    if not (lo <= 0.0 <= hi):
        return 0.0
    return hi if p > hi else (lo if p < lo else p)
