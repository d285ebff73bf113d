"""Estimate of the input's frequency for the fast entrainment mode (docs/model.md §10).

:class:`FrequencyLockedLoop` is a second-order generalised integrator with a frequency-locked
loop (SOGI-FLL; Rodríguez et al., "Multiresonant frequency-locked loop for grid synchronization
of power converters under distorted grid conditions", IEEE Trans. Ind. Electron. 58(1), 2011):
a resonator tuned to its own estimate ω̂ band-passes the normalised input and makes its
quadrature; the loop moves ω̂ until the resonator's error is orthogonal to the quadrature.
With the loop gain normalised by the tracked power, its linearised frequency dynamics are first
order, whatever the input amplitude: the loop is a first-order lag of the instantaneous
frequency of the resonator's phasor (v, −q), whose rate is ω̂ (1 − k (u − v) q/(v² + q²)).
"""

from __future__ import annotations

import math

import sympy as sp

from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock
from cpgblocks.core.functions import fmax2, fmin2

#: Start of ω̂ (rad/s): the intrinsic frequency of the cell at σs = 10, 0.455 Hz
#: (docs/model.md §2.12).
OMEGA0 = math.sqrt(10.0 / (0.35 * 3.5))
#: Time constant (s) of the approach to the floor of ω̂ (stable for RK4 at dt = 10 ms).
FLOOR_TAU = 0.05
#: Fall time (s) of the trust in the input's own phasor on a lost frame (docs/model.md §10).
PHASE_FALL_TAU = 0.01


class FrequencyLockedLoop(SymbolicBlock):
    """SOGI frequency-locked loop: ω̂ follows the frequency of ``u`` within about 2 cycles::

        dv/dt = ω̂ (k (u − v) − q)                        (band-passed input, in phase)
        dq/dt = ω̂ v                                       (its quadrature)
        dc/dt = ω̂/2π · (g − c),  g = P/(P + a_min²),  P = v² + q²
        dω̂/dt = −γ k ω̂² (u − v) q · h · c^n_c / max(P, a_min²),  h = u²/(u² + a_min²)

    The loop rate Γ = γ ω̂ scales with the frequency, so a step settles in a fixed number of
    cycles and the loop stays inside the resonator's bandwidth k ω̂/2 at every frequency
    (a fixed Γ = 3/s oscillates at 0.3 Hz). The confidence ``c`` (the gate averaged over about
    one cycle) keeps ω̂ still while the resonator fills after a start, when its quadrature still
    carries the start-up offset; ``h`` stops the loop the instant the input stops (the
    resonator's own free decay, at 0.71 ω̂ for k = √2, would pull ω̂ down while it rings out).
    Guards: ``hold`` (P < a_min²: the loop gain falls with P), ``omega_floor`` (the decrease of
    ω̂ is limited to (ω̂ − omega_min)/50 ms, so it never crosses omega_min). Outputs ``omega``
    (rad/s), its rate ``domega`` and the gate ``gate`` g (≈ 1 while the input moves, 0 still).
    """

    params = (
        Param("k", math.sqrt(2.0), "1", (0.05, 10.0), "damping of the resonator (√2: ζ = 0.71)"),
        Param("gamma", 1.0, "1", (0.0, 10.0), "rate of the frequency loop per rad: Γ = γ ω̂"),
        Param("n_c", 1.0, "1", (0.0, 8.0), "exponent of the confidence"),
        Param("a_min", 0.1, "1", (1e-6, 10.0), "input amplitude below which ω̂ holds"),
        Param("omega_min", 0.2 * math.pi, "rad/s", (1e-3, 100.0), "floor of ω̂ (0.1 Hz)"),
    )
    states = (
        State("v", 0.0, "1", "band-passed input"),
        State("q", 0.0, "1", "quadrature of the band-passed input"),
        State("omega", OMEGA0, "rad/s", "estimated angular frequency ω̂"),
        State("c", 0.0, "1", "confidence: the gate averaged over about one cycle"),
    )
    inputs = (Port("u", description="normalised input F"),)
    outputs = (
        Port("omega", unit="rad/s", description="estimated angular frequency ω̂"),
        Port("domega", unit="rad/s2", description="dω̂/dt"),
        Port("gate", description="(v² + q²)/(v² + q² + a_min²): 1 moving, 0 still"),
    )

    def equations(self, s):
        return self.loop(s, trust=1, learn=1)

    def loop(self, s, trust, learn) -> Equations:
        """The equations with the residual u − v weighted by ``trust`` and the rates of ω̂ and
        c by ``learn`` (1 and 1 here: the expressions are those of the loop without a gate;
        :class:`GatedFrequencyLockedLoop` passes its inputs)."""
        p, x, u = s.p, s.x, s.u
        w = fmax2(x.omega, p.omega_min)
        err = trust * (u.u - x.v)
        power = x.v**2 + x.q**2
        # u²/(u² + a_min²) stops the loop the instant the input stops: the resonator's own free
        # decay (at 0.71 ω̂ for k = √2) would otherwise pull ω̂ down as it rings out.
        present = u.u**2 / (u.u**2 + p.a_min**2)
        gate = power / (power + p.a_min**2)
        dw = (-p.gamma * p.k * w**2 * err * x.q * present * x.c**p.n_c * learn
              / fmax2(power, p.a_min**2))
        # The decrease is limited as in eq. (8)'s floor: ω̂ approaches omega_min no faster
        # than a lag of FLOOR_TAU and never crosses it.
        limit = (p.omega_min - x.omega) / FLOOR_TAU
        dw_floored = fmax2(dw, limit)
        return Equations(
            der={"v": w * (p.k * err - x.q), "q": w * x.v, "omega": dw_floored,
                 "c": learn * w / (2 * sp.pi) * (gate - x.c)},
            out={"omega": x.omega, "domega": dw_floored, "gate": gate},
            guards={"hold": power < p.a_min**2, "omega_floor": dw < limit},
        )


