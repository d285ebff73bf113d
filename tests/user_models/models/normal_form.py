"""The Hopf normal form in Cartesian coordinates (Stuart–Landau), z = x + i y:

    z' = (μ + iω) z + σ z |z|²

Its first Lyapunov coefficient with ⟨q, q⟩ = 1 (Kuznetsov 2004, eq. 3.20) is 2σ/ω: for
q = (1, −i)/√2 the cubic term gives C(q, q, q̄) = 4σ q and the quadratic terms vanish.
"""

from cpgblocks import Diagram
from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock


class NormalForm(SymbolicBlock):
    """The Hopf normal form."""

    params = (Param("mu", -0.1, "1/s", (-10.0, 10.0), "distance from the Hopf point"),
              Param("omega", 1.5, "rad/s", (0.01, 100.0), "frequency at the Hopf point"),
              Param("sigma", -1.0, "1", (-10.0, 10.0), "cubic coefficient"))
    states = (State("x", 0.1), State("y", 0.0))
    outputs = (Port("x"),)

    def equations(self, s):
        p, x = s.p, s.x
        r2 = x.x ** 2 + x.y ** 2
        return Equations(der={"x": p.mu * x.x - p.omega * x.y + p.sigma * x.x * r2,
                              "y": p.omega * x.x + p.mu * x.y + p.sigma * x.y * r2},
                         out={"x": x.x})


def normal_form(sigma=-1.0):
    d = Diagram("normal_form")
    d.add("nf", NormalForm(), sigma=sigma)
    d.expose_output("x", "nf.x")
    return d
