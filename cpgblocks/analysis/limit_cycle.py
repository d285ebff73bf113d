"""``analyze limit-cycle``: the free-running periodic orbit of any model, by shooting.

From the model's start values (nudged along the most unstable eigenvector if they are an
equilibrium) the autonomous system, inputs held at ``u0``, is integrated (DOP853, rtol 1e-9) in
windows of ``settle_time`` until the period estimated from the mean crossings of the state that
moves most repeats to 1e-3, then :func:`floquet.shoot_autonomous` solves for the orbit and the
period (residual 1e-10) and the monodromy matrix gives the multipliers. One multiplier of an
autonomous cycle is 1 (the direction along the flow): it is named as the trivial one; the
cycle is stable when every other has modulus < 1.

A run that settles (the state's spread over the last window below 1e-8 of its scale) is an
equilibrium, not a cycle; a run whose state passes 1e12 times its scale (the larger of 1 and the
start values) diverges. Both are errors naming what happened.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.integrate import solve_ivp

from cpgblocks.analysis.equilibria import scaled_residual
from cpgblocks.analysis.floquet import diagram_rhs, shoot_autonomous
from cpgblocks.analysis.linearize import NumericSystem
from cpgblocks.core.errors import SimulationError

#: A state beyond this multiple of its scale counts as diverged (finite doubles end at 1e308;
#: a model's states stay within a few orders of their scale).
DIVERGED = 1e12


def _start(num: NumericSystem, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    x = num.x_vector(None)
    if scaled_residual(num, x, u, p) > 1e-9:
        return x
    lam, vec = np.linalg.eig(num.A(0.0, x, u, p))
    v = np.real(vec[:, int(np.argmax(lam.real))])
    return x + 1e-3 * max(1.0, float(np.max(np.abs(x)))) * v / np.max(np.abs(v))


def _window(f, x, t0: float, span: float, scale: float):
    def blow(t, z):
        return DIVERGED * scale - float(np.max(np.abs(z)))
    blow.terminal = True
    sol = solve_ivp(f, (t0, t0 + span), x, method="DOP853", rtol=1e-9, atol=1e-11,
                    t_eval=np.linspace(t0, t0 + span, 4001), events=blow)
    if sol.status == 1 or not np.all(np.isfinite(sol.y)):
        t = float(sol.t_events[0][0]) if sol.status == 1 else float(sol.t[-1])
        raise SimulationError(f"the model diverges from its start values: the state passes "
                              f"{DIVERGED:g} times its scale at t = {t:.4g} s; no limit cycle")
    if not sol.success:
        raise SimulationError(f"integration failed at t = {sol.t[-1]:.4g} s: {sol.message}")
    return sol


def _period(t, y) -> float | None:
    k = int(np.argmax(np.ptp(y, axis=1)))
    s = y[k] - y[k].mean()
    idx = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    if len(idx) < 3:
        return None
    tc = t[idx] - s[idx] * (t[idx + 1] - t[idx]) / (s[idx + 1] - s[idx])
    d = np.diff(tc)
    return float(np.median(d))


def settle(num: NumericSystem, f, u, p, settle_time: float, windows: int = 10):
    """``(x, T_guess)`` on the attractor reached from the start values, or an error."""
    x = _start(num, u, p)
    scale = max(1.0, float(np.max(np.abs(x))))
    t0, last = 0.0, None
    for _ in range(windows):
        sol = _window(f, x, t0, settle_time, scale)
        x, t0 = sol.y[:, -1], float(sol.t[-1])
        spread = float(np.max(np.ptp(sol.y[:, len(sol.t) // 2:], axis=1)))
        if spread <= 1e-8 * max(scale, float(np.max(np.abs(x)))):
            raise SimulationError(
                f"the model settles to an equilibrium ({_state(num, x)}) after {t0:g} s: no "
                "limit cycle at these parameters (analyze hopf finds where one is born)")
        T = _period(sol.t[len(sol.t) // 2:], sol.y[:, len(sol.t) // 2:])
        if T is not None and last is not None and abs(T - last) <= 1e-3 * T:
            return x, T
        if T is None:
            settle_time *= 2  # fewer than 3 crossings in half a window: slower than it
        last = T
    raise SimulationError(f"no periodic orbit after {t0:g} s of integration (the period "
                          "estimate did not repeat); the motion may be quasi-periodic or "
                          "chaotic, or slower than the window (raise --t-end)")


def _state(num: NumericSystem, x) -> str:
    return ", ".join(f"{n} = {v:.4g}" for n, v in zip(num.state_names, x, strict=True))


def limit_cycle_of(num: NumericSystem, u0: Mapping[str, float] | None = None,
                   params: Mapping[str, float] | None = None, settle_time: float = 60.0) -> dict:
    """The limit cycle reached from the model's start values: period, multipliers, amplitudes."""
    u = num.u_vector(dict(u0 or {}))
    p = num.p_vector(params)
    f, A = diagram_rhs(num, params, dict(u0 or {}))
    x, T_guess = settle(num, f, u, p, settle_time)
    orb = shoot_autonomous(f, A, x, T_guess)
    orb.state_names = list(num.state_names)
    mu = orb.multipliers
    trivial = int(np.argmin(np.abs(mu - 1.0)))
    sol = solve_ivp(f, (0.0, orb.period), orb.x0, method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=np.linspace(0.0, orb.period, 2001))
    y = np.array([num.g(t, sol.y[:, k], u, p) for k, t in enumerate(sol.t)]).T
    amplitudes = {n: {"amplitude": float(np.ptp(v) / 2), "min": float(v.min()),
                      "max": float(v.max()), "mean": float(v.mean())}
                  for n, v in zip(num.output_names, y, strict=True)}
    return {"orbit": orb, "period_s": orb.period, "frequency_hz": 1.0 / orb.period,
            "trivial_multiplier": [float(mu[trivial].real), float(mu[trivial].imag)],
            "trivial_index": trivial,
            "nontrivial_multipliers": [[float(m.real), float(m.imag)]
                                       for k, m in enumerate(mu) if k != trivial],
            "outputs": amplitudes, "time": sol.t, "y": y}
