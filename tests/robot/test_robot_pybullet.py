"""PyBullet backend: stripped URDF, the co-simulation unit, the identified servo fit."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("qibullet")

from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import ParameterError
from cpgblocks.robot import identify as ident
from cpgblocks.robot.backend import CMD_PORTS, POS_PORTS, make_backend
from cpgblocks.robot.joints import DRIVEN_JOINTS, REST_POSTURE
from cpgblocks.robot.pybullet_backend import (
    PyBulletArm,
    open_arm_physics,
    stripped_urdf,
)
from cpgblocks.robot.safety import SafetyLimits
from cpgblocks.robot.servo import load_fit, servo_for

REST = np.array([REST_POSTURE[n] for n in DRIVEN_JOINTS])


def _cmd(values, batch=1):
    v = np.atleast_2d(values).reshape(batch, 3)
    return {p: v[:, i:i + 1] for i, p in enumerate(CMD_PORTS)}


def test_stripped_urdf_has_no_geometry_and_keeps_inertia(tmp_path):
    path = stripped_urdf(tmp_path)
    root = ET.parse(path).getroot()
    assert not root.findall(".//visual") and not root.findall(".//collision")
    movable = [j.get("name") for j in root.findall("joint") if j.get("type") != "fixed"]
    assert movable == ["LShoulderPitch", "LShoulderRoll", "LElbowYaw"]
    masses = {link.get("name"): float(link.find("inertial/mass").get("value"))
              for link in root.findall("link") if link.find("inertial") is not None}
    assert masses["LBicep"] == pytest.approx(0.50527)
    assert masses["LForeArm"] == pytest.approx(0.16579)


def test_stripped_urdf_interrupted_while_written_leaves_no_file(tmp_path, monkeypatch):
    from cpgblocks.robot import pybullet_backend

    strip = pybullet_backend.strip_urdf

    def half_then_interrupt(src, dst, driven, frozen):
        dst.write_text("<robot>")  # a half-written file, then Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(pybullet_backend, "strip_urdf", half_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        stripped_urdf(tmp_path)
    assert list(tmp_path.iterdir()) == []  # neither a cached URDF nor a temporary file
    monkeypatch.setattr(pybullet_backend, "strip_urdf", strip)
    path = stripped_urdf(tmp_path)
    assert ET.parse(path).getroot().tag == "robot" and list(tmp_path.iterdir()) == [path]


def test_stripped_urdf_goes_to_the_user_cache_by_default(tmp_path, monkeypatch):
    monkeypatch.setenv("CPGBLOCKS_CACHE", str(tmp_path / "cache"))
    path = stripped_urdf()
    assert path.parent == tmp_path / "cache" / "urdf" and path.is_file()


def test_arm_holds_rest_against_gravity_and_tracks_steps():
    arm = PyBulletArm()
    with arm:
        st = arm.initial_state({}, 1)
        for k in range(50):  # 1 s at rest: gravity must not make it sag
            st = arm.update(st, _cmd(REST), 0.02 * k, {})
        pos = np.array([arm.output(st, {})[p][0, 0] for p in POS_PORTS])
        np.testing.assert_allclose(pos, REST, atol=2e-3)
        target = REST + np.array([0.2, -0.2, 0.2])
        for k in range(50, 100):
            st = arm.update(st, _cmd(target), 0.02 * k, {})
        pos = np.array([arm.output(st, {})[p][0, 0] for p in POS_PORTS])
        np.testing.assert_allclose(pos, target, atol=3e-3)
        assert st.safety[0].counts["position_clip"] == 0


def test_arm_never_leaves_the_safe_box_and_rejects_nan():
    lim = SafetyLimits.default()
    arm = PyBulletArm()
    with arm:
        st = arm.initial_state({}, 1)
        seq = [REST + 10.0] * 40 + [np.array([math.nan, 0.0, 0.0])] * 5 + [REST - 10.0] * 100
        pos = []
        for k, c in enumerate(seq):
            st = arm.update(st, _cmd(c), 0.02 * k, {})
            pos.append([arm.output(st, {})[p][0, 0] for p in POS_PORTS])
        pos = np.array(pos)
        assert st.safety[0].counts["nonfinite"] == 5
    assert np.all(pos >= lim.lower - 0.01) and np.all(pos <= lim.upper + 0.01)
    assert np.all(np.isfinite(pos))
    np.testing.assert_allclose(pos[-1], lim.lower, atol=0.01)


def test_batch_members_are_independent():
    arm = make_backend("pybullet")
    with arm:
        st = arm.initial_state({}, 2)
        cmds = np.stack([REST, REST + 0.2])
        for k in range(40):
            st = arm.update(st, _cmd(cmds, batch=2), 0.02 * k, {})
        out = arm.output(st, {})
    pos = np.column_stack([out[p][:, 0] for p in POS_PORTS])
    np.testing.assert_allclose(pos, cmds, atol=5e-3)


def test_closed_loop_in_the_scheduler():
    """A diagram: external sine → PyBulletArm; the measured position comes back as a signal."""
    arm = PyBulletArm()
    d = Diagram("pb_loop")
    d.add("arm", arm)
    for p in CMD_PORTS:
        d.expose_input(p, f"arm.{p}", unit="rad")
    inputs = {p: (lambda t, r=r: r + 0.2 * np.sin(2 * np.pi * np.asarray(t)))
              for p, r in zip(CMD_PORTS, REST, strict=True)}
    with arm:
        res = d.compile().simulate(2.0, 0.01, inputs=inputs)
    q = res["arm.pos_LElbowYaw"]
    assert np.ptp(q[res.time > 1.0]) == pytest.approx(0.4 * 10 ** (-0.39 / 20), rel=0.05)


def test_bad_options():
    with pytest.raises(ParameterError, match="whole number of physics steps"):
        PyBulletArm(period=0.015, physics_dt=0.002)
    with pytest.raises(ParameterError, match="dt = 0.5"):
        open_arm_physics(dt=0.5)
    with pytest.raises(ParameterError, match="fraction_max_speed = 1.5"):
        PyBulletArm(fraction_max_speed=1.5)
    with pytest.raises(ParameterError, match="tau_pos = 0.0001"):
        PyBulletArm(tau_pos=1e-4)


def test_lag_is_set_by_tau_pos_not_by_the_physics_step():
    """positionGain = dt/tau_pos: the 1 Hz phase lag does not depend on dt."""
    cmd = ident.protocol("LElbowYaw")[3].cmd  # 1 Hz sine
    phases = []
    for dt in (0.001, 0.002, 0.005):
        y = ident.physics_response("LElbowYaw", cmd, dt=dt)
        z = ident.harmonic(y[50:], 1.0, 0.02) / ident.harmonic(cmd[50:], 1.0, 0.02)
        phases.append(math.degrees(np.angle(z)))
    assert max(phases) - min(phases) < 1.0
    assert phases[1] == pytest.approx(-13.8, abs=1.0)


def test_harmonic_recovers_gain_and_phase():
    t = np.arange(200) * 0.02
    z = ident.harmonic(0.3 + 0.5 * np.sin(2 * np.pi * t - 0.4), 1.0, 0.02)
    assert abs(z) == pytest.approx(0.5, abs=1e-9)
    assert np.angle(z) == pytest.approx(-0.4, abs=1e-9)


def test_stored_fit_meets_acceptance():
    fit = load_fit()
    assert fit["accepted"] is True
    for j in DRIVEN_JOINTS:
        sines = [t for t in fit["joints"][j]["tests"] if "freq_hz" in t]
        assert [t["freq_hz"] for t in sines] == [0.5, 1.0, 2.0]
        for t in sines:
            assert t["rms_rad"] <= 0.01
            assert abs(t["gain_error_db"]) <= 1.0
            assert abs(t["phase_error_deg"]) <= 5.0


@pytest.mark.parametrize("joint", DRIVEN_JOINTS)
def test_fit_still_matches_physics_at_2hz(joint):
    """Re-run the hardest sine on the physics and on the fitted block."""
    exp = ident.protocol(joint)[-1]
    assert exp.freq == 2.0
    phys = ident.physics_response(joint, exp.cmd)
    block = servo_for(joint)
    model = ident.model_response(block, {}, exp.cmd, q0=REST_POSTURE[joint])
    m = ident.sine_metrics(exp.cmd, phys, model, exp.freq, exp.skip)
    assert m["rms_rad"] <= 0.01
    assert abs(m["gain_error_db"]) <= 1.0
    assert abs(m["phase_error_deg"]) <= 5.0
    assert m["physics_phase_deg"] < -20  # a real lag is being matched, not a trivial one


def test_fit_joint_recovers_stored_parameters(tmp_path):
    """The fitting routine itself, on one joint with a shortened protocol."""
    r = ident.fit_joint("LElbowYaw", n_periods=2, orders=(1,))
    stored = load_fit()["joints"]["LElbowYaw"]["model"]
    assert r["model"]["order"] == 1
    assert r["model"]["tau"] == pytest.approx(stored["tau"], rel=0.03)
    assert r["accepted"]
    json.dumps(r)  # JSON-ready
