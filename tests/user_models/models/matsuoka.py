"""Matsuoka's half-centre oscillator (Matsuoka 1985): two units with adaptation and mutual
inhibition, outputs y = max(0, x).

    τ x1' = −x1 − b v1 − a y2 + s + u        T v1' = −v1 + y1
    τ x2' = −x2 − b v2 − a y1 + s + u        T v2' = −v2 + y2

At the symmetric rest state x* = (s + u)/(1 + a + b) > 0 the antisymmetric mode has trace
(a − 1)/τ − 1/T and determinant (b − a + 1)/(τ T): a Hopf point at a = 1 + τ/T with angular
frequency √((b − τ/T)/(τ T)).
"""

from cpgblocks import Diagram
from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock
from cpgblocks.core.functions import fmax2


class HalfCentre(SymbolicBlock):
    """Two mutually inhibiting Matsuoka units with self-adaptation."""

    params = (Param("tau", 0.5, "s", (1e-3, 100.0), "membrane time constant"),
              Param("T", 1.0, "s", (1e-3, 100.0), "adaptation time constant"),
              Param("a", 2.0, "1", (0.0, 10.0), "mutual inhibition weight"),
              Param("b", 2.5, "1", (0.0, 10.0), "adaptation weight"),
              Param("s", 1.0, "1", (-10.0, 10.0), "tonic drive"))
    states = (State("x1", 0.1), State("v1", 0.0), State("x2", 0.0), State("v2", 0.0))
    inputs = (Port("u", 1, "1", "drive added to the tonic drive"),)
    outputs = (Port("y1"), Port("y2"))

    def equations(self, s):
        p, x, u = s.p, s.x, s.u.u
        y1, y2 = fmax2(x.x1, 0), fmax2(x.x2, 0)
        return Equations(
            der={"x1": (-x.x1 - p.b * x.v1 - p.a * y2 + p.s + u) / p.tau,
                 "v1": (-x.v1 + y1) / p.T,
                 "x2": (-x.x2 - p.b * x.v2 - p.a * y1 + p.s + u) / p.tau,
                 "v2": (-x.v2 + y2) / p.T},
            out={"y1": y1, "y2": y2},
            guards={"unit1_silent": x.x1 < 0, "unit2_silent": x.x2 < 0})


def matsuoka(a=2.0):
    d = Diagram("matsuoka", "a half-centre oscillator of Matsuoka units")
    d.add("osc", HalfCentre(), a=a)
    d.expose_input("u", "osc.u")
    d.expose_output("y1", "osc.y1")
    d.expose_output("y2", "osc.y2")
    return d

