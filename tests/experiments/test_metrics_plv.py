"""Metrics: PLV (eq. 11) on known cases, f0(σs), time to lock, amplitude, frequency."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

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


@pytest.mark.parametrize("f", [0.4, 0.45, 0.8, 0.9])
@pytest.mark.parametrize("a", [0.0, 0.3])
def test_plv_up_to_the_record_end_with_the_periodic_pad(f, a):
    """Two clean sines, the second phase-modulated by a·sin(2π 0.1 t): over any 10 s (one
    modulation period) the PLV is |mean e^{−j a sin θ}| = J0(a) (1 for a = 0). Over the
    record's last 10 s, at every phase of its end, the phases of the periodically padded record
    meet it within 0.001; the mirror-padded ones read up to 0.017 low (what metrics.json's
    windows at the end of a run used to read)."""
    from scipy.special import j0

    t = np.arange(0, 30 + 1e-9, 1 / FS)
    k = t >= 20.0 - 1e-9
    period = int(round(FS / f))
    worst_mirror = 0.0
    for ph in np.linspace(0, 2 * np.pi, 8, endpoint=False):
        x = np.sin(2 * np.pi * f * t + ph)
        y = 0.3 * np.sin(2 * np.pi * f * t + ph - 1.1 + a * np.sin(2 * np.pi * 0.1 * t))
        px, py = (instantaneous_phase(s, period=period) for s in (x, y))
        assert plv(px[k], py[k], phases=True) == pytest.approx(j0(a), abs=1e-3)
        err = np.angle(np.exp(1j * (px - (2 * np.pi * f * t + ph - np.pi / 2))))
        assert np.max(np.abs(err[k])) < np.radians(2.5)
        mx, my = instantaneous_phase(x), instantaneous_phase(y)
        worst_mirror = max(worst_mirror, j0(a) - plv(mx[k], my[k], phases=True))
    assert worst_mirror > 5e-3


def test_periodic_pad_falls_back_to_the_mirror_and_checks_its_period():
    x = np.sin(2 * np.pi * 0.5 * T[:150])
    assert np.array_equal(instantaneous_phase(x, period=400), instantaneous_phase(x))
    for bad in (1, 2.5, -3):
        with pytest.raises(ParameterError, match="period"):
            instantaneous_phase(x, period=bad)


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


def _rs_cell_rhs(x, sigma_s, sigma_f, tau_m=0.35, tau_s=3.5, A_f=1.0):
    """Eqs. (1)-(2) of one unforced cell without inhibition, written out again."""
    V, y = x
    th = np.tanh(sigma_f * V / A_f)
    return np.array([y, (sigma_f - tau_m / tau_s - 1 - sigma_f * th**2) * y / tau_m
                     - (1 + sigma_s) / (tau_s * tau_m) * V + A_f / (tau_s * tau_m) * th])


@pytest.mark.parametrize("sigma_s", [2.0, 10.0, 40.0])
def test_f0_of_sigma_s_is_the_natural_frequency_of_the_cell_at_rest(sigma_s):
    """|λ| of the rest Jacobian of eq. (2) (central differences) is the natural angular
    frequency of the linearised cell, damped or not."""
    h = 1e-6
    J = np.column_stack([(_rs_cell_rhs(h * e, sigma_s, 1.0) - _rs_cell_rhs(-h * e, sigma_s, 1.0))
                         / (2 * h) for e in np.eye(2)])
    lam = np.linalg.eigvals(J)
    assert f0_from_sigma_s(sigma_s) == pytest.approx(abs(lam[0]) / (2 * math.pi), rel=1e-8)


def test_f0_of_sigma_s_is_the_period_of_the_undamped_cell():
    """At σf = 1 + τm/τs the linear damping vanishes: a small oscillation integrated with
    scipy runs at f0 (zero crossings of V over ten periods)."""
    sigma_f, sigma_s = 1.1, 10.1
    f0 = float(f0_from_sigma_s(sigma_s, sigma_f=sigma_f))
    r = solve_ivp(lambda t, x: _rs_cell_rhs(x, sigma_s, sigma_f), (0, 10.5 / f0), [1e-4, 0.0],
                  method="DOP853", rtol=1e-11, atol=1e-15, dense_output=True)
    t = np.linspace(0, 10.5 / f0, 200_001)
    v = r.sol(t)[0]
    up = t[1:][(v[:-1] < 0) & (v[1:] >= 0)]
    assert len(up) == 10
    assert 1 / np.mean(np.diff(up)) == pytest.approx(f0, rel=1e-5)


def test_sigma_s_for_inverts_f0_and_f0_refuses_a_negative_root():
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
