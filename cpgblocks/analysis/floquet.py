"""Periodic orbits by shooting, and their Floquet multipliers from the monodromy matrix.

The monodromy matrix Φ(T) comes from the variational equations dΦ/dt = A(t, x(t)) Φ,
Φ(0) = I, integrated alongside the state (scipy ``solve_ivp``, DOP853, tight tolerances), with
A the exact Jacobian of the diagram. Forced orbits (period = input period) solve
φ(T; x0) = x0 by Newton with the Jacobian Φ − I; autonomous limit cycles add the period as an
unknown and the phase condition f(x_ref)·(x0 − x_ref) = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from cpgblocks.analysis.linearize import NumericSystem
from cpgblocks.core.errors import ParameterError, SimulationError

Vector = np.ndarray
RHS = Callable[[float, Vector], Vector]


def monodromy(f: RHS, A: Callable[[float, Vector], np.ndarray], x0: Sequence[float], T: float,
              t0: float = 0.0, rtol: float = 1e-11, atol: float = 1e-12,
              method: str = "DOP853") -> tuple[Vector, np.ndarray]:
    """``(x(t0+T), Φ(t0+T, t0))`` with the variational equations integrated alongside."""
    x0 = np.asarray(x0, float)
    n = len(x0)
    if not (math.isfinite(T) and T > 0):
        raise ParameterError(f"period T = {T!r} must be a positive number of seconds")

    def rhs(t, z):
        x = z[:n]
        Phi = z[n:].reshape(n, n)
        return np.concatenate([f(t, x), (A(t, x) @ Phi).reshape(-1)])

    z0 = np.concatenate([x0, np.eye(n).reshape(-1)])
    sol = solve_ivp(rhs, (t0, t0 + T), z0, method=method, rtol=rtol, atol=atol)
    if not sol.success:
        raise SimulationError(f"variational integration failed over T = {T}: {sol.message}")
    z = sol.y[:, -1]
    return z[:n], z[n:].reshape(n, n)


def flow(f: RHS, x0: Sequence[float], t0: float, t1: float, rtol: float = 1e-9,
         atol: float = 1e-11, method: str = "DOP853", t_eval=None):
    """Integrate dx/dt = f(t, x) from t0 to t1 (scipy); returns the ``solve_ivp`` solution."""
    sol = solve_ivp(f, (t0, t1), np.asarray(x0, float), method=method, rtol=rtol, atol=atol,
                    t_eval=t_eval)
    if not sol.success:
        raise SimulationError(f"integration failed on [{t0}, {t1}]: {sol.message}")
    return sol


@dataclass
class PeriodicOrbit:
    """A periodic orbit: start point, period, monodromy matrix and multipliers."""

    x0: Vector
    period: float
    monodromy: np.ndarray
    autonomous: bool
    iterations: int
    residual: float
    state_names: list[str] = field(default_factory=list)
    input_frequency_hz: float | None = None

    @property
    def multipliers(self) -> np.ndarray:
        """Floquet multipliers, largest modulus first."""
        mu = np.linalg.eigvals(self.monodromy)
        return mu[np.argsort(-np.abs(mu), kind="stable")]

    @property
    def nontrivial_multipliers(self) -> np.ndarray:
        """Without the trivial multiplier 1 of an autonomous orbit (the one closest to 1)."""
        mu = self.multipliers
        if not self.autonomous:
            return mu
        return np.delete(mu, int(np.argmin(np.abs(mu - 1.0))))

    @property
    def exponents(self) -> np.ndarray:
        """Floquet exponents log(μ)/T (principal branch)."""
        return np.log(self.multipliers.astype(complex)) / self.period

    @property
    def stable(self) -> bool:
        return bool(np.all(np.abs(self.nontrivial_multipliers) < 1.0))

    def to_json(self) -> dict:
        return {
            "period_s": self.period,
            "input_frequency_hz": self.input_frequency_hz,
            "autonomous": self.autonomous,
            "x0": {n: float(v) for n, v in zip(self.state_names, self.x0, strict=False)}
            if self.state_names else self.x0.tolist(),
            "multipliers": [[float(m.real), float(m.imag)] for m in self.multipliers],
            "moduli": [float(abs(m)) for m in self.multipliers],
            "stable": self.stable,
            "newton_iterations": self.iterations,
            "residual": self.residual,
        }


def shoot_forced(f: RHS, A, T: float, x_guess: Sequence[float], t0: float = 0.0,
                 settle_periods: int = 0, tol: float = 1e-10, max_iter: int = 40,
                 rtol: float = 1e-11, atol: float = 1e-12) -> PeriodicOrbit:
    """The T-periodic orbit of a T-periodic forced system by Newton shooting."""
    x = np.asarray(x_guess, float)
    for _ in range(settle_periods):
        x = flow(f, x, t0, t0 + T).y[:, -1]
    res = math.inf
    for it in range(1, max_iter + 1):
        xT, Phi = monodromy(f, A, x, T, t0, rtol, atol)
        G = xT - x
        res = float(np.max(np.abs(G)))
        if res < tol:
            return PeriodicOrbit(x, T, Phi, False, it, res)
        dx = np.linalg.lstsq(Phi - np.eye(len(x)), -G, rcond=None)[0]
        x = x + _damp(dx, x)
    raise SimulationError(f"forced shooting did not converge in {max_iter} Newton steps "
                          f"(residual {res:.3g}); raise settle_periods or improve x_guess")


def _damp(dx, x, limit: float = 1.0):
    scale = max(1.0, float(np.max(np.abs(x))))
    big = float(np.max(np.abs(dx)))
    return dx if big <= limit * scale else dx * (limit * scale / big)


def shoot_autonomous(f: RHS, A, x_guess: Sequence[float], T_guess: float,
                     tol: float = 1e-10, max_iter: int = 40, rtol: float = 1e-11,
                     atol: float = 1e-12) -> PeriodicOrbit:
    """A limit cycle of an autonomous system: unknowns x0 and T, phase condition on f."""
    x = np.asarray(x_guess, float)
    T = float(T_guess)
    n = len(x)
    res = math.inf
    for it in range(1, max_iter + 1):
        xT, Phi = monodromy(f, A, x, T, 0.0, rtol, atol)
        G = xT - x
        res = float(np.max(np.abs(G)))
        if res < tol:
            return PeriodicOrbit(x, T, Phi, True, it, res)
        fx = f(0.0, x)
        J = np.zeros((n + 1, n + 1))
        J[:n, :n] = Phi - np.eye(n)
        J[:n, n] = f(T, xT)
        J[n, :n] = fx
        step = np.linalg.lstsq(J, -np.concatenate([G, [0.0]]), rcond=None)[0]
        step = _damp(step, np.concatenate([x, [T]]))
        x, T = x + step[:n], T + step[n]
        if T <= 0:
            raise SimulationError("autonomous shooting: the period went non-positive")
    raise SimulationError(f"autonomous shooting did not converge in {max_iter} Newton steps "
                          f"(residual {res:.3g}); improve x_guess/T_guess")


# -- diagram wrappers ----------------------------------------------------------------------------
def sine_input(num: NumericSystem, name: str, amplitude: float, frequency: float,
               u0: Mapping[str, float] | None = None, offset: float = 0.0,
               phase: float = 0.0) -> Callable[[float], Vector]:
    """u(t) with input ``name`` = offset + amplitude·sin(2π f t + phase), others from ``u0``."""
    base = num.u_vector(u0)
    i = num.input_index(name)
    w = 2 * math.pi * frequency

    def u(t: float) -> Vector:
        v = base.copy()
        v[i] = offset + amplitude * math.sin(w * t + phase)
        return v

    return u


def diagram_rhs(num: NumericSystem, params: Mapping[str, float] | None = None,
                u_of_t: Callable[[float], Vector] | Mapping[str, float] | None = None,
                free: Sequence[int] | None = None, x_fixed: Vector | None = None):
    """``(f, A)`` callables of (t, x) for a diagram; ``free`` restricts to a subset of states
    (the others held at ``x_fixed``), which freezes e.g. plastic states."""
    p = num.p_vector(params)
    if callable(u_of_t):
        uf = u_of_t
    else:
        u_const = num.u_vector(u_of_t)

        def uf(t):
            return u_const

    if free is None:
        return (lambda t, x: num.f(t, x, uf(t), p)), (lambda t, x: num.A(t, x, uf(t), p))
    free = list(free)
    base = np.asarray(x_fixed, float).copy()

    def full(x):
        z = base.copy()
        z[free] = x
        return z

    def f(t, x):
        return num.f(t, full(x), uf(t), p)[free]

    def A(t, x):
        return num.A(t, full(x), uf(t), p)[np.ix_(free, free)]

    return f, A


def forced_orbit(num: NumericSystem, input_name: str, amplitude: float, frequency: float, *,
                 params: Mapping[str, float] | None = None, u0=None, x_guess=None,
                 freeze: Sequence[str] = (), settle_periods: int = 10,
                 tol: float = 1e-10) -> PeriodicOrbit:
    """The forced periodic orbit of ``num`` driven by a sine on ``input_name``.

    States named in ``freeze`` are held at their ``x_guess``/start value (learning frozen) and
    left out of the orbit and its multipliers.
    """
    if frequency <= 0:
        raise ParameterError(f"input frequency {frequency!r} must be > 0 Hz")
    x = num.x_vector(x_guess)
    frozen = [num.state_index(s) for s in freeze]
    free = [i for i in range(len(x)) if i not in frozen]
    f, A = diagram_rhs(num, params, sine_input(num, input_name, amplitude, frequency, u0),
                       free if frozen else None, x)
    orb = shoot_forced(f, A, 1.0 / frequency, x[free], settle_periods=settle_periods, tol=tol)
    orb.state_names = [num.state_names[i] for i in free]
    orb.input_frequency_hz = float(frequency)
    return orb


def limit_cycle(num: NumericSystem, *, params: Mapping[str, float] | None = None, u0=None,
                x_guess=None, T_guess: float | None = None, settle_time: float = 60.0,
                tol: float = 1e-10) -> PeriodicOrbit:
    """An autonomous limit cycle: settle by integration, estimate T, then shoot."""
    f, A = diagram_rhs(num, params, u0)
    x = num.x_vector(x_guess)
    sol = flow(f, x, 0.0, settle_time, t_eval=np.linspace(settle_time * 0.5, settle_time, 4001))
    x = sol.y[:, -1]
    if T_guess is None:
        T_guess = estimate_period(sol.t, sol.y[0])
    orb = shoot_autonomous(f, A, x, T_guess, tol=tol)
    orb.state_names = list(num.state_names)
    return orb


def estimate_period(t: np.ndarray, s: np.ndarray) -> float:
    """Mean spacing of upward mean-crossings of ``s`` (linear interpolation)."""
    s = s - s.mean()
    idx = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    if len(idx) < 2:
        raise SimulationError("no oscillation to estimate a period from (fewer than 2 crossings)")
    tc = t[idx] - s[idx] * (t[idx + 1] - t[idx]) / (s[idx + 1] - s[idx])
    return float(np.mean(np.diff(tc)))
