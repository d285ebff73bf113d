"""``cpgblocks ssp export|simulate`` and the cosim CLI's argument checks."""


from __future__ import annotations

from cpgblocks.cli import main


def test_ssp_export_and_simulate(tmp_path, capsys):
    assert main(["ssp", "export", "SineSource", "--out", str(tmp_path), "--step", "0.05"]) == 0
    path = tmp_path / "SineSource.ssp"
    assert path.exists()
    assert main(["ssp", "simulate", str(path), "--t-end", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "10 steps of 0.05 s, 2 outputs" in out  # the component's y and the system's y
    assert float(out.rsplit("=", 1)[1]) < 1e-12


def test_bad_arguments_are_usage_errors(capsys):
    assert main(["ssp", "export", "NoSuchBlock"]) == 2
    assert "unknown name 'NoSuchBlock'" in capsys.readouterr().err
    assert main(["cosim", "error-table", "--steps", "0", "--t-end", "1"]) == 2
