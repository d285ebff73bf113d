"""Every exported block and composite: validation, contents and agreement with the project."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile

import fmpy
import fmpy.validation
import pytest

from cpgblocks.fmi.catalog import COMPOSITES, catalog
from cpgblocks.fmi.check import agreement

NAMES = list(catalog())


def test_catalog_has_the_composites_and_the_library():
    for name in (*COMPOSITES, "RSCell", "PatternFormation", "SensoryNeuron", "Motoneuron",
                 "FrequencyLearning", "AmplitudeLearning", "InputWeightLearning", "WindowRange",
                 "SampleHold"):
        assert name in NAMES


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", NAMES)
def test_validates(fmu, name, version):
    assert fmpy.validation.validate_fmu(str(fmu(name, version))) == []


@pytest.mark.parametrize("mode", ["cs", "me"])
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", NAMES)
def test_agrees_with_the_project_simulation(fmu, compiled, name, version, mode):
    assert agreement(fmu(name, version), compiled(name), mode, t_end=1.0) <= 1e-9


@pytest.mark.parametrize("version", [2, 3])
def test_archive_contents(fmu, version):
    path = fmu("JointCPG", version)
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        plat = "linux64" if version == 2 else "x86_64-linux"
        assert f"binaries/{plat}/JointCPG.so" in names
        for f in ("model.c", "config.h", "instance.c", "model.h", f"fmi{version}Functions.c",
                  "sampled.c", f"fmi{version}Functions.h"):
            assert f"sources/{f}" in names
        if version == 3:
            bd = ET.fromstring(zf.read("sources/buildDescription.xml"))
            srcs = {e.get("name") for e in bd.iter("SourceFile")}
            assert srcs == {"fmi3Functions.c", "instance.c", "model.c", "sampled.c"}
        md = ET.fromstring(zf.read("modelDescription.xml"))
    if version == 3:
        assert md.find("CoSimulation").get("fixedInternalStepSize") == "0.001"
    units = {u.get("name") for u in md.iter("Unit")}
    assert {"s", "rad", "1"} <= units


@pytest.mark.parametrize("version", [2, 3])
def test_variables_carry_units_ranges_and_structure(fmu, compiled, version):
    md = fmpy.read_model_description(str(fmu("RSCell", version)))
    by = {v.name: v for v in md.modelVariables}
    tau = by["RSCell.tau_m"]
    assert (tau.causality, tau.variability, tau.unit) == ("parameter", "fixed", "s")
    assert float(tau.start) == 0.35 and float(tau.min) == 1e-4 and float(tau.max) == 100.0
    assert by["RSCell.V"].causality == "local" and float(by["RSCell.V"].start) == 0.0
    assert by["der(RSCell.V)"].derivative is by["RSCell.V"]
    assert by["V"].causality == "output" and by["F"].causality == "input"
    assert by["time"].causality == "independent"
    assert by["internalStepSize"].start in ("0.001", 0.001)
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert deps["V"] == {"RSCell.V"}
    dder = {u.variable.name: {d.name for d in u.dependencies} for u in md.derivatives}
    assert dder["der(RSCell.V)"] == {"RSCell.y", "y_other", "eps", "F"}
    assert not math.isnan(float(tau.start))
