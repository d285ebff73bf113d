"""Every exported block and composite: validation, contents and agreement with the project."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile

import fmpy
import fmpy.validation
import numpy as np
import pytest

from cpgblocks.core.errors import FmuError
from cpgblocks.fmi.catalog import COMPATIBILITY_NAMES, COMPOSITES, catalog
from cpgblocks.fmi.check import agreement, check_fmu
from cpgblocks.lowering.digest import structure_lines

NAMES = list(catalog())


def test_catalog_has_the_composites_and_the_library():
    for name in (*COMPOSITES, "RSCell", "PatternFormation", "SensoryNeuron", "Motoneuron",
                 "FrequencyLearning", "AmplitudeLearning", "InputWeightLearning", "WindowRange",
                 "SampleHold"):
        assert name in NAMES


def _variables(path) -> list[tuple]:
    md = fmpy.read_model_description(str(path))
    return [(v.name, v.causality, v.variability, v.start, v.unit, v.valueReference,
             v.description) for v in md.modelVariables]


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("old", sorted(COMPATIBILITY_NAMES))
def test_a_compatibility_name_builds_the_content_of_the_new_name(fmu, old, version):
    """Existing users of the first name get the FMU they had: the new name's variables, one
    for one, and its fused system, under the old model name."""
    new = COMPATIBILITY_NAMES[old]
    assert old in NAMES and new in NAMES
    a, b = fmu(old, version), fmu(new, version)
    assert _variables(a) == _variables(b)
    assert fmpy.read_model_description(str(a)).modelName == old
    systems = [catalog()[n].make().compile().system for n in (old, new)]
    assert structure_lines(systems[0]) == structure_lines(systems[1])
    assert "compatibility name of " + new in catalog()[old].make().description


def test_the_hold_servo_is_the_hold_then_the_servo():
    """PepperJointHoldServo from the Python factory: the block PepperJointServo behind the
    hold, which passes the command on only at the 20 ms hits."""
    from cpgblocks.robot.servo import PepperJointServo, pepper_joint_hold_servo

    d = pepper_joint_hold_servo()
    assert set(d.blocks) == {"hold", "servo"} and isinstance(d.blocks["servo"], PepperJointServo)
    res = d.compile().simulate(0.05, 1e-3, inputs={"cmd": lambda t: t}, backend="python")
    held = res["hold.y"]
    # a ramp cmd = t, sampled at 0, 0.02 and 0.04 s and held in between
    assert held == pytest.approx(np.floor(res.time / 0.02 + 1e-9) * 0.02, abs=1e-12)
    joint = pepper_joint_hold_servo("LElbowYaw", tau=0.1)
    assert joint.blocks["servo"].joint.name == "LElbowYaw"
    assert {p.name: float(p.value) for p in joint.compile().system.params}["servo.tau"] == 0.1


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", NAMES)
def test_validates(fmu, name, version):
    assert fmpy.validation.validate_fmu(str(fmu(name, version))) == []


@pytest.mark.parametrize("mode", ["cs", "me"])
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", NAMES)
def test_agrees_with_the_project_simulation(fmu, compiled, name, version, mode):
    assert agreement(fmu(name, version), compiled(name), mode, t_end=1.0) <= 1e-9


@pytest.mark.parametrize("mode", ["cs", "me"])
@pytest.mark.parametrize("name", [n for n in NAMES if catalog()[n].kind == "composite"])
def test_composites_agree_with_the_native_path_too(fmu, compiled, name, mode):
    # the FMUs are checked against the Python path; the composites also against native C
    assert agreement(fmu(name, 3), compiled(name), mode, t_end=1.0, backend="native") <= 1e-9


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", [n for n in NAMES if catalog()[n].make().inputs])
def test_agrees_with_time_varying_inputs_in_model_exchange(fmu, compiled, name, version):
    assert agreement(fmu(name, version), compiled(name), "me", t_end=1.0, varying=True) <= 1e-9


@pytest.mark.parametrize("version", [2, 3])
def test_archive_contents(fmu, version):
    path = fmu("JointCPG", version)
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        plat = "linux64" if version == 2 else "x86_64-linux"
        assert f"binaries/{plat}/JointCPG.so" in names
        for f in ("model.c", "config.h", "instance.c", "model.h", "model_info.c", "model_info.h",
                  f"fmi{version}Functions.c", "sampled.h", f"fmi{version}Functions.h"):
            assert f"sources/{f}" in names
        if version == 3:
            bd = ET.fromstring(zf.read("sources/buildDescription.xml"))
            srcs = {e.get("name") for e in bd.iter("SourceFile")}
            assert srcs == {"fmi3Functions.c", "instance.c", "model.c", "model_info.c"}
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


@pytest.mark.parametrize("mode", ["cs", "me"])
@pytest.mark.parametrize("version", [2, 3])
def test_agrees_with_changed_parameters(fmu, compiled, version, mode):
    c = compiled("JointCPG")
    names = [p.name for p in c.system.params]
    changed = {n: float(p.value) * 1.3 for n, p in zip(names, c.system.params, strict=True)
               if n.endswith(("tau_m", "tau_s")) and float(p.value) > 0}
    assert len(changed) >= 2
    err = agreement(fmu("JointCPG", version), c, mode, t_end=1.0, params=changed)
    assert err <= 1e-9
    # and the change matters
    inputs = {n: 0.4 for n in c.flat.ext_inputs}
    r0 = c.simulate(1.0, 1e-3, inputs=inputs)
    r1 = c.simulate(1.0, 1e-3, inputs=inputs, params=changed)
    assert max(abs(r0["sigma_s"] - r1["sigma_s"])) > 1e-6


@pytest.mark.parametrize("version", [2, 3])
def test_generated_fmu_instances_are_independent(fmu, version):
    import numpy as np
    from fmi_capture import initialise, open_fmu

    path = fmu("JointCPG", version)
    a, b = open_fmu(path, version, name="a"), open_fmu(path, version, name="b")
    tau = next(n for n in a.vr if n.endswith("E.tau_m"))
    b.set([tau], [0.6])
    for o in (a, b):
        initialise(o)
        o.set(["F"], [0.4])
    for k in range(300):
        a.fmu.doStep(k * 0.01, 0.01)
        b.fmu.doStep(k * 0.01, 0.01)
    ya, yb = a.get(["sigma_s"]), b.get(["sigma_s"])
    solo = open_fmu(path, version, name="solo")
    initialise(solo)
    solo.set(["F"], [0.4])
    for k in range(300):
        solo.fmu.doStep(k * 0.01, 0.01)
    assert solo.get(["sigma_s"]) == ya  # a is unaffected by b
    assert not np.isclose(ya[0], yb[0])
    for o in (a, b, solo):
        o.fmu.terminate()
        o.fmu.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_rebuilds_from_its_sources(fmu, tmp_path, version):
    """The documented one-line rebuild from sources/ gives a binary with the same results."""
    import shutil
    import subprocess

    import numpy as np

    from cpgblocks.fmi.check import simulate_fmu

    path = fmu("JointCPG", version)
    src = tmp_path / "unzipped"
    with zipfile.ZipFile(path) as zf:
        zf.extractall(src)
    plat = "linux64" if version == 2 else "x86_64-linux"
    so = src / "binaries" / plat / "JointCPG.so"
    so.unlink()
    c_files = sorted(str(p) for p in (src / "sources").glob("*.c"))
    subprocess.run(["cc", "-std=c99", "-O2", "-shared", "-fPIC", "-fvisibility=hidden", "-I",
                    str(src / "sources"), "-o", str(so), *c_files, "-lm", "-lpthread"],
                   check=True)
    rebuilt = tmp_path / "JointCPG.fmu"
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", src)
    rebuilt.with_suffix(".zip").rename(rebuilt)
    a = simulate_fmu(path, "cs", 0.5, 1e-3, {"F": 0.3})
    b = simulate_fmu(rebuilt, "cs", 0.5, 1e-3, {"F": 0.3})
    for name in a.dtype.names:
        np.testing.assert_array_equal(a[name], b[name])


def test_an_unknown_reference_backend_is_a_usage_error(fmu, compiled):
    with pytest.raises(FmuError, match=r"backend = 'c' is not one of auto, python, native"):
        check_fmu(fmu("Gain", 3), compiled("Gain"), backend="c")
    with pytest.raises(FmuError, match=r"backend = 'c' is not one of"):
        agreement(fmu("Gain", 3), compiled("Gain"), "cs", backend="c")
