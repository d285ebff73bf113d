"""The robust entrainment mode (docs/model.md §10): the ``detected`` input, the held
learning on lost frames and on a still hand, the bounded σs, and an independent implementation
of §10's equations written from the page (plain numpy, no import of the package's fast mode).
"""

import math

import numpy as np
import pytest

from cpgblocks.analysis import robustness as R
from cpgblocks.blocks.basic import Constant
from cpgblocks.controllers.joint_cpg import SIGMA_RANGE, joint_cpg
from cpgblocks.core.diagram import Diagram

DT = 0.01


def _top(detected: bool, **options):
    d = Diagram("top")
    d.add("cpg", joint_cpg("cpg", weighted=False, **options))
    d.add("p", Constant(), value=0.0)
    d.connect("p.y", "cpg.pos_mes", dimensionless=True)
    d.expose_input("F", "cpg.F")
    if detected:
        d.expose_input("D", "cpg.detected")
    return d.compile(DT)


def _sine(f):
    return lambda t: np.sin(2 * np.pi * f * np.asarray(t, float))


def test_unconnected_detected_is_every_frame_detected():
    free = _top(False, entrainment="robust")
    assert free.flat.ext_inputs["cpg.detected"].default == 1.0
    a = free.simulate(5.0, DT, inputs={"F": _sine(0.8)})
    b = _top(True, entrainment="robust").simulate(5.0, DT, inputs={"F": _sine(0.8), "D": 1.0})
    for name in ("cpg.fl_F.sigma_s", "cpg.fll.omega", "cpg.offset"):
        assert np.array_equal(a[name], b[name])


def test_paper_mode_has_no_detected_input_unless_an_option_asks():
    assert "detected" not in joint_cpg("c").inputs_exposed
    assert "detected" in joint_cpg("c", pause_when_lost=True).inputs_exposed
    assert "detected" in joint_cpg("c", entrainment="robust").inputs_exposed
    assert "detected" in joint_cpg("c", entrainment="fast").inputs_exposed


@pytest.mark.parametrize("options", [{"entrainment": "robust"}, {"pause_when_lost": True},
                                     {"pause_when_lost": True, "hold_when_still": True}])
def test_learning_pauses_on_lost_frames(options):
    c = _top(True, **options)
    lost = (10.005, 12.005)
    r = c.simulate(14.0, DT, inputs={"F": _sine(0.8), "D": lambda t: np.where(
        (np.asarray(t) >= lost[0]) & (np.asarray(t) < lost[1]), 0.0, 1.0)})
    t = r.time
    k = (t >= lost[0] + 0.2) & (t < lost[1])
    for name in ("cpg.fl_F.sigma_s", "cpg.al_F.A_f", "cpg.wl_F.eps"):
        x = r[name][k]
        assert np.ptp(x) <= 1e-3 * abs(x[0]), name


def _stop_at_half(c, stop):
    """20 s of 0.8 Hz, then the hand held still at 0.5, seen through the camera's 5 Hz
    low-pass (the harness's ``H``)."""
    return c.simulate(round(stop / DT + 2000) * DT, DT, inputs={"H": lambda t: np.where(
        np.asarray(t) < stop, np.sin(2 * np.pi * 0.8 * np.asarray(t)), 0.5)})


@pytest.mark.parametrize("phase", [0.0, 0.1, 0.3])
def test_robust_sigma_s_holds_while_the_hand_is_still_off_centre(phase):
    c = R.harness("robust", False).compile(DT)
    stop = round((20.0 + phase / 0.8) / DT) * DT
    r = _stop_at_half(c, stop)
    sig = r["cpg.fl_F.sigma_s"]
    i = int(round(stop / DT))
    assert np.max(np.abs(sig[i:] / sig[i] - 1)) <= 0.03
    late = r.time >= stop + 1.0
    assert np.ptp(sig[late]) <= 1e-4 * sig[i]


@pytest.mark.parametrize("phase", [0.0, 0.1, 0.3, 1 / 12, 5 / 12])
def test_robust_sigma_s_holds_a_still_hand_within_one_percent(phase):
    """The acceptance's 1 %, from the instant of the stop on: at 1/12 and 5/12 of the period
    the sine passes 0.5 at full speed, a stop without a jump."""
    c = R.harness("robust", False).compile(DT)
    stop = round((20.0 + phase / 0.8) / DT) * DT
    sig = _stop_at_half(c, stop)["cpg.fl_F.sigma_s"]
    i = int(round(stop / DT))
    assert np.max(np.abs(sig[i:] / sig[i] - 1)) <= 0.01


