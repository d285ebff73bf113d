"""Frequency responses: linear Bode/Nyquist/margins (python-control) and the empirical sine dwell.

The sine dwell drives the nonlinear diagram (the project's fixed-step scheduler, one batched run,
one batch member per frequency) with ``u_op + a sin(ωt)`` and fits ``c0 + c1 sin ωt + c2 cos ωt``
to the output over whole periods at the end of the run. Each member starts on the linear
steady-state response, x(0) = x_op + a·Im[(jωI − A)⁻¹ b], so only the (small) nonlinear part of
the transient remains and a short run suffices even for the lightly damped CPG.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import control
import numpy as np

from cpgblocks.analysis.linearize import NumericSystem
from cpgblocks.core.errors import ParameterError


def response_at(ss: control.StateSpace, freqs_hz: Sequence[float],
                inp: int = 0, out: int = 0) -> np.ndarray:
    """Complex response C (jωI − A)⁻¹ B + D of one channel at ``freqs_hz``."""
    w = 2 * np.pi * np.asarray(freqs_hz, float)
    fr = ss(1j * w)
    fr = np.asarray(fr)
    if fr.ndim == 3:
        return fr[out, inp, :]
    return fr.reshape(-1)


def to_db_deg(H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gain in dB and phase in degrees (unwrapped)."""
    return 20 * np.log10(np.abs(H)), np.degrees(np.unwrap(np.angle(H)))


def plot_bode(a1, a2, ss: control.StateSpace, freqs_hz: np.ndarray, dwell=None) -> None:
    """The gain (dB) of ``ss`` over ``freqs_hz`` on axes ``a1``, its phase (deg) on ``a2``, and
    the points of a :class:`SineDwell` ``dwell`` where given."""
    g, ph = to_db_deg(response_at(ss, freqs_hz))
    a1.plot(freqs_hz, g, label="linear")
    a2.plot(freqs_hz, ph)
    if dwell is not None:
        eg, _ = to_db_deg(dwell.empirical)
        _, lph = to_db_deg(dwell.linear)
        a1.plot(dwell.freqs_hz, eg, "o", mfc="none", label="sine dwell (nonlinear)")
        a2.plot(dwell.freqs_hz, lph + dwell.phase_error_deg, "o", mfc="none")


def plot_nyquist(ax, ss: control.StateSpace, title: str) -> None:
    """The Nyquist curve of ``ss`` (ω from 1e-3 to 1e3 rad/s, mirrored dashed) and −1."""
    H = response_at(ss, np.geomspace(1e-3, 1e3, 2000) / (2 * np.pi))
    ax.plot(H.real, H.imag, "b")
    ax.plot(H.real, -H.imag, "b--", lw=0.7)
    ax.plot([-1], [0], "r+", ms=10)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("Re")


@dataclass
class SineDwell:
    """Empirical and linear responses at each test frequency."""

    freqs_hz: np.ndarray
    empirical: np.ndarray
    linear: np.ndarray
    amplitude: float

    @property
    def gain_error_db(self) -> np.ndarray:
        return 20 * np.log10(np.abs(self.empirical) / np.abs(self.linear))

    @property
    def phase_error_deg(self) -> np.ndarray:
        d = np.angle(self.empirical / self.linear)
        return np.degrees(d)

    def to_json(self) -> dict:
        lg, lp = to_db_deg(self.linear)
        eg, ep = to_db_deg(self.empirical)
        return {
            "amplitude": self.amplitude,
            "freqs_hz": self.freqs_hz.tolist(),
            "linear_gain_db": lg.tolist(), "linear_phase_deg": lp.tolist(),
            "empirical_gain_db": eg.tolist(),
            "empirical_phase_deg": (lp + self.phase_error_deg).tolist(),
            "gain_error_db": self.gain_error_db.tolist(),
            "phase_error_deg": self.phase_error_deg.tolist(),
            "max_abs_gain_error_db": float(np.max(np.abs(self.gain_error_db))),
            "max_abs_phase_error_deg": float(np.max(np.abs(self.phase_error_deg))),
        }


