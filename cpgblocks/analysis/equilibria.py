"""Equilibria of a diagram: scipy root finding from several starts, with their eigenvalues.

Each equilibrium carries its eigenvalues, damping ratios ζ = −Re λ/|λ|, natural frequencies
ωn = |λ| (rad/s) and a classification: ``stable`` (every Re λ < −tol), ``unstable`` (some
Re λ > tol) or ``neutral`` (the largest Re λ within ±tol, e.g. a conserved plastic state).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from cpgblocks.analysis.linearize import NumericSystem
from cpgblocks.core.errors import ParameterError


@dataclass
class Equilibrium:
    """One equilibrium ``x`` of dx/dt = f(x, u0) with the spectrum of A there."""

    x: np.ndarray
    state_names: list[str]
    eigenvalues: np.ndarray
    residual: float
    tol: float = 1e-9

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

    def full(z, ref):
        x = ref.copy()
        x[free] = z
        return x

    found: list[Equilibrium] = []
    for x_start in cand:
        ref = x_start.copy()

        def fun(z, ref=ref):
            return num.f(0.0, full(z, ref), u, p)[free]

        def jac(z, ref=ref):
            return num.A(0.0, full(z, ref), u, p)[np.ix_(free, free)]

        try:
            sol = optimize.root(fun, x_start[free], jac=jac, method="hybr",
                                options={"xtol": xtol})
        except (ValueError, FloatingPointError, OverflowError):
            continue
        if not np.all(np.isfinite(sol.x)):
            continue
        x = full(sol.x, ref)
        res = float(np.max(np.abs(num.f(0.0, x, u, p)))) if n else 0.0
        if res > 1e-8:
            continue
        if any(np.max(np.abs(e.x - x)) < dedup * max(1.0, float(np.max(np.abs(x))))
               for e in found):
            continue
        eig = np.linalg.eigvals(num.A(0.0, x, u, p)) if n else np.zeros(0, complex)
        eig = eig[np.lexsort((eig.imag, eig.real))]
        found.append(Equilibrium(x, list(num.state_names), eig, res, tol))
    found.sort(key=lambda e: float(np.linalg.norm(e.x)))
    return found
