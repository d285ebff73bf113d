"""The FitzHugh–Nagumo model (FitzHugh 1961):

    v' = v − v³/3 − w + I + u        w' = ε (v + a − b w)

Its rest state loses stability where the trace 1 − v*² − ε b vanishes, v* = ±√(1 − ε b), at the
current I = v* − v*³/3 ... solved for I: I_H = w* − v* + v*³/3 with w* = (v* + a)/b.
"""

from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock


class FitzHughNagumo(SymbolicBlock):
    """A two-variable excitable cell."""

    params = (Param("a", 0.7, "1", (-5.0, 5.0), "recovery offset"),
              Param("b", 0.8, "1", (0.0, 5.0), "recovery self-coupling"),
              Param("eps", 0.08, "1", (1e-6, 10.0), "recovery rate"),
              Param("I", 0.0, "1", (-10.0, 10.0), "applied current"))
    states = (State("v", -1.2), State("w", -0.6))
    inputs = (Port("u", 1, "1", "current added to I"),)
    outputs = (Port("v"),)

    def equations(self, s):
        p, x = s.p, s.x
        return Equations(
            der={"v": x.v - x.v ** 3 / 3 - x.w + p.I + s.u.u,
                 "w": p.eps * (x.v + p.a - p.b * x.w)},
            out={"v": x.v})


def fhn():
    return FitzHughNagumo()
