"""Blocks of the plastic CPG: eqs. (3)–(10) and the signal conditioning."""

import math

import numpy as np
import pytest

from cpgblocks.blocks.basic import Constant, SineSource
from cpgblocks.blocks.conditioning import (
    InputNormalizer,
    LowPass,
    SampleHold,
    Saturation,
    WindowRange,
)
from cpgblocks.blocks.neurons import Motoneuron, PatternFormation, RSCell, SensoryNeuron
from cpgblocks.blocks.output import JointCommand, MotorOutput
from cpgblocks.blocks.plasticity import AmplitudeLearning, FrequencyLearning, InputWeightLearning
from cpgblocks.blocks.servo_simple import SimpleServo, simple_servo_for
from cpgblocks.controllers.reference import forced_rs_pair
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import ParameterError


def run_block(block, inputs, t_end=0.1, dt=0.01, start=None, **params):
    """Simulate one block with constant inputs; returns the result."""
    d = Diagram("t")
    d.add("b", block, start=start, **params)
    for name, value in inputs.items():
        d.add(f"c_{name}", Constant(block.input_port(name).unit), value=value)
        d.connect(f"c_{name}.y", f"b.{name}")
    return d.compile().simulate(t_end, dt)


def test_sensory_neuron_takes_radians_and_evaluates_eq4_in_degrees():
    r = run_block(SensoryNeuron(), {"pos": 0.5})
    deg = 0.5 * 180 / math.pi  # 28.65°
    assert r["b.SN"][-1] == pytest.approx(1 / (1 + math.exp(-0.061342 * deg)), rel=1e-12)
    assert r["b.SN"][-1] == pytest.approx(0.8528, abs=1e-4)
    # with the angle fed in degrees directly
    r = run_block(SensoryNeuron(), {"pos": 28.6479}, deg_per_unit=1.0)
    assert r["b.SN"][-1] == pytest.approx(0.8528, abs=1e-4)
    assert run_block(SensoryNeuron(), {"pos": 0.0})["b.SN"][-1] == pytest.approx(0.5)


def test_pattern_formation_and_motoneuron():
    assert run_block(PatternFormation(), {"V": 2.0})["b.PF"][-1] == pytest.approx(
        1 / (1 + math.exp(-1.0)))
    r = run_block(Motoneuron(), {"PF": 0.7, "SN": 0.5})
    assert r["b.MN"][-1] == pytest.approx(1 / (1 + math.exp(3 * 0.2)))


@pytest.mark.parametrize("sign, expected", [("authors", 2.0 * 0.6 * 0.1),
                                            ("printed", -2.0 * 0.6 * 0.1)])
def test_motor_output_eq10_sign(sign, expected):
    r = run_block(MotorOutput(weighted=True, sign=sign), {"MN_E": 0.6, "MN_F": 0.5, "range": 0.6},
                  gain=2.0)
    assert r["b.out"][-1] == pytest.approx(expected)


def test_motor_output_eq6_unweighted():
    r = run_block(MotorOutput(weighted=False), {"MN_E": 0.7, "MN_F": 0.2})
    assert r["b.out"][-1] == pytest.approx(0.5)
    with pytest.raises(ParameterError, match="sign"):
        MotorOutput(sign="up")


def test_joint_command_clips_to_limits():
    r = run_block(JointCommand(), {"offset": 0.3}, rest=1.4, lower=0.0, upper=1.5)
    assert r["b.cmd"][-1] == pytest.approx(1.5)
    assert r.guards["b.limit_clip"] > 0
    r = run_block(JointCommand(), {"offset": -0.3}, rest=1.0, lower=0.0, upper=1.5)
    assert r["b.cmd"][-1] == pytest.approx(0.7)
    assert r.guards["b.limit_clip"] == 0


def test_frequency_learning_rate_and_guards():
    # dσs/dt = 2 ε F √(τm τs (1+σs−σf)) y / √(V²+y²), at σs = 10: 2·0.5·1·√12.25·0.6/1
    r = run_block(FrequencyLearning(), {"F": 1.0, "V": 0.8, "y": 0.6, "eps": 0.5}, t_end=0.01,
                  dt=1e-4, start={"sigma_s": 10.0})
    rate = (r["b.sigma_s"][-1] - 10.0) / 0.01
    assert rate == pytest.approx(2 * 0.5 * math.sqrt(0.35 * 3.5 * 10) * 0.6, rel=1e-3)
    r = run_block(FrequencyLearning(), {"F": 1.0, "V": 0.0, "y": 0.0, "eps": 0.5})
    assert r.guards["b.r_floor"] > 0 and np.all(np.isfinite(r["b.sigma_s"]))
    r = run_block(FrequencyLearning(), {"F": -1.0, "V": 0.0, "y": 1.0, "eps": 1.0},
                  start={"sigma_s": -0.5}, t_end=0.1)
    assert r.guards["b.sqrt_floor"] > 0 and np.all(np.isfinite(r["b.sigma_s"]))


