"""Read an SSP 1.0 or 2.0 file (:mod:`.ssp_version`): validate it against the SSP XSDs, build a
diagram of FMU units.

:func:`import_ssp` mirrors the system structure: a nested ``System`` becomes a subsystem
(a :class:`~cpgblocks.core.diagram.Diagram`), a ``Component`` an
:class:`~cpgblocks.cosim.fmu_unit.FmuUnit`, a ``Connection`` a wire or an exposed port. The
parameter bindings (SSV files or inline parameter sets, on components and on systems with
hierarchical names, higher levels taking precedence as SSP 1.0 says) become the units' start
values. What the reader refuses, with the element named: components that are not FMUs (nested
SSP/SSD files), parameter mappings, connections with transformations, and system connectors
that two connections drive.

:func:`validate_ssp` checks the SSD and every SSV against the XSDs fmpy ships
(``fmpy/ssp/schema``); :func:`bound_values` gives fmpy's simulator the bindings, which fmpy 0.3
reads but does not apply.
"""

from __future__ import annotations

import shutil
import tempfile
import weakref
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

import fmpy
import fmpy.ssp
from lxml import etree

from cpgblocks.core import archive
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.fmu_unit import FmuUnit, port_name
from cpgblocks.cosim.ssp_nested import ANNOTATION_TYPE, NS, q
from cpgblocks.cosim.ssp_version import as_ssp1

FMU_TYPE = "application/x-fmu-sharedlibrary"


def schema_dir() -> Path:
    """The SSP 1.0 XSDs shipped with fmpy."""
    return Path(fmpy.ssp.__file__).parent / "schema"


def validate_ssp(path: Path | str) -> list[str]:
    """Schema problems of the SSD and of every ``.ssv`` in the archive (empty: valid)."""
    problems = []
    schemas = {"ssd": "SystemStructureDescription.xsd",
               "ssv": "SystemStructureParameterValues.xsd"}
    with zipfile.ZipFile(path) as zf:
        names = ["SystemStructure.ssd"] + sorted(n for n in zf.namelist() if n.endswith(".ssv"))
        if "SystemStructure.ssd" not in zf.namelist():
            return [f"{path}: no SystemStructure.ssd"]
        for name in names:
            schema = etree.XMLSchema(file=str(schema_dir() / schemas[name.rsplit(".", 1)[1]]))
            try:
                doc = etree.fromstring(as_ssp1(zf.read(name), name), _SAFE_PARSER)
            except etree.XMLSyntaxError as exc:
                problems.append(f"{name}: not well-formed XML: {exc}")
                continue
            if not schema.validate(doc):
                problems.extend(f"{name} line {e.line}: {e.message}" for e in schema.error_log)
            if name == "SystemStructure.ssd":
                problems += _source_problems(doc)
    return problems


#: No entity is expanded, nothing fetched, no huge documents: the SSD is another's file.
_SAFE_PARSER = etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False,
                               load_dtd=False)


def _source_problems(doc) -> list[str]:
    out = []
    for comp in doc.iter(q("ssd", "Component")):
        if comp.get("type", FMU_TYPE) != FMU_TYPE:  # refused by its type on import
            continue
        source = comp.get("source")
        why = source_problem(source)  # a missing FMU is an import error, not a schema one
        if why:
            out.append(f"SystemStructure.ssd: component {comp.get('name')} {why}")
    return out


#: SSV 1.0 parameter types and their values (Enumeration by item name; Binary as xs:hexBinary,
#: which a Binary start value takes as hex text)
_SSV_TYPES = {"Real": float, "Integer": int, "Boolean": lambda raw: raw in ("true", "1"),
              "Enumeration": str, "String": str, "Binary": str}


