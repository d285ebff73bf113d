"""Hebbian plasticity of the RS cells (Jouaiti & Hénaff 2019, §III-B): eqs. (7), (8), (9).

Each rule is a block with one state (σs, A_f or ε) whose output drives the matching input of an
:class:`~cpgblocks.blocks.neurons.RSCell`. ``F`` is the forcing the cell actually receives
(after the input split: −F for the extensor, +F for the flexor). The rules that need the cell's
constants (τm, τs, σf) carry them as their own parameters; :func:`cpgblocks.controllers.joint_cpg`
sets them from one value so that they cannot disagree with the cell.
"""

from __future__ import annotations

import math

import sympy as sp

from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock
from cpgblocks.core.errors import check_choice
from cpgblocks.core.functions import fmax2, fmin2

#: Forms of the gate of eq. (9): ``"authors"`` uses tanh(|ξF|) (the authors' code),
#: ``"printed"`` uses tanh²(ξF) (the PDF). docs/model.md §2.5.
EPS_GATES = ("authors", "printed")


class FrequencyLearning(SymbolicBlock):
    """Frequency learning, eq. (7) in its corrected form (docs/model.md §2.1)::

        dσs/dt = sign · 2 ε F √(τm τs (1 + σs − σf)) · y / √(V² + y²)

    The printed fraction has no division by y; this is the adaptive-frequency rule of Righetti,
    Buchli & Ijspeert (2006) written for σs, since ω = √((1 + σs − σf)/(τm τs)) gives
    dσs/dt = 2 ω τm τs dω/dt and dω/dt = +ε F y / r. ``sign`` is +1; −1 is the sign regression
    the tests guard against (σs then runs away from the input frequency).

    Guards (docs/model.md §2.7), each reported by the simulation:

    * ``r_floor``: r = √(V² + y²) is replaced by max(r, r_min) (0/0 at rest);
    * ``sqrt_floor``: 1 + σs − σf is replaced by max(1 + σs − σf, q_min), so the root stays
      real and σs can leave the boundary again (at exactly 0 it would be absorbing).
    """

    params = (
        Param("tau_m", 0.35, "s", (1e-4, 100.0), "membrane time constant τm (as the cell)"),
        Param("tau_s", 3.5, "s", (1e-4, 1000.0), "slow time constant τs (as the cell)"),
        Param("sigma_f", 1.0, "1", (0.0, 100.0), "fast conductance σf (as the cell)"),
        Param("sign", 1.0, "1", (-1.0, 1.0), "sign of the rule: +1 correct, −1 regression"),
        Param("r_min", 1e-6, "1", (1e-12, 1.0), "floor of r = √(V² + y²)"),
        Param("q_min", 1e-3, "1", (1e-12, 10.0), "floor of 1 + σs − σf under the root"),
    )
    states = (State("sigma_s", 10.0, "1", "slow conductance σs (f0 ≈ 0.455 Hz at 10)"),)
    inputs = (
        Port("F", description="forcing received by the cell (after the split)"),
        Port("V", description="cell's membrane potential"),
        Port("y", description="cell's slow variable"),
        Port("eps", description="input weight ε"),
    )
    outputs = (Port("sigma_s", description="learned σs"),)

    def equations(self, s):
        p, x, u = s.p, s.x, s.u
        r = sp.sqrt(u.V**2 + u.y**2)
        q = 1 + x.sigma_s - p.sigma_f
        d = (p.sign * 2 * u.eps * u.F * sp.sqrt(p.tau_m * p.tau_s * fmax2(q, p.q_min))
             * u.y / fmax2(r, p.r_min))
        return Equations(
            der={"sigma_s": d},
            out={"sigma_s": x.sigma_s},
            guards={"r_floor": r < p.r_min, "sqrt_floor": q < p.q_min},
        )


