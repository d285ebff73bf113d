"""The hierarchical SSP 1.0 form of a diagram: one ``System`` per subsystem, parameter values as
SSV bindings, units declared.

* Every subsystem of the diagram becomes a nested ``System`` with its exposed ports as its
  connectors; a leaf becomes a ``Component`` named as in its own diagram (``cpg1`` › ``E``).
* The leaves' FMUs are built with the blocks' default values (leaves that differ only in their
  values share a file), and each component's values, every parameter included, come from its
  own parameter set ``resources/parameters/<path>.ssv`` bound to it by a ``ParameterBinding``.
  The SSV names are the FMU variable names, as SSP 1.0 asks of component bindings.
* An :class:`~cpgblocks.cosim.fmu_unit.FmuUnit` leaf (for instance a diagram read back by
  :func:`cpgblocks.cosim.ssp_import.import_ssp`) keeps its own FMU file; its start values and
  parameter values become its binding, its connectors keep the FMU's variable names and types
  (an ``Enumeration`` names its type, defined under the SSD's ``Enumerations``).
* A system's connectors take the type of the component connectors they lead to (through the
  nested systems): ``Integer``, ``Boolean`` or ``Enumeration`` where an FMU unit's port is one,
  ``Real`` otherwise; an input that drives connectors of two types is refused (SSP 1.0
  connections do not convert).
* Every unit a connector or a parameter names is declared under ``Units`` with its SI base-unit
  exponents (:func:`cpgblocks.core.units.base_unit`); a unit that function does not
  understand is left off the connector rather than declared wrongly.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import fmpy

from cpgblocks.core.declaration import Block
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import FmuError
from cpgblocks.core.units import base_unit, same_unit
from cpgblocks.cosim.fmu_io import enumeration_item
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.cosim.per_block import leaf_fmus

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
ANNOTATION_TYPE = "org.cpgblocks.cosim"
#: FMI variable types -> the SSP 1.0 connector type
SSP_TYPE = {"Real": "Real", "Float64": "Real", "Float32": "Real", "Integer": "Integer",
            "Int8": "Integer", "UInt8": "Integer", "Int16": "Integer", "UInt16": "Integer",
            "Int32": "Integer", "UInt32": "Integer", "Boolean": "Boolean",
            "Enumeration": "Enumeration"}


def q(prefix: str, tag: str) -> str:
    """The qualified XML tag ``{namespace}tag``."""
    return f"{{{NS[prefix]}}}{tag}"


class _Leaf:
    """What the SSD says of one leaf: its FMU, connectors and bound values."""

    def __init__(self, source: str, inputs: list[tuple[str, str, str]],
                 outputs: list[tuple[str, str, str]], values: list[tuple[str, Any, str, str]],
                 port_connector: dict[str, str],
                 enumerations: dict[str, list[tuple[str, int]]] | None = None):
        self.source = source
        # (connector, ssp type, unit; for an Enumeration, its type name)
        self.inputs, self.outputs = inputs, outputs
        self.values = values  # (variable, value, ssp type, unit)
        self.port_connector = port_connector  # diagram port -> connector name
        self.enumerations = enumerations or {}  # type name -> [(item, value)]

    def connector_type(self, port: str) -> tuple[str, str]:
        """(SSP type, enumeration type name or "") of the connector behind ``port``."""
        cname = self.port_connector.get(port)
        for name, kind, unit in self.inputs + self.outputs:
            if name == cname:
                return kind, unit if kind == "Enumeration" else ""
        return "Real", ""


def _project_leaf(path: str, leaf, fmu: Path) -> _Leaf:
    md = fmpy.read_model_description(str(fmu), validate=False)
    variables = {v.name: v for v in md.modelVariables}
    block: Block = leaf.block
    values = []
    for p in block.params:
        vname = f"{fmu.stem}.{p.name}"
        if vname not in variables:
            raise FmuError(f"SSP export: {path}: parameter {p.name} is not a variable of "
                           f"{fmu.name}; allowed: blocks whose parameters the FMU exposes")
        value = float(leaf.values.get(p.name, p.default))
        values.append((vname, value, "Real", p.unit))
    ins = [(p.name, "Real", p.unit) for p in _scalar_inputs(path, block)]
    outs = [(n, "Real", p.unit) for p in block.outputs for n in _scalar_names(p.name, p.size)]
    return _Leaf(fmu.name, ins, outs, values, {p.name: p.name for p in block.inputs + block.outputs
                                              if p.size == 1})


def _scalar_inputs(path: str, block: Block):
    for port in block.inputs:
        if port.size != 1:
            raise FmuError(f"SSP export: {path}.{port.name} has size {port.size}; allowed: "
                           "scalar input ports")
        yield port


def _scalar_names(name: str, size: int) -> list[str]:
    return [name] if size == 1 else [f"{name}[{i}]" for i in range(size)]


def _fmu_unit_leaf(path: str, leaf, source: str) -> _Leaf:
    unit = leaf.block
    values: dict[str, Any] = dict(unit.start_values)
    for pname, value in leaf.values.items():
        values[unit.port_variables[pname].name] = value
    bound = []
    for vname, value in values.items():
        v = unit.variables[vname]
        kind = SSP_TYPE.get(v.type)
        if kind is None or getattr(v, "dimensions", None):
            raise FmuError(f"SSP export: {path}: start value of {vname} has type {v.type}; "
                           "allowed: scalar Real, Integer, Boolean or Enumeration")
        bound.append((vname, enumeration_item(v, value) if kind == "Enumeration" else value,
                      kind, v.unit or ""))

    enumerations: dict[str, list[tuple[str, int]]] = {}

    def conns(ports):
        out = []
        for p in ports:
            v = unit.port_variables[p.name]
            if getattr(v, "dimensions", None):
                raise FmuError(f"SSP export: {path}.{p.name} is an array; allowed: scalar "
                               "ports (SSP 1.0 connectors are scalar)")
            kind = SSP_TYPE[v.type]
            if kind == "Enumeration":
                declared = v.declaredType
                enumerations[declared.name] = [(i.name, int(i.value)) for i in declared.items]
                out.append((v.name, kind, declared.name))
            else:
                out.append((v.name, kind, v.unit or ""))
        return out

    return _Leaf(source, conns(unit.inputs), conns(unit.outputs), bound,
                 {p.name: unit.port_variables[p.name].name for p in unit.inputs + unit.outputs},
                 enumerations)


def leaf_entries(diagram: Diagram, *, internal_step: float, out_dir, reuse: bool
                 ) -> tuple[dict[str, _Leaf], dict[str, Path]]:
    """The SSD view of every leaf (by leaf path) and the FMU files by archive name."""
    flat = diagram.flatten()
    own = [p for p, leaf in flat.leaves.items() if not isinstance(leaf.block, FmuUnit)]
    built = leaf_fmus(diagram, 2, out_dir, internal_step=internal_step, only=own, reuse=reuse,
                      values_in_fmu=False) if own else {}
    files: dict[str, Path] = {}

    def resource(fmu: Path) -> str:
        name = f"resources/{fmu.name}"
        k = 1
        while name in files and Path(files[name]).resolve() != fmu.resolve():
            k += 1
            name = f"resources/{fmu.stem}_{k}{fmu.suffix}"
        files[name] = fmu
        return name

    entries = {}
    for path, leaf in flat.leaves.items():
        if isinstance(leaf.block, FmuUnit):
            entries[path] = _fmu_unit_leaf(path, leaf, resource(leaf.block.path))
        else:
            entry = _project_leaf(path, leaf, built[path])
            entry.source = resource(built[path])
            entries[path] = entry
    return entries, files


def parameter_set(name: str, values: list[tuple[str, Any, str, str]]) -> str:
    """An SSV file: ``values`` are (name, value, SSP type, unit)."""
    root = ET.Element(q("ssv", "ParameterSet"), {"version": "1.0", "name": name})
    params = ET.SubElement(root, q("ssv", "Parameters"))
    units: set[str] = set()
    for vname, value, kind, unit in values:
        p = ET.SubElement(params, q("ssv", "Parameter"), {"name": vname})
        if kind == "Real":
            attrs = {"value": repr(float(value))}
            if declarable(unit):
                attrs["unit"] = unit
                units.add(unit)
        elif kind == "Boolean":
            attrs = {"value": "true" if value else "false"}
        elif kind == "Enumeration":  # SSP 1.0: the item name
            attrs = {"value": str(value)}
        else:
            attrs = {"value": str(int(value))}
        ET.SubElement(p, q("ssv", kind), attrs)
    units_element(root, "ssv", units)
    return _text(root)


def declarable(unit: str) -> bool:
    """True for a unit a connector declares: not ``1``, and understood by
    :func:`~cpgblocks.core.units.base_unit` (so its base-unit exponents can be written)."""
    return bool(unit) and unit != "1" and base_unit(unit) is not None


def units_element(parent: ET.Element, prefix: str, units: set[str]) -> None:
    """``<prefix:Units>`` under ``parent``: one ``ssc:Unit`` with its ``ssc:BaseUnit`` exponents
    per unit (SSP 1.0, ``ssc:Units``); nothing when ``units`` is empty."""
    if not units:
        return
    el = ET.SubElement(parent, q(prefix, "Units"))
    for u in sorted(units):
        factor, exps = base_unit(u)
        attrs = {k: str(v) for k, v in sorted(exps.items())}
        if factor != 1.0:
            attrs["factor"] = repr(factor)
        ET.SubElement(ET.SubElement(el, q("ssc", "Unit"), {"name": u}), q("ssc", "BaseUnit"),
                      attrs)


def port_unit(d: Diagram, block: str, port: str, kind: str) -> str:
    """The unit of ``kind`` (``"input"``/``"output"``) port ``port`` of ``d``'s ``block``."""
    blk = d.blocks[block]
    if isinstance(blk, Diagram):
        return blk.exposed_port(port, kind).unit
    return (blk.input_port(port) if kind == "input" else blk.output_port(port)).unit


