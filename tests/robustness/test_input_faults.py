"""Bad input probes: config values of the wrong type, a non-UTF-8 config, t_end that is not a
whole number of steps, a diverging simulation, and the atomic-file helper."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from cpgblocks.blocks.basic import Lag
from cpgblocks.cli import main
from cpgblocks.controllers.reference import forced_rs_pair
from cpgblocks.core.atomic import atomic_path, write_text
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import SimulationError
from cpgblocks.core.results import SimResult
from cpgblocks.simulation import diverged_state


@pytest.mark.parametrize("line,expected", [
    ('no-progress = "false"', "no-progress = 'false' is a string; expected true or false"),
    ("dt = [0.01]", "dt = [0.01] is an array; expected a number"),
    ("duration = {a=1}", "duration = {'a': 1} is a table; expected a number"),
    ("out = 5", "out = 5 is an integer; expected a string"),
    ('robot = "walker"', "robot = 'walker' is not one of servo, pybullet, naoqi"),
    ("dt = true", "dt = True is a boolean; expected a number"),
])
def test_config_values_of_the_wrong_type(tmp_path, capsys, line, expected):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"[experiment]\n{line}\n")
    code = main(["--config", str(cfg), "experiment", "frequency", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert f"config file {cfg}: [experiment] {expected}" in err
    assert not (tmp_path / "frequency").exists()


def test_config_values_of_the_right_type_still_work(tmp_path):
    import cpgblocks.cli as cli

    cfg = tmp_path / "c.toml"
    cfg.write_text('[sweep]\nt-end = 2\nworkers = 1\nno-progress = false\n'
                   'param = ["E.tau_m=0.3:0.4:2"]\n')
    parser = cli.build_parser()
    argv = ["--config", str(cfg), "sweep"]
    args = cli._apply_config(parser, argv, parser.parse_args(argv))
    assert args.t_end == 2.0 and isinstance(args.t_end, float)
    assert args.workers == 1 and args.no_progress is False
    assert args.param == ["E.tau_m=0.3:0.4:2"]


def test_non_utf8_config_file(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_bytes(b'[experiment]\nout = "\xff\xfe"\n')
    assert main(["--config", str(cfg), "experiment", "frequency"]) == 2
    err = capsys.readouterr().err
    assert "is not UTF-8" in err and str(cfg) in err and "Traceback" not in err


@pytest.mark.parametrize("backend", ["python", "native"])
def test_t_end_not_a_multiple_of_dt_is_refused_as_on_the_command_line(backend, caplog):
    compiled = forced_rs_pair().compile()
    with pytest.raises(SimulationError, match=r"t_end = 1\.0 s is not a whole number of steps "
                       r"dt = 0\.3 s \(the nearest ends are 0\.9 and 1\.2 s\); choose one"):
        compiled.simulate(1.0, 0.3, inputs={"F": 0.3}, backend=backend)
    with caplog.at_level(logging.WARNING, "cpgblocks.core.run"):
        res = compiled.simulate(0.9, 0.3, inputs={"F": 0.3}, backend=backend)
    assert res.time[-1] == pytest.approx(0.9)  # 3 steps
    assert "whole number of steps" not in caplog.text


@pytest.mark.parametrize("argv", [
    ["sweep", "--model", "rs_pair", "--param", "E.tau_m=0.3:0.4:2", "--t-end", "1", "--dt",
     "0.3", "--record-every", "1", "--workers", "1", "--no-progress"],
    ["experiment", "frequency", "--duration", "2.005", "--dt", "0.01"],
])
def test_t_end_not_a_multiple_of_dt_on_the_command_line(tmp_path, capsys, argv):
    code = main([*argv, "--out", str(tmp_path / "s.npz")])
    err = capsys.readouterr().err
    assert code == 2 and "is not a whole number of steps" in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("backend", ["python", "native"])
def test_a_diverging_run_names_the_state_and_suggests_a_fix(backend, caplog):
    # Forward Euler on a lag with τ = 20 ms at dt = 50 ms: y_k+1 = y_k + 2.5 (1 − y_k), the
    # error grows by |1 − 2.5| = 1.5 per step (unstable; exact solution stays in [0, 1]).
    d = Diagram("lag")
    d.add("lag", Lag(), tau=0.02)
    d.expose_input("u", "lag.u")
    d.expose_output("y", "lag.y")
    with caplog.at_level(logging.WARNING, "cpgblocks.simulation"):
        res = d.compile().simulate(2.0, 0.05, method="euler", inputs={"u": 1.0},
                                   backend=backend)
    k = int(np.argmax(np.abs(res["lag.y"]) > 1e6))
    assert res.meta["diverged"] == {"state": "lag.y", "t_s": pytest.approx(res.time[k])}
    assert "state lag.y diverged" in caplog.text and "smaller dt" in caplog.text
    stable = d.compile().simulate(2.0, 0.05, method="rk4", inputs={"u": 1.0}, backend=backend)
    assert "diverged" not in stable.meta


def test_an_overflowing_scalar_run_is_a_clear_error():
    # Forward Euler at dt = τ: the RS cells' exp overflows the Python floats (OverflowError)
    compiled = forced_rs_pair().compile()
    fast = {"E.tau_m": 0.05, "Fl.tau_m": 0.05, "E.tau_s": 0.05, "Fl.tau_s": 0.05}
    with pytest.raises(SimulationError, match=r"overflowed.*largest state: .*euler at dt = "
                                              r"0\.05 s: try a smaller dt \(e\.g\. 0\.005 s\), "
                                              r"or method rk4"):
        compiled.simulate(10.0, 0.05, inputs={"F": 0.3}, method="euler", params=fast,
                          backend="python")


def test_atomic_path_keeps_the_old_file_on_error(tmp_path):
    target = write_text(tmp_path / "a.json", "old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed while writing")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["a.json"]
    with atomic_path(target) as tmp:
        assert tmp.suffix == ".json" and tmp.parent == target.parent
        tmp.write_text("new")
    assert target.read_text() == "new"


def test_divergence_is_found_in_one_member_of_a_long_batch_trace():
    # a trace longer than one scan block: member 3 passes 10⁶ (1 + |x0|) at row 300,000 and
    # member 1 is NaN from row 5 (NaN is not divergence); the first such row is reported
    rows, members = 400_000, 5
    x = np.ones((rows, members))
    x[5:, 1] = np.nan
    x[300_000:, 3] = -2.1e6
    res = SimResult(np.arange(rows) * 1e-3, {"x": x})
    assert diverged_state(res, ["x"]) == ("x", pytest.approx(300.0))
    x[300_000:, 3] = -1.9e6  # within 10⁶ (1 + 1)
    assert diverged_state(res, ["x"]) is None