class AmplitudeLearning(SymbolicBlock):
    """Amplitude learning, eq. (8) as printed::

        dA_f/dt = −μ ((ν σf V / A_f)² − F²)

    ν is not given in the paper; the authors' code uses ν = 20 (docs/model.md §2.5). With
    μ = 5·10⁻⁶ the rule moves A_f by a few % at most in a 30 s interaction (docs/model.md §2.10).

    Guard ``A_f_floor`` (docs/model.md §2.7): the division uses max(A_f, A_min), and the decrease is
    limited to ``(A_f − A_min)/tau_floor``: A_f then approaches A_min no faster than a
    first-order lag of ``tau_floor`` (50 ms, stable for RK4 at dt = 10 ms) and never crosses
    it, however large (ν σf V / A_f)² gets. The guard counts the steps where the limit acts.
    The cell floors A_f again (its own ``A_f_floor`` guard).
    """

    params = (
        Param("mu", 5e-6, "1/s", (0.0, 10.0), "learning step μ"),
        Param("nu", 20.0, "1", (0.0, 1e6), "scaling factor ν (authors' code: 20)"),
        Param("sigma_f", 1.0, "1", (0.0, 100.0), "fast conductance σf (as the cell)"),
        Param("A_min", 1e-6, "1", (1e-12, 1.0), "floor of A_f"),
        Param("tau_floor", 0.05, "s", (1e-4, 100.0), "time constant of the approach to A_min"),
    )
    states = (State("A_f", 1.0, "1", "amplitude parameter A_f"),)
    inputs = (
        Port("V", description="cell's membrane potential"),
        Port("F", description="forcing received by the cell"),
    )
    outputs = (Port("A_f", description="learned A_f"),)

    def equations(self, s):
        p, x, u = s.p, s.x, s.u
        A = fmax2(x.A_f, p.A_min)
        raw = -p.mu * ((p.nu * p.sigma_f * u.V / A) ** 2 - u.F**2)
        limit = -(x.A_f - p.A_min) / p.tau_floor
        return Equations(der={"A_f": fmax2(raw, limit)}, out={"A_f": x.A_f},
                         guards={"A_f_floor": raw < limit})


class InputWeightLearning(SymbolicBlock):
    """Input-weight learning, eq. (9)::

        dε/dt = λ · g(ξF) · (1 − (ε F)²)

    with the gate g = tanh(|ξF|) (``gate="authors"``, default, the authors' code) or
    g = tanh²(ξF) (``gate="printed"``, the PDF). ξ is not given in the paper; the authors' code
    uses ξ = 100, so g ≈ 1 as soon as |F| > 0.03 and ε then grows at the rate λ until
    (εF)² averages 1: ε normalises the input (docs/model.md §2.5).
    """

    params = (
        Param("lam", 0.02, "1/s", (0.0, 100.0), "learning step λ"),
        Param("xi", 100.0, "1", (0.0, 1e6), "scaling factor ξ (authors' code: 100)"),
    )
    states = (State("eps", 0.02, "1", "input weight ε"),)
    inputs = (Port("F", description="forcing received by the cell"),)
    outputs = (Port("eps", description="learned ε"),)

    def __init__(self, gate: str = "authors"):
        self.gate = check_choice("InputWeightLearning: gate", gate, EPS_GATES)

    def equations(self, s):
        p, x, u = s.p, s.x, s.u
        z = p.xi * u.F
        # |z| as max(z, −z): sympy's Abs of a Min/Max expression can turn into a conjugate.
        g = sp.tanh(fmax2(z, -z)) if self.gate == "authors" else sp.tanh(z) ** 2
        return Equations(der={"eps": p.lam * g * (1 - (x.eps * u.F) ** 2)}, out={"eps": x.eps})


class TrackedFrequencyLearning(FrequencyLearning):
    """Eq. (7) plus a drive toward the σs of the estimated input frequency (fast entrainment,
    docs/model.md §10)::

        dσs/dt = κ · (7) + g · (2 τm τs ω̂ dω̂/dt + (σs*(ω̂) − σs) / τ_track),
        σs*(ω̂) = τm τs ω̂² − 1 + σf

    σs*(ω̂) inverts the cell's linearised frequency ω = √((1 + σs − σf)/(τm τs)). ω̂, dω̂/dt
    and the gate g (1 while the input moves, 0 without it) come from a
    :class:`~cpgblocks.blocks.frequency_estimation.FrequencyLockedLoop`. The first term moves
    σs with σs*(ω̂) as the estimate moves (no lag behind the loop), the second pulls σs onto it
    with the time constant τ_track; eq. (7) is kept for the phase error that remains. Without
    input both terms and eq. (7) vanish: σs holds.
    """

    params = FrequencyLearning.params + (
        Param("tau_track", 0.3, "s", (1e-3, 1e3), "time constant τ_track of the drive to σs*"),
        Param("paper_gain", 0.1, "1", (0.0, 1.0), "weight κ of eq. (7) in the sum"),
    )
    inputs = FrequencyLearning.inputs + (
        Port("omega", unit="rad/s", description="estimated input frequency ω̂"),
        Port("domega", unit="rad/s2", description="dω̂/dt"),
        Port("gate", description="1 while the input moves, 0 without it"),
    )

    def equations(self, s):
        p, x, u = s.p, s.x, s.u
        paper = super().equations(s)
        target = p.tau_m * p.tau_s * u.omega**2 - 1 + p.sigma_f
        drive = u.gate * (2 * p.tau_m * p.tau_s * u.omega * u.domega
                          + (target - x.sigma_s) / p.tau_track)
        return Equations(der={"sigma_s": p.paper_gain * paper.der["sigma_s"] + drive},
                         out=paper.out,
                         guards=paper.guards)


