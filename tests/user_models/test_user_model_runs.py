"""Runs of a user model that go wrong, on the command line and through the API alike: an end
off the step grid, an unknown recorded signal, a run that reaches inf and one that merely
explodes (both an error with the run so far in a named file)."""


import numpy as np
import pytest
from model_refs import MATSUOKA, VDP, cli

from cpgblocks.core.errors import SimulationError
from cpgblocks.core.model_ref import load_model


def test_an_end_off_the_grid_names_the_two_nearest(capsys, tmp_path):
    rc, _, err = cli(["simulate", MATSUOKA, "--t-end", "10", "--dt", "0.6", "--out",
                      str(tmp_path / "r.csv")], capsys)
    assert rc == 2
    assert "the nearest are 9.6 and 10.2" in err
    # the API refuses it as the command line does, naming the same two ends
    with pytest.raises(SimulationError, match=r"nearest ends are 0\.9 and 1\.2 s"):
        load_model(VDP).compile().simulate(1.0, 0.3)


@pytest.mark.parametrize(("name", "hint"), [
    ("osc.yy", "did you mean osc.y2, osc.y1"),
    # a bare name is compared with the names' last components too: one letter off y1, y2;
    # x1 is osc.x1's own; nope is close to none
    ("yy", "did you mean osc.y2, osc.y1?"),
    ("x1", "did you mean osc.x1?"),
    ("nope", None),
])
def test_an_unknown_recorded_signal_is_a_usage_error(capsys, tmp_path, name, hint):
    rc, _, err = cli(["simulate", MATSUOKA, "--t-end", "1", "--dt", "0.1", "--input", "u=0",
                      "--record", name, "--out", str(tmp_path / "r.csv")], capsys)
    assert rc == 2
    said = f"unknown signal to record {name!r}"
    assert f"{said}; {hint}" in err if hint else f"{said} (signals:" in err, err
    assert "(signals: osc.x1, osc.v1, osc.x2, osc.v2, osc.y1, osc.y2, u)" in err
    assert len(err.strip().splitlines()) == 1 and not list(tmp_path.iterdir())


@pytest.mark.parametrize("backend", ["native", "python"])
def test_a_run_that_explodes_without_reaching_inf_is_an_error(capsys, tmp_path, backend):
    # τ = 0.1 puts λ·dt = −11.5 outside RK4's stability region; this model is piecewise
    # linear, so the states grow by a constant factor per step and stay finite for 600 steps.
    out = tmp_path / "m.csv"
    rc, _, err = cli(["simulate", MATSUOKA, "--set", "osc.tau=0.1", "--t-end", "20", "--dt",
                      "0.5", "--input", "u=0", "--backend", backend, "--out", str(out)], capsys)
    assert rc == 1
    assert len(err.strip().splitlines()) == 1, err
    assert "the run diverges: state osc.x1 passed 1e+12 times" in err
    assert "try a smaller --dt (e.g. 0.05 s)" in err and "rk4" not in err.split("try")[1]
    partial = tmp_path / "m.partial.csv"
    assert f"the run up to t = 3 s is in {partial}" in err
    assert not out.exists()
    header = partial.read_text().splitlines()[0].split(",")
    data = np.loadtxt(partial, delimiter=",", skiprows=1)
    x1 = data[:, header.index("osc.x1 [1]")]
    assert header[0] == "time [s]" and data[-1, 0] == 3.0 and np.all(np.isfinite(x1))
    assert np.max(np.abs(x1)) > 1e12


def test_a_run_that_reaches_inf_is_an_error_naming_the_partial_file(capsys, tmp_path):
    out = tmp_path / "d.npz"
    rc, _, err = cli(["simulate", VDP, "--set", "VanDerPol.mu=-1", "--set", "VanDerPol.x=3",
                      "--t-end", "10", "--dt", "0.01", "--input", "u=0", "--method", "heun",
                      "--out", str(out)], capsys)
    assert rc == 1 and len(err.strip().splitlines()) == 1, err
    assert "state VanDerPol.x became non-finite by t = " in err
    assert "with heun at dt = 0.01 s; try a smaller dt (e.g. 0.001 s), or method rk4" in err
    partial = tmp_path / "d.partial.npz"
    assert f"is in {partial}" in err and not out.exists()
    with np.load(partial) as z:
        assert len(z["time"]) > 10 and np.all(np.isfinite(z["VanDerPol.x"]))