def as_is(start_unit: str, end_unit: str) -> dict[str, str]:
    """The attributes of a connection between connectors of ``start_unit`` and ``end_unit``:
    ``suppressUnitConversion`` where they differ, a connection the diagram made
    ``dimensionless`` on purpose (the number passes as it is; SSP 1.0, ``Connection``)."""
    return {} if same_unit(start_unit, end_unit) else {"suppressUnitConversion": "true"}


def default_experiment(root: ET.Element, step: float, t_end: float) -> None:
    """The SSD's DefaultExperiment, with the communication step and Jacobi ordering in this
    project's annotation."""
    de = ET.SubElement(root, q("ssd", "DefaultExperiment"),
                       {"startTime": "0.0", "stopTime": repr(float(t_end))})
    ann = ET.SubElement(ET.SubElement(de, q("ssd", "Annotations")), q("ssc", "Annotation"),
                        {"type": ANNOTATION_TYPE})
    ET.SubElement(ann, "CoSimulation", {"communicationStepSize": repr(float(step)),
                                        "ordering": "jacobi"})


def _text(root: ET.Element) -> str:
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") \
        + "\n"


def ssv_name(path: str) -> str:
    """The archive name of leaf ``path``'s parameter set."""
    return f"resources/parameters/{path}.ssv"