def test_amplitude_learning_eq8_and_floor():
    r = run_block(AmplitudeLearning(), {"V": 0.01, "F": 0.5}, t_end=1.0, start={"A_f": 1.0})
    rate = 5e-6 * (0.5**2 - (20 * 0.01 / 1.0) ** 2)
    assert r["b.A_f"][-1] - 1.0 == pytest.approx(rate, rel=1e-3)
    r = run_block(AmplitudeLearning(), {"V": 1.0, "F": 0.0}, t_end=2.0, mu=1.0,
                  start={"A_f": 0.05})
    assert r.guards["b.A_f_floor"] > 0
    assert np.all(np.isfinite(r["b.A_f"])) and np.all(r["b.A_f"] >= 1e-6)
    assert r["b.A_f"][-1] == pytest.approx(1e-6, abs=1e-9)


@pytest.mark.parametrize("gate, g", [("authors", math.tanh(30.0)), ("printed",
                                                                    math.tanh(30.0) ** 2)])
def test_input_weight_learning_closed_form(gate, g):
    # dε/dt = λ g (1 − (εF)²) with constant F: ε(t) = tanh(λ g F t + atanh(ε0 F)) / F
    F, lam, e0, T = 0.3, 0.5, 0.1, 4.0
    r = run_block(InputWeightLearning(gate), {"F": F}, t_end=T, dt=0.01, lam=lam,
                  start={"eps": e0})
    exact = math.tanh(lam * g * F * T + math.atanh(e0 * F)) / F
    assert r["b.eps"][-1] == pytest.approx(exact, rel=1e-8)
    with pytest.raises(ParameterError, match="gate"):
        InputWeightLearning("square")


def test_input_weight_gate_forms_differ_for_small_input():
    F = 0.005  # ξF = 0.5: tanh(0.5) = 0.46 vs tanh²(0.5) = 0.21
    a = run_block(InputWeightLearning("authors"), {"F": F}, t_end=1.0)["b.eps"][-1]
    p = run_block(InputWeightLearning("printed"), {"F": F}, t_end=1.0)["b.eps"][-1]
    assert (a - 0.02) / (p - 0.02) == pytest.approx(math.tanh(0.5) / math.tanh(0.5) ** 2,
                                                    rel=1e-3)


def test_input_normalizer_fixed_and_window():
    r = run_block(InputNormalizer(), {"u": 480.0}, lo=0.0, hi=640.0)
    assert r["b.y"][-1] == pytest.approx(0.5)
    r = run_block(InputNormalizer(), {"u": 700.0}, lo=0.0, hi=640.0)
    assert r["b.y"][-1] == 1.0 and r.guards["b.clip"] > 0
    r = run_block(InputNormalizer("window"), {"u": 0.2, "max": 0.3, "min": -0.1})
    assert r["b.y"][-1] == pytest.approx(0.5)
    r = run_block(InputNormalizer("window"), {"u": 0.01, "max": 0.01, "min": 0.0})
    assert r["b.y"][-1] == pytest.approx(0.01 / 0.05) and r.guards["b.span_floor"] > 0
    with pytest.raises(ParameterError, match="mode"):
        InputNormalizer("adaptive")


def test_lowpass_second_order_is_minus_3db_at_5hz():
    d = Diagram("t")
    d.add("src", SineSource(), frequency=5.0)
    d.add("lp", LowPass(2))
    d.connect("src.y", "lp.u")
    r = d.compile().simulate(3.0, 1e-4, record=["lp.y"], record_every=5)
    tail = r["lp.y"][r.time > 2.0]
    assert (tail.max() - tail.min()) / 2 == pytest.approx(1 / math.sqrt(2), rel=2e-3)
    assert run_block(LowPass(2), {"u": 0.7}, t_end=2.0)["lp.y" if False else "b.y"][-1] == \
        pytest.approx(0.7, rel=1e-6)
    with pytest.raises(ParameterError, match="order"):
        LowPass(3)


