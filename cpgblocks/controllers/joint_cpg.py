"""One plastic CPG for one joint (Jouaiti & Hénaff 2019, Fig. 1) as a subsystem Diagram.

Blocks inside (every signal stays observable as ``<name>.<block>.<port>``)::

    F ─┬─▶ neg (−1) ─▶ E  (RSCell, eqs. 1–2) ─▶ pf_E (3) ─▶ mn_E (5) ─┐
       │               ▲ fl_E (7) al_E (8) wl_E (9)          ▲           ├─▶ out (10) ─▶ offset
       ├─────────────▶ Fl (RSCell)       ─▶ pf_F (3) ─▶ mn_F (5) ─┘   ▲
       │               ▲ fl_F (7) al_F (8) wl_F (9)          ▲         │
       └─▶ rng (WindowRange, 1 s) ─────────────────────────┼─────────┘ range
pos_mes ─▶ sn (SN, eq. 4; pos in rad, eq. 4 in degrees) ───┘

Input split (docs/model.md §2.2): the extensor E receives −F and the flexor Fl receives +F,
each plasticity rule sees the forcing of its own cell. The cells inhibit each other (the y of
each goes to the other's ``y_other``).

``entrainment="fast"`` adds ``fll`` (:class:`GatedFrequencyLockedLoop`, on F) and makes
``fl_E``/``fl_F`` :class:`GatedTrackedFrequencyLearning` (eq. 7 plus a drive of σs toward the σs
of the estimated frequency), all learning paused on lost frames by ``gate``
(:class:`LearningGate`, input ``detected``; docs/model.md §10).

Exposed inputs: ``F`` (normalised input in [−1, 1]) and ``pos_mes`` (measured joint position, rad).
Exposed outputs: ``offset`` (rad, eq. 10 or 6), ``sigma_s`` (the flexor's σs), ``range``.
"""

from __future__ import annotations

import math

from cpgblocks import blocks as lib
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import ParameterError, check_choice

#: Model defaults: the paper's parameters (§IV-A), the authors' ν, ξ and starting values
#: (docs/model.md §2.5 and §2.11), and this project's choices (docs/model.md).
DEFAULTS = {
    "tau_m": 0.35,
    "tau_s": 3.5,
    "W": 0.005,
    "sigma_f": 1.0,
    "lam": 0.02,
    "mu": 5e-6,
    "nu": 20.0,
    "xi": 100.0,
    "alpha_s": -0.061342,
    "alpha_m": 3.0,
    "sigma_s0": 10.0,
    "A_f0": 1.0,
    "eps0": 1.0,
    "V0": 0.0,
    "y0": -0.216,
}

#: Frequency-learning modes: ``"paper"`` is eq. (7) alone; ``"fast"`` adds a frequency-locked
#: loop on F and a drive of σs toward the σs of its estimate; ``"robust"`` bounds that loop,
#: rejects harmonics and offsets, blends with eq. (7) and pauses on lost frames (docs/model.md
#: §10).
ENTRAINMENT_MODES = ("paper", "fast", "robust")
#: Recovery time of the robust mode's trust after a lost frame (docs/model.md §10).
ROBUST_TAU_BACK = 0.02
#: Frequencies (Hz) the robust mode's estimate and σs are kept within (docs/model.md §10).
F_RANGE_HZ = (0.1, 3.0)
#: The declared range of σs in the robust mode: σs*(f) = τm τs (2πf)² − 1 + σf at the ends of
#: F_RANGE_HZ with the paper's cell (1 + σs − σf > 0: an oscillator or resonator throughout).
SIGMA_RANGE = tuple(DEFAULTS["tau_m"] * DEFAULTS["tau_s"] * (2 * math.pi * f) ** 2
                    - 1.0 + DEFAULTS["sigma_f"] for f in F_RANGE_HZ)