#: The learning gate's outputs as the loops read them (:class:`LearningGate`).
_TRUST = Port("trust", description="1 on detected frames, 0 on lost ones")
_LEARN = Port("learn", description="learning gate: 1 learn, 0 hold")


class GatedFrequencyLockedLoop(FrequencyLockedLoop):
    """The fast mode's frequency-locked loop, paused on lost frames (docs/model.md §10).

    :class:`FrequencyLockedLoop` with its residual u − v times ``trust`` and the rates of ω̂ and
    c times ``learn``::

        e = trust · (u − v),   dv/dt = ω̂ (k e − q),   dq/dt = ω̂ v
        dc/dt = learn · ω̂/2π · (g − c)
        dω̂/dt = −γ k ω̂² e q · h · c^n_c · learn / max(P, a_min²)   (floored as the loop's)

    On a lost frame (trust = learn = 0) ω̂ and c hold and the resonator runs on as an
    oscillator at ω̂, predicting the motion, as in :class:`HarmonicFrequencyLockedLoop`; with
    trust = learn = 1 it is the loop without a gate, to the bit.
    """

    inputs = FrequencyLockedLoop.inputs + (_TRUST, _LEARN)

    def equations(self, s):
        return self.loop(s, s.u.trust, s.u.learn)


#: Harmonics of the estimate that :class:`HarmonicFrequencyLockedLoop` models beside the
#: fundamental (each by a resonator of its own, so that at lock none of them reaches the loop).
HARMONICS = (2, 3)