def test_sample_hold_holds_between_hits():
    d = Diagram("t")
    d.add("src", SineSource(), frequency=1.0)
    d.add("h", SampleHold(0.1))
    d.connect("src.y", "h.u")
    r = d.compile().simulate(1.0, 0.01)
    y, t = r["h.y"], r.time
    for k in (0, 3, 7):
        seg = (t >= 0.1 * k - 1e-9) & (t < 0.1 * (k + 1) - 1e-9)
        assert np.allclose(y[seg], math.sin(2 * math.pi * 0.1 * k), atol=1e-12)


def test_window_range_over_last_second():
    d = Diagram("t")
    d.add("src", SineSource(), frequency=0.5, amplitude=2.0)
    d.add("w", WindowRange(window=1.0, period=0.01))
    d.connect("src.y", "w.u")
    r = d.compile().simulate(4.0, 0.01)
    t = r.time
    # at t = 3.5: window [2.51, 3.5] of 2 sin(π t): max 2 sin(π·2.51)≈2, min 2 sin(3.5π) = −2
    i = np.searchsorted(t, 3.5 - 1e-9)
    window = 2 * np.sin(np.pi * np.arange(2.51, 3.5 + 1e-9, 0.01))
    assert r["w.max"][i] == pytest.approx(window.max(), abs=1e-12)
    assert r["w.min"][i] == pytest.approx(window.min(), abs=1e-12)
    assert r["w.range"][i] == pytest.approx(window.max() - window.min(), abs=1e-12)
    # before the buffer fills, the extremes are those seen so far
    j = np.searchsorted(t, 0.3 - 1e-9)
    assert r["w.max"][j] == pytest.approx(2 * math.sin(math.pi * 0.3), abs=1e-12)
    assert r["w.min"][j] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ParameterError, match="multiple"):
        WindowRange(window=1.005, period=0.01)


def test_saturation_and_simple_servo():
    r = run_block(Saturation(), {"u": 3.0}, lower=-1.0, upper=2.0)
    assert r["b.y"][-1] == 2.0 and r.guards["b.clip"] > 0
    # rate limit: 1 rad step at vmax 2 rad/s takes 0.5 s, then the first-order tail
    r = run_block(SimpleServo(vmax=2.0, tau=0.05), {"cmd": 1.0}, t_end=0.2, dt=1e-3)
    assert r["b.pos"][-1] == pytest.approx(0.4, rel=1e-6)
    assert r.guards["b.rate_limit"] > 0
    r = run_block(SimpleServo(lower=0.0, upper=0.5), {"cmd": 1.0}, t_end=2.0, dt=1e-3)
    assert r["b.pos"][-1] == pytest.approx(0.5, rel=1e-6)
    s = simple_servo_for("LShoulderRoll")
    assert s.states[0].start == pytest.approx(0.6)
    with pytest.raises(ParameterError, match="LWrist"):
        simple_servo_for("LWrist")
    with pytest.raises(ParameterError, match="outside"):
        SimpleServo(lower=0.0, upper=1.0, q0=2.0)


def test_every_block_prints_latex():
    for blk in (RSCell(), PatternFormation(), SensoryNeuron(), Motoneuron(), MotorOutput(),
                FrequencyLearning(), AmplitudeLearning(), InputWeightLearning(),
                InputNormalizer(), InputNormalizer("window"), LowPass(), Saturation(),
                JointCommand(), SimpleServo()):
        lines = blk.latex()
        assert lines and all(isinstance(x, str) and x for x in lines)


def _pair_frequency(sigma_f, t_end=200.0):
    d = forced_rs_pair(sigma_s=10.0, A_f=1.0, eps=0.0)
    d.set("E.sigma_f", sigma_f)
    d.set("Fl.sigma_f", sigma_f)
    r = d.compile().simulate(t_end, 0.01, inputs={"F": 0.0})
    t, V = r.time, r["Fl.V"]
    k = t > t_end - 50
    up = np.where((V[k][:-1] < 0) & (V[k][1:] >= 0))[0]
    tz = t[k][up]
    f = (len(tz) - 1) / (tz[-1] - tz[0]) if len(tz) > 2 else 0.0
    return f, np.abs(V[k]).max()


def test_unforced_cell_decays_with_sigma_f_1():
    f, amp = _pair_frequency(1.0)
    assert amp < 1e-6


@pytest.mark.parametrize("sigma_f", [1.2, 1.5])
def test_unforced_cell_oscillates_at_f0_above_threshold(sigma_f):
    assert sigma_f > 1 + 0.35 / 3.5
    f, amp = _pair_frequency(sigma_f)
    f0 = math.sqrt((1 + 10.0 - sigma_f) / (0.35 * 3.5)) / (2 * math.pi)
    assert amp > 0.3
    assert f == pytest.approx(f0, rel=0.02)