def sine_dwell(
    num: NumericSystem,
    input_name: str,
    output_name: str,
    freqs_hz: Sequence[float],
    amplitude: float,
    x_op: Mapping[str, float] | Sequence[float] | None = None,
    u_op: Mapping[str, float] | None = None,
    params: Mapping[str, float] | None = None,
    dt: float = 0.005,
    fit_time: float = 10.0,
    settle_time: float = 10.0,
    method: str = "rk4",
) -> SineDwell:
    """Empirical frequency response of the nonlinear diagram by a batched sine dwell.

    ``x_op``/``u_op`` must be an equilibrium; the linear model is the exact linearisation there.
    Every external input other than ``input_name`` is held at its ``u_op`` value.
    """
    freqs = np.asarray(freqs_hz, float)
    if freqs.ndim != 1 or len(freqs) == 0 or np.any(freqs <= 0):
        raise ParameterError(f"freqs_hz = {freqs_hz!r} must be a non-empty list of positive Hz")
    if not (math.isfinite(amplitude) and amplitude > 0):
        raise ParameterError(f"amplitude = {amplitude!r} must be > 0")
    x = num.x_vector(x_op)
    u = num.u_vector(u_op)
    p = num.p_vector(params)
    i_in = num.input_index(input_name)
    ext = [s.name for s in num.system.inputs]
    if input_name not in ext:
        raise ParameterError(f"sine-dwell input {input_name!r} must be an external input "
                             f"({', '.join(ext)})")
    M = num.matrices(0.0, x, u, p)
    j_out = num.output_index(output_name)
    b = M["B"][:, i_in]
    w = 2 * np.pi * freqs
    n = len(x)
    lin = np.array([(M["C"][j_out] @ np.linalg.solve(1j * wk * np.eye(n) - M["A"], b))
                    + M["D"][j_out, i_in] for wk in w])
    starts = np.array([x + amplitude * np.linalg.solve(1j * wk * np.eye(n) - M["A"], b).imag
                       for wk in w])  # (B, n)
    t_end = math.ceil((settle_time + fit_time) / dt - 1e-9) * dt  # a whole number of steps
    base = float(u[i_in])

    def drive(t):
        t = np.asarray(t, float)
        return base + amplitude * np.sin(np.multiply.outer(t, w))

    values = {name: float(u[num.input_index(name)]) for name in ext if name != input_name}
    inputs = num.port_inputs({**values, input_name: drive})
    x0 = {name: starts[:, k] for k, name in enumerate(num.state_names)}
    pnames = {name: float(p[k]) for k, name in enumerate(num.param_names)}
    res = num.compiled.simulate(t_end, dt, inputs=inputs, params=pnames, x0=x0, method=method,
                                batch=len(freqs), record=[output_name])
    y = np.asarray(res[output_name])  # (T, B)
    t = res.time
    emp = np.empty(len(freqs), complex)
    for k, (fk, wk) in enumerate(zip(freqs, w, strict=True)):
        periods = max(1, int(math.floor(fit_time * fk + 1e-9)))
        t0 = t_end - periods / fk
        sel = t >= t0 - 1e-9
        X = np.column_stack([np.ones(sel.sum()), np.sin(wk * t[sel]), np.cos(wk * t[sel])])
        c = np.linalg.lstsq(X, y[sel, k], rcond=None)[0]
        emp[k] = (c[1] + 1j * c[2]) / amplitude
    return SineDwell(freqs, emp, lin, float(amplitude))


def margins(L: control.StateSpace | control.TransferFunction) -> dict:
    """Gain margin (abs and dB), phase margin (deg) and crossover frequencies of loop ``L``.

    Convention: negative feedback around ``L`` (closed loop 1/(1 + L)).
    """
    gm, pm, wcg, wcp = control.margin(L)

    def fin(v):
        v = float(v)
        return v if math.isfinite(v) else None

    return {
        "gain_margin": fin(gm),
        "gain_margin_db": fin(20 * np.log10(gm)) if gm and math.isfinite(gm) and gm > 0 else None,
        "phase_margin_deg": fin(pm),
        "phase_crossover_rad_s": fin(wcg),
        "gain_crossover_rad_s": fin(wcp),
        "dc_gain": float(np.real(np.asarray(control.dcgain(L)).reshape(-1)[0])),
    }