def _read_parameter_set(zf: zipfile.ZipFile, binding: ET.Element, where: str) -> dict[str, Any]:
    if binding.find("ssd:ParameterMapping", NS) is not None:
        raise FmuError(f"SSP import: {where}: ParameterMapping is not supported; allowed: "
                       "parameter sets whose names are the variables' own")
    sets = []
    source = binding.get("source")
    if source is not None:
        try:
            sets.append(ET.fromstring(as_ssp1(zf.read(source), source)))
        except KeyError:
            raise FmuError(f"SSP import: {where}: parameter source {source!r} is not in the "
                           "archive") from None
    sets.extend(binding.findall("ssd:ParameterValues/ssv:ParameterSet", NS))
    prefix = binding.get("prefix") or ""
    values: dict[str, Any] = {}
    for ps in sets:
        for p in ps.findall("ssv:Parameters/ssv:Parameter", NS):
            for kind, read in _SSV_TYPES.items():
                el = p.find(f"ssv:{kind}", NS)
                if el is not None:
                    values[prefix + p.get("name")] = read(el.get("value"))
                    break
            else:
                raise FmuError(f"SSP import: {where}: parameter {p.get('name')!r} has a type "
                               f"other than {', '.join(_SSV_TYPES)}")
    return values


def read_bindings(zf: zipfile.ZipFile, system: ET.Element, prefix: str = ""
                  ) -> dict[str, dict[str, Any]]:
    """Component path -> {FMU variable: value}, from every binding in ``system`` and below."""
    out: dict[str, dict[str, Any]] = {}
    components: list[str] = []
    for el in system.findall("ssd:Elements/*", NS):
        name = f"{prefix}{el.get('name')}"
        if el.tag == q("ssd", "System"):
            for path, vals in read_bindings(zf, el, f"{name}.").items():
                out.setdefault(path, {}).update(vals)
                components.append(path)
        elif el.tag == q("ssd", "Component"):
            components.append(name)
            for b in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
                out.setdefault(name, {}).update(_read_parameter_set(zf, b, name))
    # a system's binding names are hierarchical ("C.P" for component C); it takes precedence
    for b in system.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        for hname, value in _read_parameter_set(zf, b, prefix or "root system").items():
            full = f"{prefix}{hname}"
            owner = max((c for c in components if full.startswith(c + ".")), key=len,
                        default=None)
            if owner is not None:  # SSP: names that match no variable are ignored
                out.setdefault(owner, {})[full[len(owner) + 1:]] = value
    return out


def ssp_step(root: ET.Element) -> float | None:
    """The communication step of the ``org.cpgblocks.cosim`` annotation, else None."""
    for ann in root.iter(q("ssc", "Annotation")):
        if ann.get("type") == ANNOTATION_TYPE:
            cs = ann.find("CoSimulation")
            if cs is not None and cs.get("communicationStepSize"):
                return float(cs.get("communicationStepSize"))
    return None


def stop_time(path: Path | str) -> float | None:
    """The ``DefaultExperiment`` stop time of the SSP file ``path`` (None if it has none)."""
    with zipfile.ZipFile(path) as zf:
        de = _parse_ssd(zf, Path(path)).find("ssd:DefaultExperiment", NS)
    value = de.get("stopTime") if de is not None else None
    return float(value) if value else None


def import_ssp(path: Path | str, *, step: float | None = None, validate: bool = True,
               workdir: Path | str | None = None) -> Diagram:
    """The SSP file ``path`` as a diagram of :class:`FmuUnit` s stepped at ``step`` (default:
    the step recorded by this project's export, else each FMU's DefaultExperiment step).

    The FMUs are unpacked into ``workdir`` (default: a temporary folder removed with the
    diagram). Raises :class:`FmuError` naming the element for what it cannot read."""
    path = Path(path)
    root, step, bindings = _read_ssd(path, step, validate)
    unzip = archive.extract(path, workdir, what=f"SSP {path}", prefix="cpgblocks-ssp-")
    system = root.find("ssd:System", NS)
    try:
        diagram = _System(unzip, step, bindings).build(
            system, "", system.get("name") or root.get("name") or path.stem)
    except BaseException:
        if workdir is None:  # nothing of a failed import stays in $TMPDIR
            shutil.rmtree(unzip, ignore_errors=True)
        raise
    if workdir is None:
        weakref.finalize(diagram, shutil.rmtree, str(unzip), True)
    return diagram


