"""``cpgblocks sweep`` of a user model (Matsuoka's half-centre oscillator, declared outside the
package): driven inputs, names checked against the model, and the result equal point by point
to the same runs made one at a time by ``simulate``."""

import json

import numpy as np
import pytest
from model_refs import MATSUOKA, cli

RUN = ["--t-end", "4", "--dt", "0.01", "--record-every", "5", "--no-progress"]


def test_sweep_input_equals_the_runs_one_by_one(capsys, tmp_path):
    out = tmp_path / "s.npz"
    rc, stdout, err = cli(["sweep", "--model", MATSUOKA, "--param", "osc.a=1.2:2.0:3",
                           "--input", "u=sin:0.7:0.2:0.1", "--workers", "1", *RUN,
                           "--out", str(out)], capsys)
    assert rc == 0, err
    assert "inputs held at 0" not in err
    assert "1 chunk computed" in stdout and "checkpoint" not in stdout
    with np.load(out) as z:
        sweep = {k: z[k] for k in z.files}
    assert list(sweep["point_names"]) == ["osc.a"]
    assert sweep["point_values"][:, 0] == pytest.approx([1.2, 1.6, 2.0])
    assert [p["osc.a"] for p in json.loads(str(sweep["points"]))] == [1.2, 1.6, 2.0]
    assert list(sweep["guard_names"]) == ["osc.unit1_silent", "osc.unit2_silent"]
    assert sweep["guards"].shape == (2,) and sweep["guards"].sum() > 0
    for k, a in enumerate([1.2, 1.6, 2.0]):
        one = tmp_path / f"one{k}.npz"
        rc, _, err = cli(["simulate", MATSUOKA, "--set", f"osc.a={a}", "--input",
                          "u=sin:0.7:0.2:0.1", *RUN, "--out", str(one)], capsys)
        assert rc == 0, err
        with np.load(one) as z:
            assert np.array_equal(z["time"], sweep["time"])
            for name in ("osc.x1", "osc.v2", "osc.y1", "u"):
                assert np.max(np.abs(z[name] - sweep[name][k])) <= 1e-12, (a, name)
                assert np.ptp(z[name]) > 0.01


def test_sweep_holds_unset_inputs_at_zero_and_says_so(capsys, tmp_path):
    rc, _, err = cli(["sweep", "--model", MATSUOKA, "--param", "osc.s=0.5:1:2", "--workers",
                      "1", *RUN, "--out", str(tmp_path / "s.npz")], capsys)
    assert rc == 0, err
    assert "cpgblocks sweep: inputs held at 0: u" in err


def test_sweep_resumed_from_a_checkpoint_says_so(capsys, tmp_path):
    args = ["sweep", "--model", MATSUOKA, "--param", "osc.a=1.2:2.0:4", "--chunk-size", "2",
            "--workers", "1", "--checkpoint", str(tmp_path / "ck"), *RUN,
            "--out", str(tmp_path / "s.npz")]
    rc, stdout, _ = cli(args, capsys)
    assert rc == 0 and "2 chunks computed" in stdout and "checkpoint" not in stdout
    rc, stdout, _ = cli(args, capsys)
    assert rc == 0 and f"0 of 2 chunks computed, 2 read from the checkpoint {tmp_path / 'ck'}" \
        in stdout


ERRORS = [
    (["--param", "a=1:2:3"], "unknown parameter 'a'; did you mean osc.a? (parameters: "
                             "osc.tau, osc.T, osc.a, osc.b, osc.s; start values: x0:osc.x1"),
    (["--param", "osc.a=0:20:3"], "HI = 20 is above the upper bound 10 of osc.a (allowed: "
                                  "[0, 10])"),
    (["--param", "osc.tau=-1:1:3"], "LO = -1 is below the lower bound 0.001 of osc.tau"),
    (["--param", "osc.a=1:2:2", "--record", "osc.yy"],
     "unknown signal to record 'osc.yy'; did you mean osc.y2, osc.y1"),
    (["--param", "osc.a=1:2:2", "--record", "yy"],
     "unknown signal to record 'yy'; did you mean osc.y2, osc.y1? (signals: osc.x1, "),
    (["--param", "osc.a=1:2:2", "--out", "s2.csv"], "the suffix must be .npz or none; give a "
                                                    "name ending in '.npz', e.g. 's2.npz'"),
    (["--param", "osc.a=1:2:2", "--input", "v=1"], "the model has no input 'v' (inputs: u)"),
    (["--param", "osc.a=1:2:2", "--input", "u=sin:x"], "'x' is not a number"),
    (["--param", "osc.a=1:2:2", "--input", "u"], "expected NAME=EXPR"),
]


@pytest.mark.parametrize(("args", "message"), ERRORS, ids=[a[1] for a, _ in ERRORS])
def test_sweep_usage_errors_name_what_is_wrong(capsys, tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    rc, _, err = cli(["sweep", "--model", MATSUOKA, *args, "--t-end", "1", "--dt", "0.1"],
                     capsys)
    assert rc == 2, err
    assert message in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not list(tmp_path.iterdir())


def test_sweep_input_refused_for_a_catalog_model(capsys):
    rc, _, err = cli(["sweep", "--model", "rs_pair", "--param", "E.tau_m=0.3:0.4:2", "--input",
                      "F=1", "--t-end", "1", "--dt", "0.01"], capsys)
    assert rc == 2 and "--input drives a model of your own" in err
