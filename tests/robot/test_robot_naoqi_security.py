"""NAOqi credentials (robot and camera): never over plain TCP, never to an unverified TLS peer,
never in argv or a config file.

Every server here records the bytes it receives (after TLS, the decrypted ones). A test that
expects a refusal asserts the token is not among them; the tests that complete a connection do
so only over TLS verified against a CA file, a pinned fingerprint or the trust-on-first-use
record.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import ssl
import subprocess
import sys
import threading

import numpy as np
import pytest

pytest.importorskip("qi")

from robot_loopback import LoopbackRobot, Proxy, make_ca, self_signed, signed_by

from cpgblocks.core.errors import ParameterError
from cpgblocks.robot.backend import CMD_PORTS
from cpgblocks.robot.joints import DRIVEN_JOINTS, REST_POSTURE
from cpgblocks.robot.naoqi_backend import (
    NaoqiArm,
    NaoqiOptions,
    RobotConnectionError,
)
from cpgblocks.robot.naoqi_transport import KNOWN_ROBOTS, parse_url

TOKEN = "tok-7f3a9c"  # what must never arrive where it should not
REST = [REST_POSTURE[n] for n in DRIVEN_JOINTS]


class Recorder:
    """A TCP (or TLS) server that records what clients send and answers ``reply`` (or
    nothing)."""

    def __init__(self, tls: ssl.SSLContext | None = None, reply: bytes | None = None):
        self.tls, self.reply = tls, reply
        self.received = bytearray()
        self.connections = 0
        self._sock = socket.create_server(("127.0.0.1", 0))
        self.port = self._sock.getsockname()[1]
        self._conns: list[socket.socket] = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                conn, _ = self._sock.accept()
            except OSError:
                return
            self.connections += 1
            threading.Thread(target=self._handle, args=(conn,), daemon=True).start()

    def _handle(self, conn):
        try:
            if self.tls is not None:
                conn = self.tls.wrap_socket(conn, server_side=True)
            self._conns.append(conn)
            while True:
                data = conn.recv(65536)
                if not data:
                    break
                self.received.extend(data)
                if self.reply is not None:
                    conn.sendall(self.reply)
                    conn.close()
                    return
        except (OSError, ssl.SSLError):
            pass

    def close(self):
        self._sock.close()
        for c in self._conns:
            with contextlib.suppress(OSError):
                c.close()


@pytest.fixture
def robot():
    r = LoopbackRobot()
    yield r
    r.close()


@pytest.fixture
def config(tmp_path, monkeypatch):
    """A private user config folder (where trust on first use records robots)."""
    folder = tmp_path / "config"
    monkeypatch.setenv("CPGBLOCKS_CONFIG", str(folder))
    return folder


def _connect(url, **kw):
    kw.setdefault("emergency_stop_on_sigint", False)
    kw.setdefault("hold_time", 0.05)
    kw.setdefault("connect_timeout", 2.0)
    unit = NaoqiArm(NaoqiOptions(url=url, **kw))
    return unit, unit.initial_state({}, 1)


def _drive(unit, state, n=3):
    for k in range(n):
        state = unit.update(state, {p: np.array([[v]]) for p, v in zip(CMD_PORTS, REST,
                                                                         strict=True)},
                            0.02 * k, {})


def _connect_and_drive(url, **kw):
    """Connect, send three commands, close."""
    unit, state = _connect(url, **kw)
    try:
        _drive(unit, state)
    finally:
        unit.close()


# -- plain TCP -------------------------------------------------------------------------------------

def test_token_never_goes_over_plain_tcp(monkeypatch):
    listener = Recorder()
    try:
        monkeypatch.setenv("NAOQI_TOKEN", TOKEN)
        monkeypatch.setenv("NAOQI_USER", "nao")
        with pytest.raises(ParameterError, match="plain text over tcp://.*--insecure"):
            NaoqiArm.from_env(url=f"tcp://127.0.0.1:{listener.port}")
        with pytest.raises(ParameterError, match="plain text"):
            NaoqiOptions(url=f"tcp://127.0.0.1:{listener.port}", token=TOKEN)
    finally:
        listener.close()
    assert listener.connections == 0 and TOKEN.encode() not in listener.received


def test_cli_refuses_plain_tcp_with_a_token_from_the_environment(tmp_path):
    listener = Recorder()
    env = dict(os.environ, NAOQI_TOKEN=TOKEN, NAOQI_USER="nao")
    try:
        res = subprocess.run(
            [sys.executable, "-m", "cpgblocks.cli", "experiment", "frequency", "--robot", "naoqi",
             "--naoqi-url", f"tcp://127.0.0.1:{listener.port}", "--duration", "12",
             "--no-progress", "--out", str(tmp_path / "out")],
            capture_output=True, text=True, timeout=120, env=env)
    finally:
        listener.close()
    assert res.returncode == 2, res.stderr
    assert "plain text" in res.stderr and "Traceback" not in res.stderr
    assert TOKEN not in res.stderr + res.stdout
    assert listener.connections == 0 and TOKEN.encode() not in listener.received


def test_insecure_is_an_explicit_choice():
    opts = NaoqiOptions(url="tcp://127.0.0.1:9559", user="nao", token=TOKEN, insecure=True)
    assert opts.insecure and TOKEN not in repr(opts)  # accepted, and the token stays hidden


def test_a_server_that_does_not_speak_naoqi_is_named():
    http = Recorder(reply=b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
    try:
        with pytest.raises(RobotConnectionError, match="does not speak NAOqi.*HTTP/1.1 400"):
            _connect(f"tcp://127.0.0.1:{http.port}")
    finally:
        http.close()
    assert http.connections == 1


# -- URLs and ports --------------------------------------------------------------------------------

@pytest.mark.parametrize("url", ["tcps://10.0.0.1:99999", "tcp://10.0.0.1:0",
                                 "tcp://10.0.0.1:-5", "tcps://10.0.0.1:port"])
def test_ports_are_validated(url):
    with pytest.raises(ParameterError, match=r"port .* not allowed \(expected 1\.\.65535\)"):
        NaoqiOptions(url=url, user="nao", token=TOKEN)


def test_default_ports():
    assert parse_url("tcps://robot.local").port == 9503
    assert parse_url("tcp://10.0.0.2").port == 9559
    assert parse_url("tcps://[fe80::1]:9503").host == "fe80::1"


# -- TLS: CA file, pinned fingerprint, trust on first use ------------------------------------------

def test_certificate_not_signed_by_the_ca_is_refused_before_credentials(tmp_path):
    ca = make_ca(tmp_path / "ca")
    impostor = Recorder(tls=self_signed(tmp_path / "other").server_context())
    try:
        with pytest.raises(RobotConnectionError, match="not trusted.*no credential was sent"):
            _connect(f"tcps://127.0.0.1:{impostor.port}", user="nao", token=TOKEN,
                     ca_file=ca.cert)
        # Without any trust option the system store is used: a self-signed robot is refused,
        # and the message names the three ways to trust it.
        with pytest.raises(RobotConnectionError,
                           match="--naoqi-cert.*--naoqi-fingerprint.*--naoqi-tofu"):
            _connect(f"tcps://127.0.0.1:{impostor.port}", user="nao", token=TOKEN)
    finally:
        impostor.close()
    assert impostor.received == b""  # not one byte of application data, token or other


def test_certificate_for_another_address_is_refused(tmp_path):
    ca = make_ca(tmp_path / "ca")
    elsewhere = Recorder(tls=signed_by(ca, tmp_path / "srv", ip="10.9.9.9").server_context())
    try:
        with pytest.raises(RobotConnectionError, match="not trusted.*(mismatch|10.9.9.9)"):
            _connect(f"tcps://127.0.0.1:{elsewhere.port}", user="nao", token=TOKEN,
                     ca_file=ca.cert)
    finally:
        elsewhere.close()
    assert elsewhere.received == b""


def test_ca_signed_robot_is_driven(robot, tmp_path):
    ca = make_ca(tmp_path / "ca")
    proxy = Proxy(robot.port, tls=signed_by(ca, tmp_path / "srv").server_context(),
                  require_token=TOKEN)
    try:
        _connect_and_drive(f"tcps://127.0.0.1:{proxy.port}", user="nao", token=TOKEN,
                           ca_file=ca.cert)
    finally:
        proxy.close()
    assert proxy.accepted == 1 and len(robot.motion.named("setAngles")) == 3


def test_pinned_fingerprint(robot, tmp_path):
    cert = self_signed(tmp_path / "robot")
    other = self_signed(tmp_path / "other")
    proxy = Proxy(robot.port, tls=cert.server_context(), require_token=TOKEN)
    try:
        with pytest.raises(RobotConnectionError, match="not the pinned.*no credential"):
            _connect(f"tcps://127.0.0.1:{proxy.port}", user="nao", token=TOKEN,
                     fingerprint=other.fingerprint)
        assert TOKEN.encode() not in proxy.client_bytes and proxy.accepted == 0
        colons = ":".join(cert.fingerprint[i:i + 2] for i in range(0, 64, 2)).upper()
        _connect_and_drive(f"tcps://127.0.0.1:{proxy.port}", user="nao", token=TOKEN,
                           fingerprint=colons)  # openssl's format is accepted
    finally:
        proxy.close()
    assert proxy.accepted == 1


def test_bad_fingerprint_text_is_a_clear_error():
    with pytest.raises(ParameterError, match="not a SHA-256 fingerprint"):
        NaoqiOptions(url="tcps://10.0.0.1:9503", user="nao", token=TOKEN, fingerprint="abc")


def test_trust_on_first_use(robot, tmp_path, config):
    first = self_signed(tmp_path / "first")
    proxy = Proxy(robot.port, tls=first.server_context(), require_token=TOKEN)
    url = f"tcps://127.0.0.1:{proxy.port}"
    try:
        _connect_and_drive(url, user="nao", token=TOKEN, tofu=True)
        known = config / KNOWN_ROBOTS
        assert json.loads(known.read_text()) == {f"127.0.0.1:{proxy.port}": first.fingerprint}
        assert sorted(p.name for p in config.iterdir()) == [KNOWN_ROBOTS]  # no temp files
        unit, state = _connect(url, user="nao", token=TOKEN, tofu=True)  # same robot again
        unit.close()
    finally:
        proxy.close()
    # A robot known with the first certificate now presents another one: refused before any
    # credential is sent, and the record is kept.
    replaced = Recorder(tls=self_signed(tmp_path / "second").server_context())
    try:
        record = json.loads(known.read_text())
        record[f"127.0.0.1:{replaced.port}"] = first.fingerprint
        known.write_text(json.dumps(record))
        with pytest.raises(RobotConnectionError,
                           match="differs from the one recorded on first use.*remove its line"):
            _connect(f"tcps://127.0.0.1:{replaced.port}", user="nao", token=TOKEN, tofu=True)
    finally:
        replaced.close()
    assert replaced.received == b""
    assert json.loads(known.read_text())[f"127.0.0.1:{replaced.port}"] == first.fingerprint


def test_one_trust_option_at_a_time(tmp_path):
    ca = make_ca(tmp_path)
    with pytest.raises(ParameterError, match="one of --naoqi-cert, --naoqi-fingerprint"):
        NaoqiOptions(url="tcps://10.0.0.1:9503", user="nao", token=TOKEN, ca_file=ca.cert,
                     tofu=True)
    with pytest.raises(ParameterError, match="need tcps://"):
        NaoqiOptions(url="tcp://10.0.0.1:9559", tofu=True)


# -- Pepper's camera (ALVideoDevice): the same verified path -------------------------------------

@pytest.fixture(scope="module")
def camera(tmp_path_factory):
    """A loopback ALVideoDevice serving a short synthetic clip; yields its port."""
    pytest.importorskip("cv2")
    from cpgblocks.scenarios import ScenarioOptions
    from cpgblocks.vision.naoqi_sim import serve_video_device
    from cpgblocks.vision.synthetic import write_video

    clip, _ = write_video("frequency", ScenarioOptions(duration=1.0, t_change=0.5),
                          tmp_path_factory.mktemp("camera") / "clip.avi")
    with serve_video_device(clip) as url:
        yield parse_url(url).port


def test_camera_refuses_an_unverified_certificate_before_credentials(tmp_path, monkeypatch):
    from cpgblocks.vision.sources import FrameSourceError, NaoqiCameraSource

    monkeypatch.setenv("NAOQI_USER", "nao")
    monkeypatch.setenv("NAOQI_TOKEN", TOKEN)
    monkeypatch.setenv("CPGBLOCKS_CONFIG", str(tmp_path / "config"))
    impostor = Recorder(tls=self_signed(tmp_path / "other").server_context())
    url = f"tcps://127.0.0.1:{impostor.port}"
    try:
        with pytest.raises(FrameSourceError, match="camera.*not trusted.*no credential was sent"):
            NaoqiCameraSource(url)  # the system store: a self-signed robot is refused
        ca = make_ca(tmp_path / "ca")
        with pytest.raises(FrameSourceError, match="not trusted.*no credential was sent"):
            NaoqiCameraSource(NaoqiOptions.from_env(url, ca_file=ca.cert))
    finally:
        impostor.close()
    assert impostor.received == b""


def test_camera_never_sends_the_token_over_plain_tcp(monkeypatch):
    from cpgblocks.vision.sources import NaoqiCameraSource

    monkeypatch.setenv("NAOQI_USER", "nao")
    monkeypatch.setenv("NAOQI_TOKEN", TOKEN)
    server = Recorder()
    try:
        with pytest.raises(ParameterError, match="plain text over tcp://; refused"):
            NaoqiCameraSource(f"tcp://127.0.0.1:{server.port}")
    finally:
        server.close()
    assert server.connections == 0 and server.received == b""


def test_camera_through_a_verified_tls_robot(camera, tmp_path):
    from cpgblocks.vision.sources import NaoqiCameraSource

    cert = self_signed(tmp_path / "robot")
    proxy = Proxy(camera, tls=cert.server_context(), require_token=TOKEN)
    opts = NaoqiOptions(url=f"tcps://127.0.0.1:{proxy.port}", user="nao", token=TOKEN,
                        fingerprint=cert.fingerprint)
    try:
        with NaoqiCameraSource(opts, pace=False, max_frames=3) as cam:
            frames = list(cam)
            assert cam.status == "ok"
    finally:
        proxy.close()
    assert proxy.accepted == 1 and proxy.refused == 0  # the token went in the TLS handshake
    assert [f.image.shape for f in frames] == [(240, 320, 3)] * 3


# -- the token's sources ---------------------------------------------------------------------------

@pytest.mark.parametrize("given", [["--naoqi-token", TOKEN], [f"--naoqi-token={TOKEN}"],
                                   [f"--naoqi-tok={TOKEN}"]])
def test_token_on_the_command_line_is_refused_without_echo(given):
    res = subprocess.run(
        [sys.executable, "-m", "cpgblocks.cli", "experiment", "frequency", "--robot", "naoqi",
         "--naoqi-url", "tcps://10.0.0.1:9503", *given],
        capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "NAOQI_TOKEN" in res.stderr and "--naoqi-token-file" in res.stderr
    assert "process list" in res.stderr and TOKEN not in res.stderr + res.stdout


@pytest.mark.parametrize("key", ["naoqi_token", "naoqi-token"])
def test_token_in_a_config_file_is_refused_without_echo(tmp_path, capsys, key):
    from cpgblocks.cli import main

    config = tmp_path / "cpgblocks.toml"
    config.write_text(f'[experiment]\nnaoqi_url = "tcps://10.0.0.1:9503"\n{key} = "{TOKEN}"\n')
    code = main(["--config", str(config), "experiment", "frequency", "--robot", "naoqi",
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"[experiment] {key} is not accepted" in err
    assert "NAOQI_TOKEN" in err and "naoqi_token_file" in err and "--naoqi-token-file" in err
    assert TOKEN not in err and not (tmp_path / "out").exists()


def test_config_file_error_does_not_offer_the_token_key(tmp_path, capsys):
    from cpgblocks.cli import main

    config = tmp_path / "cpgblocks.toml"
    config.write_text('[experiment]\nnaoqi_tokn = "x"\n')
    assert main(["--config", str(config), "experiment", "frequency"]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'naoqi_tokn'" in err and "naoqi_token_file" in err
    assert "naoqi_token," not in err and not err.rstrip().endswith("naoqi_token")


def test_token_file(tmp_path, monkeypatch, caplog):
    monkeypatch.delenv("NAOQI_TOKEN", raising=False)
    f = tmp_path / "token"
    f.write_text(f"  {TOKEN}\n")
    f.chmod(0o600)
    opts = NaoqiOptions.from_env("tcps://10.0.0.1:9503", "nao", token_file=f)
    assert opts.token == TOKEN
    f.chmod(0o644)
    NaoqiOptions.from_env("tcps://10.0.0.1:9503", "nao", token_file=f)
    assert any("other users" in r.message for r in caplog.records)
    assert not any(TOKEN in r.getMessage() for r in caplog.records)
    f.write_text("\n")
    with pytest.raises(ParameterError, match="empty"):
        NaoqiOptions.from_env("tcps://10.0.0.1:9503", "nao", token_file=f)
    with pytest.raises(ParameterError, match="cannot read"):
        NaoqiOptions.from_env("tcps://10.0.0.1:9503", "nao", token_file=tmp_path / "missing")


def test_fingerprint_command_prints_the_pin(tmp_path):
    cert = self_signed(tmp_path)
    server = Recorder(tls=cert.server_context())
    try:
        res = subprocess.run([sys.executable, "-m", "cpgblocks.cli", "robot", "fingerprint",
                              f"tcps://127.0.0.1:{server.port}"],
                             capture_output=True, text=True, timeout=120)
    finally:
        server.close()
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[0] == cert.fingerprint  # openssl's DER, hashed independently
    assert server.received == b""