def _sigma_star(f_hz: float, tau_m: float = 0.35, tau_s: float = 3.5, sigma_f: float = 1.0):
    """σs*(f) = τm τs (2πf)² − 1 + σf: the σs whose linearised cell runs at f (§2.1)."""
    return tau_m * tau_s * (2 * math.pi * f_hz) ** 2 - 1 + sigma_f


_LEARN = Port("learn", description="learning gate: 1 learn, 0 hold")
_TRUST = Port("trust", description="z² of the gate: 1 on detected frames, 0 on lost ones")


class _Gated:
    """Mixin for a rule paused by the learning gate ``learn`` (docs/model.md §10): every
    derivative of the rule it precedes times ``learn`` (its outputs and guards unchanged)."""

    def equations(self, s):
        eq = super().equations(s)
        return Equations(der={n: s.u.learn * e for n, e in eq.der.items()}, out=eq.out,
                         guards=eq.guards)


class GatedFrequencyLearning(_Gated, FrequencyLearning):
    """Eq. (7) times the learning gate ``learn`` (the paper mode's option ``pause_when_lost``
    without ``hold_when_still``, docs/model.md §10): dσs/dt = learn · (7)."""

    inputs = FrequencyLearning.inputs + (_LEARN,)


class GatedAmplitudeLearning(_Gated, AmplitudeLearning):
    """Eq. (8) with its floor, times the learning gate: dA_f/dt = learn · (8)."""

    inputs = AmplitudeLearning.inputs + (_LEARN,)


class GatedInputWeightLearning(_Gated, InputWeightLearning):
    """Eq. (9) times the learning gate: dε/dt = learn · (9)."""

    inputs = InputWeightLearning.inputs + (_LEARN,)


class GatedTrackedFrequencyLearning(_Gated, TrackedFrequencyLearning):
    """The fast mode's σs rule times the learning gate (docs/model.md §10):
    dσs/dt = learn · (κ · (7) + g · (2 τm τs ω̂ dω̂/dt + (σs*(ω̂) − σs)/τ_track))."""

    inputs = TrackedFrequencyLearning.inputs + (_LEARN,)


