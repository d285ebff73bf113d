"""JointCPG and the Fig. 2 Pepper left-arm controller: wiring, units, clipping, CPG3 input."""

import math

import numpy as np
import pytest

from cpgblocks.blocks.basic import Constant
from cpgblocks.controllers.joint_cpg import DEFAULTS, JointCPG, joint_cpg
from cpgblocks.controllers.pepper_left_arm import (
    JOINTS,
    REST_POSTURE,
    identified_servo_for,
    pepper_left_arm,
)
from cpgblocks.core.declaration import Port, SampledBlock
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import ParameterError
from cpgblocks.experiments.runner import run_experiment


def _cpg_run(t_end=40.0, f=0.45, pos=0.6, **kw):
    d = Diagram("top")
    d.add("cpg", joint_cpg("cpg", **kw))
    d.add("p", Constant("rad"), value=pos)
    d.connect("p.y", "cpg.pos_mes")
    d.expose_input("F", "cpg.F")
    return d.compile().simulate(t_end, 0.01, inputs={"F": lambda t: np.sin(2 * np.pi * f * t)})


@pytest.fixture(scope="module")
def cpg_result():
    return _cpg_run()


def test_joint_cpg_keeps_every_internal_signal_observable(cpg_result):
    r = cpg_result
    for name in ("cpg.E.V", "cpg.Fl.y", "cpg.fl_E.sigma_s", "cpg.al_F.A_f", "cpg.wl_E.eps",
                 "cpg.pf_F.PF", "cpg.mn_E.MN", "cpg.sn.SN", "cpg.rng.range", "cpg.out.out",
                 "cpg.neg.y"):
        assert name in r
    assert JointCPG is joint_cpg


def test_input_split_makes_the_cells_mirror_images(cpg_result):
    r, t = cpg_result, cpg_result.time
    k = t > 30
    VE, VF = r["cpg.E.V"][k], r["cpg.Fl.V"][k]
    assert np.max(np.abs(VE + VF)) < 0.02 * np.max(np.abs(VF))  # E gets −F, Fl gets +F
    assert np.max(np.abs(r["cpg.neg.y"] + np.sin(2 * np.pi * 0.45 * t))) < 1e-12
    assert np.ptp(r["cpg.out.out"][k]) > 0.2  # the output MN_E − MN_F is not zero


def test_sn_reads_position_in_degrees(cpg_result):
    sn = cpg_result["cpg.sn.SN"]
    assert np.allclose(sn, 1 / (1 + math.exp(-0.061342 * math.degrees(0.6))), rtol=1e-12)


@pytest.mark.parametrize("sign, expected", [("authors", 1), ("printed", -1)])
def test_output_sign_sets_phase(sign, expected):
    r = _cpg_run(t_end=30.0, output_sign=sign)
    k = r.time > 20
    c = np.corrcoef(np.sin(2 * np.pi * 0.45 * r.time[k]), r["cpg.out.out"][k])[0, 1]
    assert np.sign(c) == expected and abs(c) > 0.5


def test_joint_cpg_rejects_unknown_values():
    with pytest.raises(ParameterError, match="sigma_z"):
        joint_cpg("x", sigma_z=1.0)
    with pytest.raises(ParameterError, match="weighted"):
        joint_cpg("x", weighted="sometimes")
    assert DEFAULTS["nu"] == 20.0 and DEFAULTS["xi"] == 100.0


def test_arm_rests_with_no_input_and_commands_stay_in_limits():
    d = pepper_left_arm("simple")
    r = d.compile().simulate(5.0, 0.01, inputs={"F_H": 0.0, "F_V": 0.0})
    for j in JOINTS:
        assert np.allclose(r[f"cmd_{j}"], REST_POSTURE[j], atol=1e-12)
        assert np.allclose(r[f"pos_{j}"], REST_POSTURE[j], atol=1e-12)


def test_commands_are_clipped_to_joint_limits():
    d = pepper_left_arm("simple", cpg_options={"weighted": False})
    d.set("cpg1.out.gain", 50.0)  # SR: 0.6 ± up to 25 rad, limits 0.0087 … 1.562
    r = d.compile().simulate(20.0, 0.01,
                             inputs={"F_H": lambda t: np.sin(2 * np.pi * 0.5 * t), "F_V": 0.0})
    cmd = r["cmd_LShoulderRoll"]
    assert cmd.max() == pytest.approx(1.56207) and cmd.min() == pytest.approx(0.00872665)
    assert r.guards["cmd1.limit_clip"] > 0


