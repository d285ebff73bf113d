"""Safety layer: property tests of the command filter, watchdog latency, SIGINT stop."""

from __future__ import annotations

import logging
import math
import signal
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cpgblocks.core.errors import Interrupted, ParameterError, SimulationError
from cpgblocks.robot.joints import DRIVEN_JOINTS, REST_POSTURE, load_joint_table
from cpgblocks.robot.safety import EmergencyStop, SafetyLayer, SafetyLimits, Watchdog

LIM = SafetyLimits.default()
REST = [REST_POSTURE[n] for n in DRIVEN_JOINTS]

wild = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-3.0, 3.0),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0]),
)
vectors = st.lists(wild, min_size=3, max_size=3)
steps = st.sampled_from([0.001, 0.01, 0.02, 0.1, 1.0])


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seq=st.lists(st.tuples(vectors, steps), min_size=1, max_size=30),
       start=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))
def test_no_command_leaves_limits_or_exceeds_velocity(seq, start):
    layer = SafetyLayer(LIM, initial=start)
    prev = layer.last.copy()
    assert np.all(prev >= LIM.lower) and np.all(prev <= LIM.upper)
    for cmd, dt in seq:
        out = layer.filter(cmd, dt)
        assert np.all(np.isfinite(out))
        assert np.all(out >= LIM.lower) and np.all(out <= LIM.upper)
        assert np.all(np.abs(out - prev) <= LIM.vmax * dt * (1 + 1e-12))
        prev = out


def test_limits_are_urdf_minus_margin_and_half_velocity():
    table = load_joint_table()
    lim = SafetyLimits.default(margin=0.05, velocity_fraction=0.5)
    for i, n in enumerate(DRIVEN_JOINTS):
        assert lim.lower[i] == pytest.approx(table[n].lower + 0.05)
        assert lim.upper[i] == pytest.approx(table[n].upper - 0.05)
        assert lim.vmax[i] == pytest.approx(0.5 * table[n].velocity)
    # The rest posture ± 0.5 rad is inside the safe box.
    assert np.all(np.array(REST) - 0.5 > lim.lower) and np.all(np.array(REST) + 0.5 < lim.upper)


def test_interventions_are_counted_and_logged(caplog):
    layer = SafetyLayer(LIM, initial=REST)
    with caplog.at_level(logging.INFO, "cpgblocks.robot.safety"):
        out = layer.filter([math.nan, REST[1], REST[2]], 0.02, t=1.0)
        np.testing.assert_array_equal(out, REST)
        out = layer.filter([REST[0], 50.0, REST[2]], 0.02)
        assert out[1] == pytest.approx(REST[1] + LIM.vmax[1] * 0.02)
    assert layer.counts == {"nonfinite": 1, "position_clip": 1, "velocity_clip": 1}
    text = "\n".join(r.getMessage() for r in caplog.records)
    assert "LShoulderRoll=nan" in text and "t = 1.000 s" in text
    assert "LShoulderPitch command 50.0000 rad clipped to" in text
    assert "exceeds" in text


def test_within_box_slow_commands_pass_unchanged():
    layer = SafetyLayer(LIM, initial=REST)
    cmd = np.array(REST) + 0.01
    np.testing.assert_array_equal(layer.filter(cmd, 0.02), cmd)
    assert layer.counts == {"nonfinite": 0, "position_clip": 0, "velocity_clip": 0}


def test_bad_arguments_raise():
    layer = SafetyLayer(LIM, initial=REST)
    with pytest.raises(SimulationError, match="dt = 0"):
        layer.filter(REST, 0.0)
    with pytest.raises(SimulationError, match="2 values, expected 3"):
        layer.filter(REST[:2], 0.02)
    with pytest.raises(ParameterError, match="margin = 0.9"):
        SafetyLimits.default(margin=0.9)
    with pytest.raises(ParameterError, match="lower .* must be below upper"):
        SafetyLimits(("a",), np.array([1.0]), np.array([0.5]), np.array([1.0]))
    with pytest.raises(ParameterError, match="initial command"):
        SafetyLayer(LIM, initial=[math.nan, 0.0, 0.0])


def test_watchdog_latency_within_100_ms():
    fired = []
    wd = Watchdog(lambda reason, lat: fired.append((time.monotonic(), lat)), timeout=0.06)
    wd.start()
    for _ in range(15):  # a healthy 20 ms loop: no trip
        time.sleep(0.02)
        wd.kick()
    assert not wd.tripped
    t_stall = time.monotonic()
    wd.kick()
    time.sleep(0.3)
    wd.stop()
    assert len(fired) == 1
    assert fired[0][0] - t_stall <= 0.100
    assert 0.06 <= wd.latency <= 0.100


def test_watchdog_trips_once():
    fired = []
    wd = Watchdog(lambda reason, lat: fired.append(reason), timeout=0.05)
    wd.trip("manual")
    wd.trip("again")
    assert fired == ["manual"] and wd.reason == "manual"
    with pytest.raises(ParameterError, match="poll"):
        Watchdog(lambda r, lat: None, timeout=0.001, poll=0.005)


def test_sigint_triggers_emergency_stop():
    stopped = []
    previous = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt), EmergencyStop(stopped.append) as es:
        assert es.installed
        signal.raise_signal(signal.SIGINT)
    assert stopped == ["SIGINT emergency stop"]
    assert signal.getsignal(signal.SIGINT) is previous


def test_a_second_signal_cannot_cut_the_emergency_stop_short():
    steps = []

    def stop(reason):  # hold, then a second Ctrl-C (or SIGTERM) in the middle, then rest
        steps.append(("hold", reason))
        signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGTERM)
        steps.append(("rest", reason))

    previous = {s: signal.getsignal(s) for s in EmergencyStop.SIGNALS}
    with pytest.raises(Interrupted) as info, EmergencyStop(stop):
        signal.raise_signal(signal.SIGTERM)
    assert info.value.signum == signal.SIGTERM
    assert steps == [("hold", "SIGTERM emergency stop"), ("rest", "SIGTERM emergency stop")]
    assert {s: signal.getsignal(s) for s in previous} == previous


def test_emergency_stop_outside_main_thread_is_not_installed():
    result = []

    def worker():
        with EmergencyStop(lambda r: None) as es:
            result.append(es.installed)

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert result == [False]
