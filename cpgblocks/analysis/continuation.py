"""An equilibrium followed along one parameter, and the points where its stability changes.

Natural-parameter continuation: each point is solved from the one before, predicted along the
secant through the last two, so the branch is the one that starts at the first value (a fresh
guess at every value may jump between branches or miss a root near a kink). A change of sign of
max Re λ between two points is located by Brent's method, each evaluation solving from the
state interpolated between the two bracketing points, to |v − v*| ≤ XTOL·max(1, |v*|).

A crossing is a Hopf point when the eigenvalue that crosses is one of a complex pair
(|Im λ| > 1e-6·max(1, |λ|)); otherwise a real eigenvalue passes through 0 (a fold or a branch
point), reported as such.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from cpgblocks.analysis.equilibria import solve_equilibrium
from cpgblocks.analysis.linearize import NumericSystem
from cpgblocks.core.errors import SimulationError

#: Relative tolerance on the parameter value of a located crossing.
XTOL = 1e-12


@dataclass
class BranchPoint:
    """One equilibrium on the branch: parameter value, state, spectrum."""

    value: float
    x: np.ndarray
    eigenvalues: np.ndarray

    @property
    def max_real(self) -> float:
        return float(np.max(self.eigenvalues.real)) if len(self.eigenvalues) else float("nan")


def _point(num: NumericSystem, param: str, value: float, guess: np.ndarray, u: np.ndarray,
           params: Mapping[str, float]) -> BranchPoint:
    p = num.p_vector({**params, param: float(value)})
    x, _ = solve_equilibrium(num, guess, u, p)
    return BranchPoint(float(value), x, np.linalg.eigvals(num.A(0.0, x, u, p)))


def follow(num: NumericSystem, param: str, values: Sequence[float], x_start: np.ndarray,
           u: np.ndarray, params: Mapping[str, float] | None = None
           ) -> list[BranchPoint | None]:
    """The equilibrium at each of ``values`` (in order), continued from ``x_start``.

    A value where no root is accepted gives ``None`` and the next one is solved from the last
    point found (the branch may have folded back).
    """
    params = dict(params or {})
    out: list[BranchPoint | None] = []
    found: list[BranchPoint] = []
    for v in values:
        guesses = [found[-1].x if found else np.asarray(x_start, float)]
        if len(found) >= 2:
            a, b = found[-2], found[-1]
            slope = (b.x - a.x) / (b.value - a.value) if b.value != a.value else 0.0
            guesses.insert(0, b.x + slope * (float(v) - b.value))
        point = None
        for guess in guesses:
            try:
                point = _point(num, param, v, guess, u, params)
                break
            except SimulationError:
                continue
        out.append(point)
        if point is not None:
            found.append(point)
    return out


def is_hopf(eigenvalue: complex) -> bool:
    return abs(eigenvalue.imag) > 1e-6 * max(1.0, abs(eigenvalue))


def crossings(num: NumericSystem, param: str, branch: Sequence[BranchPoint | None],
              u: np.ndarray, params: Mapping[str, float] | None = None) -> list[dict]:
    """Every change of sign of max Re λ between neighbouring points of ``branch`` (points not
    found skipped), located."""
    params = dict(params or {})
    out = []
    found = [pt for pt in branch if pt is not None]
    for a, b in zip(found[:-1], found[1:], strict=True):
        # (a, b]: a point exactly on the boundary is counted once, as the end of its interval
        if not (a.max_real < 0 <= b.max_real or a.max_real > 0 >= b.max_real):
            continue

        def g(v, a=a, b=b):
            w = (v - a.value) / (b.value - a.value)
            return _point(num, param, v, (1 - w) * a.x + w * b.x, u, params).max_real

        star = optimize.brentq(g, a.value, b.value, xtol=XTOL * max(1.0, abs(a.value)),
                               rtol=4 * np.finfo(float).eps)
        w = (star - a.value) / (b.value - a.value)
        pt = _point(num, param, star, (1 - w) * a.x + w * b.x, u, params)
        lam = pt.eigenvalues[np.argmax(pt.eigenvalues.real)]
        out.append({"value": float(star), "x": pt.x, "eigenvalues": pt.eigenvalues,
                    "crossing_eigenvalue": complex(lam), "hopf": is_hopf(complex(lam)),
                    "direction": "loses stability" if a.max_real < 0 else "gains stability",
                    "tolerance": XTOL * max(1.0, abs(star))})
    return out
