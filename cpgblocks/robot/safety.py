"""Safety layer between the controller and every robot backend.

:class:`SafetyLayer` filters each command vector (one value per driven joint, rad), in order:

1. **Non-finite rejection.** If any entry is NaN or ±inf the whole vector is rejected and the
   last safe command is held (a non-finite value means the controller is broken).
2. **Position clip** to ``[lower + margin, upper − margin]`` (URDF limits, default margin
   0.05 rad).
3. **Velocity bound**: the step from the last safe command is clipped to ``± vmax · dt``
   (default ``vmax`` = 0.5 × the URDF velocity).

Since the last safe command is inside the limits, step 3 keeps the result inside them: whatever
the input sequence, every output is inside the limits and moves at most ``vmax · dt`` per step
(checked by Hypothesis property tests). Every intervention is logged (logger
``cpgblocks.robot.safety``: WARNING for rejections, INFO for clips) and counted in
:attr:`SafetyLayer.counts`.

:class:`Watchdog` is a thread that calls ``on_trip`` once if :meth:`Watchdog.kick` is not
called for ``timeout`` seconds (default 0.06 s, polled every 5 ms, so a stall is acted on within
about 70 ms, inside the 100 ms requirement). Real-time backends kick it at every good controller
update that got a sensor reply, so a controller stall and a lost or slow connection both trip it;
the backend then holds the posture and goes to rest. :class:`EmergencyStop` turns SIGINT and
SIGTERM into an emergency stop (hold, then rest) before raising
:class:`~cpgblocks.core.errors.Interrupted` (a :class:`KeyboardInterrupt`).
"""

from __future__ import annotations

import contextlib
import logging
import math
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from cpgblocks.core.errors import Interrupted, ParameterError, SimulationError
from cpgblocks.robot.joints import DRIVEN_JOINTS, load_joint_table

log = logging.getLogger(__name__)

DEFAULT_MARGIN = 0.05
DEFAULT_VELOCITY_FRACTION = 0.5
DEFAULT_WATCHDOG_TIMEOUT = 0.06
DEFAULT_WATCHDOG_POLL = 0.005


