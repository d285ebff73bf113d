"""The van der Pol oscillator x'' − μ (1 − x²) x' + x = u, as x' = y, y' = μ (1 − x²) y − x + u."""

from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock


class VanDerPol(SymbolicBlock):
    """The van der Pol oscillator."""

    params = (Param("mu", 1.0, "1", (-10.0, 10.0), "nonlinear damping"),)
    states = (State("x", 2.0), State("y", 0.0))
    inputs = (Port("u", 1, "1", "forcing"),)
    outputs = (Port("x"),)

    def equations(self, s):
        p, x = s.p, s.x
        return Equations(der={"x": x.y, "y": p.mu * (1 - x.x ** 2) * x.y - x.x + s.u.u},
                         out={"x": x.x})


def vdp():
    return VanDerPol()