def test_paper_mode_holds_a_still_hand_with_its_option_only():
    stop = round((20.0 + 0.1 / 0.8) / DT) * DT
    held = _stop_at_half(R.harness("paper", False, hold_when_still=True).compile(DT), stop)
    free = _stop_at_half(R.harness("paper", False).compile(DT), stop)
    late = held.time >= stop + 1.0
    sig = held["cpg.fl_F.sigma_s"]
    assert np.ptp(sig[late]) <= 1e-4 * sig[late][0]
    drift = free["cpg.fl_F.sigma_s"]
    assert abs(drift[-1] / drift[late][0] - 1) > 0.1


@pytest.mark.parametrize("phase", [0.1, 1 / 12, 5 / 12])
def test_paper_mode_with_its_option_holds_a_still_hand_within_one_percent(phase):
    """The acceptance's 1 % for the option (eq. 7 notched and pending, docs/model.md §10): at
    the tested stop and at the two stops without a jump."""
    stop = round((20.0 + phase / 0.8) / DT) * DT
    sig = _stop_at_half(R.harness("paper", False, hold_when_still=True).compile(DT),
                        stop)["cpg.fl_F.sigma_s"]
    i = int(round(stop / DT))
    assert np.max(np.abs(sig[i:] / sig[i] - 1)) <= 0.01


def _held_inputs(t):
    """Prescribed inputs of the option's σs rule: a cell at 0.9 Hz forced at 0.8 Hz, the gate
    closed from 3 s on, a lost frame (learn = trust = 0) over [1.5, 1.8) s."""
    t = np.asarray(t, float)
    return {"F": np.sin(2 * np.pi * 0.8 * t), "V": np.cos(2 * np.pi * 0.9 * t),
            "y": 2 * np.sin(2 * np.pi * 0.9 * t + 0.3), "eps": 1.2 + 0 * t,
            "learn": np.where((t < 3.0) & ((t < 1.5) | (t >= 1.8)), 1.0, 0.0)
            * (0.5 + 0.5 * np.cos(3 * t) ** 2),
            "trust": np.where((t >= 1.5) & (t < 1.8), 0.0, 1.0)}


def test_independent_implementation_of_the_hold_when_still_rule_agrees():
    """HeldFrequencyLearning against docs/model.md §10 ("The paper mode's options") in numpy:
    eq. (7), the notch at W = 2 √((1 + σs − σf)/(τm τs)), Q = 1.5, and the pending
    rate, τ_p = 0.2 s."""
    from cpgblocks.blocks import HeldFrequencyLearning

    d = Diagram("held")
    d.add("h", HeldFrequencyLearning())
    for port in ("F", "V", "y", "eps", "learn", "trust"):
        d.expose_input(port, f"h.{port}")
    T = 5.0
    r = d.compile(DT).simulate(T, DT, inputs={k: (lambda t, k=k: _held_inputs(t)[k])
                                              for k in ("F", "V", "y", "eps", "learn", "trust")})

    def der(x, i):
        sig, a, b, p = x
        rule = (2 * i["eps"] * i["F"] * math.sqrt(TAU_M * TAU_S * max(sig, 1e-3))
                * i["y"] / math.hypot(i["V"], i["y"]))
        w = 2 * math.sqrt(max(sig, 1e-3) / (TAU_M * TAU_S))
        n = rule - b / (1.5 * w)
        z = i["trust"]
        return np.array([i["learn"] * p, z * b, z * (w**2 * (rule - a) - w / 1.5 * b),
                         z * (n - p) / 0.2])

    def at(t):
        return {k: float(v) for k, v in _held_inputs(t).items()}

    x = np.array([10.0, 0.0, 0.0, 0.0])
    out = [x]
    for k in range(int(round(T / DT))):
        t = k * DT
        k1 = der(x, at(t))
        k2 = der(x + DT / 2 * k1, at(t + DT / 2))
        k3 = der(x + DT / 2 * k2, at(t + DT / 2))
        k4 = der(x + DT * k3, at(t + DT))
        x = x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    out = np.array(out)
    for j, name in enumerate(("sigma_s", "a", "b", "p")):
        assert np.max(np.abs(r[f"h.{name}"] - out[:, j])) <= 1e-9 * max(1.0, np.ptp(out[:, j]))
    t = r.time
    lost = (t > 1.51) & (t < 1.8)
    for name in ("sigma_s", "a", "b", "p"):  # a lost frame: everything holds
        assert np.ptp(r[f"h.{name}"][lost]) == 0.0, name
    assert np.ptp(r["h.sigma_s"][t >= 3.0]) == 0.0  # learn = 0: σs holds, p goes on
    assert np.ptp(r["h.p"][t >= 3.0]) > 1.0


# -- non-sine periodic inputs (one batched run of every input) ---------------------------------

