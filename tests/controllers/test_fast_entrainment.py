"""Fast entrainment mode: JointCPG acceptance (steps, chirp, stop) and the four interactions.

Independent references: the input's own frequency (the scenario's or the sine's), the cell's
linearised frequency f0(σs) = √((1 + σs − σf)/(τm τs))/2π (the closed form the metric uses,
checked against the free ringing of the cell below).
"""

import math

import numpy as np
import pytest

from cpgblocks.blocks.basic import Constant
from cpgblocks.blocks.frequency_estimation import FrequencyLockedLoop
from cpgblocks.controllers.joint_cpg import joint_cpg
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import ParameterError
from cpgblocks.experiments import metrics as M
from cpgblocks.experiments.runner import run_experiment

DT = 0.01


@pytest.fixture(scope="module")
def fast_cpg():
    d = Diagram("top")
    d.add("cpg", joint_cpg("cpg", entrainment="fast"))
    d.add("p", Constant("rad"), value=0.0)
    d.connect("p.y", "cpg.pos_mes")
    d.expose_input("F", "cpg.F")
    return d.compile(DT)


def _f0(r):
    return M.f0_from_sigma_s(0.5 * (r["cpg.fl_E.sigma_s"] + r["cpg.fl_F.sigma_s"]))


def _step(f1, f2, tc):
    def u(t):
        t = np.asarray(t, float)
        return np.sin(2 * np.pi * np.where(t < tc, f1 * t, f1 * tc + f2 * (t - tc)))
    return u


@pytest.mark.parametrize("f1, f2", [(0.45, 0.9), (0.9, 0.45)])
def test_sine_step_locks_within_three_cycles(fast_cpg, f1, f2):
    tc, T = 15.0, 30.0
    u = _step(f1, f2, tc)
    r = fast_cpg.simulate(T, DT, inputs={"F": u})
    t, f0 = r.time, _f0(r)
    smooth = M.moving_average(f0, int(round(1 / (f2 * DT))))
    k = t >= tc
    lock = M.time_to_lock(t[k], smooth[k], f2, 0.02)
    assert lock is not None and (lock - tc) * f2 <= 3.0
    last = t >= T - 5
    ph_in, ph_out = M.instantaneous_phase(u(t)), M.instantaneous_phase(r["cpg.offset"])
    assert M.plv(ph_in[last], ph_out[last], phases=True) >= 0.98
    assert np.ptp(f0[last]) / f2 <= 0.02


def test_paper_mode_is_the_default_and_slower():
    d = joint_cpg("x")
    assert "fll" not in d.blocks and type(d.blocks["fl_F"]).__name__ == "FrequencyLearning"
    with pytest.raises(ParameterError, match="entrainment"):
        joint_cpg("x", entrainment="quick")


def test_chirp_is_tracked_within_3_percent_after_three_cycles(fast_cpg):
    # f(t) = 0.3 + 0.03 t: 0.3 → 1.2 Hz over 30 s.
    r = fast_cpg.simulate(30.0, DT, inputs={
        "F": lambda t: np.sin(2 * np.pi * (0.3 * np.asarray(t) + 0.015 * np.asarray(t) ** 2))})
    t = r.time
    cycles = 0.3 * t + 0.015 * t**2
    k = cycles >= 3
    assert np.max(np.abs(_f0(r)[k] / (0.3 + 0.03 * t[k]) - 1)) <= 0.03


@pytest.mark.parametrize("f", [0.45, 0.9])
def test_sigma_s_holds_when_the_input_stops(fast_cpg, f):
    # Stops at a peak (the worst case for the resonator's ring-out), on the step grid.
    stop = round((15.0 + 0.25 / f) / DT) * DT
    r = fast_cpg.simulate(stop + 10.0, DT, inputs={
        "F": lambda t: np.where(np.asarray(t) < stop, np.sin(2 * np.pi * f * np.asarray(t)),
                                0.0)})
    sig = r["cpg.fl_F.sigma_s"]
    i = int(round(stop / DT))
    assert np.max(np.abs(sig[i:] / sig[i] - 1)) <= 0.01
    assert M.f0_from_sigma_s(sig[i]) == pytest.approx(f, rel=0.02)


@pytest.mark.parametrize("f, a", [(0.3, 1.0), (0.9, 0.5), (1.5, 0.2)])
def test_frequency_locked_loop_estimates_a_sine(f, a):
    d = Diagram("t")
    d.add("fll", FrequencyLockedLoop())
    d.expose_input("u", "fll.u")
    r = d.compile(DT).simulate(40.0, DT, inputs={"u": lambda t: a * np.sin(2 * np.pi * f * t)})
    w = r["fll.omega"][r.time > 30]
    assert np.all(np.abs(w / (2 * np.pi * f) - 1) < 0.005)


