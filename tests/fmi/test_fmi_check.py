"""`check_fmu` and `validate` on files that are not FMUs: problems, never a traceback."""

from __future__ import annotations

import zipfile

from cpgblocks.fmi.check import check_fmu, validate


def test_a_file_that_is_not_a_zip_is_unreadable(tmp_path):
    path = tmp_path / "fmi3" / "Broken.fmu"
    path.parent.mkdir()
    path.write_text("not a zip")
    res = check_fmu(path)
    assert not res.ok and res.fmi_version == 3 and res.problems[0].startswith("unreadable:")
    assert validate(path) == ["File is not a zip file"]


def test_a_zip_without_a_model_description_is_unreadable(tmp_path):
    path = tmp_path / "Empty.fmu"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("documentation\\index.html", "")
    res = check_fmu(path)
    assert not res.ok and "modelDescription.xml" in res.problems[0]
    problems = validate(path)
    assert "backslash" in problems[0] and "modelDescription.xml" in problems[1]
