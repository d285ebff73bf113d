"""The analyses of ``cpgblocks analyze KIND --model MODEL`` on any diagram.

Each kind works on the diagram's fused system (:class:`NumericSystem`), with its exact
Jacobians, and writes ``KIND.json`` and its PNG figures like the paper-model analyses:

* ``equilibria``: roots of f(x, u0) from several starts, their eigenvalues and class;
* ``hopf``: the value of a named parameter in a bracket where max Re λ of the equilibrium
  crosses 0, with max Re λ over the bracket;
* ``floquet``: the orbit forced by ``A·sin(2π f t)`` on a named input and its multipliers;
* ``bode``: the linearisation between a named input and output at an equilibrium (Bode,
  Nyquist, margins), checked against a sine dwell of the nonlinear diagram;
* ``limit-cycle``: the free-running periodic orbit by shooting, its period, multipliers (the
  trivial one named) and the amplitude of each output;
* ``tongue``: phase locking (PLV, eq. 11) of a named output to a sine on a named input over a
  grid of frequencies and amplitudes, as one batched simulation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from cpgblocks.analysis.continuation import crossings, follow
from cpgblocks.analysis.equilibria import find_equilibria
from cpgblocks.analysis.figures import complex_pairs, figure, save
from cpgblocks.analysis.floquet import forced_orbit
from cpgblocks.analysis.frequency_response import margins, plot_bode, plot_nyquist, sine_dwell
from cpgblocks.analysis.limit_cycle import limit_cycle_of
from cpgblocks.analysis.linearize import NumericSystem, linearize
from cpgblocks.analysis.lyapunov import first_lyapunov
from cpgblocks.analysis.tongue import PLV_LOCKED, plv
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import SimulationError, UsageError

MODEL_KINDS = ("equilibria", "hopf", "floquet", "bode", "tongue", "limit-cycle")


def _need(value, flag: str, kind: str):
    if value is None:
        raise UsageError(f"analyze {kind} --model needs {flag}")
    return value


def _check_name(name: str, names: Sequence[str], what: str, flag: str) -> str:
    if name not in names:
        raise UsageError(f"{flag} {name!r}: the model has no {what} of that name "
                         f"({what}s: {', '.join(names) or 'none'})")
    return name


def _operating_point(num: NumericSystem, u0: Mapping[str, float]):
    """The equilibrium nearest the start values, at inputs ``u0``."""
    eqs = find_equilibria(num, dict(u0), n_random=8, spread=1.0)
    if not eqs:
        raise SimulationError("no equilibrium found at inputs "
                              f"{dict(u0) or '0'}; set other operating inputs with --u0")
    start = num.x_vector(None)
    return min(eqs, key=lambda e: float(np.linalg.norm(e.x - start)))


def equilibria(num: NumericSystem, out: Path, u0: Mapping[str, float]) -> dict:
    eqs = find_equilibria(num, dict(u0), n_random=8, spread=1.0)
    fig = figure(5, 4)
    ax = fig.add_subplot(111)
    for k, e in enumerate(eqs):
        ax.plot(e.eigenvalues.real, e.eigenvalues.imag, "ox+sd^v"[k % 7], ms=8,
                label=f"equilibrium {k} ({e.classification})")
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("Re λ (1/s)")
    ax.set_ylabel("Im λ (rad/s)")
    ax.set_title("Equilibrium eigenvalues")
    if eqs:
        ax.legend(fontsize=7)
    return {"inputs": dict(u0), "states": num.state_names,
            "equilibria": [e.to_json() for e in eqs],
            "plots": [save(fig, out / "equilibria_eigenvalues.png")]}


def _branch_start(num: NumericSystem, u0: Mapping[str, float], param: str, value: float):
    """The equilibrium at ``param = value`` nearest the start values: the branch's first point."""
    eqs = find_equilibria(num, dict(u0), params={param: value}, n_random=8, spread=1.0)
    if not eqs:
        raise SimulationError(f"no equilibrium found at {param} = {value:g}, inputs "
                              f"{dict(u0) or '0'}; set other operating inputs with --u0")
    start = num.x_vector(None)
    return min(eqs, key=lambda e: float(np.linalg.norm(e.x - start))).x