class LearningGate(SymbolicBlock):
    """When the fast mode (and the paper mode's options) may learn (docs/model.md §10)::

        dz/dt = d (1 − z)/τ_back − (1 − d) z/τ_lost,   d = detected clipped to [0, 1]
        dw/dt = (u − w)/τ_d,   u̇ ≈ (u − w)/τ_d,   ds/dt = (u̇² − s)/τ_ms
        m = u̇²/(u̇² + v_still² + k_still·s)
        trust = z²,   gate = (1 − pause + pause·z²) · (1 − still + still·m)

    ``trust`` falls within a few τ_lost of a lost frame and comes back over τ_back once frames
    are detected again (longer than the 5 Hz low-pass's settling after the held frame), so a
    held value never reaches the learning rules. ``m`` is 1 while the input moves faster than
    the threshold √(v_still² + k_still·s) (normalised units per second; s is the mean square of
    the rate over τ_ms, so the threshold follows how fast the hand was moving) and 0 when the
    hand is held still, wherever it is held: at a peak of a sine it dips for a small part of
    the cycle only (|cos| below √(v_still²/(2πfA)² + k_still/2)), and right after a stop the
    threshold is still the motion's, so the tail of the low-passed jump falls below it sooner.
    ``pause``/``still`` (0 or 1) switch each factor; ``LearningGate(relative=False)`` has no s
    (threshold v_still alone), for the modes that never hold a still hand. Guards: ``lost``
    (d < 1/2), ``still`` (u̇² < v_still² + k_still·s).
    """

    params = (
        Param("tau_lost", 0.02, "s", (1e-3, 10.0), "fall time of the trust on a lost frame"),
        Param("tau_back", 0.1, "s", (1e-3, 10.0), "recovery time of the trust"),
        Param("tau_d", 0.04, "s", (1e-3, 10.0), "time constant of the input's rate estimate"),
        Param("v_still", 0.05, "1/s", (1e-6, 100.0), "input rate below which the hand is still"),
        Param("pause", 1.0, "1", (0.0, 1.0), "1: pause on lost frames"),
        Param("still", 1.0, "1", (0.0, 1.0), "1: hold while the hand is still"),
    )
    states = (
        State("z", 1.0, "1", "trust in the current frame (1 detected, 0 lost)"),
        State("w", 0.0, "1", "input lagged by τ_d (its rate is (u − w)/τ_d)"),
    )
    inputs = (Port("u", description="normalised input F"),
              Port("detected", description="1: the hand was found on the held frame, 0: lost"))
    outputs = (Port("gate", description="learning gate: 1 learn, 0 hold"),
               Port("trust", description="z²: 1 on detected frames, 0 on lost ones"))

    def __init__(self, relative: bool = True):
        # without a still hold to make (the fast mode, pause_when_lost alone) the gate needs
        # no mean square rate: relative=False leaves v_still alone, without the state s
        self.relative = bool(relative)
        if self.relative:
            self.params = type(self).params + (
                Param("k_still", 0.003, "1", (0.0, 10.0),
                      "weight of the mean square rate in the still threshold"),
                Param("tau_ms", 5.0, "s", (1e-3, 1e3), "averaging time of the mean square rate"),
            )
            self.states = type(self).states + (
                State("s", 0.0, "1/s2", "mean square of the input's rate over τ_ms"),)

    def equations(self, s):
        p, x, u = s.p, s.x, s.u
        d = fmin2(fmax2(u.detected, 0), 1)
        rate = (u.u - x.w) / p.tau_d
        threshold = p.v_still**2 + (p.k_still * x.s if self.relative else 0)
        moving = rate**2 / (rate**2 + threshold)
        trust = x.z**2
        gate = (1 - p.pause + p.pause * trust) * (1 - p.still + p.still * moving)
        der = {"z": d * (1 - x.z) / p.tau_back - (1 - d) * x.z / p.tau_lost,
               "w": (u.u - x.w) / p.tau_d}
        if self.relative:
            der["s"] = (rate**2 - x.s) / p.tau_ms
        return Equations(der=der, out={"gate": gate, "trust": trust},
                         guards={"lost": d < 0.5, "still": rate**2 < threshold})


