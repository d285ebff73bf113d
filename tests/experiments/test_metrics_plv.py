"""Metrics: PLV (eq. 11) on known cases, f0(σs), time to lock, amplitude, frequency."""

import math

import numpy as np
import pytest

from cpgblocks.core.errors import ParameterError
from cpgblocks.experiments.metrics import (
    amplitude,
    dominant_frequency,
    f0_from_sigma_s,
    instantaneous_phase,
    moving_average,
    plv,
    sigma_s_for,
    sliding_plv,
    time_to_lock,
)

FS = 100.0
T = np.arange(0, 20, 1 / FS)


def test_constant_phase_lag_gives_plv_one():
    x = np.sin(2 * np.pi * 0.5 * T)
    y = 0.3 * np.sin(2 * np.pi * 0.5 * T - 1.1)
    # 1 up to the Hilbert transform's end effects (mirror padding: 0.995 over 20 s)
    assert plv(x, y) == pytest.approx(1.0, abs=0.01)
    k = slice(400, -400)  # two periods away from the ends
    assert plv(instantaneous_phase(x)[k], instantaneous_phase(y)[k], phases=True) > 0.999
    s = sliding_plv(x, y, FS, 2.0)
    assert np.all(np.isnan(s[:199])) and np.min(s[600:-400]) > 0.999


def test_independent_phases_give_plv_near_zero():
    rng = np.random.default_rng(1)
    a, b = rng.uniform(-np.pi, np.pi, 20000), rng.uniform(-np.pi, np.pi, 20000)
    assert plv(a, b, phases=True) < 0.03
    x = np.sin(2 * np.pi * 0.5 * T)
    y = np.sin(2 * np.pi * 0.5 * math.sqrt(2) * T)  # incommensurate frequencies
    assert plv(x, y) < 0.15


def test_hilbert_phase_of_a_sine():
    ph = instantaneous_phase(np.cos(2 * np.pi * 0.5 * T))
    k = slice(200, -200)
    err = np.angle(np.exp(1j * (ph[k] - 2 * np.pi * 0.5 * T[k])))
    assert np.max(np.abs(err)) < 0.02
    assert math.isnan(plv(np.zeros(100), np.ones(100)))
    with pytest.raises(ParameterError):
        plv(np.zeros(3), np.zeros(4))


def test_f0_of_sigma_s():
    assert f0_from_sigma_s(10.0) == pytest.approx(0.4547, abs=1e-4)
    assert f0_from_sigma_s(sigma_s_for(0.9)) == pytest.approx(0.9)
    assert math.isnan(float(f0_from_sigma_s(-2.0)))


def test_time_to_lock_and_amplitude():
    t = np.linspace(0, 10, 1001)
    f0 = 0.5 + 0.2 * np.exp(-t)  # within 2 % of 0.5 once 0.2 e^−t ≤ 0.01: t ≥ ln 20
    assert time_to_lock(t, f0, 0.5) == pytest.approx(math.log(20), abs=0.011)
    assert time_to_lock(t, f0 + 0.1, 0.5) is None
    assert amplitude(3 + 0.4 * np.sin(t)) == pytest.approx(0.4, abs=1e-3)
    assert moving_average(np.arange(5.0), 2).tolist() == [0.0, 0.5, 1.5, 2.5, 3.5]
    assert dominant_frequency(np.sin(2 * np.pi * 0.83 * T), FS) == pytest.approx(0.83, rel=3e-3)
