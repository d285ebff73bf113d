"""The four interactions with the defaults (dt = 10 ms, RK4)."""

import json
import math

import numpy as np
import pytest

from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
from cpgblocks.experiments.metrics import sigma_s_for
from cpgblocks.experiments.runner import (
    EXPERIMENTS,
    build_controller,
    run_experiment,
    zero_order_hold,
)
from cpgblocks.scenarios import ScenarioOptions, camera_samples

JOINTS = ("LShoulderRoll", "LShoulderPitch", "LElbowYaw")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("experiments")
    res = run_experiment("all", out)["experiments"]
    return out, res


def test_every_interaction_writes_the_contract(runs):
    out, res = runs
    assert set(res) == set(EXPERIMENTS)
    for name in EXPERIMENTS:
        d = out / name
        m = json.loads((d / "metrics.json").read_text())
        assert set(m) >= {"joints", "guards", "parameters"}
        assert set(m["joints"]) == set(JOINTS)
        for j in JOINTS:
            jm = m["joints"][j]
            assert "time_to_lock_s" in jm and len(jm["halves"]) == 2
            for h in jm["halves"]:
                assert set(h) >= {"f_input_hz", "f0_hz", "sigma_s", "plv", "amplitude_rad"}
            assert [h["t_start_s"] for h in jm["halves"]] == [0.0, 15.0]
        header = (d / "traces.csv").read_text().splitlines()[0].split(",")
        assert header[0] == "time" and "LShoulderRoll.sigma_s_F" in header
        assert (d / f"{name}.png").stat().st_size > 10_000
        assert (d / "sigma_s.png").is_file()
    assert (out / "infinity" / "plv.png").is_file()


def test_frequency_interaction_learns_both_frequencies(runs):
    m = runs[1]["frequency"]
    for j in JOINTS:
        slow, fast = m["joints"][j]["halves"]
        assert slow["f_input_hz"] == pytest.approx(0.45) and fast["f_input_hz"] == 0.9
        assert slow["f0_hz"] == pytest.approx(0.45, rel=0.03)
        assert fast["f0_hz"] == pytest.approx(0.9, rel=0.03)
        assert slow["sigma_s"] == pytest.approx(10.0, abs=0.75)  # paper: "around 10"
    assert sigma_s_for(0.45) == pytest.approx(9.79, abs=0.01)


def test_frequency_learning_with_the_sign_flipped_does_not_converge():
    m = run_experiment("frequency", figures=False,
                       controller_options={"cpg_options": {"frequency_sign": -1.0}})
    for j in JOINTS:
        for h in m["joints"][j]["halves"]:
            assert abs(h["f0_rel_error"]) > 0.15
        assert m["joints"][j]["time_to_lock_s"] is None


def test_amplitude_interaction_command_falls_with_the_human(runs):
    m = runs[1]["amplitude"]
    # human amplitude ratio 0.5; measured commanded ratios SR 0.37, SP 0.38, EY 0.51
    for j in ("LShoulderRoll", "LShoulderPitch"):
        assert m["joints"][j]["amplitude_ratio"] < 0.6
    assert m["joints"]["LElbowYaw"]["amplitude_ratio"] < 0.75


def test_movement_interaction_pitch_drops_out_during_the_wave(runs):
    sp = runs[1]["movement"]["joints"]["LShoulderPitch"]["halves"]
    assert sp[0]["amplitude_rad"] < 0.005  # horizontal wave: no vertical motion
    assert sp[1]["amplitude_rad"] > 0.1  # circle (measured 0.26 rad)
    sr = runs[1]["movement"]["joints"]["LShoulderRoll"]["halves"]
    assert sr[0]["amplitude_rad"] > 0.1 and sr[1]["amplitude_rad"] > 0.1


def test_infinity_interaction_is_phase_locked(runs):
    j = runs[1]["infinity"]["joints"]
    assert j["LShoulderRoll"]["plv_last_10s"] >= 0.9
    assert j["LShoulderPitch"]["plv_last_10s"] >= 0.9
    assert j["LElbowYaw"]["plv_last_10s"] >= 0.9  # reported: measured 0.997
    assert j["LShoulderRoll"]["halves"][1]["f0_hz"] == pytest.approx(0.4, rel=0.03)
    assert j["LShoulderPitch"]["halves"][1]["f0_hz"] == pytest.approx(0.8, rel=0.03)


