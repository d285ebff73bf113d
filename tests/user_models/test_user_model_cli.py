"""A user's own block driven through simulate, fmu build/check and analyze, against the library
API and closed forms of the mass-spring-damper m x'' + c x' + k x = f0 + w f1."""

import json

import fmpy
import fmpy.validation
import numpy as np
import pytest
from model_refs import cli

from cpgblocks.core.model_ref import load_model
from cpgblocks.core.result_views import split_header

K, C, M, W = 4.0, 0.4, 1.0, 0.5


def closed_form_poles(k=K, c=C, m=M):
    return np.sort_complex(np.roots([m, c, k]))


def transfer(f_hz, k=K, c=C, m=M):
    w = 2 * np.pi * np.asarray(f_hz)
    return 1.0 / (k - m * w ** 2 + 1j * c * w)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_simulate_matches_the_api(user_package, capsys, suffix):
    out = user_package / f"run{suffix}"
    rc, stdout, err = cli(["simulate", "usermods.spring:spring", "--t-end", "3", "--dt", "0.01",
                           "--input", "f=sin:0.7:0.5", "--set", "s.c=0.3", "--set", "k=5",
                           "--set", "s.x=0.2", "--out", str(out)], capsys)
    assert rc == 0, err
    assert str(out) in stdout and "native" in stdout
    d = load_model("usermods.spring:spring", ["k=5", "s.c=0.3", "s.x=0.2"])
    res = d.compile(dt=0.01).simulate(
        3.0, 0.01, inputs={"f": lambda t: np.stack([0.5 * np.sin(2 * np.pi * 0.7 * t)] * 2, -1)})
    if suffix == ".npz":
        got = dict(np.load(out))
    else:
        header = out.read_text().splitlines()[0].split(",")  # "s.x [m]": name and unit
        data = np.loadtxt(out, delimiter=",", skiprows=1, ndmin=2)
        got = {split_header(h)[0]: data[:, i] for i, h in enumerate(header)}
        assert split_header(header[0]) == ("time", "s")
    assert np.max(np.abs(got["time"] - res.time)) == 0
    assert got["s.x"][0] == 0.2
    for name in ("s.x", "s.v", "f[0]", "f[1]"):
        assert np.max(np.abs(got[name] - res[name])) <= 1e-12, name


def test_simulate_inputs_step_csv_and_vector_constant(user_package, capsys):
    table = user_package / "force.csv"
    t = np.linspace(0, 2, 21)
    np.savetxt(table, np.column_stack([t, np.cos(t)]), delimiter=",", header="time,force",
               comments="")
    for expr, expect in (("step:0.5:2", lambda tt: np.where(tt >= 0.5, 2.0, 0.0)),
                         (f"csv:{table}:force", lambda tt: np.interp(tt, t, np.cos(t))),
                         ("1.5,-2", None)):
        out = user_package / "r.npz"
        rc, _, err = cli(["simulate", "usermods.spring:spring", "--t-end", "2", "--dt", "0.05",
                          "--input", f"f={expr}", "--out", str(out)], capsys)
        assert rc == 0, err
        got = np.load(out)
        if expect is None:
            assert np.all(got["f[0]"] == 1.5) and np.all(got["f[1]"] == -2.0)
        else:
            assert np.allclose(got["f[0]"], expect(got["time"]), atol=1e-12)
            assert np.array_equal(got["f[0]"], got["f[1]"])


def test_a_bare_block_and_a_file_path(user_package, capsys):
    out = user_package / "b.csv"
    rc, _, err = cli(["simulate", "usermods/spring.py:bare", "--t-end", "1", "--dt", "0.1",
                      "--out", str(out), "--backend", "python"], capsys)
    assert rc == 0, err
    assert "inputs held at 0: f" in err
    header = [split_header(h)[0] for h in out.read_text().splitlines()[0].split(",")]
    assert header[:3] == ["time", "Spring.x", "Spring.v"]


