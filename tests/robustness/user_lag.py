"""A user's models outside the package for the robustness probes (found on the probes'
PYTHONPATH): a first-order lag, a block of the same sizes with other equations, and two lags in
series (other sizes)."""

from cpgblocks.blocks.basic import Lag
from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock
from cpgblocks.core.diagram import Diagram


class Decay(SymbolicBlock):
    """dy/dt = u − y²/τ: the lag's sizes, other numbers."""

    params = (Param("tau", 0.3, "s", (1e-9, 1e6), "time constant"),)
    states = (State("y", 0.0),)
    inputs, outputs = (Port("u"),), (Port("y"),)

    def equations(self, s):
        return Equations(der={"y": s.u.u - s.x.y ** 2 / s.p.tau}, out={"y": s.x.y})


def _wrap(name, block, tau):
    d = Diagram(name, f"a user's {name}")
    d.add("lag", block, tau=tau)
    d.expose_input("u", "lag.u")
    d.expose_output("y", "lag.y")
    return d


def user_lag(tau=0.3):
    return _wrap("user_lag", Lag(), tau)


def user_decay(tau=0.3):
    return _wrap("user_decay", Decay(), tau)


def user_pair(tau=0.3):
    """Two lags in series: two states where the lag has one."""
    d = Diagram("user_pair", "a user's two lags in series")
    d.add("a", Lag(), tau=tau)
    d.add("b", Lag(), tau=tau)
    d.connect("a.y", "b.u")
    d.expose_input("u", "a.u")
    d.expose_output("y", "b.y")
    return d
