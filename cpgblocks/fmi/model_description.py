"""``modelDescription.xml`` for FMI 2.0 and FMI 3.0, written from an :class:`FmuSpec`."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

from cpgblocks.core.errors import FmuError
from cpgblocks.core.units import base_unit
from cpgblocks.fmi.spec import FmuSpec, Variable

GENERATION_TOOL = "cpgblocks"
LOG_CATEGORIES = (
    ("logEvents", "debug messages (enabled with loggingOn)"),
    ("logStatusWarning", "warnings"),
    ("logStatusDiscard", "discarded calls"),
    ("logStatusError", "errors: misuse, bad values, non-finite states"),
)

def _num(x: float) -> str:
    return repr(float(x))


def _unit_definitions(root: ET.Element, spec: FmuSpec) -> None:
    units = sorted({v.unit for v in spec.variables if v.unit})
    if not units:
        return
    ud = ET.SubElement(root, "UnitDefinitions")
    for u in units:
        el = ET.SubElement(ud, "Unit", name=u)
        bu = base_unit(u)
        if bu is not None:
            factor, exps = bu
            attrs = {k: str(v) for k, v in exps.items()}
            if factor != 1.0:
                attrs["factor"] = _num(factor)
            ET.SubElement(el, "BaseUnit", attrs)


def _log_categories(root: ET.Element) -> None:
    lc = ET.SubElement(root, "LogCategories")
    for name, desc in LOG_CATEGORIES:
        ET.SubElement(lc, "Category", name=name, description=desc)


def _common_attrs(v: Variable, vr: int, version: int) -> dict[str, str]:
    a = {"name": v.name, "valueReference": str(vr)}
    if v.description:
        a["description"] = v.description
    a["causality"] = v.causality
    a["variability"] = v.variability
    if v.initial and not (version == 2 and v.causality == "parameter"):
        a["initial"] = v.initial
    return a


def _type_attrs(spec: FmuSpec, v: Variable, version: int) -> dict[str, str]:
    a: dict[str, str] = {}
    if v.unit:
        a["unit"] = v.unit
    if math.isfinite(v.min):
        a["min"] = _num(v.min)
    if math.isfinite(v.max):
        a["max"] = _num(v.max)
    if v.derivative_of:
        ref = spec.vr(v.derivative_of)
        a["derivative"] = str(ref + 1 if version == 2 else ref)
    if v.start is not None and v.initial != "calculated":
        a["start"] = _num(v.start)
    return a


def _deps(spec: FmuSpec, name: str, version: int) -> dict[str, str]:
    deps = spec.dependencies.get(name)
    if deps is None:
        return {}
    refs = [spec.vr(d) + (1 if version == 2 else 0) for d in deps]
    return {"dependencies": " ".join(str(r) for r in sorted(refs))}


def _initial_unknowns(spec: FmuSpec) -> list[str]:
    outs = [n for n in spec.outputs if spec.var(n).initial == "calculated"]
    return outs + spec.derivatives


def _shared_elements(root: ET.Element, spec: FmuSpec) -> ET.Element:
    """Unit definitions, log categories and the default experiment, the same in FMI 2 and 3;
    returns the (empty) ``ModelVariables`` element that follows them."""
    _unit_definitions(root, spec)
    _log_categories(root)
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="10.0",
                  stepSize=_num(spec.default_step))
    return ET.SubElement(root, "ModelVariables")


def fmi2(spec: FmuSpec, source_files: list[str]) -> str:
    """The FMI 2.0 ``modelDescription.xml`` text (ME and CS)."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": spec.name,
        "guid": spec.token,
        "description": spec.description,
        "generationTool": GENERATION_TOOL,
        "version": spec.version,
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0",
    })
    caps = {"canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
            "providesDirectionalDerivative": "true"}
    me = ET.SubElement(root, "ModelExchange", {"modelIdentifier": spec.name,
                                                "completedIntegratorStepNotNeeded": "false",
                                                **caps})
    cs = ET.SubElement(root, "CoSimulation", {"modelIdentifier": spec.name,
                                               "canHandleVariableCommunicationStepSize": "true",
                                               **caps})
    for el in (me, cs):
        sf = ET.SubElement(el, "SourceFiles")
        for f in source_files:
            ET.SubElement(sf, "File", name=f)
    mv = _shared_elements(root, spec)
    for i, v in enumerate(spec.variables):
        sv = ET.SubElement(mv, "ScalarVariable", _common_attrs(v, i, 2))
        ET.SubElement(sv, "Real", _type_attrs(spec, v, 2))
    ms = ET.SubElement(root, "ModelStructure")
    if spec.outputs:
        outs = ET.SubElement(ms, "Outputs")
        for n in spec.outputs:
            ET.SubElement(outs, "Unknown", {"index": str(spec.vr(n) + 1), **_deps(spec, n, 2)})
    if spec.states:
        ders = ET.SubElement(ms, "Derivatives")
        for n in spec.derivatives:
            ET.SubElement(ders, "Unknown", {"index": str(spec.vr(n) + 1), **_deps(spec, n, 2)})
    init = _initial_unknowns(spec)
    if init:
        iu = ET.SubElement(ms, "InitialUnknowns")
        for n in sorted(init, key=spec.vr):
            ET.SubElement(iu, "Unknown", index=str(spec.vr(n) + 1))
    return xml_document(root)


def fmi3(spec: FmuSpec) -> str:
    """The FMI 3.0 ``modelDescription.xml`` text (ME and CS)."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0",
        "modelName": spec.name,
        "instantiationToken": spec.token,
        "description": spec.description,
        "generationTool": GENERATION_TOOL,
        "version": spec.version,
        "variableNamingConvention": "structured",
    })
    caps = {"canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
            "providesDirectionalDerivatives": "true", "providesAdjointDerivatives": "true"}
    ET.SubElement(root, "ModelExchange", {"modelIdentifier": spec.name,
                                           "needsCompletedIntegratorStep": "true", **caps})
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": spec.name,
        "canHandleVariableCommunicationStepSize": "true",
        "fixedInternalStepSize": _num(spec.default_step),
        "hasEventMode": "false",
        **caps,
    })
    mv = _shared_elements(root, spec)
    for i, v in enumerate(spec.variables):
        ET.SubElement(mv, "Float64", {**_common_attrs(v, i, 3), **_type_attrs(spec, v, 3)})
    ms = ET.SubElement(root, "ModelStructure")
    for n in spec.outputs:
        ET.SubElement(ms, "Output", {"valueReference": str(spec.vr(n)), **_deps(spec, n, 3)})
    for n in spec.derivatives:
        ET.SubElement(ms, "ContinuousStateDerivative",
                      {"valueReference": str(spec.vr(n)), **_deps(spec, n, 3)})
    for n in sorted(_initial_unknowns(spec), key=spec.vr):
        ET.SubElement(ms, "InitialUnknown", valueReference=str(spec.vr(n)))
    return xml_document(root)


def model_description(spec: FmuSpec, fmi_version: int, source_files: list[str]) -> str:
    if fmi_version == 2:
        return fmi2(spec, source_files)
    if fmi_version == 3:
        return fmi3(spec)
    raise FmuError(f"FMU {spec.name}: FMI version {fmi_version!r} is not 2 or 3")


def xml_document(root: ET.Element) -> str:
    """``root`` as an indented UTF-8 XML document with its declaration."""
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") \
        + "\n"