def test_fmu_build_and_check_a_user_model(user_package, capsys):
    out = user_package / "fmus"
    rc, stdout, err = cli(["fmu", "build", "--model", "usermods.spring:spring", "--name",
                           "UserSpring", "--step", "0.01", "--out", str(out)], capsys)
    assert rc == 0, err
    paths = [out / "fmi2" / "UserSpring.fmu", out / "fmi3" / "UserSpring.fmu"]
    assert stdout.split() == [str(p) for p in paths]
    rc, stdout, err = cli(["fmu", "check", "--out", str(out), "--model",
                           "usermods.spring:spring"], capsys)
    assert rc == 0, stdout + err
    assert "2/2 FMUs passed" in stdout and "not imported" not in err
    # without --model the recorded model is not imported: nothing compared, no number shown
    rc, stdout, err = cli(["fmu", "check", "--out", str(out)], capsys)
    assert rc == 0 and "not imported" in err
    rows = [ln.split() for ln in stdout.splitlines() if ln.startswith("UserSpring")]
    assert [r[3:6] for r in rows] == [["ok", "-", "-"]] * 2 and "nan" not in stdout
    # A sine through fmpy's co-simulation: the FMU holds each input over a communication
    # step h, the project's RK4 reads it at every stage; the gap is bounded by
    # h · max|u'| · max|G(jω)| (the peak of the closed-form transfer function).
    h, t_end = 0.01, 10.0
    grid = np.arange(int(t_end / h) + 2) * h
    sig = np.zeros(len(grid), dtype=[("time", float), ("f[0]", float), ("f[1]", float)])
    sig["time"] = grid
    sig["f[0]"] = 0.5 * np.sin(2 * np.pi * 0.4 * grid)
    res = load_model("usermods.spring:spring").compile(dt=h).simulate(
        t_end, h, inputs={"f": lambda t: np.stack([0.5 * np.sin(2 * np.pi * 0.4 * t),
                                                   0 * t], -1)})
    peak = np.max(np.abs(transfer(np.linspace(0.01, 2, 2000))))
    bound = h * 0.5 * 2 * np.pi * 0.4 * peak
    for path in paths:
        assert fmpy.validation.validate_fmu(str(path)) == []
        fres = fmpy.simulate_fmu(str(path), stop_time=t_end, output_interval=h, input=sig,
                                 output=["x"])
        err = np.max(np.abs(fres["x"] - res["x"][: len(fres)]))
        assert 0 < err <= bound, (path, err, bound)


def test_analyze_equilibria_matches_the_closed_form(user_package, capsys):
    out = user_package / "an"
    rc, _, err = cli(["analyze", "equilibria", "--model", "usermods.spring:spring", "--set",
                      "s.c=0.6", "--out", str(out)], capsys)
    assert rc == 0, err
    data = json.loads((out / "equilibria.json").read_text())
    assert data["model"] == "usermods.spring:spring"
    (eq,) = data["equilibria"]
    lam = np.sort_complex(np.array([complex(*v) for v in eq["eigenvalues"]]))
    assert np.allclose(lam, closed_form_poles(c=0.6), atol=1e-12)
    assert eq["state"] == {"s.x": 0.0, "s.v": 0.0}
    assert (out / "equilibria_eigenvalues.png").stat().st_size > 0


def test_analyze_bode_matches_sine_dwell_and_closed_form(user_package, capsys):
    out = user_package / "an"
    rc, _, err = cli(["analyze", "bode", "--model", "usermods.spring:spring", "--input", "f[1]",
                      "--output", "x", "--out", str(out)], capsys)
    assert rc == 0, err
    data = json.loads((out / "bode.json").read_text())
    dwell = data["sine_dwell"]
    f = np.array(dwell["freqs_hz"])
    lin = W * transfer(f)
    assert np.allclose(dwell["linear_gain_db"], 20 * np.log10(np.abs(lin)), atol=1e-9)
    assert np.max(np.abs(np.array(dwell["empirical_gain_db"])
                         - 20 * np.log10(np.abs(lin)))) <= 0.1
    assert dwell["max_abs_gain_error_db"] <= 0.1
    assert data["margins_unity_feedback"]["dc_gain"] == pytest.approx(W / K, rel=1e-12)


