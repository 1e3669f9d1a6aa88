"""Motor faults and torque limits: the specs, and the actuator stage that delivers them.

A fault is one of (``--fault SPEC`` on ``sims/paper.py``, repeatable)::

    motorK:off@T        from sim time T [s] on, motor K (1..k) gives zero torque
    motorK:stuck@T      motor K holds the torque it delivered over the last step before T
                        (0 when T falls on the first sample)
    motorK:gain=G@T     loss of effectiveness: motor K delivers G * command, G in [0, 1]

The joint of a failed motor keeps its friction and armature: only the motor's torque changes
(the MJCF is untouched). A fault starts at the first sample t_i = i dt >= T (the loops run on
an exact sample grid). One fault per motor.

:class:`MotorStage` is the actuators stage (:class:`clfadapt.sim.stages.Actuator`): it turns
the commanded torques into the delivered ones (faults first, then the per-motor limit
``|tau_j| <= B``, ``min(max(tau, -B), B)``, the clamp MuJoCo applies to a ``ctrllimited``
actuator), keeps the commanded torques of every sample when asked (cheap: one list append a
step), and the loop logs the delivered ones. With no fault and no limit there is no stage at
all: the default loop does no extra work.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from enum import Enum

import numpy as np

from clfadapt.errors import ConfigurationError
from clfadapt.sim.stages import Actuator

__all__ = [
    "INFEASIBLE_SHARE",
    "INFEASIBLE_WINDOW",
    "FaultKind",
    "FaultMode",
    "MotorFault",
    "MotorStage",
    "health_series",
    "infeasible_spans",
    "parse_fault",
    "parse_fault_mode",
    "parse_faults",
    "parse_torque_limit",
]


class FaultKind(Enum):
    """What a failed motor delivers."""

    OFF = "off"  # zero torque
    STUCK = "stuck"  # the torque of the last step before T, for ever
    GAIN = "gain"  # G * command


class FaultMode(Enum):
    """What the controller knows about the faults."""

    NONE = "none"  # not told: the healthy law keeps commanding every motor
    KNOWN = "known"  # told at the fault time (kind, motor, G; a stuck torque is its own command)
    DETECT = "detect"  # finds the fault from its own residual (clfadapt.taskspace.fault_detect)


@dataclass(frozen=True)
class MotorFault:
    """One motor fault.

    Attributes:
        motor: the motor, 1-based (motor_1 .. motor_k; row K of J).
        kind: off, stuck or gain.
        t: sim time [s] from which it acts (>= 0).
        gain: the effectiveness G in [0, 1] of a ``gain`` fault (0 for off, nan for stuck).
    """

    motor: int
    kind: FaultKind
    t: float
    gain: float = 0.0

    @property
    def index(self) -> int:
        """0-based row of J."""
        return self.motor - 1

    def spec(self) -> str:
        """The spec this fault was parsed from (normalised)."""
        what = f"gain={self.gain:g}" if self.kind is FaultKind.GAIN else self.kind.value
        return f"motor{self.motor}:{what}@{self.t:g}"


_SPEC = re.compile(r"^motor(\d+):(off|stuck|gain=([^@]*))@(.*)$")


def parse_fault(spec: str, k: int = 3) -> MotorFault:
    """``motorK:off@T``, ``motorK:stuck@T`` or ``motorK:gain=G@T`` -> MotorFault.

    Raises:
        ConfigurationError: malformed spec, motor outside 1..k, T negative or not finite,
            G outside [0, 1].
    """
    m = _SPEC.match(spec.strip())
    if m is None:
        raise ConfigurationError(
            f"malformed fault {spec!r}: expected motorK:off@T, motorK:stuck@T or "
            "motorK:gain=G@T"
        )
    motor = int(m.group(1))
    if not 1 <= motor <= k:
        raise ConfigurationError(f"fault {spec!r}: no motor {motor} (the plant has motors 1..{k})")
    try:
        t = float(m.group(4))
    except ValueError:
        raise ConfigurationError(f"fault {spec!r}: malformed time {m.group(4)!r}") from None
    if not math.isfinite(t) or t < 0.0:
        raise ConfigurationError(f"fault {spec!r}: the time must be >= 0 s, got {m.group(4)}")
    word = m.group(2)
    if word.startswith("gain"):
        try:
            g = float(m.group(3))
        except ValueError:
            raise ConfigurationError(f"fault {spec!r}: malformed gain {m.group(3)!r}") from None
        if not 0.0 <= g <= 1.0:
            raise ConfigurationError(
                f"fault {spec!r}: the gain must be in [0, 1], got {m.group(3)}")
        return MotorFault(motor, FaultKind.GAIN, t, g)
    if word == "off":
        return MotorFault(motor, FaultKind.OFF, t, 0.0)
    return MotorFault(motor, FaultKind.STUCK, t, math.nan)


def parse_faults(specs: list[str] | tuple[str, ...] | None, k: int = 3) -> tuple[MotorFault, ...]:
    """Several specs; also rejects two faults on one motor. Sorted by time, then motor."""
    faults = [parse_fault(s, k) for s in (specs or ())]
    seen: set[int] = set()
    for f in faults:
        if f.motor in seen:
            raise ConfigurationError(f"motor {f.motor} has two faults (one per motor)")
        seen.add(f.motor)
    return tuple(sorted(faults, key=lambda f: (f.t, f.motor)))


def parse_fault_mode(name: str | FaultMode) -> FaultMode:
    """none, known or detect."""
    if isinstance(name, FaultMode):
        return name
    try:
        return FaultMode(name)
    except ValueError:
        raise ConfigurationError(
            f"unknown fault mode {name!r} (choose from none, known, detect)"
        ) from None


def parse_torque_limit(value: float | None) -> float | None:
    """A per-motor limit B [N m]: None, or positive and finite."""
    if value is None:
        return None
    b = float(value)
    if not (math.isfinite(b) and b > 0.0):
        raise ConfigurationError(f"torque limit must be positive [N m], got {value:g}")
    return b


class MotorStage(Actuator):
    """The motors: faults, then the per-motor limit; delivered torques (k,) [N m].

    Args:
        k: number of motors.
        faults: the faults (at most one per motor).
        limit: per-motor limit B [N m]; None = unlimited.
        keep_commands: keep the commanded tau (``commanded()``, the npz's ``tau_cmd``).
        keep_every: keep it at every N-th sample only (and the latest): what a log of
            every N-th sample (``--log-every``) holds.
    """

    def __init__(self, k: int, faults: tuple[MotorFault, ...] = (), limit: float | None = None,
                 keep_commands: bool = True, keep_every: int = 1) -> None:
        if not (isinstance(keep_every, int) and keep_every >= 1):
            raise ConfigurationError(f"keep_every must be an integer >= 1, got {keep_every!r}")
        for f in faults:
            if not 1 <= f.motor <= k:
                raise ConfigurationError(f"fault {f.spec()}: no motor {f.motor} (1..{k})")
        self.k = k
        self.faults = tuple(faults)
        self.limit = limit
        self._pending = sorted(self.faults, key=lambda f: f.t)
        self._active: list[tuple[int, FaultKind, float]] = []  # (index, kind, gain or held)
        self._last = [0.0] * k  # delivered over the previous step
        # the kept commands: tuples (deliver), or one (n, k) array (absorb on a fresh stage)
        self._cmds: list[tuple[float, ...]] | np.ndarray | None = [] if keep_commands else None
        self.keep_every = keep_every
        self._latest: tuple[float, ...] | None = None
        self.n_commands = 0  # commands delivered, and how many asked beyond the limit
        self.n_over = 0
        self._over = bytearray()  # per command: 1 where it asked some motor beyond the limit

    def deliver(self, t: float, tau: list[float]) -> list[float]:
        if self._cmds is not None:
            cmd = tuple(tau)
            if self.n_commands % self.keep_every == 0:
                if type(self._cmds) is np.ndarray:  # after an absorb: rows again
                    self._cmds = list(map(tuple, self._cmds.tolist()))
                self._cmds.append(cmd)
            self._latest = cmd
        self.n_commands += 1
        lim = self.limit
        if lim is not None:
            over = 0
            for v in tau:
                if v > lim or v < -lim:
                    self.n_over += 1
                    over = 1
                    break
            self._over.append(over)
        pending = self._pending
        while pending and t >= pending[0].t:
            f = pending.pop(0)
            j = f.index
            held = self._last[j] if f.kind is FaultKind.STUCK else f.gain
            self._active.append((j, f.kind, held))
        out = list(tau)
        for j, kind, v in self._active:
            out[j] = v if kind is FaultKind.STUCK else (0.0 if kind is FaultKind.OFF
                                                        else v * out[j])
        b = self.limit
        if b is not None:
            out = [min(max(v, -b), b) for v in out]
        self._last = out
        return out

    def absorb(self, cmd: np.ndarray, over: np.ndarray, last: list[float],
               active: list[tuple[int, float]]) -> None:
        """What ``len(cmd)`` calls of :meth:`deliver` would have left, from a loop that
        delivered them itself (the compiled step, :mod:`clfadapt.sim.compiled`): the
        commands ``cmd`` (n, k) [N m], per command whether it asked a motor beyond the
        limit ``over`` (n,) bool (ignored without a limit), the torques delivered by the
        last ``last`` (k,) [N m], and the faults that act by then, (index into the pending
        faults, what it holds: G, or the stuck torque [N m])."""
        n = int(cmd.shape[0])
        if n == 0:
            return
        if self._cmds is not None:
            e, n0 = self.keep_every, self.n_commands
            kept = np.array(cmd[(-n0) % e::e], dtype=np.float64)
            if type(self._cmds) is not np.ndarray and not self._cmds:
                self._cmds = kept  # a fresh stage: the rows as one array (no tuples)
            else:
                old = self._cmds if type(self._cmds) is not np.ndarray else \
                    list(map(tuple, self._cmds.tolist()))
                self._cmds = [*old, *map(tuple, kept.tolist())]
            self._latest = tuple(cmd[-1].tolist())
        self.n_commands += n
        if self.limit is not None:
            flags = np.asarray(over, dtype=bool)
            self.n_over += int(np.count_nonzero(flags))
            self._over.extend(flags.astype(np.uint8).tobytes())
        pending = list(self._pending)
        for f, held in active:
            fault = pending[f]
            self._active.append((fault.index, fault.kind, held))
            self._pending.remove(fault)
        self._last = list(last)

    def over_fraction(self) -> float:
        """The share of the commands so far with some motor asked beyond the limit (nan
        without a limit or a command): counted at every sample, whatever the log keeps."""
        if self.limit is None or self.n_commands == 0:
            return float("nan")
        return self.n_over / self.n_commands

    def last_over(self) -> bool:
        """Whether the last command asked some motor beyond the limit (False before the
        first, or without a limit): the governor's signal (:mod:`clfadapt.sim.governor`)."""
        return bool(self._over) and self._over[-1] == 1

    def over_flags(self) -> np.ndarray:
        """Per command so far, whether it asked some motor beyond the limit  # (n,) bool
        (empty without a limit)."""
        return np.frombuffer(bytes(self._over), dtype=np.uint8).astype(bool)

    def commanded(self, n: int | None = None, at: np.ndarray | None = None) -> np.ndarray:
        """The commanded torques of the first n samples  # (n, k) [N m]; with ``at``, of
        the samples of those indices (a log that keeps every N-th sample)  # (len(at), k)."""
        rows = self._cmds if self._cmds is not None else []
        if at is not None:
            e, last = self.keep_every, self.n_commands - 1
            a = np.array([rows[i // e] if i % e == 0 and i // e < len(rows) else self._latest
                          for i in np.asarray(at, dtype=int).tolist()
                          if 0 <= i <= last and (i % e == 0 or i == last)], dtype=float)
        elif self.keep_every != 1:
            raise ConfigurationError("the commands were kept every "
                                     f"{self.keep_every} samples: ask for them by index (at=)")
        else:
            a = np.array(rows[:n] if n is not None else rows, dtype=float)
        return a.reshape(-1, self.k)


INFEASIBLE_WINDOW = 1.0
"""[s] the windows of :func:`infeasible_spans`."""

INFEASIBLE_SHARE = 1.0 / 3.0
"""A window whose commands ask some motor beyond the limit on more than this share of its
samples is infeasible under the limit. Why a third: a path the limited torque can follow is
clipped in short excursions that the feedback recovers from between them, and a path it
cannot follow is clipped most of the time. Measured on the circle (``circle:0.03,0.5``, C2,
the whole robot, motor 2 off at 5 s, aligned at the fault): with a 1 N m limit (0.76 mm RMS
over 6-20 s) no 1 s window is clipped on more than 15% of its samples; with 0.5 N m (27 mm
RMS, 48 mm off the path at 20 s) every window from the fault on is clipped on 61-68%. A third
is about twice the first and half the second."""


def infeasible_spans(over: np.ndarray, dt: float, start: float = 0.0,
                     window: float = INFEASIBLE_WINDOW, share: float = INFEASIBLE_SHARE,
                     ) -> list[tuple[float, float, float, bool]]:
    """Where a path was infeasible under the torque limit: the spans of consecutive windows
    of ``window`` [s], aligned at ``start`` [s] (the first fault), whose samples ``over``
    (n,) (sample i at t = i dt: the command asked some motor beyond the limit) exceed
    ``share``. Each span is (t0, t1 [s], its largest window share, whether it runs to the
    last whole window); a last partial window does not count."""
    over = np.asarray(over, dtype=bool)
    per = round(window / dt)
    i0 = math.ceil(start / dt - 1e-9)
    if per < 1 or i0 < 0:
        raise ConfigurationError(f"bad window {window} s or start {start} s for dt {dt} s")
    n_win = max(0, (over.size - i0) // per)
    shares = [float(np.mean(over[i0 + w * per:i0 + (w + 1) * per])) for w in range(n_win)]
    spans: list[tuple[float, float, float, bool]] = []
    w = 0
    while w < n_win:
        if shares[w] > share:
            e = w
            while e + 1 < n_win and shares[e + 1] > share:
                e += 1
            spans.append(((i0 + w * per) * dt, (i0 + (e + 1) * per) * dt,
                          max(shares[w:e + 1]), e == n_win - 1))
            w = e + 1
        else:
            w += 1
    return spans


def health_series(t: np.ndarray, faults: tuple[MotorFault, ...], k: int) -> np.ndarray:
    """Each motor's true health per sample  # (N, k): 1 healthy, G under a gain fault, 0 off
    or stuck (its torque no longer follows the command)."""
    h = np.ones((t.size, k))
    for f in faults:
        h[t >= f.t, f.index] = f.gain if f.kind is FaultKind.GAIN else 0.0
    return h