def _input_types(d: Diagram, prefix: str, name: str, entries: dict[str, _Leaf]
                 ) -> set[tuple[str, str]]:
    """The connector types (:meth:`_Leaf.connector_type`) that exposed input ``name`` of ``d``
    leads to, through the nested systems."""
    out: set[tuple[str, str]] = set()
    for dst, dport in d.inputs_exposed[name][1]:
        blk = d.blocks[dst]
        if isinstance(blk, Diagram):
            out |= _input_types(blk, f"{prefix}{dst}.", dport, entries)
        else:
            out.add(entries[f"{prefix}{dst}"].connector_type(dport))
    return out


def _output_type(d: Diagram, prefix: str, name: str, entries: dict[str, _Leaf]
                 ) -> tuple[str, str]:
    """The connector type exposed output ``name`` of ``d`` comes from."""
    src, sport = d.outputs_exposed[name]
    blk = d.blocks[src]
    if isinstance(blk, Diagram):
        return _output_type(blk, f"{prefix}{src}.", sport, entries)
    return entries[f"{prefix}{src}"].connector_type(sport)


class _Structure:
    """Writes the systems of one diagram's SSD, collecting the units its connectors name."""

    def __init__(self, diagram: Diagram, entries: dict[str, _Leaf]) -> None:
        self.diagram, self.entries = diagram, entries
        self.units: set[str] = set()
        self.used_top = {drv[1] for drv in diagram.flatten().drivers.values()
                         if drv[0] == "ext"}

    def connector(self, parent: ET.Element, name: str, kind: str, ssp_type: str = "Real",
                  unit: str = "") -> None:
        """``unit``: a Real's unit, an Enumeration's type name."""
        c = ET.SubElement(parent, q("ssd", "Connector"), {"name": name, "kind": kind})
        attrs = {}
        if ssp_type == "Real" and declarable(unit):
            attrs["unit"] = unit
            self.units.add(unit)
        elif ssp_type == "Enumeration":
            attrs["name"] = unit
        ET.SubElement(c, q("ssc", ssp_type), attrs)

    def typed(self, types: set[tuple[str, str]], unit: str, where: str) -> tuple[str, str]:
        if len(types) > 1:
            raise FmuError(f"SSP export of {self.diagram.name}: {where} leads to connectors of "
                           f"types {', '.join(sorted(t for t, _ in types))}; allowed: one "
                           "type (SSP 1.0 connections do not convert)")
        kind, enum = types.pop() if types else ("Real", "")
        return kind, unit if kind == "Real" else enum

    def scalar(self, port, where: str) -> None:
        if port.size != 1:
            raise FmuError(f"SSP export of {self.diagram.name}: {where} has size "
                           f"{port.size}; allowed: scalar ports")

    def system(self, parent: ET.Element, d: Diagram, prefix: str) -> None:
        """The ``System`` of ``d`` (path ``prefix``) and, nested in it, its subsystems'."""
        el = ET.SubElement(parent, q("ssd", "System"),
                           {"name": d.name if not prefix else prefix.rstrip(".").rsplit(".")[-1],
                            **({"description": d.description} if d.description else {})})
        conns = ET.SubElement(el, q("ssd", "Connectors"))
        for name, (port, _) in d.inputs_exposed.items():
            self.scalar(port, f"input {prefix}{name}")
            if prefix or name in self.used_top:
                types = _input_types(d, prefix, name, self.entries)
                self.connector(conns, name, "input",
                               *self.typed(types, port.unit, f"input {prefix}{name}"))
        for name in d.outputs_exposed:
            port = d.exposed_port(name, "output")
            self.scalar(port, f"output {prefix}{name}")
            types = {_output_type(d, prefix, name, self.entries)}
            self.connector(conns, name, "output",
                           *self.typed(types, port.unit, f"output {prefix}{name}"))
        if not len(conns):
            el.remove(conns)
        elements = ET.SubElement(el, q("ssd", "Elements"))
        for name, blk in d.blocks.items():
            if isinstance(blk, Diagram):
                self.system(elements, blk, f"{prefix}{name}.")
            else:
                self.component(elements, name, self.entries[f"{prefix}{name}"], prefix)
        self.connections(el, d, prefix)

    def component(self, elements: ET.Element, name: str, entry: _Leaf, prefix: str) -> None:
        comp = ET.SubElement(elements, q("ssd", "Component"), {
            "name": name, "type": "application/x-fmu-sharedlibrary", "source": entry.source})
        cc = ET.SubElement(comp, q("ssd", "Connectors"))
        for cname, kind, unit in entry.inputs:
            self.connector(cc, cname, "input", kind, unit)
        for cname, kind, unit in entry.outputs:
            self.connector(cc, cname, "output", kind, unit)
        if entry.values:
            pb = ET.SubElement(ET.SubElement(comp, q("ssd", "ParameterBindings")),
                               q("ssd", "ParameterBinding"))
            pb.set("source", ssv_name(f"{prefix}{name}"))

    def conn_name(self, d: Diagram, prefix: str, block: str, port: str) -> str:
        if isinstance(d.blocks[block], Diagram):
            return port
        name = self.entries[f"{prefix}{block}"].port_connector.get(port)
        if not name:
            raise FmuError(f"SSP export of {self.diagram.name}: {prefix}{block}.{port} is a "
                           "vector port; allowed in connections: scalar ports")
        return name

    def connections(self, el: ET.Element, d: Diagram, prefix: str) -> None:
        wires = ET.SubElement(el, q("ssd", "Connections"))
        for (dst, dport), (src, sport) in d.connections.items():
            ET.SubElement(wires, q("ssd", "Connection"), {
                "startElement": src, "startConnector": self.conn_name(d, prefix, src, sport),
                "endElement": dst, "endConnector": self.conn_name(d, prefix, dst, dport),
                **as_is(port_unit(d, src, sport, "output"), port_unit(d, dst, dport, "input"))})
        for name, (port, targets) in d.inputs_exposed.items():
            for dst, dport in targets:
                ET.SubElement(wires, q("ssd", "Connection"), {
                    "startConnector": name, "endElement": dst,
                    "endConnector": self.conn_name(d, prefix, dst, dport),
                    **as_is(port.unit, port_unit(d, dst, dport, "input"))})
        for name, (src, sport) in d.outputs_exposed.items():
            ET.SubElement(wires, q("ssd", "Connection"), {
                "startElement": src, "startConnector": self.conn_name(d, prefix, src, sport),
                "endConnector": name})
        if not len(wires):
            el.remove(wires)


