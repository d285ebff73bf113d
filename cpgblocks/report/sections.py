"""The report's sections: each runs one part of the main job and lays out its results."""

from __future__ import annotations

import logging
import math
from pathlib import Path

from cpgblocks.analysis.runner import run_analysis
from cpgblocks.cosim.error_study import table_rows
from cpgblocks.experiments.runner import EXPERIMENTS, build_controller, run_experiment
from cpgblocks.fmi.catalog import catalog
from cpgblocks.fmi.check import check_fmu
from cpgblocks.fmi.export import export_catalog
from cpgblocks.report.entrainment import comparison
from cpgblocks.report.html import Cell, Section, complex_number, number
from cpgblocks.report.progress import Steps
from cpgblocks.report.robustness import robustness_subsection

log = logging.getLogger(__name__)

JOINT_SHORT = {"LShoulderRoll": "SR", "LShoulderPitch": "SP", "LElbowYaw": "EY"}
#: The fast-entrainment composites: the same code as JointCPG and PepperLeftArm with two more
#: blocks. The main job validates and simulates them but leaves their comparison with the
#: project's paths (a compile of each) to the tests, to keep its time.
FAST_VARIANTS = ("JointCPGFast", "PepperLeftArmFast")
#: The composites the main job validates and simulates only: the fast variants and the robust
#: arm (the largest compile); the tests compare them with the project's paths.
TESTED_ONLY = (*FAST_VARIANTS, "PepperLeftArmRobust")

#: Captions of the interaction figures, by file stem ({name}: the interaction).
INTERACTION_CAPTIONS = {
    "main": "The {name} interaction. Top left: the phase portrait of the two shoulder joints "
            "before and after the change at 15 s; right: each shoulder joint's command and "
            "position against its input; bottom left: {panel} per joint.",
    "sigma_s": "The {name} interaction: σs of each joint (top) and the frequency f0 it sets "
               "(bottom), against the input's frequency in each half (dashed).",
}
#: Figures an interaction writes that the report leaves out: plv.png is the PLV panel of
#: infinity.png again.
SKIPPED_FIGURES = ("plv",)
#: Captions of the analysis figures, by file stem.
ANALYSIS_CAPTIONS = {
    "equilibria_eigenvalues": "Eigenvalues of the linearisation at the rest states (the "
                              "table above) in the complex plane.",
    "floquet_multipliers": "Floquet multipliers of the locked orbits against the unit circle: "
                           "all inside, the orbit is stable.",
    "bode_servo": "Bode diagram of the joint servo (command → position): the linearisation "
                  "and the sine dwell of the nonlinear model.",
    "bode_cpg": "Bode diagram of JointCPG (forcing F → output): the linearisation and the "
                "sine dwell of the nonlinear model.",
    "bode_open_loop": "Bode diagram of the loop opened at the sensory neuron, whose margins "
                      "the table above gives.",
    "bode_nyquist": "Nyquist diagram of the same open loop.",
    "tongue_map": "Entrainment map: phase locking over input frequency × amplitude, "
                  "plasticity off and on.",
}


#: Opening paragraph of the interactions section.
INTERACTIONS_INTRO = (
    "Each interaction lasts 30 s with a change at 15 s. A synthetic video of a hand "
    "(320×240, 10 fps, with noise, flicker, a white robot-hand distractor and "
    "dropouts) goes through the OpenCV tracker; the hand position drives the Fig. 2 "
    "controller closed through the Pepper joint servo model. Each half is measured "
    "over its last 5 s."
)
#: Opening paragraph of the FMU section.
FMUS_INTRO = (
    "Every symbolic block and the composites JointCPG, PepperLeftArm and "
    "PepperJointHoldServo (also under its compatibility name PepperJointServo), exported "
    "as FMI 2.0 and 3.0 FMUs (co-simulation and model "
    "exchange, x86_64-linux binary and sources). Each is validated as "
    "fmpy.validation.validate_fmu validates (the variable names by the standard's grammar, "
    "cpgblocks.fmi.names; the tests also run validate_fmu itself) and simulated in fmpy in "
    "CS (RK4 at the internal step) and ME (fmpy's Euler), against the project's own "
    "simulation (its Python/numpy path, at the same step and method; the tests also compare "
    "the composites with the native path). The fast-entrainment variants JointCPGFast and "
    "PepperLeftArmFast and the robust PepperLeftArmRobust come from `cpgblocks fmu build` "
    "like the rest; here they are validated and simulated, and the tests compare them the "
    "same way."
)
#: Opening paragraph of the analysis section.
ANALYSIS_INTRO = (
    "Linearised stability and frequency response of the paper's controller, from the "
    "exact symbolic Jacobians (see docs/analysis.md for the method)."
)


