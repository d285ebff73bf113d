"""Export a diagram as an SSP 1.0 file: ``SystemStructure.ssd`` plus one FMI 2 co-simulation FMU
per leaf block in ``resources/``, zipped into ``NAME.ssp``.

The system is flat: one ``Component`` per leaf (named as the unit, ``"cpg1.E"`` →
``"cpg1__E"``), a ``Connection`` per wire, the diagram's exposed inputs and outputs as the
system's connectors. Parameter and start values are built into each FMU (leaves that differ get
different FMUs), so the SSD carries no parameter bindings. The communication step is recorded
in the ``DefaultExperiment`` annotation (``org.cpgblocks.cosim``).

fmpy's simulator (:func:`fmpy.ssp.simulation.simulate_ssp`, fmpy 0.3) is a Jacobi master whose
connectors start at 0 and which feeds a system input to a component one step late; its row at
``time = t`` holds the values after the step from ``t`` to ``t + H``.
:func:`project_equivalent` runs the project's master with the same data flow, and
:func:`fmpy_rows` puts fmpy's rows on the master's time grid, so the two can be compared.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from fmpy.ssp.simulation import simulate_ssp

from cpgblocks.core.atomic import atomic_path
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.cosim.master import cosimulate, external_input_function
from cpgblocks.cosim.per_block import leaf_fmus, unit_name
from cpgblocks.cosim.ssp_import import bound_values, import_ssp
from cpgblocks.cosim.ssp_import import ssp_step as recorded_step
from cpgblocks.cosim.ssp_nested import (
    NS,
    SSP_TYPE,
    declarable,
    default_experiment,
    nested_archive,
    q,
    units_element,
)

log = logging.getLogger(__name__)

def system_structure(diagram: Diagram, fmu_names: dict[str, str], step: float,
                     t_end: float = 10.0) -> str:
    """The ``SystemStructure.ssd`` text; ``fmu_names`` maps leaf path -> FMU file name.

    Every unit a connector names is declared under ``Units`` with its SI base-unit exponents,
    and a connection the diagram made ``dimensionless`` is marked ``suppressUnitConversion``.
    """
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)
    flat = diagram.flatten()
    root = ET.Element(q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": diagram.name, "generationTool": "cpgblocks"})
    system = ET.SubElement(root, q("ssd", "System"), {"name": diagram.name,
                                                       "description": diagram.description})
    units: set[str] = set()

    def connector(parent: ET.Element, name: str, kind: str, unit: str) -> None:
        c = ET.SubElement(parent, q("ssd", "Connector"), {"name": name, "kind": kind})
        ET.SubElement(c, q("ssc", "Real"), {"unit": unit} if declarable(unit) else {})
        if declarable(unit):
            units.add(unit)

    sys_conns = ET.SubElement(system, q("ssd", "Connectors"))
    used_inputs = {drv[1] for drv in flat.drivers.values() if drv[0] == "ext"}
    for name, port in flat.ext_inputs.items():
        if port.size != 1:
            raise FmuError(f"SSP export of {diagram.name}: input {name} has size {port.size}; "
                           "allowed: scalar ports")
        if name in used_inputs:
            connector(sys_conns, name, "input", port.unit)
    for name, (p, port) in flat.ext_outputs.items():
        connector(sys_conns, name, "output", flat.leaves[p].block.output_port(port).unit)
    elements = ET.SubElement(system, q("ssd", "Elements"))
    for path, leaf in flat.leaves.items():
        comp = ET.SubElement(elements, q("ssd", "Component"), {
            "name": unit_name(path), "type": "application/x-fmu-sharedlibrary",
            "source": f"resources/{fmu_names[path]}"})
        cc = ET.SubElement(comp, q("ssd", "Connectors"))
        for port in leaf.block.inputs:
            if port.size != 1:
                raise FmuError(f"SSP export of {diagram.name}: {path}.{port.name} has size "
                               f"{port.size}; allowed: scalar ports")
            connector(cc, port.name, "input", port.unit)
        for port in leaf.block.outputs:
            for n in scalar_names(port.name, port.size):
                connector(cc, n, "output", port.unit)
    _connections(ET.SubElement(system, q("ssd", "Connections")), flat)
    units_element(root, "ssd", units)
    default_experiment(root, step, t_end)
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") \
        + "\n"


def scalar_names(name: str, size: int) -> list[str]:
    """The scalar connector names of a port: ``name``, or ``name[0]`` … for a vector."""
    return [name] if size == 1 else [f"{name}[{i}]" for i in range(size)]


def _connections(conns: ET.Element, flat) -> None:
    for (dst, port), drv in flat.drivers.items():
        attrs = {"endElement": unit_name(dst), "endConnector": port}
        if drv[0] == "ext":
            attrs = {"startConnector": drv[1], **attrs}
        else:
            attrs = {"startElement": unit_name(drv[1]), "startConnector": drv[2], **attrs}
        if flat.crosses_units((dst, port)):  # made dimensionless on purpose (Diagram.connect)
            attrs["suppressUnitConversion"] = "true"
        ET.SubElement(conns, q("ssd", "Connection"), attrs)
    for name, (p, port) in flat.ext_outputs.items():
        ET.SubElement(conns, q("ssd", "Connection"), {
            "startElement": unit_name(p), "startConnector": port, "endConnector": name})


def export_ssp(diagram: Diagram, path: Path | str, *, step: float = 0.01, t_end: float = 10.0,
               internal_step: float = 1e-3, out_dir: Path | str | None = None,
               reuse: bool = False, nested: bool = False) -> Path:
    """Write ``diagram`` as the SSP file ``path`` (FMI 2 CS FMUs, one per leaf); returns it.

    ``step`` is the communication step written into the SSD, ``internal_step`` the FMUs' RK4
    step; ``out_dir``/``reuse`` as in :func:`cpgblocks.cosim.per_block.leaf_fmus`.
    ``nested=True`` writes the hierarchical form (:mod:`cpgblocks.cosim.ssp_nested`): one
    ``System`` per subsystem, parameter values as SSV bindings, units declared.
    """
    path = Path(path)
    check_exportable(diagram, nested)
    if nested:
        files = nested_archive(diagram, step, t_end, internal_step=internal_step,
                               out_dir=out_dir, reuse=reuse)
    else:
        fmus = leaf_fmus(diagram, 2, out_dir, internal_step=internal_step, reuse=reuse)
        names = {p: f.name for p, f in fmus.items()}
        files = {"SystemStructure.ssd": system_structure(diagram, names, step, t_end)}
        files.update({f"resources/{f.name}": f for f in sorted(set(fmus.values()))})
    write_archive(path, files)
    n_fmu = sum(1 for k in files if k.endswith(".fmu"))
    log.info("wrote %s (%d FMUs, %d files)", path, n_fmu, len(files))
    return path


def check_exportable(diagram: Diagram, nested: bool) -> None:
    """Refuse, in one line naming the connection or port, what this export cannot write: a
    String or Binary connection or exposure (its connectors are numeric; SSP 1.0 has String
    and Binary connectors, but the export writes none), an FMU unit's port of a type without an
    SSP 1.0 connector type (64-bit integers: ``ssc:Integer`` is 32-bit), and, in the flat form
    (one FMU built per symbolic block), an FMU unit."""
    flat = diagram.flatten()
    for (dst, port), drv in flat.value_drivers.items():
        kind = flat.leaves[dst].block.input_port(port).type
        src = f"external input {drv[1]}" if drv[0] == "ext" else f"{drv[1]}.{drv[2]}"
        raise FmuError(f"SSP export of {diagram.name}: connection {src} -> {dst}.{port} joins "
                       f"{kind} ports; String and Binary connections are not exportable to "
                       "SSP; allowed: numeric connections (leave the value ports unconnected)")
    for name, (p, port) in flat.ext_outputs.items():
        kind = flat.leaves[p].block.output_port(port).type
        if kind != "Real":
            raise FmuError(f"SSP export of {diagram.name}: output {name} exposes {p}.{port}, a "
                           f"{kind} port; String and Binary ports are not exportable to SSP; "
                           "allowed: numeric outputs")
    for p, leaf in flat.leaves.items():
        if not isinstance(leaf.block, FmuUnit):
            continue
        if not nested:
            raise FmuError(f"SSP export of {diagram.name}: {p} is an FMU unit "
                           f"({leaf.block.path.name}); the flat form builds one FMU per "
                           "symbolic block; allowed: the nested form (nested=True, --nested), "
                           "which references the unit's FMU")
        for item in leaf.block.inputs + leaf.block.outputs:
            v = leaf.block.port_variables[item.name]
            if v.type not in SSP_TYPE:
                raise FmuError(f"SSP export of {diagram.name}: {p}.{item.name} has type {v.type}, "
                               "which has no SSP 1.0 connector type; allowed: Real, Float32, "
                               "Integer types up to 32 bits, Boolean, Enumeration")


def write_archive(path: Path, files: dict[str, str | Path]) -> None:
    """Zip ``files`` (archive name -> text, or a file to copy) into ``path``, atomically."""
    with atomic_path(path) as part, zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, content in files.items():
            if isinstance(content, str):
                zf.writestr(name, content)
            else:
                zf.write(content, name)


def ssp_step(path: Path | str) -> float | None:
    """The communication step recorded in an SSP written by :func:`export_ssp` (else None)."""
    with zipfile.ZipFile(path) as zf:
        return recorded_step(ET.fromstring(zf.read("SystemStructure.ssd")))


def simulate_with_fmpy(path: Path | str, t_end: float, step: float, inputs: dict | None = None):
    """fmpy's SSP simulation (structured array with ``time``; see :func:`fmpy_rows`), with the
    SSP's parameter bindings applied (fmpy 0.3 reads them but leaves them out)."""
    values = bound_values(path)
    params = SimpleNamespace(parameters=[SimpleNamespace(name=k, value=v)
                                         for k, v in values.items()]) if values else None
    return simulate_ssp(str(path), stop_time=t_end, step_size=step, input=dict(inputs or {}),
                        parameter_set=params)


def fmpy_rows(result: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, row indices) of fmpy's SSP result on the master's grid: fmpy's row at ``time=t``
    holds the values at ``t + step``."""
    times = result["time"] + step
    return np.rint(times / step) * step, np.arange(len(result))


def _one_step_late(value, step: float, name: str):
    fn = external_input_function(name, 0.0 if value is None else value)
    return lambda t: fn(t - step) if t >= step - 1e-12 * step else np.zeros(1)


def project_equivalent(path: Path | str, t_end: float, step: float, *,
                       inputs: dict | None = None):
    """The project's master on the SSP's FMUs with fmpy's data flow (Jacobi, connectors start
    at 0, system inputs one step late, and 0 where ``inputs`` gives none).

    Returns a :class:`SimResult` whose ``"<component path>.<port>"`` columns and system outputs
    carry the same names as fmpy's columns; row ``k + 1`` matches fmpy's row ``k``
    (:func:`fmpy_rows`)."""
    d = import_ssp(path, step=step)
    delayed = {name: _one_step_late((inputs or {}).get(name), step, name)
               for name in d.inputs_exposed}
    return cosimulate(d, t_end, step, ordering="jacobi", order="diagram", initial="zero",
                      inputs=delayed)
