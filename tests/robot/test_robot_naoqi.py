"""NAOqi backend against a qi ALMotion service on loopback (servo-model backed)."""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import threading
import time

import numpy as np
import pytest

pytest.importorskip("qi")

from robot_loopback import ALLOWED, LoopbackRobot, Proxy, self_signed

from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import Interrupted, ParameterError, SimulationError
from cpgblocks.robot.backend import CMD_PORTS, POS_PORTS, make_backend
from cpgblocks.robot.joints import DRIVEN_JOINTS, REST_POSTURE
from cpgblocks.robot.naoqi_backend import NaoqiArm, NaoqiOptions, RobotConnectionError
from cpgblocks.robot.safety import SafetyLimits

REST = np.array([REST_POSTURE[n] for n in DRIVEN_JOINTS])
BOUND = 0.100  # watchdog requirement (s)


@pytest.fixture
def robot():
    r = LoopbackRobot()
    yield r
    r.close()


def _unit(url, **kw):
    kw.setdefault("emergency_stop_on_sigint", False)
    kw.setdefault("hold_time", 0.05)
    return NaoqiArm(NaoqiOptions(url=url, **kw))


def _cmd(values):
    return {p: np.array([[v]]) for p, v in zip(CMD_PORTS, values, strict=True)}


def _holds(robot, wait=1.0):
    """The hold commands the robot received; waits up to ``wait`` s for the first one (the
    backend stops before its hold command has crossed the link; the bound is checked on the
    robot's receive time)."""
    deadline = time.monotonic() + wait
    while True:
        holds = [c for c in robot.motion.named("setAngles") if c[2][2] == 0.1]
        if holds or time.monotonic() > deadline:
            return holds
        time.sleep(0.005)


def _run(unit, state, commands, t0=0.0):
    """Drive ``unit`` with a list of command vectors at 20 ms; return the outputs."""
    outs = []
    for k, c in enumerate(commands):
        state = unit.update(state, _cmd(c), t0 + 0.02 * k, {})
        o = unit.output(state, {})
        outs.append([o[p][0, 0] for p in POS_PORTS])
    return np.array(outs)


def test_normal_interaction_in_the_scheduler(robot):
    unit = make_backend("naoqi", url=robot.url, emergency_stop_on_sigint=False)
    d = Diagram("naoqi_loop")
    d.add("arm", unit)
    for n, p in zip(DRIVEN_JOINTS, CMD_PORTS, strict=True):
        d.expose_input(p, f"arm.{p}", unit="rad")
        d.expose_output(f"pos_{n}", f"arm.pos_{n}")
    amp, f = 0.2, 1.0
    inputs = {p: (lambda t, r=r: r + amp * np.sin(2 * np.pi * f * np.asarray(t)))
              for p, r in zip(CMD_PORTS, REST, strict=True)}
    with unit:
        t0 = time.monotonic()
        res = d.compile().simulate(1.0, 0.01, inputs=inputs)
        wall = time.monotonic() - t0
    m = robot.motion
    names = [c[0] for c in m.calls]
    assert set(names) <= ALLOWED
    assert names[0] == "wakeUp"
    assert m.named("setStiffnesses")[0][2] == (list(DRIVEN_JOINTS), 1.0)
    sets = m.named("setAngles")
    assert len(sets) == 51  # hits at 0, 0.02, …, 1.0 s
    assert all(s[2][0] == list(DRIVEN_JOINTS) and s[2][2] == 0.5 for s in sets)
    assert all(g[2][1] is True for g in m.named("getAngles"))
    assert names[-1] == "rest"
    assert wall >= 0.95  # paced to ALMotion's real-time cycle
    # SN reads the measured positions: they follow the sine with the servo lag.
    pos = res["arm.pos_LShoulderPitch"]
    tt = res.time
    late = tt > 0.5
    ref = REST[1] + amp * np.sin(2 * np.pi * f * tt)
    assert np.max(np.abs(pos[late] - ref[late])) < 0.1
    assert np.ptp(pos[late]) > 0.2


def test_controller_stall_holds_then_rests_within_bound(robot):
    unit = _unit(robot.url)
    state = unit.initial_state({}, 1)
    try:
        _run(unit, state, [REST] * 10)
        t_last = time.monotonic()
        time.sleep(0.4)  # the controller stalls
        holds = _holds(robot)
        assert len(holds) == 1
        assert holds[0][1] - t_last <= BOUND
        assert robot.motion.named("rest")
        assert state.watchdog.latency <= BOUND
        with pytest.raises(SimulationError, match="stopped by the safety layer"):
            unit.update(state, _cmd(REST), 0.2, {})
    finally:
        unit.close()
    assert len(robot.motion.named("rest")) == 1  # rest once, not again on close


