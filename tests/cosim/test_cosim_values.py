"""String and Binary values exchanged where a connection joins them: two Reference FMU
Feedthrough instances chained (``y = u`` for every type, String and Binary included), in the
master (co-simulation and model exchange, FMI 2 and 3) and from an SSD that connects them."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import DiagramError
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.cosim.master import cosimulate
from cpgblocks.cosim.ssp_import import import_ssp, validate_ssp

REF = Path(__file__).parents[1] / "data" / "reference_fmus"
TEXT = "héllo, wörld ✓"  # UTF-8 beyond ASCII (FMI strings are UTF-8)
BLOB = bytes([0, 1, 2, 0x7F, 0x80, 0xFF, 0])  # a NUL inside and at the end
FMU_START = {"String": "Set me!", "Binary": bytes.fromhex("666f6f")}  # the FMU's own starts


def feedthrough(version: int) -> Path:
    return REF / f"fmi{version}" / "Feedthrough.fmu"


def chain(version: int, interface: str, kinds: tuple[str, ...]) -> tuple[Diagram, dict]:
    """u1 → u2 through the String (and Binary) ports; every numeric input exposed."""
    starts = {"String_input": TEXT, "Binary_input": BLOB}
    d = Diagram("chain")
    d.add("u1", FmuUnit(feedthrough(version), 0.1,
                        {f"{k}_input": starts[f"{k}_input"] for k in kinds}, interface=interface))
    d.add("u2", FmuUnit(feedthrough(version), 0.1, interface=interface))
    for k in kinds:
        d.connect(f"u1.{k}_output", f"u2.{k}_input")
        d.expose_output(k.lower(), f"u2.{k}_output")
    inputs = {}
    for u in ("u1", "u2"):
        for p in d.blocks[u].inputs:
            d.expose_input(f"{u}_{p.name}", f"{u}.{p.name}", size=p.size)
            inputs[f"{u}_{p.name}"] = 1.0  # Enumeration_input: 1 is its first item
    return d, inputs


CASES = [(2, "co-simulation", ("String",)), (2, "model-exchange", ("String",)),
         (3, "co-simulation", ("String", "Binary")), (3, "model-exchange", ("String", "Binary"))]


@pytest.mark.parametrize("version, interface, kinds", CASES)
@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi", "jacobi-feedthrough"])
def test_start_values_arrive_at_the_second_units_outputs(version, interface, kinds, ordering):
    d, inputs = chain(version, interface, kinds)
    res = cosimulate(d, 1.0, 0.1, inputs=inputs, ordering=ordering)
    values = res.meta["values"]
    expect = {"String": TEXT, "Binary": BLOB}
    for k in kinds:
        # from t = 0 on: the outputs at t = 0 come from the inputs at t = 0 (direct feedthrough)
        assert values[f"u2.{k}_output"] == [expect[k]] * 11
        assert values[k.lower()] == values[f"u2.{k}_output"]  # the exposed name
        assert values[f"u1.{k}_output"] == [expect[k]] * 11
    assert set(values) == {f"u{i}.{k}_output" for i in (1, 2) for k in kinds} | {
        k.lower() for k in kinds}
    assert "string" not in res.names  # values are not numeric columns


@pytest.mark.parametrize("version, kinds", [(2, ("String",)), (3, ("String", "Binary"))])
def test_jacobi_from_zero_delays_the_values_one_step(version, kinds):
    d, inputs = chain(version, "co-simulation", kinds)
    res = cosimulate(d, 0.3, 0.1, inputs=inputs, ordering="jacobi", initial="zero")
    expect = {"String": TEXT, "Binary": BLOB}
    for k in kinds:
        # no exchange before the first step: u2 shows its own start value at t = 0, then the
        # value u1 held at t_k, one step late as every Jacobi connection
        assert res.meta["values"][f"u2.{k}_output"] == [FMU_START[k]] + [expect[k]] * 3


def test_batch_values_per_member():
    d, inputs = chain(3, "co-simulation", ("String",))
    res = cosimulate(d, 0.2, 0.1, inputs=inputs, batch=2)
    assert res.meta["values"]["u2.String_output"] == [[TEXT, TEXT]] * 3


def test_unconnected_value_ports_stay_ignored():
    d, inputs = chain(3, "co-simulation", ())
    res = cosimulate(d, 0.2, 0.1, inputs=inputs)
    assert res.meta["values"] == {}
    assert "String_input" in d.blocks["u2"].ignored


@pytest.mark.parametrize("src, dst, types", [
    ("u1.String_output", "u2.Float64_continuous_input", ("String", "Real")),
    ("u1.Float64_continuous_output", "u2.String_input", ("Real", "String")),
    ("u1.Binary_output", "u2.String_input", ("Binary", "String")),
])
def test_a_connection_of_two_types_is_refused_naming_both(src, dst, types):
    d = Diagram("mixed")
    d.add("u1", FmuUnit(feedthrough(3), 0.1))
    d.add("u2", FmuUnit(feedthrough(3), 0.1))
    with pytest.raises(DiagramError) as err:
        d.connect(src, dst)
    msg = str(err.value)
    assert f"connecting {src} (type {types[0]}) to {dst} (type {types[1]})" in msg
    assert "allowed: ports of the same type" in msg


def test_where_values_cannot_go_is_named():
    d, inputs = chain(2, "co-simulation", ("String",))
    with pytest.raises(DiagramError, match="u2.String_input is a String connection, which the "
                                           "scheduler does not carry"):
        d.compile()
    e = Diagram("ext")
    e.add("u", FmuUnit(feedthrough(2), 0.1))
    e.expose_input("s", "u.String_input")
    assert e.inputs[0].type == "String"
    for p in e.blocks["u"].inputs:
        e.expose_input(p.name, f"u.{p.name}")
    with pytest.raises(DiagramError, match="String input u.String_input is driven by external "
                                           "input s; .* allowed: an FMU unit's String output"):
        cosimulate(e, 0.2, 0.1, inputs={p.name: 1.0 for p in e.blocks["u"].inputs})


# -- SSP: an SSD that connects the String and Binary ports --------------------------------------
SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    version="1.0" name="values">
  <ssd:System name="root">
    <ssd:Connectors>{connectors}
    </ssd:Connectors>
    <ssd:Elements>
      <ssd:Component name="u1" source="resources/Feedthrough.fmu">
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="values">
                <ssv:Parameters>{bound}
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="u2" source="resources/Feedthrough.fmu"/>
    </ssd:Elements>
    <ssd:Connections>{connections}
    </ssd:Connections>
  </ssd:System>
</ssd:SystemStructureDescription>
"""


