"""The master's ``jacobi-feedthrough`` ordering: direct-feedthrough outputs propagate within a
communication point, as in OMSimulator's Jacobi master. A feedback loop of a hand-written
accumulator (no feedthrough, declared here) and the Reference FMU Feedthrough (``y = u``) has
the closed form x_k = x_0 (1 + h)^k."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cpgblocks.core.declaration import Port, SampledBlock
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import SimulationError
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.cosim.master import cosimulate

FEEDTHROUGH = Path(__file__).parents[1] / "data" / "reference_fmus" / "fmi2" / "Feedthrough.fmu"
H = 0.1


class Accumulator(SampledBlock):
    """x ← x + period·u, output x (no direct feedthrough), x(0) = 1."""

    inputs = (Port("u"),)
    outputs = (Port("y"),)

    def initial_state(self, params, batch):
        return np.ones((batch, 1))

    def update(self, state, u, t, params):
        return state + self.period * np.asarray(u["u"], dtype=float).reshape(state.shape)

    def output(self, state, params):
        return {"y": state.copy()}


def loop() -> Diagram:
    d = Diagram("loop")
    d.add("acc", Accumulator(H))
    ft = FmuUnit(FEEDTHROUGH, H)
    d.add("ft", ft)
    d.connect("acc.y", "ft.Float64_continuous_input")
    d.connect("ft.Float64_continuous_output", "acc.u")
    for p in ft.inputs:
        if p.name != "Float64_continuous_input":
            d.expose_input(p.name, f"ft.{p.name}")
    return d


def constants() -> dict:
    return {"Float64_discrete_input": 0.0, "Int32_input": 0.0, "Boolean_input": 0.0,
            "Enumeration_input": 1.0}


def test_feedthrough_ordering_closes_a_loop_within_the_point():
    res = cosimulate(loop(), 2.0, H, ordering="jacobi-feedthrough", inputs=constants())
    k = np.arange(len(res.time))
    closed = (1 + H) ** k
    x, y = res["acc.y"], res["ft.Float64_continuous_output"]
    print(f"jacobi-feedthrough vs closed form: {np.max(np.abs(x - closed)):.2e}")
    assert np.max(np.abs(x - closed) / closed) < 1e-14
    assert np.array_equal(x, y)  # the FMU's output at every point is its input there
    # plain Jacobi delays the FMU's output by one step: x_{k+1} = x_k + h x_{k-1}
    jac = cosimulate(loop(), 2.0, H, ordering="jacobi", inputs=constants())["acc.y"]
    assert np.max(np.abs(jac - closed)) > 1e-2


def test_unknown_ordering_names_the_new_one():
    with pytest.raises(SimulationError, match="jacobi-feedthrough"):
        cosimulate(loop(), 1.0, H, ordering="jacobi-feed", inputs=constants())
