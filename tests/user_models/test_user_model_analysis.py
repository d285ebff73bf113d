"""Hopf points, limit cycles and frequency responses of user models declared outside the
package (``tests/user_models/models/``), against closed forms and published values."""

import json
import math

import numpy as np
import pytest
import sympy as sp
from model_refs import FHN, MATSUOKA, NORMAL_FORM, VDP, cli

from cpgblocks.analysis.equilibria import RESIDUAL_TOL, find_equilibria
from cpgblocks.analysis.hopf import max_real_eig
from cpgblocks.analysis.linearize import NumericSystem
from cpgblocks.core.model_ref import load_model


def run_json(args, capsys, tmp_path, name):
    rc, out, err = cli([*args, "--out", str(tmp_path)], capsys)
    assert rc == 0, err
    assert json.loads(out)["json"] == str(tmp_path / f"{name}.json")
    return json.loads((tmp_path / f"{name}.json").read_text()), err


def test_equilibria_accepted_on_the_scaled_residual():
    # hybr reports "not making good progress" at this kinked model's root; the residual decides.
    num = NumericSystem(load_model(MATSUOKA, ["a=1.2"]))
    (eq,) = find_equilibria(num)
    assert np.allclose(eq.x, 1.0 / (1 + 1.2 + 2.5), atol=1e-14)
    assert eq.scaled_residual <= RESIDUAL_TOL
    m, x, _ = max_real_eig(num, {"osc.a": 1.2}, num.x_vector(None))
    assert np.allclose(x, eq.x) and m < 0


@pytest.mark.parametrize(("tau", "T", "b"), [(0.5, 1.0, 2.5), (0.3, 1.5, 2.0)])
def test_matsuoka_hopf_point_and_frequency(capsys, tmp_path, tau, T, b):
    data, err = run_json(["analyze", "hopf", "--model", MATSUOKA, "--param", "osc.a",
                          "--range", "1.05,1.8", "--set", f"osc.tau={tau}",
                          "--set", f"osc.T={T}", "--set", f"osc.b={b}"], capsys, tmp_path,
                         "hopf")
    a_star = 1 + tau / T
    omega = math.sqrt((b - tau / T) / (tau * T))
    assert abs(data["value"] - a_star) <= 1e-9
    assert data["crossing_frequency_rad_s"] == pytest.approx(omega, rel=1e-9)
    assert data["crossing_frequency_hz"] == pytest.approx(omega / (2 * math.pi), rel=1e-9)
    assert data["direction"] == "loses stability" and data["tolerance"] <= 1e-11
    # Piecewise linear near its rest state: no cubic term decides the criticality.
    assert data["criticality"] == "undetermined"
    for key in ("sweep", "eigenvalues_at_threshold", "bracket"):
        assert key in data
    x_star = 1 / (1 + a_star + b)  # both units at rest, on the smooth side of the kink
    assert data["equilibrium"] == pytest.approx([x_star] * 4, abs=1e-12)
    assert data["equilibrium_state"]["osc.v2"] == pytest.approx(x_star, abs=1e-12)
    assert f"Hopf point osc.a = {data['value']:.10g}" in err
    assert "undetermined" in err and f"wrote {tmp_path / 'hopf.json'}" in err


def gh_coefficient(f, xs, omega):
    """Guckenheimer & Holmes (1983) eq. 3.4.11 for a planar field f at its Hopf point xs: the
    coefficient whose sign is that of the first Lyapunov coefficient."""
    X = sp.symbols("x0 x1")
    J = sp.Matrix(f).jacobian(X).subs(dict(zip(X, xs, strict=True)))
    lam, vecs = np.linalg.eig(np.array(J, float))
    v = vecs[:, int(np.argmax(lam.imag))]
    P = sp.Matrix(np.column_stack([v.imag, v.real]))  # J P = P [[0, -ω], [ω, 0]]
    xi, eta = sp.symbols("xi eta")
    shifted = {X[k]: xs[k] + (P @ sp.Matrix([xi, eta]))[k] for k in range(2)}
    F, G = P.inv() @ sp.Matrix([fk.subs(shifted) for fk in f])
    d = {(i, j): (sp.diff(F, xi, i, eta, j) if j else sp.diff(F, xi, i),
                  sp.diff(G, xi, i, eta, j) if j else sp.diff(G, xi, i))
         for i, j in ((3, 0), (1, 2), (2, 1), (0, 3), (1, 1), (2, 0), (0, 2))}
    at0 = {xi: 0, eta: 0}

    def Fd(i, j):
        return float(d[i, j][0].subs(at0))

    def Gd(i, j):
        return float(d[i, j][1].subs(at0))

    return ((Fd(3, 0) + Fd(1, 2) + Gd(2, 1) + Gd(0, 3)) / 16
            + (Fd(1, 1) * (Fd(2, 0) + Fd(0, 2)) - Gd(1, 1) * (Gd(2, 0) + Gd(0, 2))
               - Fd(2, 0) * Gd(2, 0) + Fd(0, 2) * Gd(0, 2)) / (16 * omega))


