"""``cpgblocks experiment``: outputs, summary line and usage errors."""

import json

import pytest

from cpgblocks.cli import main


def test_experiment_cli_writes_metrics_traces_and_figures(tmp_path, capsys):
    rc = main(["experiment", "movement", "--out", str(tmp_path), "--no-progress",
               "--duration", "10"])
    assert rc == 0
    d = tmp_path / "movement"
    m = json.loads((d / "metrics.json").read_text())
    assert m["duration_s"] == 10.0 and m["t_change_s"] == 5.0
    assert m["joints"]["LShoulderPitch"]["halves"][0]["amplitude_rad"] < 0.005
    assert (d / "traces.csv").is_file() and (d / "movement.png").is_file()
    out = capsys.readouterr().out
    assert out.startswith("movement: SRoll: f0")


@pytest.mark.parametrize("argv, needle", [
    (["--dt", "-0.01"], "--dt"),
    (["--duration", "1"], "--duration"),
    (["--naoqi-url", "tcps://x:9503"], "--robot naoqi"),
    (["--robot", "naoqi"], "--naoqi-url"),
    (["--video", "/nonexistent/clip.avi"], "no such file"),
])
def test_experiment_cli_usage_errors_exit_2(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.delenv("NAOQI_URL", raising=False)
    rc = main(["experiment", "frequency", "--out", str(tmp_path), "--no-progress", *argv])
    assert rc == 2
    assert needle in capsys.readouterr().err


def test_experiment_cli_rejects_unknown_name(tmp_path, capsys):
    assert main(["experiment", "circle", "--out", str(tmp_path)]) == 2
