"""Hierarchical SSP: nested systems, SSV bindings and units, validated against the SSP 1.0 XSDs,
simulated by fmpy and by the master, imported back as a diagram of FMU units."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd

from cpgblocks.blocks.basic import Gain
from cpgblocks.cli import main
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.error_study import RECORDED
from cpgblocks.cosim.master import cosimulate
from cpgblocks.cosim.per_block import fmu_system
from cpgblocks.cosim.ssp import export_ssp, fmpy_rows, project_equivalent, simulate_with_fmpy
from cpgblocks.cosim.ssp_import import import_ssp, validate_ssp

H = 0.01
T = 2.0
HANDS = {"F_H": lambda t: np.sin(2 * np.pi * 0.5 * t),
         "F_V": lambda t: 0.8 * np.sin(2 * np.pi * 0.3 * t)}
JOINTS = ("LShoulderRoll", "LShoulderPitch", "LElbowYaw")


@pytest.fixture(scope="module")
def arm_ssp(arm, cosim_out, tmp_path_factory):
    diagram, fmus = arm
    path = export_ssp(diagram, tmp_path_factory.mktemp("nested") / "arm.ssp", step=H, t_end=T,
                      out_dir=cosim_out / "generic", nested=True)
    return diagram, fmus, path


def _fmpy_gap(ref, proj) -> tuple[float, int]:
    _, rows = fmpy_rows(ref, H)
    n = min(len(rows), len(proj.time) - 1)
    gaps = [float(np.max(np.abs(ref[c][:n] - np.asarray(proj[c])[1:n + 1])))
            for c in ref.dtype.names[1:]
            if c in proj and c not in proj.meta.get("ext_inputs", ())]
    return max(gaps), len(gaps)


def test_nested_arm_validates_and_keeps_the_hierarchy(arm_ssp):
    diagram, _, path = arm_ssp
    assert validate_ssp(path) == []
    ssd = read_ssd(str(path), validate=True)  # fmpy validates the SSD and every bound SSV
    systems = {e.name: e for e in ssd.system.elements if hasattr(e, "elements")}
    assert sorted(systems) == ["cpg1", "cpg2", "cpg3"]
    assert len(systems["cpg1"].elements) == len(diagram.blocks["cpg1"].blocks) == 16
    leaves = diagram.flatten().leaves
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        ssd_text = zf.read("SystemStructure.ssd").decode()
        e_ssv = zf.read("resources/parameters/cpg2.E.ssv").decode()
    with_params = [p for p, leaf in leaves.items() if leaf.block.params]
    assert sum(n.endswith(".ssv") for n in names) == len(with_params) > 50
    # units: the joints' positions are in rad, declared once with their base unit
    assert '<ssc:Unit name="rad">' in ssd_text and 'rad="1"' in ssd_text
    # the bound values are the diagram's, not the FMU's defaults
    tau = diagram.blocks["cpg2"].values["E"].get("tau_m", leaves["cpg2.E"].block.param(
        "tau_m").default)
    assert f'tau_m"><ssv:Real value="{float(tau)!r}"' in e_ssv.replace("\n", "").replace(
        "  ", "")


def test_nested_arm_simulates_as_the_flat_one_and_within_the_documented_error(arm_ssp):
    diagram, fmus, path = arm_ssp
    ref = simulate_with_fmpy(path, T, H, inputs=HANDS)
    gap, count = _fmpy_gap(ref, project_equivalent(path, T, H, inputs=HANDS))
    assert count == 88 and gap < 1e-12  # every component output and system output
    nested = cosimulate(import_ssp(path), T, H, inputs=HANDS)
    flat = cosimulate(fmu_system(diagram, H, fmus=fmus), T, H, inputs=HANDS)
    mono = diagram.compile().simulate(T, 1e-3, inputs=HANDS)
    idx = np.rint(nested.time / 1e-3).astype(int)
    documented = dict(((h, o), mx) for h, o, mx, _ in RECORDED)[(H, "gauss-seidel")]
    for j in JOINTS:
        # generic FMUs + SSV bindings compute what FMUs with the values built in compute
        assert np.max(np.abs(nested[f"pos_{j}"] - flat[f"pos_{j}"])) < 1e-12
        err = np.max(np.abs(nested[f"pos_{j}"] - mono[f"pos_{j}"][idx]))
        assert 1e-5 < err <= documented, j
        assert np.ptp(mono[f"pos_{j}"]) > 0.05


def _two_level(k_outer=2.0, k_inner=3.0) -> Diagram:
    inner = Diagram("inner")
    inner.add("g", Gain(), k=k_inner)
    inner.expose_input("u", "g.u")
    inner.expose_output("y", "g.y")
    d = Diagram("outer")
    d.add("g", Gain(), k=k_outer)
    d.add("sub", inner)
    d.expose_input("F", "g.u")
    d.connect("g.y", "sub.u")
    d.expose_output("y", "sub.y")
    return d


def test_round_trip_and_bindings(cosim_out, tmp_path, capsys):
    a = export_ssp(_two_level(), tmp_path / "a.ssp", step=0.1, t_end=1.0,
                   out_dir=cosim_out / "generic", nested=True)
    # one generic Gain FMU for both gains: the values live in the bindings
    with zipfile.ZipFile(a) as zf:
        assert sum(n.endswith(".fmu") for n in zf.namelist()) == 1
    d = import_ssp(a)
    assert isinstance(d.blocks["sub"], Diagram) and d.inputs_exposed.keys() == {"F"}
    res = cosimulate(d, 1.0, 0.1, inputs={"F": 1.5})
    assert res["y"][-1] == pytest.approx(2.0 * 3.0 * 1.5, rel=1e-12)
    # the imported diagram exports again (its FMU units keep their files and bindings)
    assert main(["ssp", "import", str(a), "--export", str(tmp_path / "b.ssp")]) == 0
    out = capsys.readouterr().out
    assert "sub/ (system: 1 elements)" in out and "1 bound" in out
    with zipfile.ZipFile(a) as za, zipfile.ZipFile(tmp_path / "b.ssp") as zb:
        assert sorted(za.namelist()) == sorted(zb.namelist())
        for name in za.namelist():
            assert za.read(name) == zb.read(name), name
    # a system-level binding with a hierarchical name wins over the component's own
    c = tmp_path / "c.ssp"
    with zipfile.ZipFile(a) as za, zipfile.ZipFile(c, "w") as zc:
        for name in za.namelist():
            data = za.read(name)
            if name == "SystemStructure.ssd":
                fmu = next(n for n in za.namelist() if n.endswith(".fmu"))
                var = fmu.rsplit("/", 1)[1][:-4] + ".k"
                data = data.decode().replace("<ssd:Elements>", (
                    '<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
                    '<ssv:ParameterSet version="1.0" name="top"><ssv:Parameters>'
                    f'<ssv:Parameter name="sub.g.{var}"><ssv:Real value="5.0"/></ssv:Parameter>'
                    '</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
                    '</ssd:ParameterBinding></ssd:ParameterBindings><ssd:Elements>'), 1).replace(
                    "<ssd:SystemStructureDescription ",
                    '<ssd:SystemStructureDescription xmlns:ssv="http://ssp-standard.org/SSP1/'
                    'SystemStructureParameterValues" ', 1).encode()
            zc.writestr(name, data)
    assert validate_ssp(c) == []
    res = cosimulate(import_ssp(c), 1.0, 0.1, inputs={"F": 1.5})
    assert res["y"][-1] == pytest.approx(2.0 * 5.0 * 1.5, rel=1e-12)
    # fmpy, given the same bindings, agrees
    ref = simulate_with_fmpy(c, 1.0, 0.1, inputs={"F": lambda t: 1.5})
    assert ref["y"][-1] == pytest.approx(2.0 * 5.0 * 1.5, rel=1e-12)


def test_what_the_reader_refuses(tmp_path):
    with pytest.raises(FmuError, match="does not exist"):
        import_ssp(tmp_path / "none.ssp")
    (tmp_path / "x.ssp").write_text("not a zip")
    with pytest.raises(FmuError, match="not a zip archive"):
        import_ssp(tmp_path / "x.ssp")
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("SystemStructure.ssd", '<?xml version="1.0"?><ssd:SystemStructureDescription '
                    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
                    'version="1.0" name="x"><ssd:System name="s"><ssd:Elements><ssd:Component '
                    'name="c" type="application/x-ssp-package" source="resources/c.ssp"/>'
                    '</ssd:Elements></ssd:System></ssd:SystemStructureDescription>')
    with pytest.raises(FmuError, match="component c has type application/x-ssp-package"):
        import_ssp(bad)
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("SystemStructure.ssd", '<?xml version="1.0"?><ssd:SystemStructureDescription '
                    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
                    'version="1.0"><ssd:System name="s"/></ssd:SystemStructureDescription>')
    with pytest.raises(FmuError, match="does not validate.*name"):
        import_ssp(bad)
    assert main(["ssp", "import", str(bad)]) == 2


def test_an_ssp_fmpy_cannot_run_goes_to_the_master(square_wave_fmu, tmp_path, capsys):
    from cpgblocks.cosim.fmu_unit import FmuUnit
    from cpgblocks.cosim.ssp_import import fmpy_limits

    d = Diagram("wave")
    d.add("sq", FmuUnit(square_wave_fmu, period=0.01, start_values={"half_period": 0.25}))
    d.expose_input("amp", "sq.amplitude")
    d.expose_input("on", "sq.enable")
    d.expose_output("y", "sq.y")
    d.expose_output("crossings", "sq.crossings")
    path = export_ssp(d, tmp_path / "wave.ssp", step=0.01, t_end=1.0, nested=True)
    assert validate_ssp(path) == []
    with zipfile.ZipFile(path) as zf:
        text = zf.read("SystemStructure.ssd").decode()
        assert '<ssd:Connector name="crossings" kind="output">' in text
        assert "<ssc:Integer />" in text  # the FMU's own types on its connectors
    assert fmpy_limits(path) == ["sq: model exchange only"]
    direct = cosimulate(d, 1.0, 0.01, inputs={"amp": 1.0, "on": 1.0})
    back = cosimulate(import_ssp(path), 1.0, 0.01, inputs={"amp": 1.0, "on": 1.0})
    assert np.array_equal(direct["y"], back["y"]) and np.ptp(back["y"]) > 0.5
    assert main(["ssp", "simulate", str(path), "--t-end", "1"]) == 0
    out = capsys.readouterr().out
    assert "fmpy cannot simulate it (sq: model exchange only)" in out
    assert "the project's master ran 100 steps of 0.01 s" in out


def _with_enumeration(fmu, out):
    """The square-wave FMU with its Integer input ``amplitude`` declared as an Enumeration."""
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'<Integer start="1"/>',
                                    b'<Enumeration declaredType="Amplitude" start="1"/>', 1)
                data = data.replace(b"<DefaultExperiment", b'<TypeDefinitions><SimpleType name='
                                    b'"Amplitude"><Enumeration><Item name="low" value="1"/><Item'
                                    b' name="high" value="2"/></Enumeration></SimpleType>'
                                    b"</TypeDefinitions><DefaultExperiment", 1)
            zout.writestr(item, data)
    return out


def _connector_types(path) -> dict[str, str]:
    """'system/…/connector' -> its SSP type (with an Enumeration's type name) for every system
    connector of the SSP file ``path``."""
    from cpgblocks.cosim.ssp_nested import NS

    def walk(system, prefix, out):
        for c in system.findall("ssd:Connectors/ssd:Connector", NS):
            t = c[0]
            name = t.tag.rsplit("}", 1)[1]
            out[f"{prefix}{c.get('name')}"] = name + (f":{t.get('name')}" if t.get("name") else "")
        for sub in system.findall("ssd:Elements/ssd:System", NS):
            walk(sub, f"{prefix}{sub.get('name')}/", out)
        return out

    import xml.etree.ElementTree as ET
    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("SystemStructure.ssd"))
    return walk(root.find("ssd:System", NS), "", {})


def test_system_connectors_take_the_fmu_variables_types(square_wave_fmu, tmp_path):
    """Typed system connectors, at the top and in a nested system, validated against the XSDs
    and kept by an import and a second export."""
    from cpgblocks.cosim.fmu_unit import FmuUnit

    enum_fmu = _with_enumeration(square_wave_fmu, tmp_path / "enum_wave.fmu")
    inner = Diagram("inner")
    inner.add("sq", FmuUnit(enum_fmu, period=0.01,
                            start_values={"half_period": 0.25, "amplitude": 2}))
    for port in ("amplitude", "enable"):
        inner.expose_input(port, f"sq.{port}")
    for port in ("level", "positive", "y"):
        inner.expose_output(port, f"sq.{port}")
    d = Diagram("wave")
    d.add("inner", inner)
    d.expose_input("amp", "inner.amplitude")
    d.expose_input("on", "inner.enable")
    for port in ("level", "positive", "y"):
        d.expose_output(port, f"inner.{port}")
    path = export_ssp(d, tmp_path / "wave.ssp", step=0.01, t_end=1.0, nested=True)
    assert validate_ssp(path) == []
    types = _connector_types(path)
    assert types == {
        "amp": "Enumeration:Amplitude", "on": "Boolean", "level": "Integer",
        "positive": "Boolean", "y": "Real",
        "inner/amplitude": "Enumeration:Amplitude", "inner/enable": "Boolean",
        "inner/level": "Integer", "inner/positive": "Boolean", "inner/y": "Real"}
    with zipfile.ZipFile(path) as zf:
        assert b'<ssc:Item name="high" value="2" />' in zf.read("SystemStructure.ssd")
        # an Enumeration value is bound by its item name (SSP 1.0)
        assert b'<ssv:Enumeration value="high" />' in zf.read(
            "resources/parameters/inner.sq.ssv")
    # the round trip: import, simulate as the original, export again with the same types
    back = import_ssp(path)
    direct = cosimulate(d, 1.0, 0.01, inputs={"amp": 2.0, "on": 1.0})
    again = cosimulate(back, 1.0, 0.01, inputs={"amp": 2.0, "on": 1.0})
    assert np.array_equal(direct["level"], again["level"]) and set(again["level"][1:]) == {-2, 2}
    assert again["level"][0] == 2  # the bound start value "high", before the first step
    assert main(["ssp", "import", str(path), "--export", str(tmp_path / "again.ssp")]) == 0
    assert validate_ssp(tmp_path / "again.ssp") == []
    assert _connector_types(tmp_path / "again.ssp") == types
    wrong = Diagram("wrong")
    wrong.add("sq", FmuUnit(enum_fmu, period=0.01, start_values={"amplitude": "medium"}))
    wrong.expose_input("on", "sq.enable", "sq.amplitude")
    with pytest.raises(FmuError, match="amplitude = 'medium' is not an item of its enumeration; "
                                       "allowed: low, high"):
        cosimulate(wrong, 0.1, 0.01, inputs={"on": 1.0})
    # one input into an Integer and a Boolean connector: no single type to give it
    mixed = Diagram("mixed")
    mixed.add("sq", FmuUnit(square_wave_fmu, period=0.01))
    mixed.expose_input("u", "sq.amplitude", "sq.enable")
    mixed.expose_output("y", "sq.y")
    with pytest.raises(FmuError, match=r"input u leads to connectors of types Boolean, "
                                       r"Integer; allowed: one type"):
        export_ssp(mixed, tmp_path / "mixed.ssp", nested=True)
