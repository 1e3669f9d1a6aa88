"""The fault-aware controller: the post-fault law, its knowledge of the faults, its events.

It is a :class:`~clfadapt.taskspace.fault_tolerant.FaultTolerantController` whose health (D, s)
changes during a run:

- ``known``: it is given the fault schedule and is told of each fault at its time T: from the
  first sample t_i >= T it uses d_j = 0 (off), G (gain), or d_j = 0 with s_j = its own command
  of the previous sample, clamped to the motors' limit (stuck: that is what the motor holds).
- ``detect``: it starts healthy and runs the residual detector
  (:mod:`clfadapt.taskspace.fault_detect`) on what it sees. A motor it isolates is treated as
  off from then on (d_j = 0, s_j = 0): a dead or weakened motor is then modelled exactly; a
  stuck one leaves its held torque as an unmodelled input.

**It re-tests what it believes** (``detect``). With motor i believed off the law commands it
nothing, so "motor i off" and "motor i healthy" predict the same force: the isolation is no
longer tested by the data, and a residual that then implicates another motor j (``persist``
samples in a row, as any declaration) says, under the single-fault hypotheses {motor m off}, "j
failed instead of i". Where isolating j would leave fewer than two healthy motors (condition
(8)), the supervisor *swaps*: motor i is taken back (a ``reversed`` event, d_i = 1 again),
motor j is isolated (``detected``), and the detector's windows restart
(:meth:`~clfadapt.taskspace.fault_detect.ResidualDetector.restart`: the change test compares no
residual of the old belief with one of the new). It refuses (a ``not-isolated`` event, once per
motor, the belief kept) where the two motors left would have parallel rows (cond(D J) = inf),
or where the motor declared was taken back before: the data cleared it once, and now contradict
the belief that replaced it, so no single-motor belief fits the whole run (the detector's
assumptions fail there). It then keeps the belief it has *from then on* (every later
declaration refused, one event per motor) rather than go back to a belief the data refuted, or
on to one that a residual of that same failure suggests. So a motor taken back is never
isolated again, there are at most k - 1 swaps, and a residual that contradicts every belief
cannot make it oscillate. (The whole robot on ``lissajous:0.02,0.02,0.5,1``, motor 1 off at 5
s: motor 2 at 5.130 s, swapped for motor 1 at 5.149 s; at 6.125 s a static residual of 0.44 N
along row 2, which the healthy run has too at that time (ratio to its bound up to 1.08 there),
declares motor 2 again, refused: 0.144 mm RMS over 6-20 s. Swapping back there ran the arm on
one motor: 41 mm RMS.) With more than three motors the one taken back is the most recent
isolation that may be. A run without a swap is the same, bit for bit, as before this rule.

**Which belief the residual fits** (through the estimator). Where the motor j taken back is
declared again while motor i (which replaced it) is believed off, the two beliefs differ in
one term: with j believed healthy the law commands it u_j and the model predicts J_j u_j of
it (u_j clamped to the motors' known limit, as the filter's prediction), with j off nothing.
The residual the held belief leaves is r = M d^; the one the first belief would leave, for
the same commands, is r + J_j u_j. If j did fail, r is about -J_j u_j
and r + J_j u_j a healthy excursion; if it did not, r is the excursion and r + J_j u_j about
J_j u_j. So where |r + J_j u_j| < :data:`SWAP_BACK_FIT` |r|, the first belief comes back (i
taken back, j isolated), and the belief is frozen from then on either way (at most k swaps).
Measured: the whole robot on ``lissajous:0.02,0.02,0.5,1``, motor 3 off at 5 s, with
``--governor``, without the detector's frozen-set test (``iso_emptied``; with it motor 3 is
isolated at +202 ms and nothing is swapped): motor 3 isolated at 6.421 s, swapped for motor 2
at 8.612 s, declared again at 8.851 s; refused, the arm ran on one healthy motor (33 mm RMS
over 6-20 s); with this test motor 3 comes back. In the case above (motor 2 declared again
at 6.125 s, wrongly) the residual with motor 2 off would be larger, and the belief is kept as
before.

It keeps its own clock: the loops call the law once per control sample at t_n = n dt, so the
n-th call is at t = n dt (call :meth:`reset` to reuse one for another run). It records
events (:class:`FaultEvent`): when it is told, when it detects, and when cond(D J) crosses
:data:`~clfadapt.taskspace.fault_tolerant.HEALTHY_COND_WARN` (a warning, with hysteresis: it
clears below 0.9 of it). It runs on floats (the :class:`FloatKernel` protocol).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, NamedTuple

from clfadapt.errors import ConfigurationError
from clfadapt.sim.faults import FaultKind, FaultMode, MotorFault, parse_fault_mode
from clfadapt.taskspace.fault_detect import DETECT_C_BOUND, ResidualDetector
from clfadapt.taskspace.fault_tolerant import (
    HEALTHY_COND_WARN,
    FaultTolerantController,
    effective_cond,
)
from clfadapt.taskspace.preload import PROBE_FREQ, PROBE_LEAK, clamp, null_vector, square

__all__ = ["SWAP_BACK_FIT", "FaultAwareController", "FaultEvent"]

SWAP_BACK_FIT: float = 0.5
"""Where a motor taken back is declared again (module docstring, "which belief the residual
fits"): the first belief comes back when the residual it would have left is under this share
of the one the belief held leaves. A half: the two differ by J_j u_j, the command of the
motor in question, so the belief that is wrong leaves a residual of about |J_j u_j| and the
right one a healthy excursion; measured on the whole robot (encoders, the filter, 20% model
error, 0.5 kg, 0.5 N m): the right belief left 0.1-0.3 of the other's residual."""


class FaultEvent(NamedTuple):
    """Something the controller learnt or warns about."""

    t: float  # sim time [s]
    kind: str  # "told", "detected", "reversed", "not-isolated", "cond-warning", "cond-clear"
    motor: int  # 1-based motor (0: none in particular)
    message: str


@dataclass
class FaultAwareController(FaultTolerantController):
    """Args (beyond :class:`FaultTolerantController`'s):
        dt: the control period [s] (its clock and the detector's difference quotient).
        residual_source: where the detector's residual comes from: None = the difference
            quotient of the velocity it sees; an object with ``residual()`` -> (rx, ry) [N]
            (the state estimator's M d^, :class:`~clfadapt.sim.estimator_stage.EstimatorStage`).
        mode: ``known`` or ``detect``.
        faults: the schedule it is told of (``known``; ignored by ``detect``).
        limit: the motors' per-motor limit [N m] (a known stuck torque is clamped to it).
        cond_warn: cond(D J) above which it warns [-].
        detector: the residual detector (``detect``); default one for dt, N and ``c_bound``.
        c_bound: the detector's assumed bound on |C|_F [N s/m] (its default detector's
            thresholds; the run layer passes the scenario's ``chat_bound``, the same
            assumption the projection guard makes).
        payload_bound: the detector's bound on a payload the model lacks [kg]
            (:class:`~clfadapt.taskspace.fault_detect.ResidualDetector`); 0 = none.
        probe_amp: the internal preload's amplitude a [N m] (:mod:`clfadapt.taskspace.
            preload`: a square wave +-a along the null vector of J^T D, added to the law's
            command within the motors' headroom, off below three healthy motors); 0 = none
            (every number as without it, bit for bit).
        probe_freq: its frequency [Hz].
    """

    dt: float = 1e-3
    mode: Any = "known"
    faults: tuple[MotorFault, ...] = ()
    limit: float | None = None
    cond_warn: float = HEALTHY_COND_WARN
    detector: ResidualDetector | None = None
    c_bound: float = DETECT_C_BOUND
    payload_bound: float = 0.0
    residual_source: Any = None
    probe_amp: float = 0.0
    probe_freq: float = PROBE_FREQ
    events: list[FaultEvent] = field(default_factory=list)

    def __post_init__(self) -> None:
        super().__post_init__()
        self.mode = parse_fault_mode(self.mode)
        if self.mode is FaultMode.NONE:
            raise ConfigurationError("fault mode none needs no fault-aware controller")
        if not self.dt > 0.0:
            raise ConfigurationError(f"dt must be positive, got {self.dt}")
        if not (math.isfinite(self.probe_amp) and self.probe_amp >= 0.0):
            raise ConfigurationError(f"the probe's amplitude must be a non-negative torque "
                                     f"[N m], got {self.probe_amp:g}")
        self.probe_level = 0.0  # [N m] the probe's last level (0: off)
        if self.mode is FaultMode.DETECT and self.detector is None:
            fc = () if self.friction is None else tuple(self.friction._coulomb)
            if not (math.isfinite(self.c_bound) and self.c_bound > 0.0):
                raise ConfigurationError(
                    f"the detector's bound on |C|_F must be positive, got {self.c_bound:g}")
            if not (math.isfinite(self.payload_bound) and self.payload_bound >= 0.0):
                raise ConfigurationError(f"the detector's payload bound must be a "
                                         f"non-negative mass, got {self.payload_bound:g}")
            self.detector = ResidualDetector(self.dt, (self._N1, self._N2), coulomb=fc,
                                             c_bound=float(self.c_bound),
                                             payload_bound=float(self.payload_bound))
        if self.probe_amp > 0.0 and self.detector is not None:  # its leak, in the floor
            self.detector = replace(self.detector, floor=self.detector.floor
                                    + PROBE_LEAK * self.probe_amp)
        self.reset()

    def reset(self) -> None:
        """Back to sample 0, healthy, no events (a fresh detector state)."""
        self._n = 0
        self._pending = sorted(self.faults, key=lambda f: f.t) if self.mode is FaultMode.KNOWN \
            else []
        self._k: int | None = None
        self._last_cmd: list[float] | None = None
        self._last_r: tuple[float, float] | None = None  # the residual of this sample [N]
        self._warned = False
        self._refused: set[int] = set()
        self._taken_back: dict[int, float] = {}  # motor (0-based): when [s]
        self._kept: float | None = None  # when the belief was frozen [s]
        # detect: the injected faults it reports the detectability of (it does not act on
        # them): a motor off or weakened, at its first sample
        self._watch = [] if self.mode is not FaultMode.DETECT else sorted(
            (f for f in self.faults if f.kind is not FaultKind.STUCK), key=lambda f: f.t)
        self.detectability: list[tuple[float, int, float, float, int]] = []
        # the same faults, until their lost force first leaves the other rows' static
        # thresholds (or the motor is isolated): (fault, [t_fault, motor, t_cross, n])
        # (a stuck motor too: its loss is the command less the torque it holds, run[2])
        self._cross = [(f, [f.t, f.motor, math.nan, 0], [math.nan, 0, math.nan])
                       for f in (sorted(self.faults, key=lambda f: f.t)
                                 if self.mode is FaultMode.DETECT else [])]
        self.loss_crossing: list[list[float]] = [c for _, c, _ in self._cross]
        self.events = []
        self.set_health(None, None)
        if self.detector is not None:
            self.detector = self.detector.fresh()

    # -- what it learns -----------------------------------------------------------------
    def _health_lists(self, k: int) -> tuple[list[float], list[float]]:
        eff = list(self._eff) if self._eff is not None else [1.0] * k
        st = list(self._stuck) if self._stuck is not None else [0.0] * k
        return eff, st

    def _told(self, t: float, k: int) -> None:
        eff, st = self._health_lists(k)
        while self._pending and t >= self._pending[0].t:
            f = self._pending.pop(0)
            j = f.index
            if j >= k:
                raise ConfigurationError(f"fault {f.spec()}: no motor {f.motor} (1..{k})")
            if f.kind is FaultKind.STUCK:
                held = 0.0 if self._last_cmd is None else self._last_cmd[j]
                if self.limit is not None:
                    held = min(max(held, -self.limit), self.limit)
                eff[j], st[j] = 0.0, held
                what = f"stuck at {held:.4g} N m"
            elif f.kind is FaultKind.OFF:
                eff[j], st[j] = 0.0, 0.0
                what = "off"
            else:
                eff[j], st[j] = f.gain, 0.0
                what = f"gain {f.gain:g}"
            self.events.append(FaultEvent(t, "told", f.motor,
                                          f"controller told: motor {f.motor} {what}"))
        self.set_health(eff, st)

    def _isolate(self, t: float, j: int, k: int) -> None:
        eff, st = self._health_lists(k)
        eff[j], st[j] = 0.0, 0.0
        self.set_health(eff, st)
        self.events.append(FaultEvent(t, "detected", j + 1,
                                      f"detector: motor {j + 1} isolated, treated as off"))

    def _refuse(self, t: float, j: int, why: str) -> None:
        """A declaration of motor j (0-based) the supervisor does not act on: one
        ``not-isolated`` event per motor."""
        if j not in self._refused:
            self._refused.add(j)
            self.events.append(FaultEvent(
                t, "not-isolated", j + 1,
                f"detector: motor {j + 1} inconsistent, not isolated: {why}"))

    def _decide(self, t: float, j: int, J: list[list[float]], excl: list[bool]) -> None:
        """What a declaration of motor j (0-based) at t [s] does, ``excl`` the motors believed
        off: isolate it while two healthy motors remain, else swap it for the motor believed
        off, or refuse (module docstring)."""
        k = len(J)
        if self._kept is not None:
            self._refuse(t, j, f"the belief is kept since {self._kept:.3f} s, when the data "
                         "contradicted every belief held")
            return
        if j in self._taken_back:  # cleared by the data once: the data contradict both
            self._kept = t
            i = self._swapped_back(j, J, excl)
            if i is not None:  # the first belief fits the residual: it comes back, frozen
                self._swap(t, i, j, k, f"detector: motor {i + 1} taken back: with it "
                           f"believed off the data implicate motor {j + 1} again, and the "
                           f"residual with motor {j + 1} off is under {SWAP_BACK_FIT:g} of "
                           "the one with it on; the belief is kept from now on")
                return
            self._refuse(t, j, f"motor {j + 1} was taken back at "
                         f"{self._taken_back[j]:.3f} s, so the data have contradicted every "
                         "belief held; the belief is kept from now on")
            return
        if sum(1 for e in excl if not e) > 2:
            self._isolate(t, j, k)
            return
        why = "the law needs two healthy motors (condition (8))"
        order = [e.motor - 1 for e in reversed(self.events) if e.kind == "detected"]
        cands = [i for i in dict.fromkeys(order) if 0 <= i < k and excl[i]]
        back = None
        for i in cands:
            eff, _ = self._health_lists(k)
            eff[i], eff[j] = 1.0, 0.0
            if not effective_cond(J, eff) < 1e8:
                left = " and ".join(str(m + 1) for m in range(k) if eff[m] != 0.0)
                why = (f"taking motor {i + 1} back for it would leave motors {left}, whose "
                       "rows are parallel (condition (8))")
                continue
            back = i
            break
        if back is None:
            self._refuse(t, j, why)
            return
        i = back
        since = next(e.t for e in reversed(self.events) if e.kind == "detected"
                     and e.motor == i + 1)
        self._taken_back[i] = t
        self._swap(t, i, j, k, f"detector: motor {i + 1} taken back (isolated at "
                   f"{since:.3f} s): with it believed off the data implicate motor {j + 1}, "
                   "which failed instead")

    def _swap(self, t: float, i: int, j: int, k: int, why: str) -> None:
        """Motor i (0-based) believed healthy again (a ``reversed`` event), motor j isolated,
        the detector's windows restarted."""
        eff, st = self._health_lists(k)
        eff[i], st[i] = 1.0, 0.0
        self.set_health(eff, st)
        self.events.append(FaultEvent(t, "reversed", i + 1, why))
        self._isolate(t, j, k)
        if self.detector is not None:
            self.detector.restart()

    def _swapped_back(self, j: int, J: list[list[float]], excl: list[bool]) -> int | None:
        """When the motor j (0-based) taken back once is declared again: the motor that
        replaced it, if the residual says j off fits better (module docstring, "which belief
        the residual fits"); None to keep the belief held. Only through the estimator (its
        residual M d^ is at hand); the difference-quotient path keeps the belief."""
        src, cmd, r = self.residual_source, self._last_cmd, self._last_r
        if src is None or cmd is None or r is None:
            return None
        at = self._taken_back[j]
        repl = [e.motor - 1 for e in self.events if e.kind == "detected" and e.t == at]
        if len(repl) != 1 or not (0 <= repl[0] < len(excl)) or not excl[repl[0]]:
            return None
        rx, ry = r  # this sample's, as the detector saw it
        jx, jy = J[j]
        u, lim = cmd[j], self.limit  # what the model predicts it delivers: clamped
        if lim is not None:
            u = lim if u > lim else (-lim if u < -lim else u)
        ax, ay = rx + jx * u, ry + jy * u  # the residual had motor j been off
        if math.hypot(ax, ay) < SWAP_BACK_FIT * math.hypot(rx, ry):
            return repl[0]
        return None

    # -- the law --------------------------------------------------------------------------
    def track_floats(
        self, x1x: float, x1y: float, x2x: float, x2y: float, vdx: float, vdy: float,
        adx: float, ady: float, M: list[list[float]], J: list[list[float]], bias: list[float],
        c11: float, c12: float, c21: float, c22: float,
    ) -> tuple[list[float], float, float, float, float, float, float, float, bool]:
        """One control sample: learn (told / detect), then the one law (regulation or
        tracking, :mod:`clfadapt.taskspace.law`), then the cond(D J) check and the
        detector's prediction for the next sample.

        The detector works in true coordinates: its velocity is xdot = X2 + xdot_d (the
        regressor of C), its prediction F_pred = J^T (D tau + s) - bias - J^T f_nom - Chat xdot
        of M xdd, so regulation (xdot_d = 0) and tracking share it."""
        n = self._n
        self._n = n + 1
        t = n * self.dt
        k = len(J)
        if self._pending and t >= self._pending[0].t:
            self._told(t, k)
        det = self.detector
        ux = x2x + vdx
        uy = x2y + vdy
        if det is not None:
            eff = self._eff
            excl = [False] * k if eff is None else [e == 0.0 for e in eff]
            src = self.residual_source
            if src is None:  # the difference quotient of what it sees
                j = det.check(t, ux, uy, excl)
            else:  # M d^ of the state estimator (clfadapt.sim.estimator_stage)
                rx, ry = src.residual()
                self._last_r = (rx, ry)
                j = det.check_residual(t, rx, ry, ux, uy, excl,
                                       src.acceleration() if det.payload_bound > 0.0 else None)
            if self._cross:
                self._crossing(t, det, excl)
            if j is not None:
                self._decide(t, j, J, excl)
        out = super().track_floats(x1x, x1y, x2x, x2y, vdx, vdy, adx, ady, M, J, bias,
                                   c11, c12, c21, c22)
        tau = out[0]
        eff = self._eff
        if self.probe_amp > 0.0:  # the internal preload (taskspace/preload.py)
            tau = self._probe(n, tau, J, eff)
            out = (tau, *out[1:])
        if eff is not None:
            self._cond_event(t, effective_cond(J, eff))
        if self._watch and t >= self._watch[0].t and det is not None:
            self._detectability(t, tau, J, det)
        if det is not None:
            fx = fy = 0.0  # through the estimator: its residual has F_pred already
            if self.residual_source is None:  # the motors deliver the command clamped
                lim = self.limit  # to their known limit
                fx, fy = self.predicted_force(
                    tau if lim is None else [lim if u > lim else (-lim if u < -lim else u)
                                             for u in tau], c11, c12, c21, c22)
            det.store(M, J, fx, fy, ux, uy, (c11, c12, c21, c22), self.last_mismatch)
        self._last_cmd = tau
        return out

    def _probe(self, n: int, tau: list[float], J: list[list[float]],
               eff: list[float] | None) -> list[float]:
        """The command tau (k,) [N m] plus the probe's level at sample n along the null
        vector of J^T D, within the motors' headroom (:mod:`clfadapt.taskspace.preload`); tau
        itself below three healthy motors. The level applied is kept in ``probe_level``."""
        nv = null_vector(J, eff)
        if nv is None:
            self.probe_level = 0.0
            return tau
        p = clamp(square(n, self.dt, self.probe_amp, self.probe_freq), tau, nv, self.limit)
        self.probe_level = p
        if p == 0.0:
            return tau
        return [u + p * v for u, v in zip(tau, nv, strict=True)]

    def _cond_event(self, t: float, c: float) -> None:
        """cond(D J) = c [-] at t [s]: a warning above ``cond_warn``, cleared below 0.9 of
        it (hysteresis; the compiled step hands it the c it computed, the same bits)."""
        if not self._warned and c > self.cond_warn:
            self._warned = True
            self.events.append(FaultEvent(
                t, "cond-warning", 0, f"healthy Jacobian near singular: cond(D J) = "
                f"{c:.3g} > {self.cond_warn:g}; the healthy motors are near their limit"))
        elif self._warned and c < 0.9 * self.cond_warn:
            self._warned = False
            self.events.append(FaultEvent(t, "cond-clear", 0,
                                          f"healthy Jacobian well conditioned again: "
                                          f"cond(D J) = {c:.3g}"))

    def _detectability(self, t: float, tau: list[float], J: list[list[float]],
                       det: ResidualDetector) -> None:
        """For each injected fault starting at this sample (reporting only: the supervisor
        does not know of it): the jump it makes in the residual, (1 - G) |tau_j| |J_j| with
        this sample's command, against the change test's :meth:`~clfadapt.taskspace.
        fault_detect.ResidualDetector.needed_jump` along its row."""
        while self._watch and t >= self._watch[0].t:
            f = self._watch.pop(0)
            j = f.index
            if j >= len(J):
                continue
            g = 0.0 if f.kind is FaultKind.OFF else f.gain
            jx, jy = J[j]
            lost = (1.0 - g) * abs(tau[j]) * math.sqrt(jx * jx + jy * jy)
            self.detectability.append((t, f.motor, lost, det.needed_jump(j),
                                       det.bound_samples))

    def _crossing(self, t: float, det: ResidualDetector, excl: list[bool]) -> None:
        """For each injected fault still watched (reporting only): whether the force it takes
        from the task at the step this residual covers, (1 - g) u_j J_j (u_j the previous
        sample's command, clamped to the known limit; for a stuck motor (u_j - s_j) J_j, s_j
        the torque it holds: its command of the last step before T, clamped), has, across
        every other row i, a
        component above that row's static threshold at this sample
        (:attr:`~clfadapt.taskspace.fault_detect.ResidualDetector.last_static_thr`). Its
        crossing is the first sample of the first ``persist`` consecutive such samples
        (module docstring of :mod:`~clfadapt.taskspace.fault_detect`, "A loss that
        grows"); a motor isolated first is watched no more."""
        cmd, thr, J = self._last_cmd, det.last_static_thr, det._last_J
        if cmd is None or len(thr) != len(J) or not J:
            return
        keep = []
        for f, c, run in self._cross:
            j = f.index
            if t - self.dt < f.t - 1e-9 or j >= len(J):  # the step still before the fault
                if f.kind is FaultKind.STUCK and t >= f.t - 1e-9 and j < len(J):
                    u, lim = cmd[j], self.limit  # the last step before T: what it holds
                    run[2] = u if lim is None else max(-lim, min(lim, u))
                keep.append((f, c, run))
                continue
            if excl[j]:
                continue
            u, lim = cmd[j], self.limit
            if lim is not None:  # what the model predicts it delivers: clamped
                u = max(-lim, min(lim, u))
            if f.kind is FaultKind.STUCK:  # the command less what it holds
                u -= 0.0 if math.isnan(run[2]) else run[2]
                g = 0.0
            else:
                g = 0.0 if f.kind is FaultKind.OFF else f.gain
            lx, ly = (1.0 - g) * u * J[j][0], (1.0 - g) * u * J[j][1]
            if all(abs(lx * iy - ly * ix) / math.hypot(ix, iy) > thr[i]
                   for i, (ix, iy) in enumerate(J) if i != j):
                if run[1] == 0:
                    run[0] = t
                run[1] += 1
                if run[1] >= det.persist:
                    c[2], c[3] = run[0], det.bound_samples
                    continue
            else:
                run[1] = 0
            keep.append((f, c, run))
        self._cross = keep

    # -- what it reports -----------------------------------------------------------------
    def detections(self) -> list[tuple[float, int]]:
        """(t [s], 1-based motor) of every isolation (a swap's included; a declaration the
        supervisor refused is none: the detector's own list is ``detector.declared``)."""
        return [(e.t, e.motor) for e in self.events if e.kind == "detected"]

    def reversals(self) -> list[tuple[float, int]]:
        """(t [s], 1-based motor) of every motor taken back (module docstring)."""
        return [(e.t, e.motor) for e in self.events if e.kind == "reversed"]
