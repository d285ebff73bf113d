"""SSD units: every unit a connector names is declared under ``ssd:Units`` with its base-unit
exponents (flat and nested), a connection made dimensionless on purpose is marked
``suppressUnitConversion``, and the SSD validates against the SSP 1.0 XSDs. The user diagram is
declared here."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile

import sympy as sp

from cpgblocks.blocks.basic import Gain
from cpgblocks.core.declaration import Equations, Port, State, SymbolicBlock
from cpgblocks.core.diagram import Diagram
from cpgblocks.cosim.ssp import export_ssp, system_structure, write_archive
from cpgblocks.cosim.ssp_import import validate_ssp
from cpgblocks.cosim.ssp_nested import NS
from cpgblocks.fmi.catalog import catalog


class Spin(SymbolicBlock):
    """A wheel spun at ``speed`` (rad/s): its angle (rad) and turns per second (Hz)."""

    inputs = (Port("speed", unit="rad/s"),)
    outputs = (Port("angle", unit="rad"), Port("turns", unit="Hz"))
    states = (State("angle", 0.0),)

    def equations(self, s):
        return Equations(der={"angle": s.u.speed},
                         out={"angle": s.x.angle, "turns": s.u.speed / (2 * sp.pi)})


def _user() -> Diagram:
    inner = Diagram("wheelset")
    inner.add("w", Spin())
    inner.expose_input("speed", "w.speed")
    inner.expose_output("angle", "w.angle")
    inner.expose_output("turns", "w.turns")
    d = Diagram("bench")
    d.add("set", inner)
    d.add("g", Gain(), k=2.0)
    d.connect("set.angle", "g.u", dimensionless=True)
    d.expose_input("speed", "set.speed")
    d.expose_output("y", "g.y")
    d.expose_output("turns", "set.turns")
    return d


def _units(root: ET.Element) -> tuple[set[str], dict[str, dict[str, str]]]:
    """(units the connectors name, declared unit -> its BaseUnit attributes)."""
    used = {el.get("unit") for el in root.iter(f"{{{NS['ssc']}}}Real") if el.get("unit")}
    declared = {}
    for unit in root.iter(f"{{{NS['ssc']}}}Unit"):
        base = unit.find("ssc:BaseUnit", NS)
        declared[unit.get("name")] = dict(base.attrib)
    return used, declared


def _check(text: str, tmp_path, name: str) -> ET.Element:
    path = tmp_path / f"{name}.ssp"
    root = ET.fromstring(text)
    # Placeholders for the components' FMUs: the validator checks that each source is in the
    # archive, and only the SSD is under test here.
    sources = {c.get("source"): "" for c in root.iter(f"{{{NS['ssd']}}}Component")}
    write_archive(path, {"SystemStructure.ssd": text, **sources})
    assert validate_ssp(path) == []
    used, declared = _units(root)
    assert used <= set(declared), f"{name}: units used but not declared: {used - set(declared)}"
    return root


def _as_is(root: ET.Element) -> list[tuple[str, str]]:
    return [(c.get("startConnector"), c.get("endConnector"))
            for c in root.iter(f"{{{NS['ssd']}}}Connection")
            if c.get("suppressUnitConversion") == "true"]


def test_flat_ssd_declares_its_units_and_marks_the_dimensionless_connection(tmp_path):
    d = _user()
    names = {p: f"{p}.fmu" for p in d.flatten().leaves}
    root = _check(system_structure(d, names, 0.01), tmp_path, "user")
    used, declared = _units(root)
    assert used == {"rad", "rad/s", "Hz"}
    assert declared == {"rad": {"rad": "1"}, "rad/s": {"rad": "1", "s": "-1"},
                        "Hz": {"s": "-1"}}
    assert _as_is(root) == [("angle", "u")]


def test_every_catalog_composite_flat_ssd_declares_its_units(tmp_path):
    for name, entry in catalog().items():
        if entry.kind != "composite":
            continue
        d = entry.make()
        text = system_structure(d, {p: f"{p}.fmu" for p in d.flatten().leaves}, 0.01)
        root = _check(text, tmp_path, name)
        assert _as_is(root) == [], name
        if name.startswith(("PepperLeftArm", "PepperJointServo", "PepperJointHoldServo",
                                "JointCPG")):
            assert "rad" in _units(root)[1], name


def test_nested_ssd_declares_its_units_and_marks_the_dimensionless_connection(tmp_path,
                                                                            cosim_out):
    path = export_ssp(_user(), tmp_path / "user.ssp", step=0.01, nested=True,
                      out_dir=cosim_out / "units")
    assert validate_ssp(path) == []
    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("SystemStructure.ssd"))
    used, declared = _units(root)
    assert used == {"rad", "rad/s", "Hz"} and used <= set(declared)
    assert _as_is(root) == [("angle", "u")]
