"""The structured-name check against fmpy's own parser of the standard's grammar."""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
import zipfile

import fmpy.validation
import pytest

from cpgblocks.fmi.check import validate
from cpgblocks.fmi.names import is_structured_name

LEGAL = ["x", "_a1", "a.b.c", "a[1]", "a[1,20].b[3]", "der(x)", "der(a.b[2])", "der(x,2)",
         "'quoted name'", "'a.b[1]'", "'it\\'s'", "'\\n'", "a.'q w'.c", "A9_z"]
ILLEGAL = ["", "1a", "a..b", ".a", "a.", "a[]", "a[1,]", "a[-1]", "a[x]", "der(x", "der()",
           "der(x,)", "a b", "a-b", "''", "'a", "der(x) ", "a[1][2]", "ä"]
#: fmpy reads the grammar's escape "\\" as one backslash, so a lone one passes there; the
#: standard's escapes are two-character sequences (docstring of cpgblocks.fmi.names).
FMPY_LENIENT = ["'a\\q'", "'\\'"]


@pytest.mark.parametrize("name", LEGAL + ILLEGAL + FMPY_LENIENT)
def test_a_name_is_legal_exactly_when_fmpy_parses_it(fmu, tmp_path, name):
    with zipfile.ZipFile(fmu("Gain", 2)) as zf:
        zf.extract("modelDescription.xml", tmp_path)
    xml = tmp_path / "modelDescription.xml"
    tree = ET.parse(xml)
    tree.getroot().find("ModelVariables")[0].set("name", name)
    tree.write(xml, encoding="UTF-8", xml_declaration=True)
    fmpy_says = [p for p in fmpy.validation.validate_fmu(str(tmp_path))
                 if "not a legal variable name" in p]
    assert is_structured_name(name) == (not fmpy_says and name not in FMPY_LENIENT)
    assert (name in LEGAL) == is_structured_name(name)
    ours = [p for p in validate(tmp_path) if "not a legal variable name" in p]
    assert len(ours) == (len(fmpy_says) or (name in FMPY_LENIENT))


def _edited(path, tmp_path, edit, extra: dict[str, str] | None = None):
    """A copy of the FMU at ``path`` with ``edit(root)`` applied to its model description."""
    tmp_path.mkdir(exist_ok=True)
    out = tmp_path / path.name
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                root = ET.fromstring(data)
                edit(root)
                data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
            dst.writestr(item, data)
        for name, text in (extra or {}).items():
            dst.writestr(name, text)
    return out


def _bad_name(root):
    root.find("ModelVariables")[0].set("name", "9bad")


def _bad_schema(root):
    _bad_name(root)
    ET.SubElement(root.find("ModelVariables"), "NotAVariable")


@pytest.mark.parametrize("name", ["PepperLeftArm", "JointCPG", "WindowRange"])
@pytest.mark.parametrize("version", [2, 3])
def test_validate_finds_what_validate_fmu_finds(fmu, tmp_path, name, version):
    path = fmu(name, version)
    assert validate(path) == fmpy.validation.validate_fmu(str(path)) == []
    backslash = {"documentation\\notes.txt": "x"}
    for edit in (_bad_name, _bad_schema):
        broken = _edited(path, tmp_path / edit.__name__, edit, backslash)
        ours, theirs = validate(broken), fmpy.validation.validate_fmu(str(broken))
        # fmpy's name problems add its parser's message; where validation fails it forgets
        # the backslash, and where the schema fails it stops: validate reports all three
        assert theirs and all(any(p.startswith(q) for q in ours) for p in theirs)
        assert "backslash" in ours[0] and any(p.startswith('"9bad"') for p in ours)


def test_a_flat_name_may_not_hold_a_line_break(fmu, tmp_path):
    with zipfile.ZipFile(fmu("Gain", 3)) as zf:
        zf.extract("modelDescription.xml", tmp_path)
    xml = tmp_path / "modelDescription.xml"
    tree = ET.parse(xml)
    tree.getroot().set("variableNamingConvention", "flat")
    tree.getroot().find("ModelVariables")[0].set("name", "a\nb")
    tree.write(xml, encoding="UTF-8", xml_declaration=True)
    assert len(validate(tmp_path)) == len(fmpy.validation.validate_fmu(str(tmp_path))) == 1
    shutil.rmtree(tmp_path)