def _hopf_point(num: NumericSystem, c: dict, u: np.ndarray, param: str) -> dict:
    omega = abs(c["crossing_eigenvalue"].imag)
    p = num.p_vector({param: c["value"]})
    try:
        crit = first_lyapunov(num, c["x"], u, p, omega)
    except np.linalg.LinAlgError:
        crit = {"l1": None, "criticality": "undetermined",
                "reason": "the Jacobian at the Hopf point is singular (a zero eigenvalue too)"}
    return {"value": c["value"], "tolerance": c["tolerance"], "direction": c["direction"],
            "crossing_frequency_rad_s": omega, "crossing_frequency_hz": omega / (2 * math.pi),
            "eigenvalues_at_threshold": complex_pairs(c["eigenvalues"]),
            "equilibrium": np.asarray(c["x"]).tolist(),
            "equilibrium_state": dict(zip(num.state_names, np.asarray(c["x"]).tolist(),
                                          strict=True)),
            "criticality": crit["criticality"], "first_lyapunov_coefficient": crit["l1"],
            "criticality_reason": crit["reason"]}


def hopf(num: NumericSystem, out: Path, u0: Mapping[str, float], param: str,
         bracket: tuple[float, float]) -> dict:
    """Continue the equilibrium over ``bracket`` (docs/analysis.md, Hopf points of any model)
    and locate where max Re λ crosses 0; the first Hopf crossing is ``value``."""
    _check_name(param, num.param_names, "parameter", "--param")
    u = num.u_vector(dict(u0))
    values = np.linspace(bracket[0], bracket[1], 41)
    branch = follow(num, param, values, _branch_start(num, u0, param, bracket[0]), u)
    sweep = [pt.max_real if pt is not None else float("nan") for pt in branch]
    result = {"inputs": dict(u0), "param": param, "bracket": list(bracket),
              "sweep": {"values": values.tolist(), "max_real": sweep}}
    lost = [float(v) for v, pt in zip(values, branch, strict=True) if pt is None]
    if lost:
        result["branch_lost_at"] = lost
    found = crossings(num, param, branch, u)
    result["crossings"] = [{"value": c["value"], "hopf": c["hopf"], "direction": c["direction"],
                            "crossing_eigenvalue": [c["crossing_eigenvalue"].real,
                                                    c["crossing_eigenvalue"].imag]}
                           for c in found]
    hopfs = [c for c in found if c["hopf"]]
    if hopfs:
        result.update(_hopf_point(num, hopfs[0], u, param))
    else:
        ends = [m for m in sweep if math.isfinite(m)]
        what = ("a real eigenvalue crosses 0 (a fold or branch point), no complex pair"
                if found else f"max Re λ has the same sign at both ends ({ends[0]:.3g}, "
                f"{ends[-1]:.3g})" if ends else "no equilibrium on the branch")
        result.update({"value": None, "note": f"no Hopf point of {param} in "
                       f"[{bracket[0]:g}, {bracket[1]:g}]: {what}"})
    result["plots"] = [_hopf_plot(values, sweep, param, result["value"], out)]
    return result


def _hopf_plot(values, sweep, param: str, value: float | None, out: Path) -> str:
    fig = figure(5, 3.5)
    ax = fig.add_subplot(111)
    ax.plot(values, sweep)
    ax.axhline(0, color="k", lw=0.8)
    if value is not None:
        ax.axvline(value, color="r", ls="--", label=f"{param} = {value:.6g}")
        ax.legend(fontsize=7)
    ax.set_xlabel(param)
    ax.set_ylabel("max Re λ (1/s)")
    return save(fig, out / "hopf_sweep.png")


def floquet(num: NumericSystem, out: Path, u0: Mapping[str, float], input_name: str,
            freq: float, amplitude: float) -> dict:
    _check_name(input_name, num.input_names, "input", "--input")
    orb = forced_orbit(num, input_name, amplitude, freq, u0=dict(u0),
                       x_guess=num.x_vector(None))
    fig = figure(4.5, 4.5)
    ax = fig.add_subplot(111)
    th = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(th), np.sin(th), "k", lw=0.8)
    m = orb.multipliers
    ax.plot(m.real, m.imag, "o", mfc="none", ms=8)
    ax.set_aspect("equal")
    ax.set_xlabel("Re μ")
    ax.set_ylabel("Im μ")
    ax.set_title(f"Floquet multipliers, {input_name} = {amplitude:g}·sin(2π·{freq:g} t)")
    return {"input": input_name, "input_frequency_hz": freq, "amplitude": amplitude,
            "inputs": dict(u0), **orb.to_json(), "multipliers": complex_pairs(m),
            "plots": [save(fig, out / "floquet_multipliers.png")]}


