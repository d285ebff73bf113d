"""Units on connections: Diagram.connect joins ports of one unit, refuses two units naming both
ports, and joins them on purpose with ``dimensionless=True``; the library's diagrams have none
that differ. Blocks declared here, not in the package."""

from __future__ import annotations

import math

import pytest
import sympy as sp

from cpgblocks.blocks.basic import Constant, Gain
from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import DiagramError
from cpgblocks.core.units import base_unit, same_unit
from cpgblocks.fmi.catalog import catalog


class Wheel(SymbolicBlock):
    """A wheel spun at ``speed`` (rad/s): angle (rad) and rotation frequency (Hz)."""

    inputs = (Port("speed", unit="rad/s"),)
    outputs = (Port("angle", unit="rad"), Port("turns", unit="Hz"))
    states = (State("angle", 0.0),)

    def equations(self, s):
        return Equations(der={"angle": s.u.speed},
                         out={"angle": s.x.angle, "turns": s.u.speed / (2 * sp.pi)})


class RateMeter(SymbolicBlock):
    """Reads a rate in 1/s (the same unit as Hz) and a length in m."""

    params = (Param("k", 1.0, "1"),)
    inputs = (Port("rate", unit="1/s"), Port("length", unit="m"))
    outputs = (Port("y", unit="1"),)

    def equations(self, s):
        return Equations(der={}, out={"y": s.p.k * s.u.rate})


def test_units_compare_by_base_unit_exponents_and_factor():
    assert same_unit("Hz", "1/s") and same_unit("N", "kg.m/s2")
    assert same_unit("", "1") and same_unit(None, "1")
    assert not same_unit("rad", "1")          # FMI and SSP keep rad as a base unit
    assert not same_unit("deg", "rad")        # same exponents, another factor
    assert same_unit("furlong", "furlong") and not same_unit("furlong", "m")
    assert base_unit("N.m") == (1.0, {"kg": 1, "m": 2, "s": -2})
    assert base_unit("deg")[0] == pytest.approx(math.pi / 180)


def _user_diagram() -> Diagram:
    d = Diagram("bench")
    d.add("speed", Constant("rad/s"), value=3.0)
    d.add("wheel", Wheel())
    d.add("meter", RateMeter())
    d.connect("speed.y", "wheel.speed")
    d.connect("wheel.turns", "meter.rate")      # Hz into 1/s: one unit
    return d


def test_a_unit_mismatch_names_both_ports_and_units():
    d = _user_diagram()
    with pytest.raises(DiagramError) as err:
        d.connect("wheel.angle", "meter.length")
    msg = str(err.value)
    assert "wheel.angle" in msg and "'rad'" in msg and "meter.length" in msg and "'m'" in msg
    assert "dimensionless=True" in msg
    assert ("meter", "length") not in d.connections        # nothing half-made


def test_dimensionless_joins_two_units_on_purpose_and_the_number_passes_as_is():
    d = _user_diagram()
    d.add("g", Gain(), k=2.0)
    with pytest.raises(DiagramError, match=r"wheel\.angle \(unit 'rad'\) to g\.u \(unit '1'\)"):
        d.connect("wheel.angle", "g.u")
    d.connect("wheel.angle", "g.u", dimensionless=True)
    d.connect("wheel.angle", "meter.length", dimensionless=True)
    d.expose_output("y", "g.y")
    res = d.compile().simulate(1.0, 1e-3, method="rk4")
    assert float(res["g.y"][-1]) == pytest.approx(2 * 3.0 * 1.0, rel=1e-12)
    flat = d.flatten()
    assert flat.crosses_units(("g", "u")) and flat.crosses_units(("meter", "length"))
    assert not flat.crosses_units(("meter", "rate"))


def test_exposed_inputs_take_and_check_the_unit_of_their_targets():
    d = Diagram("outer")
    d.add("wheel", Wheel())
    d.expose_input("w", "wheel.speed")
    assert d.inputs_exposed["w"][0].unit == "rad/s"
    with pytest.raises(DiagramError, match=r"exposing input v \(unit 'Hz'\) to wheel2\.speed"):
        d.add("wheel2", Wheel())
        d.expose_input("v", "wheel2.speed", unit="Hz")
    top = Diagram("top")
    top.add("inner", d)
    top.add("c", Constant())
    with pytest.raises(DiagramError, match=r"c\.y \(unit '1'\) to inner\.w \(unit 'rad/s'\)"):
        top.connect("c.y", "inner.w")
    top.add("rate", Constant("rad/s"))
    top.connect("rate.y", "inner.w")   # through the subsystem's port, in its unit


def test_the_catalog_builds_with_no_unit_crossed():
    """Every catalog diagram (blocks, composites, variants) is assembled by connect, which
    checks each connection; at the leaves, no input reads another unit than its driver's."""
    crossed = []
    for name, entry in catalog().items():
        flat = entry.make().flatten()
        crossed += [(name, key) for key in flat.drivers if flat.crosses_units(key)]
    assert crossed == []


def test_cpg3_fed_the_angle_unchanged_is_a_connection_made_dimensionless():
    from cpgblocks.controllers.pepper_left_arm import pepper_left_arm

    flat = pepper_left_arm("simple", renormalize_cpg3=False).flatten()
    crossed = sorted(k for k in flat.drivers if flat.crosses_units(k))
    assert crossed and all(path.startswith("cpg3.") for path, _ in crossed)
    window = pepper_left_arm("simple").flatten()
    assert window.leaves["rng_3"].block.input_port("u").unit == "rad"
    assert window.leaves["norm_3"].block.input_port("u").unit == "rad"
    assert window.leaves["norm_3"].block.output_port("y").unit == "1"
