"""A user's declared sampled blocks, outside the package: a discrete PI controller with
anti-windup and a moving average of 5 samples, and a loop that uses both."""

from __future__ import annotations

import sympy as sp

from cpgblocks.blocks.basic import Lag, SineSource, Sum
from cpgblocks.core.declaration import Param, Port
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.discrete import Discrete, DiscreteBlock, Invariant, Step, Store


class DiscretePI(DiscreteBlock):
    """u = clip(kp e + I, lo, hi) at each hit; I += T (ki e + kaw (u - (kp e + I))), the
    back-calculation anti-windup (Åström & Hägglund, PID Controllers, §3.5)."""

    params = (Param("kp", 2.0, "1", (0.0, 1e3), "proportional gain"),
              Param("ki", 8.0, "1/s", (0.0, 1e4), "integral gain"),
              Param("kaw", 20.0, "1/s", (0.0, 1e4), "anti-windup gain"),
              Param("lo", -0.5, "1", description="lower output limit"),
              Param("hi", 0.5, "1", description="upper output limit"))
    inputs = (Port("e", description="control error"),)
    outputs = (Port("u", description="command"),)
    discrete = (Discrete("integ", description="integral part"),
                Discrete("u", description="command held until the next hit"))

    def step(self, s):
        p, d, e = s.p, s.d, s.u.e
        v = p.kp * e + d.integ
        u = sp.Min(sp.Max(v, p.lo), p.hi)
        return Step(update={"integ": d.integ + self.period * (p.ki * e + p.kaw * (u - v)),
                            "u": u},
                    out={"u": d.u},
                    invariants=[Invariant(sp.And(d.u >= p.lo, d.u <= p.hi),
                                          "the command is within [lo, hi]")])


class MovingAverage5(DiscreteBlock):
    """The mean of the last 5 samples (the buffer starts at 0)."""

    inputs = (Port("u"),)
    outputs = (Port("y"),)
    discrete = (Discrete("buf", 5, description="the last 5 samples"),
                Discrete("head", integer=True, range=(0, 4), description="next write"))

    def step(self, s):
        d = s.d
        return Step(update={"buf": Store(d.head, s.u.u), "head": sp.Mod(d.head + 1, 5)},
                    out={"y": sum(d.buf[k] for k in range(5)) / 5})


def pi_loop(period: float = 0.01) -> Diagram:
    """A lag plant under the PI, the reference a sine that drives the command into its limits;
    the plant's output averaged."""
    d = Diagram("PiLoop", "a sampled PI with anti-windup on a lag, and a moving average")
    d.add("ref", SineSource(), amplitude=0.9, frequency=1.3)
    d.add("err", Sum("+-"))
    d.add("pi", DiscretePI(period))
    d.add("plant", Lag(), tau=0.08)
    d.add("avg", MovingAverage5(period))
    d.connect("ref.y", "err.u0")
    d.connect("plant.y", "err.u1", "avg.u")
    d.connect("err.y", "pi.e")
    d.connect("pi.u", "plant.u")
    d.expose_output("u", "pi.u")
    d.expose_output("y", "plant.y")
    d.expose_output("y_avg", "avg.y")
    return d
