"""``cpgblocks track VIDEO``: the CSV contract, plot, config, exit codes."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from cpgblocks.cli import main
from cpgblocks.scenarios import ScenarioOptions
from cpgblocks.vision.synthetic import read_truth, scenario_video

COLUMNS = ["frame", "time_s", "x", "y", "px_x", "px_y", "detected"]


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    return scenario_video("movement", ScenarioOptions(duration=4, t_change=2), root)


def test_track_csv_contract(video, tmp_path, capsys):
    path, truth_csv = video
    out = tmp_path / "track.csv"
    assert main(["track", str(path), "--csv", str(out)]) == 0
    err = capsys.readouterr().err
    assert "tracked 40 frames" in err and "ms/frame" in err
    with out.open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == COLUMNS
    assert len(rows) == 41
    data = np.array(rows[1:], dtype=float)
    assert np.array_equal(data[:, 0], np.arange(40))
    assert np.all(np.abs(data[:, 2:4]) <= 1.0)
    assert set(np.unique(data[:, 6])) <= {0.0, 1.0}
    truth = read_truth(truth_csv)
    vis = truth["visible"]
    assert np.all(data[vis, 6] == 1) and np.all(data[~vis, 6] == 0)
    err = np.hypot(data[vis, 4] - truth["px_x"][vis], data[vis, 5] - truth["px_y"][vis])
    assert np.max(err) < 3


def test_track_stdout_plot_and_config(video, tmp_path, capsys):
    path, _ = video
    cfg = tmp_path / "t.toml"
    cfg.write_text('[tracker]\nbackground = "mog2"\n')
    png = tmp_path / "track.png"
    assert main(["track", str(path), "--config", str(cfg), "--plot", str(png)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == ",".join(COLUMNS) and len(lines) == 41
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_track_errors(video, tmp_path, capsys):
    path, _ = video
    assert main(["track", str(tmp_path / "missing.avi")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("blur = 3\n")
    assert main(["track", str(path), "--config", str(bad)]) == 2
    assert "TrackerConfig.blur" in capsys.readouterr().err
    junk = tmp_path / "junk.avi"
    junk.write_bytes(b"\x00" * 5000)
    assert main(["track", str(junk)]) == 1
    assert "cannot be opened" in capsys.readouterr().err
    assert main(["track", str(path), "--fps", "-1"]) == 2