def _status(ok: bool) -> Cell:
    return Cell("yes" if ok else "no", "ok" if ok else "fail")


def _num(x) -> float:
    return float("nan") if x is None else float(x)


# ------------------------------------------------------------------------ interactions
def paper_claims(name: str, m: dict) -> list[list]:
    """The paper's reported behaviour of one interaction against what this run measured."""
    j = m["joints"]
    sr, sp = j["LShoulderRoll"], j["LShoulderPitch"]
    rows = []
    if name == "frequency":
        for jn in ("LShoulderRoll", "LShoulderPitch"):
            for h, half in enumerate(j[jn]["halves"], start=1):
                err = abs(_num(half["f0_hz"]) / _num(half["f_input_hz"]) - 1)
                rows.append([f"{JOINT_SHORT[jn]} learns the input frequency (half {h})",
                             f"f0 = {number(_num(half['f0_hz']))} Hz vs input "
                             f"{number(_num(half['f_input_hz']))} Hz ({number(100 * err)} %)",
                             _status(err <= 0.03)])
        s1 = _num(sr["halves"][0]["sigma_s"])
        rows.append(["σs settles near 10 for the slow motion (Fig. 4)",
                     f"σs = {number(s1)}", _status(abs(s1 - 10) < 2.5)])
    elif name == "amplitude":
        for jn in ("LShoulderRoll", "LShoulderPitch"):
            r = _num(j[jn].get("amplitude_ratio"))
            rows.append([f"{JOINT_SHORT[jn]} command amplitude falls with the human's (Fig. 5)",
                         f"second/first half = {number(r)}", _status(r < 1)])
    elif name == "movement":
        a1 = _num(sp["halves"][0]["amplitude_rad"])
        a2 = _num(sp["halves"][1]["amplitude_rad"])
        rows.append(["SP nearly still during the horizontal wave, moving in the circle (Fig. 6)",
                     f"SP amplitude {number(a1)} rad → {number(a2)} rad",
                     _status(a2 > 5 * max(a1, 1e-9))])
    elif name == "infinity":
        for jn in ("LShoulderRoll", "LShoulderPitch", "LElbowYaw"):
            plv = _num(j[jn].get("plv_last_10s"))
            need = jn != "LElbowYaw"
            rows.append([f"{JOINT_SHORT[jn]} coordinated with the input (PLV, Fig. 7)",
                         f"PLV over the last 10 s = {number(plv)}",
                         _status(plv >= 0.9) if need else Cell("reported", "")])
    return rows


def interactions(out: Path, say) -> Section:
    sec = Section("The four interactions", "interactions").text(INTERACTIONS_INTRO)
    exp_dir = out / "experiments"
    claims, rows, paper = [], [], {}
    controller, _ = build_controller("servo")
    compiled = controller.compile(0.01)  # one compile serves the four interactions
    steps = Steps(say, len(EXPERIMENTS))
    for i, name in enumerate(EXPERIMENTS):
        steps(f"interaction {name} (video → tracker → CPGs → servo)")
        m = run_experiment(name, exp_dir, video=True, compiled=compiled)
        paper[name] = m
        for c in paper_claims(name, m):
            claims.append([name] + c)
        for jn, jm in m["joints"].items():
            h1, h2 = jm["halves"]
            rows.append([name, JOINT_SHORT[jn], _num(h1["f_input_hz"]), _num(h1["f0_hz"]),
                         _num(h2["f_input_hz"]), _num(h2["f0_hz"]), _num(h1["sigma_s"]),
                         _num(h2["sigma_s"]), _num(h1["amplitude_rad"]),
                         _num(h2["amplitude_rad"]), _num(jm.get("plv_last_10s")),
                         _num(jm.get("time_to_lock_s"))])
        sec.heading(f"{name.capitalize()} interaction")
        # the first run builds (or loads from the cache) the native library of the controller
        first = " incl. compilation" if i == 0 else ""
        sec.text(f"Tracker detection rate {number(100 * m.get('detected_fraction', math.nan))} "
                 f"%; simulation {number(m.get('simulation_s', math.nan))} s{first}; guards "
                 f"engaged: {guards_text(m)}.")
        for png in sorted((exp_dir / name).glob("*.png")):
            if png.stem not in SKIPPED_FIGURES:
                sec.figure(png, interaction_caption(name, png.stem))
    sec.heading("Against the paper's reported behaviour")
    sec.table(["interaction", "paper", "measured", "reproduced"], claims)
    sec.heading("Metrics per joint")
    sec.table(["interaction", "joint", "f_in h1 (Hz)", "f0 h1 (Hz)", "f_in h2 (Hz)",
               "f0 h2 (Hz)", "σs h1", "σs h2", "amp h1 (rad)", "amp h2 (rad)",
               "PLV last 10 s", "time to lock (s)"], rows,
              caption="From metrics.json of each interaction, in experiments/NAME/; h1, h2: "
                      "the halves before and after the change at 15 s")

    comparison(sec, paper, exp_dir, out, say)
    sec.ok = all(c[-1].css != "fail" for c in claims if isinstance(c[-1], Cell))
    return sec


