"""Real Pepper through NAOqi (``qi`` package) as a real-time co-simulation unit.

Connection
    ``tcp://HOST:9559`` (NAOqi ≤ 2.8) or ``tcps://HOST:9503`` (NAOqi 2.9, TLS). With a user or a
    token, a client authenticator is installed on the ``qi.Session``
    (``setClientAuthenticatorFactory``; its ``initialAuthData`` sends ``{"user", "token"}``);
    ``tcps://`` requires both. URL and user come from the options or from ``NAOQI_URL``,
    ``NAOQI_USER``; the token from the options (Python), a token file or ``NAOQI_TOKEN``, never
    from the command line, and it is never logged. Credentials are never sent over plain
    ``tcp://`` (refused unless ``insecure``). TLS is terminated in
    :mod:`cpgblocks.robot.naoqi_transport`, which verifies the robot's certificate (CA file,
    pinned fingerprint or trust on first use) before qi starts; qi talks to it on loopback. A
    failed connection or handshake raises :class:`RobotConnectionError` before any command is
    sent, naming a server that does not speak NAOqi as such.
ALMotion
    Only its public methods ``wakeUp``, ``setStiffnesses``, ``setAngles``, ``getAngles`` and
    ``rest``. Start: ``wakeUp()``, ``setStiffnesses(joints, 1.0)``, ``getAngles(joints, True)``.
    Every 20 ms (ALMotion's cycle) :meth:`NaoqiArm.update` sleeps until the hit's wall-clock
    time, sends the safety-filtered command with ``setAngles(joints, angles, fractionMaxSpeed)``
    (non-blocking) and reads ``getAngles(joints, True)`` (sensor values, for SN), waiting at most
    ``reply_timeout`` (default 40 ms). Exit (:meth:`NaoqiArm.close`): ``rest()``.
Safety
    Commands go through :class:`~cpgblocks.robot.safety.SafetyLayer`. A
    :class:`~cpgblocks.robot.safety.Watchdog` is kicked at every update that got a sensor reply:
    a controller stall, slow replies or a lost connection trip it within ~70 ms; the trip sends
    ``setAngles(joints, last measured angles, hold_fraction)`` (hold posture), waits
    ``hold_time`` (0.5 s) and calls ``rest()``. A detected disconnection trips at once. After a
    trip :meth:`NaoqiArm.update` raises :class:`~cpgblocks.core.errors.SimulationError`. SIGINT
    and SIGTERM (when started from the main thread; option ``emergency_stop_on_sigint``) do the
    same emergency stop and raise :class:`~cpgblocks.core.errors.Interrupted`, a
    KeyboardInterrupt, so the run keeps what it recorded.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from cpgblocks.core.declaration import Port, SampledBlock
from cpgblocks.core.errors import ParameterError, SimulationError
from cpgblocks.extras import require
from cpgblocks.robot.joints import DRIVEN_JOINTS
from cpgblocks.robot.lifecycle import LiveUnit
from cpgblocks.robot.naoqi_transport import (
    Relay,
    RobotConnectionError,
    RobotTrust,
    parse_url,
)
from cpgblocks.robot.safety import (
    DEFAULT_WATCHDOG_TIMEOUT,
    EmergencyStop,
    SafetyLayer,
    SafetyLimits,
    Watchdog,
)

log = logging.getLogger(__name__)

ENV_URL, ENV_USER, ENV_TOKEN = "NAOQI_URL", "NAOQI_USER", "NAOQI_TOKEN"


@dataclass(frozen=True)
class NaoqiOptions:
    """Connection and loop options (see the module docstring)."""

    url: str
    user: str | None = None
    token: str | None = field(default=None, repr=False)
    fraction_max_speed: float = 0.5
    connect_timeout: float = 5.0
    reply_timeout: float = 0.04
    watchdog_timeout: float = DEFAULT_WATCHDOG_TIMEOUT
    hold_time: float = 0.5
    hold_fraction: float = 0.1
    realtime: bool = True
    emergency_stop_on_sigint: bool = True  # SIGINT and SIGTERM: hold, rest, then Interrupted
    insecure: bool = False  # allow credentials over plain tcp:// (they travel in clear text)
    ca_file: str | os.PathLike | None = None
    fingerprint: str | None = None
    tofu: bool = False
    known_robots: str | os.PathLike | None = None

    def __post_init__(self):
        if not isinstance(self.url, str) or not self.url.startswith(("tcp://", "tcps://")):
            raise ParameterError(
                f"NAOqi url {self.url!r} must start with tcp:// or tcps:// "
                "(NAOqi 2.9: tcps://<robot-ip>:9503)"
            )
        addr = parse_url(self.url)
        if addr.scheme == "tcps" and not (self.user and self.token):
            raise ParameterError(
                f"NAOqi url {self.url}: tcps:// (NAOqi 2.9) needs a user and a token "
                f"(--naoqi-user or {ENV_USER}; {ENV_TOKEN} or --naoqi-token-file)"
            )
        if addr.scheme == "tcp" and (self.user or self.token) and not self.insecure:
            raise ParameterError(
                f"NAOqi url {self.url}: a user/token would travel in plain text over tcp://; "
                "refused. Use tcps://HOST:9503 (NAOqi 2.9), unset "
                f"{ENV_USER}/{ENV_TOKEN} for a robot without authentication, or pass "
                "--insecure to send them anyway"
            )
        if addr.scheme == "tcp" and (self.ca_file or self.fingerprint or self.tofu):
            raise ParameterError(
                f"NAOqi url {self.url}: --naoqi-cert/--naoqi-fingerprint/--naoqi-tofu verify a "
                "TLS certificate and need tcps://"
            )
        object.__setattr__(self, "trust", RobotTrust(
            ca_file=self.ca_file, fingerprint=self.fingerprint, tofu=self.tofu,
            known_robots=self.known_robots))
        for name, lo, hi in (("fraction_max_speed", 1e-3, 1.0), ("connect_timeout", 0.01, 120),
                             ("reply_timeout", 1e-3, 1.0), ("watchdog_timeout", 0.01, 0.1),
                             ("hold_time", 0.0, 10.0), ("hold_fraction", 1e-3, 1.0)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and lo <= v <= hi):
                raise ParameterError(f"NAOqi option {name} = {v!r} outside [{lo}, {hi}]")

    @classmethod
    def from_env(cls, url: str | None = None, user: str | None = None,
                 token: str | None = None, token_file: str | os.PathLike | None = None,
                 **kw) -> NaoqiOptions:
        """Options with ``url``/``user``/``token`` taken from the environment when not given;
        ``token_file`` (a file holding the token) comes before ``NAOQI_TOKEN``."""
        url = url or os.environ.get(ENV_URL)
        if not url:
            raise ParameterError(
                f"NAOqi url missing: pass --naoqi-url (tcps://<robot-ip>:9503) or set {ENV_URL}"
            )
        if token is None and token_file is not None:
            token = read_token_file(token_file)
        return cls(url=url, user=user or os.environ.get(ENV_USER),
                   token=token or os.environ.get(ENV_TOKEN), **kw)


def read_token_file(path: str | os.PathLike) -> str:
    """The token in ``path`` (surrounding white space removed); warns if others may read it."""
    try:
        text = open(path, encoding="utf-8").read().strip()  # noqa: SIM115 - closed at once
        mode = os.stat(path).st_mode
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"--naoqi-token-file {path}: cannot read it ({exc})") from None
    if not text:
        raise ParameterError(f"--naoqi-token-file {path}: the file is empty (expected the token)")
    if mode & 0o077:
        log.warning("NAOqi: token file %s can be read by other users (chmod 600 it)", path)
    return text


class _Authenticator:
    def __init__(self, user: str | None, token: str | None):
        self._data = {"user": user or "", "token": token or ""}

    def initialAuthData(self):  # the name libqi calls
        return dict(self._data)


class _AuthenticatorFactory:
    def __init__(self, user: str | None, token: str | None):
        self._user, self._token = user, token

    def newAuthenticator(self):  # the name libqi calls
        return _Authenticator(self._user, self._token)


def connect_service(opts: NaoqiOptions, service: str):
    """Connect to ``opts.url`` through a verifying :class:`~cpgblocks.robot.naoqi_transport.Relay`
    and return ``(session, proxy of service, relay)`` (``ALMotion``, ``ALVideoDevice``); the
    caller closes the session, then the relay."""
    qi = require("naoqi")
    addr = parse_url(opts.url)
    if addr.scheme == "tcp" and (opts.user or opts.token):
        log.warning("NAOqi: sending the credentials to %s in plain text (--insecure)", opts.url)
    relay = Relay(addr, opts.trust, opts.connect_timeout)  # TLS verified here, before qi
    session = qi.Session()

    def fail(message: str):
        session.close()
        relay.close()
        raise RobotConnectionError(message)

    if opts.user or opts.token:
        session.setClientAuthenticatorFactory(_AuthenticatorFactory(opts.user, opts.token))
    log.info("NAOqi: connecting to %s as user %r", opts.url, opts.user)
    fut = session.connect(relay.url, _async=True)
    fut.wait(int(opts.connect_timeout * 1000))
    if not fut.isFinished():
        fut.cancel()
        fail(f"NAOqi: connecting to {opts.url} timed out after {opts.connect_timeout} s "
             f"({relay.diagnosis()}); no command was sent")
    if fut.hasError():
        fail(f"NAOqi: connection to {opts.url} failed: {relay.diagnosis()}; no command was sent")
    fut = session.service(service, _async=True)
    fut.wait(int(opts.connect_timeout * 1000))
    if not fut.isFinished() or fut.hasError():
        err = fut.error() if fut.isFinished() else "timeout"
        fail(f"NAOqi: service {service} unavailable at {opts.url}: {err}")
    return session, fut.value(), relay


def connect_motion(opts: NaoqiOptions):
    """``(session, ALMotion proxy, relay)``: :func:`connect_service` for ALMotion."""
    return connect_service(opts, "ALMotion")


class NaoqiState:
    """Live connection, safety layer and watchdog of one :class:`NaoqiArm` run."""

    def __init__(self, opts: NaoqiOptions, limits: SafetyLimits | None, period: float):
        self.opts = opts
        self.names = list(DRIVEN_JOINTS)
        self.session, self.motion, self.relay = connect_motion(opts)
        self.events: list[tuple[str, float]] = []
        self.stopped = False
        self.stop_reason = ""
        self._lock = threading.Lock()
        self._closed = False
        try:
            self.motion.wakeUp()
            self.motion.setStiffnesses(self.names, 1.0)
            self.pos = np.array(self.motion.getAngles(self.names, True), dtype=float)
        except RuntimeError as exc:
            self._disconnect()
            raise RobotConnectionError(f"NAOqi: start-up failed at {opts.url}: {exc}") from None
        if self.pos.shape != (3,) or not np.all(np.isfinite(self.pos)):
            self._disconnect()
            raise SimulationError(f"NAOqi: getAngles returned {self.pos!r} for {self.names}")
        self.safety = SafetyLayer(limits or SafetyLimits.default(), initial=self.pos)
        self.period = period
        self.t_first: float | None = None
        self.wall_first = 0.0
        self.watchdog = Watchdog(self._on_trip, timeout=opts.watchdog_timeout, name="naoqi")
        self._estop = EmergencyStop(self.emergency_stop) if opts.emergency_stop_on_sigint \
            else None
        if self._estop is not None:
            self._estop.__enter__()

    # -- safety actions -------------------------------------------------------------------------
    def _on_trip(self, reason: str, latency: float) -> None:
        with self._lock:
            self.stopped = True
            self.stop_reason = reason
        hold = self.pos.tolist()
        try:
            self.motion.setAngles(self.names, hold, self.opts.hold_fraction, _async=True)
            self.events.append(("hold", time.monotonic()))
            log.warning("safety: holding posture %s", np.round(hold, 4).tolist())
        except RuntimeError as exc:
            log.error("safety: hold command failed (%s)", exc)
        time.sleep(self.opts.hold_time)
        self._rest()

    def _rest(self, level: int = logging.WARNING) -> None:
        try:
            fut = self.motion.rest(_async=True)
            fut.wait(int(max(self.opts.connect_timeout, 1.0) * 1000))
            if fut.isFinished() and not fut.hasError():
                self.events.append(("rest", time.monotonic()))
                log.log(level, "NAOqi: robot at rest")
            else:
                log.error("safety: rest() failed: %s",
                          fut.error() if fut.isFinished() else "no reply")
        except RuntimeError as exc:
            log.error("safety: rest() failed (%s)", exc)

    def emergency_stop(self, reason: str = "emergency stop") -> None:
        self.watchdog.trip(reason)

    # -- loop -----------------------------------------------------------------------------------
    def step(self, cmd: np.ndarray, t: float) -> None:
        if self.stopped:
            raise SimulationError(f"NAOqi backend stopped by the safety layer: {self.stop_reason}")
        if self.t_first is None:  # the watchdog runs from the first controller update on
            self.t_first, self.wall_first = t, time.monotonic()
            self.watchdog.start()
        elif self.opts.realtime:
            delay = self.wall_first + (t - self.t_first) - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        safe = self.safety.filter(cmd, self.period, t)
        try:
            self.motion.setAngles(self.names, safe.tolist(), self.opts.fraction_max_speed,
                                  _async=True)
            fut = self.motion.getAngles(self.names, True, _async=True)
        except RuntimeError as exc:
            self.watchdog.trip(f"connection lost: {exc}")
            raise SimulationError(f"NAOqi: connection lost at t = {t:.3f} s: {exc}") from None
        fut.wait(int(self.opts.reply_timeout * 1000))
        if not fut.isFinished():
            log.warning("NAOqi: getAngles reply slower than %.0f ms at t = %.3f s",
                        1e3 * self.opts.reply_timeout, t)
            return
        if fut.hasError():
            err = fut.error()
            self.watchdog.trip(f"connection lost: {err}")
            raise SimulationError(f"NAOqi: connection lost at t = {t:.3f} s: {err}")
        pos = np.asarray(fut.value(), dtype=float)
        if pos.shape == (3,) and np.all(np.isfinite(pos)):
            self.pos = pos
            if not self.stopped:
                self.watchdog.kick()
        else:
            log.warning("NAOqi: getAngles returned %r; keeping last reading", pos)

    def close(self) -> None:
        """Stop the watchdog, go to rest (unless a trip already did) and close the session."""
        if self._closed:
            return
        self._closed = True
        if self._estop is not None:
            self._estop.__exit__(None, None, None)
        self.watchdog.stop()
        if self.watchdog.tripped:
            self.watchdog.join(self.opts.hold_time + 2 * self.opts.connect_timeout)
        else:
            self._rest(logging.INFO)
        self._disconnect()

    def _disconnect(self) -> None:
        self.session.close()
        self.relay.close()


class NaoqiArm(LiveUnit, SampledBlock):
    """Pepper's left arm through NAOqi: ``cmd_<joint>`` (rad) in, ``pos_<joint>`` (rad) out.

    ``batch`` must be 1 (one robot). Build it with :meth:`from_env` or give
    :class:`NaoqiOptions`. ``unit.close()`` (or ``with unit:``) sends ``rest()`` and disconnects.
    """

    inputs = tuple(Port(f"cmd_{n}", 1, "rad", f"{n} position command") for n in DRIVEN_JOINTS)
    outputs = tuple(Port(f"pos_{n}", 1, "rad", f"{n} measured position") for n in DRIVEN_JOINTS)

    def __init__(self, options: NaoqiOptions, period: float = 0.02,
                 safety_limits: SafetyLimits | None = None):
        super().__init__(period)
        self.options = options
        self.safety_limits = safety_limits

    @classmethod
    def from_env(cls, url=None, user=None, token=None, period=0.02, safety_limits=None, **kw):
        return cls(NaoqiOptions.from_env(url, user, token, **kw), period, safety_limits)

    def initial_state(self, params: dict[str, np.ndarray], batch: int) -> NaoqiState:
        if batch != 1:
            raise SimulationError(f"NaoqiArm: batch = {batch} not allowed (one robot: batch 1)")
        return self._track(NaoqiState(self.options, self.safety_limits, self.period))

    def update(self, state: NaoqiState, u: dict[str, np.ndarray], t: float,
               params: dict[str, np.ndarray]) -> NaoqiState:
        try:
            cmd = np.array([float(np.asarray(u[f"cmd_{n}"]).reshape(-1)[0])
                            for n in DRIVEN_JOINTS])
        except KeyError as exc:
            raise SimulationError(f"NaoqiArm: input {exc.args[0]} not given") from None
        state.step(cmd, t)
        return state

    def output(self, state: NaoqiState, params: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {f"pos_{n}": np.array([[state.pos[i]]]) for i, n in enumerate(DRIVEN_JOINTS)}