PERIODIC_FREQS = (0.5, 0.8, 1.2)
#: (kind, f, φ, offset): sin θ + 0.2 sin(2θ + φ) + 0.1 sin 3θ (+ offset), and an input whose
#: second harmonic carries 80 % of the power, 0.5 sin θ + sin(2θ + φ) (0.25 : 1).
PERIODIC = ([("harmonics", f, phi, off) for f in PERIODIC_FREQS for phi in (0.0, math.pi / 2)
             for off in (0.0, 0.1)]
            + [("second", f, phi, 0.0) for f in PERIODIC_FREQS for phi in (0.0, math.pi / 2)])
PERIODIC_T = 60.0


def _periodic(case, t):
    kind, f, phi, off = case
    th = 2 * np.pi * f * t
    if kind == "harmonics":
        return np.sin(th) + 0.2 * np.sin(2 * th + phi) + 0.1 * np.sin(3 * th) + off
    return 0.5 * np.sin(th) + np.sin(2 * th + phi)


@pytest.fixture(scope="module")
def periodic_runs():
    """f0 over the last 20 s of 60 s and the whole σs of both cells, per input of PERIODIC."""
    from cpgblocks.experiments.metrics import f0_from_sigma_s

    def F(t):
        t = np.asarray(t, float)
        return np.stack([_periodic(c, t) for c in PERIODIC], axis=-1)

    r = _top(False, entrainment="robust").simulate(
        PERIODIC_T, DT, inputs={"F": F}, batch=len(PERIODIC),
        record=["cpg.fl_E.sigma_s", "cpg.fl_F.sigma_s"])
    t = np.asarray(r.time)
    sig = {c: np.asarray(r[f"cpg.fl_{c}.sigma_s"]).reshape(len(t), -1) for c in ("E", "F")}
    last = t >= PERIODIC_T - 20.0 - 1e-9
    f0 = f0_from_sigma_s(0.5 * (sig["E"] + sig["F"]))[last]
    return {case: (f0[:, b], sig["E"][:, b], sig["F"][:, b])
            for b, case in enumerate(PERIODIC)}


def _in_range(*sigmas):
    lo, hi = SIGMA_RANGE
    return all(lo <= np.min(s) and np.max(s) <= hi for s in sigmas)


def test_harmonics_and_an_offset_do_not_move_the_learned_frequency(periodic_runs):
    """The fundamental f of sin θ + 0.2 sin(2θ + φ) + 0.1 sin 3θ (+ 0.1), φ ∈ {0, π/2}, at
    0.5, 0.8, 1.2 Hz: f0 over the last 20 s has a p5–p95 spread ≤ 5 % of f and a mean within
    2 % of f (measured: spread ≤ 1.9 %, mean within 0.3 %)."""
    for case, (f0, s_e, s_f) in periodic_runs.items():
        if case[0] != "harmonics":
            continue
        f = case[1]
        p5, p95 = np.percentile(f0, [5, 95])
        assert (p95 - p5) / f <= 0.05, case
        assert abs(np.mean(f0) / f - 1) <= 0.02, case
        assert _in_range(s_e, s_f), case


def test_second_harmonic_dominant_input_keeps_sigma_in_range(periodic_runs):
    for case, (_, s_e, s_f) in periodic_runs.items():
        if case[0] == "second":
            assert _in_range(s_e, s_f), case


def test_second_harmonic_dominant_input_locks_to_one_of_them(periodic_runs):
    """0.5 sin θ + sin(2θ + φ): every f0 of the last 20 s within 5 % of f or of 2f (measured:
    every input on 2f, within 0.994-1.007 × 2f; docs/model.md §10, the sub-harmonic mode)."""
    for case, (f0, _, _) in periodic_runs.items():
        if case[0] == "second":
            f = case[1]
            near = np.minimum(np.abs(f0 / f - 1), np.abs(f0 / (2 * f) - 1))
            assert np.max(near) <= 0.05, case


def test_sub_harmonic_mode_lets_go_when_the_dominant_harmonic_stops():
    """30 s of 0.5 sin θ + sin(2θ + φ) (the loop on 2f, its sub-harmonic mode on), then sin θ
    alone: nothing is left at ŵ, the mode falls and f0 comes down to the input's f, within
    5 % over the last 10 s of 70 s (measured: locked 5.6-6.1 cycles after the change)."""
    from cpgblocks.experiments.metrics import f0_from_sigma_s

    f, cases = 0.8, (0.0, math.pi / 2)

    def F(t):
        t = np.asarray(t, float)
        th = 2 * np.pi * f * t
        return np.stack([np.where(t < 30.0, 0.5 * np.sin(th) + np.sin(2 * th + phi),
                                  np.sin(th)) for phi in cases], axis=-1)

    r = _top(False, entrainment="robust").simulate(
        70.0, DT, inputs={"F": F}, batch=len(cases),
        record=["cpg.fl_E.sigma_s", "cpg.fl_F.sigma_s", "cpg.fll.sh"])
    t = np.asarray(r.time)
    sig = 0.5 * (np.asarray(r["cpg.fl_E.sigma_s"]) + np.asarray(r["cpg.fl_F.sigma_s"]))
    f0 = f0_from_sigma_s(sig.reshape(len(t), -1))
    mode = np.asarray(r["cpg.fll.sh"]).reshape(len(t), -1) ** 2
    before, last = (t > 25.0) & (t < 30.0), t >= 60.0
    assert np.all(np.abs(f0[before] / (2 * f) - 1) <= 0.05)
    assert np.all(mode[before] > 0.5)
    assert np.all(np.abs(f0[last] / f - 1) <= 0.05)
    assert np.all(mode[last] < 0.01)