def test_slow_replies_trip_the_watchdog_within_bound(robot, caplog):
    unit = _unit(robot.url)
    state = unit.initial_state({}, 1)
    try:
        _run(unit, state, [REST] * 5)
        last_reply = robot.motion.named("getAngles")[-1][1]
        robot.motion.reply_delay = 0.3
        with caplog.at_level(logging.WARNING, "cpgblocks.robot"):
            for k in range(5, 40):
                try:
                    unit.update(state, _cmd(REST), 0.02 * k, {})
                except SimulationError:
                    break
            else:
                pytest.fail("the backend kept going with 300 ms replies")
        holds = _holds(robot)
        assert holds and holds[0][1] - last_reply <= BOUND
        assert state.watchdog.latency <= BOUND
        assert any("slower than" in r.message for r in caplog.records)
    finally:
        robot.motion.reply_delay = 0.0
        unit.close()
    assert robot.motion.named("rest")


def test_connection_dropped_mid_run(robot, caplog):
    proxy = Proxy(robot.port)
    unit = _unit(f"tcp://127.0.0.1:{proxy.port}")
    state = unit.initial_state({}, 1)
    try:
        _run(unit, state, [REST] * 10)
        n_before = len(robot.motion.named("setAngles"))
        proxy.drop()
        t_drop = time.monotonic()
        with caplog.at_level(logging.WARNING, "cpgblocks.robot"), \
                pytest.raises(SimulationError, match="connection lost|stopped"):
            for k in range(10, 30):
                unit.update(state, _cmd(REST + 0.1), 0.02 * k, {})
        assert state.watchdog.tripped
        assert state.watchdog.trip_time - t_drop <= BOUND
        assert state.watchdog.latency <= BOUND
        assert len(robot.motion.named("setAngles")) == n_before  # nothing got through
    finally:
        unit.close()
        proxy.close()


def test_commands_beyond_limits_are_clipped_and_rate_limited(robot):
    unit = _unit(robot.url)
    state = unit.initial_state({}, 1)
    lim = SafetyLimits.default()
    try:
        wild = [REST + s * np.array([5.0, -9.0, 30.0]) for s in (1, -1) for _ in range(15)]
        _run(unit, state, wild)
    finally:
        unit.close()
    sent = np.array([c[2][1] for c in robot.motion.named("setAngles")])
    assert len(sent) == 30
    assert np.all(sent >= lim.lower - 1e-12) and np.all(sent <= lim.upper + 1e-12)
    steps = np.abs(np.diff(sent, axis=0))
    assert np.all(steps <= lim.vmax * 0.02 + 1e-9)
    assert np.any(np.isclose(sent, lim.upper)) or np.any(np.isclose(sent, lim.lower))


def test_nan_commands_hold_the_last_safe_command(robot, caplog):
    unit = _unit(robot.url)
    state = unit.initial_state({}, 1)
    try:
        cmds = [REST] * 5 + [np.array([math.nan, REST[1], math.inf])] * 3 + [REST] * 2
        with caplog.at_level(logging.WARNING, "cpgblocks.robot.safety"):
            _run(unit, state, cmds)
    finally:
        unit.close()
    sent = np.array([c[2][1] for c in robot.motion.named("setAngles")])
    assert np.all(np.isfinite(sent))
    np.testing.assert_array_equal(sent[5], sent[4])
    np.testing.assert_array_equal(sent[7], sent[4])
    assert sum("non-finite" in r.message for r in caplog.records) == 3


def test_tcps_with_credentials_from_env(robot, tmp_path, monkeypatch):
    cert = self_signed(tmp_path)
    proxy = Proxy(robot.port, tls=cert.server_context(), require_token="s3cr3t-token")
    monkeypatch.setenv("NAOQI_USER", "nao")
    monkeypatch.setenv("NAOQI_TOKEN", "s3cr3t-token")
    monkeypatch.setenv("NAOQI_URL", f"tcps://127.0.0.1:{proxy.port}")
    unit = make_backend("naoqi", emergency_stop_on_sigint=False, fingerprint=cert.fingerprint)
    assert unit.options.user == "nao" and "s3cr3t" not in repr(unit.options)
    state = unit.initial_state({}, 1)
    try:
        out = _run(unit, state, [REST] * 10)
    finally:
        unit.close()
        proxy.close()
    assert proxy.accepted == 1 and proxy.refused == 0
    assert b"s3cr3t-token" in proxy.client_bytes and b"nao" in proxy.client_bytes
    assert len(robot.motion.named("setAngles")) == 10
    np.testing.assert_allclose(out[-1], REST, atol=0.02)


