"""The C twins of the sampled blocks against their Python twins, with time-varying signals.

A sine source inside the diagram drives the sampled blocks, so co-simulation (RK4) and model
exchange (Euler) can both be compared exactly with the project's own simulation.
"""

from __future__ import annotations

import numpy as np
import pytest

from cpgblocks.blocks.basic import Lag, SineSource
from cpgblocks.blocks.conditioning import SampleHold, WindowRange
from cpgblocks.core.diagram import Diagram
from cpgblocks.fmi.check import agreement, simulate_fmu
from cpgblocks.fmi.export import export_diagram
from cpgblocks.fmi.spec import FMUS_DIR
from cpgblocks.robot.servo import CommandHold

OUT = FMUS_DIR / "build" / "tests" / "twins"


def _hold_chain():
    d = Diagram("HoldChain", "sine -> SampleHold -> lag, and -> CommandHold")
    d.add("src", SineSource(), amplitude=1.3, frequency=3.3, phase=0.2)
    d.add("hold", SampleHold(0.05), y0=0.7)
    d.add("cmd", CommandHold(0.02), y0=-0.1)
    d.add("lag", Lag(), tau=0.05)
    d.connect("src.y", "hold.u")
    d.connect("src.y", "cmd.u", dimensionless=True)  # the sine as a command in rad
    d.connect("hold.y", "lag.u")
    d.expose_output("held", "hold.y")
    d.expose_output("cmd", "cmd.y")
    d.expose_output("lagged", "lag.y")
    return d


def _window_chain():
    d = Diagram("WindowChain", "sine -> WindowRange; SampleHold -> WindowRange (same hits)")
    d.add("src", SineSource(), amplitude=0.8, frequency=1.7, offset=0.1)
    d.add("win", WindowRange(window=0.1, period=0.01))
    d.add("hold", SampleHold(0.02))
    d.add("win2", WindowRange(window=0.2, period=0.02))
    d.connect("src.y", "win.u", "hold.u")
    d.connect("hold.y", "win2.u")
    for k in ("range", "max", "min"):
        d.expose_output(f"w_{k}", f"win.{k}")
        d.expose_output(f"w2_{k}", f"win2.{k}")
    return d


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("make", [_hold_chain, _window_chain])
@pytest.mark.parametrize("mode", ["cs", "me"])
def test_c_twin_matches_python_twin(make, version, mode):
    d = make()
    path = export_diagram(d, version, OUT / f"fmi{version}" / f"{d.name}.fmu")
    compiled = d.compile(dt=1e-3)
    assert agreement(path, compiled, mode, t_end=1.0) <= 1e-12
    res = simulate_fmu(path, mode, 1.0, 1e-3)
    # the outputs really move (the comparison is not between two constants)
    for name in res.dtype.names[1:]:
        assert np.ptp(res[name]) > 0.05, name