def guards_text(m: dict) -> str:
    """The guards an interaction's metrics say engaged: each with its steps and, where the
    metrics have it (``guards_first_s``, newer runs), the time of the first."""
    first = m.get("guards_first_s") or {}
    return ", ".join(f"{k} ({v} steps" + (f", first at t = {first[k]:g} s)" if k in first
                                          else ")")
                     for k, v in (m.get("guards_engaged") or {}).items()) or "none"


def interaction_caption(name: str, stem: str) -> str:
    panel = "the PLV (2 s window)" if name == "infinity" else "σs"
    key = "main" if stem == name else stem
    text = INTERACTION_CAPTIONS.get(key, f"The {name} interaction: {stem.replace('_', ' ')}.")
    return text.format(name=name, panel=panel)


# ------------------------------------------------------------------------ FMUs
def fmus(out: Path, say) -> Section:
    sec = Section("FMUs", "fmus").text(FMUS_INTRO)
    fmu_dir = out / "fmus"
    rows, ok = [], True
    say(f"    building {2 * len(catalog())} FMUs (FMI 2.0 and 3.0, in worker processes)")
    built = export_catalog(list(catalog()), (2, 3), fmu_dir)
    steps = Steps(say, len(catalog()))
    for name, ent in catalog().items():
        steps(f"FMU {name}: validate, simulate in CS and ME, compare")
        # validated and simulated only, compared with the project's paths in the tests
        # (tests/fmi/test_fmi_catalog.py, test_fmi_me_flags.py)
        compiled = None if name in TESTED_ONLY else ent.make().compile(dt=1e-3)
        for v in (2, 3):
            path = built[(name, v)]
            res = check_fmu(path, compiled)
            ok &= res.ok
            rows.append([name, f"{v}.0", _status(not res.problems),
                         "; ".join(res.problems)[:200] or "–", _num(res.cs_error),
                         _num(res.me_error), f"{path.stat().st_size / 1024:.0f} kB"])
    sec.table(["FMU", "FMI", "valid", "problems", "CS max |error|", "ME max |error|", "size"],
              rows, caption=f"Every FMU built, in {fmu_dir.name}/fmi2 and {fmu_dir.name}/fmi3: "
              "validation, and the largest error of 1 s of co-simulation (CS) and model "
              "exchange (ME) against the project's own run; – : simulated, compared in the "
              f"tests only ({', '.join(TESTED_ONLY)})")

    t = table_rows()
    sec.heading("Co-simulation error against the communication step")
    sec.text("pepper_left_arm() as one FMI 2 FMU per block, stepped by the project's master, "
             "against the monolithic compiled diagram (RK4, 1 ms), 10 s of sine hand input; "
             "largest error on the joint positions. Recorded by "
             "`cpgblocks cosim error-table --t-end 10` (docs/cosim.md); the test suite "
             "re-measures a 2 s version and asserts first-order convergence.")
    sec.table(t[0], t[1:])
    sec.ok = ok
    return sec


