"""Loopback NAOqi for the tests: a qi service implementing ALMotion's methods on 127.0.0.1,
backed by the identified servo model, and a TCP/TLS proxy that can drop connections or refuse
the authentication handshake."""

from __future__ import annotations

import contextlib
import shutil
import socket
import ssl
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import qi

from cpgblocks.robot.identify import servo_rhs
from cpgblocks.robot.joints import DRIVEN_JOINTS, REST_POSTURE
from cpgblocks.robot.naoqi_transport import QI_MAGIC
from cpgblocks.robot.servo import servo_for

ALLOWED = {"wakeUp", "setStiffnesses", "setAngles", "getAngles", "rest"}


@qi.multiThreaded()
class FakeALMotion:
    """ALMotion's five public methods; joint motion integrates the servo model in wall time."""

    def __init__(self):
        self._lock = threading.Lock()
        self.calls: list[tuple[str, float, tuple]] = []
        self.reply_delay = 0.0  # seconds added to getAngles (slow replies)
        self._blocks = [servo_for(n) for n in DRIVEN_JOINTS]
        self._f = [servo_rhs(b) for b in self._blocks]
        self._p = [[p.default for p in b.params] for b in self._blocks]
        self._ifrac = [p.name for p in self._blocks[0].params].index("fraction_max_speed")
        self.q = np.array([REST_POSTURE[n] for n in DRIVEN_JOINTS]) + 0.01
        self.target = self.q.copy()
        self.frac = 1.0
        self._t = time.monotonic()

    def _advance(self):
        now = time.monotonic()
        n = int((now - self._t) / 1e-3)
        for _ in range(n):  # explicit Euler, 1 ms (first-order servo)
            for i, f in enumerate(self._f):
                p = list(self._p[i])
                p[self._ifrac] = self.frac
                self.q[i] += 1e-3 * f([self.q[i]], [self.target[i]], p)[0]
        self._t += n * 1e-3

    def _record(self, name, *args):
        with self._lock:
            self.calls.append((name, time.monotonic(), args))

    def wakeUp(self):
        self._record("wakeUp")

    def rest(self):
        self._record("rest")

    def setStiffnesses(self, names, stiffness):
        self._record("setStiffnesses", list(names), stiffness)

    def setAngles(self, names, angles, fraction):
        self._record("setAngles", list(names), list(angles), fraction)
        with self._lock:
            self._advance()
            order = [list(names).index(n) for n in DRIVEN_JOINTS]
            self.target = np.array([angles[i] for i in order], dtype=float)
            self.frac = float(fraction)

    def getAngles(self, names, use_sensors):
        if self.reply_delay:
            time.sleep(self.reply_delay)
        self._record("getAngles", list(names), use_sensors)
        with self._lock:
            self._advance()
            return [float(self.q[DRIVEN_JOINTS.index(n)]) for n in names]

    def named(self, name):
        with self._lock:
            return [c for c in self.calls if c[0] == name]


class LoopbackRobot:
    """A plain qi service directory on 127.0.0.1 hosting :class:`FakeALMotion`."""

    def __init__(self):
        self.motion = FakeALMotion()
        self.session = qi.Session()
        self.session.listenStandalone("tcp://127.0.0.1:0")
        self.session.registerService("ALMotion", self.motion)
        self.url = next(u for u in self.session.endpoints() if u.startswith("tcp://"))
        self.port = int(self.url.rsplit(":", 1)[1])

    def close(self):
        with contextlib.suppress(Exception):
            self.session.close()