def joint_cpg(
    name: str = "cpg",
    *,
    inhibition: str = "authors",
    output_sign: str = "authors",
    eps_gate: str = "authors",
    weighted: bool | str = True,
    window: float = 1.0,
    period: float = 0.02,
    frequency_sign: float = 1.0,
    entrainment: str = "paper",
    pause_when_lost: bool = False,
    hold_when_still: bool = False,
    **values: float,
) -> Diagram:
    """Build the plastic CPG of one joint; keyword ``values`` override :data:`DEFAULTS`.

    ``inhibition`` picks the form of eq. (1) (``"authors"``: sigmoid of the partner's y),
    ``output_sign`` the sign of eq. (6) (``"authors"``: MN_E − MN_F, in phase with the input),
    ``eps_gate`` the gate of eq. (9) (``"authors"``: tanh(|ξF|)), ``weighted`` eq. (10) rather
    than (6) (``"external"``: eq. (10) with the range taken from an exposed input ``range``
    instead of the internal WindowRange of F), ``window``/``period`` the WindowRange of
    eq. (10), ``frequency_sign`` the sign of eq. (7) (+1; −1 only to show that the wrong sign
    does not converge). ``entrainment``: ``"paper"`` (eq. 7, default), ``"fast"`` (eq. 7
    with a frequency-locked loop ``fll`` on F driving σs; see
    :class:`~cpgblocks.blocks.plasticity.TrackedFrequencyLearning`) or ``"robust"`` (a bounded,
    harmonic-rejecting loop blended with eq. 7;
    :class:`~cpgblocks.blocks.plasticity.BlendedFrequencyLearning`, docs/model.md §10).

    Input ``detected`` (1: the hand was found on the frame F comes from, 0: lost; left
    unconnected it is 1): the fast and robust modes pause their learning (σs, A_f, ε and the
    loop's ω̂) on lost frames, and the robust mode holds it while the hand is still (``gate``,
    :class:`~cpgblocks.blocks.frequency_estimation.LearningGate`); the paper mode does so only
    with ``pause_when_lost`` / ``hold_when_still`` (each off by default: eq. 7–9 as printed,
    and then the diagram has no ``detected`` input).
    """
    _check_options(name, values, entrainment, weighted)
    v = {**DEFAULTS, **values}
    fast = entrainment != "paper"
    gated = fast or pause_when_lost or hold_when_still
    held = hold_when_still and not fast
    d = Diagram(name, "plastic CPG of one joint (Fig. 1, eqs. 1-10)")
    _add_cells(d, inhibition, v)
    if gated:
        _add_gate(d, entrainment, pause_when_lost, hold_when_still)
    if fast:
        loop = (lib.HarmonicFrequencyLockedLoop if entrainment == "robust"
                else lib.GatedFrequencyLockedLoop)
        d.add("fll", loop(), start={"omega": omega_for(v)})
    for c in ("E", "F"):
        _add_learning(d, c, entrainment, gated, eps_gate, frequency_sign, v, held=held)
        d.add(f"pf_{c}", lib.PatternFormation())
        d.add(f"mn_{c}", lib.Motoneuron(), alpha_m=v["alpha_m"])
    d.add("sn", lib.SensoryNeuron(), alpha_s=v["alpha_s"])
    internal = weighted is True
    if internal:
        d.add("rng", lib.WindowRange(window=window, period=period))
    d.add("out", lib.MotorOutput(weighted=bool(weighted), sign=output_sign))

    d.expose_input("F", "neg.u", "Fl.F", "fl_F.F", "al_F.F", "wl_F.F",
                   *(("rng.u",) if internal else ()), *(("gate.u",) if gated else ()),
                   *(("fll.u",) if fast else ()), description="normalised input")
    if gated:
        _wire_gate(d, fast, entrainment == "robust" or held)
    d.connect("neg.y", "E.F", "fl_E.F", "al_E.F", "wl_E.F")
    d.expose_input("pos_mes", "sn.pos", unit="rad", description="measured joint position")
    for c, cellname in (("E", "E"), ("F", "Fl")):
        _wire_side(d, c, cellname, entrainment)
    d.connect("sn.SN", "mn_E.SN", "mn_F.SN")
    if internal:
        d.connect("rng.range", "out.range")
        d.expose_output("range", "rng.range")
    elif weighted == "external":
        d.expose_input("range", "out.range", description="weight of eq. (10)")
    d.expose_output("offset", "out.out")
    d.expose_output("sigma_s", "fl_F.sigma_s")
    return d


def _add_gate(d: Diagram, entrainment: str, pause_when_lost: bool,
              hold_when_still: bool) -> None:
    """The learning gate of the fast and robust modes and of the paper mode's options."""
    fast = entrainment != "paper"
    holds = entrainment == "robust" or hold_when_still
    # The robust loop's own guards (fit, the held-frame test z_h) keep a held frame's
    # catch-up out of ω̂, so its trust comes back at the rate it fell (τ_back = τ_lost):
    # while it is down the resonators run undamped, and at start-up their transient stays.
    back = {"tau_back": ROBUST_TAU_BACK} if entrainment == "robust" else {}
    d.add("gate", lib.LearningGate(relative=holds), pause=float(fast or pause_when_lost),
          still=float(holds), **back)


def _check_options(name: str, values: dict, entrainment: str, weighted) -> None:
    """Refuse unknown ``values``, an unknown ``entrainment`` and a bad ``weighted``."""
    unknown = set(values) - set(DEFAULTS)
    if unknown:
        raise ParameterError(
            f"joint_cpg({name!r}): unknown value(s) {', '.join(sorted(unknown))} "
            f"(known: {', '.join(DEFAULTS)})"
        )
    check_choice(f"joint_cpg({name!r}): entrainment", entrainment, ENTRAINMENT_MODES)
    if weighted not in (True, False, "external"):
        raise ParameterError(
            f"joint_cpg({name!r}): weighted={weighted!r} must be True, False or 'external'"
        )


def _add_cells(d: Diagram, inhibition: str, v: dict) -> None:
    """The input split's ``neg`` and the two RS cells E and Fl, inhibiting each other."""
    cell = {"tau_m": v["tau_m"], "tau_s": v["tau_s"], "W": v["W"], "sigma_f": v["sigma_f"]}
    start = {"V": v["V0"], "y": v["y0"]}
    d.add("neg", lib.Gain(), k=-1.0)
    d.add("E", lib.RSCell(inhibition), start=start, **cell)
    d.add("Fl", lib.RSCell(inhibition), start=start, **cell)
    d.connect("E.y", "Fl.y_other")
    d.connect("Fl.y", "E.y_other")


