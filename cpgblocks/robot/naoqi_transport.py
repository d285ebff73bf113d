"""The connection to a NAOqi robot: URL checks, certificate verification, a loopback relay.

libqi's Python session has no way to verify a robot's TLS certificate (``qi.Session`` takes a
URL and an authenticator, nothing else; its ``tcps://`` client accepts any certificate). So
TLS ends here, in Python's :mod:`ssl`: :func:`open_robot_socket` connects to the robot,
completes the handshake and checks the certificate **before** qi is even started; then
:class:`Relay` listens on 127.0.0.1 and qi speaks plain TCP to it only, every byte going on
over the verified TLS connection. Credentials therefore never leave over an unverified channel.

Trust, one of (:class:`RobotTrust`):

* a CA file (``--naoqi-cert``): the chain and the host name (or IP address) are verified;
* a pinned SHA-256 fingerprint of the robot's certificate (``--naoqi-fingerprint``);
* trust on first use (``--naoqi-tofu``): the first connection to ``host:port`` records the
  certificate's fingerprint in ``known_robots.json`` in the user's config folder
  (``$CPGBLOCKS_CONFIG``, else ``$XDG_CONFIG_HOME/cpgblocks``, else ``~/.config/cpgblocks``;
  written atomically); later connections must present the same certificate;
* none of these: the system's CA store (a robot with a self-signed certificate is refused,
  with the three options above in the message).

Plain ``tcp://`` (NAOqi ≤ 2.8) also goes through the relay, so that a server that is not NAOqi
is recognised from its first bytes (every qi message starts with the magic ``42 de ad 42``).
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import json
import logging
import os
import re
import select
import socket
import ssl
import threading
from dataclasses import dataclass
from pathlib import Path

from cpgblocks.core.atomic import write_text
from cpgblocks.core.errors import ParameterError, SimulationError

log = logging.getLogger(__name__)

#: First bytes of every qi message (libqi's message header magic).
QI_MAGIC = bytes.fromhex("42dead42")
KNOWN_ROBOTS = "known_robots.json"
_HEX64 = re.compile(r"[0-9a-f]{64}")


class RobotConnectionError(SimulationError):
    """Connecting or authenticating to NAOqi failed (no command was sent)."""


@dataclass(frozen=True)
class RobotAddress:
    scheme: str  # "tcp" or "tcps"
    host: str
    port: int

    @property
    def url(self) -> str:
        return f"{self.scheme}://{self.host}:{self.port}"


def parse_url(url: str) -> RobotAddress:
    """``tcp://HOST:PORT`` or ``tcps://HOST:PORT`` (default ports 9559 and 9503), checked.

    Credentials in the URL (``user:password@``) are refused and never echoed: the token comes
    from ``NAOQI_TOKEN`` or ``naoqi_token_file``."""
    if "@" in (url or ""):
        shown = re.sub(r"(://)?[^/@]*@", lambda m: (m.group(1) or "") + "***@", url, count=1)
        raise ParameterError(
            f"NAOqi url {shown!r} carries credentials (user:password@), which are not allowed "
            "in a URL; give the token with NAOQI_TOKEN or naoqi_token_file")
    m = re.fullmatch(r"(tcps?)://(\[[^\]]+\]|[^:/\s]+)(?::([^/\s]*))?/?", url or "")
    if m is None:
        raise ParameterError(
            f"NAOqi url {url!r} is not tcp://HOST[:PORT] or tcps://HOST[:PORT] "
            "(NAOqi 2.9: tcps://<robot-ip>:9503)")
    scheme, host, port_text = m.group(1), m.group(2).strip("[]"), m.group(3)
    if port_text is None or port_text == "":
        port = 9503 if scheme == "tcps" else 9559
    else:
        if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
            raise ParameterError(
                f"NAOqi url {url}: port {port_text!r} is not allowed (expected 1..65535)")
        port = int(port_text)
    return RobotAddress(scheme, host, port)


def normalize_fingerprint(text: str) -> str:
    """A SHA-256 fingerprint as 64 lower-case hex digits (colons and spaces allowed)."""
    fp = re.sub(r"[\s:]", "", str(text)).lower()
    if fp.startswith("sha256"):
        fp = fp[len("sha256"):].lstrip("=")
    if not _HEX64.fullmatch(fp):
        raise ParameterError(
            f"NAOqi certificate fingerprint {text!r} is not a SHA-256 fingerprint "
            "(64 hex digits, colons allowed, as printed by "
            "`openssl x509 -noout -fingerprint -sha256`)")
    return fp


def config_dir() -> Path:
    """The user's cpgblocks config folder (see the module docstring)."""
    if os.environ.get("CPGBLOCKS_CONFIG"):
        return Path(os.environ["CPGBLOCKS_CONFIG"])
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "cpgblocks"


