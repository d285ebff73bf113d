"""What SSP export cannot write is refused up front in one line naming the connection or port:
String and Binary connections and exposures, FMU-unit ports of a type SSP 1.0 connectors lack,
and FMU units in the flat form (which builds one FMU per symbolic block)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.cosim.ssp import export_ssp

REF = Path(__file__).parents[1] / "data" / "reference_fmus"


def pair(version: int, connect: tuple[str, str] | None = None) -> Diagram:
    """Two Reference FMU Feedthrough units, every numeric input exposed."""
    d = Diagram("pair")
    for u in ("u1", "u2"):
        d.add(u, FmuUnit(REF / f"fmi{version}" / "Feedthrough.fmu", 0.1))
    if connect:
        d.connect(*connect)
    for u in ("u1", "u2"):
        for p in d.blocks[u].inputs:
            d.expose_input(f"{u}_{p.name}", f"{u}.{p.name}", size=p.size)
    return d


@pytest.mark.parametrize("nested", [False, True])
@pytest.mark.parametrize("version, kind", [(2, "String"), (3, "String"), (3, "Binary")])
def test_a_value_connection_is_named_not_called_a_vector(tmp_path, nested, version, kind):
    d = pair(version, (f"u1.{kind}_output", f"u2.{kind}_input"))
    with pytest.raises(FmuError, match=rf"^SSP export of pair: connection u1.{kind}_output -> "
                                       rf"u2.{kind}_input joins {kind} ports; String and Binary "
                                       "connections are not exportable to SSP") as err:
        export_ssp(d, tmp_path / "pair.ssp", nested=nested)
    assert "vector" not in str(err.value)
    assert not (tmp_path / "pair.ssp").exists()


def test_an_exposed_value_output_is_named(tmp_path):
    d = pair(2)
    d.expose_output("text", "u1.String_output")
    with pytest.raises(FmuError, match="output text exposes u1.String_output, a String port"):
        export_ssp(d, tmp_path / "pair.ssp", nested=True)


def test_fmu_units_need_the_nested_form(tmp_path):
    with pytest.raises(FmuError, match=r"u1 is an FMU unit \(Feedthrough.fmu\); the flat form "
                                       r"builds one FMU per symbolic block; allowed: the nested"):
        export_ssp(pair(2), tmp_path / "pair.ssp")
    # unconnected value ports are left alone: the nested form writes the pair
    assert export_ssp(pair(2), tmp_path / "pair.ssp", nested=True).exists()


def test_a_64_bit_integer_port_has_no_ssp_connector(tmp_path):
    with pytest.raises(FmuError, match="u1.Int64_input has type Int64, which has no SSP 1.0 "
                                       "connector type"):
        export_ssp(pair(3), tmp_path / "pair.ssp", nested=True)