def _add_learning(d: Diagram, c: str, entrainment: str, gated: bool, eps_gate: str,
                  frequency_sign: float, v: dict, held: bool = False) -> None:
    """Cell ``c``'s plasticity: σs (eq. 7, or the mode's rule; ``held``: eq. 7 notched and
    pending, the option ``hold_when_still``), A_f (8) and ε (9), each with the learning gate's
    input where the diagram has a gate."""
    consts = {"tau_m": v["tau_m"], "tau_s": v["tau_s"], "sigma_f": v["sigma_f"]}
    if entrainment == "robust":
        rule = lib.BlendedFrequencyLearning()
        consts.update(zip(("sigma_lo", "sigma_hi"), sigma_range(v), strict=True))
    elif entrainment == "fast":
        rule = lib.GatedTrackedFrequencyLearning()
    elif held:
        rule = lib.HeldFrequencyLearning()
    else:
        rule = lib.GatedFrequencyLearning() if gated else lib.FrequencyLearning()
    d.add(f"fl_{c}", rule, start={"sigma_s": v["sigma_s0"]}, sign=frequency_sign, **consts)
    d.add(f"al_{c}", lib.GatedAmplitudeLearning() if gated else lib.AmplitudeLearning(),
          start={"A_f": v["A_f0"]}, mu=v["mu"], nu=v["nu"], sigma_f=v["sigma_f"])
    d.add(f"wl_{c}", (lib.GatedInputWeightLearning if gated else lib.InputWeightLearning)(eps_gate),
          start={"eps": v["eps0"]}, lam=v["lam"], xi=v["xi"])


def _wire_gate(d: Diagram, fast: bool, pending: bool) -> None:
    """``detected`` into the gate, the gate into every rule (and the loop's residual and rate
    in the fast and robust modes; ``pending``: the trust into the σs rules' pending rate, the
    robust mode's and ``hold_when_still``'s: docs/model.md §10)."""
    d.expose_input("detected", "gate.detected", default=1.0,
                   description="1: hand found on the frame F comes from, 0: lost")
    learners = [f"{r}_{c}.learn" for r in ("fl", "al", "wl") for c in ("E", "F")]
    d.connect("gate.gate", *learners, *(("fll.learn",) if fast else ()))
    if fast:
        d.connect("gate.trust", "fll.trust")
    if pending:
        d.connect("gate.trust", "fl_E.trust", "fl_F.trust")


def _wire_side(d: Diagram, c: str, cellname: str, entrainment: str) -> None:
    """Cell ``cellname``'s loop through its rules (side ``c``), pattern formation and
    motoneuron, and the loop's estimate into its σs rule."""
    d.connect(f"{cellname}.V", f"fl_{c}.V", f"al_{c}.V", f"pf_{c}.V")
    d.connect(f"{cellname}.y", f"fl_{c}.y")
    d.connect(f"wl_{c}.eps", f"{cellname}.eps", f"fl_{c}.eps")
    d.connect(f"fl_{c}.sigma_s", f"{cellname}.sigma_s")
    d.connect(f"al_{c}.A_f", f"{cellname}.A_f")
    if entrainment != "paper":
        for port in ("omega", "domega", "gate") + (("quality",) if entrainment == "robust"
                                                   else ()):
            d.connect(f"fll.{port}", f"fl_{c}.{port}")
    d.connect(f"pf_{c}.PF", f"mn_{c}.PF")
    d.connect(f"mn_{c}.MN", f"out.MN_{c}")


def close_joint_loop(d: Diagram, cpg: str, cmd: str, command_to: str | None,
                     position_from: str) -> None:
    """Wire one joint of Fig. 2 in ``d``: the CPG's ``offset`` into the joint command ``cmd``
    (a :class:`~cpgblocks.blocks.output.JointCommand`), its ``cmd`` into ``command_to`` (a servo
    or robot input; None leaves the loop open there) and the measured position
    ``position_from`` back into the CPG's SN (``pos_mes``, eq. 4)."""
    d.connect(f"{cpg}.offset", f"{cmd}.offset")
    if command_to is not None:
        d.connect(f"{cmd}.cmd", command_to)
    d.connect(position_from, f"{cpg}.pos_mes")


def sigma_range(values: dict) -> tuple[float, float]:
    """The robust mode's bounds of σs: σs*(f) at the ends of :data:`F_RANGE_HZ` (for ``values``'
    τm, τs, σf)."""
    return tuple(values["tau_m"] * values["tau_s"] * (2 * math.pi * f) ** 2 - 1.0
                 + values["sigma_f"] for f in F_RANGE_HZ)


def omega_for(values: dict) -> float:
    """The cell's linearised angular frequency (rad/s) at the start value σs0 of ``values``."""
    q = 1.0 + values["sigma_s0"] - values["sigma_f"]
    return math.sqrt(max(q, 1e-3) / (values["tau_m"] * values["tau_s"]))
JointCPG = joint_cpg
