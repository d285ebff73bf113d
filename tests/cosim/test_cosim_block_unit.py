"""BlockUnit: symbolic blocks as co-simulation units in Python, equal to their FMUs."""

from __future__ import annotations

import numpy as np
import pytest

from cpgblocks.blocks.basic import SineSource
from cpgblocks.blocks.conditioning import SampleHold
from cpgblocks.blocks.neurons import RSCell
from cpgblocks.blocks.servo_simple import simple_servo_for
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import DiagramError
from cpgblocks.cosim.block_unit import BlockUnit
from cpgblocks.cosim.master import cosimulate
from cpgblocks.cosim.per_block import fmu_system, leaf_fmus, python_system


def _mixed() -> Diagram:
    d = Diagram("mix")
    d.add("src", SineSource(), frequency=0.7, amplitude=0.5)
    d.add("servo", simple_servo_for("LShoulderPitch"))
    d.add("E", RSCell(), start={"V": 0.1})
    d.expose_input("ao", "E.A_f", "E.eps", "E.sigma_s")
    d.connect("src.y", "servo.cmd", dimensionless=True)  # a sine as the command, in rad
    d.connect("servo.pos", "E.F", dimensionless=True)
    d.connect("E.y", "E.y_other")
    d.expose_output("V", "E.V")
    return d


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_python_units_equal_the_fmus(cosim_out, ordering):
    d = _mixed()
    fmus = leaf_fmus(d, 2, cosim_out)
    a = cosimulate(fmu_system(d, 0.01, fmus=fmus), 2.0, 0.01, inputs={"ao": 1.0},
                   ordering=ordering)
    b = cosimulate(python_system(d, 0.01), 2.0, 0.01, inputs={"ao": 1.0}, ordering=ordering)
    for name in ("src.y", "servo.pos", "E.V", "E.y", "V"):
        assert np.max(np.abs(a[name] - b[name])) < 1e-12, name
    assert np.ptp(b["V"]) > 0.3  # the cell oscillates: a real comparison


def test_a_python_unit_next_to_an_fmu(cosim_out):
    d = _mixed()
    fmus = leaf_fmus(d, 2, cosim_out)
    mixed = fmu_system(d, 0.01, fmus=fmus)
    mixed.blocks["servo"] = BlockUnit(simple_servo_for("LShoulderPitch"), 0.01, name="servo")
    a = cosimulate(mixed, 1.0, 0.01, inputs={"ao": 1.0})
    b = cosimulate(fmu_system(d, 0.01, fmus=fmus), 1.0, 0.01, inputs={"ao": 1.0})
    assert np.max(np.abs(a["V"] - b["V"])) < 1e-12
    assert [p.name for p in mixed.blocks["servo"].inputs] == ["cmd"]


def test_sampled_blocks_inside_are_refused():
    d = Diagram("held")
    d.add("h", SampleHold(0.1))
    d.add("servo", simple_servo_for("LShoulderPitch"))
    d.expose_input("u", "h.u")
    d.connect("h.y", "servo.cmd", dimensionless=True)
    with pytest.raises(DiagramError, match="BlockUnit held: sampled block"):
        BlockUnit(d, 0.01)


def test_batch_path_equals_the_scalar_path():
    d = _mixed()
    one = cosimulate(python_system(d, 0.01), 1.0, 0.01, inputs={"ao": 1.0})
    two = cosimulate(python_system(d, 0.01), 1.0, 0.01, inputs={"ao": 1.0}, batch=2,
                     params={"src.src__amplitude": np.array([0.5, 0.9])})
    assert two["V"].shape == (101, 2)
    assert np.max(np.abs(two["V"][:, 0] - one["V"])) < 1e-12
    assert np.max(np.abs(two["V"][:, 1] - one["V"])) > 1e-3
