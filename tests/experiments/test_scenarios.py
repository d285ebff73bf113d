"""Scenario generators: the paper's four interactions (Jouaiti & Hénaff 2019, section IV)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cpgblocks.core.errors import ParameterError
from cpgblocks.scenarios import (
    SCENARIOS,
    ScenarioOptions,
    camera_samples,
    channel_frequencies,
    hand_trajectories,
    hand_trajectory,
    input_frequencies,
)

T = np.linspace(0.0, 30.0, 30001)


def _dominant_hz(x: np.ndarray, dt: float) -> float:
    x = x - x.mean()
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size), n=8 * x.size))
    freqs = np.fft.rfftfreq(8 * x.size, dt)
    return float(freqs[np.argmax(spec)])


def test_names_and_defaults():
    assert SCENARIOS == ("frequency", "amplitude", "movement", "infinity")
    assert input_frequencies("frequency") == (0.45, 0.9)
    assert input_frequencies("amplitude") == (0.5, 0.5)
    assert input_frequencies("frequency", ScenarioOptions(frequency_hz=0.3)) == (0.3, 0.6)
    assert channel_frequencies("infinity")["F_V"] == (0.8, 0.8)
    assert channel_frequencies("movement")["F_V"] == (0.0, 0.5)


@pytest.mark.parametrize("name", SCENARIOS)
def test_range_and_measured_frequencies(name):
    opts = ScenarioOptions()
    fh, fv = hand_trajectory(name, T, opts)
    assert fh.shape == fv.shape == T.shape
    assert np.all(np.abs(fh) <= 1.0 + 1e-12) and np.all(np.abs(fv) <= 1.0 + 1e-12)
    dt = T[1] - T[0]
    chans = channel_frequencies(name, opts)
    for half, sl in ((0, T < 15.0), (1, T > 16.0)):
        for key, sig in (("F_H", fh), ("F_V", fv)):
            f = chans[key][half]
            if f == 0.0:
                assert np.ptp(sig[sl]) < 1e-9
            else:
                assert _dominant_hz(sig[sl], dt) == pytest.approx(f, rel=0.04)


@pytest.mark.parametrize("name", SCENARIOS)
def test_continuous(name):
    fh, fv = hand_trajectory(name, T)
    # max step over 1 ms must be tiny (no jumps at the change)
    assert np.max(np.abs(np.diff(fh))) < 0.01 and np.max(np.abs(np.diff(fv))) < 0.01


def test_amplitude_halves_and_movement_shape():
    fh, fv = hand_trajectory("amplitude", T)
    assert np.ptp(fh[T < 15]) == pytest.approx(2.0, abs=1e-3)
    assert np.ptp(fh[T > 16]) == pytest.approx(1.0, abs=1e-3)
    r = np.hypot(fh, fv)
    assert np.allclose(r[T < 15], 1.0) and np.allclose(r[T > 16], 0.5)
    fh, fv = hand_trajectory("movement", T, ScenarioOptions(amplitude=0.8))
    assert np.allclose(fv[T <= 15], 0.0)
    assert np.allclose(np.hypot(fh, fv)[T > 16], 0.8)
    fh, fv = hand_trajectory("frequency", T)
    assert np.array_equal(fh, fv)  # diagonal wave


def test_infinity_is_figure_eight():
    fh, fv = hand_trajectory("infinity", T)
    # Gerono lemniscate: fv^2 = 4 fh^2 (1 - fh^2)
    assert np.allclose(fv**2, 4 * fh**2 * (1 - fh**2), atol=1e-9)


def test_asymmetry_faster_rise():
    t = np.linspace(0, 2.0, 20001)  # one period at 0.5 Hz
    opts = ScenarioOptions(asymmetry=0.9, frequency_hz=0.5)
    fh, _ = hand_trajectory("movement", t, opts)
    rising = np.mean(np.diff(fh) > 0)
    assert rising < 0.35
    sym, _ = hand_trajectory("movement", t, ScenarioOptions(frequency_hz=0.5))
    assert np.mean(np.diff(sym) > 0) == pytest.approx(0.5, abs=0.01)


def test_camera_samples_noise_dropout_hold():
    opts = ScenarioOptions(noise=0.05, dropout=0.2, seed=3)
    cam = camera_samples("amplitude", opts)
    assert set(cam) == {"time", "F_H", "F_V", "detected"}
    assert cam["time"].size == 300 and cam["time"][1] == pytest.approx(0.1)
    assert cam["detected"].dtype == bool
    assert np.sum(~cam["detected"]) == 60
    gt_h, _ = hand_trajectory("amplitude", cam["time"], opts)
    det = cam["detected"]
    assert np.std(cam["F_H"][det] - gt_h[det]) == pytest.approx(0.05, rel=0.25)
    for i in np.flatnonzero(~det):
        if i > 0:
            assert cam["F_H"][i] == cam["F_H"][i - 1]
    again = camera_samples("amplitude", opts)
    assert np.array_equal(again["F_H"], cam["F_H"])
    clean = camera_samples("amplitude", ScenarioOptions(camera_fps=30))
    assert clean["time"].size == 900 and clean["detected"].all()


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"duration": 0}, "duration"),
        ({"t_change": -1}, "t_change"),
        ({"frequency_hz": 0}, "frequency_hz"),
        ({"amplitude": 1.5}, "amplitude"),
        ({"asymmetry": 0.95}, "asymmetry"),
        ({"noise": -0.1}, "noise"),
        ({"dropout": 1.0}, "dropout"),
        ({"camera_fps": float("nan")}, "camera_fps"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_options(kwargs, field):
    with pytest.raises(ParameterError, match=field):
        ScenarioOptions(**kwargs)


def test_bad_name():
    with pytest.raises(ParameterError, match="waving.*frequency, amplitude"):
        hand_trajectory("waving", T)
    with pytest.raises(ParameterError, match="name"):
        camera_samples("nope")
    with pytest.raises(ParameterError, match="t contains"):
        hand_trajectory("frequency", np.array([0.0, np.nan]))


@settings(max_examples=30, deadline=None)
@given(
    name=st.sampled_from(SCENARIOS),
    amplitude=st.floats(0.05, 1.0),
    asymmetry=st.floats(0.0, 0.9),
    fhz=st.floats(0.1, 2.0),
)
def test_bounded_property(name, amplitude, asymmetry, fhz):
    opts = ScenarioOptions(amplitude=amplitude, asymmetry=asymmetry, frequency_hz=fhz)
    fh, fv = hand_trajectory(name, np.linspace(0, 30, 3001), opts)
    assert np.all(np.abs(fh) <= amplitude + 1e-9) and np.all(np.abs(fv) <= amplitude + 1e-9)


def test_many_trajectories_at_once_equal_each_one_bit_for_bit():
    rng = np.random.default_rng(7)
    t = np.arange(1502) * 0.02
    names = [SCENARIOS[i % 4] for i in range(23)] + ["frequency"] * 3
    opts = [ScenarioOptions(frequency_hz=float(rng.uniform(0.2, 2.0)),
                            amplitude=float(rng.uniform(0.1, 1.0)),
                            asymmetry=float(rng.choice([0.0, rng.uniform(0.0, 0.9)])),
                            t_change=float(rng.uniform(1.0, 25.0))) for _ in names]
    fh, fv = hand_trajectories(names, t, opts)
    assert fh.shape == fv.shape == (t.size, len(names))
    for b, (name, o) in enumerate(zip(names, opts, strict=True)):
        h, v = hand_trajectory(name, t, o)
        np.testing.assert_array_equal(fh[:, b], h)
        np.testing.assert_array_equal(fv[:, b], v)
    one_name = hand_trajectories(["amplitude"] * 4, t, opts[:4])
    np.testing.assert_array_equal(one_name[1][:, 2], hand_trajectory("amplitude", t, opts[2])[1])
    with pytest.raises(ParameterError, match="2 names but 1 options"):
        hand_trajectories(["frequency", "amplitude"], t, opts[:1])
    with pytest.raises(ParameterError, match="waving"):
        hand_trajectories(["waving"], t, opts[:1])
