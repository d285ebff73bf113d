"""``modelDescription.xml`` for FMI 2.0 and FMI 3.0, written from an :class:`FmuSpec`."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

from cpgblocks.core.errors import FmuError
from cpgblocks.core.units import base_unit
from cpgblocks.fmi.spec import FmuSpec, Layout, Variable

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


def _common_attrs(v: Variable, vr: int, initial: str | None, version: int) -> dict[str, str]:
    a = {"name": v.name, "valueReference": str(vr)}
    if v.description:
        a["description"] = v.description
    a["causality"] = v.causality
    a["variability"] = v.variability
    if initial and not (version == 2 and v.causality == "parameter"):
        a["initial"] = initial
    return a


def _type_attrs(layout: Layout, v: Variable, initial: str | None, version: int
                ) -> dict[str, str]:
    a: dict[str, str] = {}
    if v.unit:
        a["unit"] = v.unit
    if math.isfinite(v.min):
        a["min"] = _num(v.min)
    if math.isfinite(v.max):
        a["max"] = _num(v.max)
    if v.derivative_of:
        ref = layout.vr[v.derivative_of]
        a["derivative"] = str(ref + 1 if version == 2 else ref)
    if v.start is not None and initial != "calculated":
        a["start"] = _num(v.start)
    return a


def _deps(spec: FmuSpec, layout: Layout, name: str, version: int) -> dict[str, str]:
    deps = spec.dependencies.get(name)
    if deps is None:
        return {}
    refs = [layout.vr[d] + (1 if version == 2 else 0) for d in deps]
    return {"dependencies": " ".join(str(r) for r in sorted(refs))}


def _initial_unknowns(spec: FmuSpec, layout: Layout) -> list[str]:
    """The initial unknowns, by value reference."""
    outs = [n for n in spec.outputs if layout.initial[layout.vr[n]] == "calculated"]
    return sorted(outs + layout.derivatives, key=layout.vr.__getitem__)


def _shared_elements(root: ET.Element, spec: FmuSpec) -> ET.Element:
    """Unit definitions, log categories and the default experiment, the same in FMI 2 and 3;
    returns the (empty) ``ModelVariables`` element that follows them."""
    _unit_definitions(root, spec)
    _log_categories(root)
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="10.0",
                  stepSize=_num(spec.default_step))
    return ET.SubElement(root, "ModelVariables")


def fmi2(spec: FmuSpec, layout: Layout, source_files: list[str]) -> str:
    """The FMI 2.0 ``modelDescription.xml`` text (ME and CS)."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": spec.name,
        "guid": layout.token,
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
        initial = layout.initial[i]
        sv = ET.SubElement(mv, "ScalarVariable", _common_attrs(v, i, initial, 2))
        ET.SubElement(sv, "Real", _type_attrs(layout, v, initial, 2))
    ms = ET.SubElement(root, "ModelStructure")
    if spec.outputs:
        outs = ET.SubElement(ms, "Outputs")
        for n in spec.outputs:
            ET.SubElement(outs, "Unknown", {"index": str(layout.vr[n] + 1),
                                            **_deps(spec, layout, n, 2)})
    if spec.states:
        ders = ET.SubElement(ms, "Derivatives")
        for n in layout.derivatives:
            ET.SubElement(ders, "Unknown", {"index": str(layout.vr[n] + 1),
                                            **_deps(spec, layout, n, 2)})
    init = _initial_unknowns(spec, layout)
    if init:
        iu = ET.SubElement(ms, "InitialUnknowns")
        for n in init:
            ET.SubElement(iu, "Unknown", index=str(layout.vr[n] + 1))
    return xml_document(root)


def fmi3(spec: FmuSpec, layout: Layout) -> str:
    """The FMI 3.0 ``modelDescription.xml`` text (ME and CS)."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0",
        "modelName": spec.name,
        "instantiationToken": layout.token,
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
        initial = layout.initial[i]
        ET.SubElement(mv, "Float64", {**_common_attrs(v, i, initial, 3),
                                      **_type_attrs(layout, v, initial, 3)})
    ms = ET.SubElement(root, "ModelStructure")
    for n in spec.outputs:
        ET.SubElement(ms, "Output", {"valueReference": str(layout.vr[n]),
                                     **_deps(spec, layout, n, 3)})
    for n in layout.derivatives:
        ET.SubElement(ms, "ContinuousStateDerivative",
                      {"valueReference": str(layout.vr[n]), **_deps(spec, layout, n, 3)})
    for n in _initial_unknowns(spec, layout):
        ET.SubElement(ms, "InitialUnknown", valueReference=str(layout.vr[n]))
    return xml_document(root)


def model_description(spec: FmuSpec, fmi_version: int, source_files: list[str],
                      layout: Layout) -> str:
    """The ``modelDescription.xml`` text of ``spec`` (``layout``: its :meth:`FmuSpec.layout`)
    for FMI ``fmi_version``."""
    if fmi_version == 2:
        return fmi2(spec, layout, source_files)
    if fmi_version == 3:
        return fmi3(spec, layout)
    raise FmuError(f"FMU {spec.name}: FMI version {fmi_version!r} is not 2 or 3")


def xml_document(root: ET.Element) -> str:
    """``root`` as an indented UTF-8 XML document with its declaration."""
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") \
        + "\n"
