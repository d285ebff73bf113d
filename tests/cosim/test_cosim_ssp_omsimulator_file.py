"""An SSP written by OMSimulator (``tests/data/omsimulator_ssp/``: two Reference FMU
Dahlquist components, k = 1 and k bound to 2) read by ``import_ssp`` and ``cpgblocks ssp
import`` and simulated against fmusim's result and the closed form of the FMU's forward Euler."""

from __future__ import annotations

import csv
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import oms_harness
import pytest

from cpgblocks.cli import main
from cpgblocks.cosim.master import cosimulate
from cpgblocks.cosim.ssp_import import import_ssp, validate_ssp

DATA = Path(__file__).parents[1] / "data"
SSP = DATA / "omsimulator_ssp" / "Dahlquist2.ssp"
FMUSIM = DATA / "reference_fmus" / "fmusim" / "Dahlquist_fmi2_cs.csv"


def _fmusim_x() -> np.ndarray:
    with open(FMUSIM, newline="") as f:
        return np.array([float(row["x"]) for row in csv.DictReader(f)])


def test_the_file_is_omsimulators_ssp_2():
    with zipfile.ZipFile(SSP) as zf:
        root = ET.fromstring(zf.read("SystemStructure.ssd"))
    assert root.get("version") == "2.0"
    assert root.get("generationTool").startswith("OMSimulator")
    # a connection to a system connector names the system as the empty element
    ends = [c.get("endElement") for c in root.iter(
        "{http://ssp-standard.org/SSP1/SystemStructureDescription}Connection")]
    assert ends == ["", ""]


def test_import_and_simulate_against_fmusim_and_closed_form():
    assert validate_ssp(SSP) == []
    d = import_ssp(SSP)
    assert set(d.blocks) == {"d1", "d2"} and set(d.outputs_exposed) == {"x1", "x2"}
    assert d.blocks["d2"].start_values == {"k": 2.0}
    # the step is each FMU's DefaultExperiment stepSize (OMSimulator records its own step in
    # an annotation of its namespace, which SSP readers need not know)
    assert d.blocks["d1"].period == 0.1
    res = cosimulate(d, 2.0, 0.1)
    ref = _fmusim_x()
    assert len(ref) == len(res.time) == 21
    assert np.max(np.abs(res["x1"] - ref)) <= 1e-15  # fmusim 0.0.39, k = 1
    assert np.allclose(res["x2"], 0.8 ** np.arange(21), rtol=1e-14, atol=0)  # k = 2 bound


def test_cli_reads_it(capsys):
    assert main(["ssp", "import", str(SSP), "--simulate", "1"]) == 0
    out = capsys.readouterr().out
    assert "d2: Dahlquist.fmu, 0 in, 1 out, 1 bound" in out
    assert "x1(t = 1 s) = 0.34867844" in out  # 0.9^10
    assert "x2(t = 1 s) = 0.107374182" in out  # 0.8^10


@pytest.mark.parametrize("step", [[], ["--step", "0.1"]])
def test_ssp_simulate_runs_it_with_the_master_alone(capsys, step):
    # fmpy's schema check refuses an SSD of version 2.0: the master runs it alone, at the
    # FMUs' DefaultExperiment step where no --step is given
    assert main(["ssp", "simulate", str(SSP), "--t-end", "1", *step]) == 0
    out = capsys.readouterr().out
    assert "fmpy cannot simulate it (SSD version 2.0; fmpy reads SSP 1.x); the project's " \
           "master ran 10 steps of 0.1 s" in out
    assert "x1(t = 1 s) = 0.34867844" in out and "x2(t = 1 s) = 0.107374182" in out


def test_omsimulator_runs_its_file_as_the_master_does(tmp_path):
    path = oms_harness.installation()
    probe = subprocess.run([sys.executable, "-c", "import OMSimulator"], capture_output=True,
                           text=True, env={"PYTHONPATH": str(path), "PATH": ""})
    if probe.returncode != 0:
        pytest.skip(f"OMSimulator in {path} does not load here: {probe.stderr.strip()[-300:]}")
    oms = oms_harness.run_ssp(SSP, "default", 0.1, 2.0, {}, ["x1", "x2"], tmp_path)
    assert np.allclose(oms["time"], np.arange(21) * 0.1, atol=1e-12)
    ours = cosimulate(import_ssp(SSP), 2.0, 0.1, ordering="jacobi-feedthrough")
    for name in ("x1", "x2"):  # the same FMU stepped alike: equal to rounding
        assert np.max(np.abs(ours[name] - oms[name])) <= 1e-15
    assert np.allclose(oms["x2"], 0.8 ** np.arange(21), rtol=1e-14, atol=0)  # the binding