def test_fitzhugh_nagumo_hopf_current_and_criticality(capsys, tmp_path):
    a, b, eps = 0.7, 0.8, 0.08
    data, err = run_json(["analyze", "hopf", "--model", FHN, "--param", "FitzHughNagumo.I",
                          "--range", "0,0.6"], capsys, tmp_path, "hopf")
    v = -math.sqrt(1 - eps * b)  # trace 1 − v² − εb = 0 on the lower branch
    w = (v + a) / b
    current = w - v + v ** 3 / 3
    omega = math.sqrt(eps * (1 - eps * b * b))  # the determinant at that point
    assert abs(data["value"] - current) <= 1e-9
    assert data["crossing_frequency_rad_s"] == pytest.approx(omega, rel=1e-9)
    X = sp.symbols("x0 x1")
    field = [X[0] - X[0] ** 3 / 3 - X[1] + current, eps * (X[0] + a - b * X[1])]
    gh = gh_coefficient(field, [v, w], omega)
    assert data["criticality"] == ("subcritical" if gh > 0 else "supercritical")
    assert np.sign(data["first_lyapunov_coefficient"]) == np.sign(gh) != 0
    assert data["criticality"] in err


@pytest.mark.parametrize("sigma", [-1.0, 0.5])
def test_normal_form_lyapunov_coefficient(capsys, tmp_path, sigma):
    data, _ = run_json(["analyze", "hopf", "--model", NORMAL_FORM, "--set", f"sigma={sigma}",
                        "--param", "nf.mu", "--range=-0.3,0.2"], capsys, tmp_path, "hopf")
    assert abs(data["value"]) <= 1e-12
    assert data["first_lyapunov_coefficient"] == pytest.approx(2 * sigma / 1.5, rel=1e-6)
    assert data["criticality"] == ("supercritical" if sigma < 0 else "subcritical")


def test_van_der_pol_hopf_is_degenerate(capsys, tmp_path):
    # At μ = 0 every nonlinear term of van der Pol vanishes: l1 = 0, nothing to decide with.
    data, _ = run_json(["analyze", "hopf", "--model", VDP, "--param", "VanDerPol.mu",
                        "--range=-0.5,0.5"], capsys, tmp_path, "hopf")
    assert data["value"] == 0.0 and data["crossing_frequency_rad_s"] == pytest.approx(1.0)
    assert data["criticality"] == "undetermined"


def test_van_der_pol_limit_cycle(capsys, tmp_path):
    data, err = run_json(["analyze", "limit-cycle", "--model", VDP], capsys, tmp_path,
                         "limit_cycle")
    # Published high-precision values: T = 6.663286859323130 s, max |x| = 2.00861986.
    assert abs(data["period_s"] - 6.6633) <= 1e-3
    assert data["period_s"] == pytest.approx(6.663286859323130, abs=1e-8)
    assert data["outputs"]["x"]["amplitude"] == pytest.approx(2.00861986, abs=1e-6)
    assert data["trivial_multiplier"] == pytest.approx([1.0, 0.0], abs=1e-7)
    (mu,) = data["nontrivial_multipliers"]
    assert 0 < mu[0] < 1e-3 and data["stable"]
    assert "stable limit cycle, period 6.66328" in err
    assert (tmp_path / "limit_cycle.png").stat().st_size > 0


def test_matsuoka_limit_cycle_has_the_trivial_multiplier(capsys, tmp_path):
    data, _ = run_json(["analyze", "limit-cycle", "--model", MATSUOKA], capsys, tmp_path,
                       "limit_cycle")
    assert data["trivial_multiplier"] == pytest.approx([1.0, 0.0], abs=1e-6)
    assert len(data["nontrivial_multipliers"]) == 3 and data["stable"]
    # The half-centres alternate: both outputs swing alike, from silence (max(0, x) = 0).
    y1, y2 = data["outputs"]["y1"], data["outputs"]["y2"]
    assert y1["min"] == 0.0 and y1["amplitude"] == pytest.approx(y2["amplitude"], rel=1e-6)


@pytest.mark.parametrize(("sets", "message"), [
    (["--set", "a=1.2"], "settles to an equilibrium"),
    (["--set", "VanDerPol.mu=-1", "--set", "VanDerPol.x=3"], "diverges"),
])
def test_limit_cycle_errors(capsys, tmp_path, sets, message):
    model = MATSUOKA if sets[1] == "a=1.2" else VDP
    rc, _, err = cli(["analyze", "limit-cycle", "--model", model, *sets, "--out",
                      str(tmp_path)], capsys)
    assert rc == 1 and message in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "limit_cycle.json").exists()


def test_limit_cycle_needs_a_model(capsys):
    rc, _, err = cli(["analyze", "limit-cycle"], capsys)
    assert rc == 2 and "give --model MODEL" in err


def test_bode_at_an_unstable_point_reports_the_linear_model_alone(capsys, caplog, tmp_path):
    data, err = run_json(["analyze", "bode", "--model", MATSUOKA, "--input", "u", "--output",
                          "y1"], capsys, tmp_path, "bode")
    assert data["operating_point_class"] == "unstable"
    assert data["sine_dwell"] is None and "linear model alone" in data["sine_dwell_note"]
    assert "linear model alone" in err
    # x* = s/(1 + a + b) in both units, y1 = x1: the DC gain from u is 1/(1 + a + b).
    assert data["margins_unity_feedback"]["dc_gain"] == pytest.approx(1 / 5.5, rel=1e-12)


def test_bode_at_a_stable_point_chooses_its_grid_without_warnings(capsys, caplog, tmp_path):
    data, err = run_json(["analyze", "bode", "--model", MATSUOKA, "--set", "a=1.2", "--input",
                          "u", "--output", "y1"], capsys, tmp_path, "bode")
    assert data["operating_point_class"] == "stable"
    assert data["sine_dwell"]["max_abs_gain_error_db"] < 1e-3
    assert "whole number of steps" not in err + caplog.text
    assert "sine dwell at 9 frequencies" in err