def _dwell_plan(eigs: np.ndarray, freqs: Sequence[float] | None):
    """Sine-dwell frequencies, step, settle and fit times from the linearisation's poles; the
    times are whole numbers of steps, so the run ends where the fit expects it to."""
    mags = np.abs(eigs[np.abs(eigs) > 1e-9]) / (2 * np.pi)
    lo = float(mags.min()) if len(mags) else 0.1
    hi = float(mags.max()) if len(mags) else 1.0
    f = np.asarray(freqs if freqs else np.geomspace(lo / 5, hi * 5, 9), float)
    slowest = float(np.min(-eigs.real[eigs.real < 0])) if np.any(eigs.real < 0) else 0.1
    dt = min(0.01, 1.0 / (50.0 * max(float(f.max()), hi)))
    settle = math.ceil(min(200.0, 8.0 / slowest) / dt) * dt
    fit = math.ceil(max(4.0 / float(f.min()), 2.0) / dt) * dt
    return f, dt, settle, fit


def bode(num: NumericSystem, out: Path, u0: Mapping[str, float], input_name: str,
         output_name: str, freqs: Sequence[float] | None, amplitude: float | None) -> dict:
    """The linearisation at the operating point, checked by a sine dwell where it is stable
    (around an unstable or neutral point the nonlinear run has no steady sine to fit)."""
    ext = [s.name for s in num.system.inputs]
    _check_name(input_name, ext, "input", "--input")
    eq = _operating_point(num, u0)
    G = linearize(num, eq.x, dict(u0), inputs=[input_name], outputs=[output_name])
    eigs = np.linalg.eigvals(np.asarray(G.A)) if np.asarray(G.A).size else np.array([])
    f, dt, settle, fit = _dwell_plan(eigs, freqs)
    amp = amplitude if amplitude is not None else 1e-3 * max(1.0, abs(u0.get(input_name, 0.0)))
    result = {"input": input_name, "output": output_name, "inputs": dict(u0),
              "operating_point": eq.state, "operating_point_class": eq.classification,
              "A": np.asarray(G.A).tolist(), "B": np.asarray(G.B).tolist(),
              "C": np.asarray(G.C).tolist(), "D": np.asarray(G.D).tolist(),
              "poles": complex_pairs(eigs), "margins_unity_feedback": margins(G)}
    dwell = None
    if eq.classification == "stable":
        dwell = sine_dwell(num, input_name, output_name, f, amp, eq.x, dict(u0), dt=dt,
                           fit_time=fit, settle_time=settle)
        result["sine_dwell"] = dwell.to_json()
    else:
        result["sine_dwell"] = None
        result["sine_dwell_note"] = (
            f"the operating point is {eq.classification} (max Re λ = "
            f"{float(np.max(eigs.real)):.4g} 1/s): the nonlinear model has no steady response "
            "to fit there, so this is the linear model alone, without a sine dwell")
    result["plots"] = _bode_plots(G, f, dwell, input_name, output_name, out)
    return result


def _bode_plots(G, f, dwell, input_name: str, output_name: str, out: Path) -> list[str]:
    fgrid = np.geomspace(float(f.min()) / 3, float(f.max()) * 3, 300)
    fig = figure(5.5, 4.5)
    a1 = fig.add_subplot(211)
    a2 = fig.add_subplot(212, sharex=a1)
    plot_bode(a1, a2, G, fgrid, dwell)
    a1.set_xscale("log")
    a1.set_title(f"{input_name} → {output_name}"
                 + ("" if dwell is not None else " (unstable point: linear model only)"))
    a1.set_ylabel("gain (dB)")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    a1.legend(fontsize=7)
    plots = [save(fig, out / "bode.png")]
    fig = figure(4.5, 4.5)
    ax = fig.add_subplot(111)
    plot_nyquist(ax, G, f"Nyquist: {input_name} → {output_name}")
    ax.set_ylabel("Im")
    plots.append(save(fig, out / "bode_nyquist.png"))
    return plots


def tongue(num: NumericSystem, out: Path, u0: Mapping[str, float], input_name: str,
           output_name: str, freqs: Sequence[float], amplitudes: Sequence[float],
           t_end: float, dt: float, window: float) -> dict:
    ext = [s.name for s in num.system.inputs]
    _check_name(input_name, ext, "input", "--input")
    if not window < t_end:
        raise UsageError(f"--window {window} s must be shorter than --t-end {t_end} s")
    f = np.asarray(freqs, float)
    a = np.asarray(amplitudes, float)
    ff, aa = (m.ravel() for m in np.meshgrid(f, a, indexing="ij"))
    base = float(u0.get(input_name, 0.0))

    def drive(t):
        return base + aa * np.sin(2 * np.pi * np.multiply.outer(np.asarray(t, float), ff))

    inputs = num.port_inputs({**u0, input_name: drive})
    res = num.compiled.simulate(t_end, dt, inputs=inputs, batch=len(ff), record=[output_name])
    y = np.asarray(res[output_name])
    sel = res.time >= t_end - window - 1e-9
    u = drive(res.time[sel]) - base
    values = plv(u, y[sel], axis=0).reshape(len(f), len(a))
    fig = figure(6, 3.5)
    ax = fig.add_subplot(111)
    yy = np.arange(len(a))
    im = ax.pcolormesh(f, yy, values.T, vmin=0, vmax=1, shading="nearest", cmap="viridis")
    ax.set_yticks(yy, [f"{v:g}" for v in a])
    ax.set_xlabel(f"{input_name} frequency (Hz)")
    ax.set_ylabel("amplitude")
    ax.set_title(f"PLV of {output_name} to {input_name}, last {window:g} s", fontsize=9)
    fig.colorbar(im, ax=ax, label="PLV")
    return {"input": input_name, "output": output_name, "inputs": dict(u0),
            "freqs_hz": f.tolist(), "amplitudes": a.tolist(), "plv": values.tolist(),
            "threshold": PLV_LOCKED, "locked": (values >= PLV_LOCKED).tolist(),
            "locked_fraction": float(np.mean(values >= PLV_LOCKED)),
            "t_end": t_end, "dt": dt, "window": window,
            "plots": [save(fig, out / "tongue_map.png")]}


