"""``cpgblocks analyze``: its JSON contract."""

import json

import pytest

from cpgblocks.cli import main


def test_analyze_equilibria_contract(tmp_path, capsys):
    assert main(["analyze", "equilibria", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err  # the human summary beside the JSON line
    assert "RS cell: 1 rest state(s), stable" in err
    assert f"wrote {tmp_path / 'equilibria.json'} and " in err
    data = json.loads((tmp_path / "equilibria.json").read_text())
    for key in ("rs_cell", "joint_cpg"):
        eqs = data[key]["equilibria"]
        assert eqs, key
        for e in eqs:
            assert isinstance(e["state"], dict)
            assert all(len(pair) == 2 for pair in e["eigenvalues"])
    rest = data["rs_cell"]["equilibria"][0]
    assert rest["classification"] == "stable"
    assert rest["eigenvalues"][0][0] == pytest.approx(-1 / 7, abs=1e-9)
    assert (tmp_path / "equilibria_eigenvalues.png").stat().st_size > 1000


def test_analyze_floquet_contract(tmp_path):
    assert main(["analyze", "floquet", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "floquet.json").read_text())
    assert data["input_frequency_hz"] == 0.5
    mus = data["multipliers"]
    assert len(mus) == 4 and all(len(p) == 2 for p in mus)
    assert all((re * re + im * im) ** 0.5 < 1 for re, im in mus)
    assert data["joint_cpg_forced"]["stable"] is True


def test_analyze_usage_errors(tmp_path, capsys):
    assert main(["analyze", "bode", "--out", str(tmp_path), "--freqs", "1,2"]) == 2
    assert "unrecognized arguments: --freqs" in capsys.readouterr().err
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["analyze", "tongue", "--out", str(f)]) == 2
    assert main(["analyze", "tongue", "--out", str(tmp_path), "--freqs", "a,b"]) == 2
