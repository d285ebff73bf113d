"""``cpgblocks sweep`` on the command line."""

from __future__ import annotations

import json

import numpy as np

from cpgblocks.cli import main


def test_sweep_cli_grid_writes_npz(tmp_path):
    out = tmp_path / "s.npz"
    code = main(["sweep", "--model", "rs_pair", "--param", "E.tau_m=0.3:0.4:3",
                 "--t-end", "1", "--dt", "0.001", "--record-every", "100", "--workers", "1",
                 "--out", str(out), "--no-progress"])
    assert code == 0
    with np.load(out) as z:
        assert z["VE"].shape == (3, 11)
        pts = json.loads(str(z["points"]))
    assert [p["E.tau_m"] for p in pts] == [0.3, 0.35, 0.4]


def test_sweep_cli_usage_errors(capsys):
    assert main(["sweep", "--model", "rs_pair", "--param", "E.tau_m=0.3:0.4"]) == 2
    assert "expected NAME=LO:HI:N" in capsys.readouterr().err
    assert main(["sweep", "--model", "nope"]) == 2
    assert "--model: invalid value 'nope'" in capsys.readouterr().err
    assert main(["sweep", "--scenario", "walking", "--param", "cpg1.E.tau_m=0.3:0.4:2"]) == 2
    assert "--scenario walking" in capsys.readouterr().err
    assert main(["sweep", "--model", "rs_pair", "--random", "0"]) == 2