def test_analyze_hopf_floquet_and_tongue(user_package, capsys):
    out = user_package / "an"
    # Floquet multipliers of a forced linear system: exp(λ T), λ the closed-form poles.
    rc, _, err = cli(["analyze", "floquet", "--model", "usermods.spring:spring", "--input",
                      "f[0]", "--freq", "0.5", "--out", str(out)], capsys)
    assert rc == 0, err
    mult = np.array([complex(*v) for v in json.loads((out / "floquet.json").read_text())
                     ["multipliers"]])
    assert np.allclose(np.sort_complex(mult), np.sort_complex(np.exp(closed_form_poles() * 2)),
                       atol=1e-7)
    # The damping c has no Hopf point in [0.1, 1] (always stable): reported, not invented.
    rc, _, err = cli(["analyze", "hopf", "--model", "usermods.spring:spring", "--param", "s.c",
                      "--range", "0.1,1", "--out", str(out)], capsys)
    assert rc == 0, err
    hopf = json.loads((out / "hopf.json").read_text())
    assert hopf["value"] is None and "same sign" in hopf["note"]
    assert np.allclose(hopf["sweep"]["max_real"], -np.array(hopf["sweep"]["values"]) / 2)
    rc, _, err = cli(["analyze", "tongue", "--model", "usermods.spring:spring", "--input",
                      "f[0]", "--output", "x", "--freqs", "0.6,1.2", "--amplitudes", "0.5",
                      "--t-end", "60", "--window", "20", "--out", str(out)], capsys)
    assert rc == 0, err
    tongue = json.loads((out / "tongue.json").read_text())
    # A stable linear system follows any sine once its transient (e^{-0.2 t}) has gone.
    assert np.min(tongue["plv"]) > 0.99


#: The run options of a valid ``simulate`` call: each error below comes from what precedes them.
RUN = ["--t-end", "1", "--dt", "0.1", "--out", "o.csv"]
SPRING = "usermods.spring:spring"

ERRORS = [
    (["simulate", "nocolon", *RUN], "expected 'package.module:factory'"),
    (["simulate", "usermods.nope:spring", *RUN], "no module named 'usermods.nope'"),
    (["simulate", "usermods.spring:nope", *RUN], "has no 'nope'"),
    (["simulate", "usermods.spring:NUMBER", *RUN], "not a factory"),
    (["simulate", "usermods.spring:not_a_model", *RUN], "returned a int"),
    (["simulate", "usermods.spring:broken", *RUN], "RuntimeError: the user's bug"),
    (["simulate", "missing.py:spring", *RUN], "file missing.py not found"),
    (["simulate", SPRING, "--set", "q=1", *RUN], "takes no option 'q'"),
    (["simulate", SPRING, "--set", "s.zz=1", *RUN], "no parameter or state 'zz'"),
    (["simulate", SPRING, "--set", "s.k=-1", *RUN], "outside its allowed range"),
    (["simulate", SPRING, "--set", "nope.k=1", *RUN], "has no block 'nope'"),
    (["simulate", SPRING, "--set", "k", *RUN], "expected NAME=VALUE"),
    (["simulate", SPRING, "--input", "g=1", *RUN], "no input 'g'"),
    (["simulate", SPRING, "--input", "f=sin:x", *RUN], "'x' is not a number"),
    (["simulate", SPRING, "--input", "f=1,2,3", *RUN], "give 1 or 2 numbers"),
    (["simulate", SPRING, "--input", "f=csv:none.csv", *RUN], "none.csv not found"),
    (["simulate", SPRING, "--input", "f", *RUN], "expected NAME=EXPR"),
    (["simulate", SPRING, "--t-end", "1.05", "--dt", "0.1", "--out", "o.csv"],
     "not a whole number of steps"),
    (["simulate", SPRING, "--t-end", "1", "--dt", "0.1", "--out", "o.txt"], "must be .csv or .npz"),
    (["fmu", "build", "--name", "X"], "go with --model"),
    (["fmu", "build", "--model", SPRING, "--name", "1bad"], "C identifier"),
    (["analyze", "loop", "--model", SPRING], "does not take --model"),
    (["analyze", "bode", "--model", SPRING, "--input", "f[0]"], "needs --output NAME"),
    (["analyze", "bode", "--model", SPRING, "--input", "u", "--output", "x"],
     "no input of that name"),
    (["analyze", "hopf", "--model", SPRING, "--param", "s.c", "--range", "1,0"], "LO < HI"),
    (["analyze", "floquet", "--input", "f[0]"], "go with --model"),
]


@pytest.mark.parametrize(("args", "message"), ERRORS, ids=[" ".join(a[:2]) + f" {i}"
                                                           for i, (a, _) in enumerate(ERRORS)])
def test_usage_errors_are_one_line_exit_2(user_package, capsys, args, message):
    rc, _, err = cli(args, capsys)
    assert rc == 2, err
    assert message in err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
