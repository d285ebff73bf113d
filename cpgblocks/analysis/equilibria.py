"""Equilibria of a diagram: scipy root finding from several starts, with their eigenvalues.

Each equilibrium carries its eigenvalues, damping ratios ζ = −Re λ/|λ|, natural frequencies
ωn = |λ| (rad/s) and a classification: ``stable`` (every Re λ < −tol), ``unstable`` (some
Re λ > tol) or ``neutral`` (the largest Re λ within ±tol, e.g. a conserved plastic state).

A root is accepted on its scaled residual, not on the solver's flag (scipy's hybr reports
"not making good progress" at a residual of 1e-16 near a ``max`` kink):

    ρ(x) = max_i |f_i(x)| / (1 + Σ_j |A_ij(x)| |x_j|)   ≤   RESIDUAL_TOL = 1e-9

The denominator is the size of the terms that cancel in f_i at the root, so ρ is the relative
error with which f vanishes (rounding alone gives ~1e-16); the 1 keeps a root at x = 0 measured
in the units of f.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from cpgblocks.analysis.linearize import NumericSystem
from cpgblocks.core.errors import ParameterError, SimulationError

#: Largest scaled residual ρ (module docstring) at which a point counts as an equilibrium.
RESIDUAL_TOL = 1e-9


@dataclass
class Equilibrium:
    """One equilibrium ``x`` of dx/dt = f(x, u0) with the spectrum of A there."""

    x: np.ndarray
    state_names: list[str]
    eigenvalues: np.ndarray
    residual: float
    tol: float = 1e-9
    scaled_residual: float | None = None

    @property
    def state(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.state_names, self.x, strict=True)}

    @property
    def damping(self) -> np.ndarray:
        """ζ = −Re λ / |λ| (1 for λ = 0 by convention)."""
        mag = np.abs(self.eigenvalues)
        with np.errstate(invalid="ignore", divide="ignore"):
            z = -self.eigenvalues.real / mag
        return np.where(mag > 0, z, 1.0)

    @property
    def natural_frequencies(self) -> np.ndarray:
        """ωn = |λ| in rad/s."""
        return np.abs(self.eigenvalues)

    @property
    def classification(self) -> str:
        return classify(self.eigenvalues, self.tol)

    def to_json(self) -> dict:
        return {
            "state": self.state,
            "eigenvalues": [[float(v.real), float(v.imag)] for v in self.eigenvalues],
            "damping": [float(z) for z in self.damping],
            "natural_frequency_rad_s": [float(w) for w in self.natural_frequencies],
            "classification": self.classification,
            "residual": self.residual,
            "scaled_residual": self.scaled_residual,
        }


def classify(eigenvalues: np.ndarray, tol: float = 1e-9) -> str:
    """``stable``, ``unstable`` or ``neutral`` from the largest real part."""
    if len(eigenvalues) == 0:
        return "neutral"
    m = float(np.max(np.real(eigenvalues)))
    if m < -tol:
        return "stable"
    if m > tol:
        return "unstable"
    return "neutral"


def scaled_residual(num: NumericSystem, x: np.ndarray, u: np.ndarray, p: np.ndarray,
                    free: Sequence[int] | None = None) -> float:
    """ρ(x) of the module docstring over the states ``free`` (default all)."""
    if not len(x):
        return 0.0
    rows = list(range(len(x))) if free is None else list(free)
    f = num.f(0.0, x, u, p)[rows]
    A = num.A(0.0, x, u, p)[np.ix_(rows, rows)]
    scale = 1.0 + np.abs(A) @ np.abs(np.asarray(x, float)[rows])
    with np.errstate(invalid="ignore"):
        rho = np.abs(f) / scale
    return float(np.max(rho)) if np.all(np.isfinite(rho)) else float("inf")


def solve_equilibrium(num: NumericSystem, x_guess: np.ndarray, u: np.ndarray, p: np.ndarray,
                      free: Sequence[int] | None = None, xtol: float = 1e-13,
                      newton_steps: int = 8) -> tuple[np.ndarray, float]:
    """The root of f(·, u) near ``x_guess`` over the states ``free`` (the others held): hybr with
    the exact Jacobian, then Newton polish; accepted on ρ ≤ :data:`RESIDUAL_TOL`.

    Returns ``(x, ρ)``; raises :class:`SimulationError` with ρ when no root is accepted.
    """
    x = np.asarray(x_guess, float).copy()
    free = list(range(len(x))) if free is None else list(free)

    def full(z):
        out = x.copy()
        out[free] = z
        return out

    def fun(z):
        return num.f(0.0, full(z), u, p)[free]

    def jac(z):
        return num.A(0.0, full(z), u, p)[np.ix_(free, free)]

    try:
        z = optimize.root(fun, x[free], jac=jac, method="hybr", options={"xtol": xtol}).x
    except (ValueError, FloatingPointError, OverflowError, np.linalg.LinAlgError):
        z = x[free]
    if not np.all(np.isfinite(z)):
        z = x[free]
    rho = scaled_residual(num, full(z), u, p, free)
    for _ in range(newton_steps):
        if rho <= RESIDUAL_TOL * 1e-3:
            break
        with np.errstate(all="ignore"):
            step = np.linalg.lstsq(jac(z), -fun(z), rcond=None)[0]
        trial = z + step
        r_trial = scaled_residual(num, full(trial), u, p, free)
        if not r_trial < rho:
            break
        z, rho = trial, r_trial
    if not rho <= RESIDUAL_TOL:
        raise SimulationError(
            f"no equilibrium near {np.array2string(np.asarray(x_guess, float), precision=4)}: "
            f"the best point has scaled residual {rho:.3g} > {RESIDUAL_TOL:g} "
            "(docs/analysis.md, Equilibria)")
    return full(z), rho


def find_equilibria(
    num: NumericSystem,
    u0: Mapping[str, float] | Sequence[float] | None = None,
    *,
    params: Mapping[str, float] | None = None,
    starts: Sequence[Mapping[str, float] | Sequence[float]] | None = None,
    n_random: int = 8,
    spread: float = 1.0,
    seed: int = 0,
    fixed: Sequence[str] = (),
    xtol: float = 1e-12,
    dedup: float = 1e-6,
    tol: float = 1e-9,
) -> list[Equilibrium]:
    """Roots of f(x, u0) from several starts, deduplicated, sorted by distance from the origin.

    Starts are the diagram's start values, the origin, ``starts`` and ``n_random`` random points
    (uniform within ±``spread`` of the start values, ``seed``-reproducible). States named in
    ``fixed`` keep their start value and are excluded from the solve (for states whose derivative
    is identically zero, such as frozen plastic variables, which would make the root singular);
    their eigenvalue is still reported.
    """
    if n_random < 0:
        raise ParameterError(f"n_random = {n_random!r} must be ≥ 0")
    u = num.u_vector(u0)
    p = num.p_vector(params)
    base = num.x_vector(None)
    n = len(base)
    fix_idx = [num.state_index(s) for s in fixed]
    free = [i for i in range(n) if i not in fix_idx]
    rng = np.random.default_rng(seed)
    cand = [base, np.where(np.isin(np.arange(n), fix_idx), base, 0.0)]
    cand += [num.x_vector(s) if not isinstance(s, np.ndarray) else s for s in (starts or [])]
    for _ in range(n_random):
        r = base + rng.uniform(-spread, spread, n)
        r[fix_idx] = base[fix_idx]
        cand.append(r)

    found: list[Equilibrium] = []
    for x_start in cand:
        try:
            x, rho = solve_equilibrium(num, x_start, u, p, free, xtol=xtol)
        except SimulationError:
            continue
        res = float(np.max(np.abs(num.f(0.0, x, u, p)))) if n else 0.0
        if any(np.max(np.abs(e.x - x)) < dedup * max(1.0, float(np.max(np.abs(x))))
               for e in found):
            continue
        eig = np.linalg.eigvals(num.A(0.0, x, u, p)) if n else np.zeros(0, complex)
        eig = eig[np.lexsort((eig.imag, eig.real))]
        found.append(Equilibrium(x, list(num.state_names), eig, res, tol, rho))
    found.sort(key=lambda e: float(np.linalg.norm(e.x)))
    return found
