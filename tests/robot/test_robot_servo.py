"""PepperJointServo and CommandHold, simulated through the core scheduler."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import ParameterError
from cpgblocks.robot.backend import ServoFactory, make_backend
from cpgblocks.robot.joints import joint_spec
from cpgblocks.robot.servo import CommandHold, PepperJointServo, load_fit, servo_for


def _sim(servo, cmd, t_end=1.0, dt=0.001, hold=True, y0=None):
    d = Diagram("servo_test")
    d.add("servo", servo)
    if hold:
        d.add("hold", CommandHold(y0=servo.states[0].start if y0 is None else y0))
        d.connect("hold.y", "servo.cmd")
        d.expose_input("u", "hold.u")
    else:
        d.expose_input("u", "servo.cmd")
    return d.compile().simulate(t_end, dt, inputs={"u": cmd})


def test_factory_uses_identified_parameters_and_urdf_limits():
    fit = load_fit()
    s = servo_for("LShoulderPitch")
    p = {q.name: q.default for q in s.params}
    assert p["tau"] == pytest.approx(fit["joints"]["LShoulderPitch"]["model"]["tau"])
    assert p["vmax"] == pytest.approx(7.33998)
    assert (p["lower"], p["upper"]) == (-2.08567, 2.08567)
    assert s.states[0].start == 1.0  # rest posture
    assert {q.name: q.unit for q in s.params}["tau"] == "s"
    assert all(q.description for q in s.params)


def test_small_step_is_a_first_order_lag():
    s = servo_for("LElbowYaw")
    tau = s.param("tau").default
    q0 = s.states[0].start
    r = _sim(s, q0 + 0.05, t_end=0.5, hold=False)
    t, q = r.time, r["servo.pos"]
    i = np.searchsorted(t, tau)
    assert (q[i] - q0) / 0.05 == pytest.approx(1 - math.exp(-1), abs=0.02)
    assert q[-1] == pytest.approx(q0 + 0.05, abs=1e-4)
    assert r.guards["servo.rate_limit"] == 0


def test_large_step_is_rate_limited_to_fraction_of_vmax():
    s = servo_for("LShoulderPitch", fraction_max_speed=0.2)
    vlim = 0.2 * 7.33998
    r = _sim(s, -1.0, t_end=2.0, hold=False)
    v = np.abs(np.diff(r["servo.pos"]) / np.diff(r.time))
    assert v.max() <= vlim * 1.0001
    assert v.max() >= 0.98 * vlim
    assert r.guards["servo.rate_limit"] > 0


def test_command_beyond_limit_is_clipped():
    s = servo_for("LShoulderRoll")
    r = _sim(s, 3.0, t_end=1.5, hold=False)
    assert r["servo.pos"].max() <= joint_spec("LShoulderRoll").upper + 1e-9
    assert r["servo.pos"][-1] == pytest.approx(1.56207, abs=1e-4)
    assert r.guards["servo.joint_limit_clip"] > 0


def test_command_hold_samples_every_20_ms():
    s = servo_for("LElbowYaw")
    q0 = s.states[0].start
    r = _sim(s, lambda t: q0 + 0.1 * np.asarray(t), t_end=0.1, dt=0.001)
    held = r["hold.y"]
    t = r.time
    for k in range(5):
        seg = held[(t >= 0.02 * k + 1e-9) & (t < 0.02 * (k + 1) - 1e-9)]
        assert np.allclose(seg, q0 + 0.1 * 0.02 * k)


def test_command_hold_block_directly():
    h = CommandHold(size=2, y0=0.5)
    st = h.initial_state({}, 3)
    assert st["held"].shape == (3, 2) and np.all(st["held"] == 0.5)
    st = h.update(st, {"u": np.ones((3, 2))}, 0.0, {})
    assert np.all(h.output(st, {})["y"] == 1.0)
    with pytest.raises(ParameterError, match="period"):
        CommandHold(period=-1)
    with pytest.raises(ParameterError, match="size"):
        CommandHold(size=0)


def test_parameter_and_joint_errors():
    with pytest.raises(ParameterError, match=r"tau = 50.0 .*\[0.001, 10.0\]"):
        PepperJointServo("LElbowYaw", tau=50.0)
    with pytest.raises(ParameterError, match="unknown joint 'RKnee'"):
        servo_for("RKnee")
    with pytest.raises(ParameterError, match="start q0 for joint LShoulderRoll = -1.0"):
        PepperJointServo("LShoulderRoll", q0=-1.0)
    with pytest.raises(ParameterError, match="not driven"):
        ServoFactory()("LElbowRoll")
    with pytest.raises(ParameterError, match="robot backend 'gazebo' unknown"):
        make_backend("gazebo")


def test_servo_factory_from_make_backend():
    f = make_backend("servo", fraction_max_speed=0.5)
    blocks = [f(j) for j in f.joints]
    assert [b.joint.name for b in blocks] == ["LShoulderRoll", "LShoulderPitch", "LElbowYaw"]
    assert all(b.param("fraction_max_speed").default == 0.5 for b in blocks)
    assert f.hold().period == 0.02


def test_second_order_servo_is_critically_damped_and_matches_first_order_slowly():
    s2 = PepperJointServo("LElbowYaw", tau=0.05, tau_v=0.0125, order=2)  # tau_v = tau/4
    assert [st.name for st in s2.states] == ["q", "qd"]
    q0 = s2.states[0].start
    r = _sim(s2, q0 + 0.05, t_end=0.6, hold=False)
    q = r["servo.pos"]
    assert q.max() <= q0 + 0.05 + 1e-6  # no overshoot at critical damping
    assert q[-1] == pytest.approx(q0 + 0.05, abs=1e-4)
    s1 = PepperJointServo("LElbowYaw", tau=0.05)
    assert [st.name for st in s1.states] == ["q"]
    with pytest.raises(ParameterError, match="no parameter 'tau_v'"):
        s1.param("tau_v")
    with pytest.raises(ParameterError, match="order = 3"):
        PepperJointServo("LElbowYaw", order=3)


def test_identified_servo_is_stable_at_the_controller_step():
    """RK4 at 10 ms (the controller's step) with the identified servo: no blow-up."""
    for j in ("LShoulderRoll", "LShoulderPitch", "LElbowYaw"):
        s = servo_for(j)
        q0 = s.states[0].start
        r = _sim(s, lambda t, q0=q0: q0 + 0.3 * np.sin(2 * np.pi * np.asarray(t)), t_end=3.0,
                 dt=0.01)
        q = r["servo.pos"][r.time > 1.0]
        assert np.ptp(q) == pytest.approx(0.6 * 10 ** (-0.39 / 20), rel=0.05)
