"""Probes of ``fmu check``'s record of user models (``DIR/models.json``): a record is data, never
code to run, and it names its model from any working directory."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from cpgblocks.cli import main

HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def lag_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmus")
    assert main(["fmu", "build", "Lag", "--fmi", "2", "--out", str(out)]) == 0
    return out


def _plant(folder: Path, marker: Path, model: str = "os:system") -> None:
    (folder / "models.json").write_text(json.dumps(
        {"Lag": {"model": model, "set": [f"command=touch {marker}"], "step": 1e-3}}))


@pytest.mark.parametrize("model", ["os:system", "os:popen", "subprocess:getoutput"])
def test_a_planted_record_runs_nothing(lag_folder, tmp_path, capsys, model):
    marker = tmp_path / "ran"
    _plant(lag_folder, marker, model)
    code = main(["fmu", "check", "--out", str(lag_folder), "--t-end", "0.1"])
    err = capsys.readouterr().err
    assert code == 0 and not marker.exists()
    assert "not imported" in err
    # asking to rebuild every record still refuses what is not a model factory
    code = main(["fmu", "check", "--out", str(lag_folder), "--t-end", "0.1",
                 "--rebuild-recorded"])
    err = capsys.readouterr().err
    assert code == 2 and not marker.exists() and "not a factory" in err
    assert "Traceback" not in err


def test_a_model_named_on_the_command_line_must_be_recorded(lag_folder, tmp_path, capsys):
    _plant(lag_folder, tmp_path / "ran")
    code = main(["fmu", "check", "--out", str(lag_folder), "--model", "user_lag:user_lag"])
    err = capsys.readouterr().err
    assert code == 2 and "no FMU in" in err and "os:system" in err


def test_a_record_names_its_model_from_anywhere(tmp_path, capsys, monkeypatch):
    src = tmp_path / "models" / "mine.py"
    src.parent.mkdir()
    src.write_text((HERE / "user_lag.py").read_text())
    monkeypatch.chdir(src.parent)
    out = tmp_path / "fmus"
    assert main(["fmu", "build", "--model", "mine.py:user_lag", "--name", "Mine", "--fmi", "2",
                 "--set", "tau=0.2", "--out", str(out)]) == 0
    record = json.loads((out / "models.json").read_text())["Mine"]
    assert record["model"] == f"{src}:user_lag" and os.path.isabs(record["cwd"])
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    capsys.readouterr()
    assert main(["fmu", "check", "--out", str(out), "--t-end", "0.2", "--model",
                 f"{src}:user_lag"]) == 0
    captured = capsys.readouterr()
    assert "1/1 FMUs passed" in captured.out and "not imported" not in captured.err