def test_held_frames_noticed_from_the_input_keep_the_phase_without_detected():
    """Without ``detected`` (lost frames held, nothing tells the loop), 1.4 Hz with 20 % of the
    frames lost, 8 seeds: with the loop's held-frame test every run's PLV over the last 10 s is
    within 0.02 of the paper rule's (the acceptance), and the worst run is better than with the
    test off (measured: worst −0.002 against −0.008; docs/model.md §10)."""
    grid = R.members(8, noises=(0.0,), drops=(0.2,), freqs=(1.4,))
    paper = R.run_mode("paper", grid)["plv"]
    on, off = (R.run_mode("robust", grid, detected=False, params={"cpg.fll.held": h})["plv"]
               for h in (1.0, 0.0))
    margin_on = [q - p for p, q in zip(paper, on, strict=True)]
    margin_off = [q - p for p, q in zip(paper, off, strict=True)]
    assert min(margin_on) >= -0.02, margin_on
    assert min(margin_on) > min(margin_off), (margin_on, margin_off)


def test_reduced_grid_keeps_every_invariant_and_the_paper_rules_phase():
    """A reduced grid (1 seed, 2 × 2 × 2 cells) of the robustness analysis; the whole grid is
    ``cpgblocks analyze robustness``."""
    grid = R.members(1, noises=(0.0, 0.1), drops=(0.0, 0.1), freqs=(0.6, 1.4))
    paper = R.run_mode("paper", grid, duration=40.0)
    for detected in (True, False):
        fast = R.run_mode("robust", grid, detected=detected, duration=40.0)
        for inv in fast["invariants"]:
            assert not any(inv.values()), inv
        margin = 0.01 if detected else 0.02
        for m, p, q in zip(grid, paper["plv"], fast["plv"], strict=True):
            assert q >= p - margin, (m, p, q)
    # The fast mode: with every frame seen, wiring ``detected`` (then 1, the unconnected
    # default) changes nothing; with lost frames it keeps σs in range where the ungated loop
    # learns from the held frames' steps and leaves it.
    bare, gated = (R.run_mode("fast", grid, detected=d, duration=40.0) for d in (False, True))
    for inv in gated["invariants"]:
        assert not any(inv.values()), inv
    lost = [i for i, m in enumerate(grid) if m.drop > 0]
    assert any(bare["invariants"][i]["sigma_out_of_range"] for i in lost)
    for i, m in enumerate(grid):
        if m.drop == 0:
            assert gated["plv"][i] == bare["plv"][i], m
            assert gated["cycles_to_lock"][i] == bare["cycles_to_lock"][i], m
        else:
            assert gated["plv"][i] >= bare["plv"][i], (m, gated["plv"][i], bare["plv"][i])


def test_lock_needs_the_band_for_three_cycles():
    t = np.arange(0, 20, 0.01)
    f0 = np.where(t < 5, 0.4, 0.5)
    f0[(t > 6) & (t < 6.5)] = 0.6  # leaves the band before 3 cycles: lock after it
    assert R.cycles_to_lock(t, f0, 0.5) == pytest.approx(6.5 * 0.5, abs=0.01)
    assert R.cycles_to_lock(t, np.full_like(t, 0.6), 0.5) == math.inf


def test_sigma_range_is_an_oscillator_or_resonator():
    lo, hi = SIGMA_RANGE
    assert 1 + lo - 1.0 > 0 and hi > lo


# -- an independent implementation of docs/model.md §10 (and §8's cell and eqs. 8-9) -----------

TAU_M, TAU_S, W_INH, SIGMA_F = 0.35, 3.5, 0.005, 1.0


def _rs(V, y, F, y_other, sigma_s, A_f, eps):
    A = max(A_f, 1e-6)
    th = math.tanh(V * SIGMA_F / A)
    dV = F * eps - W_INH * y / (1 + math.exp(-4 * y_other)) + y
    dy = (-V * (sigma_s + 1) / (TAU_M * TAU_S)
          + y * (-SIGMA_F * th**2 + SIGMA_F - TAU_M / TAU_S - 1) / TAU_M
          + th * A / (TAU_M * TAU_S))
    return dV, dy