def write_chain_ssp(path: Path, version: int, kinds: tuple[str, ...]) -> list[str]:
    """u1's numeric inputs from the system's inputs, each u1 output to u2's input of its
    name, the String (Binary) ones too, u2's String (Binary) output as the system's output;
    u1's String (Binary) input bound to TEXT (BLOB, as hex) by an SSV parameter set."""
    numeric = [p.name.removesuffix("_input") for p in FmuUnit(feedthrough(version), 0.1).inputs]
    conn = '\n      <ssd:Connection {}/>'
    connectors = "".join(f'\n      <ssd:Connector name="{n}" kind="input"><ssc:Real/>'
                         "</ssd:Connector>" for n in numeric)
    connectors += "".join(f'\n      <ssd:Connector name="{k.lower()}" kind="output">'
                          f"<ssc:{k}/></ssd:Connector>" for k in kinds)
    connections = "".join(conn.format(f'startConnector="{n}" endElement="u1" '
                                      f'endConnector="{n}_input"') for n in numeric)
    connections += "".join(conn.format(f'startElement="u1" startConnector="{n}_output" '
                                       f'endElement="u2" endConnector="{n}_input"')
                           for n in numeric + list(kinds))
    connections += "".join(conn.format(f'startElement="u2" startConnector="{k}_output" '
                                       f'endConnector="{k.lower()}"') for k in kinds)
    values = {"String": TEXT, "Binary": BLOB.hex()}
    bound = "".join(f'\n                  <ssv:Parameter name="{k}_input"><ssv:{k} '
                    f'value="{values[k]}"/></ssv:Parameter>' for k in kinds)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", SSD.format(connectors=connectors, bound=bound,
                                                      connections=connections))
        zf.write(feedthrough(version), "resources/Feedthrough.fmu")
    return numeric


@pytest.mark.parametrize("version, kinds", [(2, ("String",)), (3, ("String", "Binary"))])
def test_ssp_import_exchanges_the_connected_values(tmp_path, version, kinds):
    path = tmp_path / "values.ssp"
    numeric = write_chain_ssp(path, version, kinds)
    assert validate_ssp(path) == []
    d = import_ssp(path, step=0.1)
    inputs = {n: 1.0 for n in numeric}  # Enumeration: 1 is its first item
    res = cosimulate(d, 0.5, 0.1, inputs=inputs)
    expect = {"String": TEXT, "Binary": BLOB}
    for k in kinds:
        assert res.meta["values"][k.lower()] == [expect[k]] * 6
    assert res["u2.Float64_continuous_output"][-1] == 1.0  # the numbers pass as before
