"""Tracker accuracy on the synthetic suite: 4 interactions x 320x240 and 640x480.

RMS position error <= 2 px at 320x240 and <= 3 px at 640x480 on detected frames, detection rate
>= 98 % on frames where the hand is visible, recovery within 1 s of the hand's return.
Videos (MJPG .avi, with sensor noise, flicker, motion blur, the white robot hand and a 1 s gap
without the hand) are generated at run time; 8 s clips keep the suite fast.
"""

from __future__ import annotations

import numpy as np
import pytest

from cpgblocks.scenarios import SCENARIOS, ScenarioOptions, camera_samples
from cpgblocks.vision.synthetic import (
    SIZES,
    SyntheticConfig,
    read_truth,
    scenario_video,
    write_video,
)
from cpgblocks.vision.track import track_file, track_video

OPTIONS = ScenarioOptions(duration=8.0, t_change=4.0, seed=1)
RMS_LIMIT = {(320, 240): 2.0, (640, 480): 3.0}
GAP = ((4.8, 5.8),)  # 1 s without the hand


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    root = tmp_path_factory.mktemp("vision_suite")
    out = {}
    for size in SIZES:
        for name in SCENARIOS:
            syn = SyntheticConfig(size=size, hidden_intervals=GAP)
            video, truth = write_video(name, OPTIONS, root / f"{name}_{size[0]}.avi", syn)
            out[name, size] = (video, read_truth(truth), track_file(video))
    return out


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("name", SCENARIOS)
def test_accuracy_and_detection(suite, name, size):
    _, truth, log = suite[name, size]
    assert log.frame.size == truth["frame"].size == 80
    visible = truth["visible"]
    assert 0 < np.sum(~visible) < 20  # the suite does contain frames without the hand
    rate = np.mean(log.detected[visible])
    assert rate >= 0.98, f"detection rate {rate:.3f} on visible frames"
    assert not np.any(log.detected[~visible]), "a hidden hand was 'detected'"
    ok = log.detected & visible
    err = np.hypot(log.px_x[ok] - truth["px_x"][ok], log.px_y[ok] - truth["px_y"][ok])
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms <= RMS_LIMIT[size], f"RMS error {rms:.2f} px"
    # normalised output tracks the scenario's own normalised position
    assert np.max(np.abs(log.x[ok] - truth["x"][ok])) < 0.05
    assert np.max(np.abs(log.y[ok] - truth["y"][ok])) < 0.05


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_recovers_within_one_second(suite, size):
    _, truth, log = suite["amplitude", size]
    visible = truth["visible"]
    back = np.flatnonzero(visible[1:] & ~visible[:-1]) + 1
    assert back.size >= 1
    for k in back:
        window = slice(k, k + 10)  # 1 s at 10 fps
        assert log.detected[window].any()
        first = k + int(np.argmax(log.detected[window]))
        assert truth["time_s"][first] - truth["time_s"][k] <= 1.0
    # while hidden, the last detected value is held and flagged
    hidden = np.flatnonzero(~visible)
    assert np.all(log.x[hidden] == log.x[hidden[0] - 1])
    assert {log.status[i] for i in hidden} == {"no_hand"}


def test_scenario_video_is_camera_samples(tmp_path):
    """``scenario_video`` shows what ``camera_samples`` reports: same positions, the hand absent
    exactly on its undetected frames; ``track_video`` gives back the same arrays."""
    opts = ScenarioOptions(duration=6.0, t_change=3.0, noise=0.02, dropout=0.1, seed=9)
    video, truth_csv = scenario_video("frequency", opts, tmp_path)
    assert video.name == "frequency_320x240.avi" and truth_csv.exists()
    truth = read_truth(truth_csv)
    ref = camera_samples("frequency", opts)
    np.testing.assert_array_equal(truth["visible"], ref["detected"])
    got = track_video(video)
    np.testing.assert_array_equal(got["detected"], ref["detected"])
    assert np.max(np.abs(got["F_H"] - ref["F_H"])) < 0.05
    assert np.max(np.abs(got["F_V"] - ref["F_V"])) < 0.05


def test_track_video_matches_camera_samples_layout(suite):
    video, truth, _ = suite["frequency", (320, 240)]
    got = track_video(video)
    ref = camera_samples("frequency", OPTIONS)
    assert set(got) == set(ref)
    for key in ref:
        assert got[key].shape == ref[key].shape
        assert got[key].dtype.kind == ref[key].dtype.kind
    np.testing.assert_allclose(got["time"], ref["time"])
    vis = truth["visible"]
    assert np.max(np.abs(got["F_H"][vis] - ref["F_H"][vis])) < 0.05
    assert np.max(np.abs(got["F_V"][vis] - ref["F_V"][vis])) < 0.05


def test_harder_options_noise_asymmetry_dropout(tmp_path):
    """Position jitter, skewed waveform, random missing frames, stronger flicker, noise, blur."""
    opts = ScenarioOptions(
        duration=6.0, t_change=3.0, asymmetry=0.7, noise=0.02, dropout=0.1, amplitude=0.9, seed=4
    )
    syn = SyntheticConfig(
        noise_std=6.0,
        flicker=0.15,
        robot_delay_s=0.2,
        quality=80,
        exposure_s=0.05,
        hidden_intervals=GAP,
    )
    video, truth_csv = write_video("movement", opts, tmp_path / "hard.avi", syn)
    truth = read_truth(truth_csv)
    log = track_file(video)
    vis = truth["visible"]
    assert np.sum(~vis) >= 12  # 6 random drops plus the 1 s gap (they may overlap)
    assert np.mean(log.detected[vis]) >= 0.98
    assert not np.any(log.detected[~vis])
    ok = log.detected & vis
    err = np.hypot(log.px_x[ok] - truth["px_x"][ok], log.px_y[ok] - truth["px_y"][ok])
    assert np.sqrt(np.mean(err**2)) <= 2.0


def _phase(x):
    from scipy.signal import hilbert

    return np.angle(hilbert(x - x.mean()))


def _dominant_hz(x, fps):
    x = x - x.mean()
    n = 16 * x.size
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size), n=n))
    return float(np.fft.rfftfreq(n, 1.0 / fps)[np.argmax(spec)])


def test_tracked_input_keeps_frequency_and_phase(tmp_path):
    """What the controller sees from video vs. from the generator: the same input frequency per
    half (within 1 %) and a phase-locking value above 0.99 (the CPG metrics' inputs)."""
    from cpgblocks.scenarios import input_frequencies

    opts = ScenarioOptions(duration=20.0, t_change=10.0, seed=5)
    video, truth_csv = scenario_video("frequency", opts, tmp_path, size=(320, 240))
    got = track_video(video)
    ref = camera_samples("frequency", opts)
    vis = read_truth(truth_csv)["visible"]  # the 1 s without the hand: hold the reference too
    held = np.maximum.accumulate(np.where(vis, np.arange(vis.size), 0))
    ref = {k: (v[held] if k in ("F_H", "F_V") else v) for k, v in ref.items()}
    f1, f2 = input_frequencies("frequency", opts)
    for key in ("F_H", "F_V"):
        for sl, f in ((slice(0, 100), f1), (slice(105, 200), f2)):
            assert _dominant_hz(got[key][sl], 10.0) == pytest.approx(f, rel=0.03)
            assert _dominant_hz(got[key][sl], 10.0) == pytest.approx(
                _dominant_hz(ref[key][sl], 10.0), rel=0.01
            )
        plv = np.abs(np.mean(np.exp(1j * (_phase(got[key]) - _phase(ref[key])))[20:-20]))
        assert plv > 0.99
