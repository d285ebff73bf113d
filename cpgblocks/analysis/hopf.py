"""Hopf boundaries and two-parameter stability maps.

For one RS cell, eq. (2) linearised at rest has trace (σf − 1 − τm/τs)/τm and determinant
c·(1 + σs − σf)/(τm τs) with c = 1 − W/2 (the inhibition factor of eq. (1) at y = 0). The
trace vanishes, with a positive determinant, at the Hopf point σf* = 1 + τm/τs
(docs/model.md §2.6 and §2.10). The numeric boundary solves max Re λ(σf) = 0 at the numerically
found equilibrium with Brent's method.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from cpgblocks.analysis.equilibria import solve_equilibrium
from cpgblocks.analysis.linearize import NumericSystem
from cpgblocks.core.errors import ParameterError, SimulationError


def rs_rest_matrix(tau_m: float, tau_s: float, sigma_f: float, sigma_s: float,
                   W: float = 0.0) -> np.ndarray:
    """Closed-form Jacobian of one RS cell at V = y = 0 (partner's y = 0)."""
    c = 1.0 - W / 2.0
    return np.array([[0.0, c],
                     [-(1.0 + sigma_s - sigma_f) / (tau_m * tau_s),
                      (sigma_f - 1.0 - tau_m / tau_s) / tau_m]])


def rs_rest_closed_form(tau_m: float, tau_s: float, sigma_f: float, sigma_s: float,
                        W: float = 0.0) -> dict:
    """Closed-form rest eigenvalues, ω0, damping of one RS cell (docs/model.md §2.1, §2.6).

    λ² − a λ + ω0² = 0 with a = (σf − 1 − τm/τs)/τm (the damping term) and
    ω0² = (1 − W/2)(1 + σs − σf)/(τm τs); W = 0 gives the ω of docs/model.md §2.1 exactly.
    """
    a = (sigma_f - 1.0 - tau_m / tau_s) / tau_m
    w0sq = (1.0 - W / 2.0) * (1.0 + sigma_s - sigma_f) / (tau_m * tau_s)
    disc = complex(a * a / 4.0 - w0sq)
    root = np.sqrt(disc)
    lam = np.array([a / 2.0 - root, a / 2.0 + root])
    lam = lam[np.lexsort((lam.imag, lam.real))]
    w0 = float(np.sqrt(w0sq)) if w0sq > 0 else float("nan")
    return {"eigenvalues": lam, "damping_term": a, "omega0": w0,
            "zeta": float(-a / (2 * w0)) if w0sq > 0 else float("nan"),
            "f0_hz": w0 / (2 * np.pi) if w0sq > 0 else float("nan")}


def hopf_sigma_f_analytic(tau_m: float, tau_s: float) -> float:
    """σf* = 1 + τm/τs."""
    return 1.0 + tau_m / tau_s


def max_real_eig(num: NumericSystem, params: Mapping[str, float], x_guess: np.ndarray,
                 u: np.ndarray | None = None, freeze: Sequence[str] = ()
                 ) -> tuple[float, np.ndarray, np.ndarray]:
    """Largest Re λ at the equilibrium found by Newton from ``x_guess``: (value, x*, λ).

    ``params`` may also name states listed in ``freeze``: those are held at the given value (or
    at ``x_guess``), left out of the solve and of the spectrum (learning frozen).
    """
    u = num.u_vector(None) if u is None else u
    x = np.asarray(x_guess, float).copy()
    plain = {}
    for k, v in params.items():
        if k in freeze:
            x[num.state_index(k)] = float(v)
        else:
            plain[k] = v
    p = num.p_vector(plain)
    fz = [num.state_index(s) for s in freeze]
    free = [i for i in range(len(x)) if i not in fz]

    try:
        xs, _ = solve_equilibrium(num, x, u, p, free)
    except SimulationError as exc:
        raise SimulationError(f"{exc} for {dict(params)}") from None
    lam = np.linalg.eigvals(num.A(0.0, xs, u, p)[np.ix_(free, free)])
    return float(np.max(lam.real)), xs, lam


def hopf_numeric(num: NumericSystem, param: str, bracket: tuple[float, float],
                 fixed: Mapping[str, float] | None = None, x_guess=None,
                 xtol: float = 1e-13) -> dict:
    """The value of ``param`` in ``bracket`` where max Re λ crosses 0 (Brent), and λ there."""
    lo, hi = bracket
    x0 = num.x_vector(None) * 0.0 if x_guess is None else np.asarray(x_guess, float)
    base = dict(fixed or {})

    def g(v):
        return max_real_eig(num, {**base, param: v}, x0)[0]

    glo, ghi = g(lo), g(hi)
    if glo * ghi > 0:
        raise ParameterError(
            f"max Re λ has the same sign at {param} = {lo} ({glo:.3g}) and {hi} ({ghi:.3g}); "
            "choose a bracket that contains the Hopf point"
        )
    star = optimize.brentq(g, lo, hi, xtol=xtol, rtol=4 * np.finfo(float).eps)
    _, x, lam = max_real_eig(num, {**base, param: star}, x0)
    crossing = lam[np.argmax(lam.real)]
    return {"param": param, "value": float(star), "equilibrium": x,
            "eigenvalues": lam, "crossing_frequency_rad_s": float(abs(crossing.imag)),
            "max_real_below": glo, "max_real_above": ghi}


@dataclass
class StabilityMap:
    """max Re λ of the equilibrium on a grid of two parameters (rows: ``p2``, columns: ``p1``)."""

    p1: str
    v1: np.ndarray
    p2: str
    v2: np.ndarray
    max_real: np.ndarray

    @property
    def stable_fraction(self) -> float:
        return float(np.mean(self.max_real < 0))

    def to_json(self) -> dict:
        return {"p1": self.p1, "values1": self.v1.tolist(), "p2": self.p2,
                "values2": self.v2.tolist(), "max_real": self.max_real.tolist(),
                "stable_fraction": self.stable_fraction}


def stability_map(num: NumericSystem, p1: str, v1: Sequence[float], p2: str,
                  v2: Sequence[float], fixed: Mapping[str, float] | None = None,
                  x_guess=None, u0=None, freeze: Sequence[str] = ()) -> StabilityMap:
    """max Re λ of the equilibrium continued from ``x_guess`` over the ``p1 × p2`` grid.

    ``p1``/``p2`` are parameters, or states listed in ``freeze`` (e.g. a frozen σs); see
    :func:`max_real_eig`.
    """
    v1, v2 = np.asarray(v1, float), np.asarray(v2, float)
    out = np.full((len(v2), len(v1)), np.nan)
    u = num.u_vector(u0)
    guess = num.x_vector(x_guess)
    for i, b in enumerate(v2):
        row_guess = guess
        for j, a in enumerate(v1):
            try:
                m, x, _ = max_real_eig(num, {**(fixed or {}), p1: a, p2: b}, row_guess, u,
                                       freeze)
            except SimulationError:
                continue
            out[i, j] = m
            row_guess = x
    return StabilityMap(p1, v1, p2, v2, out)