def test_authentication_failure_is_clear_and_sends_nothing(robot, tmp_path):
    cert = self_signed(tmp_path)
    proxy = Proxy(robot.port, tls=cert.server_context(), require_token="right-token")
    unit = _unit(f"tcps://127.0.0.1:{proxy.port}", user="nao", token="wrong-token",
                 fingerprint=cert.fingerprint)
    try:
        with pytest.raises(RobotConnectionError, match="authentication refused.*no command"):
            unit.initial_state({}, 1)
    finally:
        proxy.close()
    assert proxy.refused >= 1 and proxy.accepted == 0
    assert robot.motion.calls == []


def test_options_are_checked(monkeypatch):
    monkeypatch.delenv("NAOQI_URL", raising=False)
    monkeypatch.delenv("NAOQI_TOKEN", raising=False)
    monkeypatch.delenv("NAOQI_USER", raising=False)
    with pytest.raises(ParameterError, match="NAOqi url missing"):
        NaoqiOptions.from_env()
    with pytest.raises(ParameterError, match="needs a user and a token"):
        NaoqiOptions(url="tcps://10.0.0.1:9503")
    with pytest.raises(ParameterError, match="must start with tcp"):
        NaoqiOptions(url="http://10.0.0.1")
    with pytest.raises(ParameterError, match="watchdog_timeout = 0.5"):
        NaoqiOptions(url="tcp://10.0.0.1:9559", watchdog_timeout=0.5)
    with pytest.raises(SimulationError, match="batch = 2"):
        NaoqiArm(NaoqiOptions(url="tcp://127.0.0.1:1")).initial_state({}, 2)


def test_connection_refused_is_a_clear_error():
    unit = _unit("tcp://127.0.0.1:1")
    with pytest.raises(RobotConnectionError, match="tcp://127.0.0.1:1 failed.*no command"):
        unit.initial_state({}, 1)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_are_an_emergency_stop(robot, sig):
    unit = NaoqiArm(NaoqiOptions(url=robot.url, hold_time=0.05))  # the signal handlers on
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    state = unit.initial_state({}, 1)
    try:
        _run(unit, state, [REST] * 5)
        with pytest.raises(Interrupted) as info:
            signal.raise_signal(sig)
        assert info.value.signum == sig
        holds = _holds(robot)
        assert len(holds) == 1 and robot.motion.named("rest")
        assert state.watchdog.reason == f"{sig.name} emergency stop"
    finally:
        unit.close()
    assert {s: signal.getsignal(s) for s in previous} == previous
    assert len(robot.motion.named("rest")) == 1


def test_sigterm_during_an_experiment_holds_then_rests_and_keeps_the_partial_run(
        robot, tmp_path, monkeypatch, capsys):
    from cpgblocks.cli import main

    for name in ("NAOQI_URL", "NAOQI_USER", "NAOQI_TOKEN"):
        monkeypatch.delenv(name, raising=False)

    def terminate_once_driven():  # the run has started when ALMotion gets commands
        deadline = time.monotonic() + 120
        while len(robot.motion.named("setAngles")) < 25 and time.monotonic() < deadline:
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=terminate_once_driven, daemon=True).start()
    out = tmp_path / "out"
    code = main(["experiment", "frequency", "--robot", "naoqi", "--naoqi-url", robot.url,
                 "--duration", "30", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 128 + signal.SIGTERM
    assert "interrupted by SIGTERM" in err and "marked partial" in err
    calls = robot.motion.calls
    holds = [k for k, c in enumerate(calls) if c[0] == "setAngles" and c[2][2] == 0.1]
    rests = [k for k, c in enumerate(calls) if c[0] == "rest"]
    assert len(holds) == 1 and len(rests) == 1 and holds[0] < rests[0]  # hold, then rest
    assert not [c for c in calls[rests[0]:] if c[0] == "setAngles"]  # nothing after the rest
    metrics = json.loads((out / "frequency.partial" / "metrics.json").read_text())
    assert metrics["partial"] is True and metrics["robot"] == "naoqi"
    assert 0.3 < metrics["recorded_s"] < 30
    assert not (out / "frequency").exists()  # no complete run is claimed
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