@dataclass(frozen=True)
class RobotTrust:
    """How the robot's certificate is verified (see the module docstring)."""

    ca_file: Path | None = None
    fingerprint: str | None = None
    tofu: bool = False
    known_robots: Path | None = None  # default: config_dir() / KNOWN_ROBOTS

    def __post_init__(self):
        if sum(x is not None and x is not False for x in (self.ca_file, self.fingerprint,
                                                          self.tofu or None)) > 1:
            raise ParameterError("NAOqi certificate: give one of --naoqi-cert, "
                                 "--naoqi-fingerprint, --naoqi-tofu, not several")
        if self.ca_file is not None and not Path(self.ca_file).is_file():
            raise ParameterError(f"--naoqi-cert {self.ca_file}: no such file (expected the "
                                 "PEM file of the CA that signed the robot's certificate)")
        if self.fingerprint is not None:
            object.__setattr__(self, "fingerprint", normalize_fingerprint(self.fingerprint))

    def known_robots_path(self) -> Path:
        return Path(self.known_robots) if self.known_robots else config_dir() / KNOWN_ROBOTS


def _load_known(path: Path) -> dict[str, str]:
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RobotConnectionError(
            f"known-robots file {path} is unreadable ({exc}); fix or delete it") from None
    if not isinstance(data, dict) or not all(
            isinstance(v, str) and _HEX64.fullmatch(v) for v in data.values()):
        raise RobotConnectionError(
            f"known-robots file {path} is not a JSON object of host:port -> SHA-256 "
            "fingerprints; fix or delete it")
    return data


def _check_certificate(addr: RobotAddress, trust: RobotTrust, der: bytes) -> None:
    """Raise unless the certificate ``der`` is the one ``trust`` expects (pin or TOFU)."""
    seen = hashlib.sha256(der).hexdigest()
    if trust.fingerprint is not None:
        if not hmac.compare_digest(seen, trust.fingerprint):
            raise RobotConnectionError(
                f"NAOqi: the certificate of {addr.url} has SHA-256 fingerprint {seen}, not the "
                f"pinned {trust.fingerprint}; refused, no credential was sent")
        return
    path = trust.known_robots_path()
    known = _load_known(path)
    key = f"{addr.host}:{addr.port}"
    if key not in known:
        known[key] = seen
        write_text(path, json.dumps(known, indent=1, sort_keys=True) + "\n")
        log.warning("NAOqi: trusting %s on first use: certificate SHA-256 %s recorded in %s",
                    key, seen, path)
        return
    if not hmac.compare_digest(seen, known[key]):
        raise RobotConnectionError(
            f"NAOqi: the certificate of {addr.url} (SHA-256 {seen}) differs from the one "
            f"recorded on first use ({known[key]}, in {path}); refused, no credential was sent. "
            "If the robot's certificate was really replaced, remove its line from that file")


def _context(trust: RobotTrust) -> ssl.SSLContext:
    if trust.fingerprint is not None or trust.tofu:
        # The certificate is checked against the pin after the handshake, before any data.
        ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
        ctx.check_hostname = False
        ctx.verify_mode = ssl.CERT_NONE
        return ctx
    return ssl.create_default_context(cafile=str(trust.ca_file) if trust.ca_file else None)


def open_robot_socket(addr: RobotAddress, trust: RobotTrust | None,
                      timeout: float) -> socket.socket:
    """A connected socket to the robot: for ``tcps`` with the handshake done and the certificate
    verified by ``trust``; raises :class:`RobotConnectionError` otherwise."""
    try:
        raw = socket.create_connection((addr.host, addr.port), timeout=timeout)
    except OSError as exc:
        raise RobotConnectionError(
            f"NAOqi: connection to {addr.url} failed: {exc}; no command was sent") from None
    if addr.scheme == "tcp":
        raw.settimeout(None)
        return raw
    trust = trust or RobotTrust()
    try:
        sock = _context(trust).wrap_socket(raw, server_hostname=addr.host)
    except ssl.SSLCertVerificationError as exc:
        raw.close()
        hint = ("" if trust.ca_file else
                "; for a robot with a self-signed certificate pass --naoqi-cert CA.pem, "
                "--naoqi-fingerprint SHA256 or --naoqi-tofu (docs/robot.md)")
        raise RobotConnectionError(
            f"NAOqi: the certificate of {addr.url} is not trusted ({exc.verify_message}); "
            f"refused, no credential was sent{hint}") from None
    except (ssl.SSLError, OSError) as exc:
        raw.close()
        raise RobotConnectionError(
            f"NAOqi: TLS handshake with {addr.url} failed ({exc}): not a tcps:// NAOqi "
            "endpoint? no credential was sent") from None
    try:
        if trust.fingerprint is not None or trust.tofu:
            _check_certificate(addr, trust, sock.getpeercert(binary_form=True) or b"")
    except BaseException:
        sock.close()
        raise
    sock.settimeout(None)
    return sock