def test_ten_minutes_of_noisy_input_with_dropouts_stay_finite():
    opts = ScenarioOptions(duration=600.0, t_change=300.0, noise=0.1, dropout=0.2, seed=3)
    m = run_experiment("infinity", figures=False, options=opts)
    assert m["all_finite"] is True
    assert m["detected_fraction"] == pytest.approx(0.8, abs=1e-3)
    g = m["guards"]
    assert g["norm_H.clip"] > 0  # noise pushes the camera signal past ±1
    # A_f drifts down under eq. (8) (no equilibrium while V/A_f is O(1)) and reaches its floor
    assert g["cpg1.al_F.A_f_floor"] > 0
    assert all(isinstance(v, int) and v >= 0 for v in g.values())
    first = m["guards_first_s"]  # each engaged guard's first step, within the run
    assert set(first) == set(m["guards_engaged"]) and all(0 <= t < 600 for t in first.values())
    assert m["joints"]["LShoulderPitch"]["plv_last_10s"] > 0.8


@pytest.fixture(scope="module")
def two_steps():
    cam = camera_samples("frequency", ScenarioOptions())
    inp = {ch: zero_order_hold(cam["time"], cam[ch]) for ch in ("F_H", "F_V")}
    d, _ = build_controller()
    c = d.compile()
    outs = list(d.outputs_exposed)
    coarse = c.simulate(30.0, 0.01, inputs=inp, record=outs)
    fine = c.simulate(30.0, 0.001, inputs=inp, record=outs, record_every=10)
    return outs, coarse, fine


def test_rk4_10ms_agrees_with_1ms_on_every_joint_output(two_steps):
    """Joint commands, measured positions, CPG offsets and the camera-side CPG inputs."""
    outs, a, b = two_steps
    assert len(a.time) == len(b.time)
    checked = [n for n in outs if n.split("_")[0] in ("cmd", "pos", "offset")]
    checked += ["input_LShoulderRoll", "input_LShoulderPitch"]
    for n in checked:
        assert np.max(np.abs(a[n] - b[n])) < 1e-4, n


def test_rk4_10ms_against_1ms_on_the_learning_signals(two_steps):
    """σs and CPG3's re-normalised input exceed 1e-4 in absolute terms (measured 1.5e-3 for σs,
    1.05e-4 for EY's input): σs integrates a rate that oscillates by ±16/s at 0.9 Hz and the
    window normaliser multiplies CPG2's offset error (1.6e-5) by 2/span ≈ 4. Relative to σs
    (10–40) the error is 4e-5."""
    _, a, b = two_steps
    for j in JOINTS:
        s1, s2 = a[f"sigma_s_{j}"], b[f"sigma_s_{j}"]
        assert np.max(np.abs(s1 - s2) / np.abs(s2)) < 1e-4
    assert np.max(np.abs(a["input_LElbowYaw"] - b["input_LElbowYaw"])) < 2e-4


def test_video_input_runs_through_the_tracker(tmp_path):
    pytest.importorskip("cv2")
    m = run_experiment("infinity", tmp_path, video=True, duration=10.0, figures=False)
    assert m["input_source"].startswith("video (generated)")
    assert m["detected_fraction"] > 0.5
    assert math.isfinite(m["joints"]["LShoulderPitch"]["halves"][1]["f0_hz"])
    assert (tmp_path / "infinity" / "metrics.json").is_file()


def test_unknown_experiment_is_refused():
    from cpgblocks.core.errors import ParameterError

    with pytest.raises(ParameterError, match="circle"):
        run_experiment("circle")
    with pytest.raises(ParameterError, match="robot"):
        build_controller("gazebo")
    assert pepper_left_arm("simple").name == "pepper_left_arm"


@pytest.mark.parametrize("sigma_s0", [20.0, 5.0])
def test_slow_half_learns_sigma_s_near_10_from_another_start(sigma_s0):
    """The paper: σs "decreases in the first part … and stabilizes around 10"."""
    m = run_experiment("frequency", figures=False,
                       controller_options={"cpg_options": {"sigma_s0": sigma_s0}})
    for j in JOINTS:
        slow, fast = m["joints"][j]["halves"]
        assert slow["sigma_s"] == pytest.approx(10.0, abs=0.75)
        assert slow["f0_hz"] == pytest.approx(0.45, rel=0.03)
        assert fast["f0_hz"] == pytest.approx(0.9, rel=0.03)