class BlendedFrequencyLearning(FrequencyLearning):
    """The fast mode's σs rule: eq. (7) blended with the loop's drive by the loop's quality β,
    gated, and kept inside [σ_lo, σ_hi] (docs/model.md §10)::

        drive = g (2 τm τs ω̂ dω̂/dt + (σs*(ω̂) − σs)/τ_track),  σs*(ω̂) = τm τs ω̂² − 1 + σf
        dp/dt = (learn · ((1 − β (1 − κ)) · (7) + β · drive) − trust · p)/τ_p
        raw = learn · p
        dσs/dt = min(max(raw, (σ_lo − σs)/τ_b), (σ_hi − σs)/τ_b)

    σs takes its rate through the pending rate p, a lag τ_p of the gated rule: a stop of the
    hand, which the gate sees only once it has passed the camera's low-pass, closes ``learn``
    before most of what the stop did to ω̂ and eq. (7) has reached σs, and the pending part is
    dropped (p falls over τ_p while learn = 0 and trust = 1); on a lost frame (trust = 0) p
    holds. The lag shapes σs's approach to σs* but not its mean delay, which stays τ_track.

    With a clean periodic input (β = 1) this is :class:`TrackedFrequencyLearning`; where the
    loop cannot explain its input (β → 0: noise, held frames) it falls back to eq. (7) at full
    gain, the paper's rule. σ_lo, σ_hi are σs* at the loop's frequency range (0.1 and 3 Hz):
    1 + σs − σf > 0 there, the cell is a resonator or an oscillator throughout, and σs never
    leaves the range (approached no faster than a lag of τ_b). Guards ``sigma_floor``,
    ``sigma_ceiling``.
    """

    params = FrequencyLearning.params + (
        Param("tau_track", 0.4, "s", (1e-3, 1e3), "time constant τ_track of the drive to σs*"),
        Param("paper_gain", 0.1, "1", (0.0, 1.0), "weight κ of eq. (7) at full quality"),
        Param("sigma_lo", _sigma_star(0.1), "1", (-1e3, 1e4), "lower bound σ_lo of σs (0.1 Hz)"),
        Param("sigma_hi", _sigma_star(3.0), "1", (-1e3, 1e4), "upper bound σ_hi of σs (3 Hz)"),
        Param("tau_bound", 0.05, "s", (1e-4, 100.0), "time constant τ_b at the bounds"),
        Param("feedforward", 0.0, "1", (0.0, 1.0), "weight of the feed-forward term"),
        Param("tau_p", 0.2, "s", (1e-3, 10.0), "lag τ_p of the pending rate"),
    )
    states = FrequencyLearning.states + (
        State("p", 0.0, "1/s", "pending rate of σs (dropped on a stop, held on a lost frame)"),
    )
    inputs = TrackedFrequencyLearning.inputs + (
        Port("quality", description="quality β of the estimate"),
        _LEARN,
        _TRUST,
    )

    def equations(self, s):
        p, x, u = s.p, s.x, s.u
        paper = super().equations(s)
        target = p.tau_m * p.tau_s * u.omega**2 - 1 + p.sigma_f
        drive = u.gate * (p.feedforward * 2 * p.tau_m * p.tau_s * u.omega * u.domega
                          + (target - x.sigma_s) / p.tau_track)
        weight = 1 - u.quality * (1 - p.paper_gain)
        pending = u.learn * (weight * paper.der["sigma_s"] + u.quality * drive)
        raw = u.learn * x.p
        low = (p.sigma_lo - x.sigma_s) / p.tau_bound
        high = (p.sigma_hi - x.sigma_s) / p.tau_bound
        return Equations(der={"sigma_s": fmin2(fmax2(raw, low), high),
                              "p": (pending - u.trust * x.p) / p.tau_p}, out=paper.out,
                         guards={**paper.guards, "sigma_floor": raw < low,
                                 "sigma_ceiling": raw > high})


class HeldFrequencyLearning(FrequencyLearning):
    """Eq. (7) through a notch at twice the cell's frequency and a pending rate, then the
    learning gate (the paper mode's option ``hold_when_still``, docs/model.md §10)::

        W = 2 √(max(1 + σs − σf, q_min)/(τm τs))
        da/dt = trust · b,   db/dt = trust · (W² ((7) − a) − (W/Q) b),   n = (7) − b/(Q W)
        dp/dt = trust · (n − p)/τ_p
        dσs/dt = learn · p

    At lock eq. (7) carries a ripple at twice the input frequency; the notch takes it out, so
    that at a stop of the hand σs is not left with the ripple's instantaneous value. The
    pending rate p lags eq. (7) by τ_p: the gate sees a stop only once it has passed the
    camera's low-pass, and what the stop did to eq. (7) before then is still in p, not in σs,
    when ``learn`` closes and σs stops. On a lost frame (trust = 0) the notch and p hold, so
    that the learning resumes where it paused. Only σs is gated (a gate on eq. 7 as well would
    slow the learning by the gate twice wherever frames are lost). Guards as
    :class:`FrequencyLearning`.
    """

    params = FrequencyLearning.params + (
        Param("q_notch", 1.5, "1", (0.05, 100.0), "quality Q of the notch at twice the cell's f"),
        Param("tau_p", 0.2, "s", (1e-3, 10.0), "lag τ_p of the pending rate"),
    )
    states = FrequencyLearning.states + (
        State("a", 0.0, "1/s", "eq. (7) low-passed at W (the notch's state)"),
        State("b", 0.0, "1/s2", "da/dt (the notch's band-pass part is b/(Q W))"),
        State("p", 0.0, "1/s", "pending rate of σs (held on a lost frame)"),
    )
    inputs = FrequencyLearning.inputs + (
        _LEARN,
        _TRUST,
    )

    def equations(self, s):
        p, x, u = s.p, s.x, s.u
        paper = super().equations(s)
        rule = paper.der["sigma_s"]
        w2 = 2 * sp.sqrt(fmax2(1 + x.sigma_s - p.sigma_f, p.q_min) / (p.tau_m * p.tau_s))
        notched = rule - x.b / (p.q_notch * w2)
        return Equations(der={"sigma_s": u.learn * x.p,
                              "a": u.trust * x.b,
                              "b": u.trust * (w2**2 * (rule - x.a) - w2 / p.q_notch * x.b),
                              "p": u.trust * (notched - x.p) / p.tau_p},
                         out=paper.out, guards=paper.guards)