def test_sn_of_each_cpg_reads_its_joint_position():
    d = pepper_left_arm("simple")
    r = d.compile().simulate(10.0, 0.01, inputs={"F_H": lambda t: np.sin(3 * t),
                                                  "F_V": lambda t: np.cos(3 * t)})
    for i, j in enumerate(JOINTS, start=1):
        expected = 1 / (1 + np.exp(-0.061342 * np.degrees(r[f"pos_{j}"])))
        assert np.allclose(r[f"cpg{i}.sn.SN"], expected, rtol=1e-12)
        assert np.ptp(r[f"pos_{j}"]) > 0.05


def test_default_servo_follows_the_identified_model():
    from cpgblocks.robot.servo import PepperJointServo, servo_for

    s = identified_servo_for("LShoulderRoll")
    assert isinstance(s, PepperJointServo)
    assert s.param("tau").default == servo_for("LShoulderRoll").param("tau").default
    d = pepper_left_arm()
    assert isinstance(d.blocks["servo1"], PepperJointServo)
    inp = {"F_H": lambda t: np.sin(2 * np.pi * 0.5 * np.asarray(t)), "F_V": 0.0}
    r = d.compile().simulate(10.0, 0.01, inputs=inp)
    simple = pepper_left_arm("simple").compile().simulate(10.0, 0.01, inputs=inp)
    # identified τ = 52.8 ms against the fallback's 50 ms, smooth against hard rate limit
    assert np.max(np.abs(r["pos_LShoulderRoll"] - simple["pos_LShoulderRoll"])) < 0.01
    with pytest.raises(ParameterError, match="servo_factory"):
        pepper_left_arm(42)


class _EchoArm(SampledBlock):
    """A stand-in for the PyBullet/NAOqi units: the position is the last command."""

    inputs = tuple(Port(f"cmd_{j}", unit="rad") for j in JOINTS)
    outputs = tuple(Port(f"pos_{j}", unit="rad") for j in JOINTS)

    def initial_state(self, params, batch):
        return np.array([[REST_POSTURE[j] for j in JOINTS]] * batch)

    def update(self, state, u, t, params):
        return np.column_stack([u[f"cmd_{j}"][:, 0] for j in JOINTS])

    def output(self, state, params):
        return {f"pos_{j}": state[:, i:i + 1] for i, j in enumerate(JOINTS)}


def test_arm_unit_closes_the_loop():
    d = pepper_left_arm(arm=_EchoArm(0.02))
    r = d.compile().simulate(5.0, 0.01, inputs={"F_H": lambda t: np.sin(3 * t), "F_V": 0.0})
    pos, cmd = r["pos_LShoulderRoll"], r["cmd_LShoulderRoll"]
    assert np.all(pos[1::2] == pos[0:-1:2])  # held over each 20 ms period
    assert np.max(np.abs(pos - cmd)) < 0.03  # the last command (cmd also reacts to SN)
    assert np.ptp(pos) > 0.2


@pytest.fixture(scope="module")
def cpg3_variants():
    out = {}
    for ro in (False, True, "window"):
        m = run_experiment("frequency", figures=False,
                           controller_options={"renormalize_cpg3": ro})
        out[ro] = m["joints"]["LElbowYaw"]["halves"]
    return out


def test_cpg3_input_renormalisation_speeds_up_its_learning(cpg3_variants):
    """Measured (frequency interaction, EY fast half, input 0.9 Hz): CPG2's offset as is
    → f0 0.55 Hz (−39 %); fixed gain 2/rad → 0.74 Hz (−17 %); window renormalisation
    (default) → 0.91 Hz (+1.4 %)."""
    err = {k: abs(v[1]["f0_rel_error"]) for k, v in cpg3_variants.items()}
    assert err["window"] < 0.03
    assert err[False] > 0.2 and err[True] > 0.1
    assert cpg3_variants["window"][1]["input_amplitude"] == pytest.approx(1.0, abs=0.02)
    assert cpg3_variants[False][1]["input_amplitude"] < 0.4
