"""SSP 1.0 and 2.0 files read alike (an SSD with ``version="2.0"``, as OMSimulator writes it),
by ``import_ssp`` and by ``cpgblocks ssp import``. The SSD is written here by hand around the
Reference FMU Dahlquist (der(x) = -k x), with a parameter binding of k."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from cpgblocks.cli import main
from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.master import cosimulate
from cpgblocks.cosim.ssp_import import import_ssp, validate_ssp

DAHLQUIST = Path(__file__).parents[1] / "data" / "reference_fmus" / "fmi2" / "Dahlquist.fmu"
SSP1 = "http://ssp-standard.org/SSP1"

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="{ns}/SystemStructureCommon"
    xmlns:ssd="{ns}/SystemStructureDescription" xmlns:ssv="{ns}/SystemStructureParameterValues"
    version="{version}" name="decay">
  <ssd:System name="root">
    <ssd:Connectors>
      <ssd:Connector name="x" kind="output"><ssc:Real/></ssd:Connector>
    </ssd:Connectors>
    <ssd:Elements>
      <ssd:Component name="plant" source="resources/Dahlquist.fmu">
        <ssd:Connectors>
          <ssd:Connector name="x" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="{version}" name="values">
                <ssv:Parameters>
                  <ssv:Parameter name="k"><ssv:Real value="2"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="plant" startConnector="x" endConnector="x"/>
    </ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""


def write_ssp(path: Path, version: str, ns: str = SSP1) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", SSD.format(version=version, ns=ns))
        zf.write(DAHLQUIST, "resources/Dahlquist.fmu")
    return path


@pytest.mark.parametrize("version, ns", [("1.0", SSP1), ("2.0", SSP1),
                                         ("2.0", "http://ssp-standard.org/SSP2")])
def test_ssp_1_and_2_read_alike(tmp_path, version, ns):
    path = write_ssp(tmp_path / "decay.ssp", version, ns)
    assert validate_ssp(path) == []
    d = import_ssp(path, step=0.1)
    res = cosimulate(d, 1.0, 0.1)
    # the FMU's own forward Euler at its step 0.1 s with k = 2 from the binding: x_k = 0.8^k
    assert np.allclose(res["x"], 0.8 ** np.arange(11), rtol=1e-14, atol=0)


def test_cli_reads_ssp_2(tmp_path, capsys):
    path = write_ssp(tmp_path / "decay.ssp", "2.0")
    assert main(["ssp", "import", str(path), "--step", "0.1", "--simulate", "1",
                 "--ordering", "jacobi-feedthrough"]) == 0
    out = capsys.readouterr().out
    assert "x(t = 1 s) = 0.107374182" in out  # 0.8^10


def test_other_versions_are_refused_by_name(tmp_path, capsys):
    path = write_ssp(tmp_path / "decay.ssp", "3.0")
    with pytest.raises(FmuError, match=r"SystemStructure.ssd has version '3.0'; allowed: SSP "
                                       r"1.x or 2.x"):
        import_ssp(path)
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("SystemStructure.ssd", SSD.format(version="1.0", ns=SSP1).replace(
            "<ssd:Elements>", "<ssd:Elements><ssd:Bogus/>"))
        zf.write(DAHLQUIST, "resources/Dahlquist.fmu")
    assert main(["ssp", "import", str(bad)]) == 2
    assert "--no-validate" in capsys.readouterr().err