def _deriv(x, F, d):
    (VE, yE, VF, yF, sE, sF, aE, aF, eE, eF, z, w,
     v, q, v2, q2, v3, q3, b, om, c, E, pE, pF, cl, vh, qh, sh, ea, ms, eq, al, wu, wy, zh,
     wp, sp, zp) = x
    dd = min(max(d, 0.0), 1.0)
    rate = (F - w) / 0.04
    m = rate**2 / (rate**2 + 0.05**2 + 0.003 * ms)
    trust = z**2
    gate = trust * m
    trust_loop = trust * zh**2  # the loop's: lost frames (d) and held ones (z_h)
    wmin, wmax = 2 * math.pi * 0.1, 2 * math.pi * 3.0
    wh = min(max(om, wmin), wmax)
    P, P2, P3, Ph = v * v + q * q, v2 * v2 + q2 * q2, v3 * v3 + q3 * q3, vh * vh + qh * qh
    rest = F - b - v - v2 - v3
    k_sub, theta_sub, n_sub, k_sub_mode = 0.4, 1 / 64, 5.0, 0.4
    k, msub = math.sqrt(2), sh * sh
    km = k - (k - k_sub_mode) * msub
    r = trust_loop * (rest - msub * vh)
    rate_u = (F - wu) / 0.04
    rate_y = (b + v + v2 + v3 + msub * vh - wy) / 0.04
    h2 = c**4 * P / (P + 4 * P2 + 1e-12)
    h3 = c**4 * P / (P + 4 * P3 + 1e-12)
    kh, kdc, gam, amin, rho = 0.2, 0.2, 0.35, 0.1, 32.0
    g = P / (P + amin**2)
    beta = P / (P + rho * E + 1e-12)
    stall = rate_y**2 / (rate_y**2 + 400 * rate_u**2 + 0.5 * wh**2 * P + 1e-12)
    dzh = (1 - stall) * (1 - zh) / 0.2 - stall * beta * zh / 0.02
    aq = cl * min(max((eq - 0.38) / 0.05, 0.0), 1.0)
    beta = beta + (1 - beta) * max(aq, al)
    fits = P / (P + 9.0 * r * r + 1e-12)
    raw = -gam * km * wh**2 * r * q * gate * fits * cl / max(P, amin**2)
    ei = -km * r * q / max(P, amin**2)
    # the input's own phasor (w_p − b, ẇ_p/ŵ) and its turning rate relative to ŵ, minus 1
    pos, vel = wp - b, (wu - wp) / 0.1
    acc = (rate_u - vel) / 0.1
    ephi = (vel**2 - pos * acc) / (wh**2 * pos**2 + vel**2 + 1e-6 * wh**2) - 1
    strong = sp**2 / (sp**2 + 0.05**2)
    ei = c * ei + (1 - c) * ephi
    weight = zp * (c + (1 - c) * strong)
    raw += 6.0 * wh**2 * max(ea - 0.3, 0.0) * gate * cl
    big = 2 * math.pi * 1.3
    lim = big * math.tanh(raw / big)
    dom = min(max(lim, (wmin - om) / 0.05), (wmax - om) / 0.05)
    out, dp = [], []
    dVE, dyE = _rs(VE, yE, -F, yF, sE, aE, eE)
    dVF, dyF = _rs(VF, yF, F, yE, sF, aF, eF)
    lo = TAU_M * TAU_S * (2 * math.pi * 0.1) ** 2 - 1 + SIGMA_F
    hi = TAU_M * TAU_S * (2 * math.pi * 3.0) ** 2 - 1 + SIGMA_F
    target = TAU_M * TAU_S * om**2 - 1 + SIGMA_F
    for Fc, V, y, s, eps, pend in ((-F, VE, yE, sE, eE, pE), (F, VF, yF, sF, eF, pF)):
        p7 = (2 * eps * Fc * math.sqrt(TAU_M * TAU_S * max(1 + s - SIGMA_F, 1e-3)) * y
              / max(math.hypot(V, y), 1e-6))
        drive = g * (target - s) / 0.4
        dp.append((gate * ((1 - beta * 0.9) * p7 + beta * drive) - trust * pend) / 0.2)
        out.append(min(max(gate * pend, (lo - s) / 0.05), (hi - s) / 0.05))
    dsE, dsF = out
    da = []
    for Fc, V, a in ((-F, VE, aE), (F, VF, aF)):
        A = max(a, 1e-6)
        rawa = -5e-6 * ((20 * SIGMA_F * V / A) ** 2 - Fc**2)
        da.append(gate * max(rawa, -(a - 1e-6) / 0.05))
    de = [gate * 0.02 * math.tanh(abs(100 * Fc)) * (1 - (e * Fc) ** 2)
          for Fc, e in ((-F, eE), (F, eF))]
    return np.array([dVE, dyE, dVF, dyF, dsE, dsF, da[0], da[1], de[0], de[1],
                     dd * (1 - z) / 0.02 - (1 - dd) * z / 0.02, rate,
                     wh * (km * r - q), wh * v,
                     2 * wh * (kh * (h2 * r - (1 - h2) * v2) - q2), 2 * wh * v2,
                     3 * wh * (kh * (h3 * r - (1 - h3) * v3) - q3), 3 * wh * v3,
                     kdc * wh * r, dom, wh / (2 * math.pi) * (g - c),
                     wh / math.pi * (r * r - E), dp[0], dp[1], k * wh / 2 * (g - cl),
                     wh / 2 * (k_sub * trust_loop * (rest - vh) - qh), wh / 2 * vh,
                     wh / (2 * math.pi * n_sub)
                     * (c**4 * Ph**2 / (Ph**2 + (theta_sub * P)**2 + 1e-24) - sh),
                     gate * weight * wh * (max(ei, -3.0) - ea),
                     (rate**2 - ms) / 5.0, gate * 0.3 * wh * (ea - eq),
                     gate * 0.5 * wh * (aq - al), rate_u, rate_y, dzh,
                     vel, wh * (pos**2 - sp),
                     min(trust_loop - zp, 0.0) / 0.01 + max(trust_loop - zp, 0.0) / 0.08])