class HarmonicFrequencyLockedLoop(SymbolicBlock):
    """Multi-resonant frequency-locked loop with offset rejection (MSOGI-FLL; Rodríguez et al.
    2011, the reference of :class:`FrequencyLockedLoop`), bounded (docs/model.md §10)::

        r = trust z_h² · (u − b − v1 − v2 − v3 − m vh)        (residual; 0 on lost frames)
        dv_n/dt = n ŵ (k_n r − q_n),  dq_n/dt = n ŵ v_n        (n = 1, 2, 3; k_1 = k_m, k_h)
        dvh/dt = ŵ/2 (k_sub eh − qh),  dqh/dt = ŵ/2 vh         (detector at ŵ/2)
        eh = trust z_h² · (u − b − v1 − v2 − v3 − vh),  Ph = vh² + qh²
        dsh/dt = ŵ/(2π n_sub) (c⁴ Ph²/(Ph² + (θ_sub P)²) − sh),  m = sh²
        k_m = k − (k − k_sub_mode) m                           (sub-harmonic mode)
        u̇ = (u − w_u)/τ_r,  ẏ = (y − w_y)/τ_r,  y = b + v1 + v2 + v3 + m vh   (dw/dt = u̇, ẏ)
        η = ẏ²/(ẏ² + λ_h u̇² + κ_h ŵ² P),  dz_h/dt = (1 − η)(1 − z_h)/τ_hb − η β z_h/τ_hl
        db/dt = k_dc ŵ r                                         (the offset)
        dc/dt = ŵ/2π (g − c),  dc_l/dt = k ŵ/2 (g − c_l),  g = P/(P + a_min²),  P = v1² + q1²
        dE/dt = ŵ/π (r² − E),  β = P/(P + ρ E)                   (quality of the estimate)
        raw = −γ k_m ŵ² r q1 · learn · c_l^n_c · P/(P + ρ_r r²) / max(P, a_min²)
              + γ_a ŵ² max(e_a − δ_a, 0) · learn · c_l                (acquisition aid)
        e_φ = (ẋ² − x ẍ)/(ŵ² x² + ẋ² + 10⁻⁶ ŵ²) − 1,  x = w_p − b,  ẋ = (w_u − w_p)/τ_φ
        ẍ = (u̇ − ẋ)/τ_φ,  dw_p/dt = ẋ,  ds_p/dt = ŵ (x² − s_p)      (the input's own phasor)
        dz_p/dt = min(t_l − z_p, 0)/0.01 s + max(t_l − z_p, 0)/τ_φb,  t_l = trust z_h²
        e_i = c (−k_m r q1/max(P, a_min²)) + (1 − c) e_φ
        de_a/dt = learn · z_p (c + (1 − c) s_p²/(s_p² + s_φ²)) · ŵ (max(e_i, e_0) − e_a)
        de_q/dt = learn · k_q ŵ (e_a − e_q)
        a = c_l · min(max((e_q − θ_q)/δ_q, 0), 1),  quality = β + (1 − β) a
        dω̂/dt = min(max(R tanh(raw/R), (ω_min − ω̂)/τ_f), (ω_max − ω̂)/τ_f)
        ŵ = min(max(ω̂, ω_min), ω_max),  R = 2π rate_max

    Each harmonic resonator is fed the input minus the others' estimates and the offset, so at
    lock on a periodic input the 2nd and 3rd harmonics and the offset are each taken out by
    their own integrator and do not reach the loop (exactly, in steady state); higher harmonics
    pass the fundamental's band-pass at |k n/(n² − 1 + j k n)|. Where a component at ŵ/2
    persists (ω̂ sits on the dominant harmonic of a weaker fundamental), the sub-harmonic mode
    m narrows the fundamental's band and takes that component out. On a lost frame (trust 0) the
    residual is not used: the resonators run on as oscillators at ŵ, predicting the motion; the
    loop notices a held frame from the input itself too (z_h falls where the input stops while
    its model moves on, and the model explained the input: β), for a camera without ``detected``.
    The loop's error averaged, e_a, is ω/ŵ − 1 on a sine at ω: past its dead band (ω̂ far below
    the input) it pulls ω̂ up without the clipped peaks of the instantaneous error; until the
    confidence c has risen it reads the turning rate of the input's own phasor instead of the
    resonator's, whose start-up transient can stall it. The rate
    R tanh(raw/R) is at most rate_max Hz/s; ω̂ stays in [ω_min, ω_max] (approached no faster
    than a lag of τ_f = FLOOR_TAU). Guards: ``hold`` (P < a_min²), ``rate_limit``
    (|raw| > R), ``omega_floor``, ``omega_ceiling``.
    """

    params = (
        Param("k", math.sqrt(2.0), "1", (0.05, 10.0), "damping of the fundamental's resonator"),
        Param("k_h", 0.2, "1", (0.0, 10.0), "damping of the harmonics' resonators"),
        Param("k_dc", 0.2, "1", (0.0, 10.0), "rate of the offset integrator per rad"),
        Param("gamma", 0.35, "1", (0.0, 10.0), "rate of the frequency loop per rad: Γ = γ ω̂"),
        Param("n_c", 1.0, "1", (0.0, 8.0), "exponent of the start-up confidence"),
        Param("a_min", 0.1, "1", (1e-6, 10.0), "input amplitude below which ω̂ holds"),
        Param("rho", 32.0, "1", (0.0, 1e6), "weight ρ of the residual power in the quality"),
        Param("rho_r", 9.0, "1", (0.0, 1e6), "weight ρ_r of the instantaneous residual (0: off)"),
        Param("rate_max", 1.3, "Hz/s", (1e-3, 100.0), "largest rate of the estimate"),
        Param("omega_min", 0.2 * math.pi, "rad/s", (1e-3, 100.0), "floor of ω̂ (0.1 Hz)"),
        Param("gamma_a", 6.0, "1", (0.0, 100.0), "gain γ_a of the acquisition aid"),
        Param("delta_a", 0.3, "1", (0.0, 10.0), "dead band δ_a of the acquisition aid"),
        Param("e_floor", -3.0, "1", (-100.0, 0.0), "floor e_0 of the error the aid averages"),
        Param("theta_q", 0.38, "1", (0.0, 10.0), "e_q above which an acquisition is trusted"),
        Param("delta_q", 0.05, "1", (1e-3, 10.0), "width δ_q of that trust's ramp"),
        Param("k_q", 0.3, "1", (1e-3, 10.0), "rate of the average e_q per rad"),
        Param("k_l", 0.5, "1", (1e-3, 10.0), "rate per rad at which the trust lets go"),
        Param("omega_max", 6.0 * math.pi, "rad/s", (1e-2, 1000.0), "ceiling of ω̂ (3 Hz)"),
        Param("k_sub", 0.4, "1", (0.0, 10.0), "damping of the detector at ŵ/2 (0: no mode)"),
        Param("theta_sub", 1 / 64, "1", (1e-6, 10.0),
              "power at ŵ/2, relative to P, above which the sub-harmonic mode engages"),
        Param("n_sub", 5.0, "1", (0.1, 100.0), "persistence of the mode, in cycles of ŵ"),
        Param("k_sub_mode", 0.4, "1", (0.05, 10.0),
              "damping of the fundamental's resonator in the sub-harmonic mode"),
        Param("held", 1.0, "1", (0.0, 1.0), "1: notice held frames from the input"),
        Param("lambda_held", 400.0, "1", (0.0, 1e6),
              "weight λ_h of the input's rate against the model's in the held-frame test"),
        Param("kappa_held", 0.5, "1", (0.0, 1e6),
              "weight κ_h of the model's speed ŵ²P: no test near the model's turning points"),
        Param("tau_rate", 0.04, "s", (1e-3, 10.0), "time constant τ_r of the rate estimates"),
        Param("tau_held", 0.02, "s", (1e-3, 10.0), "fall time τ_hl of z_h on a held frame"),
        Param("tau_held_back", 0.2, "s", (1e-3, 10.0), "recovery time τ_hb of z_h"),
        Param("tau_phase", 0.1, "s", (1e-3, 10.0),
              "second lag τ_φ of the input, whose phasor the aid reads during the start-up"),
        Param("msq_phase", 0.05, "1", (1e-6, 10.0),
              "mean square s_φ of the lagged input at which its phasor counts half"),
        Param("tau_phase_back", 0.08, "s", (1e-3, 10.0),
              "recovery time τ_φb of the trust in that phasor after a lost frame"),
    )
    states = (
        State("v", 0.0, "1", "fundamental, band-passed"),
        State("q", 0.0, "1", "quadrature of the fundamental"),
        State("v2", 0.0, "1", "second harmonic"),
        State("q2", 0.0, "1", "quadrature of the second harmonic"),
        State("v3", 0.0, "1", "third harmonic"),
        State("q3", 0.0, "1", "quadrature of the third harmonic"),
        State("vh", 0.0, "1", "component at half the estimate (detector)"),
        State("qh", 0.0, "1", "quadrature of the component at half the estimate"),
        State("sh", 0.0, "1", "sub-harmonic mode, before its square m = sh²"),
        State("b", 0.0, "1", "offset of the input"),
        State("omega", OMEGA0, "rad/s", "estimated angular frequency ω̂ of the fundamental"),
        State("c", 0.0, "1", "start-up confidence of the harmonics: the gate over about a cycle"),
        State("c_loop", 0.0, "1", "start-up confidence of the loop: the gate at the rate k ω̂/2"),
        State("E", 0.0, "1", "residual power averaged over about half a cycle"),
        State("e_a", 0.0, "1", "the loop's error −k_m r q/P, floored at e_0, averaged at ŵ"),
        State("e_q", 0.0, "1", "e_a averaged again, at the rate k_q ŵ"),
        State("a_l", 0.0, "1", "the acquisition trust, letting go at the rate k_l ŵ"),
        State("w_u", 0.0, "1", "the input, lagged by τ_r (its rate: (u − w_u)/τ_r)"),
        State("w_y", 0.0, "1", "the model's estimate of the input, lagged by τ_r"),
        State("z_h", 1.0, "1", "trust in the input's own frames: 0 on a held one"),
        State("w_p", 0.0, "1", "the input lagged by τ_r and again by τ_φ: its phasor's position"),
        State("s_p", 0.0, "1", "mean square of w_p − b, at the rate ŵ"),
        State("z_p", 1.0, "1", "trust in the input's phasor: 0 on a lost frame, back over τ_φb"),
    )
    inputs = (Port("u", description="normalised input F"), _TRUST, _LEARN)
    outputs = (
        Port("omega", unit="rad/s", description="estimated angular frequency ω̂"),
        Port("domega", unit="rad/s2", description="dω̂/dt"),
        Port("gate", description="P/(P + a_min²): 1 moving, 0 still"),
        Port("quality", description="β + (1 − β) a: 1 explained input or acquiring, 0 noise"),
    )

    @staticmethod
    def _held_frames(p, x, w, power, mode, rate_u, quality):
        """Derivatives of the held-frame test: w_y and z_h.

        A held frame without ``detected``: the input stops (its rate u̇ → 0 through the 5 Hz
        filter) while the model it fitted moves on at ŵ√P; the same lag τ_r on both keeps them
        in phase. Only where the model explained the input (β), so an acquisition, whose rates
        differ for other reasons, is never taken for a held frame (§10)."""
        model = x.b + x.v + x.v2 + x.v3 + mode * x.vh
        rate_y = (model - x.w_y) / p.tau_rate
        stall = p.held * rate_y**2 / (rate_y**2 + p.lambda_held * rate_u**2
                                     + p.kappa_held * w**2 * power + 1e-12)
        return {"w_y": rate_y,
                "z_h": ((1 - stall) * (1 - x.z_h) / p.tau_held_back
                        - stall * quality * x.z_h / p.tau_held)}

    @staticmethod
    def _input_phasor(p, x, w, rate_u, trust):
        """The input's own phasor: its turning error e_φ, its strength and the derivatives of
        w_p, s_p, z_p.

        During the start-up the resonator's free response at ŵ is as large as its forced one,
        their sum passes near the origin and its phasor does not wind once per input cycle.
        The input's own phasor (w_p − b, ẇ_p/ŵ), whose turning rate relative to ŵ also
        averages ω/ŵ − 1, has no such transient; it counts where the input is strong enough
        (s_p) and not just after a lost frame (z_p), whose catch-up would look like a burst of
        speed (§10)."""
        pos = x.w_p - x.b
        vel = (x.w_u - x.w_p) / p.tau_phase
        acc = (rate_u - vel) / p.tau_phase
        err_phase = (vel**2 - pos * acc) / (w**2 * pos**2 + vel**2 + 1e-6 * w**2) - 1
        strong = x.s_p**2 / (x.s_p**2 + p.msq_phase**2)
        return err_phase, strong, {
            "w_p": vel, "s_p": w * (pos**2 - x.s_p),
            "z_p": (fmin2(trust - x.z_p, 0) / PHASE_FALL_TAU
                    + fmax2(trust - x.z_p, 0) / p.tau_phase_back)}

    def equations(self, s):
        p, x, u = s.p, s.x, s.u
        w = fmin2(fmax2(x.omega, p.omega_min), p.omega_max)
        power = x.v**2 + x.q**2
        # The sub-harmonic mode: a resonator at ŵ/2 on what the others leave. Where it holds,
        # for several cycles, more than θ_sub of the fundamental's power, ω̂ sits on the
        # dominant harmonic of a weaker fundamental, whose pull through the wide band holds ω̂
        # between the two: the mode narrows the band and takes that component out (§10).
        rest = u.u - x.b - x.v - x.v2 - x.v3
        trust = u.trust * x.z_h**2
        p_half = x.vh**2 + x.qh**2
        sub = x.c**4 * p_half**2 / (p_half**2 + (p.theta_sub * power)**2 + 1e-24)
        mode = x.sh**2
        kk = p.k - (p.k - p.k_sub_mode) * mode
        r = trust * (rest - mode * x.vh)
        # A harmonic's resonator takes only a component weaker than the fundamental: where it
        # is stronger (a sub-multiple ω̂ = f/n), it lets go and the loop moves to that component.
        # They also wait about a cycle for their start-up confidence c (c⁴): while the loop
        # acquires from below, a harmonic's resonator at n ω̂ would otherwise catch the input.
        h2 = x.c**4 * power / (power + 4 * (x.v2**2 + x.q2**2) + 1e-12)
        h3 = x.c**4 * power / (power + 4 * (x.v3**2 + x.q3**2) + 1e-12)
        gate = power / (power + p.a_min**2)
        quality = power / (power + p.rho * x.E + 1e-12)
        # An input that suddenly leaves the model (a stop, a held frame) holds the loop at once.
        fits = power / (power + p.rho_r * r**2 + 1e-12)
        rate_u = (u.u - x.w_u) / p.tau_rate
        held = self._held_frames(p, x, w, power, mode, rate_u, quality)
        raw = (-p.gamma * kk * w**2 * r * x.q * u.learn * fits * x.c_loop**p.n_c
               / fmax2(power, p.a_min**2))
        # Acquisition aid: the loop's error averaged, e_a, is ω/ŵ − 1 on a sine at ω off-tune
        # (the phasor winds once per input cycle), unbounded where the instantaneous error's
        # peaks are clipped by the rate limit; past a dead band (ω̂ well below the input) it
        # pulls ω̂ up at a rate that grows with the distance, not only with ŵ².
        # The aid and the trust look only for ω̂ below the input; the floor e_0 cuts the bursts
        # far below 0 (a phasor turning backwards) that would only hold them off, and lies
        # below −1 so that the input's phasor, which noise turns back and forth at slow zero
        # crossings, is not biased upwards (§10).
        err = -kk * r * x.q / fmax2(power, p.a_min**2)
        # Until the confidence c has risen the aid reads the input's own phasor instead (§10).
        err_phase, strong, phasor = self._input_phasor(p, x, w, rate_u, trust)
        err_mix = x.c * err + (1 - x.c) * err_phase
        weight = x.z_p * (x.c + (1 - x.c) * strong)
        raw = raw + p.gamma_a * w**2 * fmax2(x.e_a - p.delta_a, 0) * u.learn * x.c_loop
        # While ω̂ is known to be below the input (e_q, the aid's error averaged again so that a
        # held frame's burst does not count), σs may follow σs*(ω̂) from below before the
        # residual, and with it β, has gone: the output quality is β raised by that trust.
        # It lets go over about 1/(k_l ŵ) once ω̂ is near (a_l), while β catches up.
        cond = x.c_loop * fmin2(fmax2((x.e_q - p.theta_q) / p.delta_q, 0), 1)
        acquiring = fmax2(cond, x.a_l)
        trusted = quality + (1 - quality) * acquiring
        big = 2 * sp.pi * p.rate_max
        limited = big * sp.tanh(raw / big)
        low = (p.omega_min - x.omega) / FLOOR_TAU
        high = (p.omega_max - x.omega) / FLOOR_TAU
        dw = fmin2(fmax2(limited, low), high)
        return Equations(
            der={"v": w * (kk * r - x.q), "q": w * x.v,
                 "v2": 2 * w * (p.k_h * (h2 * r - (1 - h2) * x.v2) - x.q2), "q2": 2 * w * x.v2,
                 "v3": 3 * w * (p.k_h * (h3 * r - (1 - h3) * x.v3) - x.q3), "q3": 3 * w * x.v3,
                 "vh": w / 2 * (p.k_sub * trust * (rest - x.vh) - x.qh), "qh": w / 2 * x.vh,
                 "sh": w / (2 * sp.pi * p.n_sub) * (sub - x.sh),
                 "b": p.k_dc * w * r, "omega": dw,
                 # The loop's confidence rises as fast as the resonator's start-up transient
                 # decays (k ŵ/2); the harmonics keep waiting about a cycle (c). E is averaged
                 # over half a cycle, so that β recovers soon after the residual has gone.
                 "c": w / (2 * sp.pi) * (gate - x.c), "c_loop": p.k * w / 2 * (gate - x.c_loop),
                 "E": w / sp.pi * (r**2 - x.E),
                 "e_a": u.learn * weight * w * (fmax2(err_mix, p.e_floor) - x.e_a),
                 "e_q": u.learn * p.k_q * w * (x.e_a - x.e_q),
                 "a_l": u.learn * p.k_l * w * (cond - x.a_l),
                 "w_u": rate_u, **held, **phasor},
            out={"omega": x.omega, "domega": dw, "gate": gate, "quality": trusted},
            guards={"hold": power < p.a_min**2, "rate_limit": raw**2 > big**2,
                    "omega_floor": limited < low, "omega_ceiling": limited > high},
        )
