"""Plasticity drift (eqs. 7 and 8) and entrainment maps."""

import json

import numpy as np
import pytest

from cpgblocks.analysis.linearize import NumericSystem
from cpgblocks.analysis.models import joint_cpg_diagram
from cpgblocks.analysis.plasticity import drift_grid, intrinsic_sigma_s
from cpgblocks.analysis.tongue import plv, tongue_map
from cpgblocks.core.errors import ParameterError


@pytest.fixture(scope="module")
def cpg():
    return NumericSystem(joint_cpg_diagram())


def test_frequency_learning_has_a_stable_equilibrium_near_the_input_frequency(cpg):
    g = drift_grid(cpg, "fl_F.sigma_s", [0.5], np.linspace(6.0, 20.0, 8), settle_time=30.0)
    zeros = g.zeros()[0]
    assert len(zeros) == 1
    z = zeros[0]
    assert z["stable"] and z["slope"] < -0.5  # converges within a few seconds
    # σs* sits close to (slightly above) the σs whose linear frequency is the input's
    assert abs(z["value"] - intrinsic_sigma_s(0.5)) < 1.5


def test_printed_amplitude_rule_equilibrium_is_unstable(cpg):
    g = drift_grid(cpg, "al_F.A_f", [0.5], [0.2, 1.0, 5.0, 20.0, 50.0], settle_time=30.0)
    d = g.drift[0]
    assert np.all(d[:4] < 0) and d[4] > 0  # A_f shrinks below A*, grows above it
    z = g.zeros()[0]
    assert len(z) == 1 and not z[0]["stable"]
    assert 20.0 < z[0]["value"] < 50.0
    # with μ = 5e-6 the drift at A_f = 1 is ~1e-3 /s: under 0.1 in a 30 s interaction
    assert 1e-4 < -d[1] < 3e-3


def test_drift_grid_rejects_unknown_state(cpg):
    with pytest.raises(ParameterError, match="must be"):
        drift_grid(cpg, "wl_F.eps", [0.5], [1.0, 2.0])


def test_plv_of_locked_and_detuned_signals():
    t = np.linspace(0, 20, 2001)
    a = np.sin(2 * np.pi * 0.5 * t)
    b = np.sin(2 * np.pi * 0.5 * t - 1.0)
    c = np.sin(2 * np.pi * 0.8 * t)
    v = plv(np.stack([a, a], 1), np.stack([b, c], 1))
    assert v[0] > 0.99 and v[1] < 0.2
    with pytest.raises(ParameterError):
        plv(a, c[:10])


def test_tongue_wider_with_plasticity():
    m = tongue_map(freqs_hz=np.linspace(0.25, 0.75, 6), amplitudes=(0.05, 0.2, 0.8),
                   sigma_f=(1.0, 1.3), t_end=40.0)
    fr = m.locked_fraction()
    assert fr["sigma_f=1.3"]["on"] > fr["sigma_f=1.3"]["off"] + 0.2
    # the paper's σf = 1 is a damped resonator: it follows any input, the whole grid "locks"
    assert fr["sigma_f=1"]["off"] == 1.0 and fr["sigma_f=1"]["on"] == 1.0
    # plasticity moved σs towards the input (lowest frequency, strongest input)
    assert m.sigma_s_end[1, 1, 0, 2] < 6.0 < m.sigma_s_end[1, 0, 0, 2]
    json.dumps(m.to_json())


def test_tongue_rejects_bad_window():
    with pytest.raises(ParameterError, match="window"):
        tongue_map(t_end=5.0, window=10.0)


def test_plastic_locked_orbit_is_stable_with_sigma_s_free(cpg):
    from cpgblocks.analysis.plasticity import plastic_orbit

    r = plastic_orbit(cpg, 0.5, sigma_s_guess=12.0)
    assert r["stable"]
    mods = np.abs(np.array([complex(*m) for m in r["orbit"]["multipliers"]]))
    assert len(mods) == 6 and mods.max() < 0.7  # 4 RS + 2 σs directions
    assert abs(r["sigma_s_mean"] - 12.41) < 0.05
    # σs ripples within the period: learning is not slow next to the 2 s period at ε = 1
    assert r["sigma_s_max"] - r["sigma_s_min"] > 1.0