def nested_structure(diagram: Diagram, entries: dict[str, _Leaf], step: float,
                     t_end: float) -> str:
    """The hierarchical ``SystemStructure.ssd`` text."""
    root = ET.Element(q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": diagram.name, "generationTool": "cpgblocks"})
    writer = _Structure(diagram, entries)
    writer.system(root, diagram, "")
    enumerations = {k: v for e in entries.values() for k, v in e.enumerations.items()}
    if enumerations:
        el = ET.SubElement(root, q("ssd", "Enumerations"))
        for name, items in sorted(enumerations.items()):
            en = ET.SubElement(el, q("ssc", "Enumeration"), {"name": name})
            for item, value in items:
                ET.SubElement(en, q("ssc", "Item"), {"name": item, "value": str(value)})
    units_element(root, "ssd", writer.units)
    default_experiment(root, step, t_end)
    return _text(root)


def nested_archive(diagram: Diagram, step: float, t_end: float, *, internal_step: float,
                   out_dir, reuse: bool) -> dict[str, str | Path]:
    """Archive name -> text or file of the hierarchical SSP of ``diagram``."""
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise FmuError(f"SSP export of {diagram.name}: step {step!r} must be a positive number")
    entries, fmus = leaf_entries(diagram, internal_step=internal_step, out_dir=out_dir,
                                 reuse=reuse)
    files: dict[str, str | Path] = {
        "SystemStructure.ssd": nested_structure(diagram, entries, step, t_end)}
    for path, entry in entries.items():
        if entry.values:
            files[ssv_name(path)] = parameter_set(path, entry.values)
    files.update(fmus)
    return files