@dataclass(frozen=True)
class SafetyLimits:
    """Safe command box (rad, margin already applied) and velocity bound (rad/s) per joint."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    vmax: np.ndarray

    def __post_init__(self):
        n = len(self.names)
        for what in ("lower", "upper", "vmax"):
            arr = np.asarray(getattr(self, what), dtype=float)
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                raise ParameterError(
                    f"SafetyLimits.{what} = {arr!r} must be {n} finite values ({self.names})"
                )
            object.__setattr__(self, what, arr)
        for i, name in enumerate(self.names):
            if not self.lower[i] < self.upper[i]:
                raise ParameterError(
                    f"SafetyLimits for joint {name}: lower {self.lower[i]} rad must be below "
                    f"upper {self.upper[i]} rad (margin too large?)"
                )
            if not self.vmax[i] > 0:
                raise ParameterError(
                    f"SafetyLimits for joint {name}: velocity bound {self.vmax[i]} rad/s "
                    "must be > 0"
                )

    @classmethod
    def default(
        cls,
        joints: Sequence[str] = DRIVEN_JOINTS,
        margin: float = DEFAULT_MARGIN,
        velocity_fraction: float = DEFAULT_VELOCITY_FRACTION,
    ) -> SafetyLimits:
        """Limits from the joint table: URDF limits minus ``margin``, ``velocity_fraction``·vmax."""
        if not (0 <= margin < 0.5):
            raise ParameterError(f"safety margin = {margin!r} rad outside [0, 0.5)")
        if not (0 < velocity_fraction <= 1):
            raise ParameterError(
                f"safety velocity_fraction = {velocity_fraction!r} outside (0, 1]"
            )
        table = load_joint_table()
        specs = [table[n] for n in joints]
        return cls(
            tuple(joints),
            np.array([s.lower + margin for s in specs]),
            np.array([s.upper - margin for s in specs]),
            np.array([velocity_fraction * s.velocity for s in specs]),
        )

    def clip(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.lower, self.upper)


class SafetyLayer:
    """Stateful command filter; see the module docstring for the rules."""

    def __init__(self, limits: SafetyLimits, initial: Sequence[float]):
        self.limits = limits
        init = np.asarray(initial, dtype=float)
        if init.shape != (len(limits.names),) or not np.all(np.isfinite(init)):
            raise ParameterError(
                f"SafetyLayer initial command {init!r} must be {len(limits.names)} finite "
                f"values ({limits.names})"
            )
        self._last_list = limits.clip(init).tolist()
        self._lo = limits.lower.tolist()
        self._hi = limits.upper.tolist()
        self._vmax = limits.vmax.tolist()
        self.counts = {"nonfinite": 0, "position_clip": 0, "velocity_clip": 0}

    def filter(self, cmd: Sequence[float], dt: float, t: float | None = None) -> np.ndarray:
        """Return the safe command for a raw ``cmd`` sent ``dt`` seconds after the previous one.

        Plain-float loops: over three joints numpy's per-call overhead outweighs its work.
        """
        if not (dt > 0 and math.isfinite(dt)):
            raise SimulationError(f"SafetyLayer: time step dt = {dt!r} s must be > 0")
        lim = self.limits
        raw = np.asarray(cmd, dtype=float).reshape(-1).tolist()
        last = self._last_list
        if len(raw) != len(last):
            raise SimulationError(
                f"SafetyLayer: command has {len(raw)} values, expected {len(last)} "
                f"({lim.names})"
            )
        if not all(math.isfinite(v) for v in raw):
            bad = [f"{n}={v!r}" for n, v in zip(lim.names, raw, strict=True)
                   if not math.isfinite(v)]
            self.counts["nonfinite"] += 1
            log.warning("safety: rejected non-finite command %s%s; holding %s",
                        ", ".join(bad), _when(t), [round(v, 4) for v in last])
            return np.array(last)
        out = []
        clipped = limited = False
        for i, v in enumerate(raw):
            lo, hi = self._lo[i], self._hi[i]
            c = lo if v < lo else hi if v > hi else v
            if c != v:
                clipped = True
                log.info("safety: %s command %.4f rad clipped to %.4f (safe range [%.4f, %.4f])%s",
                         lim.names[i], v, c, lo, hi, _when(t))
            step = self._vmax[i] * dt
            r = min(max(c, last[i] - step), last[i] + step)
            if r != c:
                limited = True
                log.info("safety: %s command step %.4f rad in %.3f s exceeds %.3f rad/s; "
                         "limited to %.4f%s", lim.names[i], c - last[i], dt, self._vmax[i], r,
                         _when(t))
            out.append(r)
        self.counts["position_clip"] += clipped
        self.counts["velocity_clip"] += limited
        self._last_list = out
        return np.array(out)

    @property
    def last(self) -> np.ndarray:
        """The last safe command (starts at ``initial`` clipped into the safe box)."""
        return np.array(self._last_list)


def _when(t: float | None) -> str:
    return "" if t is None else f" at t = {t:.3f} s"


class Watchdog:
    """Calls ``on_trip(reason, elapsed)`` once when not kicked for ``timeout`` seconds."""

    def __init__(
        self,
        on_trip: Callable[[str, float], None],
        timeout: float = DEFAULT_WATCHDOG_TIMEOUT,
        poll: float = DEFAULT_WATCHDOG_POLL,
        name: str = "watchdog",
    ):
        if not (0 < poll < timeout <= 10):
            raise ParameterError(
                f"Watchdog {name}: need 0 < poll ({poll!r} s) < timeout ({timeout!r} s) <= 10 s"
            )
        self.on_trip = on_trip
        self.timeout = timeout
        self.poll = poll
        self.name = name
        self.last_kick = time.monotonic()
        self.trip_time: float | None = None
        self.latency: float | None = None
        self.reason = ""
        self._tripped = threading.Event()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    @property
    def tripped(self) -> bool:
        return self._tripped.is_set()

    def start(self) -> None:
        self.last_kick = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()

    def kick(self) -> None:
        self.last_kick = time.monotonic()

    def trip(self, reason: str) -> None:
        """Trip now (e.g. on a detected connection loss); only the first trip acts."""
        with self._lock:
            if self._tripped.is_set():
                return
            now = time.monotonic()
            self.trip_time = now
            self.latency = now - self.last_kick
            self.reason = reason
            self._tripped.set()
        log.warning("safety: %s tripped after %.1f ms: %s", self.name, 1e3 * self.latency,
                    reason)
        try:
            self.on_trip(reason, self.latency)
        except Exception:  # the trip action must never kill the watchdog silently
            log.exception("safety: %s trip action failed", self.name)

    def _run(self) -> None:
        while not self._stop.wait(self.poll):
            if self._tripped.is_set():
                return
            idle = time.monotonic() - self.last_kick
            if idle > self.timeout:
                self.trip(f"no controller update with sensor reply for {1e3 * idle:.1f} ms "
                          f"(timeout {1e3 * self.timeout:.0f} ms)")
                return

    def stop(self) -> None:
        self._stop.set()
        self.join(1.0)

    def join(self, timeout: float) -> None:
        """Wait up to ``timeout`` s for the watchdog thread (and a trip action) to finish."""
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout)


class EmergencyStop(contextlib.AbstractContextManager):
    """While active, SIGINT and SIGTERM call ``stop()`` (hold + rest) and then raise
    :class:`~cpgblocks.core.errors.Interrupted` (a KeyboardInterrupt naming the signal).

    A second signal while the stop runs is logged and ignored, so it cannot cut the hold short
    or skip the rest. Only installs the handlers in the main thread (Python's rule); elsewhere
    it logs and does nothing. The previous handlers are restored on exit.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, stop: Callable[[str], None]):
        self.stop = stop
        self._previous: dict[int, object] = {}
        self._stopping = False
        self.installed = False

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handler)
            self.installed = True
        else:
            log.warning("safety: emergency stop on SIGINT/SIGTERM not installed (not the main "
                        "thread)")
        return self

    def _handler(self, signum, frame):
        name = signal.Signals(signum).name
        if self._stopping:
            log.warning("safety: %s during the emergency stop: ignored", name)
            return
        self._stopping = True
        log.warning("safety: %s: emergency stop", name)
        try:
            self.stop(f"{name} emergency stop")
        finally:
            raise Interrupted(signum)

    def __exit__(self, *exc):
        if self.installed:
            for sig, previous in self._previous.items():
                signal.signal(sig, previous)
            self._previous.clear()
            self.installed = False
        return False