def _read_ssd(path: Path, step: float | None, validate: bool
              ) -> tuple[ET.Element, float | None, dict[str, dict[str, Any]]]:
    """The SSD root of the SSP file ``path``, the step to use and the components' bindings."""
    if not path.is_file():
        raise FmuError(f"SSP import: file {str(path)!r} does not exist")
    try:
        zf = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        raise FmuError(f"SSP import: {path} is not a zip archive (an .ssp file is one)") from None
    with zf:
        if validate:
            problems = validate_ssp(path)
            if problems:
                raise FmuError(f"SSP import: {path.name} does not validate against the SSP 1.0 "
                               "schema: " + "; ".join(problems[:5]) + " (validate=False, or "
                               "--no-validate on the command line, reads it anyway)")
        root = _parse_ssd(zf, path)
        return root, step or ssp_step(root), read_bindings(zf, root.find("ssd:System", NS))


class _System:
    """Builds the diagram of one SSD ``System`` element, its nested systems included."""

    def __init__(self, unzip: Path, step: float | None,
                 bindings: dict[str, dict[str, Any]]) -> None:
        self.unzip, self.step, self.bindings = unzip, step, bindings

    def build(self, system: ET.Element, prefix: str, name: str) -> Diagram:
        d = Diagram(name, system.get("description") or "")
        units = self.elements(d, system, prefix)
        self.connections(d, system, prefix, units)
        return d

    def elements(self, d: Diagram, system: ET.Element, prefix: str) -> dict[str, FmuUnit]:
        """Adds the system's elements to ``d``; its FMU units by name."""
        units: dict[str, FmuUnit] = {}
        for el in system.findall("ssd:Elements/*", NS):
            ename = el.get("name")
            where = f"{prefix}{ename}"
            if not ename or not ename.isidentifier():
                raise FmuError(f"SSP import: element name {where!r} is not an identifier")
            if el.tag == q("ssd", "System"):
                d.add(ename, self.build(el, f"{where}.", ename))
            elif el.tag == q("ssd", "Component"):
                kind = el.get("type", FMU_TYPE)
                if kind != FMU_TYPE:
                    raise FmuError(f"SSP import: component {where} has type {kind}; allowed: "
                                   f"{FMU_TYPE}")
                unit = FmuUnit(component_source(self.unzip, el.get("source"), where),
                               period=self.step, start_values=self.bindings.get(where, {}),
                               name=ename)
                units[ename] = unit
                d.add(ename, unit)
            else:
                raise FmuError(f"SSP import: {where}: {el.tag.rsplit('}')[-1]} elements are not "
                               "supported; allowed: Component, System")
        return units

    @staticmethod
    def connections(d: Diagram, system: ET.Element, prefix: str,
                    units: dict[str, FmuUnit]) -> None:
        """Wires ``d`` as the system's connections say and exposes its connectors."""

        def ref(element: str | None, connector: str) -> str:
            if element in units:
                return f"{element}.{port_name(connector)}"
            return f"{element}.{connector}"

        exposed_in: dict[str, list[str]] = {}
        kinds = {c.get("name"): c.get("kind")
                 for c in system.findall("ssd:Connectors/ssd:Connector", NS)}
        for c in system.findall("ssd:Connections/ssd:Connection", NS):
            # an empty element names the system itself (OMSimulator writes endElement="")
            se, sc, ee, ec = (c.get(a) or None for a in ("startElement", "startConnector",
                                                         "endElement", "endConnector"))
            if len(c):
                raise FmuError(f"SSP import: connection {se}.{sc} -> {ee}.{ec} in "
                               f"{prefix or 'the root system'} has a transformation; allowed: "
                               "plain connections")
            if se is None and ee is None:
                raise FmuError(f"SSP import: connection {sc} -> {ec} in {prefix or 'root'} "
                               "joins two system connectors; allowed: through an element")
            if se is None:
                exposed_in.setdefault(sc, []).append(ref(ee, ec))
            elif ee is None:
                d.expose_output(ec, ref(se, sc))
            else:
                d.connect(ref(se, sc), ref(ee, ec))
        for cname, kind in kinds.items():
            if kind in ("input", "parameter") or cname in exposed_in:
                d.expose_input(cname, *exposed_in.get(cname, []))