def test_closed_form_sigma_s_matches_the_cells_ringing():
    """σs*(f) inverts the linearised cell: its free ringing (σf = 1, small amplitude) runs at
    √(ω0² − (δ/2)²), δ = (1 + τm/τs − σf)/τm the damping: 0.4 % below ω0 at 0.3 Hz."""
    from cpgblocks.analysis.models import rs_cell

    for f in (0.3, 0.45, 0.9, 1.2):
        sigma_s = M.sigma_s_for(f)
        d = rs_cell(sigma_s=sigma_s, A_f=1.0, eps=0.0)
        r = d.compile(1e-3).simulate(20.0, 1e-3, inputs={"F": 0.0}, x0={"cell.V": 1e-3})
        V = r["cell.V"]
        up = np.where((V[:-1] < 0) & (V[1:] >= 0))[0]
        tz = r.time[up]
        f_ring = (len(tz) - 1) / (tz[-1] - tz[0])
        delta = (1 + 0.1 - 1.0) / 0.35
        f_lin = math.sqrt((2 * math.pi * f) ** 2 - (delta / 2) ** 2) / (2 * math.pi)
        assert f_ring == pytest.approx(f_lin, rel=2e-3)
        assert f_ring == pytest.approx(f, rel=5e-3)


@pytest.fixture(scope="module")
def fast_runs():
    return run_experiment("all", None, figures=False, entrainment="fast")["experiments"]


DRIVEN = {"frequency": ("LShoulderRoll", "LShoulderPitch", "LElbowYaw"),
          "amplitude": ("LShoulderRoll", "LShoulderPitch", "LElbowYaw"),
          "movement": ("LShoulderRoll", "LShoulderPitch", "LElbowYaw"),
          "infinity": ("LShoulderRoll", "LShoulderPitch", "LElbowYaw")}


def test_fast_interactions_record_the_mode_and_new_metrics(fast_runs):
    for m in fast_runs.values():
        assert m["parameters"]["entrainment"] == "fast"
        for jm in m["joints"].values():
            for h in jm["halves"]:
                assert {"time_to_lock_cycles", "f0_wobble"} <= set(h)


@pytest.mark.parametrize("name", list(DRIVEN))
def test_shoulders_lock_within_three_cycles_of_each_change(fast_runs, name):
    for joint in ("LShoulderRoll", "LShoulderPitch"):
        for h in fast_runs[name]["joints"][joint]["halves"]:
            if h["f_input_hz"] > 0:
                assert h["time_to_lock_cycles"] is not None, (name, joint, h)
                assert h["time_to_lock_cycles"] <= 3.0, (name, joint, h)


@pytest.mark.parametrize("name", list(DRIVEN))
def test_shoulders_hold_phase_over_the_last_10_s(fast_runs, name):
    for joint in ("LShoulderRoll", "LShoulderPitch"):
        assert fast_runs[name]["joints"][joint]["plv_last_10s"] >= 0.98


@pytest.mark.parametrize("name", list(DRIVEN))
def test_elbow_locks_within_five_cycles_of_each_change_and_holds_phase(fast_runs, name):
    jm = fast_runs[name]["joints"]["LElbowYaw"]
    changes = jm["halves"][1:] if name != "infinity" else []  # infinity: no change
    for h in changes:
        assert h["time_to_lock_cycles"] is not None and h["time_to_lock_cycles"] <= 5.0, h
    assert jm["plv_last_10s"] >= 0.98


def test_lock_map_fast_mode_locks_wider_and_sooner():
    from cpgblocks.analysis.entrainment import lock_map

    m = lock_map(freqs_hz=(0.3, 0.9, 1.2), amplitudes=(0.2, 1.0), t_end=30.0)
    assert m.locked["fast"].sum() > m.locked["paper"].sum()
    assert np.all(m.locked["fast"])
    i = 1  # 0.9 Hz, amplitude 1: from σs = 10 (0.455 Hz)
    assert m.cycles["fast"][i, 1] <= 3.0 < m.cycles["paper"][i, 1]


def test_locked_orbit_multipliers_of_the_fast_rule():
    """Stable, faster than the paper rule's, and with the confidence's multiplier e^(−1) (dc/dt
    = ω̂/2π (g − c) is linear in c with the rate f: one period multiplies it by e^(−1))."""
    from cpgblocks.analysis.entrainment import locked_orbit

    fast = locked_orbit("fast", 0.9, settle_s=30.0)
    paper = locked_orbit("paper", 0.9, settle_s=30.0)
    assert fast.stable and paper.stable
    mu = np.abs(fast.multipliers)
    assert np.min(np.abs(mu - math.exp(-1))) < 1e-3
    assert mu.max() < np.abs(paper.multipliers).max()
