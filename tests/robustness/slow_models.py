"""A model whose every chunk takes a while, so a test can interrupt or kill a sweep midway."""

import time

from cpgblocks.blocks.basic import Constant
from cpgblocks.controllers.reference import forced_rs_pair
from cpgblocks.core.diagram import Diagram
from cpgblocks.robot.servo import CommandHold


class SlowHold(CommandHold):
    """A sample-and-hold that sleeps at each hit (a stand-in for a slow co-simulation unit)."""

    def update(self, state, u, t, params):
        time.sleep(0.01)
        return super().update(state, u, t, params)


def slow_rs_pair():
    """The RS pair under a constant forcing, with a slow held copy of VE exposed as ``held``."""
    d = Diagram("slow_rs_pair")
    d.add("pair", forced_rs_pair())
    d.add("force", Constant(), value=0.3)
    d.add("hold", SlowHold(period=0.05))
    d.connect("force.y", "pair.F")
    d.connect("pair.VE", "hold.u", dimensionless=True)  # a stand-in: units do not matter
    d.expose_output("held", "hold.y")
    return d