def _parse_ssd(zf: zipfile.ZipFile, path: Path) -> ET.Element:
    try:
        root = ET.fromstring(as_ssp1(zf.read("SystemStructure.ssd"), "SystemStructure.ssd"))
    except KeyError:
        raise FmuError(f"SSP import: {path} has no SystemStructure.ssd") from None
    except ET.ParseError as exc:  # also entities and excessive nesting, which expat refuses
        raise FmuError(f"SSP import: {path}: SystemStructure.ssd is not well-formed XML "
                       f"({exc})") from None
    if root.tag != q("ssd", "SystemStructureDescription") or root.find("ssd:System", NS) is None:
        raise FmuError(f"SSP import: {path}: SystemStructure.ssd is not an SSP 1.0 system "
                       f"structure (root element {root.tag!r}, no ssd:System in it)")
    return root


def source_problem(source: str | None) -> str | None:
    """Why a component's ``source`` cannot name an FMU inside the archive (None: it can)."""
    if not source:
        return "has no source"
    pure = PurePosixPath(source)
    if pure.is_absolute() or "\\" in source or ":" in source or ".." in pure.parts:
        return f"has source {source!r} outside the archive; allowed: a path inside it"
    return None


def component_source(unzip: Path, source: str | None, where: str) -> Path:
    """The extracted FMU of component ``where``: a file inside the archive, never outside."""
    why = source_problem(source)
    path = (unzip / (source or "")).resolve()
    if why is None and not path.is_file():
        why = f"has source {source!r}, which is not in the archive"
    if why is None and unzip.resolve() not in path.parents:
        why = f"has source {source!r} outside the archive"
    if why:
        raise FmuError(f"SSP import: component {where} {why}")
    return path


def bound_values(path: Path | str) -> dict[str, Any]:
    """Every bound value as ``"<component path>.<variable>"`` -> value (for fmpy's
    ``simulate_ssp(parameter_set=…)``, which applies names by component path)."""
    with zipfile.ZipFile(path) as zf:
        root = _parse_ssd(zf, Path(path))
        bindings = read_bindings(zf, root.find("ssd:System", NS))
    return {f"{comp}.{var}": value for comp, vals in bindings.items()
            for var, value in vals.items()}


def fmpy_limits(path: Path | str) -> list[str]:
    """Why fmpy 0.3's SSP simulator cannot run the SSP file ``path`` (empty: it can). It
    co-simulates FMI 1 and 2 co-simulation FMUs only."""
    reasons = []
    with zipfile.ZipFile(path) as zf:
        root = _parse_ssd(zf, Path(path))
        for comp in root.iter(q("ssd", "Component")):
            source = comp.get("source")
            with tempfile.TemporaryDirectory() as tmp:
                try:
                    fmu = zf.extract(source, tmp)
                except KeyError:
                    reasons.append(f"{comp.get('name')}: {source} is not in the archive")
                    continue
                md = fmpy.read_model_description(fmu, validate=False)
            if md.fmiVersion not in ("1.0", "2.0"):
                reasons.append(f"{comp.get('name')}: FMI {md.fmiVersion}")
            elif md.coSimulation is None:
                reasons.append(f"{comp.get('name')}: model exchange only")
    return reasons
