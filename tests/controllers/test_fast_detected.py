"""The fast entrainment mode's ``detected`` input (docs/model.md §10): unconnected it is every
frame detected, lost frames pause σs, A_f, ε and the loop's estimate, and the mode agrees with
an implementation of §10's equations written here from the page (numpy, both cells as one
array; with d ≡ 1 its gate factors are exactly 1, so it is also the fast mode as it was
before the input existed).
"""

import math

import numpy as np
import pytest

from cpgblocks.controllers.joint_cpg import joint_cpg
from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
from cpgblocks.core.diagram import Diagram
from cpgblocks.experiments.metrics import f0_from_sigma_s

DT = 0.01
LEARNED = ("cpg.fl_E.sigma_s", "cpg.fl_F.sigma_s", "cpg.al_E.A_f", "cpg.al_F.A_f",
           "cpg.wl_E.eps", "cpg.wl_F.eps", "cpg.fll.omega", "cpg.fll.c")


def _fast(wired: bool):
    """One fast JointCPG with pos_mes = 0; ``wired``: its ``detected`` is the input ``D``."""
    d = Diagram("top")
    d.add("cpg", joint_cpg("cpg", weighted=False, entrainment="fast"))
    d.expose_input("F", "cpg.F")
    d.expose_input("pos", "cpg.pos_mes", default=0.0)
    if wired:
        d.expose_input("D", "cpg.detected")
    return d.compile(DT)


def _step(t):
    """0.5 Hz, then 0.9 Hz from 10 s."""
    t = np.asarray(t, float)
    return np.sin(2 * np.pi * np.where(t < 10, 0.5 * t, 5.0 + 0.9 * (t - 10)))


LOST = (12.005, 15.005)


def _lost(t):
    t = np.asarray(t, float)
    return np.where((t >= LOST[0]) & (t < LOST[1]), 0.0, 1.0)


def _held(t):
    """The step input, held at its last detected value over the lost stretch."""
    t = np.asarray(t, float)
    return np.where((t >= LOST[0]) & (t < LOST[1]), _step(LOST[0] - 0.005), _step(t))


def test_the_fast_modes_have_the_detected_input_left_at_one():
    for d in (joint_cpg("c", entrainment="fast"), pepper_left_arm(entrainment="fast")):
        port, _ = d.inputs_exposed["detected"]
        assert port.default == 1.0
    assert _fast(False).flat.ext_inputs["cpg.detected"].default == 1.0


@pytest.mark.parametrize("backend", ["python", "native"])
def test_unconnected_detected_is_every_frame_detected_to_the_bit(backend):
    a = _fast(False).simulate(20.0, DT, inputs={"F": _step}, backend=backend)
    b = _fast(True).simulate(20.0, DT, inputs={"F": _step, "D": 1.0}, backend=backend)
    for name in (*LEARNED, "cpg.fll.v", "cpg.offset"):
        assert np.array_equal(a[name], b[name]), name


def test_unconnected_detected_in_the_arm_is_every_frame_detected_to_the_bit():
    c = pepper_left_arm(entrainment="fast").compile(DT)
    inputs = {"F_H": _step, "F_V": lambda t: 0.6 * _step(t)}
    a = c.simulate(8.0, DT, inputs=inputs)
    b = c.simulate(8.0, DT, inputs={**inputs, "detected": 1.0})
    for j in ("LShoulderRoll", "LShoulderPitch", "LElbowYaw"):
        assert np.array_equal(a[f"sigma_s_{j}"], b[f"sigma_s_{j}"]), j
        assert np.array_equal(a[f"cmd_{j}"], b[f"cmd_{j}"]), j


def _stretch(r, name, start):
    k = (r.time >= start) & (r.time < LOST[1])
    return r[name][k]


def test_lost_frames_pause_the_fast_learning_and_it_resumes():
    """Over a 3 s stretch of lost frames, the input held at its last value: from 0.5 s into it
    (trust = z² ≤ e^(−2·0.5/τ_lost) = e^(−50)) every learned value and the loop's estimate stay
    constant to rounding; with detected wired to 1 the same held input moves them."""
    lost = _fast(True).simulate(24.0, DT, inputs={"F": _held, "D": _lost})
    seen = _fast(True).simulate(24.0, DT, inputs={"F": _held, "D": 1.0})
    for name in LEARNED:
        x = _stretch(lost, name, LOST[0] + 0.5)
        assert np.ptp(x) <= 1e-12 * max(abs(x[0]), 1.0), name
    for name in ("cpg.fl_F.sigma_s", "cpg.fll.omega", "cpg.wl_F.eps"):
        x = _stretch(seen, name, LOST[0] + 0.5)
        assert np.ptp(x) > 1e-4 * abs(x[0]), name
    # the resonator runs on as an oscillator at ω̂ (it predicts the motion)
    v = _stretch(lost, "cpg.fll.v", LOST[0] + 0.5)
    assert np.ptp(v) > 0.5
    # learning resumes: the 0.9 Hz input is learned again within 5 s of the stretch
    sig = 0.5 * (lost["cpg.fl_E.sigma_s"] + lost["cpg.fl_F.sigma_s"])
    after = (lost.time >= LOST[1] + 5.0)
    assert np.all(np.abs(f0_from_sigma_s(sig[after]) / 0.9 - 1) <= 0.03)


def test_lost_frames_pause_the_arms_shoulders_not_cpg3():
    c = pepper_left_arm(entrainment="fast").compile(DT)
    r = c.simulate(16.0, DT, inputs={"F_H": _held, "F_V": lambda t: 0.6 * _held(t),
                                     "detected": _lost})
    k = (r.time >= LOST[0] + 0.6) & (r.time < LOST[1])  # after the camera's next frame
    for j in ("LShoulderRoll", "LShoulderPitch"):
        x = r[f"sigma_s_{j}"][k]
        assert np.ptp(x) <= 1e-12 * abs(x[0]), j
    assert r["cpg3.gate.trust"][k].min() == 1.0  # CPG3 reads CPG2's output: always there