def certificate_fingerprint(addr: RobotAddress, timeout: float = 5.0) -> str:
    """The SHA-256 fingerprint of the certificate ``addr`` presents (nothing else is sent), to
    compare with the robot's own before pinning it."""
    if addr.scheme != "tcps":
        raise ParameterError(f"{addr.url}: only a tcps:// endpoint has a certificate")
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    ctx.check_hostname = False
    ctx.verify_mode = ssl.CERT_NONE
    try:
        with socket.create_connection((addr.host, addr.port), timeout=timeout) as raw, \
                ctx.wrap_socket(raw, server_hostname=addr.host) as sock:
            der = sock.getpeercert(binary_form=True) or b""
    except (OSError, ssl.SSLError) as exc:
        raise RobotConnectionError(f"NAOqi: TLS handshake with {addr.url} failed: {exc}") from None
    return hashlib.sha256(der).hexdigest()


def _recv_ready(sock: socket.socket) -> bytes | None:
    """Bytes from a socket select() called readable; None if they were only TLS records
    without data (a blocking read would then wait for the peer, who waits for us)."""
    sock.setblocking(False)
    try:
        return sock.recv(65536)
    except (ssl.SSLWantReadError, BlockingIOError):
        return None
    finally:
        sock.setblocking(True)


class Relay:
    """Loopback TCP listener for qi; each connection is relayed to a fresh robot socket.

    ``url`` is what qi connects to. ``first_reply`` keeps the robot's first bytes (to tell a
    NAOqi server from something else).
    """

    def __init__(self, addr: RobotAddress, trust: RobotTrust | None, timeout: float):
        self.addr, self.trust, self.timeout = addr, trust, timeout
        self.first_reply: bytes | None = None
        self.error: RobotConnectionError | None = None
        self._socks: list[socket.socket] = []
        self._lock = threading.Lock()
        self._closed = False
        # The first robot connection is opened (and verified) now, before qi exists.
        self._pending = open_robot_socket(addr, trust, timeout)
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.url = f"tcp://127.0.0.1:{self._listener.getsockname()[1]}"
        threading.Thread(target=self._accept, name="naoqi-relay", daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self._listener.accept()
            except OSError:
                return
            try:
                up = self._pending or open_robot_socket(self.addr, self.trust, self.timeout)
            except RobotConnectionError as exc:
                self.error = exc
                conn.close()
                continue
            self._pending = None
            for s in (conn, up):
                with contextlib.suppress(OSError):
                    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                if self._closed:
                    conn.close()
                    up.close()
                    return
                self._socks += [conn, up]
            threading.Thread(target=self._pump, args=(conn, up), daemon=True).start()

    def _pump(self, local: socket.socket, robot: socket.socket) -> None:
        """Copy bytes both ways in one thread (an SSL socket must not be read and written from
        two threads at once)."""
        try:
            while True:
                if isinstance(robot, ssl.SSLSocket) and robot.pending():
                    ready = [robot]  # decrypted bytes already buffered: select would not see them
                else:
                    ready, _, _ = select.select([local, robot], [], [])
                for src in ready:
                    data = _recv_ready(src)
                    if data is None:
                        continue  # TLS bookkeeping (e.g. a session ticket), no data yet
                    if not data:
                        return
                    if src is robot:
                        if self.first_reply is None:
                            self.first_reply = data[:64]
                        local.sendall(data)
                    else:
                        robot.sendall(data)
        except (OSError, ValueError, ssl.SSLError):
            return
        finally:
            for s in (local, robot):
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)

    def diagnosis(self) -> str:
        """Why a qi connection through this relay may have failed, from what the robot sent."""
        if self.error is not None:
            return str(self.error)
        if self.first_reply is None:
            return ("the server closed the connection (or stayed silent) without any NAOqi "
                    "reply: not a NAOqi server, or one that refused the connection")
        if not self.first_reply.startswith(QI_MAGIC):
            return (f"the server does not speak NAOqi (its first bytes: "
                    f"{self.first_reply[:16]!r}, a NAOqi message starts with 42 de ad 42)")
        return ("the robot closed the connection during the handshake: authentication "
                "refused? check the user/token")

    def close(self) -> None:
        with self._lock:
            self._closed = True
            socks, self._socks = self._socks, []
        with contextlib.suppress(OSError):
            self._listener.close()
        if self._pending is not None:
            with contextlib.suppress(OSError):
                self._pending.close()
        for s in socks:
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)
            with contextlib.suppress(OSError):
                s.close()
