"""Run one analysis kind, write ``KIND.json`` and PNG plots, and return the numbers.

:func:`run_analysis` is what the CLI (``cpgblocks analyze KIND --out DIR``) and the report call.
Plots use matplotlib's object API (``Figure`` + Agg canvas), so no pyplot state is touched.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from cpgblocks.analysis.entrainment import MODES, lock_map, locked_orbit, slowest_decay_cycles
from cpgblocks.analysis.equilibria import Equilibrium, find_equilibria
from cpgblocks.analysis.figures import complex_pairs, figure, save
from cpgblocks.analysis.floquet import diagram_rhs, flow, forced_orbit, limit_cycle
from cpgblocks.analysis.frequency_response import margins, plot_bode, plot_nyquist, sine_dwell
from cpgblocks.analysis.hopf import (
    hopf_numeric,
    hopf_sigma_f_analytic,
    max_real_eig,
    rs_rest_closed_form,
)
from cpgblocks.analysis.linearize import NumericSystem, linearize
from cpgblocks.analysis.loop import Loop, loop_analysis
from cpgblocks.analysis.models import (
    PAPER,
    PLASTIC_STATES,
    frozen_params,
    joint_cpg_diagram,
    rest_and_limits,
    rs_cell,
    servo_diagram,
)
from cpgblocks.analysis.plasticity import drift_grid, intrinsic_sigma_s, plastic_orbit
from cpgblocks.analysis.robustness import heat_maps, robustness
from cpgblocks.analysis.tongue import tongue_map
from cpgblocks.core.atomic import atomic_path, write_text
from cpgblocks.core.errors import check_choice

log = logging.getLogger(__name__)

KINDS = ("equilibria", "hopf", "floquet", "bode", "tongue", "loop", "plasticity",
         "entrainment", "robustness")


def clean_json(obj: Any):
    """JSON-safe copy: numpy → lists/floats, non-finite → None, private keys dropped."""
    if isinstance(obj, dict):
        return {str(k): clean_json(v) for k, v in obj.items() if not str(k).startswith("_")}
    if isinstance(obj, (list, tuple)):
        return [clean_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return clean_json(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    return obj


# -- kinds ---------------------------------------------------------------------------------------
def with_plots(result: dict, out: Path, figures: dict[str, Figure]) -> dict:
    """``result`` with ``plots``: the file names of ``figures``, each laid out and saved in
    ``out`` under its name (written whole or not at all)."""
    return {**result, "plots": [save(fig, out / name) for name, fig in figures.items()]}


def analyze_equilibria(out: Path) -> dict:
    rs = NumericSystem(rs_cell())
    eq_rs = find_equilibria(rs, n_random=8, spread=2.0)
    cf = rs_rest_closed_form(PAPER["tau_m"], PAPER["tau_s"], PAPER["sigma_f"], 10.0, PAPER["W"])
    cpg = NumericSystem(joint_cpg_diagram())
    eq_on = find_equilibria(cpg, {"F": 0.0, "pos_mes": 0.0}, fixed=PLASTIC_STATES, n_random=4,
                            spread=2.0)
    frozen = []
    for e in eq_on:
        free = [i for i, n in enumerate(cpg.state_names) if n not in PLASTIC_STATES]
        A = cpg.A(0.0, e.x, cpg.u_vector(None), cpg.p_vector(frozen_params()))
        lam = np.linalg.eigvals(A[np.ix_(free, free)])
        lam = lam[np.lexsort((lam.imag, lam.real))]
        frozen.append(Equilibrium(e.x[free], [cpg.state_names[i] for i in free], lam, e.residual))
    result = {
        "rs_cell": {"parameters": {**PAPER, "sigma_s": 10.0, "A_f": 1.0},
                    "closed_form": {"eigenvalues": complex_pairs(cf["eigenvalues"]),
                                    "damping_term": cf["damping_term"], "omega0": cf["omega0"],
                                    "zeta": cf["zeta"], "f0_hz": cf["f0_hz"]},
                    "equilibria": [e.to_json() for e in eq_rs]},
        "joint_cpg": {"inputs": {"F": 0.0, "pos_mes": 0.0},
                      "note": "learning on: the plastic states (σs, A_f, ε) do not move at F = 0, "
                              "so their eigenvalues are 0 (a continuum of rest states, neutral)",
                      "equilibria": [e.to_json() for e in eq_on],
                      "learning_frozen": [e.to_json() for e in frozen]},
    }
    fig = figure(5, 4)
    ax = fig.add_subplot(111)
    for e, mk, lab in ((eq_rs[0], "o", "RS cell"), (frozen[0], "x", "JointCPG (frozen)")):
        ax.plot(e.eigenvalues.real, e.eigenvalues.imag, mk, label=lab, ms=9)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("Re λ (1/s)")
    ax.set_ylabel("Im λ (rad/s)")
    ax.set_title("Rest-state eigenvalues, paper parameters")
    ax.legend()
    return with_plots(result, out, {"equilibria_eigenvalues.png": fig})


def analyze_hopf(out: Path) -> dict:
    num = NumericSystem(rs_cell())
    r = hopf_numeric(num, "cell.sigma_f", (1.0, 1.5))
    star = hopf_sigma_f_analytic(PAPER["tau_m"], PAPER["tau_s"])
    sf = np.linspace(0.8, 1.6, 81)
    mr = [max_real_eig(num, {"cell.sigma_f": v}, np.zeros(2))[0] for v in sf]
    # limit-cycle amplitude above threshold (autonomous shooting)

    amps = []
    for v in (1.12, 1.15, 1.2, 1.3, 1.4, 1.5):
        pv = {"cell.sigma_f": v}
        orb = limit_cycle(num, params=pv, x_guess={"cell.V": 0.1, "cell.y": 0.0},
                          settle_time=80.0)
        f, _ = diagram_rhs(num, pv)
        sol = flow(f, orb.x0, 0.0, orb.period, t_eval=np.linspace(0, orb.period, 400))
        amps.append({"sigma_f": v, "period_s": orb.period, "V_amplitude": float(
            np.max(np.abs(sol.y[0]))), "multipliers": complex_pairs(orb.multipliers)})
    result = {"analytic": star, "numeric": r["value"], "error": abs(r["value"] - star),
              "crossing_frequency_rad_s": r["crossing_frequency_rad_s"],
              "eigenvalues_at_threshold": complex_pairs(r["eigenvalues"]),
              "sweep": {"sigma_f": sf.tolist(), "max_real": mr},
              "limit_cycles": amps,
              "paper_sigma_f": PAPER["sigma_f"],
              "paper_margin": PAPER["sigma_f"] - star}
    fig = figure(6, 3.5)
    ax = fig.add_subplot(121)
    ax.plot(sf, mr)
    ax.axhline(0, color="k", lw=0.8)
    ax.axvline(star, color="r", ls="--", label=f"1+τm/τs = {star:g}")
    ax.axvline(1.0, color="g", ls=":", label="paper σf = 1")
    ax.set_xlabel("σf")
    ax.set_ylabel("max Re λ at rest (1/s)")
    ax.legend(fontsize=7)
    ax2 = fig.add_subplot(122)
    ax2.plot([a["sigma_f"] for a in amps], [a["V_amplitude"] for a in amps], "o-")
    ax2.set_xlabel("σf")
    ax2.set_ylabel("limit-cycle max |V|")
    return with_plots(result, out, {"hopf_sigma_f.png": fig})


def analyze_floquet(out: Path) -> dict:
    cpg = NumericSystem(joint_cpg_diagram())
    x = cpg.x_vector({"E.y": 0.0, "Fl.y": 0.0})
    orb = forced_orbit(cpg, "F", 1.0, 0.5, params=frozen_params(), x_guess=x,
                       freeze=PLASTIC_STATES)
    lp = Loop()
    orb_loop = lp.locked_orbit(1.0, 0.5)
    lc = limit_cycle(NumericSystem(rs_cell(sigma_f=1.3)), x_guess={"cell.V": 0.1, "cell.y": 0.0})
    result = {
        "joint_cpg_forced": {"description": "JointCPG, F = sin(2π·0.5 t), learning frozen "
                             "(σs = 10, A_f = 1, ε = 1), pos_mes = 0", **orb.to_json()},
        "closed_loop_forced": {"description": "JointCPG + LShoulderRoll servo + SN feedback, "
                               "same input", **orb_loop.to_json()},
        "rs_limit_cycle_sigma_f_1.3": lc.to_json(),
        "input_frequency_hz": 0.5,
        "multipliers": complex_pairs(orb.multipliers),
    }
    fig = figure(4.5, 4.5)
    ax = fig.add_subplot(111)
    th = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(th), np.sin(th), "k", lw=0.8)
    for o, mk, lab in ((orb, "o", "JointCPG 0.5 Hz"), (orb_loop, "x", "closed loop 0.5 Hz"),
                       (lc, "s", "RS limit cycle σf=1.3")):
        m = o.multipliers
        ax.plot(m.real, m.imag, mk, label=lab, mfc="none", ms=8)
    ax.set_aspect("equal")
    ax.set_xlabel("Re μ")
    ax.set_ylabel("Im μ")
    ax.set_title("Floquet multipliers")
    ax.legend(fontsize=7)
    return with_plots(result, out, {"floquet_multipliers.png": fig})


def _bode_axes(fig, title):
    a1 = fig.add_subplot(211)
    a2 = fig.add_subplot(212, sharex=a1)
    a1.set_title(title)
    a1.set_ylabel("gain (dB)")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    a1.set_xscale("log")
    return a1, a2


def analyze_bode(out: Path) -> dict:
    rest, _, _ = rest_and_limits("LShoulderRoll")
    sv = NumericSystem(servo_diagram())
    xs, us = {"servo.q": rest}, {"cmd": rest}
    G = linearize(sv, xs, us)
    f_sv = np.geomspace(0.2, 10.0, 9)
    sd_sv = sine_dwell(sv, "cmd", "pos", f_sv, 0.005, xs, us, dt=0.002, fit_time=5.0,
                       settle_time=3.0)
    cpg = NumericSystem(joint_cpg_diagram())
    xc = cpg.x_vector({"E.y": 0.0, "Fl.y": 0.0})
    uc = {"F": 0.0, "pos_mes": 0.0}
    H = linearize(cpg, xc, uc, inputs=["F"], outputs=["offset"], params=frozen_params())
    f_cpg = np.geomspace(0.1, 3.0, 10)
    sd_cpg = sine_dwell(cpg, "F", "offset", f_cpg, 0.01, xc, uc, params=frozen_params(),
                        dt=0.01, fit_time=10.0, settle_time=10.0)
    lp = loop_analysis()
    L = lp["_models"]["L_k_max"]
    result = {
        "servo": {"joint": "LShoulderRoll", "operating_point_rad": rest,
                  "A": np.asarray(G.A).tolist(), "B": np.asarray(G.B).tolist(),
                  "poles": complex_pairs(np.linalg.eigvals(G.A)), "margins_unity_feedback":
                  margins(G), "sine_dwell": sd_sv.to_json()},
        "cpg": {"input": "F", "output": "offset (eq. 6, authors' sign)", "learning": "frozen",
                "poles": complex_pairs(np.linalg.eigvals(H.A)),
                "sine_dwell": sd_cpg.to_json()},
        "open_loop_sn": {"description": "L = −∂cmd/∂cmd_in cut at the servo input, "
                         "frozen-time at the largest positive-feedback gain of the 0.5 Hz "
                         "locked orbit", "rest_loop_gain": lp["rest_loop_gain"],
                         "k_max": lp["k_max"], "k_min": lp["k_min"],
                         "margins": lp["frozen_time"]["k_max"]["margins"]},
    }
    figures = {}
    fgrid = np.geomspace(0.05, 20, 300)
    for name, sys_, sd in (("servo", G, sd_sv), ("cpg", H, sd_cpg), ("open_loop", L, None)):
        fig = figure(5.5, 4.5)
        a1, a2 = _bode_axes(fig, {"servo": "LShoulderRoll servo cmd → pos",
                                  "cpg": "JointCPG F → offset (linearised at rest)",
                                  "open_loop": "loop through SN, L(s) at k_max"}[name])
        plot_bode(a1, a2, sys_, fgrid, sd)
        a1.legend(fontsize=7)
        figures[f"bode_{name}.png"] = fig
    fig = figure(8, 3)
    for k, (name, sys_) in enumerate((("servo", G), ("cpg", H), ("open loop at k_max", L))):
        plot_nyquist(fig.add_subplot(1, 3, k + 1), sys_, f"Nyquist: {name}")
    figures["bode_nyquist.png"] = fig
    return with_plots(result, out, figures)


def analyze_tongue(out: Path, **opts) -> dict:
    m = tongue_map(**opts)
    result = m.to_json()
    fig = figure(7, 2.8 * len(m.sigma_f))
    for s, sf in enumerate(m.sigma_f):
        for k, lab in enumerate(("plasticity off (σs fixed)", "plasticity on (eq. 7)")):
            ax = fig.add_subplot(len(m.sigma_f), 2, 2 * s + k + 1)
            yy = np.arange(len(m.amplitudes))
            im = ax.pcolormesh(m.freqs_hz, yy, m.plv[s, k].T, vmin=0, vmax=1,
                               shading="nearest", cmap="viridis")
            if np.ptp(m.plv[s, k]) > 0 and m.plv[s, k].min() < m.threshold:
                ax.contour(m.freqs_hz, yy, m.plv[s, k].T, [m.threshold], colors="w")
            ax.set_yticks(yy, [f"{a:g}" for a in m.amplitudes])
            frac = m.locked[s, k].mean()
            ax.set_title(f"σf={sf:g}, {lab}: {frac:.0%} locked", fontsize=8)
            ax.set_xlabel("input frequency (Hz)")
            ax.set_ylabel("amplitude")
    fig.tight_layout()
    fig.colorbar(im, ax=fig.axes, shrink=0.6, label="PLV")
    with atomic_path(out / "tongue_map.png") as tmp:
        fig.savefig(tmp)
    result["plots"] = ["tongue_map.png"]
    return result


def analyze_loop(out: Path) -> dict:
    lp = loop_analysis()
    loop = Loop()
    sf = np.linspace(0.9, 1.3, 17)
    m1 = loop.stability_map(sf, "servo.tau", np.geomspace(0.01, 1.0, 9))
    m2 = loop.stability_map(sf, "sigma_s", np.linspace(-0.5, 1.0, 16))
    g = lp["_gain"]
    result = {k: v for k, v in lp.items() if not k.startswith("_")}
    result["k_of_t"] = {"t": g["t"].tolist(), "k": g["k"].tolist()}
    result["maps"] = [m1.to_json(), m2.to_json()]
    fig = figure(8, 3.2)
    for k, m in enumerate((m1, m2)):
        ax = fig.add_subplot(1, 3, k + 1)
        ax.contourf(m.v1, m.v2, m.max_real, levels=20, cmap="coolwarm")
        ax.contour(m.v1, m.v2, m.max_real, [0.0], colors="k")
        ax.set_xlabel("σf (both cells)")
        ax.set_ylabel(m.p2)
        if m.p2 == "servo.tau":
            ax.set_yscale("log")
        ax.set_title(f"max Re λ; stable {m.stable_fraction:.0%}", fontsize=8)
    ax = fig.add_subplot(1, 3, 3)
    ax.plot(g["t"], g["k"])
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("t (s) on the 0.5 Hz orbit")
    ax.set_ylabel("k = ∂cmd/∂pos")
    return with_plots(result, out, {"loop_maps.png": fig})


def analyze_plasticity(out: Path) -> dict:
    num = NumericSystem(joint_cpg_diagram())
    freqs = np.array([0.3, 0.4, 0.5, 0.6, 0.7])
    gs = drift_grid(num, "fl_F.sigma_s", freqs, np.linspace(1.0, 30.0, 30), settle_time=30.0)
    ga = drift_grid(num, "al_F.A_f", [0.5], np.geomspace(0.05, 100.0, 16), settle_time=30.0)
    zs = gs.zeros()
    za = ga.zeros()[0]
    orbits = [plastic_orbit(num, f, sigma_s_guess=z[0]["value"] if z else 10.0)
              for f, z in zip(freqs[::2], zs[::2], strict=True)]
    result = {"frequency_learning": {**gs.to_json(),
                                     "intrinsic_sigma_s": intrinsic_sigma_s(freqs).tolist()},
              "plastic_orbits": orbits,
              "amplitude_rule": ga.to_json(),
              "amplitude_rule_equilibria": za}
    fig = figure(8, 3.2)
    ax = fig.add_subplot(121)
    for i, f in enumerate(freqs):
        ax.plot(gs.values, gs.drift[i], label=f"{f:g} Hz")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("σs (frozen)")
    ax.set_ylabel("⟨dσs/dt⟩ (1/s)")
    ax.legend(fontsize=7)
    ax = fig.add_subplot(122)
    ax.semilogx(ga.values, ga.drift[0], "o-")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("A_f (frozen)")
    ax.set_ylabel("⟨dA_f/dt⟩ (1/s), eq. (8)")
    ax.set_yscale("symlog", linthresh=1e-7)
    drift = fig
    stars = [z[0]["value"] if z else None for z in zs]
    fig = figure(4.5, 3.5)
    ax = fig.add_subplot(111)
    ax.plot(freqs, stars, "o-", label="averaged equilibrium σs*")
    ax.plot(freqs, intrinsic_sigma_s(freqs), "--", label="σs with ω0 = input ω")
    ax.plot([o["frequency_hz"] for o in orbits], [o["sigma_s_mean"] for o in orbits], "s",
            mfc="none", label="plastic orbit (shooting), mean σs")
    ax.set_xlabel("input frequency (Hz)")
    ax.set_ylabel("σs")
    ax.legend(fontsize=7)
    return with_plots(result, out, {"plasticity_drift.png": drift,
                                    "plasticity_sigma_s.png": fig})


def analyze_entrainment(out: Path) -> dict:
    """The paper's rule and the fast mode: locked-orbit multipliers and the lock map."""
    orbits = {}
    fig = figure(9, 3.6)
    ax = fig.add_subplot(131)
    th = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(th), np.sin(th), "k", lw=0.8)
    for mode, mk in zip(MODES, ("o", "x"), strict=True):
        for f, colour in ((0.45, "tab:blue"), (0.9, "tab:orange")):
            orb = locked_orbit(mode, f)
            orbits[f"{mode}_{f:g}Hz"] = {**orb.to_json(),
                                         "slowest_decay_cycles": slowest_decay_cycles(orb)}
            m = orb.multipliers
            ax.plot(m.real, m.imag, mk, color=colour, mfc="none", ms=7, label=f"{mode} {f:g} Hz")
    ax.set_aspect("equal")
    ax.set_title("locked-orbit multipliers", fontsize=9)
    ax.legend(fontsize=6)
    lm = lock_map()
    for k, mode in enumerate(MODES):
        a = fig.add_subplot(1, 3, k + 2)
        im = a.pcolormesh(lm.freqs_hz, np.arange(len(lm.amplitudes)), lm.cycles[mode].T,
                          vmin=0, vmax=30, shading="nearest", cmap="viridis_r")
        a.set_yticks(np.arange(len(lm.amplitudes)), [f"{x:g}" for x in lm.amplitudes])
        a.set_xlabel("input frequency (Hz)")
        a.set_ylabel("amplitude")
        a.set_title(f"{mode}: cycles to lock ({lm.locked[mode].mean():.0%} lock)", fontsize=9)
    fig.colorbar(im, ax=a, label="cycles (white: no lock)")
    fig.tight_layout()
    return with_plots({"orbits": orbits, "lock_map": lm.to_json()}, out,
                      {"entrainment_modes.png": fig})


def analyze_robustness(out: Path, seeds: int = 3) -> dict:
    """Both modes through the camera model over noise × drop × f × seeds
    (:mod:`cpgblocks.analysis.robustness`): cycles to lock, PLV and the state invariants."""
    result = robustness(seeds)
    return with_plots(result, out, {"robustness.png": heat_maps(result)})


_DISPATCH = {"equilibria": analyze_equilibria, "hopf": analyze_hopf, "floquet": analyze_floquet,
             "bode": analyze_bode, "tongue": analyze_tongue, "loop": analyze_loop,
             "plasticity": analyze_plasticity, "entrainment": analyze_entrainment,
             "robustness": analyze_robustness}


def run_analysis(kind: str, out_dir: str | Path, **options) -> dict:
    """Run analysis ``kind`` (one of :data:`KINDS`), write ``out_dir/KIND.json`` and its PNGs,
    and return the JSON content as a dict."""
    check_choice("analysis kind", kind, KINDS)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    log.info("analysis %s → %s", kind, out)
    result = clean_json(_DISPATCH[kind](out, **options))
    result = {"kind": kind, **result}
    write_text(out / f"{kind}.json", json.dumps(result, indent=1))
    return result
