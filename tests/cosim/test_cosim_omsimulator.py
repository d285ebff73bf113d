"""OMSimulator, the reference SSP implementation, loads and runs every catalog composite's SSP
(flat and nested) and is compared with the project's master on the same FMUs.

OMSimulator's fixed-step master is a Jacobi master that, within a communication point, hands
outputs with direct feedthrough on to their readers; the master's ordering that does the same,
``jacobi-feedthrough``, agrees with it to 1e-9 on every output at every point. OMSimulator runs
in a process of its own (``oms_harness.py``, ``oms_run.py``)."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import oms_harness
import pytest

from cpgblocks.cosim.master import cosimulate
from cpgblocks.cosim.ssp import export_ssp
from cpgblocks.cosim.ssp_import import import_ssp
from cpgblocks.cosim.ssp_nested import NS
from cpgblocks.fmi.catalog import catalog

H = 0.01
T = 0.5
SYSTEMS = sorted(n for n, e in catalog().items() if e.kind == "composite")
MATCHING = "jacobi-feedthrough"
#: PepperLeftArm's nested form runs each joint's loop through its subsystem's connectors,
#: which OMSimulator takes for an algebraic loop; it solves it with Jacobians by finite
#: differences (it has no directional derivative of a system connector).
OPTIONS = ("--directionalDerivatives=false",)


def _hands(name: str):
    f = 0.5 if name.endswith("H") else 0.3
    return lambda t: 0.6 * np.sin(2 * np.pi * f * t)


@pytest.fixture(scope="module")
def oms():
    path = oms_harness.installation()
    probe = subprocess.run([sys.executable, "-c", "import OMSimulator"], capture_output=True,
                           text=True, env={"PYTHONPATH": str(path), "PATH": ""})
    if probe.returncode != 0:
        pytest.skip(f"OMSimulator in {path} does not load here: {probe.stderr.strip()[-300:]}")
    return path


@pytest.fixture(scope="module")
def runs():
    return {}


def _system_name(ssp) -> str:
    """The SSD's top system, after checking that it declares every unit it names."""
    with zipfile.ZipFile(ssp) as zf:
        root = ET.fromstring(zf.read("SystemStructure.ssd"))
    used = {el.get("unit") for el in root.iter(f"{{{NS['ssc']}}}Real") if el.get("unit")}
    declared = {u.get("name") for u in root.iter(f"{{{NS['ssc']}}}Unit")}
    assert used and used <= declared, f"{ssp.name}: undeclared units {used - declared}"
    return root.find("ssd:System", NS).get("name")


@pytest.mark.slow
@pytest.mark.parametrize("form", ["flat", "nested"])
@pytest.mark.parametrize("name", SYSTEMS)
def test_omsimulator_runs_the_catalog_ssp_as_the_master_does(oms, runs, name, form, cosim_out,
                                                             tmp_path):
    ssp = export_ssp(catalog()[name].make(), tmp_path / f"{name}.ssp", step=H, t_end=T,
                     nested=form == "nested", out_dir=cosim_out / "generic")
    d = import_ssp(ssp, step=H)
    inputs = {n: _hands(n) for n in d.inputs_exposed}
    outputs = list(d.outputs_exposed)
    loaded = oms_harness.unique_names(ssp, tmp_path / f"oms_{name}.ssp") \
        if form == "nested" else ssp
    oms_res = oms_harness.run_ssp(loaded, _system_name(ssp), H, T, inputs, outputs, tmp_path,
                                  options=OPTIONS)
    assert np.allclose(oms_res["time"], np.arange(round(T / H) + 1) * H, atol=1e-12)
    assert max(np.ptp(oms_res[o]) for o in outputs) > 1e-3  # it moves: a real comparison
    runs[(name, form)] = oms_res
    ours = cosimulate(d, T, H, ordering=MATCHING, inputs=inputs)
    gap = max(float(np.max(np.abs(np.asarray(ours[o]).ravel() - oms_res[o]))) for o in outputs)
    print(f"OMSimulator vs {MATCHING}: {name} {form}: {gap:.3e}")
    assert gap <= 1e-9, f"{name} {form}: OMSimulator vs {MATCHING}: {gap:.3g}"
    if form == "flat" and name not in ("PepperJointServo", "PepperJointHoldServo"):
        # (no feedthrough between the hold-servo's units)
        # plain Jacobi delays every direct-feedthrough connection a step: the test can tell
        plain = cosimulate(d, T, H, ordering="jacobi", inputs=inputs)
        assert max(float(np.max(np.abs(np.asarray(plain[o]).ravel() - oms_res[o])))
                   for o in outputs) > 1e-6
    if form == "nested" and (name, "flat") in runs:  # one system, two files: one result
        flat = runs[(name, "flat")]
        assert max(float(np.max(np.abs(flat[o] - oms_res[o]))) for o in outputs) <= 1e-12