def test_independent_implementation_of_section_10_agrees():
    """1.4 Hz with lost frames over [3.003, 3.303) s (p holds), then the input held at 0.5 from
    4.503 s on (the gate closes and p falls: the veto)."""
    f, T = 1.4, 6.0

    def F(t):
        t = np.asarray(t, float)
        return np.where(t < 4.503, np.sin(2 * np.pi * f * t), 0.5)

    def D(t):
        return 0.0 if 3.003 <= t < 3.303 else 1.0

    om0 = math.sqrt(10 / (TAU_M * TAU_S))
    x = np.array([0, -0.216, 0, -0.216, 10, 10, 1, 1, 1, 1, 1, 0,
                  0, 0, 0, 0, 0, 0, 0, om0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1,
                  0, 0, 1], float)
    n = int(round(T / DT))
    sig, omega, pend, half, aid, trust = [x[5]], [x[19]], [x[23]], [x[25]], [x[28]], [x[30]]
    held, phase_trust = [x[34]], [x[37]]
    for i in range(n):
        t = i * DT
        k1 = _deriv(x, float(F(t)), D(t))
        k2 = _deriv(x + DT / 2 * k1, float(F(t + DT / 2)), D(t + DT / 2))
        k3 = _deriv(x + DT / 2 * k2, float(F(t + DT / 2)), D(t + DT / 2))
        k4 = _deriv(x + DT * k3, float(F(t + DT)), D(t + DT))
        x = x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        sig.append(x[5])
        omega.append(x[19])
        pend.append(x[23])
        half.append(x[25])
        aid.append(x[28])
        trust.append(x[30])
        held.append(x[34])
        phase_trust.append(x[37])
    r = _top(True, entrainment="robust").simulate(T, DT, inputs={
        "F": F, "D": lambda t: np.where((np.asarray(t) >= 3.003) & (np.asarray(t) < 3.303),
                                        0.0, 1.0)})
    assert np.max(np.abs(r["cpg.fl_F.sigma_s"] - np.array(sig))) <= 1e-9
    assert np.max(np.abs(r["cpg.fll.omega"] - np.array(omega))) <= 1e-9
    assert np.max(np.abs(r["cpg.fl_F.p"] - np.array(pend))) <= 1e-9
    assert np.max(np.abs(r["cpg.fll.vh"] - np.array(half))) <= 1e-9
    assert np.max(np.abs(r["cpg.fll.e_a"] - np.array(aid))) <= 1e-9
    assert np.max(np.abs(r["cpg.fll.e_q"] - np.array(trust))) <= 1e-9
    assert np.max(np.abs(r["cpg.fll.z_h"] - np.array(held))) <= 1e-9
    assert np.max(np.abs(r["cpg.fll.z_p"] - np.array(phase_trust))) <= 1e-9
    assert min(held) < 0.9  # the stop at 0.5 is taken for a held frame (z_h falls)
    assert min(phase_trust) < 0.01  # the lost frames hold the input's phasor out of e_a
    # the start from 0.455 Hz passes the aid's dead band and the acquisition trust's ramp
    assert max(aid) > 0.3 and max(trust) > 0.39
    # the gate is closed from ≈ 4.7 s on, and p then falls as exp(−t/τ_p), τ_p = 0.2 s
    t, pend = r.time, np.abs(np.array(pend))
    assert np.max(pend[t >= 5.5]) <= np.max(pend[(t > 4.0) & (t < 4.7)]) * math.exp(-0.7 / 0.2)
    at = [pend[int(round(s / DT))] for s in (5.0, 5.5)]
    assert at[1] / at[0] == pytest.approx(math.exp(-0.5 / 0.2), rel=1e-3)