class Proxy:
    """TCP (or TLS-terminating) forwarder to ``port`` on 127.0.0.1.

    ``require_token``: drop the connection during the handshake unless the client's first
    bytes carry that token (simulates NAOqi 2.9 refusing the credentials). ``drop()`` closes
    every connection and refuses new ones. ``client_bytes`` keeps what clients sent (plaintext).
    """

    def __init__(self, port: int, tls: ssl.SSLContext | None = None,
                 require_token: str | None = None):
        self.target = port
        self.tls = tls
        self.require_token = require_token
        self.client_bytes = bytearray()
        self.refused = 0
        self.accepted = 0
        self._socks: list[socket.socket] = []
        self._dropped = threading.Event()
        self._lsock = socket.socket()
        self._lsock.bind(("127.0.0.1", 0))
        self._lsock.listen(8)
        self.port = self._lsock.getsockname()[1]
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while not self._dropped.is_set():
            try:
                conn, _ = self._lsock.accept()
            except OSError:
                return
            if self._dropped.is_set():
                conn.close()
                return
            threading.Thread(target=self._handle, args=(conn,), daemon=True).start()

    def _handle(self, conn):
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            if self.tls is not None:
                conn = self.tls.wrap_socket(conn, server_side=True)
            first = conn.recv(65536)
        except (OSError, ssl.SSLError):
            conn.close()
            return
        self.client_bytes.extend(first)
        if self.require_token is not None and self.require_token.encode() not in first:
            self.refused += 1
            with contextlib.suppress(OSError):  # a qi message header, then the door closes
                conn.sendall(QI_MAGIC + bytes(24))
            conn.close()
            return
        up = socket.create_connection(("127.0.0.1", self.target))
        up.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        up.sendall(first)
        self.accepted += 1
        self._socks += [conn, up]
        threading.Thread(target=self._pump, args=(conn, up, True), daemon=True).start()
        threading.Thread(target=self._pump, args=(up, conn, False), daemon=True).start()

    def _pump(self, a, b, from_client):
        try:
            while True:
                data = a.recv(65536)
                if not data:
                    break
                if from_client:
                    self.client_bytes.extend(data)
                b.sendall(data)
        except (OSError, ssl.SSLError):
            pass
        for s in (a, b):
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)
            with contextlib.suppress(OSError):
                s.close()

    def drop(self):
        """Cut every connection now and refuse new ones."""
        self._dropped.set()
        with contextlib.suppress(OSError):
            self._lsock.close()
        for s in list(self._socks):
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)
            with contextlib.suppress(OSError):
                s.close()

    close = drop


_EC = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]


def _openssl(*args: str, cwd: Path) -> None:
    exe = shutil.which("openssl")
    if exe is None:
        raise RuntimeError("the openssl command line is needed for the TLS tests")
    subprocess.run([exe, *args], check=True, capture_output=True, cwd=cwd)


@dataclass
class Certificate:
    """A server certificate and key (PEM files) and the server context that presents it."""

    cert: Path
    key: Path

    @property
    def fingerprint(self) -> str:
        """SHA-256 fingerprint as openssl prints it, lower-case hex without colons."""
        out = subprocess.run([shutil.which("openssl") or "openssl", "x509", "-noout",
                              "-fingerprint", "-sha256", "-in", str(self.cert)],
                             check=True, capture_output=True, text=True).stdout
        return out.strip().split("=", 1)[1].replace(":", "").lower()

    def server_context(self) -> ssl.SSLContext:
        ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
        ctx.load_cert_chain(str(self.cert), str(self.key))
        return ctx


def self_signed(tmp: Path, name: str = "robot", ip: str = "127.0.0.1") -> Certificate:
    """A fresh self-signed certificate for ``ip`` (openssl command line, EC P-256)."""
    tmp.mkdir(parents=True, exist_ok=True)
    _openssl("req", "-x509", *_EC, "-keyout", f"{name}.key", "-out", f"{name}.pem", "-days",
             "1", "-subj", f"/CN={ip}", "-addext", f"subjectAltName=IP:{ip}", cwd=tmp)
    return Certificate(tmp / f"{name}.pem", tmp / f"{name}.key")


def make_ca(tmp: Path) -> Certificate:
    """A fresh certificate authority (its certificate is the CA file clients trust)."""
    tmp.mkdir(parents=True, exist_ok=True)
    _openssl("req", "-x509", *_EC, "-keyout", "ca.key", "-out", "ca.pem", "-days", "1",
             "-subj", "/CN=cpgblocks test CA", "-addext", "basicConstraints=critical,CA:TRUE",
             "-addext", "keyUsage=critical,keyCertSign", cwd=tmp)
    return Certificate(tmp / "ca.pem", tmp / "ca.key")


def signed_by(ca: Certificate, tmp: Path, name: str = "robot",
              ip: str = "127.0.0.1") -> Certificate:
    """A server certificate for ``ip`` signed by ``ca``."""
    tmp.mkdir(parents=True, exist_ok=True)
    (tmp / f"{name}.ext").write_text(f"subjectAltName=IP:{ip}\n")
    _openssl("req", *_EC, "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={ip}",
             cwd=tmp)
    _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", str(ca.cert), "-CAkey", str(ca.key),
             "-CAcreateserial", "-out", f"{name}.pem", "-days", "1", "-extfile", f"{name}.ext",
             cwd=tmp)
    return Certificate(tmp / f"{name}.pem", tmp / f"{name}.key")
