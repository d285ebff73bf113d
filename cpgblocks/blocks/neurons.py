"""Neuron layers of the CPG (Jouaiti & Hénaff 2019, §III-A): RS rhythm cells, eqs. (1)–(2)."""

from __future__ import annotations

import sympy as sp

from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock
from cpgblocks.core.errors import ParameterError

#: Mutual-inhibition forms of eq. (1): the sigmoid reads the other cell ("authors", as in the
#: authors' published code) or the cell itself ("printed", as the PDF prints it).
INHIBITION_FORMS = ("authors", "printed")


class RSCell(SymbolicBlock):
    """Rowat–Selverston rhythm cell with forcing and mutual inhibition, eqs. (1)–(2).

    dV/dt = y − W·y/(1 + e^(−4·y_s)) + ε·F                                  (1)
    dy/dt = (σf − τm/τs − 1 − σf·tanh²(σf·V/A_f))·y/τm
            − (1 + σs)/(τs·τm)·V + A_f/(τs·τm)·tanh(σf·V/A_f)               (2)

    ``y_s`` is the partner cell's y (``inhibition="authors"``, default) or the cell's own y
    (``"printed"``); see MODEL_NOTES.md point 3. σs, A_f and ε are inputs so that the plasticity
    blocks (7)–(9) can drive them. A_f is floored at ``A_min`` (guard ``A_f_floor``).
    """

    params = (
        Param("tau_m", 0.35, "s", (1e-4, 100.0), "membrane time constant τm"),
        Param("tau_s", 3.5, "s", (1e-4, 1000.0), "slow time constant τs"),
        Param("W", 0.005, "1", (0.0, 10.0), "mutual inhibition weight W"),
        Param("sigma_f", 1.0, "1", (0.0, 100.0), "fast conductance σf (oscillates if > 1+τm/τs)"),
        Param("A_min", 1e-6, "1", (1e-12, 1.0), "floor of A_f, guards the division in (2)"),
    )
    states = (
        State("V", 0.0, "1", "membrane potential"),
        State("y", -0.216, "1", "slow current variable"),
    )
    inputs = (
        Port("F", description="forcing input (already split: −F extensor, +F flexor)"),
        Port("y_other", description="partner cell's y, for the inhibition term"),
        Port("sigma_s", description="slow conductance σs (sets the intrinsic frequency)"),
        Port("A_f", description="amplitude parameter A_f"),
        Port("eps", description="input weight ε"),
    )
    outputs = (
        Port("V", description="membrane potential"),
        Port("y", description="slow variable"),
    )

    def __init__(self, inhibition: str = "authors"):
        if inhibition not in INHIBITION_FORMS:
            raise ParameterError(
                f"RSCell: inhibition {inhibition!r} is not one of {', '.join(INHIBITION_FORMS)}"
            )
        self.inhibition = inhibition

    def equations(self, s):
        p, x, u = s.p, s.x, s.u
        A = sp.Max(u.A_f, p.A_min)
        y_sig = u.y_other if self.inhibition == "authors" else x.y
        dV = x.y - p.W * x.y / (1 + sp.exp(-4 * y_sig)) + u.eps * u.F
        z = p.sigma_f * x.V / A
        dy = ((p.sigma_f - p.tau_m / p.tau_s - 1 - p.sigma_f * sp.tanh(z) ** 2) * x.y / p.tau_m
              - (1 + u.sigma_s) / (p.tau_s * p.tau_m) * x.V
              + A / (p.tau_s * p.tau_m) * sp.tanh(z))
        return Equations(
            der={"V": dV, "y": dy},
            out={"V": x.V, "y": x.y},
            guards={"A_f_floor": u.A_f < p.A_min},
        )