# ------------------------------------------------------------------------ analysis
#: The key analyses of the main job (``cpgblocks analyze KIND`` runs each alone).
ANALYSES = ("equilibria", "floquet", "bode", "tongue")


def _cpx(pairs) -> str:
    return ", ".join(complex_number(re, im) for re, im in pairs)


def analysis(out: Path, say) -> Section:
    sec = Section("Analysis", "analysis").text(ANALYSIS_INTRO)
    a_dir = out / "analysis"
    res = {}
    steps = Steps(say, len(ANALYSES))
    for kind in ANALYSES:
        steps(f"analysis {kind}")
        res[kind] = run_analysis(kind, a_dir)

    eq = res["equilibria"]
    sec.heading("Rest state")
    rs = eq["rs_cell"]
    cf = rs.get("closed_form", {})
    rows = [["RS cell, closed form (docs/model.md §2.6)", _cpx(cf.get("eigenvalues", [])),
             "stable" if cf.get("damping_term", 0) < 0 else "unstable"]]
    for e in rs.get("equilibria", []):
        rows.append([f"RS cell at {e['state']}", _cpx(e["eigenvalues"]), e["classification"]])
    for e in eq.get("joint_cpg", {}).get("equilibria", [])[:2]:
        rows.append(["JointCPG (learning on)", _cpx(e["eigenvalues"]), e["classification"]])
    sec.table(["system", "eigenvalues", "class"], rows,
              caption=f"At the paper's parameters; f0 = {number(cf.get('f0_hz', math.nan))} "
                      f"Hz, ζ = {number(cf.get('zeta', math.nan))}: a damped resonator at "
                      "σf = 1")
    note = eq.get("joint_cpg", {}).get("note")
    if note:
        sec.text(note)

    fq = res["floquet"]
    sec.heading("Locked orbit: Floquet multipliers")
    rows = []
    for key in ("joint_cpg_forced", "closed_loop_forced"):
        orb = fq.get(key)
        if orb:
            rows.append([orb["description"], _cpx(orb["multipliers"]),
                         max(orb["moduli"]), _status(bool(orb["stable"]))])
    sec.table(["orbit", "multipliers", "max |μ|", "stable"], rows,
              caption=f"Forced at {number(_num(fq.get('input_frequency_hz')))} Hz, learning "
                      "frozen")

    bd = res["bode"]
    sec.heading("Frequency response and margins")
    rows = []
    for key, label in (("servo", "joint servo (cmd → pos)"), ("cpg", "JointCPG (F → output)")):
        sd = bd.get(key, {}).get("sine_dwell", {})
        if sd:
            rows.append([label, len(sd["freqs_hz"]), sd["max_abs_gain_error_db"],
                         sd["max_abs_phase_error_deg"]])
    sec.table(["system", "frequencies", "max |gain error| (dB)", "max |phase error| (°)"], rows,
              caption="The linear Bode diagram against a small-amplitude sine dwell of the "
                      "nonlinear model")
    m = bd.get("open_loop_sn", {}).get("margins", {})
    if m:
        sec.table(["open loop through SN", "value"],
                  [["gain margin (dB)", _num(m.get("gain_margin_db"))],
                   ["phase margin (°)", _num(m.get("phase_margin_deg"))
                    if m.get("phase_margin_deg") is not None
                    else "none: |L| < 1 at every frequency (no gain crossover)"],
                   ["DC loop gain", _num(m.get("dc_gain"))]],
                  caption="control.margin of the loop closed through the sensory neuron")

    tg = res["tongue"]
    sec.heading("Entrainment map")
    rows = [[k, _num(v.get("off")), _num(v.get("on"))]
            for k, v in tg.get("locked_fraction", {}).items()]
    sec.table(["cell", "locked fraction, plasticity off", "locked fraction, on"], rows,
              caption=f"PLV ≥ {tg.get('threshold')} over the last 10 s, one batched simulation "
                      "over input frequency × amplitude")

    for kind in ANALYSES:
        for png in res[kind].get("plots", []):
            stem = Path(png).stem
            sec.figure(a_dir / png, ANALYSIS_CAPTIONS.get(stem, f"{kind}: "
                                                          f"{stem.replace('_', ' ')}."))
    robustness_subsection(sec, a_dir)
    return sec