def limit_cycle(num: NumericSystem, out: Path, u0: Mapping[str, float],
                settle_time: float) -> dict:
    lc = limit_cycle_of(num, u0, settle_time=settle_time)
    orb = lc.pop("orbit")
    t, y = lc.pop("time"), lc.pop("y")
    fig = figure(5.5, 3.5)
    ax = fig.add_subplot(111)
    for name, v in zip(num.output_names, y, strict=True):
        ax.plot(t, v, label=name)
    ax.set_xlabel("t (s), one period")
    ax.set_title(f"Limit cycle, T = {orb.period:.6g} s", fontsize=9)
    ax.legend(fontsize=7)
    return {"inputs": dict(u0), **orb.to_json(), **lc,
            "multipliers": complex_pairs(orb.multipliers),
            "plots": [save(fig, out / "limit_cycle.png")]}


def natural_frequency(num: NumericSystem, u0: Mapping[str, float]) -> float:
    """The frequency (Hz) of the least-damped oscillatory mode at the operating point."""
    eq = _operating_point(num, u0)
    lam = eq.eigenvalues[np.abs(eq.eigenvalues.imag) > 1e-9]
    if not len(lam):
        raise UsageError("the model has no oscillatory mode at its equilibrium to centre a "
                         "tongue on; give --freqs F0,F1,...")
    best = lam[np.argmax(lam.real)]
    return abs(float(best.imag)) / (2 * math.pi)


def analyze_model(kind: str, diagram: Diagram, out: Path, *, u0: Mapping[str, float] = (),
                  input_name: str | None = None, output_name: str | None = None,
                  param: str | None = None, bracket: tuple[float, float] | None = None,
                  freq: float | None = None, amplitude: float | None = None,
                  freqs: Sequence[float] | None = None,
                  amplitudes: Sequence[float] | None = None, t_end: float = 60.0,
                  dt: float = 0.01, window: float = 20.0) -> dict:
    """Run analysis ``kind`` (one of :data:`MODEL_KINDS`) on ``diagram``; the JSON content."""
    if kind not in MODEL_KINDS:
        raise UsageError(f"analyze {kind} does not take --model; the kinds that do: "
                         f"{', '.join(MODEL_KINDS)}")
    u0 = dict(u0)
    num = NumericSystem(diagram, [output_name] if output_name else None)
    for name in u0:
        _check_name(name, [s.name for s in num.system.inputs], "input", "--u0")
    if output_name is not None:
        known = list(num.system.aliases) + [s.name for s in num.system.signals]
        _check_name(output_name, known, "output", "--output")
    if kind == "equilibria":
        return equilibria(num, out, u0)
    if kind == "hopf":
        return hopf(num, out, u0, _need(param, "--param NAME", kind),
                    _need(bracket, "--range LO,HI", kind))
    if kind == "floquet":
        return floquet(num, out, u0, _need(input_name, "--input NAME", kind),
                       _need(freq, "--freq HZ", kind), amplitude if amplitude else 1.0)
    if kind == "bode":
        return bode(num, out, u0, _need(input_name, "--input NAME", kind),
                    _need(output_name, "--output NAME", kind), freqs, amplitude)
    if kind == "limit-cycle":
        return limit_cycle(num, out, u0, t_end)
    input_name = _need(input_name, "--input NAME", kind)
    output_name = _need(output_name, "--output NAME", kind)
    if not freqs:
        f0 = natural_frequency(num, u0)
        freqs = list(np.linspace(0.6 * f0, 1.4 * f0, 9))
    return tongue(num, out, u0, input_name, output_name, freqs,
                  amplitudes or [0.1, 0.3, 1.0], t_end, dt, window)
