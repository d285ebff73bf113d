"""cpgblocks fmu build / check / list."""

from __future__ import annotations

from cpgblocks.cli import main


def test_build_then_check(tmp_path, capsys):
    assert main(["fmu", "build", "--out", str(tmp_path), "Lag", "WindowRange"]) == 0
    for v in (2, 3):
        for n in ("Lag", "WindowRange"):
            assert (tmp_path / f"fmi{v}" / f"{n}.fmu").is_file()
    capsys.readouterr()
    assert main(["fmu", "check", "--out", str(tmp_path), "--t-end", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "4/4 FMUs passed" in out
    assert out.count(" ok ") == 4


def test_build_one_version(tmp_path):
    assert main(["fmu", "build", "--fmi", "3", "--out", str(tmp_path), "Gain"]) == 0
    assert (tmp_path / "fmi3" / "Gain.fmu").is_file()
    assert not (tmp_path / "fmi2").exists()


def test_check_reports_a_broken_fmu(tmp_path, capsys):
    (tmp_path / "fmi3").mkdir()
    (tmp_path / "fmi3" / "Broken.fmu").write_bytes(b"not a zip")
    assert main(["fmu", "check", "--out", str(tmp_path)]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_usage_errors(tmp_path, capsys):
    assert main(["fmu", "build", "--out", str(tmp_path), "NoSuchBlock"]) == 2
    assert "NoSuchBlock" in capsys.readouterr().err
    assert main(["fmu", "build", "--fmi", "4"]) == 2
    assert main(["fmu", "check", "--out", str(tmp_path / "empty")]) == 1


def test_list(capsys):
    assert main(["fmu", "list"]) == 0
    out = capsys.readouterr().out
    assert "PepperLeftArm" in out and "JointCPG" in out and "RSCell" in out