# -- an implementation of docs/model.md §10's fast mode with ``detected`` ----------------------

TM, TS, SF = 0.35, 3.5, 1.0
SIGN = np.array([-1.0, 1.0])  # the input split: −F to the extensor, +F to the flexor


def _rates(x, F, d):
    """dx/dt of [V(2), y(2), σs(2), A_f(2), ε(2), z, w, v, q, ω̂, c]."""
    V, y, sig, A, eps = x[0:2], x[2:4], x[4:6], x[6:8], x[8:10]
    z, w, v, q, om, c = x[10:]
    Fc = SIGN * F
    dd = min(max(d, 0.0), 1.0)
    learn = z * z  # pause = 1, still = 0: the gate is the trust
    # the cells, eqs. (1)-(2), each inhibited by the other's y
    Af = np.maximum(A, 1e-6)
    th = np.tanh(SF * V / Af)
    dV = y - 0.005 * y / (1 + np.exp(-4 * y[::-1])) + eps * Fc
    dy = ((SF - TM / TS - 1 - SF * th**2) * y / TM - (1 + sig) / (TS * TM) * V
          + Af / (TS * TM) * th)
    # the loop, its residual weighted by the trust and its learning by the gate
    wh = max(om, 0.2 * math.pi)
    e = learn * (F - v)
    P = v * v + q * q
    g = P / (P + 0.01)
    h = F * F / (F * F + 0.01)
    raw = -math.sqrt(2) * wh**2 * e * q * h * c * learn / max(P, 0.01)
    dom = max(raw, (0.2 * math.pi - om) / 0.05)
    # σs: κ·(7) + the drive toward σs*(ω̂); A_f (8), ε (9); each times the gate
    p7 = (2 * eps * Fc * np.sqrt(TM * TS * np.maximum(1 + sig - SF, 1e-3)) * y
          / np.maximum(np.hypot(V, y), 1e-6))
    drive = g * (2 * TM * TS * om * dom + (TM * TS * om**2 - 1 + SF - sig) / 0.3)
    dsig = learn * (0.1 * p7 + drive)
    dA = learn * np.maximum(-5e-6 * ((20 * SF * V / Af) ** 2 - Fc**2), -(A - 1e-6) / 0.05)
    deps = learn * 0.02 * np.tanh(np.abs(100 * Fc)) * (1 - (eps * Fc) ** 2)
    rest = [dd * (1 - z) / 0.1 - (1 - dd) * z / 0.02, (F - w) / 0.05,
            wh * (math.sqrt(2) * e - q), wh * v, dom, learn * wh / (2 * math.pi) * (g - c)]
    return np.concatenate([dV, dy, dsig, dA, deps, rest])


def _reference(T, F, D):
    x = np.array([0, 0, -0.216, -0.216, 10, 10, 1, 1, 1, 1, 1, 0, 0, 0,
                  math.sqrt(10 / (TM * TS)), 0], float)
    out = [x]
    for i in range(int(round(T / DT))):
        t = i * DT
        k1 = _rates(x, float(F(t)), float(D(t)))
        k2 = _rates(x + DT / 2 * k1, float(F(t + DT / 2)), float(D(t + DT / 2)))
        k3 = _rates(x + DT / 2 * k2, float(F(t + DT / 2)), float(D(t + DT / 2)))
        k4 = _rates(x + DT * k3, float(F(t + DT)), float(D(t + DT)))
        x = x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("lost", [False, True])
def test_the_fast_mode_agrees_with_section_10_written_out(lost):
    """Clean (d ≡ 1: the fast mode of before the input) and with the lost stretch."""
    T = 16.0
    F, D = (_held, _lost) if lost else (_step, lambda t: np.ones_like(np.asarray(t, float)))
    ref = _reference(T, F, D)
    r = _fast(True).simulate(T, DT, inputs={"F": F, "D": D})
    for i, name in ((5, "cpg.fl_F.sigma_s"), (4, "cpg.fl_E.sigma_s"), (14, "cpg.fll.omega"),
                    (7, "cpg.al_F.A_f"), (9, "cpg.wl_F.eps"), (15, "cpg.fll.c")):
        scale = max(1.0, np.max(np.abs(ref[:, i])))
        assert np.max(np.abs(r[name] - ref[:, i])) <= 1e-9 * scale, name


def test_dropouts_in_the_frequency_interaction_lock_with_the_flag(monkeypatch):
    """10 % of the frames lost (the scenario's camera holds the last detection): with the flag
    on ``detected`` the shoulders lock in the fast half; with every frame taken as detected the
    held frames kick the loop (docs/model.md §10, Limits)."""
    from cpgblocks.experiments import runner
    from cpgblocks.scenarios import ScenarioOptions

    def run():
        m = runner.run_experiment("frequency", None, figures=False, entrainment="fast",
                                  options=ScenarioOptions(dropout=0.1))
        return [m["joints"][j]["halves"][1] for j in ("LShoulderRoll", "LShoulderPitch")]

    for h in run():
        assert h["f_input_hz"] == 0.9 and h["time_to_lock_cycles"] <= 5.0, h
        assert h["f0_wobble"] <= 0.03, h
    samples = runner.input_samples

    def every_frame_detected(*args, **kwargs):
        s, source = samples(*args, **kwargs)
        return {**s, "detected": np.ones(len(s["detected"]), bool)}, source

    monkeypatch.setattr(runner, "input_samples", every_frame_detected)
    assert all(h["f0_wobble"] > 0.1 for h in run())