def test_analyze_robustness_usage_errors(capsys, tmp_path):
    from cpgblocks.cli import main

    assert main(["analyze", "robustness", "--seeds", "0", "--out", str(tmp_path)]) == 2
    assert "--seeds 0: expected an integer ≥ 1" in capsys.readouterr().err
    assert main(["analyze", "hopf", "--seeds", "2", "--out", str(tmp_path)]) == 2
    assert "--seeds" in capsys.readouterr().err


def test_robustness_summary_counts_and_cells():
    grid = R.members(1, noises=(0.0,), drops=(0.0,), freqs=(0.6,))
    runs = {"robust": R.run_mode("robust", grid, duration=20.0)}
    means = R.cell_means(grid, runs["robust"]["cycles_to_lock"])
    assert set(means) == {(0.0, 0.0, 0.6)} and means[(0.0, 0.0, 0.6)][1] == 0


def _one_cell_result():
    cell = {"paper": {"cycles_to_lock": None, "never": 1, "plv_last_10s": 0.99},
            "robust": {"cycles_to_lock": 2.5, "never": 1, "plv_last_10s": 0.999}}
    return {"runs": 2, "grid": {"noise": [0.0], "drop": [0.05], "f_hz": [0.6], "seeds": 2,
                                "duration_s": 60.0},
            "invariant_counts": {"paper": {"non_finite": 0}, "robust": {"non_finite": 1}},
            "cells": [{"noise": 0.0, "drop": 0.05, "f_hz": 0.6, **cell}]}


def test_robustness_tables_for_the_model_doc():
    text = "\n".join(R.markdown_tables(_one_cell_result(), "cmd"))
    assert "### Robustness through the camera (`cmd`)" in text
    assert "| non_finite | 0 | 1 |" in text
    assert "| 0 | 5% | never / 0.990 |" in text  # no seed locks: never
    assert "| 0 | 5% | 2.5 (1) / 0.999 |" in text  # one of the two seeds never locks
    assert "seeds 0…1" in text and "2 runs per variant" in text


def test_robustness_tables_command_refuses_what_is_not_a_result(tmp_path, capsys):
    import json

    assert R.main([]) == 2 and "usage" in capsys.readouterr().err
    bad = tmp_path / "r.json"
    bad.write_text(json.dumps({"runs": 1}))
    assert R.main([str(bad)]) == 2
    assert "not a robustness.json" in capsys.readouterr().err
    good = tmp_path / "g.json"
    good.write_text(json.dumps(_one_cell_result()))
    assert R.main([str(good)]) == 0
    assert "--seeds 2" in capsys.readouterr().out


def test_report_shows_a_robustness_result_or_says_how_to_make_one(tmp_path):
    import json

    from cpgblocks.report.html import Section
    from cpgblocks.report.robustness import robustness_subsection

    sec = Section("Analysis", "analysis")
    robustness_subsection(sec, tmp_path)
    assert "cpgblocks analyze robustness" in "".join(sec.parts)
    cell = {"cycles_to_lock": 2.5, "never": 0, "plv_last_10s": 0.99}
    (tmp_path / "robustness.json").write_text(json.dumps({
        "runs": 1, "invariant_counts": {"robust": {"non_finite": 0}},
        "cells": [{"noise": 0.0, "drop": 0.0, "f_hz": 0.6, "robust": cell}], "plots": []}))
    sec = Section("Analysis", "analysis")
    robustness_subsection(sec, tmp_path)
    text = "".join(sec.parts)
    assert "non_finite" in text and "2.5 / 0.990" in text


def test_f0_overshoot_is_the_excursion_outside_the_band():
    from cpgblocks.experiments.runner import f0_overshoot

    t = np.arange(0, 30, 0.01)
    # 0.6 Hz before the change at 15 s, then a rise to 1.2 Hz that settles at 1.1 Hz.
    f0 = np.where(t < 15, 0.6, 1.1 + 0.1 * np.exp(-(t - 16) ** 2))
    assert f0_overshoot(t, f0, 15.0, 30.0, 1.1) == pytest.approx(0.1 / 1.1, rel=1e-3)
    # A step down that dips below the new frequency by 0.05 Hz.
    f0 = np.where(t < 15, 1.0, 0.5 - 0.05 * np.exp(-(t - 16) ** 2))
    assert f0_overshoot(t, f0, 15.0, 30.0, 0.5) == pytest.approx(0.1, rel=1e-3)
    # Inside the band: none; from the start value at a = 0.
    assert f0_overshoot(t, np.linspace(0.45, 0.9, t.size), 0.0, 30.0, 0.9) == 0.0


def _step_f0(f1, f2, tc=20.0):
    from cpgblocks.experiments.metrics import f0_from_sigma_s

    r = _top(False, entrainment="robust").simulate(40.0, DT, inputs={"F": lambda t: np.sin(
        2 * np.pi * np.where(np.asarray(t) < tc, f1 * np.asarray(t),
                             f1 * tc + f2 * (np.asarray(t) - tc)))})
    return r.time, f0_from_sigma_s(0.5 * (r["cpg.fl_E.sigma_s"] + r["cpg.fl_F.sigma_s"]))


def test_robust_steps_lock_within_three_cycles():
    for f1, f2 in ((0.6, 1.1), (1.0, 0.5)):
        t, f0 = _step_f0(f1, f2)
        k = t >= 20.0
        assert R.cycles_to_lock(t[k] - 20.0, f0[k], f2) <= 3.0, (f1, f2)


@pytest.mark.parametrize("f1, f2", [(0.6, 1.1), (1.0, 0.5)])
def test_robust_steps_lock_without_overshoot(f1, f2):
    """Clean steps at 20 s: f0_overshoot ≤ 15 %, and the 5 % band held for 3 cycles within
    3.5 cycles of the change (``test_robust_steps_lock_within_three_cycles`` asks 3)."""
    from cpgblocks.experiments.metrics import f0_from_sigma_s
    from cpgblocks.experiments.runner import f0_overshoot

    tc = 20.0
    r = _top(False, entrainment="robust").simulate(40.0, DT, inputs={"F": lambda t: np.sin(
        2 * np.pi * np.where(np.asarray(t) < tc, f1 * np.asarray(t),
                             f1 * tc + f2 * (np.asarray(t) - tc)))})
    t = r.time
    f0 = f0_from_sigma_s(0.5 * (r["cpg.fl_E.sigma_s"] + r["cpg.fl_F.sigma_s"]))
    assert f0_overshoot(t, f0, tc, 40.0, f2) <= 0.15
    k = t >= tc
    assert R.cycles_to_lock(t[k] - tc, f0[k], f2) <= 3.5


@pytest.fixture(scope="module")
def camera_grid_locks():
    """Cycles to lock per (noise, drop, f) cell of the camera grid (docs/model.md §10,
    "Robustness"), the mean over 3 seeds, for the robust mode with ``detected`` and the paper
    rule: the whole grid, one batched simulation per mode."""
    grid = R.members(3)
    out = {}
    for mode, detected in (("robust", True), ("paper", False)):
        cycles = R.run_mode(mode, grid, detected=detected)["cycles_to_lock"]
        cells = {}
        for m, c in zip(grid, cycles, strict=True):
            cells.setdefault((m.noise, m.drop, m.f_hz), []).append(c)
        out[mode] = {k: float(np.mean(v)) for k, v in cells.items()}
    return out


def _slower_than(locks, f, noise, drop, cycles):
    """The robust mode's cells at ``f`` with at most ``noise`` and ``drop`` that lock later."""
    return {k: v for k, v in locks["robust"].items()
            if k[2] == f and k[0] <= noise and k[1] <= drop and v > cycles}


@pytest.mark.parametrize("f", R.FREQS)
def test_camera_grid_locks_within_three_cycles_with_little_noise(camera_grid_locks, f):
    """Noise ≤ 0.05 and ≤ 5 % of the frames lost: the 5 % band (held 3 cycles) within 3 cycles
    of the start from σs = 10, in the mean over the seeds."""
    slow = _slower_than(camera_grid_locks, f, 0.05, 0.05, 3.0)
    assert not slow, slow


@pytest.mark.parametrize("f", R.FREQS)
def test_camera_grid_locks_within_five_cycles_with_some_noise(camera_grid_locks, f):
    """Noise ≤ 0.1 and ≤ 10 % of the frames lost: the band within 5 cycles."""
    slow = _slower_than(camera_grid_locks, f, 0.1, 0.1, 5.0)
    assert not slow, slow


@pytest.mark.parametrize("f", R.FREQS)
def test_camera_grid_never_locks_later_than_the_paper_rule(camera_grid_locks, f):
    robust, paper = camera_grid_locks["robust"], camera_grid_locks["paper"]
    later = {k: (v, paper[k]) for k, v in robust.items()
             if k[2] == f and v > paper[k] and not (math.isinf(v) and math.isinf(paper[k]))}
    assert not later, later
